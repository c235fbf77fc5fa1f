"""Whole episodes of a policy in lockstep (jit + `lax.scan`, done-masked), optionally replaying given draws.

Outcome codes, as Gymnasium's ending of an episode: 0 landed (the lander fell asleep, +100), 1 crashed (the hull
touched the ground), 2 out of bounds (|x| >= 1 in the observation), 3 truncated (1000 steps without ending).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from envs.lunar_lander import env as E

LANDED, CRASHED, OUT_OF_BOUNDS, TRUNCATED = 0, 1, 2, 3


def outcome(state: E.State, terminated) -> jax.Array:
    """int32 outcome code of an episode that ended in `state` (terminated or truncated)."""
    return jnp.where(~terminated, TRUNCATED,
                     jnp.where(~state.awake, LANDED, jnp.where(state.game_over, CRASHED, OUT_OF_BOUNDS)))


def episode(policy: Callable, heights, force, wind_idx, torque_idx, dispersion, params: E.Params,
            continuous: bool):
    """One episode of `policy(obs) -> action` from explicit draws; `dispersion` `[max_steps + 1, 2]`, row 0 for
    the reset step. Returns (return, length, outcome). Steps after the end are computed but masked out."""
    obs, state = E.reset_from_draws(heights, force, wind_idx, torque_idx, params)

    def body(carry, d):
        obs, state, done, ret, length, code = carry
        obs2, state2, reward, terminated, truncated = E.step_from_draws(state, policy(obs), d, params, continuous)
        ended = ~done & (terminated | truncated)
        ret = ret + jnp.where(done, 0.0, reward)
        length = length + jnp.where(done, 0, 1)
        code = jnp.where(ended, outcome(state2, terminated), code)
        return (obs2, state2, done | terminated | truncated, ret, length, code), None

    init = (obs, state, jnp.bool_(False), jnp.float32(0.0), jnp.int32(0), jnp.int32(TRUNCATED))
    (_, _, _, ret, length, code), _ = jax.lax.scan(body, init, dispersion[1:])
    return ret, length, code
