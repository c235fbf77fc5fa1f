"""`envs.sparse.branch`: batched, it must give every agent exactly what its own `cond` would."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import sparse


def expensive(ops):
    x, scale = ops
    # NaN for the agents that do not need it (x < 0.5): a padding lane that leaked into the result would show.
    return {"y": jnp.sqrt(x - 0.5) * scale, "n": jnp.int32(1)}


def cheap(ops):
    x, _ = ops
    return {"y": -x, "n": jnp.int32(0)}


def per_agent(x, scale):
    return [jax.lax.cond(xi >= 0.5, expensive, cheap, (xi, scale)) for xi in x]


@pytest.mark.parametrize("width", [1, 3, 32, 0.25, 1.0])
def test_batched_equals_cond_per_agent(width):
    x = jax.random.uniform(jax.random.PRNGKey(0), (37,))
    scale = jnp.float32(3.0)  # an unbatched operand
    out = jax.jit(jax.vmap(lambda xi, s: sparse.branch(xi >= 0.5, expensive, cheap, (xi, s), width=width),
                           in_axes=(0, None)))(x, scale)
    ref = per_agent(x, scale)
    np.testing.assert_array_equal(out["y"], np.array([r["y"] for r in ref]))
    np.testing.assert_array_equal(out["n"], np.array([r["n"] for r in ref]))
    assert not np.isnan(np.asarray(out["y"])).any()


@pytest.mark.parametrize("hi", [0.55, 1.0])
def test_a_narrow_buffer_equals_cond_per_agent(hi):
    """With `narrow`, a few agents needing `expensive` (hi 0.55: 3 of 37) run in one narrow buffer, many (hi 1.0)
    in wide ones; either way every agent gets its own `cond`'s result, and no padding lane leaks into it."""
    x = jnp.linspace(0.0, hi, 37)
    out = jax.jit(jax.vmap(lambda xi: sparse.branch(xi >= 0.5, expensive, cheap, (xi, 3.0), width=16,
                                                    narrow=4)))(x)
    ref = per_agent(x, jnp.float32(3.0))
    np.testing.assert_array_equal(out["y"], np.array([r["y"] for r in ref]))
    np.testing.assert_array_equal(out["n"], np.array([r["n"] for r in ref]))
    assert not np.isnan(np.asarray(out["y"])).any()


@pytest.mark.parametrize("width", [3, 0.25])
def test_order_by_changes_no_result(width):
    """Buffers filled by a key, NaN and infinite keys included, still give every agent its own `cond`'s result."""
    x = jax.random.uniform(jax.random.PRNGKey(5), (37,))
    odd = np.flatnonzero(np.asarray(x) >= 0.5)[:3]  # agents that need `expensive` get the odd keys
    key = jax.random.normal(jax.random.PRNGKey(6), (37,)).at[odd].set(jnp.array([jnp.nan, jnp.inf, -jnp.inf]))
    out = jax.jit(jax.vmap(lambda xi, k: sparse.branch(xi >= 0.5, expensive, cheap, (xi, 2.0), width=width,
                                                       order_by=k)))(x, key)
    ref = per_agent(x, jnp.float32(2.0))
    np.testing.assert_array_equal(out["y"], np.array([r["y"] for r in ref]))
    np.testing.assert_array_equal(out["n"], np.array([r["n"] for r in ref]))


@pytest.mark.parametrize("ordered, grouped", [(False, [0, 1, 2, 3, 4, 5, 6, 7]), (True, [2, 6, 7, 3])])
def test_order_by_fills_the_buffers_in_key_order(ordered, grouped):
    """Every agent runs the outer `expensive`, in buffers of 4, which holds a branch that runs on a whole buffer
    (`below`) when any of its agents needs it: such a buffer gives `abs(x)` to all its agents, the others `-x`.
    In lane order agents 2 and 6 (x >= 0.5) fall one in each buffer; ordered by -x they share the first with the two
    next largest x (7 and 3), and the other buffer runs the cheap function alone."""
    x = jnp.array([0.1, 0.2, 0.9, 0.4, 0.05, 0.15, 0.8, 0.45])

    def outer(xi):
        return sparse.branch(xi >= 0.5, jnp.abs, lambda o: -o, xi, below=100, consistent=True)

    out = jax.jit(jax.vmap(lambda xi: sparse.branch(jnp.bool_(True), outer, lambda o: o, xi, width=4,
                                                    order_by=-xi if ordered else None)))(x)
    want = np.where(np.isin(np.arange(8), grouped), np.asarray(x), -np.asarray(x))
    np.testing.assert_array_equal(np.asarray(out), want)


