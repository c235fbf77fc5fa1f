"""The vectorised GA against the same GA run the way the paper ran it, time per generation, at sizes of your
choice (`evojax-rl bench sequential` runs the standard ones; the method: `evojax_rl.bench.sequential`).

    python benchmarks/bench_sequential_ga.py [--envs CartPole-v1 LunarLander-v3] [--pops 50 1000 10000]
                                             [--generations 4] [--skip 1] [--sample 100] [--repeats 3]
                                             [--seed 0] [--set KEY=VALUE ...]

Generations `--skip` to `--generations - 1` are timed, each `--repeats` times on both sides, alternating; a later
window times populations further into a run, whose episodes are longer. After the table of medians come each timed
generation's row and the ratio of the window's totals. `--set` overrides the tuned settings for both sides (e.g. a
larger `eval.chunk` at a large population).
"""

from __future__ import annotations

from evojax_rl.machine import describe, use_xla_cpu_flags

use_xla_cpu_flags()  # before jax starts

import argparse  # noqa: E402

from evojax_rl.bench import sequential  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "MountainCar-v0", "LunarLander-v3"])
    parser.add_argument("--pops", nargs="+", type=int, default=[50, 1000, 10000])
    parser.add_argument("--generations", type=int, default=4, help="generations run")
    parser.add_argument("--skip", type=int, default=1, help="generations run before the timed ones (>= 1)")
    parser.add_argument("--sample", type=int, default=100, help="agents played sequentially at most")
    parser.add_argument("--repeats", type=int, default=3, help="timings of each generation on both sides (>= 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="assignments")
    args = parser.parse_args()
    if not 1 <= args.skip < args.generations:
        parser.error(f"--skip: {args.skip} is out of range; allowed: 1 to --generations - 1")
    if args.repeats < 1:
        parser.error(f"--repeats: {args.repeats} is out of range; allowed: >= 1")
    print(f"machine: {describe()['summary']}; median over generations {args.skip}-{args.generations - 1}; "
          f"repeats: {args.repeats}; "
          f"settings: tuned{''.join(' ' + a for a in args.assignments)}")
    rows = [sequential.measure(env_id, pop, args.generations, args.skip, args.sample, args.seed,
                               tuple(args.assignments), args.repeats) for env_id in args.envs for pop in args.pops]
    print("\n".join(sequential.report(rows).table()))
    print("\nPer generation:\n")
    print("\n".join(sequential.per_generation_report(rows).table()))


if __name__ == "__main__":
    main()
