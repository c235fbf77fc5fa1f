"""Gymnasium's built-in LunarLander controller (`gymnasium.envs.box2d.lunar_lander.heuristic`) in JAX."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _todo(s: jax.Array):
    angle_targ = jnp.clip(s[0] * 0.5 + s[2] * 1.0, -0.4, 0.4)
    hover_targ = 0.55 * jnp.abs(s[0])
    angle_todo = (angle_targ - s[4]) * 0.5 - s[5] * 1.0
    hover_todo = (hover_targ - s[1]) * 0.5 - s[3] * 0.5
    legs = (s[6] != 0.0) | (s[7] != 0.0)
    return jnp.where(legs, 0.0, angle_todo), jnp.where(legs, -s[3] * 0.5, hover_todo)


def discrete(s: jax.Array) -> jax.Array:
    """int32 action 0..3 for observation `s` `[8]`."""
    angle_todo, hover_todo = _todo(s)
    return jnp.where((hover_todo > jnp.abs(angle_todo)) & (hover_todo > 0.05), 2,
                     jnp.where(angle_todo < -0.05, 3, jnp.where(angle_todo > 0.05, 1, 0))).astype(jnp.int32)


def continuous(s: jax.Array) -> jax.Array:
    """`[2]` float32 action for observation `s`."""
    angle_todo, hover_todo = _todo(s)
    return jnp.clip(jnp.stack([hover_todo * 20 - 1, -angle_todo * 20]), -1.0, 1.0).astype(jnp.float32)
