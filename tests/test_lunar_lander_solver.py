"""The LunarLander solver's shortcut for agents in free flight (`solver.solve`'s per-agent branch).

A contact slot without manifold points is inert, so solving only the joints must give exactly the numbers of the
full six-slot island. Checked on states the heuristic reaches in flight and on the ground.
"""

import jax
import jax.numpy as jnp
import numpy as np

from envs.lunar_lander import env as E
from envs.lunar_lander import heuristic, solver


def _states(steps: int, agents: int = 16):
    """The states of `agents` heuristic episodes after `steps` steps (some may have ended: they stay put)."""
    def run(key):
        obs, state = E.reset(key)

        def body(carry, k):
            obs, state = carry
            obs, state, *_ = E.step_discrete(k, state, heuristic.discrete(obs))
            return (obs, state), None

        (obs, state), _ = jax.lax.scan(body, (obs, state), jax.random.split(key, steps))
        return obs, state

    return jax.vmap(run)(jax.random.split(jax.random.key(steps), agents))


def _island(state, slots=None):
    """The island solve of one agent's next no-op step with the given contact slots (None: `solver.solve`)."""
    bodies = (state.hull, state.leg0, state.leg1)
    manifolds, contacts, _, _ = solver.collide(bodies, state.contacts, state.terrain_y)
    joints = tuple(tuple(state.joint_impulse[k, i] for i in range(4)) for k in range(2))
    args = (bodies, manifolds, contacts, joints, (0.0, 0.0), 0.0, -10.0, 180, 60)
    out = solver.solve(*args) if slots is None else solver._island(*args, slots=slots)
    return out, jnp.any(contacts.count > 0)


def test_free_flight_shortcut_changes_no_number():
    flying, landed = _states(40), _states(400)
    states = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), flying[1], landed[1])
    full, touching = jax.jit(jax.vmap(lambda s: _island(s, solver.CONTACT_ORDER)))(states)
    joints_only, _ = jax.jit(jax.vmap(lambda s: _island(s, ())))(states)
    branched, _ = jax.jit(jax.vmap(_island))(states)
    touching = np.asarray(touching)
    assert 0 < touching.sum() < len(touching), "need agents both with and without contact points"
    for a, b, c in zip(jax.tree.leaves(full), jax.tree.leaves(joints_only), jax.tree.leaves(branched)):
        a, b, c = np.asarray(a), np.asarray(b), np.asarray(c)
        np.testing.assert_array_equal(a[~touching], b[~touching])
        np.testing.assert_array_equal(a, c)  # batched, each agent gets the side it needs
