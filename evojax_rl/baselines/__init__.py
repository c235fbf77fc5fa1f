"""What a user would pick instead of the GA, trained on the same task and measured the same way.

Methods (`METHODS`): `ga` (this project's GA with the env's tuned preset), `jax-ppo` (rejax's PPO on our JAX env,
the whole training one jitted program), and Stable-Baselines3's `ppo`, `dqn` and `a2c` on Gymnasium's own env, each
with rl-baselines3-zoo's hyperparameters and budget for the env. Every method returns a `Curve`: its score at
points of its training against env steps and wall-clock, when it first reached the env's reward threshold, and its
final policy's score in Gymnasium. rejax, Stable-Baselines3 and the zoo come with the `baselines` extra
(`pip install ".[baselines]"`); the GA needs nothing more.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from typing import Optional

METHODS = ("ga", "jax-ppo", "ppo", "dqn", "a2c")
SB3_ALGOS = ("ppo", "dqn", "a2c")
# The packages each method needs beyond the project's own.
PACKAGES = {"ga": (), "jax-ppo": ("rejax", "gymnax"), **{algo: ("stable_baselines3", "rl_zoo3", "torch")
                                                          for algo in SB3_ALGOS}}


def check_methods(methods: tuple[str, ...]) -> None:
    """Raises ValueError naming the first unknown method, or the packages a method needs that are not installed."""
    for method in methods:
        if method not in METHODS:
            raise ValueError(f"--methods: {method!r} is not allowed; allowed: {', '.join(METHODS)}")
        missing = [p for p in PACKAGES[method] if importlib.util.find_spec(p) is None]
        if missing:
            raise ValueError(f"--methods: {method} needs {', '.join(missing)}, not installed; from the evojax-rl "
                             "source folder, the `baselines` extra installs them: pip install '.[baselines]'")


@dataclasses.dataclass
class Curve:
    """One training run of one method on one env.

    Attributes:
      method: a name of `METHODS`.
      env_id: the Gymnasium id.
      seed: the run's seed.
      parallel: episodes stepped side by side (the GA's population x episodes per agent, an RL method's number
        of envs): env steps / parallel is the paper's "parallel time steps" (its Fig. 9).
      budget: the env steps the method was given (the zoo's `n_timesteps`; the GA: the env steps of its run, whose
        preset caps generations, not env steps).
      threshold: the env's reward threshold (`gymnasium.spec(env_id).reward_threshold`).
      env_steps, wall_s, score: the curve, one entry per evaluation during training: env steps so far, seconds of
        training so far (compilation and the evaluations themselves not counted), the mean return there (the
        GA: the generation's best agent; an RL method: its policy on fresh episodes).
      steps_to_threshold, wall_to_threshold: env steps and seconds when the method first met the threshold by
        its own check (None: never within its budget).
      gym_mean, gym_std: the final policy's return over `gym_episodes` episodes of Gymnasium's own env.
      compile_s: seconds before training started (the GA's and jax-ppo's compilation; setup for SB3).
    """

    method: str
    env_id: str
    seed: int
    parallel: int
    budget: int
    threshold: float
    env_steps: list[int]
    wall_s: list[float]
    score: list[float]
    steps_to_threshold: Optional[int]
    wall_to_threshold: Optional[float]
    gym_mean: float
    gym_std: float
    gym_episodes: int
    compile_s: float

    @property
    def total_steps(self) -> int:
        """Env steps of the whole run."""
        return self.env_steps[-1] if self.env_steps else 0

    @property
    def total_wall_s(self) -> float:
        """Seconds of training of the whole run."""
        return self.wall_s[-1] if self.wall_s else 0.0


def reward_threshold(env_id: str) -> float:
    """Gymnasium's reward threshold of `env_id` (CartPole-v1 475, MountainCar-v0 -110, LunarLander-v3 200)."""
    import gymnasium

    threshold = gymnasium.spec(env_id).reward_threshold
    if threshold is None:
        raise ValueError(f"ENV_ID: {env_id!r} has no reward threshold in Gymnasium; allowed: an env that has one")
    return float(threshold)


def first_reached(env_steps: list[int], wall_s: list[float], reached: list[bool]):
    """`(env steps, seconds)` at the first point where `reached`, or `(None, None)`."""
    for steps, seconds, ok in zip(env_steps, wall_s, reached):
        if ok:
            return steps, seconds
    return None, None
