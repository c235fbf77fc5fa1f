"""`evojax-rl run LunarLander-v3 --seed S` (and the continuous env) with defaults solves it for at least 4 of the
seeds 0-4 within 20 minutes each: >= 200 over 100 episodes of Gymnasium's own env (issue 4's bar, the README
table's runs) and of the JAX env it was trained in. A run still going at 20 minutes is stopped and counts as a
failing seed.

Slow: five runs of 9-20 minutes each per env on 2 cores (README table), so these run only with `pytest -m slow`.
"""

import json
import subprocess
import sys

import pytest

SEEDS = range(5)
TIME_LIMIT_S = 20 * 60  # issue 4's bar for one run, compilation included


def _scores(out, env_id: str, seed: int) -> tuple[float, float]:
    """(Gymnasium, JAX) mean returns of a default run's champion over 100 episodes; -inf for a run over the
    time limit."""
    try:
        run = subprocess.run([sys.executable, "-m", "evojax_rl", "run", env_id, "--seed", str(seed), "--out",
                              str(out), "--quiet"], capture_output=True, text=True, timeout=TIME_LIMIT_S)
    except subprocess.TimeoutExpired:
        return -float("inf"), -float("inf")
    assert run.returncode == 0, run.stderr
    ev = subprocess.run([sys.executable, "-m", "evojax_rl", "eval", str(out), "--gym", "--episodes", "100", "--json"],
                        capture_output=True, text=True, timeout=900)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(ev.stdout)
    assert result["backend"] == "gymnasium" and result["episodes"] == 100
    return result["mean_return"], result["jax"]["mean_return"]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["LunarLander-v3", "LunarLanderContinuous-v3"])
def test_default_runs_solve_lunar_lander_in_gymnasium_for_4_of_5_seeds(tmp_path, env_id):
    scores = {seed: _scores(tmp_path / f"seed{seed}", env_id, seed) for seed in SEEDS}
    assert sum(gym >= 200.0 and jax >= 200.0 for gym, jax in scores.values()) >= 4, scores
