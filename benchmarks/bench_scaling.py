"""How a GA generation scales with the population: time per generation, real env-steps/s, compile time and peak
memory, from 2^6 agents up.

    python benchmarks/bench_scaling.py [--env CartPole-v1] [--pops 64 256 ... 1048576] [--generations 4]
                                       [--set KEY=VALUE ...] [--out benchmarks/results]

Each population size runs in a process of its own (so its peak memory is its own): `evojax_rl.evolve` with the
env's tuned settings, `--pop`, no stopping rule, `--generations` generations, one XLA CPU device per core, the
compile cache off. Reported per size: compile seconds, the median seconds of generations 1 .. G-1 (generation 0
includes the first dispatch), real env steps per generation and per second, and the process's peak resident
memory (`ru_maxrss` of the child: host memory, which on a CPU is also the XLA buffers'). The evaluation runs in
chunks of `eval.chunk` agents per device, so memory beyond the population's own arrays stays bounded. Writes
`scaling-ENV.md`, `.json` (with the machine) and `.png` to `--out`.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402


DEFAULT_POPS = {"CartPole-v1": [2 ** k for k in range(6, 21, 2)], "LunarLander-v3": [2 ** k for k in range(6, 17, 2)]}


def one_size(env_id: str, pop: int, generations: int, overrides: list[str]) -> dict:
    """Runs in the child: one run's figures (printed as JSON by `main`)."""
    import jax

    import envs
    from evojax_rl import evolve, settings

    env = envs.make(env_id)
    resolved = settings.resolve(env_id, assignments=tuple(overrides),
                                overrides={"pop": pop, "generations": generations, "termination.target": None})
    config, params, evaluation, termination = settings.build(resolved, env)
    stamps, steps = [], []

    def progress(generation, metrics):
        stamps.append(time.perf_counter())
        steps.append(metrics["real_steps"])

    result = evolve(env, config, params, termination, evaluation=evaluation, seed=0, progress_fn=progress)
    per_gen = [b - a for a, b in zip(stamps, stamps[1:])]
    seconds = statistics.median(per_gen)
    real = statistics.median(steps[1:])
    return dict(pop=pop, devices=len(jax.devices()), compile_s=result.compile_s, generation_s=seconds,
                real_steps_per_generation=real, real_steps_per_s=real / seconds, generations=generations)


def measure(env_id: str, pop: int, generations: int, overrides: list[str]) -> dict:
    """`one_size` in a fresh process, with that process's peak resident memory (MiB)."""
    command = [sys.executable, __file__, "--child", env_id, str(pop), str(generations), *overrides]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    if status:
        raise SystemExit(f"population {pop} failed (status {status})")
    return dict(json.loads(out.strip().splitlines()[-1]), peak_mib=usage.ru_maxrss / 1024)


def write(rows: list[dict], env_id: str, out: Path) -> None:
    """The table as markdown, the rows and the machine as JSON, and a PNG of the three curves."""
    import matplotlib

    from evojax_rl.machine import describe

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"scaling-{env_id}"
    machine = describe()
    lines = [f"# Scaling with the population: {env_id}", "",
             f"`python benchmarks/bench_scaling.py --env {env_id}`; {machine['summary']}.", "",
             "| population | compile s | s per generation | real env steps per generation | real env-steps/s "
             "| peak memory MiB |", "|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['pop']:,} | {r['compile_s']:.1f} | {r['generation_s']:.3f} "
              f"| {r['real_steps_per_generation']:,.0f} | {r['real_steps_per_s']:,.0f} | {r['peak_mib']:,.0f} |"
              for r in rows]
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")
    stem.with_suffix(".json").write_text(json.dumps(dict(env_id=env_id, machine=machine, rows=rows), indent=1))

    pops = [r["pop"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, key, label in zip(axes, ("generation_s", "real_steps_per_s", "peak_mib"),
                              ("seconds per generation", "real env-steps/s", "peak memory (MiB)")):
        ax.loglog(pops, [r[key] for r in rows], "o-")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("population")
        ax.set_title(label)
        ax.grid(True, which="both", alpha=0.3)
    first = rows[0]
    axes[0].loglog(pops, [first["generation_s"] * p / first["pop"] for p in pops], "--", color="grey",
                   label="linear in the population")
    axes[0].legend()
    fig.suptitle(f"{env_id}: one GA generation against the population ({machine['summary']})", fontsize=9)
    fig.tight_layout()
    fig.savefig(stem.with_suffix(".png"), dpi=100)


def main() -> None:
    if sys.argv[1:2] == ["--child"]:
        env_id, pop, generations, *overrides = sys.argv[2:]
        print(json.dumps(one_size(env_id, int(pop), int(generations), overrides)))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--pops", type=int, nargs="+")
    parser.add_argument("--generations", type=int, default=4)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = parser.parse_args()
    if args.generations < 3:
        parser.error("--generations: at least 3 (generations 1 .. G-1 are timed)")
    rows = []
    print("population | compile s | s per generation | real steps per generation | real steps/s | peak MiB")
    for pop in args.pops or DEFAULT_POPS.get(args.env, DEFAULT_POPS["LunarLander-v3"]):
        print(f"population {pop}: compiling and running {args.generations} generations ...", file=sys.stderr,
              flush=True)
        r = measure(args.env, pop, args.generations, args.set)
        rows.append(r)
        print(f"{pop} | {r['compile_s']:.1f} | {r['generation_s']:.3f} | {r['real_steps_per_generation']:,.0f} | "
              f"{r['real_steps_per_s']:,.0f} | {r['peak_mib']:,.0f}", flush=True)
    write(rows, args.env, args.out)
    print(f"wrote {args.out / f'scaling-{args.env}'}.md/.json/.png")


if __name__ == "__main__":
    main()
