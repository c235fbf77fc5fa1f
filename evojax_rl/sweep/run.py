"""Runs a `Plan`: its settings grouped by program, each group one vmapped batch of whole runs, the results written
group by group so that a killed sweep continues with `--resume`.

Settings whose built `(GAConfig, EvalConfig)` are equal differ only in `GAParams` (numbers); they and every seed
run as one program (`evojax_rl.batched_runs.run_group`: `jax.vmap` of whole runs called a generation at a time,
split over the local devices). Every other difference (pop, network, operator kinds, evaluation settings) is a
group, i.e. a program, of its own. The sweep folder:

    OUT/sweep.json   the plan (env, base settings, grid, sample, seeds, every setting) and each setting's group
    OUT/runs.csv     one row per run (`columns`), in setting then seed order
    OUT/curves.csv   best and mean training fitness of every run and generation
    OUT/curves.png, OUT/heatmap.png   (`evojax_rl.sweep.report`)

After each group, curves.csv and then runs.csv are rewritten whole under a temporary name and renamed over the
old file, so runs.csv always holds whole groups; a group counts as finished when both files hold all its runs.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import datetime
import io
import json
import sys
import threading
import time
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

import envs
from envs.core import Env
from evojax_rl import batched_runs, run_dir, settings
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.ga import GAConfig, GAParams
from evojax_rl.sweep import plan as planning
from evojax_rl.sweep import report
from evojax_rl.sweep.plan import Plan
from evojax_rl.trainer import run_keys

RESULT_COLUMNS = ("seed", "best_fitness", "final_best_fitness", "final_mean_fitness", "solved_generation",
                  "env_steps")
# Wall-clock seconds: the group's compilation (tracing included, or the persistent cache's load) and its run; a
# run's share `run_s` is the group's run time over its runs, which all ran at once in the one program.
TIMING_COLUMNS = ("group_compile_s", "group_run_s", "run_s")
CURVE_COLUMNS = ("setting", "seed", "generation", "best", "mean")


def columns(plan: Plan) -> list[str]:
    """runs.csv's header: the setting's index and group, its swept values, then the results and timings."""
    return ["setting", "group", *plan.keys, *RESULT_COLUMNS, *TIMING_COLUMNS]


@dataclasses.dataclass
class Sweep:
    """A checked sweep, ready to run (`prepare`); nothing has been written yet.

    Attributes:
      plan: what runs.
      env: the env.
      out: the sweep folder.
      groups: `(GAConfig, EvalConfig, setting indices)` per program, in order of first appearance.
      params: each setting's `GAParams`.
      target: the fitness whose first reach `solved_generation` records; `target_from` says where it comes from.
      rows, curves: runs.csv / curves.csv rows (strings) of the groups a resumed sweep finished before.
      finished: indices of those groups.
      resumed: whether the folder holds this sweep already (`--resume`; its sweep.json is kept).
    """

    plan: Plan
    env: Env
    out: Path
    groups: list[tuple[GAConfig, EvalConfig, list[int]]]
    params: list[GAParams]
    target: float
    target_from: str
    rows: list[dict[str, str]]
    curves: list[dict[str, str]]
    finished: set[int]
    resumed: bool


@dataclasses.dataclass
class Outcome:
    """What `execute` did: `programs` groups in all, `compiled` of them compiled and run now (the others finished
    before a resume), in `seconds`; `text` is the summary to print (the best settings' table and the files)."""

    programs: int
    compiled: int
    seconds: float
    text: str


def _cell(value: Any) -> str:
    """A CSV cell that reads back as the same string (floats as `repr`, lists as JSON, booleans as TOML's)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return str(value)


def _inputs(grid: Sequence[str], sample: Sequence[str], file: Optional[Path]) -> dict[str, Any]:
    """The grid and sample of `--file` and the `--grid` / `--sample` flags (each key once)."""
    found = planning.read_file(file) if file else {"grid": {}, "sample": {}}
    for flag, texts, parse, table in (("--grid", grid, planning.parse_grid, found["grid"]),
                                      ("--sample", sample, planning.parse_sample, found["sample"])):
        for text in texts:
            key, value = parse(text)
            if key in found["grid"] or key in found["sample"]:
                raise ValueError(f"{flag}: {key} is swept twice (by --grid, --sample or --file); allowed: each key "
                                 "once")
            table[key] = value
    return found


def _check_new_folder(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {str(out)!r} exists and is not a folder")
    if (out / "sweep.json").is_file():
        raise ValueError(f"--out: {str(out)!r} already holds a sweep; allowed: --resume to finish it, or another "
                         "--out")
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(f"--out: {str(out)!r} is not empty; allowed: a new or empty folder")


def _stored_plan(out: Optional[Path], env_id: Optional[str], found: dict[str, Any], seeds: Optional[int],
                 samples: Optional[int], base_flags: tuple) -> Plan:
    """The plan in `out`'s sweep.json; whatever the command names beside `--resume` (the env, the sweep, base
    settings by `base_flags` = (preset, config file, assignments)) must match it."""
    if out is None:
        raise ValueError("--resume: needs --out DIR; allowed: the folder of the sweep to finish")
    try:
        stored = planning.from_json(json.loads((out / "sweep.json").read_text()))
    except FileNotFoundError:
        raise ValueError(f"--resume: {str(out)!r} holds no sweep (no sweep.json); allowed: the --out folder of an "
                         "earlier sweep") from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"--resume: {str(out / 'sweep.json')!r} is corrupt ({type(err).__name__}: {err}); allowed: "
                         "the sweep.json a sweep wrote") from None
    stored_json = stored.to_json()
    given = {"ENV_ID": (env_id, stored.env_id), "--seeds": (seeds, stored.seeds),
             "--samples": (samples, stored_json["samples"] or None),
             "--grid": (found["grid"] or None, stored_json["grid"]),
             "--sample": ({k: d.to_json() for k, d in found["sample"].items()} or None, stored_json["sample"])}
    named = settings.explicit(stored.env_id, *base_flags)
    given.update({key: (value, stored.base.get(key)) for key, value in named.items()})
    for field, (value, kept) in given.items():
        if value is not None and json.loads(json.dumps(value)) != kept:
            raise ValueError(f"{field}: {value!r} does not match the sweep's {kept!r} ({str(out)!r}); a resumed "
                             "sweep keeps its plan")
    plan = planning.make_plan(stored.env_id, stored.base, stored.grid, stored.sample, stored.samples or None,
                              stored.seeds)
    if json.loads(json.dumps(plan.points)) != stored.points:
        raise ValueError(f"--resume: {str(out)!r} was planned with other settings than this version of evojax-rl "
                         "draws; allowed: a sweep started by this version")
    return plan


def _read(path: Path, header: Sequence[str]) -> list[dict[str, str]]:
    """A results CSV's rows ([] when it does not exist yet); ValueError when its header is not `header`."""
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    if list(reader.fieldnames or ()) != list(header):
        raise ValueError(f"--resume: {str(path)!r} has the columns {reader.fieldnames}, not this sweep's; allowed: "
                         "the files the sweep wrote")
    return rows


