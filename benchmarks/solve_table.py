"""The README's results table: `evojax-rl run ENV --seed S` then `evojax-rl eval RUN --gym --episodes 100`.

Runs the real CLI in subprocesses (as users run it) for every env x seed (and the `paper` preset), and prints a
markdown table of Gymnasium scores and wall-clock times (the run command's, compilation included).

    python benchmarks/solve_table.py [--envs CartPole-v1 MountainCar-v0] [--seeds 0 1 2 3 4] [--out runs/table]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def _cli(*args: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "evojax_rl", *args], capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"evojax-rl {' '.join(args)} failed:\n{proc.stderr}")
    return proc.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "MountainCar-v0"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--presets", nargs="+", default=["tuned", "paper"])
    parser.add_argument("--out", type=Path, default=Path("runs/table"))
    args = parser.parse_args()
    print("| env | preset | seed | Gymnasium mean ± std (100 episodes) | JAX mean | generations | wall-clock s |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for env_id in args.envs:
        for preset in args.presets:
            for seed in args.seeds:
                out = args.out / f"{env_id}-{preset}-{seed}"
                start = time.perf_counter()
                _cli("run", env_id, "--preset", preset, "--seed", str(seed), "--out", str(out), "--force", "--quiet")
                wall = time.perf_counter() - start
                result = json.loads(_cli("eval", str(out), "--gym", "--episodes", "100", "--json"))
                summary = json.loads((out / "summary.json").read_text())
                print(f"| {env_id} | {preset} | {seed} | {result['mean_return']:.2f} ± {result['std_return']:.2f} | "
                      f"{result['jax']['mean_return']:.2f} | {summary['generations_run']} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
