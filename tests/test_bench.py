"""`evojax-rl bench --quick`: every part runs at small sizes and writes its markdown, JSON and PNG."""

import json
import subprocess
import sys

from evojax_rl import bench


def test_quick_suite_writes_every_part(tmp_path):
    out = tmp_path / "results"
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "bench", "--quick", "--out", str(out)],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    results = {}
    for name in bench.PARTS:
        assert {p.name for p in out.glob(f"{name}.*")} == {f"{name}.md", f"{name}.json", f"{name}.png"}
        results[name] = json.loads((out / f"{name}.json").read_text())
        assert results[name]["quick"] and results[name]["command"] == f"evojax-rl bench {name} --quick"
        machine = results[name]["machine"]
        assert machine["cores"] >= 1 and machine["cpu"] and machine["jax"] and machine["devices"] >= 1
        assert "cpu_kind" in machine  # "" where /proc/cpuinfo names no x86 family
        assert f"`evojax-rl bench {name} --quick`" in (out / f"{name}.md").read_text()
    # What each baseline comparison measured, side by side: the vectorised side is the faster one.
    assert all(r["ratio"] > 1 for r in results["evaluation"]["rows"] + results["sequential"]["rows"])
    assert [r["pop"] for r in results["scaling"]["rows"]] == [64, 1024, 16384]
    assert all(r["peak_mib"] > 0 and r["real_steps_per_s"] > 0 for r in results["scaling"]["rows"])
    cold, warm = results["startup"]["rows"]
    assert (cold["compile_cache"], warm["compile_cache"]) == ("miss", "hit")
    assert warm["compile_s"] < cold["compile_s"] and warm["champion"] == cold["champion"]
    (training,) = results["training"]["rows"]  # CartPole-v1, 3 generations, beside both baselines
    assert training["env_id"] == "CartPole-v1" and training["env_steps"] > 0 and training["run_s"] > 0
    assert training["vs_gym"] == training["steps_per_s"] / training["gym_steps_per_s"]
    assert set(training["envpool_by_num_envs"]) == {"64", "256"} and training["envpool_num_envs"] in (64, 256)
    assert training["envpool_steps_per_s"] == max(training["envpool_by_num_envs"].values()) > 0
    assert training["vs_envpool"] == training["steps_per_s"] / training["envpool_steps_per_s"]


def test_unknown_part_is_one_line_and_status_2(tmp_path):
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "bench", "speed", "--out", str(tmp_path / "r")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "NAME: 'speed' is not allowed; allowed: evaluation, sequential, scaling, startup, training" in run.stderr
    assert not (tmp_path / "r").exists()


def test_a_baseline_not_installed_leaves_its_columns_empty(monkeypatch, capsys):
    """Without EnvPool (an optional extra) the training part still measures the rest, and says why it cannot."""
    from evojax_rl.bench import training

    monkeypatch.setattr(training.importlib.util, "find_spec", lambda name: None)
    monkeypatch.setattr(training, "training_rate", lambda env_id, seed, out, generations: dict(
        generations_run=2, champion_mean_return=9.0, env_steps=1000, run_s=2.0, check_s=1.0, compile_s=3.0,
        env_steps_per_s=500.0))
    rows = training.measure([("CartPole-v1", 0)], (64,), seconds=0.05, repeats=1)
    assert 'EnvPool is not installed (pip install "evojax-rl[bench]")' in capsys.readouterr().err
    assert rows[0]["envpool_steps_per_s"] is None and rows[0]["generation_steps_per_s"] == 1000.0
    assert rows[0]["gym_steps_per_s"] > 0
    assert training.report(rows, (64,)).table()[2].endswith("| - | - | - |")
