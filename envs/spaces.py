"""Action spaces of the JAX environments, described as plain frozen dataclasses."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Discrete:
    """`n` actions, numbered 0 .. n-1 (an `int32` scalar per agent)."""

    n: int


@dataclasses.dataclass(frozen=True)
class Box:
    """A continuous action: a `float32 [dim]` vector with every entry in [low, high]."""

    dim: int
    low: float
    high: float
