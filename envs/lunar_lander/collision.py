"""Box2D 2.3's edge-versus-polygon manifold (`b2CollideEdgeAndPolygon`, the b2EPCollider without adjacency).

Every value is a float32/int32 scalar (a `[pop]` array under `vmap`); loops over the polygon's 4 or 6 vertices are
unrolled at trace time, and "pick vertex i" is a chain of `where`s rather than a gather.

The edge belongs to the static terrain body, whose transform is the identity, so the edge frame is the world frame.
Contact feature ids are packed like Box2D's `b2ContactFeature.key` (indexA | indexB << 8 | typeA << 16 |
typeB << 24, type 0 = vertex, 1 = face) so that warm starting matches points exactly as Box2D does.

`collide_edge_polygon` finds the separations and picks the reference face as b2EPCollider does; the two cases,
the edge's face (`_edge_face`) and a polygon face (`_polygon_face`), are both built and one is selected per agent
with `where`; `_clipped` clips the incident segment to it and keeps the manifold points.
"""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp

from envs.lunar_lander.geometry import POLYGON_RADIUS

_RADIUS = 2.0 * POLYGON_RADIUS  # both skins
_VERTEX, _FACE = 0, 1


@chex.dataclass(frozen=True)
class Manifold:
    """One edge-polygon manifold, as Box2D stores it.

    count: int32, 0..2 points. face_a: bool, True when the edge is the reference face (b2Manifold::e_faceA), else
    the polygon face is (e_faceB). normal, point: the reference face's normal and first vertex, in the edge (world)
    frame for face A and in the polygon's body frame for face B. p1, p2: the points, in the polygon's body frame for
    face A and in the edge frame for face B. id1, id2: int32 feature keys.
    """

    count: jax.Array
    face_a: jax.Array
    nx: jax.Array
    ny: jax.Array
    px: jax.Array
    py: jax.Array
    p1x: jax.Array
    p1y: jax.Array
    p2x: jax.Array
    p2y: jax.Array
    id1: jax.Array
    id2: jax.Array


# The canonical manifold without points (its other fields mean nothing while count == 0).
EMPTY = Manifold(count=0, face_a=False, nx=0.0, ny=0.0, px=0.0, py=0.0, p1x=0.0, p1y=0.0, p2x=0.0, p2y=0.0,
                 id1=-1, id2=-1)


def _key(index_a, index_b, type_a, type_b):
    return index_a + index_b * 256 + type_a * 65536 + type_b * 16777216


def _pick(index, values):
    """values[index] for a traced int `index` over a short Python list of scalars (a `where` chain)."""
    out = values[0]
    for i in range(1, len(values)):
        out = jnp.where(index == i, values[i], out)
    return out


def _clip(v0, v1, id0, id1, nx, ny, offset, vertex_index_a):
    """b2ClipSegmentToLine: keeps the part of segment v0-v1 behind the plane n.v = offset.

    Points and ids are tuples ((x, y), (index_a, index_b, type_a, type_b)). Returns (count, out0, out1, id0, id1).
    """
    d0 = nx * v0[0] + ny * v0[1] - offset
    d1 = nx * v1[0] + ny * v1[1] - offset
    in0, in1 = d0 <= 0.0, d1 <= 0.0
    cross = d0 * d1 < 0.0
    count = in0.astype(jnp.int32) + in1.astype(jnp.int32) + cross.astype(jnp.int32)
    t = d0 / jnp.where(cross, d0 - d1, 1.0)
    ix = v0[0] + t * (v1[0] - v0[0])
    iy = v0[1] + t * (v1[1] - v0[1])
    id_cut = (vertex_index_a, id0[1], _VERTEX, _FACE)
    first = tuple(jnp.where(in0, a, b) for a, b in zip(v0, v1))
    first_id = tuple(jnp.where(in0, a, b) for a, b in zip(id0, id1))
    both = in0 & in1
    second = (jnp.where(both, v1[0], ix), jnp.where(both, v1[1], iy))
    second_id = tuple(jnp.where(both, a, b) for a, b in zip(id1, id_cut))
    return count, first, second, first_id, second_id


