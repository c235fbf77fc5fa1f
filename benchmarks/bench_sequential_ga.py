"""The vectorised GA against the same GA run the way the paper ran it: time per generation, in the same run.

Sequential: NumPy operators (tournament selection, uniform crossover, Gaussian mutation, elites: the tuned
preset's strategy) and every agent's episodes played one after another in Gymnasium's own env with a NumPy forward
pass (`evojax_rl.deploy`). Vectorised: `evojax_rl.evolve` with the env's tuned settings, one XLA CPU device per
core. Both evaluate the same populations: each generation of the vectorised run is timed, and the population it
evaluated is then played sequentially. Where a population is too large to play whole, a sample of its agents
(`--sample`, the first ones) is played and its time scaled to the population (printed as "sampled").

    python benchmarks/bench_sequential_ga.py [--envs CartPole-v1 LunarLander-v3] [--pops 50 1000 10000]
                                             [--generations 4] [--skip 1] [--sample 100] [--seed 0]
                                             [--set KEY=VALUE ...]

Generations `--skip` to `--generations - 1` are timed (generation 0's time includes the first dispatch); a later
window times populations further into a run, whose episodes are longer. `--set` overrides the tuned settings for
both sides (e.g. a larger `eval.chunk` at a large population).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import gymnasium  # noqa: E402
import jax  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from evojax_rl import evolve, settings  # noqa: E402
from evojax_rl.deploy import NumpyPolicy, play  # noqa: E402


def numpy_tell(rng: np.random.Generator, population: np.ndarray, fitness: np.ndarray, config, params) -> np.ndarray:
    """One generation of the same strategy in NumPy: `[pop, D]` children of `population` scored by `fitness`."""
    pop, genes = population.shape
    elite = population[np.argsort(-fitness)[:config.elites]]
    children = pop - config.elites

    def tournament(n):
        contestants = rng.integers(0, pop, (n, config.tournament_size))
        return population[contestants[np.arange(n), np.argmax(fitness[contestants], axis=1)]]

    pairs = -(-children // 2)
    first, second = tournament(pairs), tournament(pairs)
    crossed = rng.random(pairs) < params.crossover_rate
    swap = (rng.random((pairs, genes)) < 0.5) & crossed[:, None]
    child = np.concatenate([np.where(swap, second, first), np.where(swap, first, second)])[:children]
    mutated = rng.random(child.shape) < params.mutation_rate
    child = child + mutated * rng.normal(0.0, params.mutation_sigma, child.shape).astype(np.float32)
    return np.concatenate([elite, child]).astype(np.float32)


def sequential_generation(env, spec, population: np.ndarray, episodes: int, sample: int, rng, config, params):
    """(seconds for the whole population, env steps played, agents played): the sample's episodes one after
    another in Gymnasium, scaled to the population, plus the NumPy `tell` on the whole population."""
    played = population[:sample]
    fitness = np.zeros(len(population), np.float32)
    steps = 0
    start = time.perf_counter()
    for i, genome in enumerate(played):
        policy = NumpyPolicy(spec, genome)
        results = [play(env, policy, seed=1000 * i + e) for e in range(episodes)]
        fitness[i] = np.mean([r for r, _ in results])
        steps += sum(n for _, n in results)
    evaluation = (time.perf_counter() - start) * len(population) / len(played)
    start = time.perf_counter()
    numpy_tell(rng, population, fitness, config, params)
    return evaluation + time.perf_counter() - start, steps, len(played)


def measure(env_id: str, pop: int, generations: int, skip: int, sample: int, seed: int,
            assignments: tuple[str, ...]) -> dict:
    env = envs.make(env_id)
    resolved = settings.resolve(env_id, assignments=assignments, overrides={
        "pop": pop, "generations": generations, "seed": seed, "termination.target": None, "eval.episodes": 1,
        "eval.candidates": 1})
    config, params, evaluation, termination = settings.build(resolved, env)
    stamps, evaluated = [], []

    def on_snapshot(snapshot):
        if snapshot.history:
            evaluated.append(snapshot.evaluated)  # kept on the devices: no transfer inside the timed loop

    result = evolve(env, config, params, termination, evaluation=evaluation, seed=seed,
                    progress_fn=lambda g, m: stamps.append(time.perf_counter()), snapshot_fn=on_snapshot)
    ours = np.diff(stamps)  # ours[g - 1]: generation g, from the end of generation g - 1 to its own end
    gym = gymnasium.make(env_id)
    rng = np.random.default_rng(seed)
    rows = []
    for g in range(skip, generations):
        seconds, steps, played = sequential_generation(gym, config.policy, np.asarray(evaluated[g]),
                                                       evaluation.episodes,
                                                       min(sample, pop), rng, config, params)
        rows.append((ours[g - 1], seconds, result.history[g]["real_steps"], steps, played))
    gym.close()
    ours_s = statistics.median(r[0] for r in rows)
    seq_s = statistics.median(r[1] for r in rows)
    return {"env_id": env_id, "pop": pop, "episodes": evaluation.episodes, "ours_s": ours_s, "sequential_s": seq_s,
            "ratio": seq_s / ours_s, "ours_steps": statistics.median(r[2] for r in rows),
            "sampled": rows[0][4] < pop, "compile_s": result.compile_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "MountainCar-v0", "LunarLander-v3"])
    parser.add_argument("--pops", nargs="+", type=int, default=[50, 1000, 10000])
    parser.add_argument("--generations", type=int, default=4, help="generations run")
    parser.add_argument("--skip", type=int, default=1, help="generations run before the timed ones (>= 1)")
    parser.add_argument("--sample", type=int, default=100, help="agents played sequentially at most")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="assignments")
    args = parser.parse_args()
    if not 1 <= args.skip < args.generations:
        parser.error(f"--skip: {args.skip} is out of range; allowed: 1 to --generations - 1")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, "
          f"{len(jax.devices())} XLA devices; median over generations {args.skip}-{args.generations - 1}; "
          f"settings: tuned{''.join(' ' + a for a in args.assignments)}")
    print("| env | pop | episodes/agent | vectorised s/gen | sequential s/gen | ratio | env steps/gen | compile s |")
    print("|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        for pop in args.pops:
            r = measure(env_id, pop, args.generations, args.skip, args.sample, args.seed, tuple(args.assignments))
            sampled = " (sampled)" if r["sampled"] else ""
            print(f"| {env_id} | {pop} | {r['episodes']} | {r['ours_s']:.3f} | {r['sequential_s']:.2f}{sampled} | "
                  f"{r['ratio']:.0f}x | {r['ours_steps']:,.0f} | {r['compile_s']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
