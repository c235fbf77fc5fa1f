"""Box2D 2.3's contact solver (`b2ContactSolver`) for one polygon body resting on a static edge.

The edge's body is static (zero inverse mass, identity transform), so every term of body A vanishes exactly and
only body B's velocities and positions move; the float32 arithmetic is otherwise Box2D's, in Box2D's order.
A slot with `count == 0` is inert: its masses are zero, so every impulse it computes is zero.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from envs.lunar_lander import geometry as g
from envs.lunar_lander.body import Shape, origin
from envs.lunar_lander.collision import Manifold
from envs.lunar_lander.stored import store

_R = g.POLYGON_RADIUS


@chex.dataclass(frozen=True)
class Constraint:
    """Per-step velocity data of one contact slot (b2ContactVelocityConstraint, body B only).

    nx, ny: world normal from the edge into the body. r1*, r2*: contact points relative to the centre of mass (m).
    nm*, tm*: normal / tangent effective masses (zero for unused points). block: use the 2-point LCP; k11, k12,
    k22 its matrix, i11, i12, i22 the inverse.
    """

    nx: jax.Array
    ny: jax.Array
    r1x: jax.Array
    r1y: jax.Array
    r2x: jax.Array
    r2y: jax.Array
    nm1: jax.Array
    nm2: jax.Array
    tm1: jax.Array
    tm2: jax.Array
    block: jax.Array
    k11: jax.Array
    k12: jax.Array
    k22: jax.Array
    i11: jax.Array
    i12: jax.Array
    i22: jax.Array


def _reference_face(m: Manifold, cos, sin, ox, oy):
    """The manifold's reference face in the world frame at body pose (origin (ox, oy), rotation (cos, sin)): its
    normal (nx, ny) and point (m). A polygon face (face B) is stored in the body frame, the edge's in the world's."""
    fx, fy = cos * m.nx - sin * m.ny, sin * m.nx + cos * m.ny
    nx, ny = jnp.where(m.face_a, m.nx, fx), jnp.where(m.face_a, m.ny, fy)
    plane_x = jnp.where(m.face_a, m.px, cos * m.px - sin * m.py + ox)
    plane_y = jnp.where(m.face_a, m.py, sin * m.px + cos * m.py + oy)
    return nx, ny, plane_x, plane_y


def _clip_point(m: Manifold, lx, ly, cos, sin, ox, oy):
    """Manifold point (lx, ly) in the world frame (m): stored in the body frame for face A, the world's for B."""
    return jnp.where(m.face_a, cos * lx - sin * ly + ox, lx), jnp.where(m.face_a, sin * lx + cos * ly + oy, ly)


def prepare(m: Manifold, x, y, cos, sin, shape: Shape) -> tuple[Constraint, jax.Array, jax.Array]:
    """World manifold and effective masses at the start-of-step pose (InitializeVelocityConstraints).

    Returns the constraint and the velocity solver's masks of points 1 and 2 (a badly conditioned 2-point manifold
    is solved as 1 point, as Box2D does).
    """
    ox, oy = origin(x, y, cos, sin, shape)
    nx, ny, plane_x, plane_y = _reference_face(m, cos, sin, ox, oy)

    def world_point(lx, ly):
        clip_x, clip_y = _clip_point(m, lx, ly, cos, sin, ox, oy)
        depth = _R - ((clip_x - plane_x) * nx + (clip_y - plane_y) * ny)
        ax, ay = clip_x + depth * nx, clip_y + depth * ny  # on the reference face's skin
        bx, by = clip_x - _R * nx, clip_y - _R * ny  # on the incident shape's skin
        return 0.5 * (ax + bx), 0.5 * (ay + by)

    w1, w2 = world_point(m.p1x, m.p1y), world_point(m.p2x, m.p2y)
    nx, ny = jnp.where(m.face_a, nx, -nx), jnp.where(m.face_a, ny, -ny)
    r1x, r1y, r2x, r2y = w1[0] - x, w1[1] - y, w2[0] - x, w2[1] - y
    mb, ib = shape.inv_mass, shape.inv_i
    rn1, rn2 = g.cross(r1x, r1y, nx, ny), g.cross(r2x, r2y, nx, ny)
    rt1, rt2 = g.cross(r1x, r1y, ny, -nx), g.cross(r2x, r2y, ny, -nx)
    k11 = mb + ib * rn1 * rn1
    k22 = mb + ib * rn2 * rn2
    k12 = mb + ib * rn1 * rn2
    two = m.count == 2
    block = two & (k11 * k11 < g.BLOCK_SOLVER_MAX_CONDITION * (k11 * k22 - k12 * k12))
    det = k11 * k22 - k12 * k12
    det = jnp.where(det != 0.0, 1.0 / jnp.where(det != 0.0, det, 1.0), 0.0)
    on1 = m.count >= 1
    on2 = block
    zero = jnp.zeros_like(k11)
    c = Constraint(
        nx=nx, ny=ny, r1x=r1x, r1y=r1y, r2x=r2x, r2y=r2y,
        nm1=jnp.where(on1, 1.0 / k11, zero), nm2=jnp.where(on2, 1.0 / k22, zero),
        tm1=jnp.where(on1, 1.0 / (mb + ib * rt1 * rt1), zero), tm2=jnp.where(on2, 1.0 / (mb + ib * rt2 * rt2), zero),
        block=block, k11=k11, k12=k12, k22=k22, i11=det * k22, i12=-det * k12, i22=det * k11,
    )
    return c, on1, on2


