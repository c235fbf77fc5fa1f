"""A training run's real env-steps/s beside the env stepped by one Gymnasium process and by EnvPool, in one run.

Each row is one `evojax-rl run ENV_ID --seed S` (its own process, as a user runs it: the tuned preset, the user's
compile cache) and its rate, `summary.json`'s `env_steps_per_s` (env steps / `run_s`: the generation loop,
compilation excluded; the champion checks' time is in `run_s`, their episodes are not in the env steps), and the
generations' own rate, env steps / (`run_s` - `check_s`). Right after that run, in the benchmark's process, random
actions step one Gymnasium `ENV_ID` in a Python loop, and EnvPool's C++ batched `ENV_ID` at each `num_envs`
(synchronous: one `step` call steps every env, on one thread per core), resets included; the steps with which
EnvPool only resets an env whose episode ended (its auto-reset) are not counted. Each baseline's rate is the median
over `repeats` timed blocks of `seconds`, and a row's EnvPool rate is that of its fastest `num_envs`. EnvPool is the
optional `bench` extra (`pip install "evojax-rl[bench]"`); without it, its columns are empty.
"""

from __future__ import annotations

import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

import gymnasium
import numpy as np
from gymnasium.vector.utils import batch_space

from evojax_rl.bench import Report, method


def training_rate(env_id: str, seed: int, out: Path, generations: Optional[int] = None) -> dict:
    """`summary.json` of `evojax-rl run ENV_ID --seed SEED` (with `--generations` when given), run into `out`."""
    command = [sys.executable, "-m", "evojax_rl", "run", env_id, "--seed", str(seed), "--out", str(out), "--quiet"]
    if generations is not None:
        command += ["--generations", str(generations)]
    run = subprocess.run(command, capture_output=True, text=True)
    if run.returncode:
        raise RuntimeError(f"{' '.join(command[2:])} failed:\n{run.stderr}")
    return json.loads((out / "summary.json").read_text())


def median_rate(step_block, seconds: float, repeats: int) -> float:
    """The median over `repeats` blocks of `step_block()` calls, each block at least `seconds` long, of env steps
    per second; `step_block()` steps and returns how many env steps it made."""
    rates = []
    for _ in range(repeats):
        steps, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            steps += step_block()
        rates.append(steps / elapsed)
    return statistics.median(rates)


def gym_rate(env_id: str, seconds: float, repeats: int) -> float:
    """Steps/s of one Gymnasium `env_id` with random actions, resets included."""
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    actions = batch_space(env.action_space, 100)  # 100 uniform random actions per draw
    actions.seed(0)

    def step_block():
        for action in actions.sample():
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return 100

    rate = median_rate(step_block, seconds, repeats)
    env.close()
    return rate


def envpool_rate(env_id: str, num_envs: int, seconds: float, repeats: int) -> float:
    """Real env-steps/s of EnvPool's `env_id` with `num_envs` envs and random actions."""
    import envpool  # the optional `bench` extra

    pool = envpool.make(env_id, env_type="gymnasium", num_envs=num_envs, batch_size=num_envs,
                        num_threads=os.cpu_count(), seed=0)
    pool.reset()
    actions = batch_space(pool.action_space, num_envs)  # one uniform random action per env
    actions.seed(0)

    def step_block():
        *_, info = pool.step(actions.sample())
        return int(np.count_nonzero(info["elapsed_step"]))  # 0: the step only reset that env

    rate = median_rate(step_block, seconds, repeats)
    pool.close()
    return rate


