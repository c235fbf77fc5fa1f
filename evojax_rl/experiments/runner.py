"""Runs a study: every variant x seed. Variants whose static `GAConfig` and `EvalConfig` are equal differ only in
`GAParams`; they and all seeds run as one batch of whole runs (`evojax_rl.batched_runs`), its runs split over the
local devices (one per core on a CPU, as the CLI sets up). Returns per-generation series `[variants, seeds,
generations]`. Each finished program can be kept on disk and taken from there by a resumed study
(`evojax_rl.experiments.resume`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Optional

import jax
import numpy as np

import envs
from evojax_rl import settings
from evojax_rl.batched_runs import group_variants, run_group
from evojax_rl.evaluation import Task
from evojax_rl.experiments import resume as kept_programs
from evojax_rl.experiments.studies import Study

# A study's log hears of a program's progress at most this often (seconds): a LunarLander generation takes 10 s
# and more, a CartPole one milliseconds.
PROGRESS_EVERY_S = 30.0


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
              preset: str = "paper", log: Optional[Callable[[str], None]] = None, keep: Optional[Path] = None,
              resume: bool = False) -> dict:
    """Runs `study` (optionally on another env, with extra overrides for every variant) on top of `preset` (the
    paper's algorithm by default; `"tuned"`: the env's tuned settings alone). `log(line)`, if given, hears what each
    program is doing (compiling, running, the generations run every `PROGRESS_EVERY_S` seconds, done), since one
    can run for many minutes. `keep`: a folder where each finished program is kept (`resume.save`); `resume`: a
    program kept there under the same key is taken from it instead of run.

    Returns `{"labels": [...], "series": {name: [variants, seeds, generations] array}, "seconds": float (the
    programs' seconds, compilation included, also of programs a resumed study took from `keep`), "env_id": str,
    "preset": str}`.
    """
    env_id = env_id or study.env_id
    env = envs.make(env_id)
    built = []
    for label, variant in study.variants.items():
        resolved = settings.resolve(env_id, preset=preset, overrides={**study.base, **variant, **(overrides or {})})
        config, params, evaluation, _ = settings.build(resolved, env)
        built.append((label, (config, evaluation), params, resolved))
    groups = group_variants([static for _, static, _, _ in built])

    task = Task(env)
    results: list[Optional[dict]] = [None] * len(built)
    say = log or (lambda line: None)
    seconds = 0.0
    for g, ((config, evaluation), members) in enumerate(groups.items(), start=1):
        what = (f"{study.name}: program {g}/{len(groups)} ({len(members) * seeds} runs x "
                f"{config.generations} generations)")
        key = kept_programs.program_key(study.name, env_id, seeds, {built[i][0]: built[i][3] for i in members})
        found = kept_programs.load(keep, g, key) if keep is not None and resume else None
        if found is not None:
            out, took = found
            say(f"{what}: finished before in {took:.0f} s, taken from {keep}")
        else:
            if keep is not None and resume and kept_programs.is_kept(keep, g):
                say(f"{what}: the kept one is from other settings or code, or unreadable: running it again")
            out, took = _run_program(what, config, evaluation, task, [built[i][2] for i in members],
                                     jax.random.split(jax.random.key(built[members[0]][3]["seed"]), seeds), say,
                                     log is not None)
            if keep is not None:
                kept_programs.save(keep, g, key, out, took)
        seconds += took
        for j, i in enumerate(members):
            results[i] = {k: v[j] for k, v in out.items()}
    series = {k: np.stack([r[k] for r in results]) for k in results[0]}
    return {"labels": [b[0] for b in built], "series": series, "seconds": seconds, "env_id": env_id,
            "preset": preset}


def _run_program(what: str, config, evaluation, task: Task, params: list, keys: jax.Array,
                 say: Callable[[str], None], logged: bool) -> tuple[dict[str, np.ndarray], float]:
    """One program of a study (`run_group`), telling `say` what it does; returns its series and seconds."""
    began = time.perf_counter()
    say(f"{what}: compiling")
    out = run_group(config, evaluation, task, params, keys,
                    lambda: say(f"{what}: compiled in {time.perf_counter() - began:.0f} s, running"),
                    _generation_log(say, what, config.generations, began) if logged else None)
    took = time.perf_counter() - began
    say(f"{what}: done in {took:.0f} s")
    return out, took