@pytest.mark.parametrize("ordered", [False, True])
def test_a_buffers_padding_repeats_one_of_its_own_lanes(ordered):
    """Agents 1-3 need the outer `expensive`, in a buffer of 4, which holds a branch that runs on the whole buffer
    when any lane of it has x >= 0.5. Agent 0 (x = 0.9) does not need the outer one: were it the buffer's padding,
    agents 1-3 would get `abs(x)` instead of `-x`."""
    x = jnp.array([0.9, 0.1, 0.2, 0.3])
    need = jnp.array([False, True, True, True])

    def outer(xi):
        return sparse.branch(xi >= 0.5, jnp.abs, lambda o: -o, xi, below=100, consistent=True)

    out = jax.jit(jax.vmap(lambda xi, n: sparse.branch(n, outer, lambda o: o, xi, width=4,
                                                       order_by=-xi if ordered else None)))(x, need)
    np.testing.assert_array_equal(np.asarray(out), np.where(np.asarray(need), -np.asarray(x), np.asarray(x)))


@pytest.mark.parametrize("size, lo, hi, consistent, want", [
    (8, 0.0, 1.0, False, "cond"), (8, 0.0, 1.0, True, "expensive"), (8, -1.0, 0.25, True, "cheap"),
    (37, 0.0, 1.0, True, "cond")])
def test_below_runs_a_small_batch_in_one_pass(size, lo, hi, consistent, want):
    """With `below`, a batch of fewer lanes runs `expensive` on every lane if any needs it (else `cheap`), and
    keeps `cheap`'s result where it is not needed unless the pair is `consistent` (then it trusts `expensive`).
    The two functions here disagree where `expensive` is not needed, which shows which ran; a batch of `below`
    lanes or more takes the buffers and gives each agent its own `cond`'s result."""
    x = jnp.linspace(lo, hi, size)  # hi < 0.5: no lane needs `expensive`
    out = jax.jit(jax.vmap(lambda xi: sparse.branch(xi >= 0.5, lambda o: jnp.abs(o), lambda o: -o, xi, width=4,
                                                    below=16, consistent=consistent)))(x)
    x = np.asarray(x)
    expected = {"cond": np.where(x >= 0.5, x, -x), "expensive": np.abs(x), "cheap": -x}[want]
    np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("runs, lanes, want", [(2, 10, "cond"), (1, 10, "expensive")])
def test_an_outer_vmap_folds_its_runs_into_the_lanes(runs, lanes, want):
    """Under a second vmap (the runs of a study, each a batch of lanes), the branch sees `runs * lanes` lanes: 2 x
    10 lanes are not below 16 and take the buffers (each agent its own `cond`), where each run's 10 lanes alone
    would run in one pass (`expensive` on every lane, the pair being `consistent`). Unvmapped by the outer batch,
    a batched `lax.cond` would run both functions on every lane."""
    x = jnp.linspace(0.0, 1.0, runs * lanes).reshape(lanes, runs).T  # every run has lanes on both sides of 0.5
    run = jax.vmap(jax.vmap(lambda xi: sparse.branch(xi >= 0.5, lambda o: jnp.abs(o), lambda o: -o, xi, width=4,
                                                     below=16, consistent=True)))
    x_np = np.asarray(x)
    expected = {"cond": np.where(x_np >= 0.5, x_np, -x_np), "expensive": np.abs(x_np)}[want]
    np.testing.assert_array_equal(np.asarray(jax.jit(run)(x)), expected)


