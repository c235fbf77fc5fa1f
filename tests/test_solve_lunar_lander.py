"""`evojax-rl run LunarLander-v3 --seed S` (and the continuous env) with defaults solves it for at least 4 of the
seeds 0-4: >= 200 over 100 episodes of Gymnasium's own env, the champion trained only in the JAX env (issue 4's
bar, the README table's runs).

Slow: five runs of 9-17 minutes each per env on 2 cores (README table), so these run only with `pytest -m slow`.
"""

import json
import subprocess
import sys

import pytest

SEEDS = range(5)


def _gym_score(out, env_id: str, seed: int) -> float:
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "run", env_id, "--seed", str(seed), "--out", str(out),
                          "--quiet"], capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr
    ev = subprocess.run([sys.executable, "-m", "evojax_rl", "eval", str(out), "--gym", "--episodes", "100", "--json"],
                        capture_output=True, text=True, timeout=900)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(ev.stdout)
    assert result["backend"] == "gymnasium" and result["episodes"] == 100
    return result["mean_return"]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["LunarLander-v3", "LunarLanderContinuous-v3"])
def test_default_runs_solve_lunar_lander_in_gymnasium_for_4_of_5_seeds(tmp_path, env_id):
    scores = {seed: _gym_score(tmp_path / f"seed{seed}", env_id, seed) for seed in SEEDS}
    assert sum(score >= 200.0 for score in scores.values()) >= 4, scores
