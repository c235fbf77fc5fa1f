"""Evaluation as a queue of episodes over a fixed number of lanes (`eval.refill`).

A lane whose episode ends starts the next queued episode in the same step, so lanes stay busy until the queue runs
dry and the slowest episode no longer holds up the others. A `Queue` names, for each episode, the genome that plays
it and the keys it is played with, so one compiled queue program serves every caller of the same shapes: the
GA's generations and the champion checks of `evojax_rl.trainer` (one compilation of the env step instead of two).
"""

from __future__ import annotations

from typing import Optional

import chex
import jax
import jax.numpy as jnp
from jax.sharding import Mesh, PartitionSpec

from envs.core import Env
from evojax_rl.lanes import LaneBuffers, episode_keys, held, lane_step, lanes_stepped, record, step_key
from evojax_rl.policy import PolicySpec, apply, unflatten
from evojax_rl.sharding import POP_AXIS


@chex.dataclass(frozen=True)
class Queue:
    """Episodes in queue order (`items` of them; with a mesh, each device's share back to back).

    Attributes:
      agent: int32 `[items]` row of the genomes array (on its device) that plays the episode.
      reset_key: `[items]` PRNG key of its reset.
      step_key: `[items]` PRNG key of its steps (with `lane`, see `lanes.step_key`).
      lane: int32 `[items]` its lane id in the chunked schedule, on which its step keys depend.
      count: int32 `[devices]` how many of each device's items are played; the rest of its share is skipped.
    """

    agent: jax.Array
    reset_key: jax.Array
    step_key: jax.Array
    lane: jax.Array
    count: jax.Array


def episode_queue(keys: jax.Array, agents: int, episodes: int, chunk: int, common: bool) -> Queue:
    """One device's queue of the `agents * episodes` episodes of agents `0..agents-1`, agent after agent.

    Each episode gets the reset key, step key and lane id it has in the chunked schedule (`keys [chunks]`: the
    keys of the chunks of `chunk` agents), so a queue gives the results of `rollout`'s chunks.
    """
    items, per_chunk = agents * episodes, chunk * episodes
    k_reset, k_step = jax.vmap(jax.random.split, out_axes=1)(keys)

    def per_item(k):  # [chunks, chunk, episodes, ...] -> queue order
        return k.reshape(-1, *k_step.shape[1:])[:items]

    reset = per_item(jax.vmap(lambda k: episode_keys(k, chunk, episodes, common))(k_reset))
    steps = per_item(jnp.broadcast_to(k_step[:, None, None], (*k_step.shape[:1], chunk, episodes, *k_step.shape[1:])))
    return Queue(agent=jnp.arange(items, dtype=jnp.int32) // episodes, reset_key=reset, step_key=steps,
                 lane=jnp.arange(items, dtype=jnp.int32) % per_chunk, count=jnp.full((1,), items, jnp.int32))


