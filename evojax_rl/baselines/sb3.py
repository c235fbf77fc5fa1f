"""Stable-Baselines3's PPO, DQN and A2C on Gymnasium's own env, set up by rl-baselines3-zoo for the env.

rl-baselines3-zoo's `ExperimentManager` reads its hyperparameters for the (algorithm, env) pair and builds what it
would train: the vectorised envs (`n_envs`), observation and reward normalisation where the zoo normalises, schedules,
the network, and the budget `n_timesteps`. The run is then trained with an `EvalCallback` of Stable-Baselines3 that
scores the policy on `eval_episodes` fresh deterministic episodes every `budget / evals` env steps and stops training
once that mean reaches the env's reward threshold (`StopTrainingOnRewardThreshold`). The evaluations' own time is
not counted in `wall_s`. Torch runs on one thread: one process, as a user of these libraries runs it on a CPU.

Each run trains in a child process of its own: importing rl_zoo3 replaces Gymnasium's `TimeLimit` wrapper for the
whole process (`rl_zoo3.gym_patches`, which the zoo trains with), and the caller's Gymnasium stays as it was.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import subprocess
import sys
import tempfile
import time

import numpy as np

from evojax_rl.baselines import Curve, first_reached, reward_threshold


def _callback(eval_env, threshold: float, eval_freq: int, eval_episodes: int, seed: int):
    """A Stable-Baselines3 `EvalCallback` that also records each evaluation's (env steps, training seconds)."""
    from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold

    class TimedEval(EvalCallback):
        def __init__(self):
            super().__init__(eval_env, callback_on_new_best=StopTrainingOnRewardThreshold(threshold, verbose=0),
                             n_eval_episodes=eval_episodes, eval_freq=eval_freq, deterministic=True, verbose=0,
                             warn=False)
            self.env_steps, self.wall_s, self.score = [], [], []
            self.eval_seconds = 0.0

        def _on_training_start(self):
            super()._on_training_start()
            self.eval_env.seed(seed + 10_000)
            self.start = time.perf_counter()

        def _on_step(self) -> bool:
            if self.eval_freq <= 0 or self.n_calls % self.eval_freq:
                return super()._on_step()
            before = time.perf_counter()
            self.env_steps.append(int(self.num_timesteps))
            self.wall_s.append(before - self.start - self.eval_seconds)
            go_on = super()._on_step()
            self.eval_seconds += time.perf_counter() - before
            self.score.append(float(self.last_mean_reward))
            return go_on

    return TimedEval()


def train(algo: str, env_id: str, seed: int = 0, evals: int = 25, eval_episodes: int = 10, gym_episodes: int = 100,
          budget: int = 0) -> Curve:
    """Trains `algo` (`ppo`, `dqn` or `a2c`) on `env_id` with the zoo's settings, in a child process; `budget` > 0
    replaces the zoo's `n_timesteps` (for a quick check)."""
    arguments = json.dumps([algo, env_id, seed, evals, eval_episodes, gym_episodes, budget])
    child = subprocess.run([sys.executable, "-m", "evojax_rl.baselines.sb3", arguments], stdout=subprocess.PIPE,
                           text=True)
    if child.returncode:
        raise RuntimeError(f"{algo} on {env_id}, seed {seed}: training failed (exit status {child.returncode})")
    return Curve(**json.loads(child.stdout.strip().splitlines()[-1]))


def _train(algo: str, env_id: str, seed: int, evals: int, eval_episodes: int, gym_episodes: int,
           budget: int) -> Curve:
    import torch
    from rl_zoo3.exp_manager import ExperimentManager
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    torch.set_num_threads(1)
    threshold = reward_threshold(env_id)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as log_folder, contextlib.redirect_stdout(io.StringIO()):
        # The zoo prints its settings and log folder (a temporary one) even at verbose 0.
        manager = ExperimentManager(argparse.Namespace(), algo, env_id, log_folder, n_timesteps=budget, eval_freq=-1,
                                    seed=seed, verbose=0, device="cpu")
        model, _ = manager.setup_experiment()
        eval_env = manager.create_envs(1, eval_env=True, no_log=True)
        n_envs = model.get_env().num_envs
        callback = _callback(eval_env, threshold, max(manager.n_timesteps // (evals * n_envs), 1), eval_episodes,
                             seed)
        compile_s = time.perf_counter() - t0
        model.learn(manager.n_timesteps, callback=callback)
        sync_envs_normalization(model.get_env(), eval_env)
        eval_env.seed(seed + 20_000)
        returns, _ = evaluate_policy(model, eval_env, n_eval_episodes=gym_episodes, deterministic=True,
                                     return_episode_rewards=True)
    steps, seconds = first_reached(callback.env_steps, callback.wall_s, [s >= threshold for s in callback.score])
    return Curve(method=algo, env_id=env_id, seed=seed, parallel=n_envs, budget=manager.n_timesteps,
                 threshold=threshold, env_steps=callback.env_steps, wall_s=callback.wall_s, score=callback.score,
                 steps_to_threshold=steps, wall_to_threshold=seconds, gym_mean=float(np.mean(returns)),
                 gym_std=float(np.std(returns)), gym_episodes=gym_episodes, compile_s=compile_s)


if __name__ == "__main__":  # the child process of `train`: the curve as JSON on its last line
    print(json.dumps(dataclasses.asdict(_train(*json.loads(sys.argv[1])))))
