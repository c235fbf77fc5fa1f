"""`evojax-rl run LunarLander-v3` and `evojax-rl eval RUN --gym` end to end (solving it is issue 4's).

Slow: the three LunarLander compilations (a generation, the champion evaluator, `eval`) take ~4.5 minutes on 2
cores, more than the whole rest of the suite.
"""

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["LunarLander-v3", "LunarLanderContinuous-v3"])
def test_run_and_eval_in_gymnasium(tmp_path, env_id):
    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "run", env_id, "--pop", "16", "--generations", "2",
                          "--set", "elites=2", "--set", "eval.episodes=2", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stderr
    assert json.loads((out / "summary.json").read_text())["generations_run"] == 2
    ev = subprocess.run([sys.executable, "-m", "evojax_rl", "eval", str(out), "--gym", "--episodes", "2", "--json"],
                        capture_output=True, text=True, timeout=1200)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(ev.stdout)
    assert result["env_id"] == env_id and result["backend"] == "gymnasium" and result["episodes"] == 2
    assert -1000 < result["mean_return"] < 400 and -1000 < result["jax"]["mean_return"] < 400
