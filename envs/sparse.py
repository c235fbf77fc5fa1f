"""A per-agent branch whose expensive side costs only the agents that take it, also under `jax.vmap`.

Env code is written for one agent and batched with `vmap`, where `lax.cond` turns into a select: both branches run
for every agent. That is ruinous when the expensive branch is rare, as LunarLander's continuous collision is (a
few agents in a thousand per step). `branch(needed, expensive, cheap, operands)` is a real `cond` for one agent;
batched, it runs `cheap` for the whole batch, gathers the agents that need `expensive` into buffers of `width`
lanes, runs `expensive` on each buffer (a `while_loop` over buffers: zero passes when no agent needs it) and
scatters the results back. Per agent the result is the same as the `cond`'s; the buffers only change which lanes
share a vector instruction.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap


def branch(needed: jax.Array, expensive: Callable[[Any], Any], cheap: Callable[[Any], Any], operands: Any,
           width: int | float = 32) -> Any:
    """`expensive(operands)` if `needed` (a bool scalar per agent) else `cheap(operands)`.

    Both functions take the operand pytree and return pytrees of the same structure, shapes and dtypes; they must
    not close over traced values (pass those in `operands`: `custom_vmap` allows no closed-over tracers). `width` is
    the lanes per buffer when batched: an int, or a float in (0, 1] for that fraction of the batch (for branches
    that many agents may need). Each pass costs `width` agents of `expensive`.
    """

    @custom_vmap
    def run(needed, operands):
        return jax.lax.cond(needed, expensive, cheap, operands)

    @run.def_vmap
    def batched(axis_size, in_batched, needed, operands):
        needed_batched, ops_batched = in_batched
        if not needed_batched:
            needed = jnp.broadcast_to(needed, (axis_size,))
        axes = jax.tree.map(lambda b: 0 if b else None, ops_batched)
        out = jax.vmap(cheap, in_axes=(axes,))(operands)
        lanes_per_pass = min(width if isinstance(width, int) else max(1, int(width * axis_size)), axis_size)
        count = jnp.sum(needed, dtype=jnp.int32)
        # Lane ids of the agents that need it, in lane order, padded so every pass can slice a full buffer.
        order = jnp.nonzero(needed, size=axis_size + lanes_per_pass, fill_value=0)[0].astype(jnp.int32)

        def one_pass(carry):
            start, out = carry
            lanes = jax.lax.dynamic_slice(order, (start,), (lanes_per_pass,))
            real = start + jnp.arange(lanes_per_pass, dtype=jnp.int32) < count
            picked = jax.tree.map(lambda x, b: x[lanes] if b else x, operands, ops_batched)
            result = jax.vmap(expensive, in_axes=(axes,))(picked)
            target = jnp.where(real, lanes, axis_size)  # padding lanes write out of bounds: dropped
            out = jax.tree.map(lambda o, r: o.at[target].set(r, mode="drop"), out, result)
            return start + lanes_per_pass, out

        _, out = jax.lax.while_loop(lambda c: c[0] < count, one_pass, (jnp.int32(0), out))
        return out, jax.tree.map(lambda _: True, out)

    return run(needed, operands)
