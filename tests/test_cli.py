"""The evojax-rl command line, run as users run it (subprocesses), and its handling of bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from evojax_rl.cli import main

SMALL = ["--pop", "64", "--generations", "4", "--set", "policy.hidden=[8]", "--quiet"]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "evojax_rl", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


def test_run_writes_a_complete_run_folder_and_is_deterministic(tmp_path):
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        proc = _cli("run", "MountainCar-v0", *SMALL, "--seed", "3", "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        assert "MountainCar-v0: champion" in proc.stdout
        runs.append(out)
    a, b = runs
    for name in ("config.toml", "log.csv", "champion.npz", "summary.json"):
        assert (a / name).is_file()
    assert (a / "log.csv").read_text() == (b / "log.csv").read_text()
    assert len((a / "log.csv").read_text().splitlines()) == 1 + 4
    with np.load(a / "champion.npz") as ca, np.load(b / "champion.npz") as cb:
        assert ca["genome"].tobytes() == cb["genome"].tobytes()
    summary = json.loads((a / "summary.json").read_text())
    assert summary["generations_run"] == 4 and summary["env_steps"] > 0
    assert summary["compile_s"] > 0 and summary["run_s"] > 0
    rerun = _cli("run", "MountainCar-v0", "--config", str(a / "config.toml"), "--out", str(tmp_path / "c"), "--quiet")
    assert rerun.returncode == 0, rerun.stderr
    assert (tmp_path / "c" / "log.csv").read_text() == (a / "log.csv").read_text()


def test_eval_json_on_both_backends(tmp_path):
    out = tmp_path / "run"
    assert _cli("run", "CartPole-v1", *SMALL, "--out", str(out)).returncode == 0
    proc = _cli("eval", str(out), "--episodes", "5", "--gym", "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["env_id"] == "CartPole-v1" and result["backend"] == "gymnasium" and result["episodes"] == 5
    assert {"mean_return", "std_return"} <= set(result) and "mean_return" in result["jax"]


BAD = [
    (["run", "Pong-v9"], "env_id"),
    (["run", "CartPole-v1", "--pop", "1"], "pop"),
    (["run", "CartPole-v1", "--pop", "16", "--set", "elites=16"], "elites"),
    (["run", "CartPole-v1", "--set", "mutation.rate=1.5"], "mutation.rate"),
    (["run", "CartPole-v1", "--set", "crossover.rate=-0.1"], "crossover.rate"),
    (["run", "CartPole-v1", "--set", "immigrants.p_init=2"], "immigrants.p_init"),
    (["run", "CartPole-v1", "--set", "mutation.sigma=-1"], "mutation.sigma"),
    (["run", "CartPole-v1", "--set", "sharing.radius=-1"], "sharing.radius"),
    (["run", "CartPole-v1", "--pop", "32", "--set", "eval.candidates=33"], "eval.candidates"),
    (["run", "CartPole-v1", "--set", "eval.candidates=0"], "eval.candidates"),
    (["run", "CartPole-v1", "--set", "eval.tail_lanes=16"], "eval.tail_lanes: 16 is not allowed without"),
    (["run", "CartPole-v1", "--set", "eval.tail_lanes=-1"], "eval.tail_lanes"),
    (["run", "CartPole-v1", "--pop", "8", "--set", "elites=2", "--set", "selection.tournament_size=9"],
     "selection.tournament_size"),
    (["run", "CartPole-v1", "--set", "selection.kind=lottery"], "selection.kind"),
    (["run", "CartPole-v1", "--set", "crossover.kind=fusion"], "crossover.kind"),
    (["run", "CartPole-v1", "--set", "mutation.kind=teleport"], "mutation.kind"),
    (["run", "CartPole-v1", "--set", "immigrants.decay=cubic"], "immigrants.decay"),
    (["run", "CartPole-v1", "--set", "mutation.rate"], "--set"),
    (["run", "CartPole-v1", "--set", "no.such=1"], "no.such"),
    (["run", "CartPole-v1", "--set", "pop=many"], "pop"),
    (["run", "CartPole-v1", "--preset", "nope"], "--preset"),
    (["run", "CartPole-v1", "--config", "/nonexistent.toml"], "--config"),
    (["eval", "/nonexistent-run"], "RUN_DIR"),
    (["run", "CartPole-v1", "--pop", "ten"], "--pop"),
    (["run", "CartPole-v1", "--coordinator", "nohost"], "--coordinator: 'nohost' is not allowed"),
    (["run", "CartPole-v1", "--coordinator", "h:1", "--num-processes", "2", "--process-id", "2"],
     "--process-id: 2 is not allowed; allowed: 0 to 1"),
    (["run", "--resume", "/nonexistent-run"], "--resume"),
    (["run", "CartPole-v1", "--checkpoint-every", "-1"], "--checkpoint-every"),
]


@pytest.mark.parametrize("argv,field", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_gives_one_line_and_exit_2(argv, field, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists()  # nothing was written


def test_existing_run_is_never_overwritten_without_force(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "log.csv").write_text("precious\n")
    assert main(["run", "CartPole-v1", "--out", str(out), "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "log.csv").read_text() == "precious\n"


def test_eval_of_a_corrupt_run_is_one_line(tmp_path, capsys):
    (tmp_path / "champion.npz").write_bytes(b"not an npz")
    assert main(["eval", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "corrupt" in err
    assert main(["eval", str(tmp_path / "missing")]) == 2


def test_envs_and_presets_list(capsys):
    assert main(["envs"]) == 0
    listed = capsys.readouterr().out
    assert "CartPole-v1" in listed and "MountainCar-v0" in listed
    assert main(["presets"]) == 0
    assert "paper" in capsys.readouterr().out


def test_progress_rate_leaves_out_the_target_checks_time(monkeypatch):
    """The bar's env-steps/s of a generation after a checked one counts the generation's own time, not the check's
    (whose `check_s` the trainer adds to the checked generation's metrics after the bar has shown them)."""
    import types

    from evojax_rl import cli

    clock = iter([0.0, 1.0, 5.0])  # the bar made at 0 s; generation 0 shown at 1 s, generation 1 at 5 s
    monkeypatch.setattr(cli, "time", types.SimpleNamespace(perf_counter=lambda: next(clock)))
    bar, update, _ = cli._progress(2, 0, quiet=False)
    first = {"best": 2.0, "mean": 0.0, "real_steps": 1000.0}
    update(0, first)
    assert bar.postfix.endswith("steps_s=1e+03")
    first["check_s"] = 3.0  # the check after generation 0 took 3 of the 4 s before generation 1 was shown
    update(1, {"best": 0.0, "mean": 0.0, "real_steps": 1000.0})
    assert bar.postfix.endswith("steps_s=1e+03")
    bar.close()
