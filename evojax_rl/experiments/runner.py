"""Runs a study: every variant x seed, whole runs compiled as `jax.lax.scan` over generations.

Variants whose static `GAConfig` is equal differ only in `GAParams`; they and all seeds run as one `jax.vmap`
batch (many GA runs in one program), its runs split over the local devices (one per core on a CPU, as the CLI
sets up). Returns per-generation series `[variants, seeds, generations]`.
"""

from __future__ import annotations

import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec

import envs
from evojax_rl import ga, settings
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.experiments.studies import Study
from evojax_rl.generation import generation_step
from evojax_rl.sharding import POP_AXIS, default_mesh, pad_rows


def whole_run(config: ga.GAConfig, evaluation: EvalConfig, task: Task, generations: int):
    """`(key, params) -> per-generation series` for one run, with no Python in the loop."""

    def run(key, params):
        state = ga.init(key, config, params)

        def body(state, _):
            state, metrics = generation_step(state, config, params, evaluation, task)
            return state, dict(best=metrics["best"], mean=metrics["mean"], variance=metrics["std"] ** 2,
                               frontier_low=state.frontier_low, frontier_high=state.frontier_high)

        return jax.lax.scan(body, state, None, length=generations)[1]

    return run


def run_batch(run, keys: jax.Array, params: ga.GAParams) -> dict:
    """`jax.vmap(run)` over the batch of runs (`keys [n]`, `params` leaves `[n]`), the runs split over the local
    devices: each device runs its share as its own vmapped program (`jax.shard_map`), so a study on a 2-core CPU
    uses both cores. The batch is padded to a multiple of the device count by repeating its last run."""
    n = keys.shape[0]
    (keys, params), pad = pad_rows((keys, params), jax.device_count())
    batched = jax.vmap(run)
    mesh = default_mesh(n + pad)
    if mesh is not None:
        runs = PartitionSpec(POP_AXIS)
        # check_vma=False: the rollout's loops start from carries built of constants (replicated) that the loop
        # makes per-device; the runs are independent and no collective is used, so there is nothing to check.
        batched = jax.shard_map(batched, mesh=mesh, in_specs=(runs, runs), out_specs=runs, check_vma=False)
    return jax.tree.map(lambda x: x[:n], jax.device_get(jax.jit(batched)(keys, params)))


def run_study(study: Study, seeds: int, env_id: Optional[str] = None, overrides: Optional[dict] = None) -> dict:
    """Runs `study` (optionally on another env, with extra overrides for every variant).

    Returns `{"labels": [...], "series": {name: [variants, seeds, generations] array}, "seconds": float}`.
    """
    env_id = env_id or study.env_id
    env = envs.make(env_id)
    built = []
    for label, variant in study.variants.items():
        resolved = settings.resolve(env_id, preset="paper", overrides={**study.base, **variant, **(overrides or {})})
        config, params, evaluation, _ = settings.build(resolved, env)
        built.append((label, (config, evaluation), params, resolved["seed"]))
    groups: dict[tuple[ga.GAConfig, EvalConfig], list[int]] = {}
    for i, (_, static, _, _) in enumerate(built):
        groups.setdefault(static, []).append(i)

    task = Task(env)
    results: list[Optional[dict]] = [None] * len(built)
    start = time.perf_counter()
    for (config, evaluation), members in groups.items():
        params = jax.tree.map(lambda *xs: jnp.repeat(jnp.asarray(xs, jnp.float32), seeds),
                              *[built[i][2] for i in members])
        keys = jnp.tile(jax.random.split(jax.random.key(built[members[0]][3]), seeds), (len(members),))
        out = run_batch(whole_run(config, evaluation, task, config.generations), keys, params)
        for j, i in enumerate(members):
            results[i] = {k: np.asarray(v[j * seeds:(j + 1) * seeds]) for k, v in out.items()}
    series = {k: np.stack([r[k] for r in results]) for k in results[0]}
    return {"labels": [b[0] for b in built], "series": series, "seconds": time.perf_counter() - start,
            "env_id": env_id}
