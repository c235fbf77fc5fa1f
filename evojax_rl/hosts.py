"""Joining several processes into one run, on JAX's own machinery (`jax.distributed`).

Every process runs the same program: the same `evolve` call with the same settings and seed. After `initialize`,
`jax.devices()` lists the devices of every process, the population mesh (`sharding.default_mesh`) spans them all,
each process evaluates the share of the population on its own devices, and the GA's `tell` gathers the fitness
over all of them. Values every process computes alike (the initial population, the keys) stay in step without
being sent; the generation's results reach each process through XLA's collectives. On CPUs those go over TCP
(gloo), so one machine runs a multi-process run with processes on 127.0.0.1.
"""

from __future__ import annotations

import itertools
import os
from typing import Optional

import jax
import numpy as np
from jax.experimental import multihost_utils

_BARRIERS = itertools.count()  # every process passes the same barriers in the same order, so their ids agree


def initialize(coordinator: Optional[str] = None, num_processes: Optional[int] = None,
               process_id: Optional[int] = None) -> bool:
    """Joins this process to a run of `num_processes` processes as process `process_id` (0 to N-1), coordinated
    at `coordinator` ("HOST:PORT" of process 0, which listens there). Returns whether it joined.

    With all three None and no `JAX_COORDINATOR_ADDRESS` in the environment it does nothing: a one-process run.
    Otherwise what is None is left to `jax.distributed.initialize`, which reads the coordinator from
    `JAX_COORDINATOR_ADDRESS` and detects the count and id in Slurm, Open MPI, Kubernetes or Cloud TPU jobs, and
    raises where it cannot (jax 0.10 reads no variable for those two). It must run before anything uses jax (a
    computation, `jax.devices()`), else jax raises a RuntimeError: the backends are built once, at first use,
    with the processes known then.

    The CPU devices exchange data across processes with gloo unless another implementation was chosen
    (`jax_cpu_collectives_implementation`, e.g. "mpi"): jax 0.10 defaults to gloo, but jax 0.4.27 introduced the
    option with them off, and without them the first program spanning processes fails ("Multiprocess
    computations aren't implemented on the CPU backend").
    """
    address = coordinator or os.environ.get("JAX_COORDINATOR_ADDRESS")
    if address is None and num_processes is None and process_id is None:
        return False
    _check(address, num_processes, process_id)
    if jax.config.jax_cpu_collectives_implementation in (None, "none"):
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(address, num_processes, process_id)
    return True


def _check(coordinator: Optional[str], num_processes: Optional[int], process_id: Optional[int]) -> None:
    """Raises a one-line ValueError for a malformed coordinator address, process count or process id."""
    if coordinator is not None:
        host, _, port = coordinator.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"coordinator: {coordinator!r} is not allowed; allowed: HOST:PORT (port 1-65535)")
    if num_processes is not None and (not isinstance(num_processes, int) or num_processes < 1):
        raise ValueError(f"num_processes: {num_processes!r} is not allowed; allowed: >= 1")
    if process_id is not None and (not isinstance(process_id, int) or process_id < 0
                                   or (num_processes is not None and process_id >= num_processes)):
        allowed = ">= 0" if num_processes is None else f"0 to {num_processes - 1}"
        raise ValueError(f"process_id: {process_id!r} is not allowed; allowed: {allowed}")


def is_writer() -> bool:
    """Whether this process writes the run's output (logs, run folder, checkpoints): process 0. Every process
    holds the same history and champion, so one of them writing is enough, and several would clash."""
    return jax.process_index() == 0


def agree(flag: bool) -> bool:
    """Process 0's `flag`, on every process (`flag` itself in a one-process run).

    For decisions taken from a process's own clock, such as a time budget: were each process to decide alone,
    one could stop a generation before another, which would then wait forever for it in the next generation's
    collectives. With several processes this is itself a collective: every process must call it, in the same
    order.
    """
    if jax.process_count() == 1:
        return flag
    return bool(multihost_utils.broadcast_one_to_all(np.bool_(flag)))


def wait_for_all(name: str, timeout_s: float = 1800.0) -> None:
    """Returns once every process of the run has called it (at once in a one-process run).

    Each process reaches the run's first program spanning processes when its own compilation ends, and those
    may end minutes apart (LunarLander compiles for 60-150 s, longer on a loaded host). Gloo gives that first
    collective 30 s to gather every process, then fails ("Gloo context initialization failed:
    DEADLINE_EXCEEDED"); the coordination service's barriers take a timeout, so `evolve` waits at one first.
    It is reached through jax's private `jax._src.distributed` (jax has no public barrier that is not itself a
    collective), as jax's own multi-process tests do.
    """
    if jax.process_count() == 1:
        return
    from jax._src import distributed  # private: imported only where needed, so a jax that moves it breaks no other run

    distributed.global_state.client.wait_at_barrier(f"evojax_rl/{name}/{next(_BARRIERS)}", int(timeout_s * 1000))
