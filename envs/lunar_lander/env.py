"""LunarLander-v3 / LunarLanderContinuous-v3 on top of the Box2D solver: engines, wind, observation, reward, end.

Observation `[8] float32` (Gymnasium's): hull origin x and y (normalised), hull centre-of-mass velocity x and y
(scaled), hull angle (rad), scaled angular velocity, and the two legs' ground-contact flags (legs[0], legs[1]).
Discrete actions: 0 noop, 1 left engine, 2 main engine, 3 right engine. Continuous: `[2]` in [-1, 1], (main, side).

Randomness per episode (as Gymnasium draws it): 12 terrain heights, the initial force on the hull, with wind two
integer phases; per step two dispersion values. The `*_from_draws` functions take these explicitly so that a test
can replay Gymnasium's exact random stream; `reset` / `step` draw them from a key.
"""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp

from envs.lunar_lander import geometry as g, solver, terrain, toi
from envs.lunar_lander.body import HULL, Body, origin
from envs.lunar_lander.contacts import Contacts, clearance, collide, empty_contacts

MAIN_ENGINE_POWER = 13.0
SIDE_ENGINE_POWER = 0.6
INITIAL_RANDOM = 1000.0


@chex.dataclass(frozen=True)
class Params:
    """Gymnasium's constructor arguments and Box2D's solver settings, with their defaults.

    gravity (m/s^2), wind_power (N), turbulence_power (N m); velocity_iterations / position_iterations are the
    `world.Step` counts (Gymnasium passes 6*30 and 2*30); sleep tolerances in m/s, rad/s and seconds decide
    "landed" (the hull island falling asleep). `max_steps` is `TimeLimit`'s 1000.
    """

    gravity: float = -10.0
    enable_wind: bool = False
    wind_power: float = 15.0
    turbulence_power: float = 1.5
    velocity_iterations: int = 180
    position_iterations: int = 60
    linear_sleep_tolerance: float = 0.01
    angular_sleep_tolerance: float = 2.0 / 180.0 * math.pi
    time_to_sleep: float = 0.5
    max_steps: int = 1000


@chex.dataclass(frozen=True)
class State:
    """Everything Box2D and Gymnasium carry between steps, for one agent.

    hull, leg0, leg1: bodies (Gymnasium's `lander`, `legs[0]`, `legs[1]`). joint_impulse: `[2, 4]` accumulated
    (px, py, limit, motor) impulses of the two revolute joints. contacts: the 6 contact slots. leg_contact: `[2]`
    bool, Gymnasium's event-driven `ground_contact` flags. game_over: the hull touched the ground. sleep_time: `[3]`
    s, Box2D's per-body sleep timers. awake: the island is awake. prev_shaping: last step's shaping. terrain_y:
    `[11]` terrain heights (m) at x = 0, 2, ..., 20. wind_idx, torque_idx: int32 wind phases. time: int32 steps.
    """

    hull: Body
    leg0: Body
    leg1: Body
    joint_impulse: jax.Array
    contacts: Contacts
    leg_contact: jax.Array
    game_over: jax.Array
    sleep_time: jax.Array
    awake: jax.Array
    prev_shaping: jax.Array
    terrain_y: jax.Array
    wind_idx: jax.Array
    torque_idx: jax.Array
    time: jax.Array


def observe(state: State) -> jax.Array:
    """`[8] float32` observation, with Gymnasium's scaling."""
    hull = state.hull
    px, py = origin(hull.x, hull.y, jnp.cos(hull.a), jnp.sin(hull.a), HULL)
    half_w, half_h = g.W / 2, g.H / 2
    return jnp.stack([
        (px - half_w) / half_w,
        (py - (g.HELIPAD_Y + g.LEG_DOWN)) / half_h,
        hull.vx * half_w / g.FPS,
        hull.vy * half_h / g.FPS,
        hull.a,
        20.0 * hull.w / g.FPS,
        state.leg_contact[0].astype(jnp.float32),
        state.leg_contact[1].astype(jnp.float32),
    ]).astype(jnp.float32)


def lane_order(state: State) -> jax.Array:
    """float32 m, the `Env.lane_order` of LunarLander: the bodies' clearance above the terrain
    (`contacts.clearance`). The agents nearest the ground are the ones whose steps compute manifolds, contact
    islands and continuous collision, so batches step them together."""
    return clearance((state.hull, state.leg0, state.leg1), state.terrain_y)


