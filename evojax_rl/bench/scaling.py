"""How a GA generation scales with the population: time per generation, real env-steps/s, compile time and peak
memory.

Each population size runs in a process of its own (so its peak memory is its own): `evojax_rl.evolve` with the
env's tuned settings, the population set, no stopping rule, on one XLA CPU device per core, the compile cache
off. Reported per size: compile seconds, the median seconds of generations 1 .. G-1 (generation 0 includes the
first dispatch), real env steps per generation and per second, and the process's peak resident memory
(`peak_memory_mib`: host memory, which on a CPU holds the XLA buffers too). The evaluation runs in chunks of
`eval.chunk` agents per device, so the env's memory stays bounded; the GA's own arrays grow with the population.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

from evojax_rl.bench import Report, method
from evojax_rl.machine import use_xla_cpu_flags

FULL = {"CartPole-v1": [2 ** k for k in range(6, 21, 2)], "LunarLander-v3": [2 ** k for k in range(6, 17, 2)]}
QUICK = {"CartPole-v1": [64, 1024, 16384]}


def one_size(env_id: str, pop: int, generations: int, assignments: tuple[str, ...] = ()) -> dict:
    """One run's figures, in this process."""
    import jax

    import envs
    from evojax_rl import settings
    from evojax_rl.trainer import evolve

    env = envs.make(env_id)
    resolved = settings.resolve(env_id, assignments=assignments,
                                overrides={"pop": pop, "generations": generations, "termination.target": None})
    config, params, evaluation, termination = settings.build(resolved, env)
    stamps, steps = [], []

    def progress(generation, metrics):
        stamps.append(time.perf_counter())
        steps.append(metrics["real_steps"])

    result = evolve(env, config, params, termination, evaluation=evaluation, seed=0, progress_fn=progress)
    seconds = statistics.median(b - a for a, b in zip(stamps, stamps[1:]))
    real = statistics.median(steps[1:])
    return dict(env_id=env_id, pop=pop, devices=len(jax.devices()), compile_s=result.compile_s,
                generation_s=seconds, real_steps_per_generation=real, real_steps_per_s=real / seconds,
                generations=generations, peak_mib=peak_memory_mib())


def peak_memory_mib() -> float:
    """This process's peak resident memory in MiB: Linux's `VmHWM`, the high-water mark of the process's own
    memory since it started its program (`ru_maxrss` would also count the parent's memory it was forked with)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure(env_id: str, pop: int, generations: int, assignments: tuple[str, ...] = ()) -> dict:
    """`one_size` in a fresh process (one XLA device per core), so that its peak memory is its own."""
    if generations < 3:
        raise ValueError(f"generations: {generations} is not allowed; allowed: >= 3 (generations 1 .. G-1 are timed)")
    env = dict(os.environ)
    use_xla_cpu_flags(env)
    command = [sys.executable, "-m", "evojax_rl.bench.scaling", env_id, str(pop), str(generations), *assignments]
    proc = subprocess.run(command, stdout=subprocess.PIPE, text=True, env=env)
    if proc.returncode:
        raise RuntimeError(f"{env_id} at population {pop} failed (exit status {proc.returncode})")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _figure(fig, rows):
    axes = fig.subplots(1, 3)
    for env_id in dict.fromkeys(r["env_id"] for r in rows):
        mine = [r for r in rows if r["env_id"] == env_id]
        pops = [r["pop"] for r in mine]
        for ax, key in zip(axes, ("generation_s", "real_steps_per_s", "peak_mib")):
            ax.loglog(pops, [r[key] for r in mine], "o-", label=env_id)
        axes[0].loglog(pops, [mine[-1]["generation_s"] * p / pops[-1] for p in pops], ":", color="grey")
    for ax, title in zip(axes, ("seconds per generation (dotted: linear)", "real env-steps/s", "peak memory (MiB)")):
        ax.set_xscale("log", base=2)
        ax.set(xlabel="population", title=title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)


def measure_all(plan: dict[str, list[int]], generations: int, assignments: tuple[str, ...] = ()) -> list[dict]:
    """`measure` for every env and population of `plan`, saying on stderr which one is running."""
    rows = []
    for env_id, pops in plan.items():
        for pop in pops:
            print(f"scaling: {env_id} at population {pop:,}: compiling and running {generations} generations",
                  file=sys.stderr, flush=True)
            rows.append(measure(env_id, pop, generations, assignments))
    return rows


def report(rows: list[dict]) -> Report:
    """`measure`'s rows as a report."""
    columns = [("env_id", "env", ""), ("pop", "population", ","), ("compile_s", "compile s", ".1f"),
               ("generation_s", "s per generation", ".3f"),
               ("real_steps_per_generation", "real env steps per generation", ",.0f"),
               ("real_steps_per_s", "real env-steps/s", ",.0f"), ("peak_mib", "peak memory MiB", ",.0f")]
    return Report("scaling", "One GA generation against the population", columns, rows,
                  notes=[method(__doc__)], figure=_figure)


def run(quick: bool) -> Report:
    """Full: CartPole-v1 at 2^6 .. 2^20 and LunarLander-v3 at 2^6 .. 2^16 (every other power), 4 generations.
    Quick: CartPole-v1 at 64, 1,024 and 16,384, 3 generations."""
    return report(measure_all(QUICK, 3) if quick else measure_all(FULL, 4))


if __name__ == "__main__":
    env_id, pop, generations, *assignments = sys.argv[1:]
    print(json.dumps(one_size(env_id, int(pop), int(generations), tuple(assignments))))
