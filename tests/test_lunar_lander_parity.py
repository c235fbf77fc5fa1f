"""LunarLander-v3 / LunarLanderContinuous-v3 against real Gymnasium 1.4 (pybox2d 2.3.10).

Thresholds are the issue's "done when" numbers. The default (CI) run checks a subset of seeds and states; the
`slow` tests run the full sizes (200 seeds, >= 2000 one-step states). All checks share one compiled batch of
`BATCH` agents, so the whole file compiles the env twice (reset, step loop).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.lunar_lander import env as E
from envs.lunar_lander import gym_bridge, heuristic, replay

BATCH = 128
T_MAX = 1000
REWARD_TOL = 1e-2  # |reward_jax - reward_gym|: float32 shaping (about 1e-5 relative) on values of order 100


def _powers(action, continuous):
    cont = E.continuous_powers(action)
    disc = E.discrete_powers(action[0].astype(jnp.int32))
    return tuple(jnp.where(continuous, c, d) for c, d in zip(cont, disc))


def _run_one(state, obs, dispersion, actions, use_heuristic, continuous, wind, n_steps):
    """Steps one agent until it ends or `n_steps` passed; actions from Gymnasium's heuristic or `actions[t]`."""
    params = E.Params(enable_wind=wind)
    zero2 = jnp.zeros((2,), jnp.float32)

    def cond(c):
        return (c[0] < n_steps) & ~c[1]

    def body(c):
        t, _, obs, state, ret, code, reward, terminated = c
        own = jnp.where(continuous, heuristic.continuous(obs),
                        jnp.stack([heuristic.discrete(obs).astype(jnp.float32), 0.0]))
        action = jnp.where(use_heuristic, own, actions[t])
        obs, state, reward, terminated = E.advance(state, *_powers(action, continuous), dispersion[t], zero2, params)
        state = state.replace(time=state.time + 1)
        truncated = state.time >= params.max_steps
        code = jnp.where(terminated | truncated, replay.outcome(state, terminated), code)
        return t + 1, terminated | truncated, obs, state, ret + reward, code, reward, terminated

    init = (jnp.int32(0), jnp.bool_(False), obs, state, jnp.float32(0.0), jnp.int32(replay.TRUNCATED),
            jnp.float32(0.0), jnp.bool_(False))
    t, _, obs, _, ret, code, reward, terminated = jax.lax.while_loop(cond, body, init)
    return dict(length=t, obs=obs, ret=ret, code=code, reward=reward, terminated=terminated)


@functools.lru_cache(maxsize=None)
def _compiled():
    reset = jax.jit(jax.vmap(E.reset_from_draws, in_axes=(0, 0, 0, 0, None)))
    run = jax.jit(jax.vmap(_run_one, in_axes=(0, 0, 0, 0, 0, 0, 0, None)))
    return reset, run


def _pad(tree, n):
    return jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], n - x.shape[0], 0)]), tree)


def _batches(n):
    return [slice(i, min(i + BATCH, n)) for i in range(0, n, BATCH)]


def jax_reset(draws, params=E.Params()):
    reset, _ = _compiled()
    stack = lambda k, dt: jnp.asarray(np.array([d[k] for d in draws], dt))  # noqa: E731
    args = (stack("heights", np.float32), stack("force", np.float32), stack("wind_idx", np.int32),
            stack("torque_idx", np.int32))
    obs, states = [], []
    for sl in _batches(len(draws)):
        o, s = reset(*_pad(tuple(a[sl] for a in args), BATCH), params)
        n = sl.stop - sl.start
        obs.append(o[:n])
        states.append(jax.tree.map(lambda x: x[:n], s))
    return jnp.concatenate(obs), jax.tree.map(lambda *x: jnp.concatenate(x), *states)


def jax_run(states, obs, dispersion, actions, use_heuristic, continuous, wind, n_steps):
    """Runs `_run_one` over any number of agents in fixed-size batches (one compilation)."""
    _, run = _compiled()
    n = obs.shape[0]
    full = lambda x, dt: jnp.broadcast_to(jnp.asarray(x, dt), (n,))  # noqa: E731
    args = (states, obs, jnp.asarray(dispersion, jnp.float32), jnp.asarray(actions, jnp.float32),
            full(use_heuristic, bool), full(continuous, bool), full(wind, bool))
    outs = []
    for sl in _batches(n):
        part = _pad(jax.tree.map(lambda x: x[sl], args), BATCH)
        out = run(*part, jnp.int32(n_steps))
        outs.append(jax.tree.map(lambda x: np.asarray(x[:sl.stop - sl.start]), out))
    return {k: np.concatenate([o[k] for o in outs]) for k in outs[0]}


# ---------------------------------------------------------------------------------------------------------------
# Reset parity


