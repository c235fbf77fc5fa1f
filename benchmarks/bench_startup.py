"""How long a run takes to start: compilation with a cold and a warm persistent compile cache.

    python benchmarks/bench_startup.py [ENV_ID] [--generations 2]

Runs `evojax-rl run ENV_ID --generations N` twice in a fresh temporary cache folder (cold, then warm), each in its
own process as a user would, and prints per run: the seconds from the command's start until the first
generation's row is in `log.csv`, the wall-clock seconds, and `summary.json`'s `compile_s`, `compile_cache`,
`run_s` and champion score (the two runs must agree on the champion: a cache hit changes no result).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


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
    if proc.returncode:
        raise SystemExit(proc.stderr.read())
    return dict(first=first, wall=wall, **json.loads((out / "summary.json").read_text()))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id", nargs="?", default="LunarLander-v3")
    ap.add_argument("--generations", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        print("cache | first generation s | wall s | compile_s | compile_cache | run_s | champion")
        for name in ("cold", "warm"):
            r = timed_run(args.env_id, args.generations, Path(tmp) / name, Path(tmp) / "cache")
            first = "-" if r["first"] is None else f"{r['first']:.1f}"
            print(f"{name} | {first} | {r['wall']:.1f} | {r['compile_s']:.1f} | {r['compile_cache']} | "
                  f"{r['run_s']:.1f} | {r['champion_mean_return']:.2f}", flush=True)


if __name__ == "__main__":
    main()
