"""CartPole-v1: real env-steps/s of the vectorised JAX evaluation against a sequential Gymnasium + NumPy loop.

Both run the same policies (MLP 4-16-2), in the same run on the same machine. Two populations: `random`, the
paper's random agents from U(-1, 1) (a first generation: most episodes end within ~20 steps, so most computed
steps are masked), and `evolved`, a population late in a run (a champion evolved by `evojax_rl.evolve` and its
gaussian mutants, p_m 0.1, sigma 0.1: long episodes). The JAX side shards the population over the local devices
(one per core on a CPU, as the CLI sets) with the tuned CartPole preset's lane schedule (`eval.compaction`). Real
steps are steps of agents whose episode was still running (what Gymnasium would have computed); computed steps
include the masked ones.
"""

from __future__ import annotations

import statistics
import time

import jax
import numpy as np

import envs
from evojax_rl import settings
from evojax_rl.bench import Report, method
from evojax_rl.bench.timing import compile_timed
from evojax_rl.deploy import gym_returns
from evojax_rl.operators import mutate
from evojax_rl.policy import PolicySpec, random_genomes
from evojax_rl.rollout import evaluate
from evojax_rl.sharding import default_mesh, state_shardings
from evojax_rl.trainer import evolve

SPEC = PolicySpec(obs_size=4, hidden=(16,), action_size=2, discrete=True)


def populations(max_pop: int, evolved: bool = True) -> dict[str, np.ndarray]:
    """`[max_pop, D]` genomes of each benchmark population (smaller pops take the first rows)."""
    out = {"random": np.asarray(random_genomes(jax.random.key(0), max_pop, SPEC.num_params, 1.0))}
    if evolved:
        env = envs.make("CartPole-v1")
        config, params, evaluation, termination = settings.build(
            settings.resolve("CartPole-v1", overrides={"seed": 2}), env)
        champion = evolve(env, config, params, termination, evaluation=evaluation, seed=2).champion
        out["evolved"] = np.asarray(mutate(jax.random.key(1), np.tile(champion, (max_pop, 1)), "gaussian", 0.1,
                                           0.1, 1.0))
    return out


def jax_rate(genomes: np.ndarray, repeats: int, chunk: int) -> dict:
    """Compile seconds and the median real env-steps/s of `repeats` evaluations of `genomes`, one episode each."""
    env = envs.make("CartPole-v1")
    pop = genomes.shape[0]
    mesh = default_mesh(pop)
    population = jax.numpy.asarray(genomes)
    if mesh is not None:
        population = jax.device_put(population, state_shardings(population, pop, mesh))
    compaction = settings.build(settings.resolve("CartPole-v1"), env)[2].compaction  # the tuned lane schedule
    program = jax.jit(lambda k, p: evaluate(k, p, env, SPEC, chunk=chunk, mesh=mesh, compaction=compaction))
    compiled, compile_s = compile_timed(program, jax.random.key(1), population)
    rates, real, computed = [], 0, 0
    for r in range(repeats):
        t0 = time.perf_counter()
        stats = jax.block_until_ready(compiled(jax.random.key(r), population))
        dt = time.perf_counter() - t0
        real, computed = int(stats.real_steps.sum()), int(stats.computed_steps.sum())
        rates.append(real / dt)
    return dict(devices=1 if mesh is None else mesh.size, compile_s=compile_s,
                jax_steps_per_s=statistics.median(rates), real_steps=real, computed_steps=computed)


def gym_rate(genomes: np.ndarray) -> float:
    """Steps/s of Gymnasium's CartPole-v1 driven by the NumPy policy, one genome after another."""
    steps, t0 = 0, time.perf_counter()
    for i, genome in enumerate(genomes):
        steps += int(gym_returns("CartPole-v1", SPEC, genome, episodes=1, seed=i)[0])  # reward 1 per step
    return steps / (time.perf_counter() - t0)


def measure(pops: list[int], repeats: int = 5, chunk: int = 4096, gym_episodes: int = 100,
            evolved: bool = True) -> list[dict]:
    """One row per population kind and size."""
    rows = []
    for kind, genomes in populations(max(pops), evolved).items():
        gym = gym_rate(genomes[:gym_episodes])
        for pop in pops:
            r = jax_rate(genomes[:pop], repeats, chunk)
            rows.append(dict(population=kind, pop=pop, gym_steps_per_s=gym, ratio=r["jax_steps_per_s"] / gym, **r))
    return rows


def _figure(fig, rows):
    ax = fig.subplots()
    for kind in dict.fromkeys(r["population"] for r in rows):
        mine = [r for r in rows if r["population"] == kind]
        ax.loglog([r["pop"] for r in mine], [r["jax_steps_per_s"] for r in mine], "o-", label=f"JAX, {kind}")
        ax.axhline(mine[0]["gym_steps_per_s"], ls="--", color=ax.lines[-1].get_color(),
                   label=f"Gymnasium loop, {kind}")
    ax.set_xscale("log", base=2)
    ax.set(xlabel="population", ylabel="real env-steps/s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def report(rows: list[dict]) -> Report:
    """`measure`'s rows as a report."""
    columns = [("population", "population", ""), ("pop", "pop", ","), ("devices", "devices", "d"),
               ("compile_s", "compile s", ".2f"), ("jax_steps_per_s", "JAX real steps/s (median)", ",.0f"),
               ("real_steps", "real steps", ","), ("computed_steps", "computed steps", ","),
               ("gym_steps_per_s", "Gymnasium steps/s", ",.0f"), ("ratio", "ratio", ",.0f")]
    return Report("evaluation", "CartPole-v1 evaluation: vectorised JAX against a Gymnasium loop", columns, rows,
                  notes=[method(__doc__)], figure=_figure)


def run(quick: bool) -> Report:
    """The full sizes (pop 256, 4096, 65536; both populations) or quick ones (256, 4096; random agents)."""
    return report(measure([256, 4096], repeats=2, gym_episodes=20, evolved=False) if quick
                  else measure([256, 4096, 65536]))