class _Reference(NamedTuple):
    """One choice of reference face for the clipping (world frame unless said otherwise).

    incident: the incident segment's two ends; ids: their feature ids as (index_a, index_b, type_a, type_b);
    face: the reference face's two ends; normal: its outward normal; indices: the reference vertices' indices (the
    cut feature of a clipped point); plane: (nx, ny, px, py) as the Manifold stores the face (edge frame for the
    edge, the polygon's body frame for a polygon face).
    """

    incident: tuple
    ids: tuple
    face: tuple
    normal: tuple
    indices: tuple
    plane: tuple


def _edge_face(v1, v2, front, nx, ny, vs, ns, count) -> _Reference:
    """The edge as reference face (b2Manifold::e_faceA), seen from the polygon's side (`front`, normal (nx, ny));
    the incident face is the polygon face most anti-parallel to the edge normal."""
    best, best_value = jnp.int32(0), nx * ns[0][0] + ny * ns[0][1]
    for i in range(1, len(vs)):
        value = jnp.where(i < count, nx * ns[i][0] + ny * ns[i][1], jnp.inf)
        best = jnp.where(value < best_value, i, best)
        best_value = jnp.minimum(value, best_value)
    i2 = jnp.where(best + 1 < count, best + 1, 0)
    xs, ys = [v[0] for v in vs], [v[1] for v in vs]
    rv1 = tuple(jnp.where(front, a, b) for a, b in zip(v1, v2))
    rv2 = tuple(jnp.where(front, b, a) for a, b in zip(v1, v2))
    return _Reference(incident=((_pick(best, xs), _pick(best, ys)), (_pick(i2, xs), _pick(i2, ys))),
                      ids=((0, best, _FACE, _VERTEX), (0, i2, _FACE, _VERTEX)), face=(rv1, rv2), normal=(nx, ny),
                      indices=(jnp.where(front, 0, 1), jnp.where(front, 1, 0)), plane=(nx, ny) + rv1)


def _polygon_face(v1, v2, index, vs, ns, vertices, normals, count) -> _Reference:
    """Polygon face `index` as reference face (b2Manifold::e_faceB); the incident segment is the edge itself."""
    j2 = jnp.where(index + 1 < count, index + 1, 0)
    xs, ys = [v[0] for v in vs], [v[1] for v in vs]
    plane = tuple(_pick(index, [p[k] for p in normals]) for k in range(2)) + tuple(
        _pick(index, [p[k] for p in vertices]) for k in range(2))
    return _Reference(incident=(v1, v2), ids=((0, index, _VERTEX, _FACE), (0, index, _VERTEX, _FACE)),
                      face=((_pick(index, xs), _pick(index, ys)), (_pick(j2, xs), _pick(j2, ys))),
                      normal=(_pick(index, [m[0] for m in ns]), _pick(index, [m[1] for m in ns])),
                      indices=(index, j2), plane=plane)


