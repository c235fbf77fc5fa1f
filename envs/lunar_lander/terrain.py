"""Gymnasium's LunarLander terrain: 12 random heights, a flat helipad, smoothed by a 3-tap sum times 0.33."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.lunar_lander import geometry as g


def smooth(heights: jax.Array) -> jax.Array:
    """`[12]` raw U(0, H/2) draws -> `[11]` terrain vertex heights (m) at x = 0, 2, ..., 20.

    Samples 3..7 are replaced by the helipad height H/4; vertex i is 0.33 * (h[i-1] + h[i] + h[i+1]) with Python's
    wrap-around h[-1] = h[11], so the pad sits at 0.99 * H/4 = 3.3 m, not at H/4.
    """
    h = heights.astype(jnp.float32)
    pad = jnp.arange(g.CHUNKS + 1)
    h = jnp.where((pad >= 3) & (pad <= 7), jnp.float32(g.HELIPAD_Y), h)
    prev = jnp.concatenate([h[-1:], h[:-2]])
    return 0.33 * (prev + h[:-1] + h[1:])
