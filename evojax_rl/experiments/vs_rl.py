"""`evojax-rl experiment vs-rl`: the GA against PPO, DQN and A2C (the paper's Fig. 9), rerun on this machine.

Every (method, env, seed) is trained by `evojax_rl.baselines` one after another, and its `Curve` is saved as
`vs-rl/METHOD.ENV.SEED.json` in the output folder as soon as it ends: a rerun skips what is there, so a killed
comparison resumes where it stopped. The report, from every run in the folder: `vs-rl.md` (per env and method:
env steps, parallel time steps and seconds to the reward threshold, the budget, the final Gymnasium score),
`vs-rl.csv` (one row per run) and `vs-rl.png` (per env, the score against env steps, against parallel time steps
and against seconds of training: the paper's Fig. 9, with wall-clock added).
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
from typing import Callable

import numpy as np

from evojax_rl.baselines import METHODS, SB3_ALGOS, Curve

ENVS = ("CartPole-v1", "MountainCar-v0", "LunarLander-v3")
COLUMNS = ("env_id", "method", "seed", "parallel", "budget", "threshold", "steps_to_threshold", "wall_to_threshold",
           "total_steps", "total_wall_s", "compile_s", "gym_mean", "gym_std", "gym_episodes")


def train(method: str, env_id: str, seed: int) -> Curve:
    """One run of `method` (`METHODS`) on `env_id`."""
    if method == "ga":
        from evojax_rl.baselines import ga

        return ga.train(env_id, seed)
    if method == "jax-ppo":
        from evojax_rl.baselines import jax_ppo

        return jax_ppo.train(env_id, seed)
    if method in SB3_ALGOS:
        from evojax_rl.baselines import sb3

        return sb3.train(method, env_id, seed)
    raise ValueError(f"--methods: {method!r} is not allowed; allowed: {', '.join(METHODS)}")


def run_file(out: Path, method: str, env_id: str, seed: int) -> Path:
    """Where one run's curve is kept."""
    return out / "vs-rl" / f"{method}.{env_id}.{seed}.json"


def run(out: Path, methods: tuple[str, ...], env_ids: tuple[str, ...], seeds: int,
        say: Callable[[str], None] = print) -> list[Curve]:
    """Trains every (env, method, seed) whose curve is not yet in `out`, saving each as it ends."""
    (out / "vs-rl").mkdir(parents=True, exist_ok=True)
    for env_id in env_ids:
        for method in methods:
            for seed in range(seeds):
                path = run_file(out, method, env_id, seed)
                if path.exists():
                    say(f"{method} on {env_id}, seed {seed}: done before ({path})")
                    continue
                say(f"{method} on {env_id}, seed {seed}: training ...")
                curve = train(method, env_id, seed)
                partial = path.with_suffix(".part")  # renamed once whole: a kill never leaves half a file
                partial.write_text(json.dumps(dataclasses.asdict(curve)))
                partial.replace(path)
                reached = ("threshold not reached" if curve.steps_to_threshold is None else
                           f"threshold at {curve.steps_to_threshold:,} env steps, {curve.wall_to_threshold:.1f} s")
                say(f"{method} on {env_id}, seed {seed}: {reached}; Gymnasium {curve.gym_mean:.1f} ± "
                    f"{curve.gym_std:.1f} over {curve.gym_episodes} episodes")
    return load(out)


def load(out: Path) -> list[Curve]:
    """Every run saved in `out`, in the order of `ENVS`, `METHODS` and seeds."""
    curves = [Curve(**json.loads(path.read_text())) for path in (out / "vs-rl").glob("*.json")]
    envs, methods = ({name: i for i, name in enumerate(names)} for names in (ENVS, METHODS))
    return sorted(curves, key=lambda c: (envs.get(c.env_id, len(envs)), methods.get(c.method, len(methods)), c.seed))


def _row(curve: Curve) -> dict:
    return {key: getattr(curve, key) for key in COLUMNS}


