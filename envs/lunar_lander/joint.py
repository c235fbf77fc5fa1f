"""Box2D 2.3's revolute joint (`b2RevoluteJoint`) between the hull (body A) and one leg (body B).

Both joints have a motor (speed +-0.3 rad/s, impulse capped at 40 N m * dt) and a limit. Box2D 2.3 solves an
active limit together with the point constraint as one 3x3 block, and clamps the accumulated limit impulse by
falling back to the 2x2 point block (the formulation Box2D 2.4 replaced). The limit state is not stored: it
follows from the sign of the accumulated limit impulse (>= 0 at the lower limit, <= 0 at the upper one), which
is exactly when Box2D keeps the impulse across steps.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np

from envs.lunar_lander import geometry as g
from envs.lunar_lander.body import HULL, LEG
from envs.lunar_lander.stored import store

_MA, _IA = HULL.inv_mass, HULL.inv_i
_MB, _IB = LEG.inv_mass, LEG.inv_i
_LCY = HULL.local_center[1]
_MOTOR_MASS = float(np.float32(1.0) / (np.float32(_IA) + np.float32(_IB)))


@chex.dataclass(frozen=True)
class Constraint:
    """Per-step data of one joint: lever arms rA, rB (m), the symmetric 3x3 mass matrix K and the limit state."""

    rax: jax.Array
    ray: jax.Array
    rbx: jax.Array
    rby: jax.Array
    k11: jax.Array
    k12: jax.Array
    k13: jax.Array
    k22: jax.Array
    k23: jax.Array
    k33: jax.Array
    lower: jax.Array
    upper: jax.Array


def _arms(k, cos_a, sin_a, cos_b, sin_b):
    bx, by = g.JOINT_ANCHOR_B[k]
    return sin_a * _LCY, -(cos_a * _LCY), cos_b * bx - sin_b * by, sin_b * bx + cos_b * by


def _solve22(a11, a12, a22, b1, b2):
    det = a11 * a22 - a12 * a12
    det = jnp.where(det != 0.0, 1.0 / jnp.where(det != 0.0, det, 1.0), 0.0)
    return det * (a22 * b1 - a12 * b2), det * (a11 * b2 - a12 * b1)


def prepare(k: int, hull_a, leg_a, impulses):
    """InitVelocityConstraints of joint k at the start-of-step angles.

    `impulses` = (px, py, lz, motor) carried from the last step; returns (constraint, impulses) with the limit
    impulse dropped when the limit state changed.
    """
    rax, ray, rbx, rby = _arms(k, jnp.cos(hull_a), jnp.sin(hull_a), jnp.cos(leg_a), jnp.sin(leg_a))
    q = leg_a - hull_a - g.JOINT_REFERENCE[k]
    lower, upper = q <= g.JOINT_LOWER[k], q >= g.JOINT_UPPER[k]
    upper = upper & ~lower
    px, py, lz, motor = impulses
    lz = jnp.where(lower, jnp.maximum(lz, 0.0), jnp.where(upper, jnp.minimum(lz, 0.0), 0.0))
    c = Constraint(
        rax=rax, ray=ray, rbx=rbx, rby=rby,
        k11=_MA + _MB + ray * ray * _IA + rby * rby * _IB,
        k12=-ray * rax * _IA - rby * rbx * _IB,
        k13=-ray * _IA - rby * _IB,
        k22=_MA + _MB + rax * rax * _IA + rbx * rbx * _IB,
        k23=rax * _IA + rbx * _IB,
        k33=jnp.full_like(rax, float(np.float32(_IA) + np.float32(_IB))),
        lower=lower, upper=upper,
    )
    return c, (px, py, lz, motor)


def warm_start(c: Constraint, impulses, hull_v, leg_v):
    """Applies the carried impulses; `hull_v`, `leg_v` are (vx, vy, w) tuples."""
    px, py, lz, motor = impulses
    (vax, vay, wa), (vbx, vby, wb) = hull_v, leg_v
    wa = wa - _IA * (g.cross(c.rax, c.ray, px, py) + motor + lz)
    wb = wb + _IB * (g.cross(c.rbx, c.rby, px, py) + motor + lz)
    return (vax - _MA * px, vay - _MA * py, wa), (vbx + _MB * px, vby + _MB * py, wb)


def solve_velocity(k: int, c: Constraint, impulses, hull_v, leg_v, one):
    """One velocity iteration: motor, then the limit+point 3x3 block (or the 2x2 point block if the limit is off).

    `one` is `stored.runtime_one`: the angular velocities after the motor and the block's impulse are stored.
    """
    px, py, lz, motor = impulses
    (vax, vay, wa), (vbx, vby, wb) = hull_v, leg_v

    old = motor
    motor = jnp.clip(old + (-_MOTOR_MASS * (wb - wa - g.JOINT_MOTOR_SPEED[k])),
                     -g.JOINT_MAX_MOTOR_IMPULSE, g.JOINT_MAX_MOTOR_IMPULSE)
    dm = motor - old
    wa, wb = store((wa - _IA * dm, wb + _IB * dm), one)

    c1x = ((vbx + (-wb * c.rby)) - vax) - (-wa * c.ray)
    c1y = ((vby + wb * c.rbx) - vay) - wa * c.rax
    c2 = wb - wa

    # 3x3 solve (b2Mat33::Solve33 by Cramer's rule) of K * impulse = -Cdot.
    e1, e2, e3 = (c.k11, c.k12, c.k13), (c.k12, c.k22, c.k23), (c.k13, c.k23, c.k33)

    def cross3(a, b):
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    def dot3(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    rhs = (c1x, c1y, c2)
    det = dot3(e1, cross3(e2, e3))
    det = jnp.where(det != 0.0, 1.0 / jnp.where(det != 0.0, det, 1.0), 0.0)
    ix = -(det * dot3(rhs, cross3(e2, e3)))
    iy = -(det * dot3(e1, cross3(rhs, e3)))
    iz = -(det * dot3(e1, cross3(e2, rhs)))

    clamp = jnp.where(c.lower, lz + iz < 0.0, lz + iz > 0.0)
    rx, ry = _solve22(c.k11, c.k12, c.k22, -c1x + lz * c.k13, -c1y + lz * c.k23)
    lim_x, lim_y = jnp.where(clamp, rx, ix), jnp.where(clamp, ry, iy)
    lim_z = jnp.where(clamp, -lz, iz)

    point_x, point_y = _solve22(c.k11, c.k12, c.k22, -c1x, -c1y)
    active = c.lower | c.upper
    dx, dy = jnp.where(active, lim_x, point_x), jnp.where(active, lim_y, point_y)
    dx, dy, dz = store((dx, dy, jnp.where(active, lim_z, 0.0)), one)

    vax, vay = vax - _MA * dx, vay - _MA * dy
    wa = wa - _IA * (g.cross(c.rax, c.ray, dx, dy) + dz)
    vbx, vby = vbx + _MB * dx, vby + _MB * dy
    wb = wb + _IB * (g.cross(c.rbx, c.rby, dx, dy) + dz)
    return (px + dx, py + dy, lz + dz, motor), (vax, vay, wa), (vbx, vby, wb)


def solve_position(k: int, c: Constraint, hull_p, leg_p):
    """One NGS position iteration (limit, then point); `*_p` are (x, y, a). Returns (hull_p, leg_p, ok)."""
    (xa, ya, aa), (xb, yb, ab) = hull_p, leg_p
    q = ab - aa - g.JOINT_REFERENCE[k]
    c_low = q - g.JOINT_LOWER[k]
    c_up = q - g.JOINT_UPPER[k]
    ang_err = jnp.where(c.lower, -c_low, jnp.where(c.upper, c_up, 0.0))
    corr = jnp.where(c.lower, jnp.clip(c_low + g.ANGULAR_SLOP, -g.MAX_ANGULAR_CORRECTION, 0.0),
                     jnp.clip(c_up - g.ANGULAR_SLOP, 0.0, g.MAX_ANGULAR_CORRECTION))
    limit_impulse = jnp.where(c.lower | c.upper, -_MOTOR_MASS * corr, 0.0)
    aa, ab = aa - _IA * limit_impulse, ab + _IB * limit_impulse

    rax, ray, rbx, rby = _arms(k, jnp.cos(aa), jnp.sin(aa), jnp.cos(ab), jnp.sin(ab))
    cx = ((xb + rbx) - xa) - rax
    cy = ((yb + rby) - ya) - ray
    pos_err = jnp.sqrt(cx * cx + cy * cy)
    k11 = _MA + _MB + _IA * ray * ray + _IB * rby * rby
    k12 = -_IA * rax * ray - _IB * rbx * rby
    k22 = _MA + _MB + _IA * rax * rax + _IB * rbx * rbx
    ix, iy = _solve22(k11, k12, k22, cx, cy)
    ix, iy = -ix, -iy
    xa, ya, aa = xa - _MA * ix, ya - _MA * iy, aa - _IA * g.cross(rax, ray, ix, iy)
    xb, yb, ab = xb + _MB * ix, yb + _MB * iy, ab + _IB * g.cross(rbx, rby, ix, iy)
    ok = (pos_err <= g.LINEAR_SLOP) & (ang_err <= g.ANGULAR_SLOP)
    return (xa, ya, aa), (xb, yb, ab), ok
