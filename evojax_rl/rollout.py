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

from envs.core import Env
from evojax_rl import episode_queue
from evojax_rl.lanes import LaneBuffers, episode_keys, lane_step, lanes_stepped, record, step_key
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


def _step_lanes(c, layers, *, env: Env, env_params, spec: PolicySpec, horizon, k_step, shaping, stop_at,
                buffers: LaneBuffers):
    """Steps the lanes of carry `c` (arrays `[P, B, ...]`: agent `p`'s layers drive its `B` lanes) until the
    horizon, or until at most `stop_at` lanes are still running."""
    step = lane_step(env, buffers)
    keys_of = jax.vmap(jax.vmap(step_key, in_axes=(None, None, 0)), in_axes=(None, None, 0))
    lanes = c["done"].size
    grid = c["done"].shape
    flat = lambda tree: jax.tree.map(lambda x: x.reshape(lanes, *x.shape[len(grid):]), tree)  # noqa: E731
    unflat = lambda tree: jax.tree.map(lambda x: x.reshape(*grid, *x.shape[1:]), tree)  # noqa: E731

    def cond(c):
        return (c["t"] < horizon) & (jnp.sum(~c["done"]) > stop_at)

    def body(c):
        action = apply(spec, layers, c["obs"])
        keys = keys_of(k_step, c["t"], c["lane"])
        out = step(*flat((keys, c["state"], action, c["obs"], c["done"])), env_params)
        obs, state, reward, terminated, truncated = unflat(out)
        if shaping is not None:
            reward = shaping(c["obs"], action, reward, obs)
        alive = ~c["done"]
        return dict(
            c,
            t=c["t"] + 1,
            computed=c["computed"] + lanes_stepped(alive.reshape(-1), buffers),
            obs=obs,
            state=state,
            done=c["done"] | terminated | truncated | (c["t"] + 1 >= horizon),
            **record(c, alive, reward, obs),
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
    reset_keys = episode_keys(k_reset, agents, episodes, common)
    obs, state = jax.vmap(jax.vmap(env.reset, in_axes=(0, None)), in_axes=(0, None))(reset_keys, env_params)
    shape = (agents, episodes)
    carry = dict(t=jnp.int32(0), computed=jnp.int32(0), obs=obs, state=state, done=jnp.zeros(shape, bool),
                 ret=jnp.zeros(shape, jnp.float32), length=jnp.zeros(shape, jnp.int32), lo=obs, hi=obs,
                 lane=jnp.arange(agents * episodes).reshape(shape),
                 agent=jnp.broadcast_to(jnp.arange(agents)[:, None], shape))
    c = _run_compacting(carry, genomes, compaction, env=env, env_params=env_params, k_step=k_step, **kwargs)
    sums = (c["ret"], jnp.sum(c["length"], 1), jnp.min(c["lo"], 1), jnp.max(c["hi"], 1))
    return sums, c["computed"]


def _evaluate_local(key, population, *, chunk: int, episodes: int, refill: bool, **kwargs):
    """Evaluates `population [n, D]` on one device, chunk after chunk or as one queue (`refill`); returns
    `RolloutStats`."""
    n, dim = population.shape
    if refill:
        kwargs.pop("compaction")
        queue = episode_queue.population_queue(key, n, episodes, chunk, kwargs.pop("common"))
        sums, computed = episode_queue.run(queue, population, lanes=episode_queue.lanes(n, episodes, chunk),
                                           **kwargs)
        ret, length, lo, hi = episode_queue.per_agent(sums, n, episodes)
    else:
        chunk = min(chunk, n)
        padded = -(-n // chunk) * chunk
        keys = jax.random.split(key, padded // chunk)
        if kwargs["common"]:
            keys = jnp.broadcast_to(key, keys.shape)  # the same episodes in every chunk
        chunks = jnp.pad(population, ((0, padded - n), (0, 0))).reshape(padded // chunk, chunk, dim)
        run = functools.partial(_rollout_chunk, episodes=episodes, **kwargs)
        sums, computed = jax.lax.map(lambda a: run(a[0], a[1]), (keys, chunks))
        ret, length, lo, hi = (x.reshape(padded, *x.shape[2:])[:n] for x in sums)
    return rollout_stats(ret, length, lo, hi, computed, episodes)


def rollout_stats(ret, length, lo, hi, computed, episodes: int) -> RolloutStats:
    """`RolloutStats` from per-episode returns `[n, episodes]`, per-agent length sums `[n]`, observation extremes
    `[n, O]` x 2 and the steps computed (any shape)."""
    return RolloutStats(returns=jnp.mean(ret, 1), episode_returns=ret, lengths=length.astype(jnp.float32) / episodes,
                        obs_min=lo, obs_max=hi, real_steps=length, computed_steps=computed.astype(jnp.int32))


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
    tail_lanes: int = 0,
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
      skip_done: step only the running lanes, every step, in buffers of half the lanes (`lanes.LaneBuffers`):
        for envs whose step is expensive, where it costs one trace of the step rather than one per compaction
        level. It changes no result; `computed_steps` then counts the lanes the step computes
        (`lanes.lanes_stepped`: the running lanes' buffers with their padding).
      tail_lanes: with `skip_done`, at most this many running lanes step in a buffer of their own
        (`lanes.LaneBuffers`; 0: off). It compiles the step once more and changes no result.
      refill: run each device's episodes as a queue over `chunk * episodes` lanes (`evojax_rl.episode_queue`): a lane
        whose episode ends starts the next one, so no lane idles until the queue runs dry and the slowest
        episode of a chunk no longer holds up the rest. It changes no result; `compaction` is then unused and
        `computed_steps` has one entry per device.
    """
    env_params = env.default_params if env_params is None else env_params
    horizon = env.time_limit if horizon is None else horizon
    local = functools.partial(_evaluate_local, env=env, env_params=env_params, spec=spec, episodes=episodes,
                              chunk=chunk, horizon=horizon, common=common, shaping=shaping,
                              compaction=tuple(compaction), buffers=LaneBuffers(skip_done, tail_lanes),
                              refill=refill)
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


def returns_chunk(chunk: int, episodes: int) -> int:
    """Agents per block in `episode_returns`: about `chunk` lanes, whatever the episodes per agent."""
    return max(1, chunk // episodes)


def episode_returns(key: jax.Array, genomes: jax.Array, env: Env, spec: PolicySpec, episodes: int, *, env_params=None,
                    chunk: int = 4096, skip_done: bool = False, tail_lanes: int = 0, refill: bool = False,
                    mesh: Optional[Mesh] = None) -> jax.Array:
    """`[n, episodes]` returns of `genomes [n, D]` on the same `episodes` random episodes for every genome (so
    candidates are compared on equal terms), all in one lockstep rollout of about `chunk` lanes at a time
    (for champion checks). No lane compaction: it would compile the env again.

    With `mesh`, the genomes are split over its devices, padded to a multiple of its size by repeating the last
    one. Every genome still plays the same episodes: the returns equal one device's for CartPole (tested); for
    LunarLander they differ in the last bits (XLA rounds the env's gathered buffers differently; the 9 champion
    candidates' 100-episode means agreed to 2 decimals, ad hoc).
    """
    padded, _ = pad_rows(genomes, mesh.size if mesh is not None else 1)
    stats = evaluate(key, padded, env, spec, env_params=env_params, episodes=episodes,
                     chunk=returns_chunk(chunk, episodes), common=True, compaction=(), skip_done=skip_done,
                     tail_lanes=tail_lanes, refill=refill, mesh=mesh)
    return stats.episode_returns[:genomes.shape[0]]


def spread_returns(key: jax.Array, genome: jax.Array, env: Env, spec: PolicySpec, episodes: int, *,
                   env_params=None, chunk: int = 4096, skip_done: bool = False,
                   mesh: Optional[Mesh] = None) -> jax.Array:
    """`[episodes]` returns of one `genome [D]` on the episodes `episode_returns` gives it, the episodes split over
    the devices of `mesh` (for `evojax-rl eval`: one genome, every device busy).

    Each episode is an item of `episode_returns`' queue, played with its own reset key, step keys and lane id
    wherever it runs, so the split changes no episode (CartPole: the returns of one device, tested).
    """
    devices = 1 if mesh is None else mesh.size
    queue = episode_queue.population_queue(key, 1, episodes, returns_chunk(chunk, episodes), True)
    share = -(-episodes // devices)
    # Device d plays items d * share ...; past the last episode its share repeats it, not played (count).
    take = jnp.minimum(jnp.arange(devices * share), episodes - 1)
    count = jnp.clip(episodes - share * jnp.arange(devices, dtype=jnp.int32), 0, share)
    queue = queue.replace(agent=jnp.zeros(devices * share, jnp.int32), reset_key=queue.reset_key[take],
                          step_key=queue.step_key[take], lane=queue.lane[take], count=count)
    genomes = jnp.broadcast_to(genome, (devices, genome.shape[0]))  # one copy per device, its row 0
    sums, _ = episode_queue.run_sharded(queue, genomes, mesh=mesh, env=env,
                                        env_params=env.default_params if env_params is None else env_params,
                                        spec=spec, lanes=share, horizon=env.time_limit, shaping=None,
                                        buffers=LaneBuffers(skip_done))
    return sums["ret"][:episodes]  # item p < episodes is episode p
