"""A whole evolution inside one `jax.jit` of your own: `lax.scan` over generations on an env.

`generation_step` is one generation (ask, evaluate on the env, tell) as a pure function, so a scan of it is the
whole run as one compiled program: no host round trip between generations. This evolves a CartPole-v1
controller and prints the best fitness per generation once the program has run.

    python examples/scan_evolution.py
"""

import jax

import envs
from evojax_rl import ga
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.generation import generation_step
from evojax_rl.policy import PolicySpec


def main(pop: int = 1024, generations: int = 20, seed: int = 0) -> jax.Array:
    """Runs the evolution; returns the `[generations]` best fitness of each generation."""
    env = envs.make("CartPole-v1")
    config = ga.GAConfig(policy=PolicySpec(obs_size=env.obs_size, hidden=(16,), action_size=env.action_space.n,
                                           discrete=True),
                         pop_size=pop, generations=generations)
    params = ga.GAParams(mutation_rate=0.1, mutation_sigma=0.1)
    evaluation, task = EvalConfig(episodes=2), Task(env)

    @jax.jit
    def evolution(key):
        state = ga.init(key, config, params)
        step = lambda s, _: generation_step(s, config, params, evaluation, task)  # noqa: E731
        return jax.lax.scan(step, state, None, length=generations)

    print("compiling the whole evolution as one program ...", flush=True)
    state, metrics = evolution(jax.random.key(seed))
    for generation, best in enumerate(metrics["best"].tolist()):
        print(f"generation {generation:3d}: best {best:6.1f}")
    return metrics["best"]


if __name__ == "__main__":
    main()