def collide_edge_polygon(v1, v2, px, py, cos, sin, vertices, normals, centroid, count=None) -> Manifold:
    """The manifold between edge v1->v2 (world points) and a polygon with body origin (px, py) and rotation
    (cos, sin); `vertices`, `normals`, `centroid` in the body frame. `count` (traced int) is the true vertex
    count of a padded polygon (`body.ShapeData`); None means all vertices are real."""
    count = len(vertices) if count is None else count
    vs = [(cos * x - sin * y + px, sin * x + cos * y + py) for x, y in vertices]
    ns = [(cos * x - sin * y, sin * x + cos * y) for x, y in normals]
    cx = cos * centroid[0] - sin * centroid[1] + px
    cy = sin * centroid[0] + cos * centroid[1] + py

    ex, ey = v2[0] - v1[0], v2[1] - v1[1]
    inv_len = 1.0 / jnp.sqrt(ex * ex + ey * ey)
    ex, ey = ex * inv_len, ey * inv_len
    n1x, n1y = ey, -ex
    front = n1x * (cx - v1[0]) + n1y * (cy - v1[1]) >= 0.0
    nx, ny = jnp.where(front, n1x, -n1x), jnp.where(front, n1y, -n1y)

    edge_sep = jnp.inf
    for x, y in vs:
        edge_sep = jnp.minimum(edge_sep, nx * (x - v1[0]) + ny * (y - v1[1]))

    poly_sep, poly_index, separated = -jnp.inf, jnp.int32(0), edge_sep > _RADIUS
    for i, ((x, y), (mx, my)) in enumerate(zip(vs, ns)):
        s = jnp.minimum(-mx * (x - v1[0]) - my * (y - v1[1]), -mx * (x - v2[0]) - my * (y - v2[1]))
        s = jnp.where(i < count, s, -jnp.inf)
        separated = separated | (s > _RADIUS)
        better = s > poly_sep
        poly_index = jnp.where(better, i, poly_index)
        poly_sep = jnp.where(better, s, poly_sep)
    face_a = ~(poly_sep > 0.98 * edge_sep + 0.001)

    ref = jax.tree.map(lambda a, b: jnp.where(face_a, a, b), _edge_face(v1, v2, front, nx, ny, vs, ns, count),
                       _polygon_face(v1, v2, poly_index, vs, ns, vertices, normals, count))
    return _clipped(ref, face_a, ~separated, px, py, cos, sin)


def _clipped(ref: _Reference, face_a, touching, px, py, cos, sin) -> Manifold:
    """The incident segment clipped to the reference face's side planes, points within reach of the face kept
    (none unless `touching`, the shapes' skins not separated)."""
    (rv1, rv2), (rnx, rny) = ref.face, ref.normal
    s1x, s1y = rny, -rnx
    off1 = s1x * rv1[0] + s1y * rv1[1]
    off2 = -s1x * rv2[0] - s1y * rv2[1]
    c1, p0, p1, q0, q1 = _clip(*ref.incident, *ref.ids, s1x, s1y, off1, ref.indices[0])
    c2, p0, p1, q0, q1 = _clip(p0, p1, q0, q1, -s1x, -s1y, off2, ref.indices[1])
    valid = touching & (c1 >= 2) & (c2 >= 2)

    keep0 = valid & (rnx * (p0[0] - rv1[0]) + rny * (p0[1] - rv1[1]) <= _RADIUS)
    keep1 = valid & (rnx * (p1[0] - rv1[0]) + rny * (p1[1] - rv1[1]) <= _RADIUS)

    def to_local(p):
        dx, dy = p[0] - px, p[1] - py
        lx, ly = cos * dx + sin * dy, -sin * dx + cos * dy
        return jnp.where(face_a, lx, p[0]), jnp.where(face_a, ly, p[1])

    def key(q):
        face_key = _key(q[0], q[1], q[2], q[3])
        swapped = _key(q[1], q[0], q[3], q[2])
        return jnp.where(face_a, face_key, swapped).astype(jnp.int32)

    l0, l1 = to_local(p0), to_local(p1)
    k0, k1 = key(q0), key(q1)
    # Box2D compacts the kept points: if only the second survives it becomes point 1.
    first = lambda a, b: jnp.where(keep0, a, b)  # noqa: E731
    nx, ny, ppx, ppy = ref.plane
    return Manifold(
        count=keep0.astype(jnp.int32) + keep1.astype(jnp.int32),
        face_a=face_a,
        nx=nx, ny=ny, px=ppx, py=ppy,
        p1x=first(l0[0], l1[0]), p1y=first(l0[1], l1[1]),
        p2x=l1[0], p2y=l1[1],
        id1=first(k0, k1), id2=k1,
    )
