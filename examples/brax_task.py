"""A Brax task evolved with the library: `envs.make("brax:inverted_pendulum")` is an env like any other.

Brax's pendulum on its `spring` backend (needs the brax extra: `pip install "evojax-rl[brax]"`), with the tuned
preset's settings for it; the champion is then scored on 100 fresh 1000-step episodes (1000 is the most).

    python examples/brax_task.py
"""

import envs
from evojax_rl import evolve, settings


def main(pop: int = 512, generations: int = 60, seed: int = 0, eval_episodes: int = 100) -> float:
    """Evolves a pendulum controller; returns the champion's mean return over `eval_episodes`."""
    env = envs.make("brax:inverted_pendulum")
    resolved = settings.resolve(env.env_id, overrides={"pop": pop, "generations": generations, "seed": seed,
                                                       "eval.episodes": eval_episodes})
    config, params, evaluation, termination = settings.build(resolved, env)
    result = evolve(env, config, params, termination, evaluation=evaluation, seed=seed,
                    progress_fn=lambda g, m: print(f"generation {g}: best {m['best']:.0f}", flush=True))
    print(f"champion: {result.champion_score:.1f} ± {result.champion_std:.1f} over {termination.eval_episodes} "
          f"episodes ({result.stop_reason}); {result.env_steps / result.run_s:,.0f} env-steps/s")
    return result.champion_score


if __name__ == "__main__":
    main()
