"""Box2D 2.3's continuous collision (`b2World::SolveTOI`) for one body against its two terrain-edge slots.

After the discrete solve a body may have passed into an edge it was not touching at the start of the step.
Box2D then finds the time of impact alpha in [0, 1) of the swept motion (centre and angle interpolated
linearly), moves the body back to it, re-evaluates the contact (which fires BeginContact: this is how a leg's
ground flag is often set in the very step it lands) and, if it touches, solves a sub-step of (1 - alpha) dt for
that body alone (joints are not part of a TOI island): position correction with the TOI Baumgarte factor, then
the velocity iterations without warm starting, then integration to the end of the step.

Simplifications (measured in benchmarks/results_lunar_lander.md): the separation function of b2TimeOfImpact is
replaced by the signed core distance between edge and polygon (the same function for the usual corner-on-face
approach), and each body has at most one TOI event per step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from envs.lunar_lander import contact_solver, geometry as g, stored
from envs.lunar_lander.body import Body, Shape, integrate, origin
from envs.lunar_lander.collision import collide_edge_polygon
from envs.lunar_lander.contacts import carried_impulses

TARGET = max(g.LINEAR_SLOP, 2 * g.POLYGON_RADIUS - 3 * g.LINEAR_SLOP)
TOLERANCE = 0.25 * g.LINEAR_SLOP
TOI_BAUMGARTE = 0.75
TOI_POSITION_ITERATIONS = 20
_ROOT_ITERATIONS = 50
_EPSILON = 1.1920929e-07


def _point_segment_sq(px, py, ax, ay, bx, by):
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey  # zero for the padding faces of a `ShapeData` polygon
    t = jnp.clip(((px - ax) * ex + (py - ay) * ey) / jnp.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    dx, dy = px - (ax + t * ex), py - (ay + t * ey)
    return dx * dx + dy * dy


def signed_distance(x, y, a, shape: Shape, v1, v2):
    """Distance (m) between the polygon's core at pose (x, y, a) and the edge v1-v2; negative when they overlap
    (then the largest separating-axis gap)."""
    cos, sin = jnp.cos(a), jnp.sin(a)
    ox, oy = origin(x, y, cos, sin, shape)
    vs = [(cos * vx - sin * vy + ox, sin * vx + cos * vy + oy) for vx, vy in shape.vertices]
    ns = [(cos * nx - sin * ny, sin * nx + cos * ny) for nx, ny in shape.normals]
    sat = -jnp.inf
    for (px, py), (nx, ny) in zip(vs, ns):
        gap = jnp.minimum(nx * (v1[0] - px) + ny * (v1[1] - py), nx * (v2[0] - px) + ny * (v2[1] - py))
        sat = jnp.maximum(sat, gap)
    ex, ey = v2[0] - v1[0], v2[1] - v1[1]
    inv = 1.0 / jnp.sqrt(ex * ex + ey * ey)
    enx, eny = ey * inv, -ex * inv
    below = above = jnp.inf
    for px, py in vs:
        s = enx * (px - v1[0]) + eny * (py - v1[1])
        below, above = jnp.minimum(below, s), jnp.minimum(above, -s)
    sat = jnp.maximum(sat, jnp.maximum(below, above))
    d2 = jnp.inf
    n = len(vs)
    for i, (px, py) in enumerate(vs):
        qx, qy = vs[(i + 1) % n]
        d2 = jnp.minimum(d2, _point_segment_sq(px, py, v1[0], v1[1], v2[0], v2[1]))
        d2 = jnp.minimum(d2, _point_segment_sq(v1[0], v1[1], px, py, qx, qy))
        d2 = jnp.minimum(d2, _point_segment_sq(v2[0], v2[1], px, py, qx, qy))
    return jnp.where(sat > 0.0, jnp.sqrt(d2), sat)


def _sweep(b0: Body, b1: Body, t):
    return (1.0 - t) * b0.x + t * b1.x, (1.0 - t) * b0.y + t * b1.y, (1.0 - t) * b0.a + t * b1.a


def _ends(b0: Body, b1: Body, shape: Shape, v1, v2):
    """Core distances at the start and end of the sweep, and b2TimeOfImpact's two cases that are not "no event":
    (s1, s2, touching at the start, crossing into the target during the step)."""
    s1, s2 = jax.vmap(lambda t: signed_distance(*_sweep(b0, b1, t), shape, v1, v2))(jnp.array([0.0, 1.0]))
    touching0 = (s1 > 0.0) & (s1 < TARGET + TOLERANCE)
    search = (s1 >= TARGET + TOLERANCE) & (s2 <= TARGET - TOLERANCE)
    return s1, s2, touching0, search


def may_hit(b0: Body, b1: Body, shape: Shape, v1, v2):
    """Whether the sweep from b0 to b1 can have a TOI event against edge v1-v2 (alpha < 1): the cheap test that
    lets the root finder and the sub-step run only for the few agents that need them."""
    _, _, touching0, search = _ends(b0, b1, shape, v1, v2)
    return touching0 | search


def time_of_impact(b0: Body, b1: Body, shape: Shape, v1, v2):
    """alpha in [0, 1) of the first approach to TARGET core distance, or 1.0 (none), as b2TimeOfImpact decides
    it: no event if the cores overlap at the start or stay near the target; otherwise its bisection/secant root
    finder, stopping within TOLERANCE of the target."""
    dist = lambda t: signed_distance(*_sweep(b0, b1, t), shape, v1, v2)  # noqa: E731
    s1, s2, touching0, search = _ends(b0, b1, shape, v1, v2)

    def cond(c):
        i, found, *_ = c
        return (i < _ROOT_ITERATIONS) & ~found

    def body(c):
        i, found, t_out, a1, a2, s1, s2 = c
        t = jnp.where(i % 2 == 1, a1 + (TARGET - s1) * (a2 - a1) / (s2 - s1), 0.5 * (a1 + a2))
        s = dist(t)
        hit = jnp.abs(s - TARGET) < TOLERANCE
        up = s > TARGET
        return (i + 1, hit, t, jnp.where(up, t, a1), jnp.where(up, a2, t), jnp.where(up, s, s1),
                jnp.where(up, s2, s))

    zero = jnp.zeros_like(s1)
    _, found, t, *_ = jax.lax.while_loop(cond, body, (jnp.int32(0), ~search, zero, zero, zero + 1.0, s1, s2))
    alpha = jnp.where(search & found, t, jnp.where(touching0, 0.0, 1.0))
    return jnp.where(alpha < 1.0 - 10.0 * _EPSILON, alpha, 1.0)


def _select(flag, a, b):
    return jax.tree.map(lambda p, q: jnp.where(flag, p, q), a, b)


def resolve(start: Body, end: Body, shape: Shape, slots, edges, velocity_iterations):
    """The TOI event (if any) of one body. `slots` holds the body's two contact slots after the discrete solve
    (Contacts fields of shape `[2]`), `edges` the two slots' ((x1, y1), (x2, y2)) edge ends.

    Returns (body, [(manifold, impulses, changed)] for the two slots, begin [2], end [2]).
    """
    stacked = jax.tree.map(lambda p, q: jnp.stack([p, q]), edges[0], edges[1])
    alphas = jax.vmap(lambda e: time_of_impact(start, end, shape, *e))(stacked)
    alphas = (alphas[0], alphas[1])
    first = alphas[1] <= alphas[0]  # ties: the higher edge, which Box2D lists first
    alpha = jnp.minimum(alphas[0], alphas[1])
    event = alpha < 1.0
    x = start.x + alpha * (end.x - start.x)
    y = start.y + alpha * (end.y - start.y)
    a = start.a + alpha * (end.a - start.a)
    cos, sin = jnp.cos(a), jnp.sin(a)
    ox, oy = origin(x, y, cos, sin, shape)
    both = jax.vmap(lambda e: collide_edge_polygon(*e, ox, oy, cos, sin, shape.vertices, shape.normals,
                                                   shape.centroid, shape.count))(stacked)
    ms = [jax.tree.map(lambda x: x[j], both) for j in range(2)]
    hit = jnp.where(first, ms[1].count, ms[0].count) > 0
    # The TOI contact is always re-evaluated; the body's other contact only when the TOI contact touches.
    changed = [event & (hit | (first == (j == 1))) for j in range(2)]
    imps = [carried_impulses(ms[j], slots, j) for j in range(2)]
    solve = event & hit
    island = [_select(changed[j], ms[j], ms[j].replace(count=jnp.zeros_like(ms[j].count))) for j in range(2)]
    order = (1, 0)  # solve the TOI contact first: swap when it is slot 0

    ordered = [_select(first, island[j], island[1 - j]) for j in order]

    def position_iteration(c):
        i, _, x, y, a = c
        min_sep = jnp.zeros_like(x)
        for m in ordered:
            x, y, a, sep = contact_solver.solve_position(m, x, y, a, shape, TOI_BAUMGARTE)
            min_sep = jnp.minimum(min_sep, sep)
        return i + 1, min_sep >= -1.5 * g.LINEAR_SLOP, x, y, a

    _, _, x, y, a = jax.lax.while_loop(lambda c: (c[0] < TOI_POSITION_ITERATIONS) & ~c[1], position_iteration,
                                       (jnp.int32(0), ~solve, x, y, a))
    cos, sin = jnp.cos(a), jnp.sin(a)
    cons = [contact_solver.prepare(m, x, y, cos, sin, shape)[0] for m in ordered]
    one = stored.runtime_one(velocity_iterations)

    def velocity_iteration(c):
        i, _, v, imp = c
        new_imp = []
        for con, im in zip(cons, imp):
            im, *v = contact_solver.solve_velocity(con, shape.friction, im, *v, shape, one)
            new_imp.append(im)
        same = jnp.bool_(True)
        for p, q in zip(jax.tree.leaves(new_imp), jax.tree.leaves(imp)):
            same = same & (p == q)
        return i + 1, same, tuple(v), tuple(new_imp)

    zero = jnp.zeros_like(x)
    # Iterations stop once an iteration changes nothing: every later one would repeat it exactly.
    _, _, (vx, vy, w), _ = jax.lax.while_loop(
        lambda c: (c[0] < velocity_iterations) & ~c[1], velocity_iteration,
        (jnp.int32(0), ~solve, (end.vx, end.vy, end.w), tuple((zero, zero, zero, zero) for _ in cons)))
    solved = integrate(Body(x=x, y=y, a=a, vx=vx, vy=vy, w=w), (1.0 - alpha) * g.DT)
    body = _select(solve, solved, end)
    before = [slots.count[j] > 0 for j in range(2)]
    after = [ms[j].count > 0 for j in range(2)]
    begin = jnp.stack([changed[j] & after[j] & ~before[j] for j in range(2)])
    ended = jnp.stack([changed[j] & before[j] & ~after[j] for j in range(2)])
    return body, [(ms[j], imps[j], changed[j]) for j in range(2)], begin, ended