# Lanes closer to the ground than this (m) are `Env.costly`: a fast descent (5 m/s, 0.1 m per step) reaches the
# ground in ~3 steps, so the lanes about to land, and to need continuous collision, wait with those in contact.
# 0.3 and 1.0 m ran a random population's evaluation at the same speed (benchmarks/results_lunar_lander.md).
NEAR_GROUND = 0.3


def near_ground(state: State) -> jax.Array:
    """bool, the `Env.costly` of LunarLander: a body less than `NEAR_GROUND` above the terrain (`lane_order`), where
    a step computes manifolds, the contact island and continuous collision."""
    return lane_order(state) < NEAR_GROUND


def shaping(obs: jax.Array) -> jax.Array:
    """Gymnasium's shaping potential of an observation (distance, speed, tilt, legs touching): a step's reward is
    its change, minus the engines' fuel cost, plus the terminal +-100."""
    return (-100.0 * jnp.sqrt(obs[0] ** 2 + obs[1] ** 2) - 100.0 * jnp.sqrt(obs[2] ** 2 + obs[3] ** 2)
            - 100.0 * jnp.abs(obs[4]) + 10.0 * obs[6] + 10.0 * obs[7])


def _wind_wave(idx):
    """Gymnasium's non-periodic wind profile tanh(sin(0.02 k) + sin(0.01 pi k)) at integer phase k."""
    k = idx.astype(jnp.float32)
    # sin(0.01 pi k) has period 200 in k: reduce k first so float32 keeps the phase exact.
    k200 = jnp.mod(idx, 200).astype(jnp.float32)
    return jnp.tanh(jnp.sin(0.02 * k) + jnp.sin(math.pi * 0.01 * k200))


def _apply_impulse(hull: Body, jx, jy, qx, qy) -> Body:
    """b2Body::ApplyLinearImpulse at world point q on the hull."""
    rx, ry = qx - hull.x, qy - hull.y
    return hull.replace(vx=hull.vx + HULL.inv_mass * jx, vy=hull.vy + HULL.inv_mass * jy,
                        w=hull.w + HULL.inv_i * (rx * jy - ry * jx))


def _engines(hull: Body, main, side_dir, side, d0, d1) -> Body:
    """Main engine with power `main` (0 = off) and side engine with direction +-1 and power `side` (0 = off)."""
    sin, cos = jnp.sin(hull.a), jnp.cos(hull.a)
    px, py = origin(hull.x, hull.y, cos, sin, HULL)
    tip0, tip1, side0, side1 = sin, cos, -cos, sin
    k = 4.0 / g.SCALE + 2.0 * d0
    ox, oy = tip0 * k + side0 * d1, -tip1 * k - side1 * d1
    fired = _apply_impulse(hull, -ox * MAIN_ENGINE_POWER * main, -oy * MAIN_ENGINE_POWER * main, px + ox, py + oy)
    hull = jax.tree.map(lambda a, b: jnp.where(main > 0.0, a, b), fired, hull)
    u = 3.0 * d1 + side_dir * (12.0 / g.SCALE)
    ox, oy = tip0 * d0 + side0 * u, -tip1 * d0 - side1 * u
    fired = _apply_impulse(hull, -ox * SIDE_ENGINE_POWER * side, -oy * SIDE_ENGINE_POWER * side,
                           px + ox - tip0 * 17.0 / g.SCALE, py + oy + tip1 * 14.0 / g.SCALE)
    return jax.tree.map(lambda a, b: jnp.where(side > 0.0, a, b), fired, hull)


def _update_flags(flags, begin, end):
    """Gymnasium's listener: BeginContact sets, EndContact clears; with both in one step the end event comes last
    (a leg sliding onto a new edge begins the newer contact, which Box2D lists first)."""
    return jnp.where(end, False, jnp.where(begin, True, flags))


def _contact_listener(leg_contact, game_over, begin, end):
    """Gymnasium's contact listener on one batch of Box2D events (`[6]` bool, by slot): each leg's ground flag
    follows its two slots' events; the hull touching the ground sets `game_over`. Returns (leg_contact, game_over).
    """
    leg_contact = jnp.stack([
        _update_flags(leg_contact[k], jnp.any(begin[2 + 2 * k:4 + 2 * k]), jnp.any(end[2 + 2 * k:4 + 2 * k]))
        for k in range(2)])
    return leg_contact, game_over | jnp.any(begin[0:2])


