"""The lander's contacts with the terrain: the slots carried between steps and Box2D's Collide for them.

Each body keeps two contact slots, for the two terrain edges under its x-range (edges are 2 m wide and a body is
< 1.3 m wide, so no other edge can be within the 0.02 m contact distance). The baseline edge at y = 0 lies under
the terrain and is left out. `collide` is the first part of `b2World::Step` (b2ContactManager::Collide, with
b2Contact::Update for each slot): manifolds at the start-of-step poses, warm-start impulses carried over by
feature id (`carried_impulses`, also used by the TOI's re-evaluated contacts), and begin/end events.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from envs import sparse
from envs.lunar_lander.body import SHAPES, Body, origin, shape_data
from envs.lunar_lander.collision import EMPTY, Manifold, collide_edge_polygon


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
    """Contact slots with no contact in any of them."""
    i = jnp.full((6,), -1, jnp.int32)
    z = jnp.zeros((6,), jnp.float32)
    return Contacts(edge=i, count=jnp.zeros((6,), jnp.int32), id1=i, id2=i, n1=z, n2=z, t1=z, t2=z)


def carried_impulses(m: Manifold, old: Contacts, r):
    """Warm starting as b2Contact::Update does it: the impulses (n1, n2, t1, t2) (N s) that the points of the new
    manifold `m` take over from old slot `r`, point by point by feature id (0 for a point without a match).

    `old`'s fields are indexed by `r`: the 6 slots in `collide`, one body's 2 slots in the TOI's re-evaluation.
    """
    out = []
    for key, on in ((m.id1, m.count >= 1), (m.id2, m.count >= 2)):
        hit1 = on & (old.count[r] >= 1) & (old.id1[r] == key)
        hit2 = on & (old.count[r] >= 2) & (old.id2[r] == key) & ~hit1
        out.append((jnp.where(hit1, old.n1[r], jnp.where(hit2, old.n2[r], 0.0)),
                    jnp.where(hit1, old.t1[r], jnp.where(hit2, old.t2[r], 0.0))))
    return out[0][0], out[1][0], out[0][1], out[1][1]


def _edge_x(e):
    return 2.0 * e.astype(jnp.float32)


def _edge_ends(e, terrain_y):
    return (_edge_x(e), terrain_y[e]), (_edge_x(e + 1), terrain_y[e + 1])


def slot_edges(contacts: Contacts, terrain_y):
    """The two slots' ((x1, y1), (x2, y2)) edge ends (m) per body, each leaf `[3]`."""
    edges = jax.tree.map(lambda x: x.reshape(3, 2), _edge_ends(contacts.edge, terrain_y))
    return tuple(jax.tree.map(lambda x: x[:, j], edges) for j in range(2))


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


def _ground_under(k, terrain_y):
    """The highest terrain (m) of edges k and k + 1."""
    return jnp.maximum(jnp.maximum(terrain_y[k], terrain_y[k + 1]), terrain_y[k + 2])


def clearance(bodies, terrain_y):
    """float32 m: how far the lowest vertex of the lowest of `bodies` is above the highest terrain under it. Only
    bodies near the ground pay for manifolds, solver contacts and continuous collision."""
    heights = []
    for body, shape in zip(bodies, SHAPES):
        k, _, _, ymin = _first_edge(body, jnp.cos(body.a), jnp.sin(body.a), shape)
        heights.append(ymin - _ground_under(k, terrain_y))
    return jnp.min(jnp.stack(heights))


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
        near.append(ymin < _ground_under(k, terrain_y) + _NEAR)
        for j in range(2):
            poses.append((ox, oy, cos, sin))
            edges.append(k + j)
    ends = _edge_ends(jnp.stack(edges), terrain_y)
    stacked = tuple(jnp.stack([p[i] for p in poses]) for i in range(4))
    # Most agents fly well above the ground: only those near it pay for the manifolds, also when batched.
    by_slot = _no_manifolds() if airborne else sparse.branch(
        jnp.any(jnp.stack(near)), lambda ops: _manifolds(*ops), lambda ops: _no_manifolds(), (ends, stacked),
        width=0.25, below=sparse.ONE_PASS_BELOW)
    manifolds = [jax.tree.map(lambda x: x[s], by_slot) for s in range(6)]

    impulses, begin, touching_new = [], [], []
    for s, (m, e) in enumerate(zip(manifolds, edges)):
        b = s // 2
        imp = (jnp.float32(0.0),) * 4
        was = jnp.bool_(False)
        for r in (2 * b, 2 * b + 1):
            match = old.edge[r] == e
            was = was | (match & (old.count[r] > 0))
            imp = tuple(total + jnp.where(match, v, 0.0) for total, v in zip(imp, carried_impulses(m, old, r)))
        impulses.append(imp)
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
        **{f: jnp.stack([imp[i] for imp in impulses]) for i, f in enumerate(("n1", "n2", "t1", "t2"))},
    )
    return manifolds, carried, jnp.stack(begin), jnp.stack(end)
