"""Frontier-based exploration fitness for sparse rewards (the paper's III-C / IV-C).

The frontier is, per observation dimension, the lowest and highest value any agent has reached in any earlier
generation (`GAState.frontier_low/high`, `[obs_size]`). An agent's bonus is how far beyond that frontier its own
rollout went, summed over dimensions, each normalised by the dimension's scale:

    bonus_i = sum_d (max(0, max_i,d - high_d) + max(0, low_d - min_i,d)) / scale_d

Before any generation the frontier is empty (±inf): the first population earns no bonus and sets it. After each
generation the frontier moves out to the population's extremes, so it only ever widens.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def bonus(obs_min: jax.Array, obs_max: jax.Array, low: jax.Array, high: jax.Array, scale: jax.Array) -> jax.Array:
    """`float32 [pop]` bonus of agents with extremes `obs_min/obs_max [pop, O]` against the frontier `low/high [O]`."""
    beyond_high = jnp.where(jnp.isfinite(high), jnp.maximum(obs_max - high, 0.0), 0.0)
    beyond_low = jnp.where(jnp.isfinite(low), jnp.maximum(low - obs_min, 0.0), 0.0)
    return jnp.sum((beyond_high + beyond_low) / scale, axis=-1)


def advance(obs_min: jax.Array, obs_max: jax.Array, low: jax.Array, high: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The frontier `(low, high)` widened to the population's extremes."""
    return jnp.minimum(low, jnp.min(obs_min, axis=0)), jnp.maximum(high, jnp.max(obs_max, axis=0))
