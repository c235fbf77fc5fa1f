"""How fast the GA's evaluation (`evojax_rl.rollout.evaluate`) runs LunarLander-v3 under each lane schedule.

    python benchmarks/bench_lunar_lander_evaluation.py [--pop 1024] [--episodes 4] [--horizon 400] [--chunk 64]
                                                       [--schedules masked skip refill refill+skip]

A population of random agents (the tuned preset's network, genes uniform in [-1, 1]) plays `--episodes` episodes
each, cut at `--horizon` steps, sharded over 2 XLA host devices. Random LunarLander agents crash after ~90 steps
while a few hover until the horizon, so how the finished lanes are handled decides the speed:

* masked: every lane is stepped until the chunk's last episode ends (compaction off, as LunarLander must);
* skip: finished lanes are skipped step by step (`skip_done`);
* refill: a lane whose episode ends starts the next queued one (`refill`);
* refill+skip: both (the LunarLander presets' choice).

All schedules give bit-identical results (tests/test_rollout.py); the script checks the returns agree. Reported:
compile time, and the median wall time of `--repeats` calls, real env steps (those of running episodes) and
steps computed.
"""

from __future__ import annotations

from evojax_rl.machine import use_xla_cpu_flags

use_xla_cpu_flags(devices=2)  # before jax starts

import argparse  # noqa: E402
import functools  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from evojax_rl import settings  # noqa: E402
from evojax_rl.bench.timing import compile_timed, median_call_seconds  # noqa: E402
from evojax_rl.policy import random_genomes  # noqa: E402
from evojax_rl.rollout import evaluate  # noqa: E402
from evojax_rl.sharding import default_mesh  # noqa: E402

SCHEDULES = {"masked": {}, "skip": {"skip_done": True}, "refill": {"refill": True},
             "refill+skip": {"refill": True, "skip_done": True}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pop", type=int, default=1024)
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--horizon", type=int, default=400)
    ap.add_argument("--chunk", type=int, default=64, help="agents per block and device")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--schedules", nargs="+", default=list(SCHEDULES), choices=list(SCHEDULES))
    args = ap.parse_args()

    env = envs.make("LunarLander-v3")
    config, _, _, _ = settings.build(settings.resolve("LunarLander-v3"), env)
    genomes = random_genomes(jax.random.key(0), args.pop, config.num_params, 1.0)
    mesh = default_mesh(args.pop)
    print(f"devices: {jax.devices()}; pop {args.pop} x {args.episodes} episodes, horizon {args.horizon}, "
          f"chunk {args.chunk}")
    print("schedule | compile s | median call s | real env-steps/s | real steps | computed steps")
    reference = None
    for name in args.schedules:
        run = jax.jit(functools.partial(evaluate, env=env, spec=config.policy, episodes=args.episodes,
                                        horizon=args.horizon, chunk=args.chunk, compaction=(), mesh=mesh,
                                        **SCHEDULES[name]))
        compiled, compile_s = compile_timed(run, jax.random.key(1), genomes)
        wall, stats = median_call_seconds(lambda _: compiled(jax.random.key(1), genomes), args.repeats)
        returns = np.asarray(stats.returns)
        if reference is None:
            reference = returns
        assert np.array_equal(returns, reference), f"{name}: returns differ from {args.schedules[0]}'s"
        real = int(stats.real_steps.sum())
        print(f"{name} | {compile_s:.1f} | {wall:.2f} | {real / wall:,.0f} | {real:,} | "
              f"{int(stats.computed_steps.sum()):,}", flush=True)


if __name__ == "__main__":
    main()
