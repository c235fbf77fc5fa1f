"""Brax, both ways: a Brax task through our env interface, and our tasks under Brax's own training wrappers."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from evojax_rl.cli import main

pytest.importorskip("brax", reason="the brax extra is not installed")
from brax.envs.wrappers import training  # noqa: E402

from envs import brax_bridge  # noqa: E402


def test_a_brax_task_steps_as_brax_steps_it():
    env = envs.make("brax:inverted_pendulum")
    assert env.obs_size == 4 and env.action_space.dim == 1 and env.time_limit == 1000
    raw = brax_bridge._brax_envs().get_environment("inverted_pendulum", backend="spring")
    key = jax.random.key(0)
    actions = jax.random.uniform(jax.random.key(1), (40, 1), minval=-1.0, maxval=1.0)

    def ours(key):
        obs, state = env.reset(key, env.default_params)

        def body(state, action):
            obs, state, reward, terminated, truncated = env.step(key, state, action, env.default_params)
            return state, (obs, reward, terminated, truncated)
        return jax.lax.scan(body, state, actions)[1]

    def theirs(key):
        def body(state, action):
            state = raw.step(state, action)
            return state, (state.obs, state.reward, state.done)
        return jax.lax.scan(body, raw.reset(key), actions)[1]

    (obs, reward, terminated, truncated), (obs_b, reward_b, done_b) = jax.jit(lambda k: (ours(k), theirs(k)))(key)
    np.testing.assert_array_equal(obs, obs_b)
    np.testing.assert_array_equal(reward, reward_b)
    np.testing.assert_array_equal(terminated, done_b > 0)
    assert reward.dtype == jnp.float32 and not truncated.any()
    assert terminated.any()  # random pushes topple the pendulum within 40 steps


@pytest.mark.parametrize("env_id", ["CartPole-v1", "MountainCar-v0"])
def test_our_tasks_run_under_braxs_training_wrappers(env_id):
    """Brax's `training.wrap` (vmap, episode length, auto-reset) in one jitted scan, as Brax's PPO drives it."""
    ours = envs.make(env_id)
    env = training.wrap(envs.to_brax(env_id), episode_length=ours.time_limit)
    assert env.observation_size == ours.obs_size and env.action_size == ours.action_space.n
    batch = 8
    step = jax.jit(env.step)
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), batch))  # raw uint32 keys, as Brax uses
    assert state.reward.dtype == jnp.float32 and state.done.dtype == jnp.float32

    @jax.jit
    def rollout(state, key):
        def body(carry, key):
            state = env.step(carry, jax.random.normal(key, (batch, env.action_size)))
            return state, (state.done, state.obs, state.info["first_obs"])
        return jax.lax.scan(body, state, jax.random.split(key, 600))

    final, (done, obs, first) = rollout(state, jax.random.key(1))
    assert done.shape == (600, batch) and obs.shape == (600, batch, ours.obs_size)
    # Episodes end (termination, or the time limit for MountainCar's random agents) and the auto-reset restarts
    # each lane from its first observation.
    assert done.sum() >= batch
    assert np.array_equal(np.asarray(obs)[np.asarray(done) > 0], np.asarray(first)[np.asarray(done) > 0])
    step(final, jnp.zeros((batch, env.action_size)))
    step(final, jnp.ones((batch, env.action_size)))
    assert step._cache_size() == 1  # reward and done keep their dtypes: one compilation


def test_bad_brax_ids_are_one_line(capsys):
    for env_id, allowed in (("brax:rocket", "allowed: brax:ant"), ("brax:hopper@warp", "allowed: spring")):
        assert main(["run", env_id, "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("evojax-rl: error: env_id:") and allowed in err


def test_a_brax_champion_is_not_sent_to_gymnasium(tmp_path, capsys):
    from evojax_rl import run_dir
    from evojax_rl.policy import PolicySpec

    spec = PolicySpec(obs_size=4, hidden=(), action_size=1, discrete=False)
    run_dir.write_champion(tmp_path, "brax:inverted_pendulum", spec, np.zeros(spec.num_params, np.float32))
    assert main(["eval", str(tmp_path), "--gym"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("evojax-rl: error: --gym: 'brax:inverted_pendulum' has no Gymnasium env") and \
        len(err.splitlines()) == 1


def test_a_brax_task_without_brax_installed_names_the_extra(tmp_path):
    """Brax hidden from the interpreter, as it is without the extra."""
    code = ("import sys; sys.modules['brax'] = None\n"
            "from evojax_rl.cli import main\n"
            "sys.exit(main(['run', 'brax:hopper', '--quiet', '--out', sys.argv[1]]))")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=1"})
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        'evojax-rl: error: env_id: Brax tasks need Brax; install it with pip install "evojax-rl[brax]"']
    assert not (tmp_path / "run").exists()
