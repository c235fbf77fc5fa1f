"""Fitness sharing (niching): agents in crowded regions of genome space share their fitness.

    shared_i = f_i / m_i,   m_i = sum_j sh(d_ij),   sh(d) = 1 - (d / radius) ** alpha  if d < radius else 0

`d_ij` is the root-mean-square per-gene distance `||x_i - x_j|| / sqrt(D)`, so `radius` means the same whatever the
network's size (for genomes drawn from U(-s, s), two random agents are about `s * sqrt(2/3)` apart). The sum
includes `j = i` (sh(0) = 1), so an isolated agent keeps its fitness. Sharing divides, which only lowers a
non-negative value: fitness is shifted so that the worst agent sits at 0, shared, and shifted back.

Cost: all `pop**2` distances are computed in row chunks of `chunk` agents (memory `chunk * pop`), one matmul each.
At large populations that is slow (pop 16384 with D = 1000 is ~5e11 flops), so `reference > 0` estimates each
niche count against `reference` agents sampled without replacement (the agent itself always counts once):
`m_i ~= 1 + (pop - 1) / reference * sum_{j in ref, j != i} sh(d_ij)`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _sharing_kernel(rows: jax.Array, refs: jax.Array, ref_sq: jax.Array, radius, alpha) -> jax.Array:
    """`[r, n]` values sh(d) between `rows [r, D]` and `refs [n, D]` (`ref_sq`: refs' squared norms `[n]`)."""
    dim = rows.shape[1]
    sq = jnp.sum(rows * rows, axis=1, keepdims=True) + ref_sq[None, :] - 2.0 * rows @ refs.T
    dist = jnp.sqrt(jnp.maximum(sq, 0.0) / dim)
    return jnp.where(dist < radius, 1.0 - (dist / radius) ** alpha, 0.0)


def niche_counts(key, population: jax.Array, radius, alpha, reference: int = 0, chunk: int = 1024) -> jax.Array:
    """`m_i` of the module docstring for a `[pop, D]` population; `float32 [pop]`, each >= 1."""
    pop, dim = population.shape
    if reference and reference < pop:
        ref_idx = jax.random.choice(key, pop, (reference,), replace=False)
        refs = population[ref_idx]
        sh = _sharing_kernel(population, refs, jnp.sum(refs * refs, axis=1), radius, alpha)
        is_self = ref_idx[None, :] == jnp.arange(pop)[:, None]
        others = jnp.sum(jnp.where(is_self, 0.0, sh), axis=1)
        return 1.0 + (pop - 1) / (reference - jnp.sum(is_self, axis=1)) * others
    chunk = min(chunk, pop)
    padded = -(-pop // chunk) * chunk
    rows = jnp.pad(population, ((0, padded - pop), (0, 0))).reshape(padded // chunk, chunk, dim)
    sq = jnp.sum(population * population, axis=1)
    counts = jax.lax.map(lambda r: jnp.sum(_sharing_kernel(r, population, sq, radius, alpha), axis=1), rows)
    # Rounding in the expanded squared distance can leave a self-distance slightly above 0; sh(0) = 1 exactly.
    return jnp.maximum(counts.reshape(-1)[:pop], 1.0)


def share(key, fitness: jax.Array, population: jax.Array, radius, alpha, reference: int = 0) -> jax.Array:
    """Shared fitness `float32 [pop]` (see the module docstring); `fitness` must be finite."""
    floor = jnp.min(fitness)
    return (fitness - floor) / niche_counts(key, population, radius, alpha, reference) + floor
