"""A study's results: a CSV of every series (and reading it back), a PNG plot (the mean curves and the spread
over seeds at the last generation), a markdown summary."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from evojax_rl.experiments.studies import Study


def write_csv(path: Path, result: dict) -> None:
    """Writes a study's per-variant, per-seed, per-generation metrics as CSV (`read_csv` reads it back)."""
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


def read_csv(path: Path, env_id: str) -> dict:
    """The result that `write_csv` wrote to `path`, as `{"labels", "series", "env_id"}` (series in float64), so a
    study can be drawn again without rerunning it; the CSV does not name the env, `env_id` does."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    labels = list(dict.fromkeys(row["variant"] for row in rows))
    seeds = 1 + max(int(row["seed"]) for row in rows)
    generations = 1 + max(int(row["generation"]) for row in rows)
    columns = [c for c in rows[0] if c not in ("variant", "seed", "generation")]
    # write_csv writes the rows variant by variant, seed by seed, generation by generation
    values = np.array([[float(row[c]) for c in columns] for row in rows])
    values = values.reshape(len(labels), seeds, generations, len(columns))
    series, vectors = {}, {}
    for i, column in enumerate(columns):
        name, _, dim = column.rpartition("_")  # a vector series' columns are NAME_0, NAME_1, ...
        if dim.isdigit():
            vectors.setdefault(name, []).append(values[..., i])
        else:
            series[column] = values[..., i]
    series.update({name: np.stack(dims, -1) for name, dims in vectors.items()})
    return {"labels": labels, "series": series, "env_id": env_id}


def _curves(study: Study, series: dict) -> dict[str, np.ndarray]:
    """What is plotted per variant: `[seeds, generations]` arrays by panel name."""
    if study.measure == "frontier":
        low, high = series["frontier_low"], series["frontier_high"]
        return {f"frontier dim {d} ({side})": arr[..., d] for d in range(low.shape[-1])
                for side, arr in (("low", low), ("high", high))}
    if study.measure == "variance":
        return {"cumulative fitness variance": np.cumsum(series["variance"], axis=-1)}
    return {"mean fitness": series["mean"], "best fitness": series["best"]}


# More overlapping bands than this hide one another; the last-generation panel shows every variant's spread.
MAX_BANDS = 4


def write_plot(path: Path, study: Study, result: dict) -> None:
    """Draws the study to `path`: for every panel of `_curves`, the variants' means over seeds per generation (with
    ± std bands for at most MAX_BANDS variants) and, below, each variant's last-generation mean ± std over seeds,
    labelled in its curve's colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = result["labels"]
    per_variant = [_curves(study, {k: a[v] for k, a in result["series"].items()}) for v in range(len(labels))]
    panels = list(per_variant[0])
    tab = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20").colors
    colors = tab if len(labels) <= 10 else tab[0::2] + tab[1::2]  # tab20's ten strong colours before their pales
    final_height = 0.8 + 0.3 * len(labels)  # inches: one row per variant
    fig, axes = plt.subplots(2, len(panels), figsize=(max(5 * len(panels), 7), 3.8 + final_height), squeeze=False,
                             height_ratios=[3.8, final_height])
    for top, bottom, name in zip(axes[0], axes[1], panels):
        if bottom is not axes[1][0]:
            bottom.sharey(axes[1][0])
            bottom.tick_params(labelleft=False)
        for v, curves in enumerate(per_variant):
            data = curves[name]
            mean, std = data.mean(0), data.std(0)
            gens = np.arange(len(mean))
            top.plot(gens, mean, color=colors[v], linewidth=1.2)
            if len(labels) <= MAX_BANDS:
                top.fill_between(gens, mean - std, mean + std, color=colors[v], alpha=0.2)
            bottom.errorbar(mean[-1], v, xerr=std[-1], fmt="o", color=colors[v], capsize=3)
        top.set_title(name)
        top.set_xlabel("generation")
        bottom.set_title(f"{name} at generation {len(gens) - 1}", fontsize=9)
        bottom.grid(axis="x", alpha=0.3)
    bottom = axes[1][0]
    bottom.set_yticks(range(len(labels)), labels, fontsize=8)
    for tick, color in zip(bottom.get_yticklabels(), colors):
        tick.set_color(color)
    bottom.set_ylim(len(labels) - 0.5, -0.5)  # the first variant on top, as in the summary table
    fig.suptitle(f"{study.figure}: {study.name} on {result['env_id']}\n(curves: mean over seeds; below: the last "
                 "generation's mean ± std over seeds)")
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
    """Writes a study's markdown summary: final values per variant (mean ± std over seeds) beside the paper's claim."""
    panels, rows = summary_table(study, result)
    lines = [
        f"# {study.figure}: {study.name} ({result['env_id']})",
        "",
        f"**The paper's claim.** {study.claim}",
        "",
        f"**What we measured** ({seeds} seeds, `{result.get('preset', 'paper')}` preset with `{study.base}`, "
        f"{result['seconds']:.0f} s including compilation): values at the last generation, mean ± std over seeds.",
        "",
        "| variant | " + " | ".join(panels) + " |",
        "|---|" + "---:|" * len(panels),
    ]
    lines += [f"| {label} | " + " | ".join(f"{m:.3g} ± {s:.2g}" for m, s in values) + " |" for label, values in rows]
    lines += ["", f"Plot: `{study.name}.png`; every series per seed and generation: `{study.name}.csv`.", ""]
    path.write_text("\n".join(lines))
