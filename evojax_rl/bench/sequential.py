"""The vectorised GA against the same GA run the way the paper ran it: time per generation, in the same run.

Sequential: NumPy operators (tournament selection, uniform crossover, Gaussian mutation, elites: the tuned
preset's strategy) and every agent's episodes played one after another in Gymnasium's own env with a NumPy forward
pass (`evojax_rl.deploy`). Vectorised: the programs of `evojax_rl.evolve` with the env's tuned settings (and those a
row's "settings" names on top, which change no result) on the local devices (one per core on a CPU), one generation
per call. Both evaluate the same populations: the vectorised run
steps generation by generation, and each timed generation is run `repeats` times from the same state, alternating
with the sequential play of the population it evaluates, so that both sides see the machine at the same moments
(a shared machine's speed drifts by 1.5x within minutes); each side's time is its median over the repeats. The
sequential side cuts episodes at the generation's step cap too (the tuned truncation schedule, `horizon.start`). Where a
population is too large to play whole, a random sample of its agents is played and its time scaled to the
population ("sampled"). Generations `skip` to `generations - 1` are timed (generation 0's first call includes the
first dispatch).
"""

from __future__ import annotations

import statistics
import sys
import time

import gymnasium
import numpy as np

import envs
from evojax_rl import ga, settings
from evojax_rl.bench import Report, method
from evojax_rl.deploy import NumpyPolicy, play
from evojax_rl.evaluation import Task, horizon
from evojax_rl.sharding import default_mesh
from evojax_rl.trainer import compiled_programs, run_keys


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


def sequential_generation(env, spec, population: np.ndarray, episodes: int, played: np.ndarray, rng, config,
                          params):
    """(seconds for the whole population, env steps played): the episodes of the agents `played` (row indices)
    one after another in Gymnasium, scaled to the population, plus the NumPy `tell` on the whole population."""
    fitness = np.zeros(len(population), np.float32)
    steps = 0
    start = time.perf_counter()
    for i in played:
        policy = NumpyPolicy(spec, population[i])
        results = [play(env, policy, seed=1000 * int(i) + e) for e in range(episodes)]
        fitness[i] = np.mean([r for r, _ in results])
        steps += sum(n for _, n in results)
    evaluation = (time.perf_counter() - start) * len(population) / len(played)
    start = time.perf_counter()
    numpy_tell(rng, population, fitness, config, params)
    return evaluation + time.perf_counter() - start, steps


def vectorised_generation(run, state, params) -> tuple[float, object, dict]:
    """(seconds, next state, metrics) of one generation of the compiled programs `run`, its metrics on the host
    as `evolve` takes them."""
    start = time.perf_counter()
    state, metrics = run.step(state, params)
    metrics = {k: float(v) for k, v in metrics.items()}
    return time.perf_counter() - start, state, metrics


def measure(env_id: str, pop: int, generations: int, skip: int, sample: int, seed: int,
            assignments: tuple[str, ...], repeats: int = 3) -> dict:
    """Median seconds per generation of both sides (generations `skip` .. `generations - 1`, each the median of
    `repeats` alternating timings), their ratio, the vectorised side's env steps per generation and compile
    seconds, for one env and population; under "per_generation", each timed generation's median seconds and env
    steps of both sides (the sequential side's steps are those of its played agents only, `played` of them)."""
    env = envs.make(env_id)
    resolved = settings.resolve(env_id, assignments=assignments, overrides={
        "pop": pop, "generations": generations, "seed": seed, "termination.target": None, "eval.episodes": 1,
        "eval.candidates": 1})
    config, params, evaluation, termination = settings.build(resolved, env)
    task = Task(env=env, mesh=default_mesh(pop))
    chosen = " ".join(assignments) or "tuned"
    label = f"{env_id} pop {pop:,} ({chosen})"
    print(f"sequential: {label}: compiling", file=sys.stderr, flush=True)
    state = ga.init(run_keys(seed)[0], config, params)  # the state `evolve` starts from
    run, compile_s, _ = compiled_programs(config, params, evaluation, task, state, termination)
    state = run.state
    rng = np.random.default_rng(seed)
    played = np.sort(rng.choice(pop, min(sample, pop), replace=False))
    rows = []
    for g in range(generations):
        if g < skip:
            _, state, _ = vectorised_generation(run, state, params)
            continue
        population = np.asarray(state.population)
        # The GA's episode cap of this generation (its truncation schedule) on the sequential side too.
        cap = int(horizon(evaluation, g, generations, env.time_limit))
        gym = gymnasium.make(env_id, max_episode_steps=cap)
        ours, sequential = [], []
        for _ in range(repeats):
            seconds, next_state, metrics = vectorised_generation(run, state, params)
            ours.append(seconds)
            seconds, steps = sequential_generation(gym, config.policy, population, evaluation.episodes, played,
                                                   rng, config, params)
            sequential.append(seconds)
        gym.close()
        state = next_state
        rows.append({"generation": g, "ours_s": statistics.median(ours), "sequential_s": statistics.median(sequential),
                     "ours_steps": metrics["real_steps"], "sequential_steps": steps, "played": len(played),
                     "step_cap": cap})
        print(f"sequential: {label}: generation {g}: vectorised {rows[-1]['ours_s']:.3f} s, sequential "
              f"{rows[-1]['sequential_s']:.2f} s", file=sys.stderr, flush=True)
    ours_s = statistics.median(r["ours_s"] for r in rows)
    seq_s = statistics.median(r["sequential_s"] for r in rows)
    return {"env_id": env_id, "pop": pop, "settings": chosen,
            "episodes": evaluation.episodes, "ours_s": ours_s, "sequential_s": seq_s,
            "ratio": seq_s / ours_s, "ours_steps": statistics.median(r["ours_steps"] for r in rows),
            "sampled": len(played) < pop, "repeats": repeats, "compile_s": compile_s, "per_generation": rows}


