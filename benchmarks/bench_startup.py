"""How long a CLI run takes to start, with a cold and a warm persistent compile cache, for one env
(`evojax-rl bench startup` runs the standard ones; the method: `evojax_rl.bench.startup`).

    python benchmarks/bench_startup.py [ENV_ID] [--generations 2]
"""

from __future__ import annotations

import argparse

from evojax_rl.bench import startup


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("env_id", nargs="?", default="LunarLander-v3")
    ap.add_argument("--generations", type=int, default=2)
    args = ap.parse_args()
    print("\n".join(startup.report(startup.measure(args.env_id, args.generations)).table()))


if __name__ == "__main__":
    main()
