"""How a generation's fitness is obtained: the evaluation settings (`EvalConfig`), what to evaluate on (`Task`)
and the episode-length schedule (`horizon`). The lockstep rollout itself is `evojax_rl.rollout`.

None of the lane schedules (`chunk`, `compaction`, `skip_done`, `refill`) changes a result, only how many masked
steps are computed and how often the env step is compiled (`tests/test_rollout.py`), up to float32 rounding: each
compaction level is a copy of the env step compiled for its own buffer size, which XLA may fuse, and so round,
differently (seen once: in 4 CartPole-v1 generations of 1,000 agents x 2 episodes, one episode was a step longer
with compaction [2, 2, 2] than with [8, 8]; the populations bred from them were the same).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import jax
import jax.numpy as jnp

from envs.core import Env
from evojax_rl import schema
from evojax_rl.lanes import LaneBuffers
from evojax_rl.policy import PolicySpec
from evojax_rl.rollout import RolloutStats, Shaping, evaluate
from evojax_rl.schema import setting


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Static evaluation settings (hashable; a change recompiles).

    Attributes:
      episodes: evaluation episodes per agent and generation (fitness is their mean return).
      horizon_start: 0: full episodes. n > 0: episodes are cut at n steps at first, growing linearly to the
        env's time limit at `horizon_full` of the run (a truncation schedule; shapes stay static).
      horizon_full: fraction of the run after which episodes have their full length.
      chunk: agents evaluated at once per device.
      common_episodes: every agent of a generation plays the same episodes.
      compaction: shrink factors of the running-lane buffer (`rollout.evaluate`); each level compiles the env step
        once more, so an env with a large step (LunarLander) may turn it off with ().
      skip_done: step only running lanes (one compilation; for envs with an expensive step).
      tail_lanes: with `skip_done`, at most this many running lanes step in a buffer of their own rather than in
        one of half the lanes (0: off). It compiles the env step once more (LunarLander: ~40 s) and speeds up the
        end of an evaluation, where a few long episodes are left (`lanes.lane_step`).
      refill: evaluate each device's episodes as a queue over `chunk * episodes` lanes (`rollout.evaluate`).
    """

    episodes: int = setting(1, "episodes", "evaluation episodes per agent and generation", low=1)
    horizon_start: int = setting(0, "horizon.start", "0: full episodes; n: episodes cut at n steps at first", low=0)
    horizon_full: float = setting(0.5, "horizon.full_at", "fraction of the run after which episodes are full length",
                                  above=0.0, high=1.0)
    chunk: int = setting(4096, "eval.chunk", "agents evaluated at once per device", low=1)
    common_episodes: bool = setting(True, "eval.common_episodes", "all agents of a generation play the same episodes")
    compaction: tuple[int, ...] = setting((8, 8), "eval.compaction",
                                          "shrink factors of the running-lane buffer ([]: off)", low=2)
    skip_done: bool = setting(False, "eval.skip_done",
                              "step only running lanes (one compilation; for expensive env steps)")
    tail_lanes: int = setting(0, "eval.tail_lanes", "with skip_done: at most this many running lanes step in a "
                              "buffer of their own (0: off; compiles the env step once more)", low=0)
    refill: bool = setting(False, "eval.refill", "a lane whose episode ends starts the next queued one (no idle lanes)")

    def __post_init__(self):
        schema.check(self)
        if self.tail_lanes and not self.skip_done:  # the narrow buffer is one of the skip's
            raise ValueError(f"eval.tail_lanes: {self.tail_lanes!r} is not allowed without eval.skip_done; "
                             "allowed: 0, or set eval.skip_done=true")

    @property
    def lane_buffers(self) -> LaneBuffers:
        """The lanes each env step computes, and in which buffers (`skip_done`, `tail_lanes`)."""
        return LaneBuffers(self.skip_done, self.tail_lanes)


@dataclasses.dataclass(frozen=True)
class Task:
    """What a population is evaluated on: an env, its params, and the rollout's options (static under jit).

    Attributes:
      env: the `envs.Env`.
      env_params: its `Params` (None: the env's defaults).
      shaping: optional reward-shaping hook applied inside the rollout.
      mesh: optional 1-D device mesh (axis "pop") to shard the population over.
    """

    env: Env
    env_params: Any = None
    shaping: Optional[Shaping] = None
    mesh: Any = None

    @property
    def obs_scale(self) -> jax.Array:
        """`[obs_size]` the typical range of each observation entry (the frontier bonus's units)."""
        return jnp.asarray(self.env.obs_high, jnp.float32) - jnp.asarray(self.env.obs_low, jnp.float32)


def horizon(config: EvalConfig, generation, generations: int, time_limit: int) -> jax.Array:
    """int32 episode step cap in `generation` of a `generations`-long run (the truncation schedule; the full
    `time_limit` when it is off)."""
    if config.horizon_start <= 0:
        return jnp.int32(time_limit)
    progress = generation / (config.horizon_full * generations)
    grown = config.horizon_start + (time_limit - config.horizon_start) * jnp.minimum(progress, 1.0)
    return jnp.minimum(grown, time_limit).astype(jnp.int32)


def evaluate_population(key: jax.Array, population: jax.Array, spec: PolicySpec, config: EvalConfig, task: Task,
                        step_cap) -> RolloutStats:
    """Every agent of `population [pop, D]` (genomes of `spec`) on `config.episodes` episodes of `task`, cut at
    `step_cap` steps (`horizon`)."""
    return evaluate(key, population, task.env, spec, env_params=task.env_params, episodes=config.episodes,
                    chunk=config.chunk, horizon=step_cap, common=config.common_episodes, shaping=task.shaping,
                    mesh=task.mesh, compaction=config.compaction, skip_done=config.skip_done,
                    tail_lanes=config.tail_lanes, refill=config.refill)