def _finished(plan: Plan, groups, rows, curves) -> set[int]:
    """The groups whose every run is in both runs.csv and curves.csv."""
    runs_of = np.bincount([int(r["setting"]) for r in rows], minlength=len(plan.points))
    curve_rows_of = np.bincount([int(r["setting"]) for r in curves], minlength=len(plan.points))
    return {g for g, (config, _, members) in enumerate(groups)
            if all(runs_of[i] == plan.seeds and curve_rows_of[i] == plan.seeds * config.generations
                   for i in members)}


def prepare(env_id: Optional[str], *, grid: Sequence[str] = (), sample: Sequence[str] = (),
            samples: Optional[int] = None, seeds: Optional[int] = None, file: Optional[Path] = None,
            preset: Optional[str] = None, config: Optional[Path] = None, assignments: Sequence[str] = (),
            out: Optional[Path] = None, resume: bool = False, writer: bool = True) -> Sweep:
    """Checks a sweep command and builds every setting's run objects; reads a resumed folder, writes nothing.

    Args are the `evojax-rl sweep` flags (`grid` / `sample` as their `KEY=...` texts). ValueError (one line:
    field, value, what is allowed) on any bad input, before anything runs. `writer=False` (a process other than 0
    of a multi-process sweep, which writes nothing) skips the check that `out` is new: process 0 may have made it.
    """
    found = _inputs(grid, sample, file)
    seeds = seeds if seeds is not None else found.get("seeds")
    samples = samples if samples is not None else found.get("samples")
    if resume:
        plan = _stored_plan(out, env_id, found, seeds, samples, (preset, config, tuple(assignments)))
    else:
        if env_id is None:
            raise ValueError("ENV_ID: missing; name the env (see `evojax-rl envs`), or --resume --out DIR")
        base = settings.resolve(env_id, preset, config, tuple(assignments))
        plan = planning.make_plan(env_id, base, found["grid"], found["sample"], samples, 5 if seeds is None else seeds)
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = out or Path("runs") / f"sweep-{env_id}-{stamp}"
        if writer:
            _check_new_folder(out)
    env = envs.make(plan.env_id)
    built = [settings.build(plan.settings(i), env) for i in range(len(plan.points))]
    grouped = batched_runs.group_variants([(config, evaluation) for config, _, evaluation, _ in built])
    groups = [(config, evaluation, members) for (config, evaluation), members in grouped.items()]
    target = plan.base["termination.target"]
    target_from = "termination.target"
    if target is None:
        target, target_from = float(env.reward_threshold), f"{plan.env_id}'s reward threshold"
    rows = _read(out / "runs.csv", columns(plan)) if resume else []
    curves = _read(out / "curves.csv", CURVE_COLUMNS) if resume else []
    finished = _finished(plan, groups, rows, curves)
    done = {i for g in finished for i in groups[g][2]}
    return Sweep(plan, env, out, groups, [params for _, params, _, _ in built], target, target_from,
                 [r for r in rows if int(r["setting"]) in done], [r for r in curves if int(r["setting"]) in done],
                 finished, resume)


