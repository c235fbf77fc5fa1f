"""How long a CLI run takes to start: compilation with a cold and a warm persistent compile cache.

Runs `evojax-rl run ENV_ID --generations N` twice in a fresh temporary cache folder (cold, then warm), each in its
own process as a user would, and reports per run: the seconds from the command's start until the first
generation's row is in `log.csv`, the wall-clock seconds, and `summary.json`'s `compile_s`, `compile_cache`,
`run_s` and champion score (the two runs must agree on the champion: a cache hit changes no result).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from evojax_rl.bench import Report, method


def timed_run(env_id: str, generations: int, out: Path, cache: Path) -> dict:
    """One CLI run; polls its log for the first generation."""
    command = [sys.executable, "-m", "evojax_rl", "run", env_id, "--generations", str(generations), "--out",
               str(out), "--quiet", "--compile-cache", str(cache)]
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = None
    while proc.poll() is None:
        log = out / "log.csv"
        if first is None and log.exists() and len(log.read_text().splitlines()) >= 2:
            first = time.perf_counter() - start
        time.sleep(0.05)
    wall = time.perf_counter() - start
    if first is None:  # logged after the last poll: the exit bounds it
        first = wall
    if proc.returncode:
        raise SystemExit(proc.stderr.read())
    return dict(first=first, wall=wall, **json.loads((out / "summary.json").read_text()))


def measure(env_id: str, generations: int) -> list[dict]:
    """The cold and the warm run of `env_id`, as rows."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("cold", "warm"):
            print(f"startup: {env_id}, {name} cache", file=sys.stderr, flush=True)
            r = timed_run(env_id, generations, Path(tmp) / name, Path(tmp) / "cache")
            rows.append(dict(env_id=env_id, generations=generations, cache=name, first_generation_s=r["first"],
                             wall_s=r["wall"], compile_s=r["compile_s"], compile_cache=r["compile_cache"],
                             run_s=r["run_s"], champion=r["champion_mean_return"]))
    if rows[0]["champion"] != rows[1]["champion"]:
        raise RuntimeError(f"{env_id}: the warm run's champion differs from the cold run's")
    return rows


def _figure(fig, rows):
    ax = fig.subplots()
    labels = [f"{r['env_id']}\n{r['cache']}" for r in rows]
    ax.barh(labels, [r["compile_s"] for r in rows], label="compile_s")
    ax.barh(labels, [r["first_generation_s"] - r["compile_s"] for r in rows], left=[r["compile_s"] for r in rows],
            label="rest until the first generation is logged")
    ax.set_xlabel("seconds from the command's start")
    ax.legend(fontsize=8)


def report(rows: list[dict]) -> Report:
    """`measure`'s rows as a report."""
    columns = [("env_id", "env", ""), ("generations", "generations", "d"), ("cache", "cache", ""),
               ("first_generation_s", "first generation s", ".1f"), ("wall_s", "wall s", ".1f"),
               ("compile_s", "compile_s", ".1f"), ("compile_cache", "compile_cache", ""), ("run_s", "run_s", ".1f"),
               ("champion", "champion", ".2f")]
    return Report("startup", "A CLI run's start, cold and warm compile cache", columns, rows,
                  notes=[method(__doc__)], figure=_figure)


def run(quick: bool) -> Report:
    """Full: LunarLander-v3 (2 generations) and CartPole-v1 (50, the quick start). Quick: CartPole-v1, 2."""
    plan = [("CartPole-v1", 2)] if quick else [("LunarLander-v3", 2), ("CartPole-v1", 50)]
    return report([row for env_id, generations in plan for row in measure(env_id, generations)])