def check_reset(seeds):
    import gymnasium as gym

    draws = [gym_bridge.draws(s, 0) for s in seeds]
    obs, _ = jax_reset(draws)
    env = gym.make("LunarLander-v3")
    ref = np.stack([env.reset(seed=s)[0] for s in seeds])
    err = np.abs(np.asarray(obs) - ref).max()
    assert err <= 1e-4, f"reset obs max error {err}"
    return err


def test_reset_parity():
    check_reset(range(40))


@pytest.mark.slow
def test_reset_parity_200_seeds():
    check_reset(range(200))


# ---------------------------------------------------------------------------------------------------------------
# One-step parity from injected Gymnasium states


def check_one_step(transitions_by_mode):
    errors, flags, terms, rewards = [], [], [], []
    for continuous, transitions in transitions_by_mode:
        states = jax.tree.map(lambda *x: jnp.stack(x), *[t[0] for t in transitions])
        obs0 = jnp.zeros((len(transitions), 8), jnp.float32)
        actions = np.zeros((len(transitions), T_MAX, 2), np.float32)
        actions[:, 0] = np.array([np.atleast_1d(t[1]) if continuous else [t[1], 0.0] for t in transitions])
        disp = np.zeros((len(transitions), T_MAX, 2), np.float32)
        disp[:, 0] = np.stack([t[2] for t in transitions])
        out = jax_run(states, obs0, disp, actions, False, continuous, False, 1)
        ref_obs = np.stack([t[3] for t in transitions])
        errors.append(np.abs(out["obs"] - ref_obs).max(1))
        flags.append((out["obs"][:, 6:8] == ref_obs[:, 6:8]).all(1))
        terms.append(out["terminated"] == np.array([t[5] for t in transitions]))
        rewards.append(np.abs(out["reward"] - np.array([t[4] for t in transitions])) <= REWARD_TOL)
    err, flags, terms, rewards = (np.concatenate(x) for x in (errors, flags, terms, rewards))
    stats = dict(n=len(err), median=float(np.median(err)), p99=float(np.percentile(err, 99)),
                 flags=float(flags.mean()), terminated=float(terms.mean()), reward=float(rewards.mean()))
    assert stats["median"] <= 1e-5 and stats["p99"] <= 1e-3, stats
    assert min(stats["flags"], stats["terminated"], stats["reward"]) >= 0.99, stats
    return stats


def _transitions(n_heuristic, n_random, every):
    modes = []
    for continuous in (False, True):
        h = gym_bridge.collect_transitions(range(n_heuristic), "heuristic", continuous, every=every)
        r = gym_bridge.collect_transitions(range(100, 100 + n_random), "random", continuous, every=every)
        modes.append((continuous, h + r))
    return modes


def test_one_step_parity():
    stats = check_one_step(_transitions(n_heuristic=3, n_random=3, every=4))
    assert stats["n"] >= 300


@pytest.mark.slow
def test_one_step_parity_2000_states():
    stats = check_one_step(_transitions(n_heuristic=10, n_random=15, every=1))
    assert stats["n"] >= 2000


# ---------------------------------------------------------------------------------------------------------------
# Episode replay of Gymnasium's heuristic with Gymnasium's random stream


def replay_stats(seeds, continuous, wind):
    ref = np.array([gym_bridge.gym_episode(s, continuous, wind) for s in seeds])
    draws = [gym_bridge.draws(s, T_MAX, wind) for s in seeds]
    obs, states = jax_reset(draws, E.Params(enable_wind=wind))
    disp = np.stack([d["dispersion"][1:] for d in draws])
    out = jax_run(states, obs, disp, np.zeros((len(seeds), T_MAX, 2)), True, continuous, wind, T_MAX)
    return dict(
        agree=float(np.mean(out["code"] == ref[:, 2])),
        ret_gym=float(ref[:, 0].mean()), ret_jax=float(out["ret"].mean()),
        land_gym=float(np.mean(ref[:, 2] == replay.LANDED)), land_jax=float(np.mean(out["code"] == replay.LANDED)),
        len_gym=float(ref[:, 1].mean()), len_jax=float(out["length"].mean()))


def check_replay(seeds, continuous):
    s = replay_stats(seeds, continuous, False)
    assert s["agree"] >= 0.95, s
    assert abs(s["ret_jax"] - s["ret_gym"]) <= 3.0, s
    assert abs(s["land_jax"] - s["land_gym"]) <= 0.02, s
    return s


def check_wind(seeds):
    s = replay_stats(seeds, False, True)
    assert s["agree"] >= 0.90, s
    return s


def test_replay_discrete():
    check_replay(range(40), continuous=False)


def test_replay_continuous():
    check_replay(range(40), continuous=True)


def test_replay_wind():
    check_wind(range(40))


@pytest.mark.slow
def test_replay_discrete_200_seeds():
    check_replay(range(200), continuous=False)


@pytest.mark.slow
def test_replay_continuous_200_seeds():
    check_replay(range(200), continuous=True)


@pytest.mark.slow
def test_replay_wind_200_seeds():
    check_wind(range(200))
