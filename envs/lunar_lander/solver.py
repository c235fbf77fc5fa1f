"""One `b2World::Step(1/50, velocity_iterations, position_iterations)` for the lander's fixed scene (Box2D 2.3).

The scene: hull + 2 legs (one island, joined by 2 revolute joints) over 10 static terrain edges. Each body keeps
two contact slots, for the two terrain edges under its x-range (edges are 2 m wide and a body is < 1.3 m wide, so
no other edge can be within the 0.02 m contact distance). The baseline edge at y = 0 lies under the terrain and is
left out. Order of operations, as in Box2D:

1. Collide: manifolds at the start-of-step poses; warm-start impulses carried by feature id; begin/end events.
2. Island solve: integrate forces; warm start contacts then joints; velocity iterations (joint of legs[1], joint of
   legs[0], then contacts of legs[1], hull, legs[0]); integrate positions with Box2D's clamps; position iterations
   (contacts then joints) with Box2D's early exit; sleep bookkeeping.

3. Continuous collision per body (`toi`), after the discrete solve.
Loops over iterations are `lax.fori_loop` / `lax.while_loop`; everything inside is per-agent scalar arithmetic.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from envs import sparse
from envs.lunar_lander import contact_solver, geometry as g, joint, stored, toi
from envs.lunar_lander.body import HULL, LEG, Body, integrate, origin, shape_data
from envs.lunar_lander.collision import EMPTY, Manifold, collide_edge_polygon

SHAPES = (HULL, LEG, LEG)  # body order: hull, legs[0], legs[1]
# Box2D's island order (a depth-first search seeded at the newest body, legs[1]): contacts of legs[1], the hull,
# legs[0]; within a body the newest contact first, approximated here by the higher edge index first.
CONTACT_ORDER = (5, 4, 1, 0, 3, 2)  # slot = 2 * body + j, j = 0 for edge k, 1 for edge k + 1
JOINT_ORDER = (1, 0)


@chex.dataclass(frozen=True)
class Contacts:
    """Contact slots of the last step, `[6]` each, slot = 2 * body + j (body 0 hull, 1 legs[0], 2 legs[1]).

    edge: int32 terrain edge index 0..9 (-1: none). count: int32 manifold points. id1, id2: int32 feature keys.
    n1, n2, t1, t2: accumulated normal / tangent impulses (N s) for warm starting.
    """

    edge: jax.Array
    count: jax.Array
    id1: jax.Array
    id2: jax.Array
    n1: jax.Array
    n2: jax.Array
    t1: jax.Array
    t2: jax.Array


def empty_contacts() -> Contacts:
    i = jnp.full((6,), -1, jnp.int32)
    z = jnp.zeros((6,), jnp.float32)
    return Contacts(edge=i, count=jnp.zeros((6,), jnp.int32), id1=i, id2=i, n1=z, n2=z, t1=z, t2=z)


def _edge_x(e):
    return 2.0 * e.astype(jnp.float32)


def _first_edge(body: Body, cos, sin, shape):
    """Index k of the left one of the two edges under the body (its x-range widened by 0.1 m), its origin, and
    its lowest vertex's height (m)."""
    ox, oy = origin(body.x, body.y, cos, sin, shape)
    xmin = ymin = None
    for vx, vy in shape.vertices:
        x = cos * vx - sin * vy + ox
        y = sin * vx + cos * vy + oy
        xmin = x if xmin is None else jnp.minimum(xmin, x)
        ymin = y if ymin is None else jnp.minimum(ymin, y)
    return jnp.clip(jnp.floor((xmin - 0.1) * 0.5), 0, 8).astype(jnp.int32), ox, oy, ymin


# A body whose lowest vertex is this far above both of its edges' highest end cannot produce a manifold point
# (Box2D's edge-polygon manifold reaches 2 polygon radii = 0.02 m); the rest is margin.
_NEAR = 0.1


