"""b2Island::Solve (Box2D 2.3) for the lander's one island: hull + 2 legs, joined by 2 revolute joints, on the
contact slots of `contacts`.

One `b2World::Step(1/50, velocity_iterations, position_iterations)` is, in Box2D's order, `contacts.collide`, the
island solve here (`solve`) and continuous collision (`toi.solve`); `env.advance` runs the three. The island solve:
integrate forces; warm start contacts then joints; velocity iterations (joint of legs[1], joint of legs[0], then
contacts of legs[1], hull, legs[0]); integrate positions with Box2D's clamps (`body.integrate`); position
iterations (contacts then joints) with Box2D's early exit. Sleeping is decided by the caller (`env.advance`).
Loops over iterations are `lax.fori_loop` / `lax.while_loop`; everything inside is per-agent scalar arithmetic.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs import sparse
from envs.lunar_lander import contact_solver, geometry as g, joint, stored
from envs.lunar_lander.body import HULL, SHAPES, Body, integrate
from envs.lunar_lander.collision import Manifold
from envs.lunar_lander.contacts import Contacts

# Box2D's island order (a depth-first search seeded at the newest body, legs[1]): contacts of legs[1], the hull,
# legs[0]; within a body the newest contact first, approximated here by the higher edge index first.
CONTACT_ORDER = (5, 4, 1, 0, 3, 2)  # slot = 2 * body + j, j = 0 for edge k, 1 for edge k + 1
JOINT_ORDER = (1, 0)
# Batches of agents in contact smaller than this solve all six slots in one pass if any agent needs them (else two):
# a pass of the two-slot path plus one of 32 agents with all six (some agent of a buffer usually needs it) cost
# more there. Measured, island solve of a trained population's contact states, 32 / 128 / 512 / 1024 agents: six
# slots 3.9 / 6.9 / 21.4 / 29.4 ms, two slots 2.8 / 4.1 / 11.6 / 17.5 ms.
FULL_ISLAND_BELOW = 256


def _vel(b: Body):
    return (b.vx, b.vy, b.w)


def solve(bodies, manifolds: list[Manifold], contacts: Contacts, joint_impulses, force, torque, gravity,
          velocity_iterations, position_iterations, airborne: bool = False):
    """b2Island::Solve. `joint_impulses` is a pair of (px, py, lz, motor) tuples; `force` (fx, fy) N and `torque`
    N m act on the hull. Returns (bodies, contacts, joint_impulses, position_solved).

    A contact slot without manifold points is inert (zero masses: every impulse it computes is zero), so an agent
    solves only the slots that have points, in island order, and gets the numbers of the full six-slot island.
    Batched (`envs.sparse.branch`), a batch under `sparse.ONE_PASS_BELOW` lanes solves its two joints only if no
    agent has contact points, else every agent takes the contact path in one pass. A larger batch solves the
    joints of every agent, then the agents with contact points again in buffers of half the batch. On the
    contact path an agent solves one slot per leg (`_one_slot_per_leg`), which is what 97-99% of them have (a
    trained population's states, ad hoc); the rest, with a hull contact or a leg on two edges, solve all six
    slots, in buffers of 32, or with every agent of a batch under `FULL_ISLAND_BELOW` lanes where any needs them.
    `airborne` (static): no contact point anywhere, so only the joints-only island is compiled.
    """
    operands = (bodies, manifolds, contacts, joint_impulses, force, torque, gravity, velocity_iterations,
                position_iterations)
    if airborne:
        return island(*operands, slots=())
    return sparse.branch(jnp.any(contacts.count > 0), _touching, lambda ops: island(*ops, slots=()), operands,
                         width=0.5, below=sparse.ONE_PASS_BELOW, consistent=True)


def needs_six_slots(count) -> jax.Array:
    """Whether an agent's contact slots (`count` `[6]` int32, points per slot) leave the two-slot path: a hull
    slot with points, or a leg with points in both of its slots."""
    t = count > 0
    return t[..., 0] | t[..., 1] | (t[..., 2] & t[..., 3]) | (t[..., 4] & t[..., 5])


def _touching(operands):
    """`solve` for an agent with contact points."""
    return sparse.branch(needs_six_slots(operands[2].count), lambda ops: island(*ops, slots=CONTACT_ORDER),
                         _one_slot_per_leg, operands, width=32, below=FULL_ISLAND_BELOW, consistent=True)


def _one_slot_per_leg(operands):
    """`solve` for an agent whose contact points all lie in at most one slot per leg: each leg's slot is moved to
    the leg's first slot in island order (5 for legs[1], 3 for legs[0]), and only those two are solved."""
    bodies, manifolds, contacts, *rest = operands
    swap = [(5, 4, contacts.count[4] > 0), (3, 2, contacts.count[2] > 0)]
    bodies, solved_contacts, joints, solved = island(bodies, _exchange(manifolds, swap),
                                                     _exchange_fields(contacts, swap), *rest, slots=(5, 3))
    return bodies, _exchange_fields(solved_contacts, swap), joints, solved


def _exchange(slots: list, swaps):
    """The per-slot pytrees `slots` with slots i and j exchanged where `flag`, for each (i, j, flag) of `swaps`."""
    slots = list(slots)
    for i, j, flag in swaps:
        slots[i], slots[j] = (jax.tree.map(lambda a, b: jnp.where(flag, a, b), slots[j], slots[i]),
                              jax.tree.map(lambda a, b: jnp.where(flag, a, b), slots[i], slots[j]))
    return slots


def _exchange_fields(contacts: Contacts, swaps) -> Contacts:
    """`_exchange` on each `[6]` field of `contacts`."""
    return jax.tree.map(lambda x: jnp.stack(_exchange([x[s] for s in range(6)], swaps)), contacts)


def island(bodies, manifolds: list[Manifold], contacts: Contacts, joint_impulses, force, torque, gravity,
           velocity_iterations, position_iterations, slots):
    """`solve` for every agent alike, with the contact `slots` given (static, in island order; slot s is on body
    s // 2): `solve` passes all of `CONTACT_ORDER`, one slot per leg, or none. Slots left out keep their carried
    impulses."""
    bodies = _apply_forces(bodies, force, torque, gravity)
    vel, cons, imps, jcons, jimps = _warm_start(bodies, manifolds, contacts, joint_impulses, slots)
    vel, jimps, imps = _solve_velocities(vel, cons, imps, jcons, jimps, velocity_iterations, slots)
    contacts = _store_impulses(contacts, cons, imps)
    moved = [integrate(b.replace(vx=v[0], vy=v[1], w=v[2]), g.DT) for b, v in zip(bodies, vel)]
    bodies, solved = _solve_positions(moved, manifolds, jcons, position_iterations, slots)
    return bodies, contacts, jimps, solved


def _apply_forces(bodies, force, torque, gravity):
    """Velocities after one step of gravity (m/s^2) on every body and `force` (N) and `torque` (N m) on the hull."""
    h = g.DT
    hull, leg0, leg1 = bodies
    hull = hull.replace(vx=hull.vx + h * (HULL.inv_mass * force[0]),
                        vy=hull.vy + h * (gravity + HULL.inv_mass * force[1]),
                        w=hull.w + h * HULL.inv_i * torque)
    leg0 = leg0.replace(vy=leg0.vy + h * gravity)
    leg1 = leg1.replace(vy=leg1.vy + h * gravity)
    return hull, leg0, leg1


def _warm_start(bodies, manifolds, contacts: Contacts, joint_impulses, slots):
    """Contact and joint constraints at the start-of-step poses, with the carried impulses applied (contacts,
    then joints). Returns (velocities [3 list], contact constraints and impulses by slot, joint constraints and
    impulses [2])."""
    rot = [(jnp.cos(b.a), jnp.sin(b.a)) for b in bodies]
    vel = [_vel(b) for b in bodies]
    cons, imps = {}, {}
    for s in slots:
        b = s // 2
        c, on1, on2 = contact_solver.prepare(manifolds[s], bodies[b].x, bodies[b].y, *rot[b], SHAPES[b])
        cons[s] = c
        imps[s] = (contacts.n1[s], contacts.n2[s], contacts.t1[s], contacts.t2[s])
        vel[b] = contact_solver.warm_start(c, on1, on2, imps[s], *vel[b], SHAPES[b])
    jcons, jimps = [None, None], list(joint_impulses)
    for k in JOINT_ORDER:
        jcons[k], jimps[k] = joint.prepare(k, bodies[0].a, bodies[1 + k].a, jimps[k])
        vel[0], vel[1 + k] = joint.warm_start(jcons[k], jimps[k], vel[0], vel[1 + k])
    return vel, cons, imps, jcons, jimps


def _solve_velocities(vel, cons, imps, jcons, jimps, velocity_iterations, slots):
    """The velocity iterations: joints, then contacts, in island order. Returns (velocities, joint impulses,
    contact impulses by slot)."""
    one = stored.runtime_one(velocity_iterations)

    def velocity_iteration(_, carry):
        vel, jimps, imps = list(carry[0]), list(carry[1]), dict(carry[2])
        for k in JOINT_ORDER:
            jimps[k], vel[0], vel[1 + k] = joint.solve_velocity(k, jcons[k], jimps[k], vel[0], vel[1 + k], one)
        for s in slots:
            b = s // 2
            imps[s], *v = contact_solver.solve_velocity(cons[s], SHAPES[b].friction, imps[s], *vel[b], SHAPES[b], one)
            vel[b] = tuple(v)
        return tuple(vel), tuple(jimps), imps

    return jax.lax.fori_loop(0, velocity_iterations, velocity_iteration, (tuple(vel), tuple(jimps), imps))


def _store_impulses(contacts: Contacts, cons, imps) -> Contacts:
    """The slots with the velocity solver's accumulated impulses, for the next step's warm start."""
    # Points the velocity solver skipped keep the impulses carried into this step (Box2D stores only solved ones):
    # the second point of a slot not solved as a block, and (all zero) the points of a slot left out.
    solved_imps = [imps.get(s, (contacts.n1[s], contacts.n2[s], contacts.t1[s], contacts.t2[s])) for s in range(6)]
    block = jnp.stack([cons[s].block if s in cons else jnp.bool_(False) for s in range(6)])
    return contacts.replace(
        n1=jnp.stack([i[0] for i in solved_imps]), t1=jnp.stack([i[2] for i in solved_imps]),
        n2=jnp.where(block, jnp.stack([i[1] for i in solved_imps]), contacts.n2),
        t2=jnp.where(block, jnp.stack([i[3] for i in solved_imps]), contacts.t2),
    )


def _solve_positions(moved, manifolds, jcons, position_iterations, slots):
    """The position iterations (contacts in island order, then joints) on the integrated bodies `moved`, with
    Box2D's early exit. Returns (bodies, solved)."""
    pos, vel = [(b.x, b.y, b.a) for b in moved], [_vel(b) for b in moved]

    def position_iteration(ops, carry):
        manifolds, jcons, _ = ops
        i, _, pos = carry
        pos = list(pos)
        min_sep = jnp.float32(0.0)
        for s in slots:
            b = s // 2
            x, y, a, sep = contact_solver.solve_position(manifolds[s], *pos[b], SHAPES[b])
            pos[b] = (x, y, a)
            min_sep = jnp.minimum(min_sep, sep)
        ok = min_sep >= -3.0 * g.LINEAR_SLOP
        for k in JOINT_ORDER:
            pos[0], pos[1 + k], jok = joint.solve_position(k, jcons[k], pos[0], pos[1 + k])
            ok = ok & jok
        return i + 1, ok, tuple(pos)

    def unsolved(ops, carry):
        return (carry[0] < ops[2]) & ~carry[1]

    # Box2D stops iterating when the constraints are satisfied: over 240 steps of 1024 heuristic agents, after
    # one iteration in 98.8% of the island solves, two in 0.8%, up to all 60 in a few dozen of 384,000. Batched
    # in lockstep, that rare agent made every agent of its batch run 60; here the stragglers finish apart, at
    # every batch size. In the GA's skip buffers of 128 lanes, where the lanes near the ground step together
    # (`evojax_rl.lanes.held`), about one in five of a random population's lanes within 5 cm of the ground runs
    # all 60: lockstep there ran a random population's evaluation 1.09-1.61x slower and a trained one's
    # 0.89-1.34x (benchmarks/results_lunar_lander.md, 2026-12-24, night).
    _, solved, pos = sparse.while_loop(unsolved, position_iteration, (manifolds, jcons, position_iterations),
                                       (jnp.int32(0), jnp.bool_(False), tuple(pos)), together=2, width=32)
    bodies = tuple(Body(x=p[0], y=p[1], a=p[2], vx=v[0], vy=v[1], w=v[2]) for p, v in zip(pos, vel))
    return bodies, solved