def _write_csv(path: Path, header: Sequence[str], rows: list[dict[str, str]]) -> None:
    """`rows` as `path`, atomically (`run_dir.write_atomically`)."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(header))
    writer.writeheader()
    writer.writerows(rows)
    run_dir.write_atomically(path, text.getvalue().encode())


def _group_rows(sweep: Sweep, group: int, members: list[int], series: dict[str, np.ndarray], compile_s: float,
                run_s: float) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    """runs.csv and curves.csv rows of one group from `run_group`'s series (`[members, seeds, generations]`)."""
    plan = sweep.plan
    runs, curves = [], []
    share = run_s / (len(members) * plan.seeds)
    for j, i in enumerate(members):
        for s, seed in enumerate(plan.seed_values):
            best, mean = series["best"][j, s], series["mean"][j, s]
            reached = np.flatnonzero(best >= sweep.target)
            values = {"setting": i, "group": group, **plan.points[i], "seed": seed,
                      "best_fitness": float(best.max()), "final_best_fitness": float(best[-1]),
                      "final_mean_fitness": float(mean[-1]),
                      "solved_generation": int(reached[0]) if reached.size else "",
                      "env_steps": int(np.sum(series["real_steps"][j, s], dtype=np.int64)),
                      "group_compile_s": round(compile_s, 3), "group_run_s": round(run_s, 3),
                      "run_s": round(share, 6)}
            runs.append({k: _cell(v) for k, v in values.items()})
            curves += [{"setting": str(i), "seed": str(seed), "generation": str(g), "best": _cell(float(b)),
                        "mean": _cell(float(m))} for g, (b, m) in enumerate(zip(best, mean))]
    return runs, curves


@contextlib.contextmanager
def _ticking(bar):
    """Redraws `bar` every second meanwhile (every 30 s into a log file, where each redraw is a line): a group
    shows its generation in the bar's postfix, but one generation can take minutes at full size, so its elapsed
    time is what shows it is running."""
    stop = threading.Event()
    interval = 1.0 if sys.stderr.isatty() else 30.0

    def tick():
        while not stop.wait(interval):
            bar.refresh()

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def _order(row: dict[str, str]) -> tuple[int, int]:
    """The files' row order: setting, then seed (whichever group finished first)."""
    return int(row["setting"]), int(row["seed"])


