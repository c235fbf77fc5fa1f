"""`--devices`: the population sharded over 4 devices gives the run of 1 device; bad device counts are one line."""

import csv
import io
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import envs
from evojax_rl.cli import main
from evojax_rl.policy import PolicySpec
from evojax_rl.rollout import episode_returns, spread_returns
from evojax_rl.sharding import mesh_over

# Per-agent work is bit-identical on any device count: the best fitness, the real env steps, the rates, the
# champion. The population's mean and std are sums whose order follows the sharding (last-bit differences), and
# computed_steps counts the lanes each device stepped, which depends on how the agents are split.
EXACT = ("generation", "best", "real_steps", "mutation_rate", "mutation_sigma", "immigrant_p", "frontier_weight")
SUMS = ("mean", "std")


def _run(tmp_path, devices):
    out = tmp_path / f"devices{devices}"
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    proc = subprocess.run([sys.executable, "-m", "evojax_rl", "run", "CartPole-v1", "--pop", "64", "--generations",
                           "6", "--set", "policy.hidden=[8]", "--target", "1e9", "--quiet", "--devices",
                           str(devices), "--out", str(out)], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with np.load(out / "champion.npz") as champion:
        genome = champion["genome"]
    return list(csv.DictReader(io.StringIO((out / "log.csv").read_text()))), genome


def test_four_devices_give_the_run_of_one(tmp_path):
    (log1, champion1), (log4, champion4) = _run(tmp_path, 1), _run(tmp_path, 4)
    assert len(log1) == len(log4) == 6
    for a, b in zip(log1, log4):
        assert {k: a[k] for k in EXACT} == {k: b[k] for k in EXACT}
        np.testing.assert_allclose([float(a[k]) for k in SUMS], [float(b[k]) for k in SUMS], rtol=1e-5)
    assert champion1.tobytes() == champion4.tobytes()


@pytest.mark.parametrize("pop, devices, allowed", [("63", "2", "does not divide pop (63)"),
                                                   ("64", "0", "allowed: 1 to 2"), ("64", "9", "allowed: 1 to 2")])
def test_bad_device_counts_are_one_line(pop, devices, allowed, tmp_path, capsys):
    """The suite's process sees 2 devices (tests/conftest.py)."""
    out = tmp_path / "run"
    assert main(["run", "CartPole-v1", "--pop", pop, "--devices", devices, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"evojax-rl: error: --devices: {devices}") and allowed in err
    assert not out.exists()


def test_eval_spreads_one_genomes_episodes_over_the_devices_without_changing_one():
    """`evojax-rl eval`'s returns: 15 episodes split over the suite's 2 devices are those of one device."""
    env = envs.make("CartPole-v1")
    spec = PolicySpec(obs_size=4, hidden=(8,), action_size=2, discrete=True)
    genome = jax.random.normal(jax.random.key(5), (spec.num_params,))
    key = jax.random.key(7)
    one = np.asarray(episode_returns(key, genome[None], env, spec, 15, chunk=64))[0]
    assert len(set(one.tolist())) > 5  # episodes of different lengths: a swapped episode would show
    for mesh in (None, mesh_over(2)):
        spread = np.asarray(jax.jit(lambda k, g: spread_returns(k, g, env, spec, 15, chunk=64, mesh=mesh))(key,
                                                                                                            genome))
        assert spread.tobytes() == one.tobytes()