def write_csv(path: Path, curves: list[Curve]) -> None:
    """One row per run (`COLUMNS`; an empty cell where the threshold was not reached)."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        for curve in curves:
            writer.writerow({k: "" if v is None else v for k, v in _row(curve).items()})


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def summary(curves: list[Curve]) -> list[dict]:
    """Per (env, method): runs, runs that reached the threshold, medians over those of env steps, parallel time
    steps and seconds to it, and the mean Gymnasium score over runs."""
    groups: dict[tuple[str, str], list[Curve]] = {}
    for curve in curves:
        groups.setdefault((curve.env_id, curve.method), []).append(curve)
    rows = []
    for (env_id, method), group in groups.items():
        rows.append(dict(
            env_id=env_id, method=method, runs=len(group),
            reached=sum(c.steps_to_threshold is not None for c in group),
            parallel=group[0].parallel, budget=group[0].budget, threshold=group[0].threshold,
            steps=_median([c.steps_to_threshold for c in group]),
            parallel_steps=_median([None if c.steps_to_threshold is None else c.steps_to_threshold / c.parallel
                                    for c in group]),
            seconds=_median([c.wall_to_threshold for c in group]),
            compile_s=_median([c.compile_s for c in group]),
            gym_mean=float(np.mean([c.gym_mean for c in group])),
            gym_std=float(np.mean([c.gym_std for c in group]))))
    return rows


def _cell(value, spec: str) -> str:
    return "not reached" if value is None else format(value, spec)


def write_summary(path: Path, curves: list[Curve], command: str, machine: str) -> None:
    """The markdown table of `summary`, with how it was measured."""
    lines = ["# The GA against PPO, DQN and A2C", "",
             f"Written by `{command}` on {machine}, from every run saved in the folder (also those of earlier "
             "invocations, which it does not train again).", "",
             "| env | method | reached / runs | parallel | env steps to threshold | parallel time steps | "
             "seconds to threshold | budget (env steps) | compile or setup s | Gymnasium mean ± std |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in summary(curves):
        lines.append(
            f"| {row['env_id']} (≥ {row['threshold']:g}) | {row['method']} | {row['reached']} / {row['runs']} | "
            f"{row['parallel']:,} | {_cell(row['steps'], ',.0f')} | {_cell(row['parallel_steps'], ',.0f')} | "
            f"{_cell(row['seconds'], '.1f')} | {row['budget']:,} | {row['compile_s']:.1f} | "
            f"{row['gym_mean']:.1f} ± {row['gym_std']:.1f} |")
    lines += ["", "Medians over the runs that reached the threshold. " + " ".join(__doc__.split("\n\n")[1].split()),
              "", "How each method is set up and when it counts as having met the threshold: "
              "`evojax_rl/baselines/` (`ga.py`, `jax_ppo.py`, `sb3.py`)."]
    path.write_text("\n".join(lines) + "\n")


def write_plot(path: Path, curves: list[Curve]) -> None:
    """Fig. 9 per env (rows): score against env steps, against parallel time steps and against seconds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env_ids = list(dict.fromkeys(c.env_id for c in curves))
    colors = dict(zip(METHODS, plt.get_cmap("tab10").colors))
    fig, axes = plt.subplots(len(env_ids), 3, figsize=(15, 3.6 * len(env_ids)), squeeze=False)
    axes_x = (("env steps", lambda c: np.asarray(c.env_steps, float)),
              ("parallel time steps (env steps / parallel episodes)",
               lambda c: np.asarray(c.env_steps, float) / c.parallel),
              ("seconds of training", lambda c: np.asarray(c.wall_s, float)))
    for row, env_id in zip(axes, env_ids):
        threshold = next(c.threshold for c in curves if c.env_id == env_id)
        scores = np.concatenate([c.score for c in curves if c.env_id == env_id])
        span = scores.max() - np.percentile(scores, 2)
        low = np.percentile(scores, 2) - 0.05 * span  # a few early outliers (A2C's first LunarLander scores) cut off
        for ax, (label, x_of) in zip(row, axes_x):
            seen = set()
            for curve in (c for c in curves if c.env_id == env_id):
                x, score = x_of(curve), np.asarray(curve.score)
                shown = x > 0  # a log axis: the evaluations before any training are left out
                ax.plot(x[shown], score[shown], color=colors[curve.method], linewidth=1.2, alpha=0.85,
                        label=None if curve.method in seen else curve.method, marker="." if shown.sum() < 4 else None)
                seen.add(curve.method)
            ax.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
            ax.set_ylim(bottom=low)
            ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("score")
            ax.set_title(env_id, fontsize=10)
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=8)
    fig.suptitle("The GA against PPO, DQN and A2C (after the paper's Fig. 9); dashed: Gymnasium's reward threshold; "
                 "the lowest 2% of scores are below the axes")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
