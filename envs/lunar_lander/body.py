"""Rigid bodies of the lander as structure-of-arrays scalars: the hull and the two legs.

Each field is a float32 scalar per agent (`[pop]` under `vmap`). Positions are centres of mass, as in Box2D's
sweep; `origin` gives the body origin (what `b2Body::GetPosition` returns). `integrate` is Box2D's clamped position
integration, shared by the island solve (`solver`) and the TOI sub-step (`toi`).
"""

from __future__ import annotations

import dataclasses

import chex
import jax
import jax.numpy as jnp

from envs.lunar_lander import geometry as g


@chex.dataclass(frozen=True)
class Body:
    """x, y: centre of mass (m); a: angle (rad); vx, vy: centre-of-mass velocity (m/s); w: angular velocity."""

    x: jax.Array
    y: jax.Array
    a: jax.Array
    vx: jax.Array
    vy: jax.Array
    w: jax.Array


@dataclasses.dataclass(frozen=True)
class Shape:
    """Static (Python) description of one body: mass properties and polygon."""

    inv_mass: float
    inv_i: float
    local_center: tuple
    vertices: tuple
    normals: tuple
    centroid: tuple
    friction: float

    @property
    def count(self) -> int:
        """Vertices of the polygon."""
        return len(self.vertices)


@chex.dataclass(frozen=True)
class ShapeData:
    """A `Shape` as float32 arrays padded to 6 vertices, so one traced function can serve hull and legs
    (`jax.vmap` over bodies). The padding repeats vertex 0 and the last normal; `count` is the true count."""

    inv_mass: jax.Array
    inv_i: jax.Array
    local_center: tuple
    vertices: tuple
    normals: tuple
    centroid: tuple
    friction: jax.Array
    count: jax.Array


def shape_data(shapes) -> ShapeData:
    """Stacks Python `Shape`s into a `ShapeData` with a leading axis of len(shapes)."""
    f = lambda xs: jnp.array(xs, jnp.float32)  # noqa: E731
    verts = [tuple(s.vertices) + (s.vertices[0],) * (6 - len(s.vertices)) for s in shapes]
    norms = [tuple(s.normals) + (s.normals[-1],) * (6 - len(s.normals)) for s in shapes]
    pairs = lambda rows: tuple((f([r[i][0] for r in rows]), f([r[i][1] for r in rows])) for i in range(6))  # noqa
    return ShapeData(
        inv_mass=f([s.inv_mass for s in shapes]), inv_i=f([s.inv_i for s in shapes]),
        local_center=(f([s.local_center[0] for s in shapes]), f([s.local_center[1] for s in shapes])),
        vertices=pairs(verts), normals=pairs(norms),
        centroid=(f([s.centroid[0] for s in shapes]), f([s.centroid[1] for s in shapes])),
        friction=f([s.friction for s in shapes]),
        count=jnp.array([len(s.vertices) for s in shapes], jnp.int32),
    )


HULL = Shape(inv_mass=g.HULL_INV_MASS, inv_i=g.HULL_INV_I, local_center=g.HULL_LOCAL_CENTER,
             vertices=g.HULL_VERTICES, normals=g.HULL_NORMALS, centroid=g.HULL_CENTROID,
             friction=g.HULL_FRICTION)
LEG = Shape(inv_mass=g.LEG_INV_MASS, inv_i=g.LEG_INV_I, local_center=(0.0, 0.0), vertices=g.LEG_VERTICES,
            normals=g.LEG_NORMALS, centroid=g.LEG_CENTROID, friction=g.LEG_FRICTION)
SHAPES = (HULL, LEG, LEG)  # body order: hull, legs[0], legs[1]


def origin(x, y, cos, sin, shape: Shape):
    """Body origin from the centre of mass: p = c - R(a) * local_center, in Box2D's operation order."""
    lx, ly = shape.local_center
    if isinstance(lx, float) and lx == 0.0 and ly == 0.0:
        return x, y
    return x - (cos * lx - sin * ly), y - (sin * lx + cos * ly)


def integrate(body: Body, h) -> Body:
    """Box2D's position integration over `h` seconds: the velocities clamped so that one step moves the body at
    most `MAX_TRANSLATION` (m) and turns it at most `MAX_ROTATION` (rad), then x += h v. Returns the moved body
    with its clamped velocities."""
    vx, vy, w = body.vx, body.vy, body.w
    tx, ty = h * vx, h * vy
    t2 = tx * tx + ty * ty
    big = t2 > g.MAX_TRANSLATION ** 2
    ratio = g.MAX_TRANSLATION / jnp.sqrt(jnp.where(big, t2, 1.0))
    vx, vy = jnp.where(big, vx * ratio, vx), jnp.where(big, vy * ratio, vy)
    r = h * w
    w = jnp.where(r * r > g.MAX_ROTATION ** 2, w * (g.MAX_ROTATION / jnp.abs(r)), w)
    return Body(x=body.x + h * vx, y=body.y + h * vy, a=body.a + h * w, vx=vx, vy=vy, w=w)
