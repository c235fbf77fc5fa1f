"""N GA runs with different numeric hyperparameters as ONE compiled program: `jax.vmap` over a batch of `GAParams`.

`GAParams` holds the numeric rates as dynamic pytree leaves, so a batch of them (and of initial states) is just
a leading axis: a sweep over mutation rates compiles once, whatever its size. Structural choices (`GAConfig`:
population size, operators, network) stay static and shared by the batch.

    python examples/vmapped_params.py
"""

import jax
import jax.numpy as jnp

import envs
from evojax_rl import ga
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.generation import generation_step
from evojax_rl.policy import PolicySpec

RATES = (0.02, 0.05, 0.1, 0.2, 0.4)


def one_run(key, params, config, evaluation, task, generations):
    """A whole run for one `GAParams`: the `[generations]` metrics of `generation_step`."""
    state = ga.init(key, config, params)
    step = lambda s, _: generation_step(s, config, params, evaluation, task)  # noqa: E731
    return jax.lax.scan(step, state, None, length=generations)[1]


def setup(pop: int, generations: int):
    env = envs.make("CartPole-v1")
    config = ga.GAConfig(policy=PolicySpec(obs_size=env.obs_size, hidden=(8,), action_size=env.action_space.n,
                                           discrete=True),
                         pop_size=pop, generations=generations)
    return config, EvalConfig(episodes=1), Task(env)


def main(pop: int = 256, generations: int = 15, seed: int = 0, rates=RATES) -> dict:
    """Runs one GA per mutation rate in one program; returns the batched metrics (leaves `[len(rates),
    generations]`)."""
    config, evaluation, task = setup(pop, generations)
    batch = ga.GAParams(mutation_rate=jnp.asarray(rates, jnp.float32),
                        mutation_sigma=jnp.full(len(rates), 0.1, jnp.float32))
    # Every other field of the batch is the same default: broadcast it to the batch axis.
    batch = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (len(rates),)), batch)
    runs = jax.jit(jax.vmap(lambda p: one_run(jax.random.key(seed), p, config, evaluation, task, generations)))
    print(f"compiling {len(rates)} runs as one program ...", flush=True)
    metrics = runs(batch)
    for rate, mean in zip(rates, metrics["mean"]):
        print(f"mutation rate {rate:5.2f}: population mean fitness {float(mean[0]):6.1f} at the start, "
              f"{float(mean[-1]):6.1f} at the end")
    return metrics


if __name__ == "__main__":
    main()
