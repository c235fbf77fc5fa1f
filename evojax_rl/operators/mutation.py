"""Mutation of children `[n, D]` with a per-gene rate `rate` (the paper's p_m).

| kind           | what it does                                                                           |
|----------------|----------------------------------------------------------------------------------------|
| `gaussian`     | each gene, with probability rate, gets `+ sigma * N(0, 1)`                             |
| `random_reset` | each gene, with probability rate, is redrawn from the init distribution U(-s, s)       |
| `swap`         | the genes picked with probability rate exchange places: a random cycle through them,   |
|                | so every picked gene moves (two picked genes are one plain swap)                       |
| `scramble`     | one random block of round(rate * D) successive genes is shuffled                       |
| `inversion`    | one random block of round(rate * D) successive genes is reversed                       |

A mixture is a `+`-joined list of kinds applied in turn, each at the same rate (the paper's final GA uses
`random_reset+swap`). Swap, scramble and inversion only rearrange genes: they keep each genome's multiset.
Every mutator has the signature `mutate(key, genomes, rate, sigma, init_scale) -> genomes`. Elites are never
passed here (the GA mutates children only).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

Mutator = Callable[[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array], jax.Array]


def gaussian(key, genomes, rate, sigma, init_scale):
    """Adds N(0, sigma) to each gene with probability `rate`."""
    k_pick, k_noise = jax.random.split(key)
    picked = jax.random.bernoulli(k_pick, rate, genomes.shape)
    return genomes + jnp.where(picked, sigma * jax.random.normal(k_noise, genomes.shape), 0.0)


def random_reset(key, genomes, rate, sigma, init_scale):
    """Redraws each gene with probability `rate` from U(-init_scale, init_scale)."""
    k_pick, k_value = jax.random.split(key)
    picked = jax.random.bernoulli(k_pick, rate, genomes.shape)
    fresh = jax.random.uniform(k_value, genomes.shape, jnp.float32, -1.0, 1.0) * init_scale
    return jnp.where(picked, fresh, genomes)


def swap(key, genomes, rate, sigma, init_scale):
    """Picks each gene with probability `rate`; a genome's picked genes exchange values along a random cycle (two
    picked: a swap)."""
    n, dim = genomes.shape
    k_pick, k_order = jax.random.split(key)
    picked = jax.random.bernoulli(k_pick, rate, genomes.shape)
    # Picked genes first, in random order; then the rest in place order.
    order = jnp.argsort(jnp.where(picked, jax.random.uniform(k_order, genomes.shape), 2.0 + jnp.arange(dim)), axis=1)
    rank = jnp.argsort(order, axis=1)  # rank[i]: position of gene i in `order`
    count = jnp.sum(picked, axis=1, keepdims=True)
    # A picked gene takes the value of its predecessor in the random cycle.
    prev = jnp.take_along_axis(order, (rank - 1) % jnp.maximum(count, 1), axis=1)
    source = jnp.where(picked & (count >= 2), prev, jnp.arange(dim)[None, :])
    return jnp.take_along_axis(genomes, source, axis=1)


def _block(key, n, dim, rate):
    """A random block per genome: `(start [n, 1], length)`, length = round(rate * D) clipped to [0, D]."""
    length = jnp.clip(jnp.round(rate * dim), 0, dim).astype(jnp.int32)
    start = jax.random.randint(key, (n, 1), 0, dim - length + 1)
    return start, length


def scramble(key, genomes, rate, sigma, init_scale):
    """Shuffles a random segment of round(rate * D) genes in every genome."""
    n, dim = genomes.shape
    k_block, k_order = jax.random.split(key)
    start, length = _block(k_block, n, dim, rate)
    idx = jnp.arange(dim)[None, :]
    inside = (idx >= start) & (idx < start + length)
    # Primary sort key: the block's genes all share `start`, every other gene keeps its own index (so it stays
    # put); the random secondary key then shuffles the block.
    primary = jnp.where(inside, start, idx)
    secondary = jax.random.uniform(k_order, genomes.shape)
    order = jax.vmap(lambda s, p: jnp.lexsort((s, p)))(secondary, primary)
    return jnp.take_along_axis(genomes, order, axis=1)


def inversion(key, genomes, rate, sigma, init_scale):
    """Reverses a random segment of round(rate * D) genes in every genome."""
    n, dim = genomes.shape
    start, length = _block(key, n, dim, rate)
    idx = jnp.arange(dim)[None, :]
    inside = (idx >= start) & (idx < start + length)
    source = jnp.where(inside, 2 * start + length - 1 - idx, idx)
    return jnp.take_along_axis(genomes, source, axis=1)


MUTATORS: dict[str, Mutator] = {
    "gaussian": gaussian,
    "random_reset": random_reset,
    "swap": swap,
    "scramble": scramble,
    "inversion": inversion,
}


def parse_kind(kind: str) -> tuple[str, ...]:
    """`"random_reset+swap"` -> `("random_reset", "swap")`; raises ValueError naming an unknown part."""
    parts = tuple(p.strip() for p in kind.split("+"))
    for part in parts:
        if part not in MUTATORS:
            raise ValueError(
                f"mutation.kind: unknown {part!r} in {kind!r}; allowed: {', '.join(MUTATORS)} or a '+'-joined mixture"
            )
    return parts


def mutate(key: jax.Array, genomes: jax.Array, kind: str, rate, sigma, init_scale) -> jax.Array:
    """Applies the kind (or each part of a `+` mixture, in turn) to `[n, D]` genomes."""
    parts = parse_kind(kind)
    for part, k in zip(parts, jax.random.split(key, len(parts))):
        genomes = MUTATORS[part](k, genomes, rate, sigma, init_scale)
    return genomes