def advance(state: State, main, side_dir, side, dispersion, force, params: Params, airborne: bool = False):
    """One Gymnasium step after action parsing: wind, engines, world.Step, observation, reward, termination.

    `main`, `side` are engine powers (0 = off), `side_dir` +-1, `dispersion` `[2]` (Gymnasium's U(-1,1)/30 pair),
    `force` `[2]` an extra force on the hull (N; the initial push at reset). `airborne` (static) skips the contact
    and continuous-collision work where no body can be near the ground (reset's step). Returns (obs, state,
    reward, terminated) with the reward as if `prev_shaping` were set.
    """
    windy = params.enable_wind & ~(state.leg_contact[0] | state.leg_contact[1])
    wind = jnp.where(windy, _wind_wave(state.wind_idx) * params.wind_power, 0.0)
    torque = jnp.where(windy, _wind_wave(state.torque_idx) * params.turbulence_power, 0.0)
    step_wind = windy.astype(jnp.int32)

    hull = _engines(state.hull, main, side_dir, side, dispersion[0], dispersion[1])
    bodies = (hull, state.leg0, state.leg1)
    manifolds, contacts, begin, end = collide(bodies, state.contacts, state.terrain_y, airborne)
    leg_contact, game_over = _contact_listener(state.leg_contact, state.game_over, begin, end)

    joints = tuple(tuple(state.joint_impulse[k, i] for i in range(4)) for k in range(2))
    start = bodies
    bodies, contacts, joints, solved = solver.solve(
        bodies, manifolds, contacts, joints, (force[0] + wind, force[1]), torque, params.gravity,
        params.velocity_iterations, params.position_iterations, airborne)
    bodies, contacts, begin, end = toi.solve(start, bodies, contacts, state.terrain_y, params.velocity_iterations,
                                             airborne)
    leg_contact, game_over = _contact_listener(leg_contact, game_over, begin, end)

    quiet = jnp.stack([(b.w * b.w <= params.angular_sleep_tolerance ** 2)
                       & (b.vx * b.vx + b.vy * b.vy <= params.linear_sleep_tolerance ** 2) for b in bodies])
    sleep_time = jnp.where(quiet, state.sleep_time + g.DT, 0.0)
    asleep = (jnp.min(sleep_time) >= params.time_to_sleep) & solved
    # Box2D's SetAwake(false) zeroes velocities and timers: the landed observation reports zero speed.
    bodies = tuple(b.replace(
        vx=jnp.where(asleep, 0.0, b.vx), vy=jnp.where(asleep, 0.0, b.vy), w=jnp.where(asleep, 0.0, b.w))
        for b in bodies)
    sleep_time = jnp.where(asleep, 0.0, sleep_time)

    new = state.replace(
        hull=bodies[0], leg0=bodies[1], leg1=bodies[2], joint_impulse=jnp.array(joints, jnp.float32),
        contacts=contacts, leg_contact=leg_contact, game_over=game_over, sleep_time=sleep_time,
        awake=state.awake & ~asleep, wind_idx=state.wind_idx + step_wind, torque_idx=state.torque_idx + step_wind)
    obs = observe(new)
    shape = shaping(obs)
    reward = shape - state.prev_shaping - 0.30 * main - 0.03 * side
    crashed = game_over | (jnp.abs(obs[0]) >= 1.0)
    reward = jnp.where(crashed, -100.0, reward)
    reward = jnp.where(asleep, 100.0, reward)
    terminated = crashed | asleep
    return obs, new.replace(prev_shaping=shape), reward.astype(jnp.float32), terminated


def initial_state(heights, wind_idx, torque_idx) -> State:
    """The world Gymnasium's reset builds before its internal step: bodies at rest at the top of the screen,
    terrain from the `[12]` raw height draws. (The initial force is not part of the state: it acts in that step,
    `advance`'s `force`.)"""
    zero = jnp.float32(0.0)

    def body(x, y, a):
        return Body(x=jnp.float32(x), y=jnp.float32(y), a=jnp.float32(a), vx=zero, vy=zero, w=zero)

    hull = Body(x=jnp.float32(g.W / 2), y=jnp.float32(g.H) + HULL.local_center[1], a=zero, vx=zero, vy=zero,
                w=zero)
    legs = [body(g.W / 2 - i * 20 / g.SCALE, g.H, i * 0.05) for i in g.LEG_SIGN]
    return State(
        hull=hull, leg0=legs[0], leg1=legs[1], joint_impulse=jnp.zeros((2, 4), jnp.float32),
        contacts=empty_contacts(), leg_contact=jnp.zeros((2,), bool), game_over=jnp.bool_(False),
        sleep_time=jnp.zeros((3,), jnp.float32), awake=jnp.bool_(True), prev_shaping=zero,
        terrain_y=terrain.smooth(jnp.asarray(heights, jnp.float32)),
        wind_idx=jnp.asarray(wind_idx, jnp.int32), torque_idx=jnp.asarray(torque_idx, jnp.int32),
        time=jnp.int32(0))


