"""Property tests of the GA operators on the [pop, D] population."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from evojax_rl.operators import crossover, inject, mutate, selection
from evojax_rl.operators import mutation as mutation_ops

N, D = 64, 50


@pytest.fixture
def genomes(key):
    return jax.random.normal(key, (N, D))


@pytest.mark.parametrize("kind", ["swap", "scramble", "inversion"])
def test_rearranging_mutations_keep_the_multiset(genomes, kind):
    out = mutate(jax.random.key(1), genomes, kind, 0.3, 0.1, 1.0)
    chex.assert_shape(out, (N, D))
    np.testing.assert_array_equal(np.sort(np.asarray(out), 1), np.sort(np.asarray(genomes), 1))
    assert np.mean(np.any(np.asarray(out) != np.asarray(genomes), axis=1)) > 0.9  # they do change genomes


def test_inversion_reverses_exactly_one_block(genomes):
    rate = 0.2
    out = np.asarray(mutate(jax.random.key(2), genomes, "inversion", rate, 0.0, 1.0))
    genomes = np.asarray(genomes)
    length = round(rate * D)
    for before, after in zip(genomes, out):
        changed = np.flatnonzero(before != after)
        start = changed.min()
        assert changed.max() - start + 1 <= length
        # The block of `length` genes containing the change is reversed; everything else is untouched.
        candidates = [s for s in range(max(0, changed.max() - length + 1), start + 1) if s + length <= D]
        assert any(np.array_equal(after[s:s + length], before[s:s + length][::-1])
                   and np.array_equal(np.delete(after, range(s, s + length)), np.delete(before, range(s, s + length)))
                   for s in candidates)


def test_swap_with_two_picked_genes_is_one_swap():
    """Rate 0.2 on 10 genes: each of 256 rows picks Binomial(10, 0.2) genes, exactly two in ~30% of them; those
    rows must show a plain swap of the two."""
    rows = 256
    genome = jnp.tile(jnp.arange(10, dtype=jnp.float32), (rows, 1))
    out = np.asarray(mutation_ops.swap(jax.random.key(0), genome, 0.2, 0.0, 1.0))
    swaps = 0
    for row in out:
        np.testing.assert_array_equal(np.sort(row), np.arange(10))  # a permutation of the genes
        moved = np.flatnonzero(row != np.arange(10))
        assert len(moved) != 1  # a picked gene moves only with another one
        if len(moved) == 2:
            assert row[moved[0]] == moved[1] and row[moved[1]] == moved[0]
            swaps += 1
    assert swaps >= 40  # the case occurs: 78 rows with this key (77 expected)


def test_random_reset_stays_in_the_init_range(key):
    big = jnp.full((N, D), 100.0)
    out = np.asarray(mutate(key, big, "random_reset", 0.5, 0.0, 0.7))
    reset = out != 100.0
    assert 0.4 < reset.mean() < 0.6
    assert np.all(np.abs(out[reset]) <= 0.7)


def test_gaussian_mutation_rate_and_scale(genomes):
    out = np.asarray(mutate(jax.random.key(3), genomes, "gaussian", 0.25, 0.5, 1.0))
    delta = (out - np.asarray(genomes))[out != np.asarray(genomes)]
    assert 0.2 < delta.size / (N * D) < 0.3
    assert 0.4 < delta.std() < 0.6


def test_mixture_applies_each_part(genomes):
    out = np.asarray(mutate(jax.random.key(4), genomes, "random_reset+swap", 0.2, 0.0, 1.0))
    assert np.mean(~np.isin(out, np.asarray(genomes))) > 0.1  # new values from random reset
    with pytest.raises(ValueError, match="mutation.kind"):
        mutate(jax.random.key(4), genomes, "random_reset+teleport", 0.2, 0.0, 1.0)


@pytest.mark.parametrize("kind", ["single_point", "multi_point", "uniform", "random"])
def test_crossover_children_take_each_gene_from_one_parent(key, kind):
    a = jax.random.normal(key, (N, D))
    b = jax.random.normal(jax.random.key(9), (N, D))
    child_a, child_b = crossover(jax.random.key(5), a, b, kind, 1.0, points=3)
    from_a = np.asarray(child_a) == np.asarray(a)
    from_b = np.asarray(child_a) == np.asarray(b)
    assert np.all(from_a | from_b)
    assert np.all((np.asarray(child_b) == np.asarray(a)) == from_b)  # complementary children
    assert 0.1 < from_b.mean() < 0.9


def test_single_point_crossover_has_one_cut(key):
    a, b = jnp.zeros((N, D)), jnp.ones((N, D))
    child, _ = crossover(key, a, b, "single_point", 1.0)
    switches = np.sum(np.diff(np.asarray(child), axis=1) != 0, axis=1)
    np.testing.assert_array_equal(switches, 1)


def test_crossover_rate_zero_passes_parents_on(key):
    a, b = jnp.zeros((N, D)), jnp.ones((N, D))
    child_a, child_b = crossover(key, a, b, "uniform", 0.0)
    np.testing.assert_array_equal(child_a, a)
    np.testing.assert_array_equal(child_b, b)
    crossed = np.any(np.asarray(crossover(key, a, b, "uniform", 0.7)[0]) != 0, axis=1)
    assert 0.5 < crossed.mean() < 0.9


def _frequencies(indices, n):
    return np.bincount(np.asarray(indices), minlength=n) / len(indices)


def test_tournament_picks_with_the_expected_frequencies(key):
    n, k, draws = 8, 3, 200_000
    fitness = jnp.arange(n, dtype=jnp.float32)  # agent i has rank n-1-i
    freq = _frequencies(selection.tournament(key, fitness, draws, k), n)
    # Agent i wins iff it is the best of k draws with replacement: ((i+1)^k - i^k) / n^k.
    expected = np.array([((i + 1) ** k - i**k) / n**k for i in range(n)])
    assert np.all(np.abs(freq - expected) <= 4 * np.sqrt(expected / draws) + 1e-4)


def test_roulette_is_fitness_proportional_with_a_shift(key):
    fitness = jnp.array([-10.0, -5.0, 0.0, 10.0])
    freq = _frequencies(selection.roulette(key, fitness, 100_000, 0), 4)
    np.testing.assert_allclose(freq, np.array([0, 5, 10, 20]) / 35, atol=0.01)
    flat = _frequencies(selection.roulette(key, jnp.ones(4), 100_000, 0), 4)
    np.testing.assert_allclose(flat, 0.25, atol=0.01)


def test_truncation_draws_only_from_the_pool(key):
    fitness = jax.random.normal(key, (100,))
    picked = np.asarray(selection.truncation(jax.random.key(1), fitness, 10_000, 10))
    assert set(picked) == set(np.argsort(-np.asarray(fitness))[:10].tolist())


def test_non_finite_fitness_counts_as_worst(key):
    fitness = jnp.array([1.0, jnp.nan, 3.0, -jnp.inf, jnp.inf, 2.0])
    np.testing.assert_array_equal(selection.elites(fitness, 3), [2, 5, 0])
    freq = _frequencies(selection.tournament(key, fitness, 100_000, 6), 6)
    # A non-finite agent wins only when all 6 contestants are non-finite: (3/6)**6 = 1.6% of the draws.
    assert freq[[1, 3, 4]].sum() < 0.025
    assert freq[2] > 0.6  # the best finite agent wins whenever drawn: 1 - (5/6)**6 = 66.5%


def test_immigrants_replace_with_the_given_probability(key, genomes):
    out, replaced = inject(key, genomes, 0.3, 0.5)
    assert 0.15 < float(replaced.mean()) < 0.45
    np.testing.assert_array_equal(np.asarray(out)[~np.asarray(replaced)], np.asarray(genomes)[~np.asarray(replaced)])
    assert np.all(np.abs(np.asarray(out)[np.asarray(replaced)]) <= 0.5)
