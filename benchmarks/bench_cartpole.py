"""CartPole-v1: real env-steps/s of the vectorised JAX evaluation against a sequential Gymnasium + NumPy loop, at
sizes of your choice (`evojax-rl bench evaluation` runs the standard ones; the method: `evojax_rl.bench.evaluation`).

    python benchmarks/bench_cartpole.py [--pops 256 4096 65536] [--repeats 5] [--chunk 4096] [--gym-episodes 100]
"""

from __future__ import annotations

from evojax_rl.machine import describe, use_xla_cpu_flags

use_xla_cpu_flags()  # before jax starts

import argparse  # noqa: E402

from evojax_rl.bench import evaluation  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pops", type=int, nargs="+", default=[256, 4096, 65536])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--chunk", type=int, default=4096)
    parser.add_argument("--gym-episodes", type=int, default=100, help="sequential episodes timed per population")
    args = parser.parse_args()
    print(f"machine: {describe()['summary']}")
    print("\n".join(evaluation.report(evaluation.measure(args.pops, args.repeats, args.chunk,
                                                          args.gym_episodes)).table()))


if __name__ == "__main__":
    main()