def lanes(agents: int, episodes: int, chunk: int, devices: int = 1) -> int:
    """Lanes per device of `population_queue`'s queue: its chunk of agents (at most a device's share) x episodes."""
    return min(chunk, agents // devices) * episodes


def population_queue(key: jax.Array, agents: int, episodes: int, chunk: int, common: bool,
                     devices: int = 1) -> Queue:
    """The queue of `agents` genomes split evenly over `devices` (each device's share back to back, agents
    numbered from 0 on each device): what `rollout.evaluate(..., refill=True)` plays for `key` over `lanes(...)`
    lanes per device. Devices after the first fold their index into `key` unless `common`."""
    local = agents // devices
    chunk = min(chunk, local)
    chunks = -(-local // chunk)

    def one(device):
        k = key if common or devices == 1 else jax.random.fold_in(key, device)
        keys = jnp.broadcast_to(k, (chunks,)) if common else jax.random.split(k, chunks)
        return episode_queue(keys, local, episodes, chunk, common)

    shares = [one(device) for device in range(devices)]
    return jax.tree.map(lambda *xs: jnp.concatenate(xs), *shares)


def padded(queue: Queue, devices: int, capacity: int) -> Queue:
    """`queue` (each device's share of equal length, back to back) with every share padded to `capacity` items by
    copies of its first, which are never played (`count` is unchanged). One queue program of that many items then
    serves both a generation and a champion check of more episodes than a generation has, in one call."""
    def pad(x):
        shares = x.reshape(devices, -1, *x.shape[1:])
        fill = jnp.broadcast_to(shares[:, :1], (devices, capacity - shares.shape[1], *x.shape[1:]))
        return jnp.concatenate([shares, fill], axis=1).reshape(devices * capacity, *x.shape[1:])

    return queue.replace(agent=pad(queue.agent), reset_key=pad(queue.reset_key), step_key=pad(queue.step_key),
                         lane=pad(queue.lane))


def unpadded(sums: dict, devices: int, items: int) -> dict:
    """Per-item sums of a `padded` queue (leaves `[devices * capacity, ...]`) cut back to each device's first
    `items` (leaves `[devices * items, ...]`)."""
    def cut(x):
        return x.reshape(devices, -1, *x.shape[1:])[:, :items].reshape(devices * items, *x.shape[1:])

    return {k: cut(v) for k, v in sums.items()}


def per_agent(sums: dict, agents: int, episodes: int) -> tuple[jax.Array, ...]:
    """Per-item sums of a queue of `agents` x `episodes` items (agent after agent) -> (returns `[agents, episodes]`,
    length sums `[agents]`, observation extremes `[agents, O]` x 2)."""
    ret, length, lo, hi = (sums[k].reshape(agents, episodes, *sums[k].shape[1:]) for k in ("ret", "length", "lo",
                                                                                            "hi"))
    return ret, jnp.sum(length, 1), jnp.min(lo, 1), jnp.max(hi, 1)


def run(queue: Queue, genomes: jax.Array, *, env: Env, env_params, spec: PolicySpec, lanes: int, horizon, shaping,
        buffers: LaneBuffers) -> tuple[dict, jax.Array]:
    """Plays one device's `queue` (`count [1]`) with `genomes [n, D]` over `lanes` lanes, stepped as `buffers`
    says.

    With `buffers.skip_done`, lanes the env marks `costly` may wait a few steps for others (`lanes.held`), keeping
    their state and episode time, so that the env's expensive branches run for many of them in one pass.

    Returns per-item sums `{ret [items], length [items], lo [items, O], hi [items, O]}` (zero for skipped items)
    and the steps computed `[1]`.
    """
    items = queue.agent.shape[0]
    count = queue.count[0]
    width = min(lanes, items)
    step = lane_step(env, buffers)

    # Every episode's reset, computed up front in one batch (a reset costs more than half a LunarLander step;
    # per step only the few lanes that start an episode gather theirs).
    starts = jax.vmap(env.reset, in_axes=(0, None))(queue.reset_key, env_params)

    def start(item):
        """Reset observations, states and genomes `[width, ...]` for queue positions `item` (idle past the end)."""
        safe = jnp.minimum(item, items - 1)
        obs, state = jax.tree.map(lambda x: x[safe], starts)
        return obs, state, genomes[queue.agent[safe]]

    def body(c):
        active = c["item"] < count
        waiting = jnp.zeros_like(active)
        if buffers.skip_done and env.costly is not None:  # without the skip a waiting lane is stepped all the same
            waiting = held(active & jax.vmap(env.costly)(c["state"]), active, c["waited"])
            active = active & ~waiting
        safe = jnp.minimum(c["item"], items - 1)
        action = apply(spec, unflatten(spec, c["genome"]), c["obs"][:, None])[:, 0]
        key = jax.vmap(step_key)(queue.step_key[safe], c["t"], queue.lane[safe])
        obs, state, reward, terminated, truncated = step(key, c["state"], action, c["obs"], ~active, env_params)
        if shaping is not None:
            reward = shaping(c["obs"], action, reward, obs)
        sums = record(c, active, reward, obs)
        ended = active & (terminated | truncated | (c["t"] + 1 >= horizon))
        slot = jnp.where(ended, c["item"], items)  # lanes still running write out of bounds: dropped
        results = {k: c["results"][k].at[slot].set(v, mode="drop") for k, v in sums.items()}
        item = jnp.where(ended, c["next"] + jnp.cumsum(ended) - 1, c["item"])
        fresh = lambda new, old: jnp.where(ended.reshape(-1, *[1] * (old.ndim - 1)), new, old)  # noqa: E731
        obs, state, genome = jax.tree.map(fresh, start(item), (obs, state, c["genome"]))
        return dict(
            next=c["next"] + jnp.sum(ended, dtype=jnp.int32),
            computed=c["computed"] + lanes_stepped(active, buffers),
            item=item, t=jnp.where(ended, 0, c["t"] + active), waited=jnp.where(waiting, c["waited"] + 1, 0),
            obs=obs, state=state, genome=genome,
            ret=jnp.where(ended, 0.0, sums["ret"]), length=jnp.where(ended, 0, sums["length"]),
            lo=fresh(obs, sums["lo"]), hi=fresh(obs, sums["hi"]), results=results,
        )

    item = jnp.arange(width, dtype=jnp.int32)
    obs, state, genome = start(item)
    zeros = jnp.zeros((items,), jnp.float32)
    carry = dict(next=jnp.int32(width), computed=jnp.int32(0), item=item, t=jnp.zeros((width,), jnp.int32),
                 waited=jnp.zeros((width,), jnp.int32),
                 obs=obs, state=state, genome=genome, ret=jnp.zeros((width,), jnp.float32),
                 length=jnp.zeros((width,), jnp.int32), lo=obs, hi=obs,
                 results=dict(ret=zeros, length=zeros.astype(jnp.int32), lo=jnp.zeros((items, obs.shape[-1])),
                              hi=jnp.zeros((items, obs.shape[-1]))))
    c = jax.lax.while_loop(lambda c: jnp.any(c["item"] < count), body, carry)
    return c["results"], c["computed"][None]


def run_sharded(queue: Queue, genomes: jax.Array, *, mesh: Optional[Mesh], **kwargs) -> tuple[dict, jax.Array]:
    """`run` on every device of `mesh` (1-D, axis "pop"), each on its share of `queue` and of `genomes` (rows
    split evenly, `queue.agent` indexing its device's rows); one device without a mesh. Returns the per-item sums
    in queue order and the steps computed `[devices]`."""
    local = lambda q, g: run(q, g, **kwargs)  # noqa: E731
    if mesh is None or mesh.size == 1:
        return local(queue, genomes)
    split = PartitionSpec(POP_AXIS)
    # check_vma=False: the loop's carry starts from values built of replicated constants; no collective is used.
    return jax.shard_map(local, mesh=mesh, in_specs=(split, split), out_specs=split, check_vma=False)(queue, genomes)
