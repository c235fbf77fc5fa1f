"""Many whole GA runs as one program: the batch of runs `jax.vmap`ped, split over the devices, compiled once and
called a generation at a time.

Runs whose static `GAConfig` and `EvalConfig` are equal differ only in `GAParams` (numbers) and seed; they run as
one batch (`group_variants` finds them, `run_group` runs one group). Used by `evojax-rl experiment`
(`evojax_rl.experiments.runner`) and `evojax-rl sweep` (`evojax_rl.sweep`).
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from evojax_rl import ga
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.generation import generation_step
from evojax_rl.sharding import POP_AXIS, default_mesh, pad_rows, place, to_host


def whole_run(config: ga.GAConfig, evaluation: EvalConfig, task: Task) -> tuple[Callable, Callable]:
    """One GA run as two functions with no Python inside: `start(key, params) -> state`, the run's first
    population, and `advance(state, params) -> (state, series)`, one generation. A run of G generations is `start`,
    then `advance` G times. `series`: `best`, `mean`, `variance` of the raw fitness and `real_steps` (env steps of the
    training episodes) as scalars, and the frontier bounds `frontier_low`, `frontier_high` `[obs_size]`."""

    def start(key, params):
        return ga.init(key, config, params)

    def advance(state, params):
        state, metrics = generation_step(state, config, params, evaluation, task)
        return state, dict(best=metrics["best"], mean=metrics["mean"], variance=metrics["std"] ** 2,
                           real_steps=metrics["real_steps"], frontier_low=state.frontier_low,
                           frontier_high=state.frontier_high)

    return start, advance


def run_batch(run: tuple[Callable, Callable], keys: jax.Array, params: ga.GAParams, generations: int,
              on_compiled: Optional[Callable[[], None]] = None,
              on_generation: Optional[Callable[[int], None]] = None) -> dict:
    """`generations` generations of the batch of runs `run` (`whole_run`'s pair; `keys [n]`, `params` leaves
    `[n]`), each function `jax.vmap`ped over the runs, which are split over the devices (those of every process
    of a multi-process run, `evojax_rl.hosts`): each device runs its share as its own vmapped program
    (`jax.shard_map`), so a study on a 2-core CPU uses both cores. The batch is padded to a multiple of the device
    count by repeating its last run.

    A generation is one call of one compiled program, the runs' state staying on the devices between calls (and
    donated to the next), so that `on_generation(g)`, if given, hears when generation g (1-based) of every run has
    run: a LunarLander study's program runs for many minutes. `on_compiled()`, if given, is called once both
    programs are compiled, before they run (progress displays and compile timings). Returns the series with axes
    `[n, generations, ...]`.
    """
    n = keys.shape[0]
    (keys, params), pad = pad_rows((keys, params), jax.device_count())
    start, advance = (jax.vmap(f) for f in run)
    mesh = default_mesh(n + pad)
    if mesh is not None:
        runs = PartitionSpec(POP_AXIS)
        # check_vma=False: the rollout's loops start from carries built of constants (replicated) that the loop
        # makes per-device; the runs are independent and no collective is used, so there is nothing to check.
        start, advance = (jax.shard_map(f, mesh=mesh, in_specs=(runs, runs), out_specs=runs, check_vma=False)
                          for f in (start, advance))
        keys, params = place((keys, params), NamedSharding(mesh, runs))  # each device its runs, on any process
    state = jax.jit(start).lower(keys, params).compile()(keys, params)
    step = jax.jit(advance, donate_argnums=0).lower(state, params).compile()
    if on_compiled is not None:
        on_compiled()
    series = []
    for g in range(1, generations + 1):
        state, out = step(state, params)
        series.append(out)
        if on_generation is not None:
            jax.block_until_ready(out)  # the calls return before their generation has run
            on_generation(g)
    return jax.tree.map(lambda *xs: np.stack([to_host(x)[:n] for x in xs], axis=1), *series)


def group_variants(static: Sequence[tuple[ga.GAConfig, EvalConfig]]) -> dict[tuple[ga.GAConfig, EvalConfig],
                                                                             list[int]]:
    """Variants by program: `static[i]` is variant i's `(GAConfig, EvalConfig)`; variants whose pair is equal
    differ only in `GAParams` and share one vmapped program. Returns pair -> variant indices, in order of first
    appearance."""
    groups: dict[tuple[ga.GAConfig, EvalConfig], list[int]] = {}
    for i, pair in enumerate(static):
        groups.setdefault(pair, []).append(i)
    return groups


def run_group(config: ga.GAConfig, evaluation: EvalConfig, task: Task, params: Sequence[ga.GAParams],
              keys: jax.Array, on_compiled: Optional[Callable[[], None]] = None,
              on_generation: Optional[Callable[[int], None]] = None) -> dict[str, np.ndarray]:
    """Every variant of one group (`params`, one scalar `GAParams` each) x every seed (`keys [seeds]`, the same
    for each variant) as one vmapped batch of `len(params) * seeds` whole runs of `config.generations`.

    Returns `whole_run`'s series with leading axes `[variants, seeds]`, e.g. `best [variants, seeds, generations]`.
    """
    seeds = keys.shape[0]
    batch_params = jax.tree.map(lambda *xs: jnp.repeat(jnp.asarray(xs, jnp.float32), seeds), *params)
    batch_keys = jnp.tile(keys, (len(params),))
    out = run_batch(whole_run(config, evaluation, task), batch_keys, batch_params, config.generations, on_compiled,
                    on_generation)
    return {name: np.asarray(v).reshape(len(params), seeds, *v.shape[1:]) for name, v in out.items()}
