"""How the benchmarks time a jitted program: its compilation apart from its calls, and the median of repeated calls
(the machine is shared and noisy, so one call's time says little)."""

from __future__ import annotations

import statistics
import time
from typing import Any, Callable

import jax


def compile_timed(jitted, *args, **kwargs) -> tuple[Any, float]:
    """`jitted.lower(*args, **kwargs).compile()` and the seconds it took (tracing, lowering, XLA compilation)."""
    start = time.perf_counter()
    compiled = jitted.lower(*args, **kwargs).compile()
    return compiled, time.perf_counter() - start


def median_call_seconds(call: Callable[[int], Any], repeats: int) -> tuple[float, Any]:
    """The median wall-clock seconds of `call(r)` for r = 0 .. repeats - 1, each blocked until its outputs are
    ready, and the last call's outputs."""
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(call(r))
        times.append(time.perf_counter() - start)
    return statistics.median(times), out
