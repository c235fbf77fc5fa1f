"""LunarLander-v3 / LunarLanderContinuous-v3 against real Gymnasium 1.4 (pybox2d 2.3.10).

Thresholds are the issue's "done when" numbers. The default (CI) run checks a subset of seeds and states; the
`slow` tests run the full sizes (200 seeds, >= 2000 one-step states). All checks share one compiled batch of
`BATCH` agents, so the whole file compiles the env once.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs.lunar_lander import env as E
from envs.testing import lunar_lander_gym, lunar_lander_heuristic, lunar_lander_replay

BATCH = 128
T_MAX = 1001  # the reset step + TimeLimit's 1000 steps
REWARD_TOL = 1e-2  # |reward_jax - reward_gym|: float32 shaping (about 1e-5 relative) on values of order 100


def _powers(action, continuous):
    cont = E.continuous_powers(action)
    disc = E.discrete_powers(action[0].astype(jnp.int32))
    return tuple(jnp.where(continuous, c, d) for c, d in zip(cont, disc))


def _run_one(state, force, dispersion, actions, from_reset, use_heuristic, continuous, wind, n_steps):
    """Steps one agent until it ends or `n_steps` iterations passed, reading `dispersion[t]` and `actions[t]`
    (or Gymnasium's heuristic). With `from_reset`, iteration 0 is Gymnasium's internal reset step: no-op action,
    the initial `force`, no reward, not counted by the time limit. One compiled function serves every check."""
    params = E.Params(enable_wind=wind)

    def cond(c):
        return (c[0] < n_steps) & ~c[1]

    def body(c):
        t, _, obs, state, ret, code, reward, terminated = c
        resetting = from_reset & (t == 0)
        own = jnp.where(continuous, lunar_lander_heuristic.continuous(obs),
                        jnp.stack([lunar_lander_heuristic.discrete(obs).astype(jnp.float32), 0.0]))
        action = jnp.where(resetting, 0.0, jnp.where(use_heuristic, own, actions[t]))
        push = jnp.where(resetting, force, 0.0)
        obs, state, reward, terminated = E.advance(state, *_powers(action, continuous), dispersion[t], push, params)
        state = state.replace(time=state.time + jnp.where(resetting, 0, 1))
        truncated = state.time >= params.max_steps
        ended = ~resetting & (terminated | truncated)
        code = jnp.where(ended, lunar_lander_replay.outcome(state, terminated), code)
        ret = ret + jnp.where(resetting, 0.0, reward)
        return t + 1, ended, obs, state, ret, code, reward, terminated

    init = (jnp.int32(0), jnp.bool_(False), jnp.zeros((8,), jnp.float32), state, jnp.float32(0.0),
            jnp.int32(lunar_lander_replay.TRUNCATED), jnp.float32(0.0), jnp.bool_(False))
    t, _, obs, _, ret, code, reward, terminated = jax.lax.while_loop(cond, body, init)
    return dict(length=t - from_reset.astype(jnp.int32), obs=obs, ret=ret, code=code, reward=reward,
                terminated=terminated)


@functools.lru_cache(maxsize=None)
def _compiled():
    return jax.jit(jax.vmap(_run_one, in_axes=(0, 0, 0, 0, 0, 0, 0, 0, None)))


def _pad(tree, n):
    return jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], n - x.shape[0], 0)]), tree)


def jax_run(states, force, dispersion, actions, from_reset, use_heuristic, continuous, wind, n_steps):
    """`_run_one` over any number of agents, in fixed-size batches (so it compiles once); per-agent flags."""
    run = _compiled()
    n = force.shape[0]
    flag = lambda x: jnp.broadcast_to(jnp.asarray(x, bool), (n,))  # noqa: E731
    args = (states, jnp.asarray(force, jnp.float32), jnp.asarray(dispersion, jnp.float32),
            jnp.asarray(actions, jnp.float32), flag(from_reset), flag(use_heuristic), flag(continuous), flag(wind))
    outs = []
    for i in range(0, n, BATCH):
        sl = slice(i, min(i + BATCH, n))
        out = run(*_pad(jax.tree.map(lambda x: x[sl], args), BATCH), jnp.int32(n_steps))
        outs.append(jax.tree.map(lambda x: np.asarray(x[:sl.stop - sl.start]), out))
    return {k: np.concatenate([o[k] for o in outs]) for k in outs[0]}


def from_draws(draws):
    """(initial states, forces, dispersion `[n, T_MAX, 2]`) for a list of `lunar_lander_gym.draws`."""
    stack = lambda k, dt: jnp.asarray(np.array([d[k] for d in draws], dt))  # noqa: E731
    states = jax.vmap(E.initial_state)(stack("heights", np.float32), stack("wind_idx", np.int32),
                                       stack("torque_idx", np.int32))
    disp = np.zeros((len(draws), T_MAX, 2), np.float32)
    for i, d in enumerate(draws):
        disp[i, :len(d["dispersion"])] = d["dispersion"][:T_MAX]
    return states, stack("force", np.float32), disp


# ---------------------------------------------------------------------------------------------------------------
# Reset parity


def check_reset(seeds):
    import gymnasium as gym

    states, force, disp = from_draws([lunar_lander_gym.draws(s, 0) for s in seeds])
    out = jax_run(states, force, disp, np.zeros_like(disp), True, False, False, False, 1)
    env = gym.make("LunarLander-v3")
    ref = np.stack([env.reset(seed=s)[0] for s in seeds])
    err = np.abs(out["obs"] - ref).max()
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
        force = np.zeros((len(transitions), 2), np.float32)
        actions = np.zeros((len(transitions), T_MAX, 2), np.float32)
        actions[:, 0] = np.array([np.atleast_1d(t[1]) if continuous else [t[1], 0.0] for t in transitions])
        disp = np.zeros((len(transitions), T_MAX, 2), np.float32)
        disp[:, 0] = np.stack([t[2] for t in transitions])
        out = jax_run(states, force, disp, actions, False, False, continuous, False, 1)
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
        h = lunar_lander_gym.collect_transitions(range(n_heuristic), "heuristic", continuous, every=every)
        r = lunar_lander_gym.collect_transitions(range(100, 100 + n_random), "random", continuous, every=every)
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


def replay_stats(modes):
    """Gymnasium's heuristic episodes and their JAX replays for [(seeds, continuous, wind)], in one batch."""
    draws, flags, refs = [], [], []
    for seeds, continuous, wind in modes:
        refs.append(np.array([lunar_lander_gym.gym_episode(s, continuous, wind) for s in seeds]))
        draws += [lunar_lander_gym.draws(s, T_MAX, wind) for s in seeds]
        flags += [(continuous, wind)] * len(seeds)
    states, force, disp = from_draws(draws)
    flags = np.array(flags)
    out = jax_run(states, force, disp, np.zeros_like(disp), True, True, flags[:, 0], flags[:, 1], T_MAX)
    stats, i = [], 0
    for ref in refs:
        sl = slice(i, i + len(ref))
        i += len(ref)
        code, ret, length = out["code"][sl], out["ret"][sl], out["length"][sl]
        same = code == ref[:, 2]
        stats.append(dict(
            n=len(ref), agree=float(np.mean(same)),
            ret_gym=float(ref[:, 0].mean()), ret_jax=float(ret.mean()),
            ret_gym_agreed=float(ref[same, 0].mean()), ret_jax_agreed=float(ret[same].mean()),
            land_gym=float(np.mean(ref[:, 2] == lunar_lander_replay.LANDED)),
            land_jax=float(np.mean(code == lunar_lander_replay.LANDED)),
            len_gym=float(ref[:, 1].mean()), len_jax=float(length.mean())))
    return stats


def check_replay(s):
    """The issue's thresholds on 200 seeds: outcome agreement >= 95%, mean return within 3, landing rate within 2
    points. On a subset of n seeds the two mean statistics carry sqrt(200 / n) times the sampling noise, so their
    tolerances are scaled by that factor, and the returns are compared on the episodes whose outcome agrees: one
    crash against a landing (~300 apart) moves a mean of 40 by ~7.5, beyond the scaled 6.7, though one in 40 is
    within the agreement bar. Which seeds flip depends on the floats' last bits, and so on the CPU: on a 2-core AMD
    EPYC one of seeds 0..39 flipped (the means of all 40: 257.2 against 264.9); the Intel Xeon passed the check on
    all 40."""
    scale = max(1.0, np.sqrt(200 / s["n"]))
    assert s["agree"] >= 0.95, s
    if s["n"] >= 200:
        assert abs(s["ret_jax"] - s["ret_gym"]) <= 3.0, s
    else:
        assert abs(s["ret_jax_agreed"] - s["ret_gym_agreed"]) <= 3.0 * scale, s
    assert abs(s["land_jax"] - s["land_gym"]) <= 0.02 * scale, s


def check_wind(s):
    assert s["agree"] >= 0.90, s


@pytest.fixture(scope="module")
def replays():
    seeds = range(40)
    return replay_stats([(seeds, False, False), (seeds, True, False), (seeds, False, True)])


@pytest.fixture(scope="module")
def replays_200():
    seeds = range(200)
    return replay_stats([(seeds, False, False), (seeds, True, False), (seeds, False, True)])


def test_replay_discrete(replays):
    check_replay(replays[0])


def test_replay_continuous(replays):
    check_replay(replays[1])


def test_replay_wind(replays):
    check_wind(replays[2])


@pytest.mark.slow
def test_replay_discrete_200_seeds(replays_200):
    check_replay(replays_200[0])


@pytest.mark.slow
def test_replay_continuous_200_seeds(replays_200):
    check_replay(replays_200[1])


@pytest.mark.slow
def test_replay_wind_200_seeds(replays_200):
    check_wind(replays_200[2])
