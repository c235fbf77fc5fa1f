"""The README's main job: `evojax-rl run CartPole-v1` with defaults solves it, in JAX and in Gymnasium."""

import json
import subprocess
import sys


def test_default_run_solves_cartpole_in_jax_and_gymnasium(tmp_path):
    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "run", "CartPole-v1", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["champion_mean_return"] == 500.0 and summary["eval_episodes"] == 100
    ev = subprocess.run([sys.executable, "-m", "evojax_rl", "eval", str(out), "--gym", "--episodes", "100", "--json"],
                        capture_output=True, text=True, timeout=900)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(ev.stdout)
    assert result["jax"]["mean_return"] == 500.0
    assert result["backend"] == "gymnasium" and result["mean_return"] >= 475.0
