"""`evojax-rl run LunarLander-v3 --seed S` (and the continuous env) with defaults solves it for at least 4 of the
seeds 0-4: >= 200 over 100 episodes of Gymnasium's own env (issue 4's bar, the README table's runs) and of the JAX
env it was trained in only.

Slow: five runs of 9-22 minutes each per env on 2 cores (README table), so these run only with `pytest -m slow`.
"""

import json
import subprocess
import sys

import pytest

SEEDS = range(5)


def _scores(out, env_id: str, seed: int) -> tuple[float, float]:
    """(Gymnasium, JAX) mean returns of a default run's champion over 100 episodes."""
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "run", env_id, "--seed", str(seed), "--out", str(out),
                          "--quiet"], capture_output=True, text=True, timeout=1800)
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
