"""This project's GA as one method of the comparison: `evojax_rl.evolve` with the env's tuned preset, stopping as
the RL methods do: once its champion check (the preset's candidates on fresh episodes, every
`termination.check_every` generations) scores the env's reward threshold.

The curve has one point per generation: cumulative real env steps, seconds since the first generation started
(compilation not counted; the champion checks before it are), and the generation's best raw fitness. The seconds to
the threshold are the whole generation loop's (`Result.run_s`), the check that passed included.
"""

from __future__ import annotations

import time

import numpy as np

from evojax_rl.baselines import Curve, reward_threshold


def train(env_id: str, seed: int = 0, gym_episodes: int = 100, assignments: tuple[str, ...] = ()) -> Curve:
    """Runs the tuned GA on `env_id` (settings `assignments` on top, e.g. `("generations=5",)`)."""
    import envs
    from evojax_rl import settings
    from evojax_rl.deploy import gym_returns
    from evojax_rl.trainer import evolve

    env = envs.make(env_id)
    threshold = reward_threshold(env_id)
    resolved = settings.resolve(env_id, assignments=assignments, overrides={"termination.target": threshold})
    config, params, evaluation, termination = settings.build(resolved, env)
    stamps, steps, best = [], [], []

    def progress(generation, metrics):
        stamps.append(time.perf_counter())
        steps.append(int(metrics["real_steps"]))
        best.append(float(metrics["best"]))

    t0 = time.perf_counter()
    result = evolve(env, config, params, termination, evaluation=evaluation, seed=seed, progress_fn=progress)
    start = t0 + result.compile_s
    env_steps = np.cumsum(steps).tolist()
    wall_s = [stamp - start for stamp in stamps]
    reached = result.stop_reason == "target"
    returns = gym_returns(env_id, config.policy, result.champion, gym_episodes, seed=seed + 20_000)
    return Curve(method="ga", env_id=env_id, seed=seed, parallel=config.pop_size * evaluation.episodes,
                 budget=int(env_steps[-1]), threshold=threshold, env_steps=env_steps, wall_s=wall_s,
                 score=best, steps_to_threshold=env_steps[-1] if reached else None,
                 wall_to_threshold=result.run_s if reached else None, gym_mean=float(np.mean(returns)),
                 gym_std=float(np.std(returns)), gym_episodes=gym_episodes, compile_s=result.compile_s)