def _figure(fig, rows):
    ax = fig.subplots()
    labels = [f"{r['env_id']}\npop {r['pop']:,}" + ("" if r["settings"] == "tuned" else f"\n{r['settings']}")
              for r in rows]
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
    columns = [("env_id", "env", ""), ("pop", "pop", ","), ("settings", "settings", ""),
               ("episodes", "episodes/agent", "d"), ("ours_s", "vectorised s/gen", ".3f"),
               ("sequential_s", "sequential s/gen", ".2f"),
               ("sampled", "sampled", ""), ("repeats", "repeats", "d"), ("ratio", "ratio", ",.1f"),
               ("ours_steps", "env steps/gen", ",.0f"), ("compile_s", "compile s", ".1f")]
    return Report("sequential", "A GA generation: vectorised against sequential", columns, rows,
                  notes=[method(__doc__)], figure=_figure)


def per_generation_report(rows: list[dict]) -> Report:
    """`measure`'s rows, one table row per timed generation, and a row of each window's totals ("all timed")."""
    lines = []
    for row in rows:
        timed = row["per_generation"]
        total = {key: sum(g[key] for g in timed)
                 for key in ("ours_s", "sequential_s", "ours_steps", "sequential_steps", "played")}
        for g in [*timed, {"generation": "all timed", "step_cap": "", **total}]:
            lines.append({"env_id": row["env_id"], "pop": row["pop"], "settings": row["settings"], **g,
                          "ratio": g["sequential_s"] / g["ours_s"]})
    columns = [("env_id", "env", ""), ("pop", "pop", ","), ("settings", "settings", ""),
               ("generation", "generation", ""),
               ("step_cap", "step cap", ""), ("ours_s", "vectorised s", ".3f"), ("sequential_s", "sequential s", ".2f"),
               ("ratio", "ratio", ".1f"),
               ("ours_steps", "env steps (vectorised)", ",.0f"),
               ("sequential_steps", "env steps (sequential, of the agents played)", ","),
               ("played", "agents played", ",")]
    return Report("sequential", "A GA generation: vectorised against sequential, per generation", columns, lines)


# LunarLander at 1,000 agents once more with the queue's last lanes in buffers of 16 (`eval.tail_lanes`): its
# evaluation queue is ~8 rounds of episodes per lane, whose tail (a long episode started late) that speeds up, at
# the cost of a second compilation of the step. The tuned preset leaves it off: on a trained population of its
# 192 agents the gain was ~2% (benchmarks/results_lunar_lander.md, 2026-12-25).
TAIL_LANES = ("LunarLander-v3", 1000, ("eval.tail_lanes=16",))


def run(quick: bool) -> Report:
    """Full: CartPole-v1, MountainCar-v0 and LunarLander-v3 at pop 50, 1,000 and 10,000 (generations 1-3 timed,
    at most 100 agents played sequentially), and `TAIL_LANES`. Quick: CartPole-v1 at 50 and 1,000 (generations
    1-2, 20 agents). Each timed generation is timed 3 times on both sides."""
    generations, sample = (3, 20) if quick else (4, 100)
    plan = ([("CartPole-v1", p, ()) for p in (50, 1000)] if quick else
            [(e, p, ()) for e in ("CartPole-v1", "MountainCar-v0", "LunarLander-v3") for p in (50, 1000, 10000)]
            + [TAIL_LANES])
    return report([measure(env_id, pop, generations, 1, sample, 0, assignments) for env_id, pop, assignments in plan])
