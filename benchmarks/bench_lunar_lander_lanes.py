"""How the GA's LunarLander evaluation scales with the lanes each device steps at once, and where the time goes.

    python benchmarks/bench_lunar_lander_lanes.py --run RUN_DIR [--population trained|random]
                                                   [--sizes 192x64 1024x256 1024x512] [--horizon 1000]
                                                   [--iterations 180/60 1/1 180/1 1/60]

`--sizes POPxCHUNK`: POP agents x 4 common episodes, refill + skip (the tuned preset's schedule) with CHUNK agents
per block and device, so each device steps CHUNK x 4 lanes. The population is the champion of `RUN_DIR` with
Gaussian noise (sigma 0.1) on every gene (`trained`: agents that land, crash and hover as a late generation
does) or genes uniform in [-1, 1] (`random`: a first generation, most crashing within ~90 steps). Sharded over 2
XLA host devices. `--iterations VEL/POS` reruns the same compiled program with other Box2D iteration counts
(they are dynamic env params) to split a step's cost into velocity iterations, position iterations and the rest;
the trajectories then differ, so compare the times, not the returns. Reported: compile time, median of 2 calls,
real env steps (of running episodes) per second, and the same as microseconds per lane-step on one core.
"""

from __future__ import annotations

from evojax_rl.machine import use_xla_cpu_flags

use_xla_cpu_flags(devices=2)  # before jax starts

import argparse  # noqa: E402
import functools  # noqa: E402

import jax  # noqa: E402

import envs  # noqa: E402
from evojax_rl import run_dir  # noqa: E402
from evojax_rl.bench.timing import compile_timed, median_call_seconds  # noqa: E402
from evojax_rl.rollout import evaluate  # noqa: E402
from evojax_rl.sharding import default_mesh  # noqa: E402

EPISODES = 4


def population(kind: str, champion, pop: int) -> jax.Array:
    key = jax.random.key(0)
    if kind == "trained":
        return champion[None] + 0.1 * jax.random.normal(key, (pop, champion.size))
    return jax.random.uniform(key, (pop, champion.size), minval=-1.0, maxval=1.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, help="a LunarLander-v3 run folder (its champion seeds the population)")
    ap.add_argument("--population", choices=("trained", "random"), default="trained")
    ap.add_argument("--sizes", nargs="+", default=["192x64", "1024x256", "1024x512"], metavar="POPxCHUNK")
    ap.add_argument("--horizon", type=int, default=1000)
    ap.add_argument("--iterations", nargs="+", default=["180/60"], metavar="VEL/POS")
    args = ap.parse_args()

    env_id, spec, champion = run_dir.load_champion(args.run)
    env = envs.make(env_id)
    print(f"{env_id}, {args.population} population, {EPISODES} episodes per agent, horizon {args.horizon}, "
          f"devices {len(jax.devices())}")
    print("pop x chunk | lanes per device | velocity/position iterations | compile s | median call s | "
          "real env-steps/s | us per lane-step per core | mean episode length")
    for size in args.sizes:
        pop, chunk = (int(x) for x in size.split("x"))
        genomes = population(args.population, champion, pop)
        run = jax.jit(functools.partial(evaluate, env=env, spec=spec, episodes=EPISODES, chunk=chunk,
                                        horizon=args.horizon, compaction=(), skip_done=True, refill=True,
                                        mesh=default_mesh(pop)))
        compiled, compile_s = compile_timed(run, jax.random.key(1), genomes, env_params=env.default_params)
        for its in args.iterations:
            vel, pos = (int(x) for x in its.split("/"))
            params = env.default_params.replace(velocity_iterations=vel, position_iterations=pos)
            wall, stats = median_call_seconds(
                lambda repeat: compiled(jax.random.key(1 + repeat), genomes, env_params=params), 2)
            real = int(stats.real_steps.sum())
            cores = len(jax.devices())
            print(f"{pop} x {chunk} | {chunk * EPISODES} | {vel}/{pos} | {compile_s:.0f} | {wall:.2f} | "
                  f"{real / wall:,.0f} | {wall * cores / real * 1e6:.1f} | {real / (pop * EPISODES):.0f}", flush=True)


if __name__ == "__main__":
    main()
