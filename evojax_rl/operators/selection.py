"""Parent selection: which agents of a `[pop]` fitness vector breed the next generation.

Every selector has the signature `select(key, fitness, num, size) -> int32 [num]` parent indices; `size` is the
kind's count (truncation: how many of the best agents form the breeding pool; tournament: contestants per draw;
roulette: unused). Elitism, carrying the top agents unchanged, is `elites` below and applies with any selector.
Fitness is maximised; non-finite values count as the worst.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

Selector = Callable[[jax.Array, jax.Array, int, int], jax.Array]


def finite_or_worst(fitness: jax.Array) -> jax.Array:
    """`fitness` with NaN and ±inf replaced by a value below every finite one."""
    finite = jnp.isfinite(fitness)
    worst = jnp.min(jnp.where(finite, fitness, jnp.inf))
    worst = jnp.where(jnp.isfinite(worst), worst, 0.0)
    return jnp.where(finite, fitness, worst - 1.0)


def elites(fitness: jax.Array, num: int) -> jax.Array:
    """Indices of the `num` fittest agents, best first; `int32 [num]`."""
    return jax.lax.top_k(finite_or_worst(fitness), num)[1]


def truncation(key: jax.Array, fitness: jax.Array, num: int, size: int) -> jax.Array:
    """Uniform draws from the `size` fittest agents (the paper's "selection size")."""
    pool = elites(fitness, size)
    return pool[jax.random.randint(key, (num,), 0, size)]


def tournament(key: jax.Array, fitness: jax.Array, num: int, size: int) -> jax.Array:
    """Each parent is the fittest of `size` agents drawn uniformly with replacement."""
    fitness = finite_or_worst(fitness)
    contestants = jax.random.randint(key, (num, size), 0, fitness.shape[0])
    winner = jnp.argmax(fitness[contestants], axis=1)
    return jnp.take_along_axis(contestants, winner[:, None], axis=1)[:, 0]


def roulette(key: jax.Array, fitness: jax.Array, num: int, size: int) -> jax.Array:
    """Fitness-proportional draws, fitness shifted so the worst agent has weight 0 (negative returns work).

    When every agent has the same fitness the draw is uniform.
    """
    del size
    fitness = finite_or_worst(fitness)
    weight = fitness - jnp.min(fitness)
    total = jnp.sum(weight)
    prob = jnp.where(total > 0, weight / jnp.where(total > 0, total, 1.0), 1.0 / fitness.shape[0])
    return jax.random.choice(key, fitness.shape[0], (num,), p=prob)


SELECTORS: dict[str, Selector] = {"truncation": truncation, "tournament": tournament, "roulette": roulette}
