"""The Gymnasium and gymnax faces of `envs`: Gymnasium's vector API and gymnax's interface, driven as their own code
drives them, and CartPole-v1 through the Gymnasium face stepped side by side with Gymnasium's own."""

import dataclasses

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_reset_seed_determinism, data_equivalence
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import envs
from envs import cartpole


def _rollout(vec, seed, steps):
    """`steps` vector steps with seeded random actions: per-step (obs, reward, terminated, truncated, state time)."""
    vec.action_space.seed(seed)
    vec.reset(seed=seed)
    rows = []
    for _ in range(steps):
        obs, reward, terminated, truncated, infos = vec.step(vec.action_space.sample())
        assert infos == {}
        rows.append((obs, reward, terminated, truncated, np.asarray(vec.state.time)))
    return [np.stack(column) for column in zip(*rows)]


@pytest.mark.slow  # LunarLander's step compiles for ~30 s; CartPole covers the face in the CI suite
def test_lunar_lander_through_gymnasium_vector_api():
    vec = envs.to_gymnasium("LunarLander-v3", 8)
    assert isinstance(vec, gymnasium.vector.VectorEnv) and vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = gymnasium.make("LunarLander-v3")
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    theirs = gymnasium.make_vec("LunarLander-v3", num_envs=8, vectorization_mode="sync")
    assert vec.observation_space == theirs.observation_space and vec.action_space == theirs.action_space
    check_reset_seed_determinism(vec)  # Gymnasium's own check; it only resets, so it applies to vector envs too

    obs, reward, terminated, truncated, time = _rollout(vec, seed=0, steps=300)
    theirs.reset(seed=0)
    their_step = theirs.step(theirs.action_space.sample())
    for ours_, theirs_ in zip((obs[0], reward[0], terminated[0], truncated[0]), their_step):
        assert ours_.dtype == theirs_.dtype and ours_.shape == theirs_.shape
    assert all(o in vec.observation_space for o in obs)

    # Next-step autoreset: the step after an episode ends is the reset, with reward 0 and neither flag.
    ended = terminated[:-1] | truncated[:-1]
    assert ended.sum() >= 10  # random actions crash the lander within ~100 steps
    after = np.nonzero(ended)
    assert np.all(reward[1:][after] == 0.0) and not terminated[1:][after].any() and not truncated[1:][after].any()
    assert np.all(time[1:][after] == 0)  # a new episode's state, which the next step advances
    np.testing.assert_array_equal(time[2:][ended[:-1]], 1)
    reset_obs = obs[1:][after]
    assert np.all(np.abs(reset_obs[:, 1] - 1.41) < 0.02) and np.all(reset_obs[:, 6:] == 0)  # at the start height
    not_after = ~np.concatenate([np.zeros((1, 8), bool), ended])
    assert np.all(reward[not_after] != 0.0)  # every other step has LunarLander's shaped reward

    # The same seed gives the same episodes, from a second env too; another seed does not.
    again = _rollout(envs.to_gymnasium("LunarLander-v3", 8), seed=0, steps=300)
    assert all(data_equivalence(a, b, exact=True) for a, b in zip((obs, reward, terminated, truncated), again))
    other = _rollout(vec, seed=1, steps=5)
    assert not np.array_equal(other[0], obs[:5])


