"""Gymnasium-id -> `Env` table: `make(env_id)` and `registered()`."""

from __future__ import annotations

from typing import Callable

from envs.core import Env

_FACTORIES: dict[str, Callable[[], Env]] = {}


def register(env_id: str, factory: Callable[[], Env]) -> None:
    """Adds a task under its Gymnasium id; `factory()` builds its `Env`."""
    _FACTORIES[env_id] = factory


def registered() -> list[str]:
    """The ids `make` accepts, sorted."""
    return sorted(_FACTORIES)


def make(env_id: str) -> Env:
    """The `Env` for a Gymnasium id; raises `ValueError` naming the allowed ids for an unknown one."""
    if env_id not in _FACTORIES:
        raise ValueError(f"env_id: unknown environment {env_id!r}; allowed: {', '.join(registered())}")
    return _FACTORIES[env_id]()