def test_an_outer_vmap_of_unbatched_operands_matches_each_agents_cond():
    """Operands batched over the runs only (one scale per run), over the lanes only, and over neither."""
    x = jax.random.uniform(jax.random.PRNGKey(3), (3, 13))
    scale, offset = jnp.array([1.0, 2.0, 3.0]), jnp.float32(0.25)

    def one(xi, s, o):
        return sparse.branch(xi >= 0.5, lambda ops: {"y": jnp.sqrt(ops[0] - 0.5) * ops[1] + ops[2]},
                             lambda ops: {"y": -ops[0] + ops[2]}, (xi, s, o), width=4)

    out = jax.jit(jax.vmap(jax.vmap(one, in_axes=(0, None, None)), in_axes=(0, 0, None)))(x, scale, offset)
    x_np, s_np = np.asarray(x), np.asarray(scale)[:, None]
    with np.errstate(invalid="ignore"):
        want = np.where(x_np >= 0.5, np.sqrt(x_np - np.float32(0.5)) * s_np, -x_np) + np.float32(0.25)
    np.testing.assert_allclose(np.asarray(out["y"]), want, rtol=1e-6)


@pytest.mark.parametrize("needed", [True, False])
def test_all_or_none_needed(needed):
    x = jnp.linspace(0.6, 1.0, 10)
    out = jax.vmap(lambda xi: sparse.branch(jnp.bool_(needed), expensive, cheap, (xi, 1.0)))(x)
    want = np.sqrt(np.asarray(x) - 0.5) if needed else -np.asarray(x)
    np.testing.assert_allclose(out["y"], want, rtol=1e-6)


def test_unbatched_call_is_a_cond():
    out = jax.jit(lambda x: sparse.branch(x >= 0.5, expensive, cheap, (x, 2.0)))(jnp.float32(0.75))
    assert float(out["y"]) == pytest.approx(2.0 * 0.5)
    assert int(out["n"]) == 1


def test_nested_vmap_and_scan():
    """Inside a scanned step, under two vmaps (seeds x agents), as rollouts use it."""
    x = jax.random.uniform(jax.random.PRNGKey(1), (3, 20))

    def step(carry, _):
        new = sparse.branch(carry >= 0.5, lambda c: c * 0.9, lambda c: c + 0.2, carry, width=4)
        return new, new

    run = jax.jit(jax.vmap(jax.vmap(lambda x0: jax.lax.scan(step, x0, None, length=6)[1])))
    out = np.asarray(run(x))
    ref = np.empty_like(out)
    for i in range(3):
        for j in range(20):
            c = np.float32(x[i, j])
            for t in range(6):
                c = np.float32(c * np.float32(0.9)) if c >= 0.5 else np.float32(c + np.float32(0.2))
                ref[i, j, t] = c
    np.testing.assert_allclose(out, ref, rtol=1e-6)


def _halvings(ops, carry):
    """One halving of x, counted (looped while x is above the limit: a per-agent trip count of 0 to ~18)."""
    del ops
    x, n = carry
    return x * 0.5, n + 1


def _above(ops, carry):
    return carry[0] >= ops


@pytest.mark.parametrize("together,width", [(0, 1), (2, 3), (2, 0.25), (50, 32)])
def test_while_loop_batched_equals_each_agents_loop(together, width):
    x = jnp.exp(jax.random.uniform(jax.random.PRNGKey(2), (41,), minval=-1.0, maxval=12.0))
    limit = jnp.float32(1.0)  # an unbatched operand
    run = jax.jit(jax.vmap(lambda xi, lim: sparse.while_loop(_above, _halvings, lim, (xi, jnp.int32(0)),
                                                             together=together, width=width),
                           in_axes=(0, None)))
    out_x, out_n = run(x, limit)
    for xi, ox, on in zip(np.asarray(x), np.asarray(out_x), np.asarray(out_n)):
        ref_x, ref_n = jax.lax.while_loop(lambda c: _above(limit, c), lambda c: _halvings(limit, c),
                                          (jnp.float32(xi), jnp.int32(0)))
        assert ox == ref_x and on == ref_n
    assert np.asarray(out_n).max() > 10 and np.asarray(out_n).min() == 0  # stragglers and agents with no iteration


