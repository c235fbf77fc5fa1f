"""CartPole-v1 and MountainCar-v0 stepped side by side with Gymnasium by injecting Gymnasium's state."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import envs
from envs import cartpole, mountain_car

STEPS = 10_000


def _random_action(rng, env, state):
    return int(rng.integers(env.action_space.n))


def _pump_or_random(rng, env, state):
    """MountainCar: mostly push along the velocity (which reaches the flag), sometimes a random action."""
    return 2 * int(state[1] >= 0) if rng.random() < 0.8 else _random_action(rng, env, state)


def _gym_transitions(env_id, steps, seed, policy=_random_action):
    """Transitions of Gymnasium's env: (state, elapsed, action, obs, reward, terminated, truncated)."""
    env = gymnasium.make(env_id)
    rng = np.random.default_rng(seed)
    rows, episode = [], 0
    env.reset(seed=seed)
    while len(rows) < steps:
        state = np.array(env.unwrapped.state, dtype=np.float64)
        elapsed = env._elapsed_steps
        action = policy(rng, env, state)
        obs, reward, terminated, truncated, _ = env.step(action)
        rows.append((state, elapsed, action, obs, reward, terminated, truncated))
        if terminated or truncated:
            episode += 1
            env.reset(seed=seed + episode)
    return rows, episode


def _compare(env_id, to_state, policy=_random_action):
    rows, episodes = _gym_transitions(env_id, STEPS, seed=1, policy=policy)
    assert episodes >= 20
    env = envs.make(env_id)
    batch = to_state(np.stack([r[0] for r in rows]).astype(np.float32), np.array([r[1] for r in rows], np.int32))
    actions = jnp.array([r[2] for r in rows])
    step = jax.jit(jax.vmap(env.step, in_axes=(None, 0, 0, None)))
    obs, _, reward, terminated, truncated = step(jax.random.key(0), batch, actions, env.default_params)
    gym_obs = np.stack([r[3] for r in rows])
    assert np.max(np.abs(np.asarray(obs) - gym_obs)) <= 1e-5
    np.testing.assert_array_equal(np.asarray(reward), [r[4] for r in rows])
    np.testing.assert_array_equal(np.asarray(terminated), [r[5] for r in rows])
    np.testing.assert_array_equal(np.asarray(truncated), [r[6] for r in rows])
    return np.asarray(terminated).sum(), np.asarray(truncated).sum()


def test_cartpole_steps_match_gymnasium():
    def to_state(s, elapsed):  # s: [n, 4] float32 states, elapsed: [n] int32
        return cartpole.State(x=s[:, 0], x_dot=s[:, 1], theta=s[:, 2], theta_dot=s[:, 3], time=elapsed)

    terminations, _ = _compare("CartPole-v1", to_state)
    assert terminations >= 20  # the terminating steps (reward 1, terminated) were compared too


def test_mountain_car_steps_match_gymnasium():
    def to_state(s, elapsed):
        return mountain_car.State(position=s[:, 0], velocity=s[:, 1], time=elapsed)

    _, truncations = _compare("MountainCar-v0", to_state)
    assert truncations >= 20  # the 200-step time limit was compared too
    terminations, _ = _compare("MountainCar-v0", to_state, policy=_pump_or_random)
    assert terminations >= 20  # reaching the flag was compared too


def test_mountain_car_left_wall_and_speed_clip():
    params = mountain_car.Params()
    at_wall = mountain_car.State(position=jnp.float32(-1.19), velocity=jnp.float32(-0.05), time=jnp.int32(0))
    obs, state, *_ = mountain_car.step(None, at_wall, jnp.int32(0), params)
    assert float(state.position) == pytest.approx(-1.2) and float(state.velocity) == 0.0
    fast = mountain_car.State(position=jnp.float32(0.55), velocity=jnp.float32(0.0699), time=jnp.int32(0))
    _, state, *_ = mountain_car.step(None, fast, jnp.int32(2), params)
    assert float(state.velocity) == pytest.approx(0.07)


@pytest.mark.parametrize("env_id", ["CartPole-v1", "MountainCar-v0"])
def test_reset_distribution_matches_gymnasium(env_id):
    env = envs.make(env_id)
    n = 2000
    obs, _ = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.key(3), n), env.default_params)
    obs = np.asarray(obs)
    gym_env = gymnasium.make(env_id)
    gym_obs = np.stack([gym_env.reset(seed=i)[0] for i in range(n)])
    space = gym_env.observation_space
    assert np.all(obs >= space.low) and np.all(obs <= space.high)
    low, high = gym_obs.min(0), gym_obs.max(0)
    for d in range(obs.shape[1]):
        if high[d] == low[d]:  # a constant entry (MountainCar's initial velocity)
            np.testing.assert_array_equal(obs[:, d], gym_obs[:, d])
        else:
            assert stats.ks_2samp(obs[:, d], gym_obs[:, d]).pvalue > 1e-3
            width = high[d] - low[d]
            assert obs[:, d].min() >= low[d] - 0.01 * width and obs[:, d].max() <= high[d] + 0.01 * width
