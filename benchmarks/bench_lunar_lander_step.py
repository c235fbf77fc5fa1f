"""Where a LunarLander step's time goes: the latency of one batched step against the lanes of one device, by phase.

A population (the champion of `--run` with Gaussian noise, sigma 0.1, on every gene, as
`bench_lunar_lander_lanes.py` builds it) plays from reset for a few hundred steps, finished lanes stepping on as
they lie; its states are taken at the `--phases` steps: 0 is free flight, ~100 the first touchdowns, ~200 and
later most agents on the ground (landed, landing or crashed). Each lane count steps the first N lanes of each
snapshot once, `jit(vmap(step))` on one XLA device, with Box2D's 180/60 iterations and again with 1/1 (the
iteration counts are dynamic env params: one compiled program), so that a step splits into the velocity and
position iterations and the rest (collision, continuous collision, the island set-up, the observation).
Reported per lane count and phase: the share of lanes in contact, the median of 5 calls in ms, lane-steps per
second, and the ms of the rest.

    python benchmarks/bench_lunar_lander_step.py --run RUN_DIR [--lanes 64 256 1024 4096 16384]
                                                 [--phases 0 100 200 300] [--out benchmarks/results]
"""

from __future__ import annotations

from evojax_rl.machine import use_xla_cpu_flags

use_xla_cpu_flags(devices=1)  # before jax starts

import argparse  # noqa: E402
import functools  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from evojax_rl import policy, run_dir  # noqa: E402
from evojax_rl.bench import Report, method, write  # noqa: E402
from evojax_rl.bench.timing import compile_timed, median_call_seconds  # noqa: E402

CALLS = 5


def snapshots(run: str, lanes: int, phases: list[int]):
    """{phase: env states `[lanes]`} of the noisy champion population, and the env."""
    env_id, spec, champion = run_dir.load_champion(run)
    env = envs.make(env_id)
    genomes = jnp.asarray(champion)[None] + 0.1 * jax.random.normal(jax.random.key(0), (lanes, champion.size))
    layers = policy.unflatten(spec, genomes)

    def one(state_obs, key):
        state, obs = state_obs
        action = policy.apply(spec, layers, obs[:, None, :])[:, 0]
        obs, state, *_ = jax.vmap(env.step)(jax.random.split(key, lanes), state, action)
        return (state, obs), None

    @functools.partial(jax.jit, static_argnums=2)
    def play(carry, key, steps):
        return jax.lax.scan(one, carry, jax.random.split(key, steps))[0]

    obs, state = jax.vmap(env.reset)(jax.random.split(jax.random.key(1), lanes))
    carry, out, done = (state, obs), {}, 0
    for phase in sorted(phases):
        print(f"step: playing {lanes} lanes to step {phase}", file=sys.stderr, flush=True)
        if phase > done:
            carry = play(carry, jax.random.key(phase), phase - done)
        done = phase
        out[phase] = carry[0]
    return env, out


def measure(run: str, lane_counts: list[int], phases: list[int]) -> list[dict]:
    env, states = snapshots(run, max(lane_counts), phases)
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    faithful = env.default_params
    one_iteration = faithful.replace(velocity_iterations=1, position_iterations=1)
    rows = []
    for n in lane_counts:
        keys = jax.random.split(jax.random.key(2), n)
        actions = jnp.asarray(np.random.default_rng(0).integers(0, 4, n), jnp.int32)
        first = jax.tree.map(lambda x: x[:n], states[phases[0]])
        print(f"step: compiling for {n} lanes", file=sys.stderr, flush=True)
        compiled, compile_s = compile_timed(step, keys, first, actions, faithful)
        for phase in phases:
            state = jax.tree.map(lambda x: x[:n], states[phase])
            ms = {}
            for name, params in (("faithful", faithful), ("one", one_iteration)):
                jax.block_until_ready(compiled(keys, state, actions, params))
                ms[name] = median_call_seconds(lambda _: compiled(keys, state, actions, params), CALLS)[0] * 1e3
            rows.append(dict(lanes=n, phase=phase, contact=float(jnp.mean(jnp.any(state.contacts.count > 0, -1))),
                             ms=ms["faithful"], lane_steps_per_s=n / ms["faithful"] * 1e3, rest_ms=ms["one"],
                             iterations_ms=ms["faithful"] - ms["one"], compile_s=compile_s))
            print(f"step: {n} lanes, step {phase}: {ms['faithful']:.2f} ms", file=sys.stderr, flush=True)
    return rows


def _figure(fig, rows):
    left, right = fig.subplots(1, 2)
    for phase in sorted({r["phase"] for r in rows}):
        sel = [r for r in rows if r["phase"] == phase]
        lanes = [r["lanes"] for r in sel]
        left.plot(lanes, [r["ms"] for r in sel], marker="o", label=f"step {phase}")
        right.plot(lanes, [r["lane_steps_per_s"] for r in sel], marker="o", label=f"step {phase}")
    for ax, label in ((left, "ms per batched step"), (right, "lane-steps per second (one core)")):
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("lanes per device")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, help="a LunarLander-v3 run folder (its champion seeds the population)")
    ap.add_argument("--lanes", type=int, nargs="+", default=[64, 256, 1024, 4096, 16384])
    ap.add_argument("--phases", type=int, nargs="+", default=[0, 100, 200, 300])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    args = ap.parse_args()
    report = Report(
        name="lunar-lander-step", title="LunarLander-v3: one batched step against lanes per device",
        columns=[("lanes", "lanes", "d"), ("phase", "after step", "d"), ("contact", "lanes in contact", ".2f"),
                 ("ms", "ms per step", ".2f"), ("lane_steps_per_s", "lane-steps/s", ",.0f"),
                 ("rest_ms", "ms with 1/1 iterations", ".2f"), ("compile_s", "compile s", ".0f")],
        rows=measure(args.run, args.lanes, args.phases), notes=[method(__doc__)], figure=_figure)
    print("\n".join(report.table()))
    for path in write(report, args.out, quick=False, command="python benchmarks/bench_lunar_lander_step.py "
                      + " ".join(sys.argv[1:])):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
