"""LunarLander-v3 and LunarLanderContinuous-v3 as pure JAX, following Gymnasium 1.4 on pybox2d (Box2D 2.3).

Modules, from the scene up to the env:

- `geometry`: the scene's constants (sizes, masses, polygons, Box2D's settings).
- `terrain`: Gymnasium's terrain heights from its 12 random draws.
- `body`: the three rigid bodies (hull, two legs), their shapes, and Box2D's clamped position integration.
- `collision`: the edge-versus-polygon manifold (b2CollideEdgeAndPolygon).
- `contacts`: the contact slots carried between steps; Box2D's Collide, warm-start matching, begin/end events.
- `contact_solver`: the contact constraints' velocity and position solver (b2ContactSolver).
- `joint`: the two revolute joints, with motor and limit (b2RevoluteJoint).
- `stored`: values the compiled solver stores once instead of XLA recomputing them (speed only, same numbers).
- `solver`: the island solve of one world step (b2Island::Solve).
- `toi`: continuous collision after the island solve (b2World::SolveTOI).
- `env`: Gymnasium's LunarLander on top: engines, wind, observation, reward, termination, reset and step.

Gymnasium parity tools (the bridge to a live Gymnasium env, its heuristic controller, episode replay) live in
`envs/testing/`.

Simplified: continuous collision (TOI) uses the signed core distance instead of b2TimeOfImpact's separation
function and allows one TOI event per body and step; the baseline edge at y = 0 is left out; the order of a
body's contacts is approximated by edge index. Measured fidelity and speed: benchmarks/results_lunar_lander.md.
"""

import math

from envs.core import Env
from envs.lunar_lander.env import Params, State, lane_order, near_ground, reset, reset_from_draws, step_continuous, \
    step_discrete, step_from_draws
from envs.spaces import Box, Discrete

# Typical range of each observation entry (x, y, vx, vy, angle, angular velocity, legs), from Gymnasium's own
# episodes: the 1st and 99th percentiles of 30 heuristic-controller episodes are x [-0.46, 0.89], y [-0.2, 1.49],
# vx [-0.71, 0.69], vy [-1.02, 0.23], angle [-0.38, 0.37], angular velocity [-0.48, 0.44]. The policy divides by
# these half-widths, so the features that decide a landing (velocities, tilt) reach the network at O(1). With the
# observation space's wider bounds (+-5 for velocities, +-pi for the angle) they arrived 5-10x smaller than
# position, and the GA took 100+ generations to scale their weights up (seed 0: population mean -73 at generation
# 50, against +140 at generation 20 with these ranges).
OBS_LOW = (-1.0, 0.0, -1.0, -1.0, -0.5, -0.5, 0.0, 0.0)
OBS_HIGH = (1.0, 1.5, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0)
# Gymnasium's observation_space bounds (LunarLander-v3 and LunarLanderContinuous-v3 share them).
OBS_SPACE_LOW = (-2.5, -2.5, -10.0, -10.0, -2 * math.pi, -10.0, -0.0, -0.0)
OBS_SPACE_HIGH = (2.5, 2.5, 10.0, 10.0, 2 * math.pi, 10.0, 1.0, 1.0)


def make_discrete() -> Env:
    """The LunarLander-v3 `Env` (four discrete actions)."""
    return Env(env_id="LunarLander-v3", reset=reset, step=step_discrete, default_params=Params(), obs_size=8,
               action_space=Discrete(4), time_limit=1000, reward_threshold=200.0, obs_low=OBS_LOW, obs_high=OBS_HIGH,
               obs_space_low=OBS_SPACE_LOW, obs_space_high=OBS_SPACE_HIGH, lane_order=lane_order,
               costly=near_ground)


def make_continuous() -> Env:
    """The LunarLanderContinuous-v3 `Env` (two throttles)."""
    return Env(env_id="LunarLanderContinuous-v3", reset=reset, step=step_continuous, default_params=Params(),
               obs_size=8, action_space=Box(2, -1.0, 1.0), time_limit=1000, reward_threshold=200.0,
               obs_low=OBS_LOW, obs_high=OBS_HIGH, obs_space_low=OBS_SPACE_LOW, obs_space_high=OBS_SPACE_HIGH,
               lane_order=lane_order, costly=near_ground)


__all__ = ["Params", "State", "make_continuous", "make_discrete", "reset", "reset_from_draws", "step_continuous",
           "step_discrete", "step_from_draws"]
