"""A sweep's report: per-setting statistics over seeds, the table of the best settings, `curves.png` (mean best
fitness per generation, the top settings in colour over every other in grey, beside every setting's final best
fitness in rank order) and, for a 2-D grid, `heatmap.png` (final best and final mean fitness over the two keys).

Statistics over seeds are the mean and the standard deviation with ddof 0 (as the paper studies' reports).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import numpy as np

from evojax_rl.sweep.plan import Plan


def show(value: Any) -> str:
    """A swept value for a label or a table cell (numbers to 4 significant digits)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return json.dumps(value)
    return str(value)


def label(point: dict[str, Any]) -> str:
    """A setting's short label for tables and plots: its swept values."""
    return ", ".join(f"{key}={show(value)}" for key, value in point.items())


def setting_stats(plan: Plan, rows: list[dict[str, str]]) -> list[dict[str, Any]]:
    """Per setting (in plan order), over its seeds' runs.csv `rows`: `final` (mean, std) of the final best
    fitness, `best` mean of the best fitness of the run, `solved` how many seeds reached the target and
    `solved_at` the median generation they did (None if none did), `final_mean` (mean, std) of the final population's
    mean fitness, `run_s` mean seconds of run (`run.py`)."""
    by_setting: list[list[dict[str, str]]] = [[] for _ in plan.points]
    for row in rows:
        by_setting[int(row["setting"])].append(row)
    stats = []
    for i, runs in enumerate(by_setting):
        final = np.array([float(r["final_best_fitness"]) for r in runs])
        population = np.array([float(r["final_mean_fitness"]) for r in runs])
        solved = [int(r["solved_generation"]) for r in runs if r["solved_generation"]]
        stats.append({"setting": i, "point": plan.points[i], "final": (float(final.mean()), float(final.std())),
                      "best": float(np.mean([float(r["best_fitness"]) for r in runs])), "solved": len(solved),
                      "solved_at": float(np.median(solved)) if solved else None,
                      "final_mean": (float(population.mean()), float(population.std())),
                      "run_s": float(np.mean([float(r["run_s"]) for r in runs]))})
    return stats