def execute(sweep: Sweep, quiet: bool = False, top: int = 10, write: bool = True) -> Outcome:
    """Runs every unfinished group (one progress bar on stderr over the runs), writing the folder as it goes, then
    the plots; returns the `Outcome` (its text: the `top` settings by final best fitness). `write=False` (the
    processes other than 0 of a multi-process sweep) runs the same programs and writes nothing."""
    import jax
    import jax.numpy as jnp
    from tqdm import tqdm

    plan, out = sweep.plan, sweep.out
    start = time.perf_counter()
    if write:
        out.mkdir(parents=True, exist_ok=True)
    if write and not sweep.resumed:
        description = {**plan.to_json(), "groups": [members for _, _, members in sweep.groups],
                       "target": sweep.target, "target_from": sweep.target_from}
        run_dir.write_atomically(out / "sweep.json", (json.dumps(description, indent=1) + "\n").encode())
    total = len(plan.points) * plan.seeds
    n = len(sweep.groups)
    if not quiet:
        print(f"evojax-rl: sweep of {len(plan.points)} settings x {plan.seeds} seeds = {total} runs of "
              f"{plan.env_id} in {n} program(s), {len(sweep.finished)} finished before; {out}", file=sys.stderr,
              flush=True)
    rows, curves = list(sweep.rows), list(sweep.curves)
    bar = tqdm(total=total, initial=len(rows), unit="run", file=sys.stderr, dynamic_ncols=True, disable=quiet)
    task = Task(sweep.env)
    # A seed's run starts from the key `trainer.evolve(seed=...)` gives its GA, so a sweep's run is the training of
    # `evojax-rl run --seed S` with its settings (up to where a stopping rule would end that run).
    keys = jax.vmap(lambda seed: run_keys(seed)[0])(jnp.asarray(plan.seed_values))
    compiled = 0
    for g, (config, evaluation, members) in enumerate(sweep.groups):
        if g in sweep.finished:
            continue
        what = f"group {g + 1}/{n} ({len(members) * plan.seeds} runs x {config.generations} generations)"
        bar.set_description(f"compiling {what}")
        began, ran = time.perf_counter(), []

        def on_compiled():
            ran.append(time.perf_counter())
            bar.set_description(f"running {what}")

        def on_generation(done):
            bar.set_postfix_str(f"generation {done}/{config.generations}", refresh=False)

        with _ticking(bar):
            # Quiet: no generation reports, which would wait for each generation to finish for a hidden bar.
            series = batched_runs.run_group(
                config, evaluation, task, [sweep.params[i] for i in members], keys, on_compiled,
                None if quiet else on_generation)
        new_rows, new_curves = _group_rows(sweep, g, members, series, ran[0] - began, time.perf_counter() - ran[0])
        curves = sorted(curves + new_curves, key=lambda r: (*_order(r), int(r["generation"])))
        rows = sorted(rows + new_rows, key=_order)
        if write:
            _write_csv(out / "curves.csv", CURVE_COLUMNS, curves)
            _write_csv(out / "runs.csv", columns(plan), rows)
        compiled += 1
        bar.update(len(new_rows))
    bar.close()
    stats = report.setting_stats(plan, rows)
    files = [out / "runs.csv", out / "curves.csv", out / "curves.png"]
    if write:
        report.write_curves(out / "curves.png", plan, curves, stats)
        if report.write_heatmap(out / "heatmap.png", plan, stats):
            files.append(out / "heatmap.png")
    seconds = time.perf_counter() - start
    text = "\n".join([
        report.table(plan, stats, sweep.target, sweep.target_from, top),
        f"sweep: {len(plan.points)} settings x {plan.seeds} seeds = {total} runs in {n} program(s) ({compiled} run "
        f"now, {n - compiled} finished before) in {seconds:.1f} s; wrote {', '.join(str(f) for f in files)}"])
    return Outcome(n, compiled, seconds, text)
