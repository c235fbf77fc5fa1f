"""Bridges to a live Gymnasium LunarLander: its random draws and its Box2D state as a JAX `State`.

Used by the parity tests and the benchmark; imports Gymnasium/Box2D only when called.
"""

from __future__ import annotations

import numpy as np

from envs.lunar_lander import geometry as g


def draws(seed: int, n_steps: int, enable_wind: bool = False) -> dict:
    """Gymnasium's random stream for `reset(seed=seed)` followed by `n_steps` steps.

    Returns numpy arrays: heights `[12]`, force `[2]`, wind_idx, torque_idx (ints, 0 without wind) and dispersion
    `[n_steps + 1, 2]` (row 0 is consumed by the reset's internal step), in the order Gymnasium draws them.
    """
    from gymnasium.utils import seeding

    rng, _ = seeding.np_random(seed)
    heights = rng.uniform(0, g.H / 2, size=(g.CHUNKS + 1,))
    force = np.array([rng.uniform(-1000.0, 1000.0), rng.uniform(-1000.0, 1000.0)])
    wind_idx = torque_idx = 0
    if enable_wind:
        wind_idx = int(rng.integers(-9999, 9999))
        torque_idx = int(rng.integers(-9999, 9999))
    dispersion = rng.uniform(-1.0, 1.0, size=(n_steps + 1, 2)) / g.SCALE
    return dict(heights=heights.astype(np.float32), force=force.astype(np.float32), wind_idx=wind_idx,
                torque_idx=torque_idx, dispersion=dispersion.astype(np.float32))


def _body(b):
    from envs.lunar_lander.body import Body

    c, v = b.worldCenter, b.linearVelocity
    f = np.float32
    return Body(x=f(c[0]), y=f(c[1]), a=f(b.angle), vx=f(v[0]), vy=f(v[1]), w=f(b.angularVelocity))


def state_from_gym(env, sleep_time=(0.0, 0.0, 0.0), time: int = 0):
    """The JAX `State` equal to a live Gymnasium env's (bodies, joint and contact impulses, flags, shaping).

    Box2D's sleep timers are not readable from Python: pass them (the tests track them with Box2D's rule).
    """
    import jax.numpy as jnp

    from envs.lunar_lander.contacts import Contacts
    from envs.lunar_lander.env import State

    u = env.unwrapped
    joint_impulse = np.zeros((2, 4), np.float32)
    for k, leg in enumerate(u.legs):
        j = leg.joint
        force = j.GetReactionForce(g.INV_DT)
        joint_impulse[k] = (force[0] * g.DT, force[1] * g.DT, j.GetReactionTorque(g.INV_DT) * g.DT,
                            j.GetMotorTorque(g.INV_DT) * g.DT)

    edge = np.full(6, -1, np.int32)
    count = np.zeros(6, np.int32)
    ids = np.full((6, 2), -1, np.int32)
    imp = np.zeros((6, 4), np.float32)
    bodies = [u.lander, u.legs[0], u.legs[1]]
    fixtures = list(u.moon.fixtures)
    used = [0, 0, 0]
    # pybox2d wraps each access in a new Python object: compare with ==, never `is`.
    for ce in u.world.contacts:
        fa, fb = ce.fixtureA, ce.fixtureB
        if fb.body == u.moon:
            fa, fb = fb, fa
        if not fa.body == u.moon or not ce.touching:
            continue
        v1, v2 = fa.shape.vertices
        if v1[0] == 0.0 and v2[0] == g.W:  # the baseline edge, not modelled
            continue
        e = int(round(v1[0] / 2.0))
        b = next(i for i, body in enumerate(bodies) if body == fb.body)
        if used[b] >= 2:
            continue
        s = 2 * b + used[b]
        used[b] += 1
        m = ce.manifold
        edge[s], count[s] = e, m.pointCount
        for p in range(m.pointCount):
            pt = m.points[p]
            ids[s, p] = pt.id.key
            imp[s, p] = pt.normalImpulse
            imp[s, 2 + p] = pt.tangentImpulse
    contacts = Contacts(
        edge=jnp.asarray(edge), count=jnp.asarray(count), id1=jnp.asarray(ids[:, 0]), id2=jnp.asarray(ids[:, 1]),
        n1=jnp.asarray(imp[:, 0]), n2=jnp.asarray(imp[:, 1]), t1=jnp.asarray(imp[:, 2]), t2=jnp.asarray(imp[:, 3]))

    terrain_y = np.array([f.shape.vertices[0][1] for f in fixtures[1:]] + [fixtures[-1].shape.vertices[1][1]],
                         np.float32)
    wind = getattr(u, "wind_idx", 0) if u.enable_wind else 0
    torque = getattr(u, "torque_idx", 0) if u.enable_wind else 0
    hull, leg0, leg1 = (_body(b) for b in bodies)
    return State(
        hull=hull, leg0=leg0, leg1=leg1, joint_impulse=jnp.asarray(joint_impulse), contacts=contacts,
        leg_contact=jnp.asarray([bool(u.legs[0].ground_contact), bool(u.legs[1].ground_contact)]),
        game_over=jnp.bool_(bool(u.game_over)),
        sleep_time=jnp.array(np.array(sleep_time, np.float32, copy=True)),  # never alias the caller's buffer
        awake=jnp.bool_(bool(u.lander.awake)),
        prev_shaping=jnp.float32(u.prev_shaping if u.prev_shaping is not None else 0.0),
        terrain_y=jnp.asarray(terrain_y), wind_idx=jnp.int32(wind), torque_idx=jnp.int32(torque),
        time=jnp.int32(time))


