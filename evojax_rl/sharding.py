"""Placing a run on several devices: the population axis is sharded, everything else replicated.

On a CPU, XLA runs one device's loop on about one core, so the CLI exposes one CPU device per core
(`--xla_force_host_platform_device_count`) and the population is split over them; on GPUs/TPUs the same mesh spans
the accelerators. Several hosts run the same program after `jax.distributed.initialize()`, and `jax.devices()`
then lists every host's devices.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

POP_AXIS = "pop"  # the mesh axis the population (or a batch of runs) is split over


def default_mesh(pop_size: int) -> Optional[Mesh]:
    """A 1-D mesh over the most devices whose count divides `pop_size`; None when that is one device."""
    count = max(n for n in range(1, len(jax.devices()) + 1) if pop_size % n == 0)
    return None if count < 2 else mesh_over(count)


def mesh_over(count: int) -> Mesh:
    """A 1-D mesh (axis "pop") over the first `count` devices."""
    return Mesh(np.array(jax.devices()[:count]), (POP_AXIS,))


def pad_rows(tree, multiple: int):
    """Pads every leaf of `tree` (all `[n, ...]`) to a multiple of `multiple` rows by repeating its last row, so
    the rows split evenly over that many devices. Returns (padded tree, rows added)."""
    n = jax.tree.leaves(tree)[0].shape[0]
    pad = -n % multiple
    if not pad:
        return tree, 0
    return jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]), tree), pad


def state_shardings(state, pop_size: int, mesh: Mesh):
    """Shardings for a GAState-like pytree: leaves whose first axis is the population are split, the rest
    replicated."""
    split, replicated = NamedSharding(mesh, PartitionSpec(POP_AXIS)), NamedSharding(mesh, PartitionSpec())
    return jax.tree.map(lambda x: split if x.ndim and x.shape[0] == pop_size else replicated, state)


def replicated(tree, mesh: Mesh):
    """The replicated sharding for every leaf of `tree`."""
    return jax.tree.map(lambda _: NamedSharding(mesh, PartitionSpec()), tree)
