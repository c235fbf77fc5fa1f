"""`evojax-rl sweep`: a grid runs as batched programs and writes its table, CSVs and plots; a sweep killed after a
group resumes to the rows of an uninterrupted one; bad input is one line, exit 2, and writes nothing."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from evojax_rl import settings, sweep, trainer
from evojax_rl.cli import main
from evojax_rl.sweep.run import TIMING_COLUMNS

# A small CartPole GA (3 generations of 32 agents, a 4-unit network, no lane compaction: the fastest compile).
SMALL_SETTINGS = ["pop=32", "generations=3", "policy.hidden=[4]", "eval.compaction=[]"]
SMALL = [arg for text in SMALL_SETTINGS for arg in ("--set", text)]
RATES, SIGMAS = ["0.05", "0.1", "0.2", "0.4"], ["0.05", "0.1", "0.2", "0.4"]
GRIDS = [f"mutation.rate={','.join(RATES)}", f"mutation.sigma={','.join(SIGMAS)}"]
GRID = ["--grid", GRIDS[0], "--grid", GRIDS[1], "--seeds", "4"]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_grid_runs_as_one_batched_program_and_writes_table_csv_and_plots(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "CartPole-v1", *GRID, *SMALL, "--out", str(out)]) == 0
    printed, progress = capsys.readouterr()
    assert "16 settings x 4 seeds = 64 runs in 1 program(s)" in printed  # numbers only: one vmapped program
    assert "compiling group 1/1 (64 runs x 3 generations)" in progress and "running group 1/1" in progress
    assert json.loads((out / "sweep.json").read_text())["groups"] == [list(range(16))]

    rows = _rows(out / "runs.csv")
    assert len(rows) == 64
    assert {(r["mutation.rate"], r["mutation.sigma"], r["seed"]) for r in rows} == {
        (str(float(a)), str(float(b)), str(s)) for a in RATES for b in SIGMAS for s in range(4)}
    curves = _rows(out / "curves.csv")
    assert len(curves) == 64 * 3
    best, mean = (np.reshape([float(c[k]) for c in curves], (16, 4, 3)) for k in ("best", "mean"))
    # Every setting starts from its seed's population (init draws no rate or sigma), so generation 0 is the same
    # for every setting of a seed; the settings then differ.
    assert np.all(best[:, :, 0] == best[0, :, 0]) and len(set(best[0, :, 0])) > 1
    assert len({r["final_mean_fitness"] for r in rows if r["seed"] == "0"}) > 8
    for r, curve, means in zip(rows, best.reshape(64, 3), mean.reshape(64, 3)):
        assert float(r["best_fitness"]) == curve.max() and float(r["final_best_fitness"]) == curve[-1]
        reached = np.flatnonzero(curve >= 500.0)  # CartPole's termination.target in the tuned preset
        assert r["solved_generation"] == (str(reached[0]) if reached.size else "")
        # CartPole pays 1 per step: a generation's steps are its mean fitness x 32 agents x 2 episodes (tuned).
        assert int(r["env_steps"]) == pytest.approx(means.sum() * 32 * 2, rel=1e-6)
        assert float(r["run_s"]) == pytest.approx(float(r["group_run_s"]) / 64, abs=1e-5)  # 3-decimal group_run_s

    # A run of the batch is the run `trainer.evolve` trains with its setting and seed (here setting 13, seed 2).
    job = sweep.prepare("CartPole-v1", grid=GRIDS, seeds=4, assignments=SMALL_SETTINGS, out=tmp_path / "x")
    resolved = {**job.plan.settings(13), "seed": 2, "termination.target": None}
    config, params, evaluation, termination = settings.build(resolved, job.env)
    alone = trainer.evolve(job.env, config, params, termination, evaluation=evaluation, seed=2, mesh=None)
    assert job.plan.points[13] == {"mutation.rate": 0.4, "mutation.sigma": 0.1}
    assert [m["best"] for m in alone.history] == list(best[13, 2])

    table = printed.splitlines()
    assert table[0].startswith("CartPole-v1: top 10 of 16 settings by final best fitness")
    finals = {(r["mutation.rate"], r["mutation.sigma"]): [] for r in rows}
    for r in rows:
        finals[r["mutation.rate"], r["mutation.sigma"]].append((float(r["final_best_fitness"]),
                                                                 float(r["final_mean_fitness"])))
    top = max(finals, key=lambda k: tuple(np.mean(finals[k], axis=0)))  # ties: the final population's mean
    finals = {k: [best for best, _ in v] for k, v in finals.items()}
    first = table[2].split()
    assert first[:3] == ["1", f"{float(top[0]):.4g}", f"{float(top[1]):.4g}"]
    assert first[3] == f"{np.mean(finals[top]):.1f}" and first[5] == f"{np.std(finals[top]):.1f}"
    assert len(table) == 2 + 10 + 1
    for name, smallest in (("curves.png", (1000, 400)), ("heatmap.png", (500, 300))):
        with Image.open(out / name) as image:
            low, high = image.convert("L").getextrema()
            assert image.size[0] >= smallest[0] and image.size[1] >= smallest[1] and low < high


# The grid above at two pops, two programs (pop is structural): pop 32 holds the even settings, pop 40 the odd.
# The pop-32 program is the one of the test above, so the persistent compile cache (conftest) spares its compile.
RESUMABLE = ["sweep", "CartPole-v1", *GRID, "--grid", "pop=32,40", *SMALL[2:], "--quiet"]  # SMALL but its pop
KILL_AFTER_FIRST_GROUP = """
import os, signal, sys
from evojax_rl.sweep import run