def ranked(stats: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Settings by mean final best fitness, highest first; ties (a capped return: at pop 1024 every CartPole
    setting ends at 500) by the mean fitness of the final population, then plan order."""
    return sorted(stats, key=lambda s: (-s["final"][0], -s["final_mean"][0]))


def table(plan: Plan, stats: list[dict[str, Any]], target: float, target_from: str, top: int) -> str:
    """The `top` settings as a text table: swept values, final best fitness (mean ± std over seeds), the final
    population's mean fitness and the run's best fitness (means over seeds), seeds that reached the target (and
    the median generation), mean run seconds."""
    shown = ranked(stats)[:top]
    header = ["rank", *plan.keys, "final best", "final mean", "best", f"reached {target:g}", "run s"]
    body = [[str(rank), *[show(s["point"][k]) for k in plan.keys], f"{s['final'][0]:.1f} ± {s['final'][1]:.1f}",
             f"{s['final_mean'][0]:.1f}", f"{s['best']:.1f}",
             f"{s['solved']}/{plan.seeds}" + (f" @ gen {s['solved_at']:g}" if s["solved_at"] is not None else ""),
             f"{s['run_s']:.3g}"] for rank, s in enumerate(shown, 1)]
    widths = [max(len(row[c]) for row in [header, *body]) for c in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in [header, *body]]
    which = f"top {len(shown)} of {len(stats)}" if len(shown) < len(stats) else f"all {len(stats)}"
    title = (f"{plan.env_id}: {which} settings by final best fitness (mean ± std over {plan.seeds} seeds); "
             f"target {target:g} ({target_from})")
    return "\n".join([title, *lines])


def _best_curves(plan: Plan, curves: list[dict[str, str]]) -> list[np.ndarray]:
    """Per setting, its `[seeds, generations]` best fitness from curves.csv rows (sorted by seed, generation)."""
    values: list[list[float]] = [[] for _ in plan.points]
    for row in curves:
        values[int(row["setting"])].append(float(row["best"]))
    return [np.reshape(v, (plan.seeds, -1)) for v in values]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_curves(path: Path, plan: Plan, curves: list[dict[str, str]], stats: list[dict[str, Any]],
                 top: int = 8) -> None:
    """curves.png: left, the mean best-fitness curve of every setting (grey) and of the `top` best (coloured,
    labelled); right, every setting's final best fitness (mean ± std over seeds) in rank order."""
    plt = _pyplot()
    best = _best_curves(plan, curves)
    order = ranked(stats)
    palette = [plt.cm.tab10(k) for k in (0, 1, 2, 3, 4, 5, 6, 8, 9)]  # tab10 without its grey (the others')
    colours = {s["setting"]: palette[rank % len(palette)] for rank, s in enumerate(order[:top])}
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 6.5), gridspec_kw={"width_ratios": [3, 2]})
    for i, curve in enumerate(best):
        if i not in colours:
            left.plot(curve.mean(0), color="0.75", linewidth=0.8, zorder=1)
    for s in order[:top]:
        left.plot(best[s["setting"]].mean(0), color=colours[s["setting"]], linewidth=1.8, label=label(s["point"]),
                  zorder=2)
    left.xaxis.set_major_locator(plt.MaxNLocator(integer=True))
    left.set_xlabel("generation")
    left.set_ylabel(f"best fitness (mean over {plan.seeds} seeds)")
    left.set_title(f"top {min(top, len(order))} of {len(order)} settings (others grey)")
    left.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0, -0.12), ncol=2, frameon=False)  # off the curves
    means = np.array([s["final"][0] for s in order])
    stds = np.array([s["final"][1] for s in order])
    ranks = np.arange(1, len(order) + 1)
    right.errorbar(ranks, means, yerr=stds, fmt="none", ecolor="0.6", elinewidth=0.8)
    right.scatter(ranks, means, s=14, zorder=2,
                  c=[colours.get(s["setting"], (0.55, 0.55, 0.55, 1.0)) for s in order])
    right.set_xlabel("rank")
    right.set_ylabel("final best fitness (mean ± std)")
    right.set_title("every setting")
    fig.suptitle(f"sweep on {plan.env_id}: {len(order)} settings x {plan.seeds} seeds")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_heatmap(path: Path, plan: Plan, stats: list[dict[str, Any]]) -> Optional[Path]:
    """heatmap.png of a 2-D grid without sample keys: per pair of values, the final best fitness and the final
    population's mean fitness (mean ± std over seeds; the second tells settings apart where the best is capped).
    Returns `path`, or None (nothing written) for any other sweep."""
    if len(plan.grid) != 2 or plan.sample:
        return None
    plt = _pyplot()
    (row_key, row_values), (col_key, col_values) = plan.grid.items()
    rows, cols = [show(v) for v in row_values], [show(v) for v in col_values]
    fig, axes = plt.subplots(1, 2, figsize=(2.6 * len(cols) + 5, 0.8 * len(rows) + 2))
    for ax, name, title in zip(axes, ("final", "final_mean"), ("final best fitness", "final mean fitness")):
        # Without sample keys the settings are the grid's product in order, the first key outermost: row-major.
        mean, std = (np.reshape([s[name][k] for s in stats], (len(rows), len(cols))) for k in (0, 1))
        image = ax.imshow(mean, cmap="viridis", aspect="auto")
        middle = (mean.min() + mean.max()) / 2
        for a in range(len(rows)):
            for b in range(len(cols)):
                ax.text(b, a, f"{mean[a, b]:.1f}\n± {std[a, b]:.1f}", ha="center", va="center", fontsize=8,
                        color="white" if mean[a, b] < middle else "black")
        ax.set_xticks(range(len(cols)), cols)
        ax.set_yticks(range(len(rows)), rows)
        ax.set_xlabel(col_key)
        ax.set_ylabel(row_key)
        ax.set_title(title)
        fig.colorbar(image, ax=ax, label=f"mean over {plan.seeds} seeds")
    fig.suptitle(f"sweep on {plan.env_id}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
