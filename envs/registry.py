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
    """The `Env` for a Gymnasium id, or a Brax task's `brax:NAME` (`envs.brax_bridge`); raises `ValueError` naming
    the allowed ids for an unknown one."""
    from envs import brax_bridge  # its Brax import happens only for a brax: id

    if env_id.startswith(brax_bridge.PREFIX):
        return brax_bridge.make(env_id)
    if env_id not in _FACTORIES:
        raise ValueError(f"env_id: unknown environment {env_id!r}; allowed: {', '.join(registered())}, or "
                         f"{brax_bridge.PREFIX}NAME for a Brax task")
    return _FACTORIES[env_id]()
