"""Lanes: the unit both evaluation schedules step (`evojax_rl.rollout`'s chunks, `evojax_rl.episode_queue`'s
queue). A lane is one running episode; a batch of lanes steps in lockstep through one vmapped env step.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from envs import sparse
from envs.core import Env


# The fraction of the lanes in each buffer of `lane_step`'s skip of finished lanes (see there).
SKIP_WIDTH = 0.5
# `held`: the most steps a costly lane waits in a row. A contact pass costs C whatever its lanes, a free step F,
# and a fraction q of a lane's steps are costly: stepping them every R steps costs (1 - q + qR)(F + C / R) per
# lane-step, least at R = sqrt((1 - q) C / (q F)), ~8 for a random population (q ~ 0.05, C ~ 3F) and ~3 for a
# trained one (q ~ 0.2, C ~ 1.5F). Measured on LunarLander's evaluation, 5 calls alternating with no waiting:
# random 1000x64 1.27-1.44x at 7, 1.00-1.22x at 3; trained 192x64 0.90-1.04x at 7, 1.02-1.15x at 3
# (benchmarks/results_lunar_lander.md, 2026-12-24).
HOLD_AT_MOST = 7


@dataclasses.dataclass(frozen=True)
class LaneBuffers:
    """Which of a batch's lanes `lane_step` steps, and in which buffers (static; the `eval.skip_done` and
    `eval.tail_lanes` settings). Neither changes a result.

    Attributes:
      skip_done: a finished lane keeps its observation and state (`envs.sparse.branch`): only the running lanes
        are stepped, in buffers of half the lanes (`SKIP_WIDTH`), at every batch size. Halves, not quarters: the
        LunarLander queue keeps nearly every lane running until it drains, and each buffer pays the step's fixed
        cost again (`benchmarks/bench_lunar_lander_lanes.py`, trained population: 62k against 50k real
        env-steps/s at 256 lanes per device, the same at 2048; whole lanes: slower at 2048). Nor one pass of
        every lane under `sparse.ONE_PASS_BELOW` (the env's own branches' rule): a queue's draining lanes then
        cost a whole batch each step; the tuned LunarLander evaluation (256 lanes per device) ran 1.2x faster in
        halves (`benchmarks/results_lunar_lander.md`, 2026-12-21). Without it every lane is stepped.
      tail_lanes: with `skip_done` (0: off), when at most this many lanes run, they step in one buffer of that
        many lanes instead of half the batch (`envs.sparse.branch`'s `narrow`), at the cost of compiling the step
        at both widths. A queue's last episodes (a long one started late) then stop paying a half-batch step each.
    """

    skip_done: bool = False
    tail_lanes: int = 0

    def __post_init__(self):
        if self.tail_lanes < 0 or (self.tail_lanes and not self.skip_done):
            raise ValueError(f"tail_lanes: {self.tail_lanes!r} is not allowed with skip_done={self.skip_done}; "
                             "allowed: 0, or >= 1 with skip_done")


def lane_step(env: Env, buffers: LaneBuffers):
    """`(keys, state, action, obs, done, env_params) -> env.step's outputs`, batched over one lane axis, stepping
    the lanes `buffers` says.

    One vmap over all lanes (not one per axis), so that the env's `envs.sparse` branches gather across the
    whole buffer.
    """

    def live(ops):
        key, state, action, _, params = ops
        return env.step(key, state, action, params)

    def frozen(ops):
        _, state, _, obs, _ = ops
        # The env interface's scalar reward and flags (`envs.core`): no trace of the step just for their shapes.
        return obs, state, jnp.float32(0.0), jnp.bool_(True), jnp.bool_(False)

    def one(key, state, action, obs, done, params):
        ops = (key, state, action, obs, params)
        if not buffers.skip_done:
            return live(ops)
        order_by = None if env.lane_order is None else env.lane_order(state)
        return sparse.branch(~done, live, frozen, ops, width=SKIP_WIDTH, order_by=order_by,
                             narrow=buffers.tail_lanes)

    return jax.vmap(one, in_axes=(0, 0, 0, 0, 0, None))


def held(costly: jax.Array, running: jax.Array, waited: jax.Array) -> jax.Array:
    """bool `[lanes]`: the lanes that skip this step, waiting for more costly lanes to step with.

    `costly` (bool `[lanes]`, running lanes only: `Env.costly`) marks lanes whose step likely takes the env's
    expensive branches, which cost a whole pass of a buffer whether one lane or a hundred take them
    (`envs.sparse`). `running` (bool `[lanes]`) marks the lanes that have an episode to play; `waited` (int32
    `[lanes]`) counts the steps each lane has skipped in a row. The costly lanes step together once one of them
    has waited `HOLD_AT_MOST` steps, or once they are half the running lanes: they then fill a buffer of the skip
    of finished lanes (`SKIP_WIDTH`), and in a queue that drains they would hold up its end. A waiting lane keeps
    its state and episode time, so no result depends on it.
    """
    waiting = jnp.sum(costly, dtype=jnp.int32)
    go = (2 * waiting >= jnp.sum(running, dtype=jnp.int32)) | jnp.any(costly & (waited >= HOLD_AT_MOST))
    return costly & ~go


def lanes_stepped(running: jax.Array, buffers: LaneBuffers) -> jax.Array:
    """int32 lane-steps that one `lane_step(env, buffers)` call computes for the running lanes `running`
    (bool `[lanes]`): every lane without `skip_done`; with it, the running lanes' buffers with their
    padding. So `computed_steps` counts what the CPU did, idle lanes included, and the ratio of real to computed
    steps is the schedule's lane utilisation. (Under the vmap of a study's runs, whose lanes the skip buffers
    together, each run is counted as if it ran alone.)"""
    lanes = running.shape[0]
    if not buffers.skip_done:
        return jnp.int32(lanes)
    return sparse.lanes_run(jnp.sum(running, dtype=jnp.int32), lanes, SKIP_WIDTH, buffers.tail_lanes)


def step_key(k_step: jax.Array, t, lane) -> jax.Array:
    """The env key of lane id `lane` at episode time `t`: it depends on nothing else, so compaction and refilling
    do not change any episode."""
    return jax.random.fold_in(jax.random.fold_in(k_step, t), lane)


def record(sums: dict, running, reward, obs) -> dict:
    """The episode sums `sums` (`ret`, `length`, `lo`, `hi`) after one step, counted where `running`."""
    seen = running[..., None]
    return dict(ret=sums["ret"] + jnp.where(running, reward, 0.0),
                length=sums["length"] + running.astype(jnp.int32),
                lo=jnp.where(seen, jnp.minimum(sums["lo"], obs), sums["lo"]),
                hi=jnp.where(seen, jnp.maximum(sums["hi"], obs), sums["hi"]))


def episode_keys(key: jax.Array, agents: int, episodes: int, common: bool) -> jax.Array:
    """`[agents, episodes]` reset keys; with `common`, every agent plays the same episodes."""
    if common:
        return jnp.broadcast_to(jax.random.split(key, episodes)[None], (agents, episodes))
    return jax.random.split(key, agents * episodes).reshape(agents, episodes)
