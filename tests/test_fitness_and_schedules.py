"""Decay schedules, fitness sharing and the frontier bonus."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from evojax_rl.fitness import frontier, sharing
from evojax_rl.schedules import KINDS, make_schedule

END = {  # documented values at the end of the run (progress 1) for init 0.5, rate 0.3
    "constant": 0.5,
    "linear": 0.0,
    "exponential": 0.5 * 0.3,
    "gaussian": 0.5 * math.exp(-1 / (2 * 0.3**2)),
}


@pytest.mark.parametrize("kind", KINDS)
def test_schedule_starts_at_init_and_ends_at_its_documented_value(kind):
    schedule = make_schedule(kind, 0.5, 0.3, total=40)
    assert float(schedule(0)) == pytest.approx(0.5)
    assert float(schedule(40)) == pytest.approx(END[kind], abs=1e-6)
    values = np.array([float(schedule(g)) for g in range(41)])
    assert np.all(np.diff(values) <= 1e-7)  # never increases


FORMULA = {  # the module table's value at progress p
    "constant": lambda init, rate, p: init,
    "linear": lambda init, rate, p: init * (1 - p),
    "exponential": lambda init, rate, p: init * rate**p,
    "gaussian": lambda init, rate, p: init * math.exp(-p**2 / (2 * rate**2)),
}


@pytest.mark.parametrize("kind", KINDS)
def test_schedules_take_traced_parameters_for_sweeps(kind):
    """vmapped over (init, rate), each element is the schedule of that element's concrete Python floats, and the
    module table's value."""
    inits, rates, counts = [0.2, 0.5, 0.8], [0.1, 0.3, 0.5], [0, 3, 5, 10, 14]
    for count in counts:
        traced = np.asarray(jax.vmap(lambda i, r: make_schedule(kind, i, r, 10)(count))(jnp.array(inits),
                                                                                      jnp.array(rates)))
        assert traced.shape == (3,)
        concrete = [float(make_schedule(kind, i, r, 10)(count)) for i, r in zip(inits, rates)]
        table = [FORMULA[kind](i, r, min(count / 10, 1.0)) for i, r in zip(inits, rates)]
        np.testing.assert_allclose(traced, concrete, rtol=1e-6, atol=1e-7, err_msg=f"count {count}")
        np.testing.assert_allclose(traced, table, rtol=1e-5, atol=1e-7, err_msg=f"count {count}")


def test_sharing_lowers_duplicates_and_leaves_isolated_agents_unchanged(key):
    isolated = jax.random.uniform(key, (6, 40), minval=-1, maxval=1) * 5.0  # far apart
    twin = isolated[0]
    population = jnp.concatenate([isolated, twin[None], twin[None]])  # agent 0 has two copies
    fitness = jnp.array([10.0, 3.0, 5.0, 7.0, 1.0, 4.0, 10.0, 10.0])
    shared = np.asarray(sharing.share(key, fitness, population, radius=0.5, alpha=1.0))
    np.testing.assert_allclose(shared[1:6], np.asarray(fitness[1:6]), rtol=1e-6)
    floor = 1.0
    np.testing.assert_allclose(shared[[0, 6, 7]], (10.0 - floor) / 3 + floor, rtol=1e-5)


def test_sharing_by_chunks_equals_one_block_and_sampling_estimates_it(key):
    population = jax.random.normal(key, (300, 20)) * 0.1
    exact = sharing.niche_counts(key, population, 0.2, 1.0)
    chunked = sharing.niche_counts(key, population, 0.2, 1.0, chunk=64)
    np.testing.assert_allclose(chunked, exact, rtol=1e-5)
    sampled = sharing.niche_counts(key, population, 0.2, 1.0, reference=150)
    assert np.all(np.asarray(sampled) >= 1.0)
    np.testing.assert_allclose(np.mean(sampled), np.mean(exact), rtol=0.1)


def test_frontier_bonus_zero_inside_positive_beyond():
    low, high, scale = jnp.array([-1.0, -0.5]), jnp.array([1.0, 0.5]), jnp.array([2.0, 1.0])
    obs_min = jnp.array([[-0.5, -0.2], [-1.5, -0.5], [-1.0, -0.5]])
    obs_max = jnp.array([[0.5, 0.2], [1.0, 0.7], [1.0, 0.5]])
    bonus = np.asarray(frontier.bonus(obs_min, obs_max, low, high, scale))
    np.testing.assert_allclose(bonus, [0.0, 0.5 / 2 + 0.2 / 1, 0.0], rtol=1e-6)


def test_frontier_empty_gives_no_bonus_and_only_widens():
    low, high = jnp.full(2, jnp.inf), jnp.full(2, -jnp.inf)
    lows, highs = [], []
    for g in range(5):
        obs = jax.random.normal(jax.random.key(g), (16, 2)) * (1 + g % 2)
        if g == 0:
            assert float(jnp.max(frontier.bonus(obs, obs, low, high, jnp.ones(2)))) == 0.0
        low, high = frontier.advance(obs, obs, low, high)
        lows.append(np.asarray(low))
        highs.append(np.asarray(high))
    assert np.all(np.diff(lows, axis=0) <= 0) and np.all(np.diff(highs, axis=0) >= 0)
