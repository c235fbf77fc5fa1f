"""Intermediate values that the compiled solver computes once and stores, instead of recomputing them.

XLA's CPU backend fuses a chain of cheap elementwise ops into every consumer of its result, duplicating the
chain (it has no multi-output fusion there). A Gauss-Seidel sweep is one long chain in which each impulse feeds
several velocities and the next constraint, so the lander's velocity iteration compiled to about ten times
Box2D's arithmetic. XLA never duplicates a division (an "expensive" op to its fusion heuristics): dividing a
value by a runtime 1.0, which is exact in IEEE arithmetic for every float, makes XLA store that value once
and lets its consumers read it. The results are the same numbers, only computed once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def runtime_one(n) -> jax.Array:
    """float32 1.0 that XLA cannot constant-fold: n / n of `n` (clamped to >= 1 first) behind an optimization
    barrier.

    The barrier matters whenever `n` is a constant of the compiled program, as the default iteration counts are
    when the env params are closed over (the GA's evaluation): XLA then folded n / n to 1, dropped every `store`,
    and duplicated the chains again. Measured on a trained LunarLander population, 1024 agents x 4 episodes over
    2 devices: 59k real env-steps/s without the barrier, 132k with it (as fast as with traced params).
    """
    n = jax.lax.optimization_barrier(jnp.maximum(jnp.asarray(n, jnp.float32), 1.0))
    return n / n


def store(values, one: jax.Array):
    """`values` (a pytree of float arrays) unchanged, marked to be computed once: each leaf divided by `one`,
    a `runtime_one`."""
    return jax.tree.map(lambda v: v / one, values)
