"""Crossover of parent pairs into children, gene by gene from one parent or the other.

Each kind draws a boolean mask `[pairs, D]` (True: the first child takes that gene from the second parent); the
two children of a pair are complementary. A pair is crossed with probability `rate`, otherwise both parents pass
on unchanged. Masks are built from comparisons against drawn cut points, so no gathers are needed.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

MaskFn = Callable[[jax.Array, int, int, int], jax.Array]


def single_point_mask(key: jax.Array, pairs: int, dim: int, points: int) -> jax.Array:
    """Genes from one cut in [1, D-1] onward come from the other parent."""
    del points
    cut = jax.random.randint(key, (pairs, 1), 1, max(dim, 2))
    return jnp.arange(dim)[None, :] >= cut


def multi_point_mask(key: jax.Array, pairs: int, dim: int, points: int) -> jax.Array:
    """`points` cuts in [1, D-1]; the source parent alternates at every cut."""
    cuts = jax.random.randint(key, (pairs, points, 1), 1, max(dim, 2))
    crossed = jnp.sum(jnp.arange(dim)[None, None, :] >= cuts, axis=1)
    return crossed % 2 == 1


def uniform_mask(key: jax.Array, pairs: int, dim: int, points: int) -> jax.Array:
    """Each gene from either parent with probability 1/2."""
    del points
    return jax.random.bernoulli(key, 0.5, (pairs, dim))


def random_kind_mask(key: jax.Array, pairs: int, dim: int, points: int) -> jax.Array:
    """Each pair uses single-point, multi-point or uniform crossover, chosen uniformly (the paper's final GA)."""
    k_choice, *k_masks = jax.random.split(key, 4)
    masks = jnp.stack([fn(k, pairs, dim, points) for fn, k in zip(_BASE_MASKS, k_masks)])
    choice = jax.random.randint(k_choice, (pairs,), 0, len(_BASE_MASKS))
    return jnp.any(masks & (choice[None, :, None] == jnp.arange(len(_BASE_MASKS))[:, None, None]), axis=0)


_BASE_MASKS = (single_point_mask, multi_point_mask, uniform_mask)

MASKS: dict[str, MaskFn] = {
    "single_point": single_point_mask,
    "multi_point": multi_point_mask,
    "uniform": uniform_mask,
    "random": random_kind_mask,
}


def crossover(key: jax.Array, first: jax.Array, second: jax.Array, kind: str, rate, points: int = 2):
    """Children of the pairs `(first[i], second[i])`.

    Args:
      first, second: `[pairs, D]` parents.
      kind: a key of `MASKS`.
      rate: probability that a pair is crossed at all.
      points: cut count for `multi_point`.
    Returns:
      `(child_a, child_b)`, each `[pairs, D]`; `child_a` takes masked genes from `second`, `child_b` from `first`.
    """
    pairs, dim = first.shape
    k_mask, k_rate = jax.random.split(key)
    mask = MASKS[kind](k_mask, pairs, dim, points)
    mask = mask & jax.random.bernoulli(k_rate, rate, (pairs, 1))
    return jnp.where(mask, second, first), jnp.where(mask, first, second)