def _cem(vec, iterations, seed):
    """Cross-entropy method on a linear policy, written once for any Gymnasium vector env with a Box observation
    and a Discrete action: each iteration scores one sampled weight matrix per sub-env on one episode (read from
    Gymnasium's RecordEpisodeStatistics) and refits the sampling distribution to the best quarter. Returns each
    iteration's mean episode return, `float [iterations]`."""
    vec = RecordEpisodeStatistics(vec)
    obs_size, n_actions = vec.single_observation_space.shape[0], vec.single_action_space.n
    rng = np.random.default_rng(seed)
    mean, std = np.zeros((obs_size, n_actions)), np.ones((obs_size, n_actions))
    history = []
    obs, _ = vec.reset(seed=seed)
    for _ in range(iterations):
        weights = mean + std * rng.standard_normal((vec.num_envs, obs_size, n_actions))
        returns, finished = np.zeros(vec.num_envs), np.zeros(vec.num_envs, bool)
        obs, _ = vec.reset()
        while not finished.all():
            obs, _, _, _, infos = vec.step(np.argmax(np.einsum("eo,eoa->ea", obs, weights), axis=1))
            if "_episode" in infos:  # some env ended an episode on this step
                first = infos["_episode"] & ~finished
                returns[first] = infos["episode"]["r"][first]
                finished |= first
        elite = weights[np.argsort(returns)[-vec.num_envs // 4:]]
        mean, std = elite.mean(0), elite.std(0) + 0.1
        history.append(returns.mean())
    return np.array(history)


def test_a_gymnasium_training_loop_runs_unchanged_and_learns():
    for vec in (gymnasium.make_vec("CartPole-v1", num_envs=16), envs.to_gymnasium("CartPole-v1", 16)):
        history = _cem(vec, iterations=8, seed=0)
        # Random linear policies average ~20-100; a learning loop gets its population to most of the 500 limit.
        assert history[0] < 150 and history[-3:].mean() > 300, (vec, history)


def test_cartpole_through_gymnasium_face_matches_gymnasium_step_by_step():
    """Our vector env and Gymnasium's get the same actions. Half the envs act at random and run free from
    Gymnasium's initial state (episodes of ~20 steps, over which our float32 physics stays within 1e-4 of
    Gymnasium's float64); the other half balance the pole and get Gymnasium's state every step, since their
    bang-bang control amplifies rounding (0.1 apart after 200 free steps), so the 500-step truncation is compared
    too. After each autoreset, whose random draws differ, the restarted env gets Gymnasium's new initial state."""
    n = 8
    theirs = gymnasium.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync")
    ours = envs.to_gymnasium("CartPole-v1", n)
    their_obs, _ = theirs.reset(seed=0)
    ours.reset(seed=0)

    def inject(rows):  # rows: [n] bool, the envs to set to Gymnasium's current state
        s = np.stack([env.unwrapped.state for env in theirs.envs]).astype(np.float32)
        elapsed = np.array([env.get_wrapper_attr("_elapsed_steps") for env in theirs.envs], np.int32)
        given = cartpole.State(x=s[:, 0], x_dot=s[:, 1], theta=s[:, 2], theta_dot=s[:, 3], time=elapsed)
        ours.state = jax.tree.map(lambda a, b: jnp.where(rows, a, b), given, ours.state)

    inject(np.ones(n, bool))
    rng = np.random.default_rng(0)
    balancing = np.arange(n) % 2 == 0
    restarting = np.zeros(n, bool)
    terminations = truncations = 0
    for _ in range(600):
        actions = np.where(balancing, their_obs[:, 2] + 0.5 * their_obs[:, 3] > 0, rng.integers(0, 2, n))
        our_obs, *our_rest, our_infos = ours.step(actions.astype(np.int64))
        their_obs, *their_rest, their_infos = theirs.step(actions.astype(np.int64))
        for a, b in zip(our_rest, their_rest):  # rewards, terminations, truncations: same values and dtypes
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)
        assert our_infos == their_infos == {}
        np.testing.assert_allclose(our_obs[~restarting], their_obs[~restarting], rtol=0, atol=1e-4)
        assert np.all(np.abs(our_obs[restarting]) <= 0.05)  # our own reset draw, from Gymnasium's reset range
        terminations, truncations = terminations + our_rest[1].sum(), truncations + our_rest[2].sum()
        inject(restarting | balancing)
        restarting = our_rest[1] | our_rest[2]
    assert terminations >= 50 and truncations >= 4  # every balancing env reached the time limit


def test_gymnasium_face_reset_mask_and_action_checks():
    vec = envs.to_gymnasium("CartPole-v1", 8)
    vec.reset(seed=3)
    for _ in range(3):
        stepped, *_ = vec.step(np.ones(8, np.int64))
    mask = np.arange(8) % 2 == 0
    partial, _ = vec.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(partial[~mask], stepped[~mask])
    assert np.all(np.abs(partial[mask]) <= 0.05) and np.all(np.asarray(vec.state.time) == np.where(mask, 0, 3))
    for bad in (np.ones(7, np.int64), np.full(8, 2), np.full(8, 0.5)):  # wrong shape, out of range, not integer
        with pytest.raises(ValueError):
            vec.step(bad)
    with pytest.raises(ValueError):
        vec.reset(options={"low": -0.1})  # Gymnasium's CartPole option, not supported here


def test_a_task_without_gymnasium_bounds_gets_unbounded_observation_spaces():
    env = dataclasses.replace(envs.make("MountainCar-v0"), obs_space_low=None, obs_space_high=None)  # as a user's
    space = envs.to_gymnasium(env, 2).single_observation_space
    gymnax_space = envs.to_gymnax(env).observation_space(env.default_params)
    for low, high in ((space.low, space.high), (gymnax_space.low, gymnax_space.high)):
        assert np.all(low == -np.inf) and np.all(high == np.inf) and low.shape == (2,)


def _random_rollout(env, n: int, steps: int):
    """A gymnax-style loop: `jax.jit` of a `lax.scan` over `steps` of `jax.vmap(env.step)` over `n` envs with
    random actions. Returns per step `[steps, n, ...]`: obs, the state's step count, reward, done, info, action."""
    params = env.default_params
    _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.key(0), n), params)

    @jax.jit
    def run(state, key):
        def body(state, key):
            act_key, step_key = jax.random.split(key)
            action = jax.vmap(env.action_space(params).sample)(jax.random.split(act_key, n))
            obs, state, reward, done, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(step_key, n), state, action, params)
            return state, (obs, state.time, reward, done, info, action)

        return jax.lax.scan(body, state, jax.random.split(key, steps))[1]

    return run(state, jax.random.key(1))


