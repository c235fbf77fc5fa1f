"""A study's or sweep's runs vmapped against the same runs one after another: LunarLander evaluations.

    python benchmarks/bench_vmapped_runs.py --run RUN_DIR [--runs 4] [--pop 64] [--chunk 64]
                                            [--population trained|random]

`evojax-rl experiment` and `evojax-rl sweep` batch whole GA runs with `jax.vmap`, so every branch and loop of the
env step runs under a second vmap (runs x lanes). This times `--runs` evaluations of `--pop` agents x 4 common
episodes (the tuned preset's schedule: refill + skip, `--chunk` agents per block) as one vmapped program against
the same evaluations called one after another, on one XLA device, and checks that both give the same returns bit
for bit. The population is as in `bench_lunar_lander_lanes.py` (the champion of RUN_DIR with noise, or uniform
genes). Reported: compile seconds of each program, the median of 3 calls, their ratio, and how many returns are
equal.
"""

from __future__ import annotations

import argparse
import functools

import jax
import numpy as np

import envs
from bench_lunar_lander_lanes import EPISODES, population
from evojax_rl import run_dir
from evojax_rl.bench.timing import compile_timed, median_call_seconds
from evojax_rl.rollout import evaluate


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, help="a LunarLander-v3 run folder (its champion seeds the population)")
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--pop", type=int, default=64)
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--population", choices=("trained", "random"), default="trained")
    args = ap.parse_args()

    env_id, spec, champion = run_dir.load_champion(args.run)
    env = envs.make(env_id)
    genomes = population(args.population, champion, args.runs * args.pop).reshape(args.runs, args.pop, -1)
    keys = jax.random.split(jax.random.key(1), args.runs)
    run = functools.partial(evaluate, env=env, spec=spec, episodes=EPISODES, chunk=args.chunk, horizon=1000,
                            compaction=(), skip_done=True, refill=True)
    one, one_compile_s = compile_timed(jax.jit(run), keys[0], genomes[0])
    many, many_compile_s = compile_timed(jax.jit(jax.vmap(run)), keys, genomes)
    apart, outs = median_call_seconds(lambda _: [one(keys[r], genomes[r]) for r in range(args.runs)], 3)
    together, out = median_call_seconds(lambda _: many(keys, genomes), 3)
    returns_apart = np.stack([np.asarray(o.returns) for o in outs])
    returns_together = np.asarray(out.returns)
    equal = int((returns_apart == returns_together).sum())
    print(f"{env_id}, {args.population} population: {args.runs} runs x {args.pop} agents x {EPISODES} episodes, "
          f"chunk {args.chunk}, one device; compile s: one run {one_compile_s:.0f}, vmapped runs {many_compile_s:.0f}")
    print(f"one after another {apart:.2f} s, vmapped {together:.2f} s, ratio {together / apart:.2f}; returns equal "
          f"{equal}/{returns_apart.size}, largest difference {np.abs(returns_apart - returns_together).max():.3g}")


if __name__ == "__main__":
    main()
