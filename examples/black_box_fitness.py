"""ask / tell on a fitness of your own: no env, no policy, a parameter pytree.

The GA evolves plain genomes (`GAConfig(genome_size=...)`); a pytree of parameters travels as one flat vector
through `jax.flatten_util.ravel_pytree`. Here it minimises the Rastrigin function over a dict of two arrays (12
numbers), whose minimum is 0 at the origin among many local minima.

    python examples/black_box_fitness.py
"""

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from evojax_rl import ga


def rastrigin(params: dict) -> jax.Array:
    """The Rastrigin function of every number in `params` (>= 0; 0 at the origin)."""
    x, _ = ravel_pytree(params)
    return 10.0 * x.size + jnp.sum(x**2 - 10.0 * jnp.cos(2 * jnp.pi * x))


def main(pop: int = 256, generations: int = 300, seed: int = 0) -> float:
    """Evolves the 12 numbers and returns the lowest Rastrigin value found."""
    template = {"w": jnp.zeros((3, 3)), "b": jnp.zeros(3)}
    flat, unravel = ravel_pytree(template)
    config = ga.GAConfig(genome_size=flat.size, pop_size=pop, generations=generations, elites=4,
                         mutation_decay="linear")
    params = ga.GAParams(init_scale=5.12, mutation_rate=0.2, mutation_sigma=0.5, mutation_decay_rate=0.05)
    fitness_of = jax.vmap(lambda genome: -rastrigin(unravel(genome)))  # maximised: minus the loss

    @jax.jit
    def generation(state, _):
        population = ga.ask(state, config, params)  # [pop, 12]
        fitness = fitness_of(population)  # [pop]
        return ga.tell(state, fitness, config, params), jnp.max(fitness)

    state = ga.init(jax.random.key(seed), config, params)
    state, best = jax.lax.scan(generation, state, None, length=generations)
    print(f"lowest Rastrigin value: {-float(state.best_fitness):.4f} (the minimum is 0; a random start: "
          f"{-float(best[0]):.1f})")
    print("best parameters:", jax.tree.map(lambda x: x.round(3).tolist(), unravel(state.best_genome)))
    return -float(state.best_fitness)


if __name__ == "__main__":
    main()
