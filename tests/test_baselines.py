"""The RL baselines of `evojax-rl experiment vs-rl`: each method trains for real at a small budget and returns a
consistent curve; the comparison resumes, reports and rejects bad input before anything runs."""

import csv
import dataclasses
import importlib.util
import json
import sys

import gymnasium
import pytest

from evojax_rl import baselines, cli
from evojax_rl.baselines import Curve
from evojax_rl.experiments import vs_rl

# Skips without importing: importing rl_zoo3 replaces Gymnasium's TimeLimit in the whole process.
needs_baselines = pytest.mark.skipif(
    any(importlib.util.find_spec(p) is None for p in ("rl_zoo3", "stable_baselines3", "rejax", "torch")),
    reason="the `baselines` extra is not installed")


def _check_curve(curve: Curve, method: str, env_id: str):
    assert (curve.method, curve.env_id) == (method, env_id)
    assert len(curve.env_steps) == len(curve.wall_s) == len(curve.score) >= 1
    assert curve.env_steps == sorted(curve.env_steps) and curve.wall_s == sorted(curve.wall_s)
    assert curve.wall_s[0] >= 0 and curve.compile_s > 0 and curve.gym_episodes > 0
    if curve.steps_to_threshold is not None:
        assert curve.steps_to_threshold in curve.env_steps
        assert curve.score[curve.env_steps.index(curve.steps_to_threshold)] >= curve.threshold or method == "ga"


def test_ga_curve_on_cartpole_reaches_the_threshold():
    from evojax_rl.baselines import ga

    curve = ga.train("CartPole-v1", seed=0, gym_episodes=5, assignments=("pop=256",))
    _check_curve(curve, "ga", "CartPole-v1")
    assert curve.parallel == 256 * 2 and curve.threshold == 475.0
    # The tuned CartPole preset stops at its target of 500 on fresh episodes: Gymnasium then scores it 500.
    assert curve.steps_to_threshold == curve.total_steps and curve.gym_mean == 500.0


@needs_baselines
def test_jax_ppo_takes_the_zoo_settings_and_trains_on_our_env():
    from evojax_rl.baselines import jax_ppo

    config = jax_ppo.rejax_config("CartPole-v1")
    # rl-baselines3-zoo's ppo.yml for CartPole-v1: 8 envs x 32 steps, batch 256, 20 epochs, lin_0.001, lin_0.2.
    assert (config["num_envs"], config["num_steps"], config["num_minibatches"], config["num_epochs"]) == (8, 32, 1, 20)
    assert (config["learning_rate"], config["clip_eps"], config["total_timesteps"]) == (0.001, 0.2, 100_000)
    assert jax_ppo.rejax_config("MountainCar-v0")["normalize_observations"]
    curve = jax_ppo.train("CartPole-v1", seed=0, evals=4, eval_episodes=4, gym_episodes=3, budget=4096)
    _check_curve(curve, "jax-ppo", "CartPole-v1")
    assert curve.parallel == 8 and curve.budget == 4096 and curve.env_steps[0] == 0


@needs_baselines
@pytest.mark.parametrize("algo", ["ppo", "dqn", "a2c"])
def test_sb3_trains_with_the_zoo_settings(algo):
    from evojax_rl.baselines import sb3

    time_limit = gymnasium.wrappers.TimeLimit
    curve = sb3.train(algo, "CartPole-v1", seed=0, evals=4, eval_episodes=2, gym_episodes=2, budget=2048)
    _check_curve(curve, algo, "CartPole-v1")
    # The zoo's patch of Gymnasium stayed in the child process that trained.
    assert gymnasium.wrappers.TimeLimit is time_limit and "rl_zoo3" not in sys.modules
    assert curve.parallel == {"ppo": 8, "dqn": 1, "a2c": 8}[algo] and curve.budget == 2048
    assert curve.total_steps <= 2048 + curve.parallel * 32


