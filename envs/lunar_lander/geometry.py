"""The fixed scene of LunarLander-v3 as Box2D 2.3 (pybox2d 2.3.10) stores it, plus Box2D's solver constants.

All lengths in metres, angles in radians, masses in kg. Values are the float32 numbers Box2D computes from
Gymnasium's pixel constants (read back from pybox2d once and written here, so `envs` needs no Box2D at run time).
Vertices and normals are in body frames, counter-clockwise, in the order Box2D re-sorts them.
"""

from __future__ import annotations

import math

import numpy as np


def cross(ax, ay, bx, by):
    """The 2-D cross product a x b (a scalar), on scalars or arrays."""
    return ax * by - ay * bx


def _f32(x: float) -> float:
    """A Python float holding exactly the float32 value Box2D stores for `x`."""
    return float(np.float32(x))


SCALE = 30.0
FPS = 50
DT = _f32(1.0 / FPS)
INV_DT = _f32(1.0 / _f32(1.0 / FPS))
W = 600 / SCALE
H = 400 / SCALE
CHUNKS = 11
HELIPAD_Y = H / 4
LEG_DOWN = 18 / SCALE

# b2Settings.h
LINEAR_SLOP = 0.005
ANGULAR_SLOP = _f32(2.0 / 180.0 * math.pi)
POLYGON_RADIUS = _f32(2.0 * 0.005)
MAX_LINEAR_CORRECTION = 0.2
MAX_ANGULAR_CORRECTION = _f32(8.0 / 180.0 * math.pi)
BAUMGARTE = 0.2
MAX_TRANSLATION = 2.0
MAX_ROTATION = _f32(0.5 * math.pi)
BLOCK_SOLVER_MAX_CONDITION = 1000.0

# Hull: one 6-gon of density 5. Its centre of mass is above the body origin; the solver uses the central inertia.
HULL_VERTICES = tuple((_f32(x), _f32(y)) for x, y in (
    (17 / 30, -10 / 30), (17 / 30, 0.0), (14 / 30, 17 / 30), (-14 / 30, 17 / 30), (-17 / 30, 0.0),
    (-17 / 30, -10 / 30)))
HULL_NORMALS = ((1.0, 0.0), (_f32(0.9847835898399353), _f32(0.17378532886505127)), (0.0, 1.0),
                (_f32(-0.9847835898399353), _f32(0.17378532886505127)), (-1.0, 0.0), (0.0, -1.0))
HULL_CENTROID = (_f32(3.867083098185731e-09), _f32(0.10130717605352402))  # used only by the collision's side test
HULL_LOCAL_CENTER = (0.0, _f32(0.10130719095468521))
HULL_MASS = _f32(4.816666603088379)
HULL_INERTIA = _f32(0.7838807)  # about the centre of mass (pybox2d's `inertia` is about the origin)
HULL_INV_MASS = _f32(np.float32(1) / np.float32(HULL_MASS))
HULL_INV_I = _f32(np.float32(1) / np.float32(HULL_INERTIA))

# Legs: 4 x 16 px boxes of density 1, centred on their origin.
LEG_HX, LEG_HY = _f32(2 / 30), _f32(8 / 30)
LEG_VERTICES = ((-LEG_HX, -LEG_HY), (LEG_HX, -LEG_HY), (LEG_HX, LEG_HY), (-LEG_HX, LEG_HY))
LEG_NORMALS = ((0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0))
LEG_CENTROID = (0.0, 0.0)
LEG_MASS = _f32(0.07111112028360367)
LEG_INERTIA = _f32(0.0017909470479935408)
LEG_INV_MASS = _f32(np.float32(1) / np.float32(LEG_MASS))
LEG_INV_I = _f32(np.float32(1) / np.float32(LEG_INERTIA))

# Leg k of Gymnasium's list was made with i = (-1, +1)[k]: it starts at x = W/2 - i*20/30, angle i*0.05.
LEG_SIGN = (-1, 1)
# Revolute joint k (hull = body A, leg k = body B). pybox2d sets referenceAngle = the legs' initial angle.
JOINT_ANCHOR_B = ((_f32(-20 / 30), _f32(18 / 30)), (_f32(20 / 30), _f32(18 / 30)))
JOINT_REFERENCE = (_f32(-0.05), _f32(0.05))
JOINT_LOWER = (_f32(0.4), _f32(-0.9))
JOINT_UPPER = (_f32(0.9), _f32(-0.4))
JOINT_MOTOR_SPEED = (_f32(-0.3), _f32(0.3))
JOINT_MAX_MOTOR_IMPULSE = _f32(np.float32(DT) * np.float32(40.0))

# Friction is mixed as sqrt(fa * fb): terrain edges have 0.1, the hull 0.1, the legs Box2D's default 0.2.
HULL_FRICTION = _f32(math.sqrt(_f32(0.1) * _f32(0.1)))
LEG_FRICTION = _f32(np.sqrt(np.float32(0.2) * np.float32(0.1)))