def gym_episode(seed: int, continuous: bool = False, enable_wind: bool = False):
    """Gymnasium's own heuristic episode: (return, length, outcome code as in `lunar_lander_replay`)."""
    import gymnasium as gym
    from gymnasium.envs.box2d.lunar_lander import heuristic

    env = gym.make("LunarLanderContinuous-v3" if continuous else "LunarLander-v3", enable_wind=enable_wind)
    obs, _ = env.reset(seed=seed)
    ret, length = 0.0, 0
    while True:
        obs, reward, terminated, truncated, _ = env.step(heuristic(env, obs))
        ret += reward
        length += 1
        if terminated or truncated:
            break
    u = env.unwrapped
    if not terminated:
        code = 3
    elif not u.lander.awake:
        code = 0
    else:
        code = 1 if u.game_over else 2
    env.close()
    return ret, length, code


class _Recorder:
    """Stands in for Gymnasium's `np_random`, logging every `uniform` draw (step() makes exactly two)."""

    def __init__(self, rng):
        self.rng, self.log = rng, []

    def uniform(self, *args, **kwargs):
        value = self.rng.uniform(*args, **kwargs)
        self.log.append(value)
        return value

    def __getattr__(self, name):
        return getattr(self.rng, name)


def _quiet(body) -> bool:
    """Box2D's sleep test on one body (float32, as b2Island::Solve does it)."""
    f = np.float32
    vx, vy, w = f(body.linearVelocity[0]), f(body.linearVelocity[1]), f(body.angularVelocity)
    return bool(w * w <= f(2.0 / 180.0 * np.pi) ** 2 and vx * vx + vy * vy <= f(0.01) ** 2)


def collect_transitions(seeds, policy: str, continuous: bool = False, enable_wind: bool = False,
                        every: int = 1, rng_seed: int = 0):
    """Gymnasium states along episodes of `policy` ("heuristic" or "random"), one every `every` steps.

    Returns a list of (state, action, dispersion `[2]`, next obs, reward, terminated): the JAX state built from
    Gymnasium before the step, the action and dispersion draws Gymnasium used, and what Gymnasium returned.
    """
    import gymnasium as gym
    from gymnasium.envs.box2d.lunar_lander import heuristic

    env = gym.make("LunarLanderContinuous-v3" if continuous else "LunarLander-v3", enable_wind=enable_wind)
    rng = np.random.default_rng(rng_seed)
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        u = env.unwrapped
        recorder = _Recorder(u.np_random)
        u.np_random = recorder
        sleep_time = np.zeros(3, np.float32)
        t = 0
        while True:
            if policy == "heuristic":
                action = heuristic(env, obs)
            else:
                action = rng.uniform(-1, 1, 2).astype(np.float32) if continuous else int(rng.integers(4))
            state = state_from_gym(env, sleep_time, t) if t % every == 0 else None
            n = len(recorder.log)
            obs, reward, terminated, truncated, _ = env.step(action)
            if state is not None:
                out.append((state, action, (np.array(recorder.log[n:n + 2]) / g.SCALE).astype(np.float32),
                            obs, reward, terminated))
            for i, body in enumerate((u.lander, u.legs[0], u.legs[1])):
                sleep_time[i] = sleep_time[i] + np.float32(g.DT) if _quiet(body) else np.float32(0.0)
            t += 1
            if terminated or truncated:
                break
    env.close()
    return out