def warm_start(c: Constraint, on1, on2, imp, vx, vy, w, shape: Shape):
    """Applies the carried-over impulses `imp = (n1, n2, t1, t2)` of the velocity solver's points."""
    n1, n2, t1, t2 = (jnp.where(on1, imp[0], 0.0), jnp.where(on2, imp[1], 0.0),
                      jnp.where(on1, imp[2], 0.0), jnp.where(on2, imp[3], 0.0))
    for n, t, rx, ry in ((n1, t1, c.r1x, c.r1y), (n2, t2, c.r2x, c.r2y)):
        px, py = n * c.nx + t * c.ny, n * c.ny - t * c.nx
        w = w + shape.inv_i * g.cross(rx, ry, px, py)
        vx, vy = vx + shape.inv_mass * px, vy + shape.inv_mass * py
    return vx, vy, w


def _apply(vx, vy, w, px, py, rx, ry, shape):
    return vx + shape.inv_mass * px, vy + shape.inv_mass * py, w + shape.inv_i * g.cross(rx, ry, px, py)


def solve_velocity(c: Constraint, friction: float, imp, vx, vy, w, shape: Shape, one):
    """One velocity iteration of one contact slot: friction per point, then the normal (1-point or block LCP).

    `one` is `stored.runtime_one`: the velocities after each friction impulse and the new normal impulses are
    stored.
    """
    n1, n2, t1, t2 = imp
    tx, ty = c.ny, -c.nx
    new_t = []
    for tm, t, n, rx, ry in ((c.tm1, t1, n1, c.r1x, c.r1y), (c.tm2, t2, n2, c.r2x, c.r2y)):
        vt = (vx - w * ry) * tx + (vy + w * rx) * ty
        max_f = friction * n
        t_new = jnp.where(tm != 0.0, jnp.clip(t + tm * (-vt), -max_f, max_f), t)
        lam = t_new - t
        vx, vy, w = store(_apply(vx, vy, w, lam * tx, lam * ty, rx, ry, shape), one)
        new_t.append(t_new)
    t1, t2 = new_t

    vn1 = (vx - w * c.r1y) * c.nx + (vy + w * c.r1x) * c.ny
    vn2 = (vx - w * c.r2y) * c.nx + (vy + w * c.r2x) * c.ny

    # One point.
    single = jnp.maximum(n1 + (-c.nm1 * vn1), 0.0)

    # Two points: Box2D's total enumeration of the 2x2 LCP on the accumulated impulses (n1, n2).
    b1 = vn1 - (c.k11 * n1 + c.k12 * n2)
    b2 = vn2 - (c.k12 * n1 + c.k22 * n2)
    x1 = -(c.i11 * b1 + c.i12 * b2)
    x2 = -(c.i12 * b1 + c.i22 * b2)
    ok1 = (x1 >= 0.0) & (x2 >= 0.0)
    y1 = -c.nm1 * b1
    ok2 = (y1 >= 0.0) & (c.k12 * y1 + b2 >= 0.0)
    z2 = -c.nm2 * b2
    ok3 = (z2 >= 0.0) & (c.k12 * z2 + b1 >= 0.0)
    ok4 = (b1 >= 0.0) & (b2 >= 0.0)
    bx1 = jnp.where(ok1, x1, jnp.where(ok2, y1, jnp.where(ok3 | ok4, 0.0, n1)))
    bx2 = jnp.where(ok1, x2, jnp.where(ok2, 0.0, jnp.where(ok3, z2, jnp.where(ok4, 0.0, n2))))

    new1, new2 = store((jnp.where(c.block, bx1, jnp.where(c.nm1 != 0.0, single, n1)), jnp.where(c.block, bx2, n2)),
                       one)
    d1, d2 = new1 - n1, new2 - n2
    p1x, p1y, p2x, p2y = d1 * c.nx, d1 * c.ny, d2 * c.nx, d2 * c.ny
    vx = vx + shape.inv_mass * (p1x + p2x)
    vy = vy + shape.inv_mass * (p1y + p2y)
    w = w + shape.inv_i * (g.cross(c.r1x, c.r1y, p1x, p1y) + g.cross(c.r2x, c.r2y, p2x, p2y))
    return (new1, new2, t1, t2), vx, vy, w


def solve_position(m: Manifold, x, y, a, shape: Shape, baumgarte: float = g.BAUMGARTE):
    """One NGS position pass over the manifold's points; returns (x, y, a, min_separation). The TOI sub-step
    uses a stiffer `baumgarte`."""
    min_sep = jnp.zeros_like(x)
    for j, (lx, ly) in enumerate(((m.p1x, m.p1y), (m.p2x, m.p2y))):
        cos, sin = jnp.cos(a), jnp.sin(a)
        ox, oy = origin(x, y, cos, sin, shape)
        nx, ny, plane_x, plane_y = _reference_face(m, cos, sin, ox, oy)
        clip_x, clip_y = _clip_point(m, lx, ly, cos, sin, ox, oy)
        sep = (clip_x - plane_x) * nx + (clip_y - plane_y) * ny - _R - _R
        nx, ny = jnp.where(m.face_a, nx, -nx), jnp.where(m.face_a, ny, -ny)
        rx, ry = clip_x - x, clip_y - y
        cc = jnp.clip(baumgarte * (sep + g.LINEAR_SLOP), -g.MAX_LINEAR_CORRECTION, 0.0)
        rn = g.cross(rx, ry, nx, ny)
        k = shape.inv_mass + shape.inv_i * rn * rn
        impulse = -cc / k
        on = m.count > j
        px, py = impulse * nx, impulse * ny
        x = jnp.where(on, x + shape.inv_mass * px, x)
        y = jnp.where(on, y + shape.inv_mass * py, y)
        a = jnp.where(on, a + shape.inv_i * g.cross(rx, ry, px, py), a)
        min_sep = jnp.where(on, jnp.minimum(min_sep, sep), min_sep)
    return x, y, a, min_sep
