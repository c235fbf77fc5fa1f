"""One GA generation against the population (time, real env-steps/s, compile time, peak memory), for envs and
sizes of your choice (`evojax-rl bench scaling` runs the standard ones; the method: `evojax_rl.bench.scaling`).

    python benchmarks/bench_scaling.py [--env CartPole-v1] [--pops 64 256 ...] [--generations 4]
                                       [--set KEY=VALUE ...] [--out benchmarks/results]

Writes `scaling-ENV_ID.md`, `.json` and `.png` to `--out`.
"""

from __future__ import annotations

from evojax_rl.machine import use_xla_cpu_flags

# The results' machine line names the devices each size runs on (one per core, as its process gets them).
use_xla_cpu_flags()

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from evojax_rl import bench  # noqa: E402
from evojax_rl.bench import scaling  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--pops", type=int, nargs="+")
    parser.add_argument("--generations", type=int, default=4)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = parser.parse_args()
    if args.generations < 3:
        parser.error("--generations: at least 3 (generations 1 .. G-1 are timed)")
    pops = args.pops or scaling.FULL.get(args.env, scaling.FULL["LunarLander-v3"])
    report = scaling.report(scaling.measure_all({args.env: pops}, args.generations, tuple(args.set)))
    report.name = f"scaling-{args.env}"  # beside `evojax-rl bench scaling`'s scaling.*, one file set per env
    print("\n".join(report.table()))
    command = "python benchmarks/bench_scaling.py " + " ".join(sys.argv[1:])
    print("wrote", ", ".join(str(p) for p in bench.write(report, args.out, quick=False, command=command.strip())))


if __name__ == "__main__":
    main()
