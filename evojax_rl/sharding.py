"""Placing a run on several devices: the population axis is sharded, everything else replicated.

On a CPU, XLA runs one device's loop on about one core, so the CLI exposes one CPU device per core
(`--xla_force_host_platform_device_count`) and the population is split over them; on GPUs/TPUs the same mesh spans
the accelerators. Several processes run the same program after `jax.distributed.initialize()` (`evojax_rl.hosts`),
and `jax.devices()` then lists every process's devices: the mesh spans them all, each process computes its own
devices' share, and values that every process needs whole are placed (`place`) or gathered (`to_host`) here.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

POP_AXIS = "pop"  # the mesh axis the population (or a batch of runs) is split over


def default_mesh(pop_size: int) -> Optional[Mesh]:
    """A 1-D mesh over the most devices whose count divides `pop_size`; None when that is one device.

    Raises a ValueError where the devices do not divide `pop_size` in a run of several processes: every process
    must take part, and without a mesh each would run the whole population by itself.
    """
    devices = jax.devices()
    if jax.process_count() > 1 and pop_size % len(devices):
        raise ValueError(f"pop: {pop_size} is not allowed; allowed: a multiple of the {len(devices)} devices of "
                         f"the run's {jax.process_count()} processes")
    count = max(n for n in range(1, len(devices) + 1) if pop_size % n == 0)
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


def _identity(tree):
    return tree


def place(tree, shardings):
    """`tree` laid out by `shardings` (a matching pytree, or a prefix of it), each device keeping its part.

    Every process of a run holds the whole of `tree`, the same everywhere (computed from the same seed, or loaded
    from the same file). `jax.device_put` cannot put PRNG keys onto another process's devices; an identity
    program with these output shardings can, on one process as on several. Its leaves are numpy arrays or
    uncommitted jax arrays (a jit's or an op's results), not arrays committed to a device by `jax.device_put`,
    which jit refuses as on incompatible devices.
    """
    return jax.jit(_identity, out_shardings=shardings)(tree)


def to_host(x: jax.Array) -> np.ndarray:
    """The whole of `x` as a numpy array. Where `x` is split over devices of several processes, its shards are
    gathered, so then every process must call this, in the same order (it is a collective)."""
    return np.asarray(x) if x.is_fully_addressable else multihost_utils.process_allgather(x, tiled=True)