def test_while_loop_under_an_outer_vmap_equals_each_agents_loop():
    x = jnp.exp(jax.random.uniform(jax.random.PRNGKey(4), (3, 17), minval=-1.0, maxval=12.0))
    limits = jnp.array([1.0, 4.0, 0.5])  # one per run
    run = jax.jit(jax.vmap(jax.vmap(lambda xi, lim: sparse.while_loop(_above, _halvings, lim, (xi, jnp.int32(0)),
                                                                      together=2, width=5), in_axes=(0, None))))
    out_x, out_n = run(x, limits)
    for r in range(3):
        for xi, ox, on in zip(np.asarray(x[r]), np.asarray(out_x[r]), np.asarray(out_n[r])):
            ref_x, ref_n = jax.lax.while_loop(lambda c: _above(limits[r], c), lambda c: _halvings(limits[r], c),
                                              (jnp.float32(xi), jnp.int32(0)))
            assert ox == ref_x and on == ref_n


def test_while_loop_unbatched_is_a_while_loop():
    out = jax.jit(lambda x: sparse.while_loop(_above, _halvings, jnp.float32(1.0), (x, jnp.int32(0))))(
        jnp.float32(100.0))
    assert int(out[1]) == 7 and float(out[0]) == pytest.approx(100.0 / 128)


def test_functions_are_traced_once_also_when_nested():
    """The batching rules evaluate the one-agent jaxprs: each function's Python body runs once per call, also for
    a branch nested in another branch's function (the LunarLander step inside `lanes`' skip of finished lanes)."""
    calls = {"inner": 0, "outer": 0, "body": 0}

    def inner(x):
        calls["inner"] += 1
        return x * 2.0

    def body(_, c):
        calls["body"] += 1
        return c + 1.0

    def outer(x):
        calls["outer"] += 1
        y = sparse.branch(x > 0.5, inner, lambda v: v, x)
        return sparse.while_loop(lambda _, c: c < 3.0, body, (), y)

    x = jnp.linspace(0.0, 1.0, 8)
    got = jax.jit(jax.vmap(lambda v: sparse.branch(v > 0.2, outer, lambda u: -u, v)))(x)
    want = jax.vmap(lambda v: jnp.where(v > 0.2, jax.lax.while_loop(lambda c: c < 3.0, lambda c: c + 1.0,
                                                                     jnp.where(v > 0.5, v * 2.0, v)), -v))(x)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    assert calls == {"inner": 1, "outer": 1, "body": 1}


@pytest.mark.parametrize("size, lo, width, narrow", [(37, 0.0, 4, 0), (37, 0.0, 0.25, 0), (37, -0.45, 4, 0),
                                                      (37, 2.0, 4, 0), (8, 0.0, 4, 0), (37, -0.45, 16, 8),
                                                      (37, 0.0, 16, 8), (37, -0.45, 16, 32)])
def test_lanes_run_counts_the_lanes_expensive_runs_on(size, lo, width, narrow):
    """`lanes_run` gives the lanes on which the batched branch evaluates `expensive`, counted here by a callback
    that runs once per lane (the buffers' padding lanes included): with `narrow`, one buffer of `narrow` lanes
    where few need it (lo -0.45: 4 of 37), buffers of `width` where more do (lo 0.0: 18), and no narrow buffer
    wider than `width`."""
    x = jnp.linspace(lo, 1.0 + lo, size)  # lo 0.0: half the lanes need it; -0.45: a few; 2.0: all
    calls = []

    def counted(o):
        jax.debug.callback(lambda _: calls.append(1), o)
        return jnp.abs(o)

    jax.block_until_ready(jax.jit(jax.vmap(lambda xi: sparse.branch(xi >= 0.5, counted, lambda o: -o, xi,
                                                                    width=width, narrow=narrow)))(x))
    needed = int(jnp.sum(x >= 0.5))
    assert 0 < needed and len(calls) == int(sparse.lanes_run(jnp.int32(needed), size, width, narrow)) >= needed
    if 0 < narrow < width:
        assert len(calls) == (narrow if needed <= narrow else -(-needed // width) * width)
