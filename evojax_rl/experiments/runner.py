"""Runs a study: every variant x seed, as batches of whole runs compiled once and called a generation at a time.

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

# A study's log hears of a program's progress at most this often (seconds): a LunarLander generation takes 10 s
# and more, a CartPole one milliseconds.
PROGRESS_EVERY_S = 30.0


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


def _generation_log(say: Callable[[str], None], what: str, generations: int, began: float) -> Callable[[int], None]:
    """`run_group`'s `on_generation` for a study's log: says how many of its `generations` the program `what` has
    run and for how long (since `began`, a `time.perf_counter()`), at most every `PROGRESS_EVERY_S` seconds and not
    after the last (its "done" line follows)."""
    said = began

    def on_generation(done: int) -> None:
        nonlocal said
        now = time.perf_counter()
        if done < generations and now - said >= PROGRESS_EVERY_S:
            said = now
            say(f"{what}: generation {done}/{generations} after {now - began:.0f} s")

    return on_generation


def run_study(study: Study, seeds: int, env_id: Optional[str] = None, overrides: Optional[dict] = None,
              preset: str = "paper", log: Optional[Callable[[str], None]] = None) -> dict:
    """Runs `study` (optionally on another env, with extra overrides for every variant) on top of `preset` (the
    paper's algorithm by default; `"tuned"`: the env's tuned settings alone). `log(line)`, if given, hears what each
    program is doing (compiling, running, the generations run every `PROGRESS_EVERY_S` seconds, done), since one
    can run for many minutes.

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
                        lambda: say(f"{what}: compiled in {time.perf_counter() - began:.0f} s, running"),
                        _generation_log(say, what, config.generations, began) if log else None)
        say(f"{what}: done in {time.perf_counter() - began:.0f} s")
        for j, i in enumerate(members):
            results[i] = {k: v[j] for k, v in out.items()}
    series = {k: np.stack([r[k] for r in results]) for k in results[0]}
    return {"labels": [b[0] for b in built], "series": series, "seconds": time.perf_counter() - start,
            "env_id": env_id, "preset": preset}