def measure(plan: list[tuple[str, int]], num_envs: tuple[int, ...], seconds: float, repeats: int,
            generations: Optional[int] = None) -> list[dict]:
    """One row per (env_id, seed) of `plan`: the training run and the baselines measured right after it."""
    have_envpool = importlib.util.find_spec("envpool") is not None
    if not have_envpool:
        print('training: EnvPool is not installed (pip install "evojax-rl[bench]"): its columns stay empty',
              file=sys.stderr, flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for env_id, seed in plan:
            print(f"training: evojax-rl run {env_id} --seed {seed} ...", file=sys.stderr, flush=True)
            summary = training_rate(env_id, seed, Path(tmp) / f"{env_id}-{seed}", generations)
            print(f"training: {env_id}: one Gymnasium process and EnvPool at {num_envs} envs, random actions ...",
                  file=sys.stderr, flush=True)
            gym = gym_rate(env_id, seconds, repeats)
            pools = {n: envpool_rate(env_id, n, seconds, repeats) for n in num_envs} if have_envpool else {}
            best = max(pools, key=pools.get) if pools else None
            pool = None if best is None else pools[best]
            rate = summary["env_steps_per_s"]
            rows.append(dict(env_id=env_id, seed=seed, generations=summary["generations_run"],
                             champion=summary["champion_mean_return"], env_steps=summary["env_steps"],
                             run_s=summary["run_s"], check_s=summary["check_s"], compile_s=summary["compile_s"],
                             steps_per_s=rate,
                             generation_steps_per_s=summary["env_steps"] / (summary["run_s"] - summary["check_s"]),
                             gym_steps_per_s=gym, vs_gym=rate / gym, envpool_by_num_envs=pools,
                             envpool_num_envs=best, envpool_steps_per_s=pool,
                             vs_envpool=None if pool is None else rate / pool))
            pool_text = "" if pool is None else f", EnvPool {pool:,.0f} ({best} envs)"
            print(f"training: {env_id} seed {seed}: {rate:,.0f} env-steps/s over the run; random actions: one "
                  f"Gymnasium process {gym:,.0f}{pool_text}", file=sys.stderr, flush=True)
    return rows


def _figure(fig, rows):
    ax = fig.subplots()
    x = np.arange(len(rows))
    bars = [("steps_per_s", "evojax-rl training (env steps / run_s)"), ("envpool_steps_per_s", "EnvPool, random"),
            ("gym_steps_per_s", "one Gymnasium process, random")]
    for i, (key, label) in enumerate(bars):
        ax.bar(x + (i - 1) * 0.27, [r[key] or 0 for r in rows], 0.27, label=label)
    ax.set_xticks(x, [f"{r['env_id']}\nseed {r['seed']}" for r in rows], fontsize=7)
    ax.set_ylabel("real env-steps/s")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)


def report(rows: list[dict], num_envs: tuple[int, ...]) -> Report:
    """`measure`'s rows as a report."""
    columns = [("env_id", "env", ""), ("seed", "seed", "d"), ("generations", "generations", "d"),
               ("champion", "champion (JAX)", ".2f"), ("env_steps", "env steps", ","), ("run_s", "run_s", ".1f"),
               ("check_s", "check_s", ".1f"), ("steps_per_s", "training steps/s", ",.0f"),
               ("generation_steps_per_s", "generations' steps/s", ",.0f"),
               ("gym_steps_per_s", "Gymnasium steps/s", ",.0f"), ("vs_gym", "x Gymnasium", ".1f"),
               ("envpool_steps_per_s", "EnvPool steps/s", ",.0f"),
               ("envpool_num_envs", "EnvPool num_envs", "d"), ("vs_envpool", "x EnvPool", ".2f")]
    notes = [method(__doc__), f"EnvPool num_envs tried: {', '.join(map(str, num_envs))}; each row's rates at every "
             "one are in the JSON (`envpool_by_num_envs`)."]
    return Report("training", "Training throughput beside one Gymnasium process and EnvPool", columns, rows,
                  notes=notes, figure=_figure)


def run(quick: bool) -> Report:
    """Full: the tuned LunarLander-v3 and LunarLanderContinuous-v3 runs of seeds 0-2, EnvPool at 256, 1,024 and
    4,096 envs. Quick: 3 generations of CartPole-v1, EnvPool at 64 and 256 envs, short blocks."""
    if quick:
        num_envs = (64, 256)
        return report(measure([("CartPole-v1", 0)], num_envs, seconds=0.3, repeats=2, generations=3), num_envs)
    num_envs = (256, 1024, 4096)
    plan = [(env_id, seed) for env_id in ("LunarLander-v3", "LunarLanderContinuous-v3") for seed in range(3)]
    return report(measure(plan, num_envs, seconds=2.0, repeats=3), num_envs)
