"""Throughput of the JAX LunarLander-v3 beside Gymnasium's, and speed against fidelity for cheaper solvers.

    python benchmarks/bench_lunar_lander.py [--pops 256 4096 16384] [--chunks 0 256] [--steps 100]
                                           [--fidelity-seeds 50]

What is measured:
* JAX: `jit` of a `lax.scan` over `--steps` steps from a keyed reset, Gymnasium's heuristic as the policy
  (vmapped), done-masked: only the steps of agents whose episode is still running are counted ("real" env
  steps). The population is sharded over the host's CPU devices with `jax.shard_map` (this script asks XLA for
  2 host devices, one per core, before importing jax), so each core runs its own half in lockstep. Compile time
  is timed separately (first call); throughput is the median of `--repeats` timed calls. With `--chunks`, each
  device also runs its agents in blocks (`lax.map`), the way `evojax_rl.rollout` evaluates a population.
* Gymnasium: one `LunarLander-v3` in a Python loop with the heuristic policy (and with random actions), resets
  included, in the same run.
* Speed vs fidelity: the velocity / position iteration counts are dynamic `Params`, so one compiled program
  serves every setting; fidelity is the outcome agreement (landed / crashed / out of bounds / truncated) of the
  heuristic replayed on Gymnasium's random stream for `--fidelity-seeds` seeds.
"""

from __future__ import annotations

import os

from evojax_rl.machine import use_xla_cpu_flags

use_xla_cpu_flags(devices=2)  # before jax starts

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, PartitionSpec as P  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from envs.lunar_lander import env as E  # noqa: E402
from envs.testing import lunar_lander_gym, lunar_lander_heuristic, lunar_lander_replay  # noqa: E402
from evojax_rl.bench.timing import median_call_seconds  # noqa: E402


def make_rollout(steps: int, chunk: int = 0):
    """(keys [pop, 2], params) -> real env steps, as one sharded, compiled program.

    `chunk` > 0: each device runs its agents in blocks of `chunk` one after another (`lax.map`), as
    `evojax_rl.rollout` does. 0: all of a device's agents at once.
    """
    mesh = Mesh(np.array(jax.devices()), ("pop",))

    def block(keys, params):
        obs, state = jax.vmap(E.reset, in_axes=(0, None))(keys, params)

        def body(carry, t):
            obs, state, done, count = carry
            action = jax.vmap(lunar_lander_heuristic.discrete)(obs)
            step_keys = jax.vmap(lambda k: jax.random.fold_in(k, t))(keys)
            obs, state, _, terminated, truncated = jax.vmap(E.step_discrete, in_axes=(0, 0, 0, None))(
                step_keys, state, action, params)
            count = count + jnp.sum(~done)
            return (obs, state, done | terminated | truncated, count), None

        init = (obs, state, jnp.zeros(keys.shape[0], bool), jnp.int32(0))
        (_, _, _, count), _ = jax.lax.scan(body, init, jnp.arange(steps))
        return count

    def shard(keys, params):
        size = min(chunk, keys.shape[0]) if chunk else keys.shape[0]
        blocks = keys.reshape(keys.shape[0] // size, size, *keys.shape[1:])
        counts = jax.lax.map(lambda k: block(k, params), blocks)
        return jax.lax.psum(jnp.sum(counts), "pop")[None]

    fn = jax.shard_map(shard, mesh=mesh, in_specs=(P("pop"), P()), out_specs=P(), check_vma=False)
    return jax.jit(fn)


def time_jax(rollout, pop, params, repeats):
    keys = jax.random.split(jax.random.PRNGKey(pop), pop)
    t0 = time.perf_counter()
    int(rollout(keys, params)[0])
    compile_s = time.perf_counter() - t0
    wall, counts = median_call_seconds(
        lambda r: rollout(jax.random.split(jax.random.PRNGKey(pop + r + 1), pop), params), repeats)
    count = int(counts[0])
    return count / wall, compile_s, wall, count


def time_gym(policy: str, seconds: float):
    import gymnasium as gym
    from gymnasium.envs.box2d.lunar_lander import heuristic as gym_heuristic

    env = gym.make("LunarLander-v3")
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    steps, episodes, t0 = 0, 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        action = gym_heuristic(env, obs) if policy == "heuristic" else int(rng.integers(4))
        obs, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            episodes += 1
            obs, _ = env.reset(seed=episodes)
    return steps / (time.perf_counter() - t0)


def fidelity(seeds, params_list):
    """Outcome agreement with Gymnasium's heuristic episodes for each Params (one compiled replay)."""
    ref = np.array([lunar_lander_gym.gym_episode(s) for s in seeds])
    draws = [lunar_lander_gym.draws(s, 1000) for s in seeds]
    stack = lambda k: jnp.asarray(np.stack([d[k] for d in draws]))  # noqa: E731
    run = jax.jit(jax.vmap(
        lambda h, f, d, p: lunar_lander_replay.episode(lunar_lander_heuristic.discrete, h, f, 0, 0, d, p, False),
        in_axes=(0, 0, 0, None)))
    out = []
    for params in params_list:
        ret, _, code = run(stack("heights"), stack("force"), stack("dispersion"), params)
        code = np.asarray(code)
        out.append((float(np.mean(code == ref[:, 2])), float(np.mean(np.asarray(ret))), float(ref[:, 0].mean())))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pops", type=int, nargs="+", default=[256, 4096, 16384])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--gym-seconds", type=float, default=5.0)
    ap.add_argument("--fidelity-seeds", type=int, default=50)
    ap.add_argument("--fidelity-pop", type=int, default=4096)
    ap.add_argument("--chunks", type=int, nargs="+", default=[0, 256],
                    help="agents per block and device (0: all at once); one table row per pop and chunk")
    args = ap.parse_args()

    print(f"devices: {jax.devices()}")
    gym_h = time_gym("heuristic", args.gym_seconds)
    gym_r = time_gym("random", args.gym_seconds)
    print(f"gymnasium LunarLander-v3, 1 process: heuristic {gym_h:,.0f} steps/s, random {gym_r:,.0f} steps/s")

    params = E.Params()
    print("\npop | chunk | real env-steps/s | ratio vs gym (heuristic) | compile+first call s | median call s")
    for chunk in args.chunks:
        rollout = make_rollout(args.steps, chunk)
        for pop in args.pops:
            sps, compile_s, wall, count = time_jax(rollout, pop, params, args.repeats)
            print(f"{pop} | {chunk or 'all'} | {sps:,.0f} | {sps / gym_h:.1f}x | {compile_s:.1f} | {wall:.2f} "
                  f"({count} real steps)", flush=True)
    if args.fidelity_seeds < 1:
        return
    rollout = make_rollout(args.steps, args.chunks[-1])
    settings = [(180, 60), (100, 60), (50, 20), (20, 10), (10, 5)]
    plist = [E.Params(velocity_iterations=v, position_iterations=p) for v, p in settings]
    fid = fidelity(range(args.fidelity_seeds), plist)
    print(f"\nspeed vs fidelity (pop {args.fidelity_pop}, chunk {args.chunks[-1] or 'all'}; heuristic replay of "
          f"seeds 0..{args.fidelity_seeds - 1})")
    print("velocity its | position its | real env-steps/s | outcome agreement | mean return jax (gym)")
    for (v, p), prm, (agree, ret, ret_gym) in zip(settings, plist, fid):
        sps, _, _, _ = time_jax(rollout, args.fidelity_pop, prm, args.repeats)
        print(f"{v} | {p} | {sps:,.0f} | {agree:.1%} | {ret:.1f} ({ret_gym:.1f})")


if __name__ == "__main__":
    main()
