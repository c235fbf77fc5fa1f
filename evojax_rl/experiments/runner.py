"""Runs a study: every variant x seed, whole runs compiled as `jax.lax.scan` over generations.

Variants whose static `GAConfig` and `EvalConfig` are equal differ only in `GAParams`; they and all seeds run as
one `jax.vmap` batch (many GA runs in one program), its runs split over the local devices (one per core on a CPU,
as the CLI sets up). Returns per-generation series `[variants, seeds, generations]`. `group_variants` and
`run_group` are that machinery, shared with `evojax-rl sweep` (`evojax_rl.sweep`).
"""

from __future__ import annotations

import time
from typing import Callable, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

import envs
from evojax_rl import ga, settings
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.experiments.studies import Study
from evojax_rl.generation import generation_step
from evojax_rl.sharding import POP_AXIS, default_mesh, pad_rows, place, to_host


def whole_run(config: ga.GAConfig, evaluation: EvalConfig, task: Task, generations: int):
    """`(key, params) -> per-generation series` for one run, with no Python in the loop: `best`, `mean`, `variance`
    of the raw fitness and `real_steps` (env steps of the training episodes) `[generations]`, and the frontier
    bounds `frontier_low`, `frontier_high` `[generations, obs_size]`."""

    def run(key, params):
        state = ga.init(key, config, params)

        def body(state, _):
            state, metrics = generation_step(state, config, params, evaluation, task)
            return state, dict(best=metrics["best"], mean=metrics["mean"], variance=metrics["std"] ** 2,
                               real_steps=metrics["real_steps"], frontier_low=state.frontier_low,
                               frontier_high=state.frontier_high)

        return jax.lax.scan(body, state, None, length=generations)[1]

    return run


def run_batch(run, keys: jax.Array, params: ga.GAParams, on_compiled: Optional[Callable[[], None]] = None) -> dict:
    """`jax.vmap(run)` over the batch of runs (`keys [n]`, `params` leaves `[n]`), the runs split over the devices
    (those of every process of a multi-process run, `evojax_rl.hosts`): each device runs its share as its own
    vmapped program (`jax.shard_map`), so a study on a 2-core CPU uses both cores. The batch is padded to a multiple
    of the device count by repeating its last run.
    `on_compiled()`, if given, is called once the program is compiled, before it runs (progress displays and
    compile timings)."""
    n = keys.shape[0]
    (keys, params), pad = pad_rows((keys, params), jax.device_count())
    batched = jax.vmap(run)
    mesh = default_mesh(n + pad)
    if mesh is not None:
        runs = PartitionSpec(POP_AXIS)
        # check_vma=False: the rollout's loops start from carries built of constants (replicated) that the loop
        # makes per-device; the runs are independent and no collective is used, so there is nothing to check.
        batched = jax.shard_map(batched, mesh=mesh, in_specs=(runs, runs), out_specs=runs, check_vma=False)
        keys, params = place((keys, params), NamedSharding(mesh, runs))  # each device its runs, on any process
    program = jax.jit(batched).lower(keys, params).compile()
    if on_compiled is not None:
        on_compiled()
    return jax.tree.map(lambda x: to_host(x)[:n], program(keys, params))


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
              keys: jax.Array, on_compiled: Optional[Callable[[], None]] = None) -> dict[str, np.ndarray]:
    """Every variant of one group (`params`, one scalar `GAParams` each) x every seed (`keys [seeds]`, the same
    for each variant) as one vmapped batch of `len(params) * seeds` whole runs of `config.generations`.

    Returns `whole_run`'s series with leading axes `[variants, seeds]`, e.g. `best [variants, seeds, generations]`.
    """
    seeds = keys.shape[0]
    batch_params = jax.tree.map(lambda *xs: jnp.repeat(jnp.asarray(xs, jnp.float32), seeds), *params)
    batch_keys = jnp.tile(keys, (len(params),))
    out = run_batch(whole_run(config, evaluation, task, config.generations), batch_keys, batch_params, on_compiled)
    return {name: np.asarray(v).reshape(len(params), seeds, *v.shape[1:]) for name, v in out.items()}


def run_study(study: Study, seeds: int, env_id: Optional[str] = None, overrides: Optional[dict] = None,
              preset: str = "paper", log: Optional[Callable[[str], None]] = None) -> dict:
    """Runs `study` (optionally on another env, with extra overrides for every variant) on top of `preset` (the
    paper's algorithm by default; `"tuned"`: the env's tuned settings alone). `log(line)`, if given, hears what each
    program is doing (compiling, running, done), since one can run for many minutes.

    Returns `{"labels": [...], "series": {name: [variants, seeds, generations] array}, "seconds": float,
    "env_id": str, "preset": str}`.
    """
    env_id = env_id or study.env_id
    env = envs.make(env_id)
    built = []
    for label, variant in study.variants.items():
        resolved = settings.resolve(env_id, preset=preset, overrides={**study.base, **variant, **(overrides or {})})
        config, params, evaluation, _ = settings.build(resolved, env)
        built.append((label, (config, evaluation), params, resolved["seed"]))
    groups = group_variants([static for _, static, _, _ in built])

    task = Task(env)
    results: list[Optional[dict]] = [None] * len(built)
    say = log or (lambda line: None)
    start = time.perf_counter()
    for g, ((config, evaluation), members) in enumerate(groups.items()):
        keys = jax.random.split(jax.random.key(built[members[0]][3]), seeds)
        what = (f"{study.name}: program {g + 1}/{len(groups)} ({len(members) * seeds} runs x "
                f"{config.generations} generations)")
        began = time.perf_counter()
        say(f"{what}: compiling")
        out = run_group(config, evaluation, task, [built[i][2] for i in members], keys,
                        lambda: say(f"{what}: compiled in {time.perf_counter() - began:.0f} s, running"))
        say(f"{what}: done in {time.perf_counter() - began:.0f} s")
        for j, i in enumerate(members):
            results[i] = {k: v[j] for k, v in out.items()}
    series = {k: np.stack([r[k] for r in results]) for k in results[0]}
    return {"labels": [b[0] for b in built], "series": series, "seconds": time.perf_counter() - start,
            "env_id": env_id, "preset": preset}
