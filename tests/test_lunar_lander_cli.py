"""`evojax-rl run LunarLander-v3` and `evojax-rl eval RUN --gym` end to end (solving it is issue 4's).

Slow: the three LunarLander compilations (a generation, the champion evaluator, `eval`) take ~4.5 minutes on 2
cores, more than the whole rest of the suite; the JAX replay of the champion adds one more (~1 minute).
"""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

EPISODES = 5  # Gymnasium episodes of `eval --gym`, reset with seeds 0..4


def _replay_in_jax(spec, genome, seeds):
    """`[len(seeds)]` returns of `genome` in the JAX env on Gymnasium's own random stream for `reset(seed)`."""
    import jax
    import jax.numpy as jnp

    from envs.lunar_lander import env as E
    from envs.testing import lunar_lander_gym, lunar_lander_replay
    from evojax_rl import policy

    draws = [lunar_lander_gym.draws(s, E.Params().max_steps) for s in seeds]
    stack = lambda k: jnp.asarray(np.stack([d[k] for d in draws]))  # noqa: E731
    layers = policy.unflatten(spec, jnp.asarray(genome)[None])
    act = lambda obs: policy.apply(spec, layers, obs[None, None])[0, 0]  # noqa: E731
    run = jax.jit(jax.vmap(lambda h, f, d: lunar_lander_replay.episode(act, h, f, 0, 0, d, E.Params(),
                                                                       not spec.discrete)))
    returns, _, _ = run(stack("heights"), stack("force"), stack("dispersion"))
    return np.asarray(returns, np.float64)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["LunarLander-v3", "LunarLanderContinuous-v3"])
def test_run_and_eval_in_gymnasium(tmp_path, env_id):
    from evojax_rl import run_dir
    from evojax_rl.deploy import gym_returns

    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "evojax_rl", "run", env_id, "--pop", "16", "--generations", "2",
                          "--set", "elites=2", "--set", "eval.episodes=2", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    log = list(csv.DictReader(open(out / "log.csv")))
    assert summary["generations_run"] == len(log) == 2
    assert summary["best_training_fitness"] == max(float(row["best"]) for row in log)
    assert math.isfinite(summary["champion_mean_return"])

    ev = subprocess.run([sys.executable, "-m", "evojax_rl", "eval", str(out), "--gym", "--episodes", str(EPISODES),
                         "--json"], capture_output=True, text=True, timeout=1200)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(ev.stdout)
    assert result["env_id"] == env_id and result["backend"] == "gymnasium" and result["episodes"] == EPISODES
    assert math.isfinite(result["jax"]["mean_return"])

    # `eval --gym` reports the saved champion in Gymnasium's env on seeds 0..4 ...
    saved_env, spec, genome = run_dir.load_champion(out)
    assert saved_env == env_id
    gym = gym_returns(env_id, spec, genome, EPISODES, seed=0)
    assert result["mean_return"] == pytest.approx(gym.mean(), abs=1e-9)
    assert result["std_return"] == pytest.approx(gym.std(), abs=1e-9)
    # ... and the JAX env with the JAX policy, replaying Gymnasium's draws for those seeds, scores the same episodes
    # alike (a NumPy policy or env that differs from the JAX one changes every episode; a chaotic episode may drift
    # apart: 1 of 24 episodes of random genomes did, in the continuous env, when this test was written).
    jax_returns = _replay_in_jax(spec, genome, range(EPISODES))
    agree = np.abs(jax_returns - gym) < 0.5
    assert agree.sum() >= EPISODES - 1, f"Gymnasium {gym}, JAX replay {jax_returns}"
