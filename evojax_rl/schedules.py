"""Decay schedules over a run's progress, as optax schedules (count -> value).

A schedule here is evaluated at the generation count and spans `total` generations, so progress = count / total
runs from 0 to 1. Every rate that decays in a run (random-agent probability, mutation rate and sigma, frontier
weight) uses one of these kinds:

| kind          | value at progress p                    | value at the end (p = 1)       |
|---------------|----------------------------------------|--------------------------------|
| `constant`    | init                                   | init                           |
| `linear`      | init * (1 - p)                         | 0                              |
| `exponential` | init * rate ** p  (rate in (0, 1])     | init * rate                    |
| `gaussian`    | init * exp(-p**2 / (2 * rate**2))      | init * exp(-1 / (2 * rate**2)) |

`rate` is the kind's decay parameter: for `exponential` the fraction left at the end, for `gaussian` the standard
deviation sigma, in units of the run's length (the paper's Gaussian decay). `init` and `rate` may be traced
values, so a sweep can vmap over them. optax provides `constant_schedule` and `linear_schedule`, which accept
traced values; its `exponential_decay` branches in Python on `decay_rate`, which a vmapped rate cannot pass, so the
exponential and Gaussian kinds are written in optax's `Schedule` convention here.
"""

from __future__ import annotations

import jax.numpy as jnp
import optax

KINDS = ("constant", "linear", "exponential", "gaussian")


def make_schedule(kind: str, init, rate, total: int) -> optax.Schedule:
    """An optax schedule of `kind` (see the module table) decaying from `init` over `total` generations."""
    total = max(int(total), 1)
    if kind == "constant":
        return optax.constant_schedule(init)
    if kind == "linear":
        return optax.linear_schedule(init, 0.0, total)
    if kind == "exponential":
        return lambda count: init * jnp.power(rate, jnp.minimum(count / total, 1.0))
    if kind == "gaussian":
        return lambda count: init * jnp.exp(-(jnp.minimum(count / total, 1.0) ** 2) / (2.0 * rate**2))
    raise ValueError(f"schedule kind: unknown {kind!r}; allowed: {', '.join(KINDS)}")
