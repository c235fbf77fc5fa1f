"""CartPole-v1 as pure JAX functions, equal to Gymnasium 1.x `CartPoleEnv` (Euler integrator) under `TimeLimit(500)`.

Observation `[4] float32`: cart position (m), cart velocity (m/s), pole angle (rad), pole angular velocity (rad/s).
Actions: 0 pushes the cart left, 1 right. Reward 1 on every step, the terminating one included.
"""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp

from envs.core import Env
from envs.spaces import Discrete


@chex.dataclass(frozen=True)
class Params:
    """Gymnasium's constants (SI units); `max_steps` is `TimeLimit`'s `max_episode_steps`."""

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5  # half the pole's length
    force_mag: float = 10.0
    tau: float = 0.02  # seconds per step
    theta_threshold_radians: float = 12 * 2 * math.pi / 360
    x_threshold: float = 2.4
    reset_bound: float = 0.05  # reset draws every state entry from U(-bound, bound)
    max_steps: int = 500


@chex.dataclass(frozen=True)
class State:
    """The cart's and pole's state and the steps taken."""
    x: jax.Array
    x_dot: jax.Array
    theta: jax.Array
    theta_dot: jax.Array
    time: jax.Array  # int32, steps taken in this episode


def observe(state: State) -> jax.Array:
    """`[4] float32` observation of a state."""
    return jnp.stack([state.x, state.x_dot, state.theta, state.theta_dot]).astype(jnp.float32)


def reset(key: jax.Array, params: Params = Params()) -> tuple[jax.Array, State]:
    """Every state entry uniform in (-reset_bound, reset_bound), as Gymnasium's `reset`."""
    x, x_dot, theta, theta_dot = jax.random.uniform(
        key, (4,), jnp.float32, -params.reset_bound, params.reset_bound
    )
    state = State(x=x, x_dot=x_dot, theta=theta, theta_dot=theta_dot, time=jnp.int32(0))
    return observe(state), state


def step(key: jax.Array, state: State, action: jax.Array, params: Params = Params()):
    """One Euler step of 0.02 s; returns `(obs, state, reward, terminated, truncated)`. `key` is unused."""
    del key
    force = jnp.where(action == 1, params.force_mag, -params.force_mag)
    total_mass = params.masscart + params.masspole
    polemass_length = params.masspole * params.length
    cos, sin = jnp.cos(state.theta), jnp.sin(state.theta)
    temp = (force + polemass_length * state.theta_dot**2 * sin) / total_mass
    thetaacc = (params.gravity * sin - cos * temp) / (
        params.length * (4.0 / 3.0 - params.masspole * cos**2 / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * cos / total_mass
    new = State(
        x=state.x + params.tau * state.x_dot,
        x_dot=state.x_dot + params.tau * xacc,
        theta=state.theta + params.tau * state.theta_dot,
        theta_dot=state.theta_dot + params.tau * thetaacc,
        time=state.time + 1,
    )
    terminated = (jnp.abs(new.x) > params.x_threshold) | (jnp.abs(new.theta) > params.theta_threshold_radians)
    truncated = new.time >= params.max_steps
    return observe(new), new, jnp.float32(1.0), terminated, truncated


def make() -> Env:
    """The CartPole-v1 `Env`."""
    return Env(
        env_id="CartPole-v1",
        reset=reset,
        step=step,
        default_params=Params(),
        obs_size=4,
        action_space=Discrete(2),
        time_limit=500,
        reward_threshold=475.0,
        obs_low=(-2.4, -3.0, -0.21, -3.5),
        obs_high=(2.4, 3.0, 0.21, 3.5),
        # Gymnasium's space: twice the termination thresholds for position and angle, velocities unbounded.
        obs_space_low=(-2 * Params.x_threshold, -math.inf, -2 * Params.theta_threshold_radians, -math.inf),
        obs_space_high=(2 * Params.x_threshold, math.inf, 2 * Params.theta_threshold_radians, math.inf),
    )
