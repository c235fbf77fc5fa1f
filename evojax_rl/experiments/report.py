"""Writes a study's results: CSV of every series, a PNG plot (mean ± spread over seeds), a markdown summary."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from evojax_rl.experiments.studies import Study


def write_csv(path: Path, result: dict) -> None:
    series = result["series"]
    scalar = [k for k, v in series.items() if v.ndim == 3]
    vector = [k for k, v in series.items() if v.ndim == 4]
    obs_dims = series[vector[0]].shape[-1] if vector else 0
    header = ["variant", "seed", "generation", *scalar, *[f"{k}_{d}" for k in vector for d in range(obs_dims)]]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        variants, seeds, generations = series[scalar[0]].shape
        for v in range(variants):
            for s in range(seeds):
                for g in range(generations):
                    row = [result["labels"][v], s, g, *[repr(float(series[k][v, s, g])) for k in scalar]]
                    row += [repr(float(series[k][v, s, g, d])) for k in vector for d in range(obs_dims)]
                    writer.writerow(row)


def _curves(study: Study, series: dict) -> dict[str, np.ndarray]:
    """What is plotted per variant: `[seeds, generations]` arrays by panel name."""
    if study.measure == "frontier":
        low, high = series["frontier_low"], series["frontier_high"]
        return {f"frontier dim {d} ({side})": arr[..., d] for d in range(low.shape[-1])
                for side, arr in (("low", low), ("high", high))}
    if study.measure == "variance":
        return {"cumulative fitness variance": np.cumsum(series["variance"], axis=-1)}
    return {"mean fitness": series["mean"], "best fitness": series["best"]}


def write_plot(path: Path, study: Study, result: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = list(_curves(study, {k: v[0] for k, v in result["series"].items()}))
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.8), squeeze=False)
    for v, label in enumerate(result["labels"]):
        curves = _curves(study, {k: a[v] for k, a in result["series"].items()})
        for ax, name in zip(axes[0], panels):
            data = curves[name]
            mean, std = data.mean(0), data.std(0)
            gens = np.arange(len(mean))
            ax.plot(gens, mean, label=label)
            ax.fill_between(gens, mean - std, mean + std, alpha=0.2)
            ax.set_title(name)
            ax.set_xlabel("generation")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{study.figure}: {study.name} on {result['env_id']} (mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def summary_table(study: Study, result: dict) -> tuple[list[str], list[tuple[str, list[tuple[float, float]]]]]:
    """Panel names, and per variant the (mean, std over seeds) of every panel at the last generation."""
    rows = []
    for v, label in enumerate(result["labels"]):
        curves = _curves(study, {k: a[v] for k, a in result["series"].items()})
        rows.append((label, [(float(c[:, -1].mean()), float(c[:, -1].std())) for c in curves.values()]))
    return list(curves), rows


def write_summary(path: Path, study: Study, result: dict, seeds: int) -> None:
    panels, rows = summary_table(study, result)
    lines = [
        f"# {study.figure}: {study.name} ({result['env_id']})",
        "",
        f"**The paper's claim.** {study.claim}",
        "",
        f"**What we measured** ({seeds} seeds, `paper` preset with `{study.base}`, {result['seconds']:.0f} s "
        "including compilation): values at the last generation, mean ± std over seeds.",
        "",
        "| variant | " + " | ".join(panels) + " |",
        "|---|" + "---:|" * len(panels),
    ]
    lines += [f"| {label} | " + " | ".join(f"{m:.3g} ± {s:.2g}" for m, s in values) + " |" for label, values in rows]
    lines += ["", f"Plot: `{study.name}.png`; every series per seed and generation: `{study.name}.csv`.", ""]
    path.write_text("\n".join(lines))
