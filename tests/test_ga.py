"""The GA's state machine: elites, determinism, scan == Python loop, vmap over GAParams."""

import jax
import jax.numpy as jnp
import numpy as np

import envs
from evojax_rl import ga, generation, trainer
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.policy import PolicySpec

ENV = envs.make("CartPole-v1")
CONFIG = ga.GAConfig(policy=PolicySpec(4, (8,), 2, True), pop_size=64, generations=10, elites=4,
                     mutation="gaussian", immigrant_decay="gaussian", sharing=True, frontier=True)
PARAMS = ga.GAParams(immigrant_p_init=0.3, frontier_weight=1.0)
TASK = Task(ENV)


def _step(state, params=PARAMS):
    return generation.generation_step(state, CONFIG, params, EvalConfig(), TASK)


def test_elites_come_through_bit_identical(key):
    state = ga.init(key, CONFIG, PARAMS)
    fitness = jax.random.normal(jax.random.key(1), (CONFIG.pop_size,))
    new = jax.jit(lambda s, f: ga.tell(s, f, CONFIG, PARAMS))(state, fitness)
    order = np.argsort(-np.asarray(fitness))[: CONFIG.elites]
    np.testing.assert_array_equal(np.asarray(new.population[: CONFIG.elites]), np.asarray(state.population)[order])
    assert int(new.generation) == 1
    assert float(new.best_fitness) == float(jnp.max(fitness))


def test_scan_of_ten_generations_equals_a_python_loop(key):
    state = ga.init(key, CONFIG, PARAMS)
    scanned, metrics = jax.jit(lambda s: jax.lax.scan(lambda c, _: _step(c), s, None, length=10))(state)
    looped, step = state, jax.jit(_step)
    history = []
    for _ in range(10):
        looped, m = step(looped)
        history.append(m["best"])
    for a, b in zip(jax.tree.leaves(scanned), jax.tree.leaves(looped)):
        if jnp.issubdtype(a.dtype, jax.dtypes.prng_key):
            a, b = jax.random.key_data(a), jax.random.key_data(b)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(metrics["best"]), np.asarray(history))
    assert int(scanned.generation) == 10 and int(jnp.sum(metrics["real_steps"])) > 0


def test_vmap_over_params_runs_a_sweep(key):
    params = jax.tree.map(lambda x: jnp.stack([jnp.float32(x)] * 3), PARAMS)
    params = params.replace(mutation_rate=jnp.array([0.05, 0.1, 0.2]), immigrant_p_init=jnp.array([0.0, 0.2, 0.5]))
    states = jax.vmap(lambda k: ga.init(k, CONFIG, PARAMS))(jax.random.split(key, 3))
    new, metrics = jax.jit(jax.vmap(_step))(states, params)
    assert metrics["best"].shape == (3,)
    np.testing.assert_allclose(np.asarray(metrics["immigrant_p"]), [0.0, 0.2, 0.5], rtol=1e-6)
    assert not np.array_equal(np.asarray(new.population[0]), np.asarray(new.population[2]))


def test_real_steps_are_fewer_than_computed_ones(key):
    """Masked lanes of finished episodes are computed but not counted as env steps."""
    _, metrics = jax.jit(_step)(ga.init(key, CONFIG, PARAMS))
    assert 0 < int(metrics["real_steps"]) < int(metrics["computed_steps"])


def test_champion_is_scored_on_episodes_that_did_not_pick_it(key):
    """The winner of the champion check is scored on a second set of fresh episodes, not on the ones where it
    had the best mean (that mean is biased upward by the pick)."""
    state = ga.init(key, CONFIG, PARAMS).replace(fitness=jnp.arange(CONFIG.pop_size, dtype=jnp.float32))
    calls = []

    def evaluator(k, candidates, first=None):  # a genome's returns: its first gene on the first call, 100 - it next
        calls.append((k, candidates, first))
        assert candidates.shape == (6, CONFIG.num_params)
        genes = np.asarray(candidates[:first, :1])
        return np.broadcast_to(genes if len(calls) == 1 else 100.0 - genes, (len(genes), 5))

    # candidates: the 5 fittest (fitness order) then best_genome, which gets the largest first gene
    state = state.replace(best_genome=state.best_genome.at[0].set(50.0))
    genome, score, std = trainer.best_candidate(evaluator, jax.random.key(3), state.population, state, 5)
    (pick_key, _, pick_first), (score_key, scored, score_first) = calls
    assert not np.array_equal(jax.random.key_data(pick_key), jax.random.key_data(score_key))
    np.testing.assert_array_equal(genome, np.asarray(state.best_genome))
    # all candidates play the pick; the winner alone, moved to the first row, the scoring episodes
    assert pick_first is None and score_first == 1
    np.testing.assert_array_equal(scored[0], genome)
    assert (score, std) == (100.0 - 50.0, 0.0)


def test_a_large_population_is_bred_in_blocks_with_draws_of_their_own(key, monkeypatch):
    """Above `ga.BREED_BLOCK` children, `tell` breeds one block at a time (bounded memory): elites stay, every
    child's genes come from the population (no mutation here), the blocks draw different parents, and the
    population sharded over two devices gives the same children."""
    monkeypatch.setattr(ga, "BREED_BLOCK", 16)
    config = ga.GAConfig(genome_size=6, pop_size=64, elites=4, mutation="gaussian", immigrant_decay="constant")
    params = ga.GAParams(crossover_rate=1.0, mutation_rate=0.0)
    state = ga.init(key, config, params)
    fitness = jax.random.normal(jax.random.key(1), (config.pop_size,))

    def tell(s, f):
        return ga.tell(s, f, config, params)

    new = jax.jit(tell)(state, fitness)
    old, children = np.asarray(state.population), np.asarray(new.population[config.elites:])
    np.testing.assert_array_equal(np.asarray(new.population[:4]), old[np.argsort(-np.asarray(fitness))[:4]])
    assert children.shape == (60, 6)
    assert all(np.isin(children[:, j], old[:, j]).all() for j in range(6))
    assert not np.array_equal(children[:16], children[16:32])  # block 1 is not block 0 again

    from jax.sharding import NamedSharding, PartitionSpec

    from evojax_rl.sharding import mesh_over, state_shardings

    mesh = mesh_over(2)
    shardings = state_shardings(state, config.pop_size, mesh)
    sharded = jax.jit(tell, in_shardings=(shardings, NamedSharding(mesh, PartitionSpec("pop"))),
                      out_shardings=shardings)(jax.device_put(state, shardings), fitness)
    np.testing.assert_array_equal(np.asarray(sharded.population), np.asarray(new.population))