write = run._write_csv
def write_then_die(path, header, rows):
    write(path, header, rows)
    if path.name == "runs.csv":
        os.kill(os.getpid(), signal.SIGKILL)
run._write_csv = write_then_die
from evojax_rl.cli import main
main(sys.argv[1:])
"""


def test_sweep_killed_after_a_group_resumes_to_the_uninterrupted_rows(tmp_path):
    assert main([*RESUMABLE, "--out", str(tmp_path / "whole")]) == 0
    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1]), os.environ.get(
        "PYTHONPATH", "")])}
    process = subprocess.run([sys.executable, "-c", KILL_AFTER_FIRST_GROUP, *RESUMABLE, "--out", str(killed)],
                             env=env, capture_output=True, text=True, timeout=120)
    assert process.returncode == -9, process.stderr
    first = _rows(killed / "runs.csv")
    assert [(r["setting"], r["pop"]) for r in first] == [(str(i), "32") for i in range(0, 32, 2) for _ in range(4)]
    assert not (killed / "curves.png").exists()

    assert main([*RESUMABLE, "--out", str(killed)]) == 2  # the folder holds a sweep: --resume or another --out
    assert main(["sweep", "--resume", "--out", str(killed), "--seeds", "3"]) == 2  # not the sweep's 4 seeds
    assert main(["sweep", "--resume", "--out", str(killed), "--quiet"]) == 0  # its plan is in sweep.json
    resumed, whole = _rows(killed / "runs.csv"), _rows(tmp_path / "whole" / "runs.csv")
    assert [r for r in resumed if r["pop"] == "32"] == first  # the finished group was not rerun
    results = lambda rows: [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]  # noqa: E731
    assert len(whole) == 128 and results(resumed) == results(whole)
    assert (killed / "curves.csv").read_bytes() == (tmp_path / "whole" / "curves.csv").read_bytes()
    assert (killed / "curves.png").stat().st_size > 10_000 and not (killed / "heatmap.png").exists()  # a 3-D grid


@pytest.mark.parametrize("args, error", [
    (["--grid", "mutation.rat=0.1,0.2"], "mutation.rat: unknown setting; allowed: policy.normalize_obs, policy.hid"),
    (["--grid", "mutation.rate="], "--grid: mutation.rate has no values; allowed: one or more"),
    (["--grid", "mutation.rate=0.1,,0.2"], "--grid: 'mutation.rate=0.1,,0.2' has an empty value; allowed:"),
    (["--grid", "mutation.rate=0.1,1.5"], "mutation.rate: 1.5 is not allowed; allowed: >= 0 and <= 1"),
    (["--grid", "mutation.rate=0.1,0.1"], "--grid: mutation.rate lists 0.1 twice; allowed: each value once"),
    (["--grid", "mutation.kind=gaussian,flip"], "mutation.kind: unknown 'flip' in 'flip'; allowed:"),
    (["--grid", "pop=32.5"], "pop: 32.5 is not allowed; expected a int"),
    (["--grid", "pop=8,32"], "elites: 16 is not allowed; allowed: < pop (8)"),
    (["--grid", "termination.stagnation=0,5"], "--grid: 'termination.stagnation' cannot be swept"),
    (["--grid", "seed=1,2"], "--grid: 'seed' cannot be swept"),
    (["--sample", "mutation.sigma=log:0.01", "--samples", "4"],
     "--sample: 'mutation.sigma=log:0.01' is malformed; allowed: KEY=log:LOW:HIGH, KEY=uniform:LOW:HIGH"),
    (["--sample", "mutation.sigma=normal:0:1", "--samples", "4"], "--sample: 'mutation.sigma=normal:0:1' is malformed"),
    (["--sample", "mutation.sigma=log:0:1", "--samples", "4"],
     "mutation.sigma: 'log:0:1' is not allowed; allowed: log:LOW:HIGH with 0 < LOW < HIGH"),
    (["--sample", "mutation.rate=uniform:0:2", "--samples", "4"], "mutation.rate: 2.0 is not allowed; allowed:"),
    (["--sample", "mutation.kind=uniform:0:1", "--samples", "4"], "mutation.kind: 'uniform:0:1' is not allowed"),
    (["--sample", "mutation.sigma=log:0.01:1"], "--samples: missing; allowed:"),
    (["--grid", "pop=32,64", "--samples", "3"], "--samples: 3 is given without --sample"),
    (["--grid", "pop=32,64", "--seeds", "0"], "--seeds: 0 is out of range; allowed: >= 1"),
    (["--set", "pop=64"], "--grid: nothing to sweep; allowed:"),
    (["--grid", "pop=32,64", "--sample", "pop=choice:32,48", "--samples", "2"], "--sample: pop is swept twice"),
    (["--file", "GRIDS"], "--file: 'grids' is not allowed; allowed: grid, sample, seeds, samples"),
    (["--file", "SAMPLE"], "--file: sample.mutation.sigma = 0.1 is not allowed; allowed: a string"),
    (["--resume", "--grid", "pop=32,64"], "--resume: needs --out DIR"),
])
def test_bad_sweep_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, monkeypatch, args, error):
    files = {"GRIDS": "[grids]\npop = [32, 64]\n", "SAMPLE": "samples = 2\n[sample]\nmutation.sigma = 0.1\n"}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    args = [str(tmp_path / a) if a in files else a for a in args]
    out = [] if "--resume" in args else ["--out", str(tmp_path / "out")]
    monkeypatch.chdir(tmp_path)  # nothing may appear beside the files either (the default --out is runs/...)
    assert main(["sweep", "CartPole-v1", *args, *out]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"evojax-rl: error: {error}"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(files)


def test_resume_of_a_folder_without_a_sweep_and_a_taken_folder_are_one_line(tmp_path, capsys):
    assert main(["sweep", "CartPole-v1", "--grid", "pop=32,64", "--resume", "--out", str(tmp_path)]) == 2
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["sweep", "CartPole-v1", "--grid", "pop=32,64", "--out", str(tmp_path)]) == 2
    first, second = capsys.readouterr().err.splitlines()
    assert first.startswith("evojax-rl: error: --resume: ") and "holds no sweep (no sweep.json)" in first
    assert second.startswith("evojax-rl: error: --out: ") and "is not empty" in second
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_file_grid_and_sample_plan_and_group(tmp_path):
    """A sweep file's grid x sample draws: draws in their bounds (ints rounded), the same plan twice, one program
    per structural combination (pop, elites, mutation.kind), the numbers (mutation.sigma) within a program."""
    (tmp_path / "sweep.toml").write_text('seeds = 2\nsamples = 6\n[grid]\npop = [32, 64]\n'
                                         '[sample]\nmutation.sigma = "log:0.01:1"\nelites = "uniform:2:8"\n'
                                         'mutation.kind = "choice:gaussian,swap"\n')
    job = sweep.prepare("CartPole-v1", file=tmp_path / "sweep.toml", out=tmp_path / "out")
    plan = job.plan
    assert plan.keys == ["pop", "mutation.sigma", "mutation.kind", "elites"] and plan.seed_values == [0, 1]
    assert len(plan.points) == 2 * 6 and [p["pop"] for p in plan.points] == [32] * 6 + [64] * 6
    assert plan.points[:6] == [{**p, "pop": 32} for p in plan.points[6:]]  # each draw with every grid point
    sigmas = [p["mutation.sigma"] for p in plan.points[:6]]
    assert all(0.01 <= s <= 1 for s in sigmas) and len(set(sigmas)) == 6
    assert all(isinstance(p["elites"], int) and 2 <= p["elites"] <= 8 for p in plan.points)
    assert sweep.prepare("CartPole-v1", file=tmp_path / "sweep.toml", out=tmp_path / "out").plan == plan
    structural = lambda p: (p["pop"], p["elites"], p["mutation.kind"])  # noqa: E731
    assert len(job.groups) == len({structural(p) for p in plan.points})
    for config, _, members in job.groups:
        assert {structural(plan.points[i]) for i in members} == {(config.pop_size, config.elites, config.mutation)}
    assert not (tmp_path / "out").exists()
