"""`evojax-rl run LunarLander-v3` (and the continuous env) with defaults solves it: >= 200 over 100 episodes of
Gymnasium's own env, the champion trained only in the JAX env.

Slow: the default (seed 0) runs take 10 and 12.5 minutes on 2 cores (README table), so these run only with
`pytest -m slow`.
"""

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["LunarLander-v3", "LunarLanderContinuous-v3"])
def test_default_run_solves_lunar_lander_in_gymnasium(tmp_path, env_id):
    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "run", env_id, "--out", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr
    ev = subprocess.run([sys.executable, "-m", "evojax_rl", "eval", str(out), "--gym", "--episodes", "100", "--json"],
                        capture_output=True, text=True, timeout=900)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(ev.stdout)
    assert result["backend"] == "gymnasium" and result["episodes"] == 100
    assert result["mean_return"] >= 200.0 and result["jax"]["mean_return"] >= 200.0
