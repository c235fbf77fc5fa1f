"""A per-agent branch, and a per-agent while loop, whose expensive part costs only the agents that need it, also
under `jax.vmap`.

Env code is written for one agent and batched with `vmap`, where `lax.cond` turns into a select: both branches run
for every agent. That is ruinous when the expensive branch is rare, as LunarLander's continuous collision is (a
few agents in a thousand per step). `branch(needed, expensive, cheap, operands)` is a real `cond` for one agent;
batched, it runs `cheap` for the whole batch, gathers the agents that need `expensive` into buffers of `width`
lanes, runs `expensive` on each buffer (a `while_loop` over buffers: zero passes when no agent needs it) and
scatters the results back. Per agent the result is the same as the `cond`'s; the buffers only change which lanes
share a vector instruction.

`while_loop` does the same for a loop whose trip count varies per agent (Box2D's position iterations stop when
the agent's constraints are satisfied): batched, `lax.while_loop` runs every agent until the slowest one is done,
so one agent needing 60 iterations makes the whole batch do 60; here the batch runs together for the first few
iterations only, and the agents still running then finish in buffers of their own.

Under a second `vmap` (the runs of a study or sweep, each stepping a batch of lanes) both fold the outer batch
into their lanes and decide on `runs * lanes` lanes (`_lanewise`): left to the outer vmap, their own `cond`s and
loops would be batched per run, both branches running on every lane.

Both trace their functions once per call. `custom_vmap` traces the one-agent version, and the batching rule
would trace the functions again (and a nested `branch` a third time, the LunarLander step's continuous
collision inside `evojax_rl.lanes`'s skip of finished lanes); instead the rule evaluates the jaxprs traced for
the one-agent version (`_Traced`), which also reaches nested calls' caches through their jaxpr equations.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap
from jax.extend.core import jaxpr_as_fun


# Batches of fewer lanes than this run a branch in one pass over all lanes (`branch`'s `below`): on the XLA CPU
# backend a pass of 32 to 256 lanes costs about the same, so one pass beats a cheap pass plus buffers. Measured on
# LunarLander's step, 128 lanes of a trained population after 200 steps (80% in contact), one device: 7.0 ms per
# step buffered, 3.4 ms in one pass (`benchmarks/results_lunar_lander.md`, 2026-12-18).
ONE_PASS_BELOW = 512


def branch(needed: jax.Array, expensive: Callable[[Any], Any], cheap: Callable[[Any], Any], operands: Any,
           width: int | float = 32, below: int = 0, consistent: bool = False, order_by: jax.Array | None = None,
           narrow: int = 0) -> Any:
    """`expensive(operands)` if `needed` (a bool scalar per agent) else `cheap(operands)`.

    Both functions take the operand pytree and return pytrees of the same structure, shapes and dtypes; they must
    not close over traced values (pass those in `operands`: `custom_vmap` allows no closed-over tracers). `width` is
    the lanes per buffer when batched: an int, or a float in (0, 1] for that fraction of the batch (for branches
    that many agents may need). Each pass costs `width` agents of `expensive`.

    `below`: a batch of fewer lanes has no buffers: it runs `cheap` on every lane if no lane needs `expensive`,
    else `expensive` on every lane (a conditional on the whole batch, so only one of them runs), and `cheap`'s
    result kept where `needed` is false. At small batches a pass costs about the same whatever its width, so one
    pass of all lanes is cheaper than a `cheap` pass and buffers. `consistent`: `expensive` gives `cheap`'s result
    too where `needed` is false (a fast path and the general case), so that batch runs `expensive` alone.

    `order_by`: a float32 scalar per agent; batched, the buffers take the agents that need `expensive` in
    ascending order of it (ties and None: in lane order). Agents with similar keys then share a buffer, which
    pays off where `expensive` has branches of its own that cost a whole buffer when any of its agents takes
    them. The results do not depend on it.

    `narrow`: batched, when at most `narrow` lanes need `expensive`, they run in one buffer of `narrow` lanes
    instead of `width` (0: off). `expensive` is then compiled at both widths. A buffer's padding lanes cost the
    arithmetic of real ones, so a wide buffer for a handful of lanes (the last episodes of a queue) costs a
    whole wide pass.
    """
    expensive, cheap = _Traced(expensive), _Traced(cheap)
    order_by = jnp.float32(0.0) if order_by is None else order_by

    @custom_vmap
    def run(needed, order_by, operands):
        return jax.lax.cond(needed, expensive, cheap, operands)

    @run.def_vmap
    def batched(axis_size, in_batched, needed, order_by, operands):
        needed_batched, order_batched, ops_batched = in_batched
        if not needed_batched:
            needed = jnp.broadcast_to(needed, (axis_size,))
        order_by = order_by if order_batched else None  # one key for all: lane order
        return _lanewise(on_lanes, axis_size, (True, None if order_by is None else True, ops_batched),
                         (needed, order_by, operands))

    def on_lanes(lanes, batched, args):
        (needed, order_by, operands), axes = args, _axes(batched[2])
        cheap_all = jax.vmap(cheap, in_axes=(axes,))
        if lanes < below:
            return jax.lax.cond(jnp.any(needed), _whole(jax.vmap(expensive, in_axes=(axes,)), cheap_all, needed,
                                                        consistent), cheap_all, operands)
        carry = cheap_all(operands)

        def in_buffers(lanes_per_pass):
            return lambda: _buffered(operands, batched[2], needed, lanes_per_pass, lanes, carry,
                                     lambda picked, _: jax.vmap(expensive, in_axes=(axes,))(picked), order_by)

        wide = _lanes(width, lanes)
        if not _has_narrow(narrow, wide):
            return in_buffers(wide)()
        return jax.lax.cond(jnp.sum(needed, dtype=jnp.int32) <= narrow, in_buffers(narrow), in_buffers(wide))

    return run(needed, order_by, operands)


def _has_narrow(narrow: int, wide: int) -> bool:
    """Whether a batched `branch` with buffers of `wide` lanes has a `narrow` one too: only one narrower than them
    (0: none). `lanes_run` counts by the same rule."""
    return 0 < narrow < wide


def _whole(expensive_all: Callable, cheap_all: Callable, needed, consistent: bool) -> Callable:
    """`expensive` on every lane of a batch, with `cheap`'s result where not `needed` unless `consistent`."""
    if consistent:
        return expensive_all

    def run(operands):
        return _where_lanes(needed, expensive_all(operands), cheap_all(operands))

    return run


