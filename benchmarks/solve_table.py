"""The README's results table: `evojax-rl run ENV --seed S` then `evojax-rl eval RUN --gym --episodes 100`.

Runs the real CLI in subprocesses (as users run it) for every env x seed (and the `paper` preset), and prints a
markdown table of Gymnasium scores, env steps and times (compile + run from `summary.json`, with the run's seconds
in target checks, and the run command's wall-clock, compilation included). `--cold` gives every run an empty compile
cache folder of its own, so each pays the whole compilation, as on a new machine; `--warm` gives each env and preset
a cache folder of its own that a one-generation run of the preset (`--time-budget`, not in the table) fills first,
so every seed starts as on a machine that ran the preset before; otherwise runs share the user's cache. `--set
KEY=VALUE` (repeatable) is passed to every run, to table a candidate change to a preset before adopting it.

    python benchmarks/solve_table.py [--envs CartPole-v1 MountainCar-v0] [--seeds 0 1 2 3 4] [--out runs/table]
                                     [--presets tuned paper] [--cold | --warm] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from contextlib import nullcontext
from pathlib import Path


def _cli(*args: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "evojax_rl", *args], capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"evojax-rl {' '.join(args)} failed:\n{proc.stderr}")
    return proc.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "MountainCar-v0"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--presets", nargs="+", default=["tuned", "paper"])
    parser.add_argument("--out", type=Path, default=Path("runs/table"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a setting passed to every run (repeatable)")
    cache_mode = parser.add_mutually_exclusive_group()
    cache_mode.add_argument("--cold", action="store_true", help="an empty compile cache folder for every run")
    cache_mode.add_argument("--warm", action="store_true",
                            help="a compile cache folder per env and preset, filled before its first seed")
    args = parser.parse_args()
    print("| env | preset | seed | Gymnasium mean ± std (100 episodes) | JAX mean | generations (stop) | "
          "env steps (rate) | compile (cache) + run s (of it checks) | whole command s |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for env_id in args.envs:
        for preset in args.presets:
            warm = tempfile.TemporaryDirectory(prefix="evojax-rl-warm-cache-") if args.warm else nullcontext()
            with warm as warm_folder:
                if warm_folder:  # the preset's programs, compiled and stored by a run stopped after a generation
                    _cli("run", env_id, "--preset", preset, *_settings(args), "--time-budget", "0.001", "--out",
                         str(args.out / f"{env_id}-{preset}-warm-up"), "--force", "--quiet",
                         "--compile-cache", warm_folder)
                for seed in args.seeds:
                    _table_row(args, env_id, preset, seed, warm_folder)


def _settings(args) -> list[str]:
    """The `--set KEY=VALUE` arguments given to every run."""
    return [arg for setting in args.set for arg in ("--set", setting)]


def _table_row(args, env_id: str, preset: str, seed: int, warm_folder) -> None:
    """Runs, evaluates and prints one seed's row; `warm_folder`: the compile cache folder it shares, if any."""
    out = args.out / f"{env_id}-{preset}-{seed}"
    cold = tempfile.TemporaryDirectory(prefix="evojax-rl-cold-cache-") if args.cold else nullcontext(warm_folder)
    with cold as folder:
        cache = ["--compile-cache", folder] if folder else []
        start = time.perf_counter()
        _cli("run", env_id, "--preset", preset, *_settings(args), "--seed", str(seed), "--out", str(out),
             "--force", "--quiet", *cache)
        wall = time.perf_counter() - start
    result = json.loads(_cli("eval", str(out), "--gym", "--episodes", "100", "--json"))
    run = json.loads((out / "summary.json").read_text())
    print(f"| {env_id} | {preset} | {seed} | {result['mean_return']:.2f} ± {result['std_return']:.2f} | "
          f"{result['jax']['mean_return']:.2f} | {run['generations_run']} ({run['stop_reason']}) | "
          f"{run['env_steps'] / 1e6:.1f}M ({run['env_steps_per_s'] / 1e3:.1f}k/s) | "
          f"{run['compile_s']:.0f} ({run['compile_cache']}) + {run['run_s']:.0f} ({run['check_s']:.0f}) | "
          f"{wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
