"""The vectorised GA against the same GA run the way the paper ran it: time per generation, in the same run.

Sequential: NumPy operators (tournament selection, uniform crossover, Gaussian mutation, elites: the tuned
preset's strategy) and every agent's episodes played one after another in Gymnasium's own env with a NumPy forward
pass (`evojax_rl.deploy`). Vectorised: `evojax_rl.evolve` with the env's tuned settings on the local devices (one
per core on a CPU). Both evaluate the same populations: each generation of the vectorised run is timed, and the
population it evaluated is then played sequentially. Where a population is too large to play whole, a sample of
its agents (the first ones) is played and its time scaled to the population ("sampled"). Generations `skip` to
`generations - 1` are timed (generation 0's time includes the first dispatch).
"""

from __future__ import annotations

import statistics
import time

import gymnasium
import numpy as np

import envs
from evojax_rl import settings
from evojax_rl.trainer import evolve
from evojax_rl.bench import Report, method
from evojax_rl.deploy import NumpyPolicy, play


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
    """Median seconds per generation of both sides (generations `skip` .. `generations - 1`), their ratio, the
    vectorised side's env steps per generation and compile seconds, for one env and population; under
    "per_generation", each timed generation's seconds and env steps of both sides (the sequential side's steps are
    those of its played agents only, `played` of them)."""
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
        rows.append({"generation": g, "ours_s": float(ours[g - 1]), "sequential_s": seconds,
                     "ours_steps": float(result.history[g]["real_steps"]), "sequential_steps": steps,
                     "played": played})
    gym.close()
    ours_s = statistics.median(r["ours_s"] for r in rows)
    seq_s = statistics.median(r["sequential_s"] for r in rows)
    return {"env_id": env_id, "pop": pop, "episodes": evaluation.episodes, "ours_s": ours_s, "sequential_s": seq_s,
            "ratio": seq_s / ours_s, "ours_steps": statistics.median(r["ours_steps"] for r in rows),
            "sampled": rows[0]["played"] < pop, "compile_s": result.compile_s, "per_generation": rows}


def _figure(fig, rows):
    ax = fig.subplots()
    labels = [f"{r['env_id']}\npop {r['pop']:,}" for r in rows]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r["sequential_s"] for r in rows], 0.4, label="sequential (Gymnasium, NumPy)")
    ax.bar(x + 0.2, [r["ours_s"] for r in rows], 0.4, label="vectorised (evojax-rl)")
    for i, r in enumerate(rows):
        ax.annotate(f"{r['ratio']:,.1f}x", (i, max(r["sequential_s"], r["ours_s"])), ha="center", va="bottom",
                    fontsize=8)
    ax.set_yscale("log")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("seconds per generation")
    ax.legend(fontsize=8)


def report(rows: list[dict]) -> Report:
    """`measure`'s rows as a report."""
    columns = [("env_id", "env", ""), ("pop", "pop", ","), ("episodes", "episodes/agent", "d"),
               ("ours_s", "vectorised s/gen", ".3f"), ("sequential_s", "sequential s/gen", ".2f"),
               ("sampled", "sampled", ""), ("ratio", "ratio", ",.1f"), ("ours_steps", "env steps/gen", ",.0f"),
               ("compile_s", "compile s", ".1f")]
    return Report("sequential", "A GA generation: vectorised against sequential", columns, rows,
                  notes=[method(__doc__)], figure=_figure)


def per_generation_report(rows: list[dict]) -> Report:
    """`measure`'s rows, one table row per timed generation, and a row of each window's totals ("all timed")."""
    lines = []
    for row in rows:
        timed = row["per_generation"]
        total = {key: sum(g[key] for g in timed)
                 for key in ("ours_s", "sequential_s", "ours_steps", "sequential_steps", "played")}
        for g in [*timed, {"generation": "all timed", **total}]:
            lines.append({"env_id": row["env_id"], "pop": row["pop"], **g, "ratio": g["sequential_s"] / g["ours_s"]})
    columns = [("env_id", "env", ""), ("pop", "pop", ","), ("generation", "generation", ""),
               ("ours_s", "vectorised s", ".3f"), ("sequential_s", "sequential s", ".2f"), ("ratio", "ratio", ".1f"),
               ("ours_steps", "env steps (vectorised)", ",.0f"),
               ("sequential_steps", "env steps (sequential, of the agents played)", ","),
               ("played", "agents played", ",")]
    return Report("sequential", "A GA generation: vectorised against sequential, per generation", columns, lines)


def run(quick: bool) -> Report:
    """Full: CartPole-v1, MountainCar-v0 and LunarLander-v3 at pop 50, 1,000 and 10,000 (generations 1-3 timed,
    at most 100 agents played sequentially). Quick: CartPole-v1 at 50 and 1,000 (generations 1-2, 20 agents)."""
    generations, sample = (3, 20) if quick else (4, 100)
    plan = ([("CartPole-v1", p) for p in (50, 1000)] if quick else
            [(e, p) for e in ("CartPole-v1", "MountainCar-v0", "LunarLander-v3") for p in (50, 1000, 10000)])
    return report([measure(env_id, pop, generations, 1, sample, 0, ()) for env_id, pop in plan])