def reset_from_draws(heights, force, wind_idx, torque_idx, params: Params = Params()):
    """Gymnasium's reset with its random draws given: `heights` `[12]` U(0, H/2) terrain samples, `force` `[2]`
    U(-1000, 1000) N initial push, `wind_idx`, `torque_idx` int32 wind phases (unused without wind).
    Returns (obs, state) after the internal no-op step that Gymnasium's reset ends with (its dispersion draws do
    not matter: no engine fires). That step is airborne: the bodies start at y = H, the terrain reaches at most
    H / 2, and one step of the initial push moves them by centimetres, so it compiles without the contact solver.
    """
    zero = jnp.float32(0.0)
    state = initial_state(heights, wind_idx, torque_idx)
    obs, state, _, _ = advance(state, zero, zero, zero, jnp.zeros((2,), jnp.float32),
                               jnp.asarray(force, jnp.float32), params, airborne=True)
    return obs, state


# reset and the two steps are jitted so that each is traced once per process and batch shape: the generation
# step and the champion evaluator, and both sides of every `envs.sparse` branch, reuse the one trace. With the
# rollout's shape-only trace of the step removed in the same commit, a 2-generation LunarLander run's compile_s
# went 23.2 s -> 15.9 s with a cache hit and 73.0 s -> 62.6 s cold.
@jax.jit
def reset(key: jax.Array, params: Params = Params()):
    """Keyed reset: draws the terrain, the initial force and the wind phases, then `reset_from_draws`."""
    k_terrain, k_force, k_wind = jax.random.split(key, 3)
    heights = jax.random.uniform(k_terrain, (g.CHUNKS + 1,), jnp.float32, 0.0, g.H / 2)
    force = jax.random.uniform(k_force, (2,), jnp.float32, -INITIAL_RANDOM, INITIAL_RANDOM)
    wind = jax.random.randint(k_wind, (2,), -9999, 9999)
    return reset_from_draws(heights, force, wind[0], wind[1], params)


def _finish(obs, state, reward, terminated, params):
    state = state.replace(time=state.time + 1)
    return obs, state, reward, terminated, state.time >= params.max_steps


def discrete_powers(action):
    """(main, side_dir, side) engine settings of a discrete action 0..3."""
    main = jnp.where(action == 2, 1.0, 0.0)
    side = jnp.where((action == 1) | (action == 3), 1.0, 0.0)
    return main, (jnp.asarray(action) - 2).astype(jnp.float32), side


def continuous_powers(action):
    """(main, side_dir, side) of a continuous action `[2]`, clipped to [-1, 1] as Gymnasium does."""
    a = jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
    main = jnp.where(a[0] > 0.0, (jnp.clip(a[0], 0.0, 1.0) + 1.0) * 0.5, 0.0)
    side = jnp.where(jnp.abs(a[1]) > 0.5, jnp.clip(jnp.abs(a[1]), 0.5, 1.0), 0.0)
    return main, jnp.sign(a[1]), side


def step_from_draws(state: State, action, dispersion, params: Params = Params(), continuous: bool = False):
    """One step with Gymnasium's two dispersion draws given (`[2]`, each U(-1, 1) / 30)."""
    powers = continuous_powers(action) if continuous else discrete_powers(action)
    obs, new, reward, terminated = advance(state, *powers, jnp.asarray(dispersion, jnp.float32),
                                           jnp.zeros((2,), jnp.float32), params)
    return _finish(obs, new, reward, terminated, params)


def _dispersion(key):
    return jax.random.uniform(key, (2,), jnp.float32, -1.0, 1.0) / g.SCALE


@jax.jit
def step_discrete(key: jax.Array, state: State, action: jax.Array, params: Params = Params()):
    """LunarLander-v3 step: `(obs, state, reward, terminated, truncated)`; `key` gives the dispersion."""
    return step_from_draws(state, action, _dispersion(key), params, continuous=False)


@jax.jit
def step_continuous(key: jax.Array, state: State, action: jax.Array, params: Params = Params()):
    """LunarLanderContinuous-v3 step; `action` `[2]` float32."""
    return step_from_draws(state, action, _dispersion(key), params, continuous=True)
