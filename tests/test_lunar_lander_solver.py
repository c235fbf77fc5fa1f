"""The LunarLander solver's shortcut for agents in free flight (`solver.solve`'s per-agent branch).

A contact slot without manifold points is inert, so an agent without contact points that solves only its joints
must get exactly the numbers of the full six-slot island. Checked, batched, on Gymnasium's states along
heuristic episodes.
"""

import jax
import jax.numpy as jnp
import numpy as np

from envs.lunar_lander import contacts, solver
from envs.testing import lunar_lander_gym


def _states():
    """Gymnasium's states along two heuristic episodes, every 8th step: flight, touchdown, resting on the legs."""
    transitions = lunar_lander_gym.collect_transitions(range(2), "heuristic", every=8)
    return jax.tree.map(lambda *x: jnp.stack(x), *[t[0] for t in transitions])


def _island(state, slots=None):
    """The island solve of one agent's next no-op step with the given contact slots (None: `solver.solve`)."""
    bodies = (state.hull, state.leg0, state.leg1)
    manifolds, carried, _, _ = contacts.collide(bodies, state.contacts, state.terrain_y)
    joints = tuple(tuple(state.joint_impulse[k, i] for i in range(4)) for k in range(2))
    args = (bodies, manifolds, carried, joints, (0.0, 0.0), 0.0, -10.0, 180, 60)
    out = solver.solve(*args) if slots is None else solver.island(*args, slots=slots)
    return out, jnp.any(carried.count > 0)


def test_free_flight_shortcut_changes_no_number():
    states = _states()
    full, touching = jax.jit(jax.vmap(lambda s: _island(s, solver.CONTACT_ORDER)))(states)
    branched, _ = jax.jit(jax.vmap(_island))(states)  # joints only for the agents without contact points
    touching = np.asarray(touching)
    assert 0 < touching.sum() < len(touching), "need agents both with and without contact points"
    for a, b in zip(jax.tree.leaves(full), jax.tree.leaves(branched)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
