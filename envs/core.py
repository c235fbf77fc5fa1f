"""The environment interface shared by every task in `envs`.

A task is a pair of pure functions over explicit state, in the style of gymnax:

    reset(key, params) -> (obs, state)
    step(key, state, action, params) -> (obs, state, reward, terminated, truncated)

`obs` is `float32 [obs_size]`, `reward` a `float32` scalar, `terminated`/`truncated` `bool` scalars. `step` never
resets by itself: the caller (a rollout) decides what happens after an episode ends. The time limit lives in the
task's `Params` (`max_steps`), so truncation is part of the env exactly as Gymnasium's `TimeLimit` wrapper makes it:
`truncated` is true on the step whose count reaches the limit, whether or not that step also terminates.
Functions are written for one agent; batch them with `jax.vmap`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Optional, Union

import jax

from envs.spaces import Box, Discrete

ResetFn = Callable[[jax.Array, Any], tuple[jax.Array, Any]]
StepFn = Callable[[jax.Array, Any, jax.Array, Any], tuple[jax.Array, Any, jax.Array, jax.Array, jax.Array]]


@dataclasses.dataclass(frozen=True)
class Env:
    """Everything a caller needs to run one task.

    Attributes:
      env_id: Gymnasium's id of the task this env reproduces (e.g. "CartPole-v1").
      reset, step: the pure functions described in this module's docstring.
      default_params: the task's `Params` with Gymnasium's constants.
      obs_size: length of the observation vector.
      action_space: `Discrete(n)` or `Box(dim, low, high)`.
      time_limit: Gymnasium's `max_episode_steps` (equal to `default_params.max_steps`).
      reward_threshold: Gymnasium's `reward_threshold` (the return at which the task counts as solved).
      obs_low, obs_high: `[obs_size]` tuples, a typical range of each observation entry; used as the
        per-dimension scale of frontier-based exploration (not hard bounds).
      obs_space_low, obs_space_high: `[obs_size]` tuples, the bounds of Gymnasium's `observation_space` for this id
        (`math.inf` where Gymnasium's is unbounded); None for a task without one (a Brax task, a user's): unbounded.
        The Gymnasium and gymnax faces build their observation spaces from `obs_bounds`.
      lane_order: optional `state -> float32 scalar`, for lane schedules that step a batch's running lanes in
        several buffers (`evojax_rl.lanes`): they fill the buffers in ascending order of it, so that it should
        rank lanes by how likely their next step is to take the step's expensive branches (`envs.sparse`). Lanes
        that take them share a buffer, and the other buffers skip them. None: lane order.
      costly: optional `state -> bool scalar`, whether the next step from `state` is likely to take the step's
        expensive branches. The GA's episode queue (`evojax_rl.episode_queue`) holds such lanes back for a few
        steps, so that more of them take those branches in the same pass (`evojax_rl.lanes.held`). It changes no
        result, only when a lane steps. None: no lane waits.
    """

    env_id: str
    reset: ResetFn
    step: StepFn
    default_params: Any
    obs_size: int
    action_space: Union[Discrete, Box]
    time_limit: int
    reward_threshold: float
    obs_low: tuple[float, ...]
    obs_high: tuple[float, ...]
    obs_space_low: Optional[tuple[float, ...]] = None
    obs_space_high: Optional[tuple[float, ...]] = None
    lane_order: Optional[Callable[[Any], jax.Array]] = None
    costly: Optional[Callable[[Any], jax.Array]] = None

    @property
    def discrete(self) -> bool:
        """Whether actions are discrete (`Discrete`) rather than a `Box`."""
        return isinstance(self.action_space, Discrete)

    @property
    def obs_bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """`(low, high)`, `[obs_size]` tuples each: `obs_space_low/high`, or -inf/inf where they are None."""
        return (self.obs_space_low or (-math.inf,) * self.obs_size, self.obs_space_high or (math.inf,) * self.obs_size)
