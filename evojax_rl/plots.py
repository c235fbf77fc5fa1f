"""A run folder's log drawn as one figure: fitness per generation, cumulative env steps and the rates in force.

It needs only `RUN/log.csv`, so it also draws a run still in progress or one that was killed.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Optional

import numpy as np

from evojax_rl import run_dir

FIGSIZE = (12.0, 7.0)  # inches
DPI = 100  # so the PNG is 1200 x 700 pixels

# The rates panels: (title, [(log column, legend label)]); a series is drawn only where it is non-zero somewhere,
# and a panel only where one of its series is.
RATE_PANELS = [
    ("probabilities", [("mutation_rate", "mutation rate p_m (per gene)"),
                       ("immigrant_p", "random-agent probability")]),
    ("mutation sigma", [("mutation_sigma", "gaussian mutation step (gene units)")]),
    ("frontier weight", [("frontier_weight", "frontier bonus weight (fitness units)")]),
]


def read_log(path: Path) -> dict[str, np.ndarray]:
    """`RUN/log.csv` as `{column: [generations] float64}`; ValueError with one line when missing or corrupt.

    A last line without its newline is a row the run is still writing (or was killed writing), and is left out.
    """
    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"RUN_DIR: {str(path)!r} is not a run folder (no such directory)")
    file = path / "log.csv"
    if not file.is_file():
        raise ValueError(f"RUN_DIR: {str(path)!r} has no log.csv; is it an evojax-rl run folder?")
    lines = file.read_text().splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines.pop()
    rows = list(csv.DictReader(lines))
    if not rows:
        raise ValueError(f"RUN_DIR: {str(file)!r} holds no generation yet; nothing to plot")
    try:
        return {name: np.array([float(row[name]) for row in rows]) for name in run_dir.LOG_COLUMNS}
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"RUN_DIR: {str(file)!r} is corrupt ({type(err).__name__}: {err})") from None


def plot_run(path: Path, out: Optional[Path] = None) -> tuple[Path, int]:
    """Draws the run in folder `path` to `out` (default `RUN/log.png`; the suffix picks the format), FIGSIZE at DPI.

    Panels: best and mean training fitness with mean ± std of the population, and the env's reward threshold
    when the env is known; cumulative env steps (real and computed); the rates in force (RATE_PANELS).
    Returns (the file written, generations drawn); ValueError with one line for a bad folder or `out`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.ticker import MaxNLocator

    path = Path(path)
    log = read_log(path)
    out = path / "log.png" if out is None else Path(out)
    formats = FigureCanvasAgg.get_supported_filetypes()
    if out.suffix[1:].lower() not in formats:
        raise ValueError(f"--out: {str(out)!r} names no image format; allowed suffixes: "
                         + ", ".join(f".{name}" for name in sorted(formats)))
    if not out.parent.is_dir():
        raise ValueError(f"--out: {str(out.parent)!r} is not a folder")
    env_id = run_dir.env_id_of(path)
    gens = log["generation"]
    style = {"marker": "o"} if len(gens) == 1 else {}  # a single generation draws no line, only the point

    rates = [(title, [(column, label) for column, label in series if np.any(log[column] != 0)])
             for title, series in RATE_PANELS]
    rates = [(title, series) for title, series in rates if series]
    bottom = ["steps", *[title for title, _ in rates]]
    fig, axes = plt.subplot_mosaic([["fitness"] * len(bottom), bottom], figsize=FIGSIZE, height_ratios=[3, 2])

    ax = axes["fitness"]
    ax.fill_between(gens, log["mean"] - log["std"], log["mean"] + log["std"], alpha=0.25, label="mean ± std")
    ax.plot(gens, log["mean"], label="mean", **style)
    ax.plot(gens, log["best"], label="best", **style)
    if env_id is not None:
        import envs

        threshold = envs.make(env_id).reward_threshold
        ax.axhline(threshold, color="black", linestyle="--", linewidth=1, label=f"solved at {threshold:g}")
    ax.set_ylabel("training fitness")
    ax.legend(loc="best", fontsize=8)

    ax = axes["steps"]
    ax.plot(gens, np.cumsum(log["real_steps"]), label="real (episodes running)", **style)
    ax.plot(gens, np.cumsum(log["computed_steps"]), linestyle="--", label="computed (masked lanes too)", **style)
    ax.set_title("cumulative env steps", fontsize=10)
    ax.legend(fontsize=7)
    for title, series in rates:
        ax = axes[title]
        for column, label in series:
            ax.plot(gens, log[column], label=label, **style)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)
    for ax in axes.values():
        ax.set_xlabel("generation")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    fig.suptitle(f"{env_id or 'unknown env'}: {path.name}, {len(gens)} generations")
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out, len(gens)
