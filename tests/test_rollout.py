"""Lockstep evaluation: masking, chunking, compaction, skipping done lanes, refilling lanes and sharding change no
result."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from evojax_rl.lanes import HOLD_AT_MOST, held
from evojax_rl.policy import PolicySpec, random_genomes
from evojax_rl.rollout import episode_returns, evaluate
from evojax_rl.sharding import default_mesh

FIELDS = ("returns", "lengths", "obs_min", "obs_max", "real_steps")


def _population(env_id, n):
    env = envs.make(env_id)
    spec = PolicySpec(env.obs_size, (8,), env.action_space.n, True, obs_low=env.obs_low, obs_high=env.obs_high)
    return env, spec, random_genomes(jax.random.key(0), n, spec.num_params, 1.0)


def _same(a, b):
    for field in FIELDS:
        np.testing.assert_array_equal(np.asarray(getattr(a, field)), np.asarray(getattr(b, field)), err_msg=field)


def _pumping_cars(spec, n):
    """`n` genomes of the energy-pumping MountainCar policy: push in the direction of the velocity (hidden unit 0
    = tanh(10 v), logits (-h, 0, h)). They reach the goal in 86-179 steps, depending on the start."""
    w1 = np.zeros((spec.obs_size, 8), np.float32)
    w1[1, 0] = 10.0
    w2 = np.zeros((8, 3), np.float32)
    w2[0] = (-1.0, 0.0, 1.0)
    genome = np.concatenate([w1.ravel(), np.zeros(8), w2.ravel(), np.zeros(3)]).astype(np.float32)
    assert genome.size == spec.num_params
    return np.tile(genome, (n, 1))


@pytest.mark.parametrize("env_id", ["CartPole-v1", "MountainCar-v0"])
def test_compaction_chunks_and_sharding_change_no_result(env_id):
    env, spec, genomes = _population(env_id, 256)
    if env_id == "MountainCar-v0":  # random cars all time out: 240 pumping cars end first, 16 random ones run on
        genomes = np.concatenate([_pumping_cars(spec, 240), np.asarray(genomes[:16])])

    def run(**kw):
        return jax.jit(lambda k, g: evaluate(k, g, env, spec, episodes=3, **kw))(jax.random.key(1), genomes)

    plain = run(compaction=())
    _same(plain, run())
    _same(plain, run(chunk=64, compaction=(4, 4)))
    _same(plain, run(compaction=(), skip_done=True))
    mesh = default_mesh(256)
    assert mesh is not None and mesh.size == 2
    _same(plain, run(mesh=mesh))
    # Most agents' episodes end before the longest (the default compaction shrinks at 1/8 still running), so
    # compaction, with the same results, computes strictly fewer steps.
    lengths = np.asarray(plain.lengths)
    assert np.mean(lengths < lengths.max()) > 7 / 8
    compacted, masked = int(run().computed_steps.sum()), int(plain.computed_steps.sum())
    assert compacted < masked
    # Skipping finished lanes counts the lanes it steps: the running ones in buffers of half the lanes (768 or
    # 192 lanes per chunk here), padding included: more than the real steps, fewer than every lane's.
    for chunk, buffer in ((256, 384), (64, 96)):
        skipped = run(chunk=chunk, compaction=(), skip_done=True)
        computed = int(skipped.computed_steps.sum())
        every_lane = int(run(chunk=chunk, compaction=()).computed_steps.sum())
        assert int(skipped.real_steps.sum()) < computed < every_lane and computed % buffer == 0


def test_episode_returns_split_over_devices_are_those_of_one_device():
    env, spec, genomes = _population("CartPole-v1", 9)  # odd: the second device gets a padding genome
    mesh = default_mesh(10)
    assert mesh is not None and mesh.size == 2

    def run(mesh):
        returns = jax.jit(lambda k, g: episode_returns(k, g, env, spec, 5, chunk=10, skip_done=True, refill=True,
                                                       mesh=mesh))
        return np.asarray(returns(jax.random.key(4), genomes))

    one_device = run(None)
    assert one_device.shape == (9, 5) and len(np.unique(one_device)) > 1
    np.testing.assert_array_equal(run(mesh), one_device)


@pytest.mark.parametrize("env_id", ["CartPole-v1", "MountainCar-v0"])
def test_refilling_lanes_changes_no_result(env_id):
    env, spec, genomes = _population(env_id, 200)  # not a multiple of the chunk: the queue ends mid-chunk

    def run(**kw):
        evaluated = jax.jit(lambda k, g: evaluate(k, g, env, spec, episodes=3, horizon=150, **kw))
        return evaluated(jax.random.key(2), genomes)

    for common in (True, False):
        masked = run(chunk=64, compaction=(), common=common)
        refilled = run(chunk=64, refill=True, common=common)
        _same(masked, refilled)
        np.testing.assert_array_equal(masked.episode_returns, refilled.episode_returns)
    skipped = run(chunk=64, refill=True, common=False, skip_done=True)
    _same(masked, skipped)
    # The queue's last lanes in a buffer of their own: the same results, fewer lanes computed at its end (random
    # cars all run the 150 steps, so their queue's last round has more than 8 lanes and no narrow buffer).
    tail = run(chunk=64, refill=True, common=False, skip_done=True, tail_lanes=8)
    _same(masked, tail)
    fewer = int(skipped.computed_steps.sum()) - int(tail.computed_steps.sum())
    assert fewer > 0 if env_id == "CartPole-v1" else fewer == 0
    mesh = default_mesh(200)
    _same(run(chunk=64, compaction=(), mesh=mesh), run(chunk=64, refill=True, mesh=mesh))
    # Every computed step but those of the last, draining lanes is a real one.
    real, computed = int(refilled.real_steps.sum()), int(refilled.computed_steps.sum())
    assert computed < int(masked.computed_steps.sum()) if env_id == "CartPole-v1" else computed >= real
    assert computed - real < 64 * 3 * 150


@pytest.mark.parametrize("skip_done, tail_lanes", [(False, 8), (True, -1)])
def test_a_narrow_buffer_needs_the_skip(skip_done, tail_lanes):
    """`tail_lanes` is a buffer of the skip of finished lanes: without the skip, or below 0, it is an error, not a
    setting that does nothing."""
    env, spec, genomes = _population("CartPole-v1", 8)
    with pytest.raises(ValueError, match="tail_lanes"):
        evaluate(jax.random.key(0), genomes, env, spec, skip_done=skip_done, tail_lanes=tail_lanes)


def test_a_lane_order_changes_no_result():
    """An env's `lane_order` decides which running lanes share a buffer of the skip of finished lanes; every
    episode's result stays the same. Here a key that reshuffles CartPole's lanes every step (the pole's angle)."""
    env, spec, genomes = _population("CartPole-v1", 200)
    ranked = []

    def by_angle(state):
        ranked.append(1)  # traced: the skip uses it
        return state.theta

    ordered = dataclasses.replace(env, lane_order=by_angle)

    def run(e, **kw):
        return jax.jit(lambda k, g: evaluate(k, g, e, spec, episodes=3, chunk=64, compaction=(), skip_done=True,
                                             **kw))(jax.random.key(5), genomes)

    for kw in ({}, {"refill": True}):
        _same(run(env, **kw), run(ordered, **kw))
    assert ranked


def test_costly_lanes_that_wait_change_no_result():
    """The episode queue holds an env's `costly` lanes back (`lanes.held`) until enough of them can step together;
    a waiting lane keeps its state and episode time, so every episode's result stays the same. Here CartPole's
    lanes with the pole past 0.1 rad, with and without the skip (without it no lane waits). A horizon of 20 steps
    truncates many episodes, so a waiting lane's clock must stand still too."""
    env, spec, genomes = _population("CartPole-v1", 200)
    tilted = dataclasses.replace(env, costly=lambda state: abs(state.theta) > 0.1)

    def run(e, skip_done):
        return jax.jit(lambda k, g: evaluate(k, g, e, spec, episodes=3, chunk=64, horizon=20, compaction=(),
                                             skip_done=skip_done, refill=True))(jax.random.key(5), genomes)

    for skip_done in (True, False):
        plain, waiting = run(env, skip_done), run(tilted, skip_done)
        _same(plain, waiting)
        # The schedule did change where lanes could wait: their buffers were computed at other steps.
        changed = int(plain.computed_steps.sum()) != int(waiting.computed_steps.sum())
        assert changed == skip_done


@pytest.mark.parametrize("costly, running, waited, want", [
    ([1, 1, 0, 0, 0, 0, 0, 0], 8, [0, HOLD_AT_MOST - 1, 0, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0, 0, 0]),  # both wait
    ([1, 1, 0, 0, 0, 0, 0, 0], 8, [0, HOLD_AT_MOST, 0, 0, 0, 0, 0, 0], [0] * 8),  # one has waited long enough
    ([1, 1, 1, 0, 0, 0, 0, 0], 8, [0] * 8, [1, 1, 1, 0, 0, 0, 0, 0]),  # 3 of 8 running lanes wait
    ([1, 1, 1, 1, 0, 0, 0, 0], 8, [0] * 8, [0] * 8),  # half the running lanes are costly
    ([1, 1, 1, 0, 0, 0, 0, 0], 5, [0] * 8, [0] * 8),  # ... of five (a draining queue)
])
def test_held_lanes_wait_for_company_but_not_for_long(costly, running, waited, want):
    out = held(jnp.array(costly, bool), jnp.arange(8) < running, jnp.array(waited, jnp.int32))
    np.testing.assert_array_equal(np.asarray(out), np.array(want, bool))


def test_returns_match_a_sequential_episode_by_episode_loop():
    env, spec, genomes = _population("CartPole-v1", 8)
    stats = evaluate(jax.random.key(2), genomes, env, spec, episodes=1)
    from evojax_rl.policy import apply, unflatten

    for i in range(8):
        obs, state = env.reset(jax.random.split(jax.random.split(jax.random.key(2))[0], 1)[0], env.default_params)
        total, steps, done = 0.0, 0, False
        layers = unflatten(spec, genomes[i:i + 1])
        while not done:
            action = apply(spec, layers, obs[None, None])[0, 0]
            obs, state, reward, terminated, truncated = env.step(None, state, action, env.default_params)
            total, steps, done = total + float(reward), steps + 1, bool(terminated | truncated)
        assert float(stats.returns[i]) == total and int(stats.real_steps[i]) == steps


def test_horizon_cuts_episodes():
    env, spec, genomes = _population("MountainCar-v0", 16)
    stats = evaluate(jax.random.key(0), genomes, env, spec, horizon=50)
    assert float(stats.lengths.max()) <= 50 and int(stats.computed_steps.sum()) <= 16 * 50
