"""MountainCar-v0 as pure JAX functions, equal to Gymnasium 1.x `MountainCarEnv` under `TimeLimit(200)`.

Observation `[2] float32`: position (in [-1.2, 0.6]) and velocity (in [-0.07, 0.07]), per step units.
Actions: 0 accelerates left, 1 does nothing, 2 accelerates right. Reward -1 on every step.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from envs.core import Env
from envs.spaces import Discrete


@chex.dataclass(frozen=True)
class Params:
    """Gymnasium's constants; `max_steps` is `TimeLimit`'s `max_episode_steps`."""

    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.5
    goal_velocity: float = 0.0
    force: float = 0.001
    gravity: float = 0.0025
    reset_low: float = -0.6  # reset draws the position from U(reset_low, reset_high), velocity 0
    reset_high: float = -0.4
    max_steps: int = 200


@chex.dataclass(frozen=True)
class State:
    """The car's position and velocity and the steps taken."""
    position: jax.Array
    velocity: jax.Array
    time: jax.Array  # int32, steps taken in this episode


def observe(state: State) -> jax.Array:
    """`[2] float32` observation of a state."""
    return jnp.stack([state.position, state.velocity]).astype(jnp.float32)


def reset(key: jax.Array, params: Params = Params()) -> tuple[jax.Array, State]:
    """`(obs, state)` of a new episode: position in U(-0.6, -0.4), at rest."""
    position = jax.random.uniform(key, (), jnp.float32, params.reset_low, params.reset_high)
    state = State(position=position, velocity=jnp.float32(0.0), time=jnp.int32(0))
    return observe(state), state


def step(key: jax.Array, state: State, action: jax.Array, params: Params = Params()):
    """One step; returns `(obs, state, reward, terminated, truncated)`. `key` is unused."""
    del key
    velocity = state.velocity + (action - 1) * params.force - jnp.cos(3 * state.position) * params.gravity
    velocity = jnp.clip(velocity, -params.max_speed, params.max_speed)
    position = jnp.clip(state.position + velocity, params.min_position, params.max_position)
    # The left wall is inelastic: a car pressed against it stops.
    velocity = jnp.where((position == params.min_position) & (velocity < 0), 0.0, velocity)
    new = State(position=position, velocity=velocity.astype(jnp.float32), time=state.time + 1)
    terminated = (position >= params.goal_position) & (velocity >= params.goal_velocity)
    truncated = new.time >= params.max_steps
    return observe(new), new, jnp.float32(-1.0), terminated, truncated


def make() -> Env:
    """The MountainCar-v0 `Env`."""
    return Env(
        env_id="MountainCar-v0",
        reset=reset,
        step=step,
        default_params=Params(),
        obs_size=2,
        action_space=Discrete(3),
        time_limit=200,
        reward_threshold=-110.0,
        obs_low=(-1.2, -0.07),
        obs_high=(0.6, 0.07),
        obs_space_low=(Params.min_position, -Params.max_speed),
        obs_space_high=(Params.max_position, Params.max_speed),
    )
