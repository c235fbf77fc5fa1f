"""Evaluation of a whole population: population x episodes x time in lockstep.

Agents whose episode has ended keep being stepped (shapes stay static) but are masked: they add no reward, no
length and no observation extremes. The population is split into chunks of `chunk` agents evaluated one after
another, so memory is bounded by the chunk; each chunk's time loop is a `lax.while_loop` that exits as soon as all
of its episodes are done, and once few episodes are still running it moves them into a smaller buffer
(compaction), so the masked lanes stop costing steps. No per-step state is kept. On several devices (`mesh`), each
device evaluates its shard of the population with its own chunks and early exit (`jax.shard_map`).
"""

from __future__ import annotations

import functools
from typing import Callable, Optional

import chex
import jax
import jax.numpy as jnp
from jax.sharding import Mesh, PartitionSpec

from envs import sparse
from envs.core import Env
from evojax_rl.policy import PolicySpec, apply, unflatten
from evojax_rl.sharding import POP_AXIS, pad_rows

# shaping(obs [..., O], action, reward [...], next_obs [..., O]) -> reward [...]: a reward-shaping hook applied
# to every step inside the rollout (fitness sees the shaped reward).
Shaping = Callable[[jax.Array, jax.Array, jax.Array, jax.Array], jax.Array]


@chex.dataclass(frozen=True)
class RolloutStats:
    """Per-agent statistics of one evaluation (means over its episodes, extremes over all of them).

    Attributes:
      returns: `[pop]` mean episode return (the unshaped fitness).
      episode_returns: `[pop, episodes]` the return of each episode.
      lengths: `[pop]` mean episode length in env steps.
      obs_min, obs_max: `[pop, obs_size]` per-dimension extremes of every observation the agent saw.
      real_steps: `int32 [pop]` env steps taken while the agent's episodes were running (summed over episodes).
      computed_steps: `int32 [devices * chunks]` env steps computed, masked ones included, per chunk (per device
        with `refill`).
    """

    returns: jax.Array
    episode_returns: jax.Array
    lengths: jax.Array
    obs_min: jax.Array
    obs_max: jax.Array
    real_steps: jax.Array
    computed_steps: jax.Array


def _episode_keys(key: jax.Array, agents: int, episodes: int, common: bool) -> jax.Array:
    """`[agents, episodes]` reset keys; with `common`, every agent plays the same episodes."""
    if common:
        return jnp.broadcast_to(jax.random.split(key, episodes)[None], (agents, episodes))
    return jax.random.split(key, agents * episodes).reshape(agents, episodes)


