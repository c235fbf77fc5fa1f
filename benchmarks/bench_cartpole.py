"""CartPole-v1: real env-steps/s of the vectorised JAX evaluation against a sequential Gymnasium + NumPy loop.

Both run the same policies (MLP 4-16-2), measured in the same run on the same machine, so the ratio is meaningful
even on a noisy shared machine. Two populations: `random`, the paper's random agents drawn from U(-1, 1) (a first
generation: most episodes end within ~20 steps, so most computed steps are masked), and `evolved`, a population late
in a run (a champion evolved by `evojax_rl.evolve` and its gaussian mutants, p_m 0.1, sigma 0.1: long episodes).
The JAX side exposes one XLA CPU device per core and shards the population over them, as the CLI does. Real steps
are steps of agents whose episode was still running (what Gymnasium would have computed); computed steps include
the masked ones.

    python benchmarks/bench_cartpole.py [--pops 256 4096 65536] [--repeats 5] [--gym-episodes 100]
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from evojax_rl import settings  # noqa: E402
from evojax_rl.deploy import gym_returns  # noqa: E402
from evojax_rl.operators import mutate  # noqa: E402
from evojax_rl.policy import PolicySpec, random_genomes  # noqa: E402
from evojax_rl.rollout import evaluate  # noqa: E402
from evojax_rl.trainer import evolve  # noqa: E402
from evojax_rl.sharding import default_mesh, state_shardings  # noqa: E402

SPEC = PolicySpec(obs_size=4, hidden=(16,), action_size=2, discrete=True)


def populations(max_pop: int) -> dict[str, np.ndarray]:
    """`[max_pop, D]` genomes of each benchmark population (smaller pops take the first rows)."""
    env = envs.make("CartPole-v1")
    config, params, evaluation, termination = settings.build(settings.resolve("CartPole-v1", overrides={"seed": 2}),
                                                             env)
    champion = evolve(env, config, params, termination, evaluation=evaluation, seed=2).champion
    mutants = mutate(jax.random.key(1), np.tile(champion, (max_pop, 1)), "gaussian", 0.1, 0.1, 1.0)
    return {"random": np.asarray(random_genomes(jax.random.key(0), max_pop, SPEC.num_params, 1.0)),
            "evolved": np.asarray(mutants)}


def jax_rate(genomes: np.ndarray, repeats: int, chunk: int) -> dict:
    env = envs.make("CartPole-v1")
    pop = genomes.shape[0]
    mesh = default_mesh(pop)
    population = jax.numpy.asarray(genomes)
    if mesh is not None:
        population = jax.device_put(population, state_shardings(population, pop, mesh))
    run = jax.jit(lambda k, p: evaluate(k, p, env, SPEC, chunk=chunk, mesh=mesh))
    t0 = time.perf_counter()
    compiled = run.lower(jax.random.key(1), population).compile()
    compile_s = time.perf_counter() - t0
    rates, real, computed = [], 0, 0
    for r in range(repeats):
        t0 = time.perf_counter()
        stats = jax.block_until_ready(compiled(jax.random.key(r), population))
        dt = time.perf_counter() - t0
        real, computed = int(stats.real_steps.sum()), int(stats.computed_steps.sum())
        rates.append(real / dt)
    return dict(devices=1 if mesh is None else mesh.size, compile_s=compile_s,
                real_per_s=statistics.median(rates), real=real, computed=computed)


def gym_rate(genomes: np.ndarray) -> float:
    """Steps/s of Gymnasium's CartPole-v1 driven by the NumPy policy, one genome after another."""
    steps, t0 = 0, time.perf_counter()
    for i, genome in enumerate(genomes):
        steps += int(gym_returns("CartPole-v1", SPEC, genome, episodes=1, seed=i)[0])  # reward 1 per step
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pops", type=int, nargs="+", default=[256, 4096, 65536])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--chunk", type=int, default=4096)
    parser.add_argument("--gym-episodes", type=int, default=100, help="sequential episodes timed per population")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"jax {jax.__version__} on {jax.devices()[0].platform} x{len(jax.devices())}")
    pops = populations(max(args.pops))
    print("| population | pop | devices | compile s | JAX real steps/s (median) | real / computed steps "
          "| Gymnasium steps/s | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, genomes in pops.items():
        gym = gym_rate(genomes[: args.gym_episodes])
        for pop in args.pops:
            r = jax_rate(genomes[:pop], args.repeats, args.chunk)
            print(f"| {name} | {pop} | {r['devices']} | {r['compile_s']:.2f} | {r['real_per_s']:,.0f} | "
                  f"{r['real']:,} / {r['computed']:,} | {gym:,.0f} | {r['real_per_s'] / gym:,.0f}x |", flush=True)


if __name__ == "__main__":
    main()