def _manifolds(ends, poses):
    """The 6 slots' manifolds (one trace for all slots: vmap over slots, shapes padded), leaves `[6]`; slots
    without points hold `collision.EMPTY`'s values, so that a far-away agent's result is the same either way."""
    shapes = shape_data([SHAPES[s // 2] for s in range(6)])
    fn = lambda v1, v2, pose, sh: collide_edge_polygon(v1, v2, *pose, sh.vertices, sh.normals,  # noqa: E731
                                                       sh.centroid, sh.count)
    m = jax.vmap(fn)(ends[0], ends[1], poses, shapes)
    return jax.tree.map(lambda x, e: jnp.where(m.count > 0, x, e), m, _no_manifolds())


def _no_manifolds():
    return jax.tree.map(lambda e: jnp.full((6,), e), EMPTY)


def collide(bodies, old: Contacts, terrain_y, airborne: bool = False):
    """Box2D's Collide for the 6 slots. Returns (manifolds [6 list], carried Contacts, begin [6], end [6]).

    `terrain_y` is `[11]` float32, the terrain vertex heights at x = 0, 2, ..., 20 m. `end[s]` flags old slot s,
    `begin[s]` new slot s. `airborne` (static): the caller knows no body is near the ground, so no manifold is
    computed (or compiled); the slots' edges are still recorded.
    """
    poses, edges, near = [], [], []
    for b, (body, shape) in enumerate(zip(bodies, SHAPES)):
        cos, sin = jnp.cos(body.a), jnp.sin(body.a)
        k, ox, oy, ymin = _first_edge(body, cos, sin, shape)
        near.append(ymin < jnp.maximum(jnp.maximum(terrain_y[k], terrain_y[k + 1]), terrain_y[k + 2]) + _NEAR)
        for j in range(2):
            poses.append((ox, oy, cos, sin))
            edges.append(k + j)
    ends = _edge_ends(jnp.stack(edges), terrain_y)
    stacked = tuple(jnp.stack([p[i] for p in poses]) for i in range(4))
    # Most agents fly well above the ground: only those near it pay for the manifolds, also when batched.
    manifolds = _unstack(_no_manifolds() if airborne else sparse.branch(
        jnp.any(jnp.stack(near)), lambda ops: _manifolds(*ops), lambda ops: _no_manifolds(), (ends, stacked),
        width=0.25), 6)

    fields = {f: [] for f in ("n1", "n2", "t1", "t2")}
    begin, touching_new = [], []
    for s, (m, e) in enumerate(zip(manifolds, edges)):
        b = s // 2
        n1 = n2 = t1 = t2 = jnp.float32(0.0)
        was = jnp.bool_(False)
        for r in (2 * b, 2 * b + 1):
            match = old.edge[r] == e
            was = was | (match & (old.count[r] > 0))
            for key, on, dst in ((m.id1, m.count >= 1, 0), (m.id2, m.count >= 2, 1)):
                hit1 = match & on & (old.count[r] >= 1) & (old.id1[r] == key)
                hit2 = match & on & (old.count[r] >= 2) & (old.id2[r] == key) & ~hit1
                nv = jnp.where(hit1, old.n1[r], jnp.where(hit2, old.n2[r], 0.0))
                tv = jnp.where(hit1, old.t1[r], jnp.where(hit2, old.t2[r], 0.0))
                if dst == 0:
                    n1, t1 = n1 + nv, t1 + tv
                else:
                    n2, t2 = n2 + nv, t2 + tv
        for f, v in zip(("n1", "n2", "t1", "t2"), (n1, n2, t1, t2)):
            fields[f].append(v)
        touching_new.append(m.count > 0)
        begin.append((m.count > 0) & ~was)

    end = []
    for r in range(6):
        b = r // 2
        still = jnp.bool_(False)
        for s in (2 * b, 2 * b + 1):
            still = still | ((edges[s] == old.edge[r]) & touching_new[s])
        end.append((old.count[r] > 0) & ~still)

    carried = Contacts(
        edge=jnp.stack(edges), count=jnp.stack([m.count for m in manifolds]),
        id1=jnp.stack([m.id1 for m in manifolds]), id2=jnp.stack([m.id2 for m in manifolds]),
        **{f: jnp.stack(v) for f, v in fields.items()},
    )
    return manifolds, carried, jnp.stack(begin), jnp.stack(end)


def _vel(b: Body):
    return (b.vx, b.vy, b.w)


def solve(bodies, manifolds: list[Manifold], contacts: Contacts, joint_impulses, force, torque, gravity,
          velocity_iterations, position_iterations, airborne: bool = False):
    """b2Island::Solve. `joint_impulses` is a pair of (px, py, lz, motor) tuples; `force` (fx, fy) N and `torque`
    N m act on the hull. Returns (bodies, contacts, joint_impulses, position_solved).

    A contact slot without manifold points is inert (zero masses: every impulse it computes is zero), so an agent
    with no contact point solves its two joints only; batched, the others are solved in buffers of lanes
    (`envs.sparse.branch`), because most agents are in free flight most of the time. Buffers of half the batch:
    measured on the GA's evaluation of random agents (256 lanes per device), 15% faster than quarters.
    `airborne` (static): no contact point anywhere, so only the joints-only island is compiled.
    """
    operands = (bodies, manifolds, contacts, joint_impulses, force, torque, gravity, velocity_iterations,
                position_iterations)
    if airborne:
        return _island(*operands, slots=())
    return sparse.branch(jnp.any(contacts.count > 0), lambda ops: _island(*ops, slots=CONTACT_ORDER),
                         lambda ops: _island(*ops, slots=()), operands, width=0.5)


def _island(bodies, manifolds: list[Manifold], contacts: Contacts, joint_impulses, force, torque, gravity,
            velocity_iterations, position_iterations, slots):
    """`solve` with the contact `slots` given (in island order); slots left out keep their carried impulses."""
    h = g.DT
    hull, leg0, leg1 = bodies
    hull = hull.replace(vx=hull.vx + h * (HULL.inv_mass * force[0]),
                        vy=hull.vy + h * (gravity + HULL.inv_mass * force[1]),
                        w=hull.w + h * HULL.inv_i * torque)
    leg0 = leg0.replace(vy=leg0.vy + h * gravity)
    leg1 = leg1.replace(vy=leg1.vy + h * gravity)
    bodies = (hull, leg0, leg1)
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

    vel, jimps, imps = jax.lax.fori_loop(0, velocity_iterations, velocity_iteration, (tuple(vel), tuple(jimps), imps))
    # Points the velocity solver skipped keep the impulses carried into this step (Box2D stores only solved ones):
    # the second point of a slot not solved as a block, and (all zero) the points of a slot left out.
    solved_imps = [imps.get(s, (contacts.n1[s], contacts.n2[s], contacts.t1[s], contacts.t2[s])) for s in range(6)]
    block = jnp.stack([cons[s].block if s in cons else jnp.bool_(False) for s in range(6)])
    contacts = contacts.replace(
        n1=jnp.stack([i[0] for i in solved_imps]), t1=jnp.stack([i[2] for i in solved_imps]),
        n2=jnp.where(block, jnp.stack([i[1] for i in solved_imps]), contacts.n2),
        t2=jnp.where(block, jnp.stack([i[3] for i in solved_imps]), contacts.t2),
    )

    moved = [integrate(b.replace(vx=v[0], vy=v[1], w=v[2]), h) for b, v in zip(bodies, vel)]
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
    # in lockstep, that rare agent made every agent of its batch run 60; here the stragglers finish apart.
    _, solved, pos = sparse.while_loop(unsolved, position_iteration, (manifolds, jcons, position_iterations),
                                       (jnp.int32(0), jnp.bool_(False), tuple(pos)), together=2, width=32)
    bodies = tuple(Body(x=p[0], y=p[1], a=p[2], vx=v[0], vy=v[1], w=v[2]) for p, v in zip(pos, vel))
    return bodies, contacts, jimps, solved


def _edge_ends(e, terrain_y):
    return (_edge_x(e), terrain_y[e]), (_edge_x(e + 1), terrain_y[e + 1])


def _stack(*trees):
    return jax.tree.map(lambda *x: jnp.stack(x), *trees)


def _unstack(tree, n):
    return [jax.tree.map(lambda x: x[i], tree) for i in range(n)]


def _slot_edges(contacts: Contacts, terrain_y):
    """The two slots' ((x1, y1), (x2, y2)) edge ends per body, each leaf `[3]`."""
    edges = jax.tree.map(lambda x: x.reshape(3, 2), _edge_ends(contacts.edge, terrain_y))
    return tuple(jax.tree.map(lambda x: x[:, j], edges) for j in range(2))


def solve_toi(start, end, contacts: Contacts, terrain_y, velocity_iterations, airborne: bool = False):
    """Continuous collision for each body (`toi.resolve`, one trace for all three bodies via padded shapes).

    `start`, `end`: the bodies before and after the discrete solve. Returns (bodies, contacts, begin [6], end [6])
    with the events of slot 2 * body + j. Only agents whose sweep may hit an edge (`toi.may_hit`, a few per
    thousand steps) pay for the root finder and the sub-step, also when batched (`envs.sparse.branch`).
    `airborne` (static): no sweep can reach an edge, so none is tested (or compiled).
    """
    if airborne:
        return _no_event(start, end, contacts, terrain_y, velocity_iterations)
    slot_edges = _slot_edges(contacts, terrain_y)
    hit = jax.vmap(lambda s0, s1, sh, e: jax.vmap(lambda e: toi.may_hit(s0, s1, sh, *e))(
        jax.tree.map(lambda *x: jnp.stack(x), *e)))(_stack(*start), _stack(*end), shape_data(SHAPES), slot_edges)
    return sparse.branch(jnp.any(hit), lambda ops: _resolve(*ops), lambda ops: _no_event(*ops),
                         (start, end, contacts, terrain_y, velocity_iterations))


def _no_event(start, end, contacts: Contacts, terrain_y, velocity_iterations):
    del start, terrain_y, velocity_iterations
    return end, contacts, jnp.zeros((6,), bool), jnp.zeros((6,), bool)


def _resolve(start, end, contacts: Contacts, terrain_y, velocity_iterations):
    slot_edges = _slot_edges(contacts, terrain_y)
    by_body = lambda x: x.reshape(3, 2)  # noqa: E731
    fn = lambda s0, s1, sh, old, e: toi.resolve(s0, s1, sh, old, e, velocity_iterations)  # noqa: E731
    bodies, updates, begin, ended = jax.vmap(fn)(_stack(*start), _stack(*end), shape_data(SHAPES),
                                                 jax.tree.map(by_body, contacts), slot_edges)
    per_slot = lambda xs: jnp.stack(xs, axis=1).reshape(6)  # [3 bodies] x 2 slots -> slot order  # noqa: E731
    changed = per_slot([u[2] for u in updates])
    values = dict(count=[u[0].count for u in updates], id1=[u[0].id1 for u in updates],
                  id2=[u[0].id2 for u in updates], **{f: [u[1][k] for u in updates]
                                                      for k, f in enumerate(("n1", "n2", "t1", "t2"))})
    contacts = contacts.replace(**{f: jnp.where(changed, per_slot(v), getattr(contacts, f))
                                   for f, v in values.items()})
    return tuple(_unstack(bodies, 3)), contacts, begin.reshape(6), ended.reshape(6)