def _lane_step(env: Env, skip_done: bool):
    """`(keys, state, action, obs, done, env_params) -> env.step's outputs`, batched over one lane axis.

    One vmap over all lanes (not one per axis), so that the env's `envs.sparse` branches gather across the
    whole buffer. With `skip_done`, a finished lane keeps its observation and state and costs nothing: running
    lanes are stepped in buffers of a quarter of the lanes (`envs.sparse.branch`).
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
        return sparse.branch(~done, live, frozen, ops, width=0.25) if skip_done else live(ops)

    return jax.vmap(one, in_axes=(0, 0, 0, 0, 0, None))


def _step_key(k_step: jax.Array, t, lane) -> jax.Array:
    """The env key of lane id `lane` at episode time `t`: it depends on nothing else, so compaction and refilling
    do not change any episode."""
    return jax.random.fold_in(jax.random.fold_in(k_step, t), lane)


def _record(c, running, reward, obs) -> dict:
    """The episode sums of carry `c` (`ret`, `length`, `lo`, `hi`) after one step, counted where `running`."""
    seen = running[..., None]
    return dict(ret=c["ret"] + jnp.where(running, reward, 0.0), length=c["length"] + running.astype(jnp.int32),
                lo=jnp.where(seen, jnp.minimum(c["lo"], obs), c["lo"]),
                hi=jnp.where(seen, jnp.maximum(c["hi"], obs), c["hi"]))


def _step_lanes(c, layers, *, env: Env, env_params, spec: PolicySpec, horizon, k_step, shaping, stop_at,
                skip_done: bool):
    """Steps the lanes of carry `c` (arrays `[P, B, ...]`: agent `p`'s layers drive its `B` lanes) until the
    horizon, or until at most `stop_at` lanes are still running."""
    step = _lane_step(env, skip_done)
    step_key = jax.vmap(jax.vmap(_step_key, in_axes=(None, None, 0)), in_axes=(None, None, 0))
    lanes = c["done"].size
    grid = c["done"].shape
    flat = lambda tree: jax.tree.map(lambda x: x.reshape(lanes, *x.shape[len(grid):]), tree)  # noqa: E731
    unflat = lambda tree: jax.tree.map(lambda x: x.reshape(*grid, *x.shape[1:]), tree)  # noqa: E731

    def cond(c):
        return (c["t"] < horizon) & (jnp.sum(~c["done"]) > stop_at)

    def body(c):
        action = apply(spec, layers, c["obs"])
        keys = step_key(k_step, c["t"], c["lane"])
        out = step(*flat((keys, c["state"], action, c["obs"], c["done"])), env_params)
        obs, state, reward, terminated, truncated = unflat(out)
        if shaping is not None:
            reward = shaping(c["obs"], action, reward, obs)
        alive = ~c["done"]
        return dict(
            c,
            t=c["t"] + 1,
            computed=c["computed"] + (jnp.sum(alive, dtype=jnp.int32) if skip_done else lanes),
            obs=obs,
            state=state,
            done=c["done"] | terminated | truncated | (c["t"] + 1 >= horizon),
            **_record(c, alive, reward, obs),
        )

    return jax.lax.while_loop(cond, body, c)


_SCALARS = ("t", "computed")


def _per_lane(fn, *carries):
    """`fn` applied leaf by leaf to the per-lane entries of one or more carries (zipped); the scalar counters
    (`_SCALARS`) are taken from the last carry."""
    last = carries[-1]
    return {k: (last[k] if k in _SCALARS else jax.tree.map(fn, *(c[k] for c in carries))) for k in last}


def _run_compacting(c, genomes, factors: tuple[int, ...], **kwargs):
    """Runs lanes `[P, B]` to the end; whenever at most 1/factor of them are still running, the running ones
    are moved into a buffer `factor` times smaller and only that buffer is stepped from then on.

    Early in a run most episodes end long before the slowest one (random CartPole agents: ~20 of 500 steps), so
    without compaction most computed steps are masked. The gathers happen once per level, not per step.
    """
    lanes = c["done"].size
    factors = tuple(f for f in factors if f > 1)
    small = lanes // factors[0] if factors else 0
    layers = unflatten(kwargs["spec"], genomes[c["agent"][:, 0]])
    c = _step_lanes(c, layers, stop_at=small, **kwargs)
    if small < 1:
        return c
    flat = _per_lane(lambda x: x.reshape(lanes, *x.shape[2:]), c)
    running = jnp.argsort(flat["done"])[:small]  # stable: running lanes first
    sub = _run_compacting(_per_lane(lambda x: x[running][:, None], flat), genomes, factors[1:], **kwargs)
    merged = _per_lane(lambda full, part: full.at[running].set(part[:, 0]), flat, sub)
    return _per_lane(lambda x: x.reshape(c["done"].shape + x.shape[1:]), merged)


def _rollout_chunk(key, genomes, *, env: Env, env_params, episodes: int, common: bool, compaction: tuple[int, ...],
                   **kwargs):
    """Runs `genomes [C, D]` for `episodes` each; returns per-episode returns `[C, episodes]`, per-agent sums
    of lengths and extremes over episodes, and the steps computed."""
    agents = genomes.shape[0]
    k_reset, k_step = jax.random.split(key)
    reset_keys = _episode_keys(k_reset, agents, episodes, common)
    obs, state = jax.vmap(jax.vmap(env.reset, in_axes=(0, None)), in_axes=(0, None))(reset_keys, env_params)
    shape = (agents, episodes)
    carry = dict(t=jnp.int32(0), computed=jnp.int32(0), obs=obs, state=state, done=jnp.zeros(shape, bool),
                 ret=jnp.zeros(shape, jnp.float32), length=jnp.zeros(shape, jnp.int32), lo=obs, hi=obs,
                 lane=jnp.arange(agents * episodes).reshape(shape),
                 agent=jnp.broadcast_to(jnp.arange(agents)[:, None], shape))
    c = _run_compacting(carry, genomes, compaction, env=env, env_params=env_params, k_step=k_step, **kwargs)
    sums = (c["ret"], jnp.sum(c["length"], 1), jnp.min(c["lo"], 1), jnp.max(c["hi"], 1))
    return sums, c["computed"]


def _run_refilling(keys, genomes, *, env: Env, env_params, spec: PolicySpec, episodes: int, chunk: int, horizon,
                   common: bool, shaping, skip_done: bool):
    """Runs the `n * episodes` episodes of `genomes [n, D]` as a queue over `chunk * episodes` lanes: a lane whose
    episode ends starts the next queued episode in the same step, so lanes stay busy until the queue is empty.

    Each episode gets the reset key, step keys and lane id it has in the chunked schedule (`keys [chunks]`: the
    chunks' keys), so the results are the same. Returns (returns `[n, episodes]`, length sums `[n]`, extremes
    `[n, O]` x 2, steps computed `[1]`).
    """
    n = genomes.shape[0]
    items, per_chunk = n * episodes, chunk * episodes
    k_reset, k_step = jax.vmap(jax.random.split, out_axes=1)(keys)

    def per_item(k):  # [chunks, chunk, episodes, ...] -> queue order
        return k.reshape(-1, *k_step.shape[1:])[:items]

    reset_keys = per_item(jax.vmap(lambda k: _episode_keys(k, chunk, episodes, common))(k_reset))
    step_keys = per_item(jnp.broadcast_to(k_step[:, None, None], (*k_step.shape[:1], chunk, episodes,
                                                                  *k_step.shape[1:])))
    lane_ids = jnp.arange(items) % per_chunk
    width = min(per_chunk, items)
    step = _lane_step(env, skip_done)

    # Every episode's reset, computed up front in one batch (a reset costs more than half a LunarLander step;
    # per step only the few lanes that start an episode gather theirs).
    starts = jax.vmap(env.reset, in_axes=(0, None))(reset_keys, env_params)

    def start(item):
        """Reset observations, states and genomes `[width, ...]` for queue positions `item` (idle past the end)."""
        safe = jnp.minimum(item, items - 1)
        obs, state = jax.tree.map(lambda x: x[safe], starts)
        return obs, state, genomes[safe // episodes]

    def body(c):
        active = c["item"] < items
        safe = jnp.minimum(c["item"], items - 1)
        action = apply(spec, unflatten(spec, c["genome"]), c["obs"][:, None])[:, 0]
        key = jax.vmap(_step_key)(step_keys[safe], c["t"], lane_ids[safe])
        obs, state, reward, terminated, truncated = step(key, c["state"], action, c["obs"], ~active, env_params)
        if shaping is not None:
            reward = shaping(c["obs"], action, reward, obs)
        sums = _record(c, active, reward, obs)
        ended = active & (terminated | truncated | (c["t"] + 1 >= horizon))
        slot = jnp.where(ended, c["item"], items)  # lanes still running write out of bounds: dropped
        results = {k: c["results"][k].at[slot].set(v, mode="drop") for k, v in sums.items()}
        item = jnp.where(ended, c["next"] + jnp.cumsum(ended) - 1, c["item"])
        fresh = lambda new, old: jnp.where(ended.reshape(-1, *[1] * (old.ndim - 1)), new, old)  # noqa: E731
        obs, state, genome = jax.tree.map(fresh, start(item), (obs, state, c["genome"]))
        return dict(
            next=c["next"] + jnp.sum(ended, dtype=jnp.int32),
            computed=c["computed"] + (jnp.sum(active, dtype=jnp.int32) if skip_done else width),
            item=item, t=jnp.where(ended, 0, c["t"] + 1),
            obs=obs, state=state, genome=genome,
            ret=jnp.where(ended, 0.0, sums["ret"]), length=jnp.where(ended, 0, sums["length"]),
            lo=fresh(obs, sums["lo"]), hi=fresh(obs, sums["hi"]), results=results,
        )

    item = jnp.arange(width, dtype=jnp.int32)
    obs, state, genome = start(item)
    zeros = jnp.zeros((items,), jnp.float32)
    carry = dict(next=jnp.int32(width), computed=jnp.int32(0), item=item, t=jnp.zeros((width,), jnp.int32),
                 obs=obs, state=state, genome=genome, ret=jnp.zeros((width,), jnp.float32),
                 length=jnp.zeros((width,), jnp.int32), lo=obs, hi=obs,
                 results=dict(ret=zeros, length=zeros.astype(jnp.int32), lo=jnp.zeros((items, obs.shape[-1])),
                              hi=jnp.zeros((items, obs.shape[-1]))))
    c = jax.lax.while_loop(lambda c: jnp.any(c["item"] < items), body, carry)
    per_agent = {k: v.reshape(n, episodes, *v.shape[1:]) for k, v in c["results"].items()}
    return (per_agent["ret"], jnp.sum(per_agent["length"], 1), jnp.min(per_agent["lo"], 1),
            jnp.max(per_agent["hi"], 1)), c["computed"][None]


def _evaluate_local(key, population, *, chunk: int, episodes: int, refill: bool, **kwargs):
    """Evaluates `population [n, D]` on one device, chunk after chunk or as one queue (`refill`); returns
    `RolloutStats`."""
    n, dim = population.shape
    chunk = min(chunk, n)
    padded = -(-n // chunk) * chunk
    keys = jax.random.split(key, padded // chunk)
    if kwargs["common"]:
        keys = jnp.broadcast_to(key, keys.shape)  # the same episodes in every chunk
    if refill:
        kwargs.pop("compaction")
        (ret, length, lo, hi), computed = _run_refilling(keys, population, episodes=episodes, chunk=chunk, **kwargs)
    else:
        chunks = jnp.pad(population, ((0, padded - n), (0, 0))).reshape(padded // chunk, chunk, dim)
        run = functools.partial(_rollout_chunk, episodes=episodes, **kwargs)
        sums, computed = jax.lax.map(lambda a: run(a[0], a[1]), (keys, chunks))
        ret, length, lo, hi = (x.reshape(padded, *x.shape[2:])[:n] for x in sums)
    return RolloutStats(
        returns=jnp.mean(ret, 1),
        episode_returns=ret,
        lengths=length.astype(jnp.float32) / episodes,
        obs_min=lo,
        obs_max=hi,
        real_steps=length,
        computed_steps=computed.astype(jnp.int32),
    )


def evaluate(
    key: jax.Array,
    population: jax.Array,
    env: Env,
    spec: PolicySpec,
    *,
    env_params=None,
    episodes: int = 1,
    chunk: int = 4096,
    horizon=None,
    common: bool = True,
    shaping: Optional[Shaping] = None,
    mesh: Optional[Mesh] = None,
    compaction: tuple[int, ...] = (8, 8),
    skip_done: bool = False,
    refill: bool = False,
) -> RolloutStats:
    """Evaluates every agent of `population [pop, D]` on `episodes` episodes of `env`.

    Args:
      key: PRNG key for resets and env randomness.
      env_params: the env's `Params` (default: `env.default_params`).
      episodes: episodes per agent; fitness is their mean return.
      chunk: agents evaluated at once per device (bounds memory).
      horizon: optional step cap below the env's time limit (may be traced: truncation schedules).
      common: every agent plays the same episodes (same reset keys), which makes their returns comparable.
      shaping: optional reward-shaping hook (`Shaping`).
      mesh: a 1-D `jax.sharding.Mesh` with axis `"pop"`; `pop` must divide by its size.
      compaction: shrink factors of the running-lane buffer (see `_run_compacting`); () turns compaction off.
        It changes no result, only how many masked steps are computed.
      skip_done: step only the running lanes, every step (`_lane_step`): for envs whose step is expensive, where
        it costs one trace of the step rather than one per compaction level. It changes no result;
        `computed_steps` then counts running lanes only (the buffers' padding lanes are not counted).
      refill: run each device's episodes as a queue over `chunk * episodes` lanes (`_run_refilling`): a lane
        whose episode ends starts the next one, so no lane idles until the queue runs dry and the slowest
        episode of a chunk no longer holds up the rest. It changes no result; `compaction` is then unused and
        `computed_steps` has one entry per device.
    """
    env_params = env.default_params if env_params is None else env_params
    horizon = env.time_limit if horizon is None else horizon
    local = functools.partial(_evaluate_local, env=env, env_params=env_params, spec=spec, episodes=episodes,
                              chunk=chunk, horizon=horizon, common=common, shaping=shaping,
                              compaction=tuple(compaction), skip_done=skip_done, refill=refill)
    if mesh is None or mesh.size == 1:
        return local(key, population)
    pop = PartitionSpec(POP_AXIS)

    def sharded(key, population):
        if not common:
            key = jax.random.fold_in(key, jax.lax.axis_index(POP_AXIS))
        return local(key, population)

    # check_vma=False: with common episodes the reset states are replicated while the rollout's carry varies
    # across devices; no collective is used, so the replication check has nothing to protect.
    return jax.shard_map(sharded, mesh=mesh, in_specs=(PartitionSpec(), pop), out_specs=pop,
                         check_vma=False)(key, population)


def episode_returns(key: jax.Array, genomes: jax.Array, env: Env, spec: PolicySpec, episodes: int, *, env_params=None,
                    chunk: int = 4096, skip_done: bool = False, refill: bool = False,
                    mesh: Optional[Mesh] = None) -> jax.Array:
    """`[n, episodes]` returns of `genomes [n, D]` on the same `episodes` random episodes for every genome (so
    candidates are compared on equal terms), all in one lockstep rollout of about `chunk` lanes at a time
    (for champion checks and `evojax-rl eval`). No lane compaction: it would compile the env again.

    With `mesh`, the genomes are split over its devices, padded to a multiple of its size by repeating the last
    one. Every genome still plays the same episodes: the returns equal one device's for CartPole (tested); for
    LunarLander they differ in the last bits (XLA rounds the env's gathered buffers differently; the 9 champion
    candidates' 100-episode means agreed to 2 decimals, ad hoc).
    """
    padded, _ = pad_rows(genomes, mesh.size if mesh is not None else 1)
    stats = evaluate(key, padded, env, spec, env_params=env_params, episodes=episodes,
                     chunk=max(1, chunk // episodes), common=True, compaction=(), skip_done=skip_done,
                     refill=refill, mesh=mesh)
    return stats.episode_returns[:genomes.shape[0]]
