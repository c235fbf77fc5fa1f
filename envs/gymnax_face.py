"""The gymnax face: a task of `envs` behind gymnax's `Environment` interface, for JAX RL code written for gymnax.

    env = envs.to_gymnax("LunarLander-v3")
    params = env.default_params
    obs, state = env.reset(key_reset, params)                                 # float32 [8], the task's State
    action = env.action_space(params).sample(key_act)                         # int32 scalar
    obs, state, reward, done, info = env.step(key_step, state, action, params)

As in gymnax, `step` auto-resets: where an episode ends (`done`, terminated or truncated at the time limit) the
returned `obs` and `state` are already those of a fresh episode, while `reward`, `done` and `info` describe the step
that ended it. Everything is written for one env and is a pure function of its arguments, so it runs under
`jax.jit`, `jax.vmap` (over keys, states and actions) and `jax.lax.scan`. gymnax itself is not needed: this module
reproduces the small part of its API that training code calls (PureJaxRL's, for example).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

from envs.core import Env
from envs.registry import make


def to_gymnax(env: Union[str, Env]) -> "GymnaxEnv":
    """A task (a registered id or an `Env`) as a gymnax-style environment."""
    return GymnaxEnv(make(env) if isinstance(env, str) else env)


@dataclasses.dataclass(frozen=True)
class Discrete:
    """gymnax's `Discrete`: actions 0 .. n-1, an `int32` scalar."""

    n: int
    shape: tuple[int, ...] = ()
    dtype: Any = jnp.int32

    def sample(self, key: jax.Array) -> jax.Array:
        """A uniformly drawn action, int32."""
        return jax.random.randint(key, self.shape, 0, self.n, self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        """A `bool` scalar: `x` is one of the actions."""
        return (x >= 0) & (x < self.n)


@dataclasses.dataclass(frozen=True, eq=False)
class Box:
    """gymnax's `Box`: a `float32` array of `shape` with each entry in [low, high] (`low`, `high`: `shape` or
    scalars; an entry may be unbounded, `inf`, where Gymnasium's space is)."""

    low: Union[float, np.ndarray]
    high: Union[float, np.ndarray]
    shape: tuple[int, ...]
    dtype: Any = jnp.float32

    def sample(self, key: jax.Array) -> jax.Array:
        """Uniform in [low, high] (entries with an infinite bound come out non-finite, as in gymnax)."""
        return jax.random.uniform(key, self.shape, self.dtype, self.low, self.high)

    def contains(self, x: jax.Array) -> jax.Array:
        """A `bool` scalar: `x` lies in the box."""
        return jnp.all((x >= self.low) & (x <= self.high))


@functools.partial(jax.jit, static_argnums=0)
def _reset(env: Env, key: jax.Array, params: Any):
    """gymnax's `reset` for one env: `(obs, state)`."""
    return env.reset(key, params)


@functools.partial(jax.jit, static_argnums=0)
def _step(env: Env, key: jax.Array, state: Any, action: jax.Array, params: Any):
    """gymnax's `step` for one env: `step_env`, then, where done, the state and observation of a reset."""
    key, reset_key = jax.random.split(key)
    obs, state, reward, terminated, truncated = env.step(key, state, action, params)
    done = terminated | truncated
    reset_obs, reset_state = env.reset(reset_key, params)
    # Under vmap a lax.cond would run both branches anyway; a select is what gymnax does too.
    state = jax.tree.map(lambda fresh, old: jnp.where(done, fresh, old), reset_state, state)
    obs = jnp.where(done, reset_obs, obs)
    # gymnax's `discount` is 0 on any episode end (its `done` merges both reasons); the split is kept alongside.
    info = {"discount": (~done).astype(jnp.float32), "terminated": terminated, "truncated": truncated}
    return obs, state, reward, done, info


class GymnaxEnv:
    """gymnax's `Environment` interface over an `Env` (see the module docstring); `params` default to
    `default_params` (the task's `Params`, whose `max_steps` is the time limit).

    reset(key, params) -> (obs float32 [obs_size], state)
    step(key, state, action, params) -> (obs float32 [obs_size], state, reward float32, done bool,
                                         info {"discount": float32, "terminated": bool, "truncated": bool})
    `action`: an `int32` scalar (discrete tasks) or `float32 [dim]`. All scalars are per env; `jax.vmap` batches.
    """

    def __init__(self, env: Env):
        self.env = env

    @property
    def default_params(self) -> Any:
        """The task's default `Params`."""
        return self.env.default_params

    @property
    def name(self) -> str:
        """The task's id."""
        return self.env.env_id

    @property
    def num_actions(self) -> int:
        """Number of discrete actions, or the length of a continuous action (gymnax's convention)."""
        return self.env.action_space.n if self.env.discrete else self.env.action_space.dim

    def reset(self, key: jax.Array, params: Optional[Any] = None):
        """`(obs, state)` of a new episode."""
        return _reset(self.env, key, self.default_params if params is None else params)

    def step(self, key: jax.Array, state: Any, action: jax.Array, params: Optional[Any] = None):
        """`(obs, state, reward, done, info)`, a finished episode replaced by a new one (gymnax's auto-reset)."""
        return _step(self.env, key, state, action, self.default_params if params is None else params)

    def observation_space(self, params: Optional[Any] = None) -> Box:
        """Gymnasium's observation bounds for this id (`Env.obs_bounds`), shape `(obs_size,)`."""
        low, high = self.env.obs_bounds
        return Box(np.array(low, np.float32), np.array(high, np.float32), (self.env.obs_size,))

    def action_space(self, params: Optional[Any] = None) -> Union[Discrete, Box]:
        """The action space."""
        space = self.env.action_space
        return Discrete(space.n) if self.env.discrete else Box(space.low, space.high, (space.dim,))