def _where_lanes(mask, new, old):
    """The pytree `new` in the lanes where `mask` (`[lanes]` bool), `old` elsewhere (leaves `[lanes, ...]`)."""
    return jax.tree.map(lambda n, o: jnp.where(mask.reshape(-1, *[1] * (o.ndim - 1)), n, o), new, old)


def lanes_run(count: jax.Array, axis_size: int, width: int | float = 32, narrow: int = 0) -> jax.Array:
    """int32 lanes on which a batched `branch(needed, expensive, ..., width, narrow=narrow)` (no `below`) over
    `axis_size` lanes runs `expensive` when `count` of them need it: whole buffers, padding included. What a lane
    schedule built on `branch` computes, beside what it needed."""
    wide = _lanes(width, axis_size)
    per_pass = jnp.where(count <= narrow, narrow, wide) if _has_narrow(narrow, wide) else wide
    return (-(-count // per_pass) * per_pass).astype(jnp.int32)


def _lanes(width: int | float, axis_size: int) -> int:
    """Lanes per buffer: `width` lanes (int) or that fraction of the batch (float), at least 1, at most all."""
    return min(width if isinstance(width, int) else max(1, int(width * axis_size)), axis_size)


def _buffered(operands, operand_axes, needed, lanes_per_pass: int, axis_size: int, carry, run_buffer,
              order_by: jax.Array | None = None):
    """Runs `run_buffer(picked operands, picked carry)` on buffers of `lanes_per_pass` of the lanes where `needed`
    (a `while_loop` over buffers: zero passes when none is) and writes the results into `carry` (batched leaves
    `[axis_size, ...]`), taking the lanes in lane order or in ascending `order_by` (`[axis_size]`). A buffer's
    padding repeats its last lane and writes out of bounds (dropped). Not a lane that is not needed: it may sit on
    an expensive path of its own (a lane held near the ground by `evojax_rl.lanes.held`) and make a whole buffer
    take it. The last in key order is the one least likely to take the expensive paths nested in `run_buffer`,
    whose buffers would count each copy: with copies of the first, nearest the ground, a random LunarLander
    population's evaluation ran 15-20% more passes of continuous collision (1,630 against 1,418)."""
    count = jnp.sum(needed, dtype=jnp.int32)
    if order_by is None:
        order = jnp.nonzero(needed, size=axis_size + lanes_per_pass, fill_value=0)[0].astype(jnp.int32)
    else:
        # Finite keys, so that every needed lane sorts before the lanes that are not (a NaN would sort last).
        keys = jnp.where(needed, jnp.nan_to_num(order_by.astype(jnp.float32)), jnp.inf)
        order = jnp.concatenate([jnp.argsort(keys, stable=True).astype(jnp.int32),
                                 jnp.zeros((lanes_per_pass,), jnp.int32)])

    def one_pass(state):
        start, carry = state
        real = start + jnp.arange(lanes_per_pass, dtype=jnp.int32) < count
        last = order[jnp.minimum(count, start + lanes_per_pass) - 1]
        lanes = jnp.where(real, jax.lax.dynamic_slice(order, (start,), (lanes_per_pass,)), last)
        picked = jax.tree.map(lambda x, b: x[lanes] if b else x, operands, operand_axes)
        result = run_buffer(picked, jax.tree.map(lambda x: x[lanes], carry))
        target = jnp.where(real, lanes, axis_size)
        return start + lanes_per_pass, jax.tree.map(lambda o, r: o.at[target].set(r, mode="drop"), carry, result)

    return jax.lax.while_loop(lambda s: s[0] < count, one_pass, (jnp.int32(0), carry))[1]


def while_loop(cond: Callable[[Any, Any], jax.Array], body: Callable[[Any, Any], Any], operands: Any, init: Any,
               together: int = 2, width: int | float = 32) -> Any:
    """`lax.while_loop(lambda c: cond(operands, c), lambda c: body(operands, c), init)` per agent.

    `operands` are loop constants; like `branch`'s functions, `cond` and `body` must not close over traced values.
    Batched, every agent is iterated in lockstep (finished ones masked) for at most `together` iterations; the
    agents still running then go on in buffers of `width` lanes (an int, or a fraction of the batch), each buffer
    until its own slowest agent is done. Every agent gets exactly the iterations its own loop would.
    """
    cond, body = _Traced(cond), _Traced(body)

    @custom_vmap
    def run(operands, init):
        return jax.lax.while_loop(lambda c: cond(operands, c), lambda c: body(operands, c), init)

    @run.def_vmap
    def batched(axis_size, in_batched, operands, init):
        ops_batched, init_batched = in_batched
        carry = jax.tree.map(lambda x, b: x if b else jnp.broadcast_to(x, (axis_size, *jnp.shape(x))), init,
                             init_batched)
        return _lanewise(on_lanes, axis_size, (ops_batched, jax.tree.map(lambda _: True, carry)), (operands, carry))

    def on_lanes(lanes, batched, args):
        (operands, carry), axes = args, _axes(batched[0])
        conds = jax.vmap(cond, in_axes=(axes, 0))
        bodies = jax.vmap(body, in_axes=(axes, 0))

        def lockstep(state):
            n, carry = state
            running = conds(operands, carry)
            return n + 1, _where_lanes(running, bodies(operands, carry), carry)

        _, carry = jax.lax.while_loop(lambda s: (s[0] < together) & jnp.any(conds(operands, s[1])), lockstep,
                                      (jnp.int32(0), carry))

        def finish(picked_ops, picked):
            return jax.vmap(lambda o, c: jax.lax.while_loop(lambda x: cond(o, x), lambda x: body(o, x), c),
                            in_axes=(axes, 0))(picked_ops, picked)

        return _buffered(operands, batched[0], conds(operands, carry), _lanes(width, lanes), lanes, carry, finish)

    return run(operands, init)


def _axes(batched):
    """`vmap` in_axes for a pytree of per-leaf flags: 0 where the leaf has a lane axis, None where not."""
    return jax.tree.map(lambda b: 0 if b else None, batched)


def _lanewise(fn: Callable[[int, Any, Any], Any], lanes: int, batched: Any, args: Any):
    """`fn(lanes, batched, args)` for a batch of `lanes` lanes, and `(its result, all leaves batched)`: the
    return of a `custom_vmap` rule. `args` leaves have a leading lane axis where `batched` (a pytree of bools of
    `args`' structure) is true; `fn` returns leaves `[lanes, ...]`.

    Under another `jax.vmap` (the runs of a study or sweep, each a batch of lanes) the outer batch is folded into
    the lanes: `fn` runs once on `outer * lanes` lanes. Otherwise the outer vmap would batch `fn`'s own control
    flow per run, where a batched `lax.cond` runs both branches on every lane and a batched `while_loop` runs every
    run's buffers in lockstep (measured: 4 runs of 256 lanes vmapped took 6x their time one after another).
    """

    @custom_vmap
    def call(args):
        return fn(lanes, batched, args)

    @call.def_vmap
    def folded(outer, in_batched, args):
        def fold(x, lane, run):  # [outer?, lanes?, ...] -> [outer * lanes, ...] where either axis is there
            if not (lane or run):
                return x
            if not lane:
                x = jnp.broadcast_to(x[:, None], (outer, lanes, *x.shape[1:]))
            elif not run:
                x = jnp.broadcast_to(x[None], (outer, *x.shape))
            return x.reshape(outer * lanes, *x.shape[2:])

        flat = jax.tree.map(fold, args, batched, in_batched[0])
        out, _ = _lanewise(fn, outer * lanes, jax.tree.map(lambda a, b: a or b, batched, in_batched[0]), flat)
        out = jax.tree.map(lambda y: y.reshape(outer, lanes, *y.shape[1:]), out)
        return out, jax.tree.map(lambda _: True, out)

    out = call(args)
    return out, jax.tree.map(lambda _: True, out)


class _Traced:
    """`fn` traced once per argument shapes: calls evaluate the jaxpr of the first call with those shapes.

    A call under `vmap` sees one agent's shapes, the same as the one-agent trace, so the batching rules of
    `branch` and `while_loop` re-bind the recorded primitives instead of running the Python function again.
    """

    def __init__(self, fn: Callable):
        self.fn, self.jaxprs = fn, {}

    def __call__(self, *args):
        leaves, tree = jax.tree.flatten(args)
        shapes = (tree, tuple(jax.typeof(x) for x in leaves))
        if shapes not in self.jaxprs:
            jaxpr, out = jax.make_jaxpr(self.fn, return_shape=True)(*args)
            self.jaxprs[shapes] = jaxpr_as_fun(jaxpr), jax.tree.structure(out)
        fn, out_tree = self.jaxprs[shapes]
        return jax.tree.unflatten(out_tree, fn(*leaves))
