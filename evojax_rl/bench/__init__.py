"""`evojax-rl bench`: the speed benchmarks, each measured side by side with its baseline in one run.

Parts (`PARTS`): `evaluation` (CartPole-v1's vectorised evaluation against a Gymnasium + NumPy loop), `sequential`
(a whole GA generation against the same GA run the paper's way, one agent after another in Gymnasium), `scaling` (a
generation against the population, with peak memory), `startup` (a CLI run's start with a cold and a warm compile
cache) and `training` (a training run's env-steps/s against one Gymnasium process and EnvPool). Each part's
`run(quick)` returns a `Report`; `write` saves it as `NAME.md`, `NAME.json` (rows, date, the machine:
`evojax_rl.machine.describe`) and `NAME.png` in the output folder (`benchmarks/results/` in a checkout). `--quick`
sizes finish within two minutes on 2 cores, for a test.
"""

from __future__ import annotations

import dataclasses
import datetime
import importlib
import json
from pathlib import Path
from typing import Any, Callable, Optional

PARTS = ("evaluation", "sequential", "scaling", "startup", "training")


@dataclasses.dataclass
class Report:
    """One benchmark's results.

    Attributes:
      name: the part (`PARTS`), also the files' stem.
      title: a heading.
      columns: (row key, column heading, format spec) of the table, in order.
      rows: one dict per measurement (JSON-able; None where a value was not measured, "-" in the table).
      notes: lines printed under the table (how it was measured).
      figure: draws the rows into a matplotlib `Figure` it is given (None: no PNG).
    """

    name: str
    title: str
    columns: list[tuple[str, str, str]]
    rows: list[dict[str, Any]]
    notes: list[str] = dataclasses.field(default_factory=list)
    figure: Optional[Callable[[Any, list[dict]], None]] = None

    def table(self) -> list[str]:
        """The rows as markdown table lines."""
        lines = ["| " + " | ".join(head for _, head, _ in self.columns) + " |",
                 "|" + "|".join("---:" if spec else "---" for _, _, spec in self.columns) + "|"]
        for row in self.rows:
            lines.append("| " + " | ".join("-" if row[key] is None else format(row[key], spec)
                                           for key, _, spec in self.columns) + " |")
        return lines


def method(doc: str) -> str:
    """The paragraph after a benchmark module docstring's first (how it measures), on one line: a report's note."""
    return " ".join(doc.split("\n\n")[1].split())


def run(name: str, quick: bool) -> Report:
    """Runs one part (`PARTS`) at its full or `quick` sizes."""
    if name not in PARTS:
        raise ValueError(f"benchmark: {name!r} is not allowed; allowed: {', '.join(PARTS)}")
    return importlib.import_module(f"evojax_rl.bench.{name}").run(quick)


def write(report: Report, out: Path, quick: bool, command: Optional[str] = None) -> list[Path]:
    """Saves `report` as `out/NAME.md`, `.json` and (with a figure) `.png`; returns the paths written. `command`
    is what produced it (default `evojax-rl bench NAME [--quick]`)."""
    from evojax_rl.machine import describe

    out.mkdir(parents=True, exist_ok=True)
    machine = describe()
    command = command or f"evojax-rl bench {report.name}{' --quick' if quick else ''}"
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    stem = out / report.name
    text = [f"# {report.title}", "", f"`{command}`, {date}; {machine['summary']}.", "", *report.table()]
    if report.notes:
        text += ["", *report.notes]
    paths = [stem.with_suffix(".md"), stem.with_suffix(".json")]
    paths[0].write_text("\n".join(text) + "\n")
    paths[1].write_text(json.dumps(dict(name=report.name, title=report.title, command=command, quick=quick,
                                        date=date, machine=machine, rows=report.rows), indent=1) + "\n")
    if report.figure is not None:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        fig = Figure(figsize=(12, 4), layout="constrained")
        report.figure(fig, report.rows)
        fig.suptitle(f"{report.title} ({machine['summary']})", fontsize=9)
        paths.append(stem.with_suffix(".png"))
        fig.savefig(paths[-1], dpi=100)
    return paths
