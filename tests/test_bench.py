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
        assert f"`evojax-rl bench {name} --quick`" in (out / f"{name}.md").read_text()
    # What each baseline comparison measured, side by side: the vectorised side is the faster one.
    assert all(r["ratio"] > 1 for r in results["evaluation"]["rows"] + results["sequential"]["rows"])
    assert [r["pop"] for r in results["scaling"]["rows"]] == [64, 1024, 16384]
    assert all(r["peak_mib"] > 0 and r["real_steps_per_s"] > 0 for r in results["scaling"]["rows"])
    cold, warm = results["startup"]["rows"]
    assert (cold["compile_cache"], warm["compile_cache"]) == ("miss", "hit")
    assert warm["compile_s"] < cold["compile_s"] and warm["champion"] == cold["champion"]


def test_unknown_part_is_one_line_and_status_2(tmp_path):
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "bench", "speed", "--out", str(tmp_path / "r")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "NAME: 'speed' is not allowed; allowed: evaluation, sequential, scaling, startup" in run.stderr
    assert not (tmp_path / "r").exists()