def test_cartpole_through_gymnax_face_under_jit_vmap_scan():
    env = envs.to_gymnax("CartPole-v1")
    params, n, steps = env.default_params, 16, 400
    assert env.num_actions == 2 and env.action_space(params).n == 2 and env.observation_space(params).shape == (4,)
    obs, time, reward, done, info, action = _random_rollout(env, n, steps)
    assert obs.shape == (steps, n, 4) and obs.dtype == jnp.float32
    assert reward.dtype == jnp.float32 and done.dtype == jnp.bool_ and action.dtype == jnp.int32
    assert set(np.unique(action)) == {0, 1}
    done, time = np.asarray(done), np.asarray(time)
    assert done.sum() > 5 * n  # random CartPole episodes last ~22 steps, so every env ran many
    # Auto-reset: a done step returns a fresh episode's state, which the next step advances from 0.
    assert np.all(time[done] == 0) and np.all(time[~done] > 0)
    assert np.all(np.abs(np.asarray(obs)[done]) <= 0.05)
    np.testing.assert_array_equal(np.asarray(info["discount"]), 1.0 - done)
    np.testing.assert_array_equal(np.asarray(info["terminated"]) | np.asarray(info["truncated"]), done)
    # Episode lengths of a random policy: Gymnasium's CartPole averages about 22 steps.
    assert 17 < steps * n / done.sum() < 27


def test_lunar_lander_through_gymnax_face_traces_under_jit_vmap_scan():
    """Shapes and dtypes only (`jax.eval_shape` traces without compiling LunarLander a second time)."""
    env = envs.to_gymnax("LunarLander-v3")
    params, n = env.default_params, 4
    assert env.num_actions == 4 and env.observation_space(params).shape == (8,)
    np.testing.assert_array_equal(env.observation_space(params).low,
                                  gymnasium.make("LunarLander-v3").observation_space.low)

    def run(key):
        _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, n), params)

        def body(state, key):
            action = jax.vmap(env.action_space(params).sample)(jax.random.split(key, n))
            obs, state, reward, done, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(key, n), state, action, params)
            return state, (obs, reward, done, info["discount"])

        return jax.lax.scan(body, state, jax.random.split(key, 3))[1]

    obs, reward, done, discount = jax.eval_shape(jax.jit(run), jax.random.key(0))
    assert (obs.shape, obs.dtype) == ((3, n, 8), jnp.float32)
    assert [(x.shape, x.dtype) for x in (reward, done, discount)] == [((3, n), jnp.float32), ((3, n), jnp.bool_),
                                                                      ((3, n), jnp.float32)]
    continuous = envs.to_gymnax("LunarLanderContinuous-v3").action_space(params)
    assert continuous.shape == (2,) and (continuous.low, continuous.high) == (-1.0, 1.0)
    sample = continuous.sample(jax.random.key(0))
    assert sample.dtype == jnp.float32 and bool(continuous.contains(sample))


@pytest.mark.slow  # compiles LunarLander's step (~30 s)
def test_lunar_lander_through_gymnax_face_runs_under_jit_vmap_scan():
    """A gymnax-style loop actually run on LunarLander-v3: random actions, episodes end and restart."""
    env = envs.to_gymnax("LunarLander-v3")
    n, steps = 8, 400
    obs, _, reward, done, info, _ = (jax.tree.map(np.asarray, x) for x in _random_rollout(env, n, steps))
    discount = info["discount"]
    assert obs.shape == (steps, n, 8) and np.isfinite(obs).all()
    # Random landers crash within a few hundred steps (Gymnasium's average is about 90): every env restarts.
    assert done.sum() > n and done.any(axis=0).all()
    np.testing.assert_array_equal(discount, 1.0 - done)
    episodes_return = reward.sum() / done.sum()
    assert -400 < episodes_return < 0  # a random policy's return in Gymnasium is about -180
