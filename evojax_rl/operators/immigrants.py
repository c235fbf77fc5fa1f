"""Random agents ("immigrants"): after each generation every non-parent agent is replaced by a fresh random agent
with probability p_r(progress), which decays from p_init by a schedule (`evojax_rl.schedules`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from evojax_rl.policy import random_genomes


def inject(key: jax.Array, children: jax.Array, probability, init_scale) -> tuple[jax.Array, jax.Array]:
    """Replaces each row of `children [n, D]` by a random agent with `probability`.

    Returns the new `[n, D]` children and the `bool [n]` mask of replaced rows.
    """
    k_pick, k_new = jax.random.split(key)
    replaced = jax.random.bernoulli(k_pick, probability, (children.shape[0],))
    fresh = random_genomes(k_new, children.shape[0], children.shape[1], init_scale)
    return jnp.where(replaced[:, None], fresh, children), replaced