def _fake_curve(method, env_id, seed):
    steps = [1000, 2000, 3000]
    return Curve(method=method, env_id=env_id, seed=seed, parallel=4, budget=3000, threshold=475.0,
                 env_steps=steps, wall_s=[0.5, 1.0, 1.5], score=[10.0, 480.0, 500.0], steps_to_threshold=2000,
                 wall_to_threshold=1.0, gym_mean=499.0, gym_std=1.0, gym_episodes=100, compile_s=2.0)


def test_comparison_resumes_and_writes_its_report(tmp_path, monkeypatch):
    trained = []

    def fake_train(method, env_id, seed):  # the resume and report logic, without training for minutes
        trained.append((method, env_id, seed))
        if len(trained) == 3:
            raise KeyboardInterrupt  # killed during its third run
        return _fake_curve(method, env_id, seed)

    monkeypatch.setattr(vs_rl, "train", fake_train)
    with pytest.raises(KeyboardInterrupt):
        vs_rl.run(tmp_path, ("ga", "ppo"), ("CartPole-v1",), 2, say=lambda line: None)
    assert len(list((tmp_path / "vs-rl").glob("*.json"))) == 2
    trained.clear()
    monkeypatch.setattr(vs_rl, "train", lambda *a: trained.append(a) or _fake_curve(*a))
    curves = vs_rl.run(tmp_path, ("ga", "ppo"), ("CartPole-v1",), 2, say=lambda line: None)
    assert trained == [("ppo", "CartPole-v1", 0), ("ppo", "CartPole-v1", 1)]  # the finished ones are skipped
    assert [(c.method, c.seed) for c in curves] == [("ga", 0), ("ga", 1), ("ppo", 0), ("ppo", 1)]
    assert dataclasses.asdict(curves[0]) == json.loads(vs_rl.run_file(tmp_path, "ga", "CartPole-v1", 0).read_text())

    vs_rl.write_csv(tmp_path / "vs-rl.csv", curves)
    vs_rl.write_summary(tmp_path / "vs-rl.md", curves, "evojax-rl experiment vs-rl", "this machine")
    vs_rl.write_plot(tmp_path / "vs-rl.png", curves)
    rows = list(csv.DictReader(open(tmp_path / "vs-rl.csv")))
    assert len(rows) == 4 and rows[0]["steps_to_threshold"] == "2000"
    table = (tmp_path / "vs-rl.md").read_text()
    assert "Written by `evojax-rl experiment vs-rl` on this machine, from every run saved in the folder" in table
    assert "| CartPole-v1 (≥ 475) | ga | 2 / 2 | 4 | 2,000 | 500 | 1.0 | 3,000 | 2.0 | 499.0 ± 1.0 |" in table
    assert (tmp_path / "vs-rl.png").stat().st_size > 10_000


@pytest.mark.parametrize("flags, message", [
    (["--methods", "ga,es"], "--methods: 'es' is not allowed; allowed: ga, jax-ppo, ppo, dqn, a2c"),
    (["--methods", ","], "--methods: ',' names no method"),
    (["--env", "Pendulum-v1"], "--env: 'Pendulum-v1' is not allowed for vs-rl"),
    (["--seeds", "0"], "--seeds: 0 is out of range; allowed: >= 1"),
    (["--set", "pop=64"], "--set: not allowed for vs-rl"),
    (["--num-processes", "2"], "--coordinator, --num-processes, --process-id: not allowed for vs-rl"),
])
def test_bad_comparison_input_is_one_line_and_status_2(tmp_path, capsys, flags, message):
    out = tmp_path / "out"
    assert cli.main(["experiment", "vs-rl", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_a_missing_extra_is_named_before_anything_runs(monkeypatch):
    real = baselines.importlib.util.find_spec
    monkeypatch.setattr(baselines.importlib.util, "find_spec", lambda name: None if name == "rl_zoo3" else real(name))
    with pytest.raises(ValueError, match=r"--methods: dqn needs rl_zoo3, not installed; .*'\.\[baselines\]'"):
        baselines.check_methods(("ga", "dqn"))
    baselines.check_methods(("ga",))


def test_experiment_list_names_the_comparison(capsys):
    assert cli.main(["experiment", "list"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert listed[-1].split()[:3] == ["vs-rl", "Fig.", "9"] and "PPO, DQN and A2C" in listed[-1]
