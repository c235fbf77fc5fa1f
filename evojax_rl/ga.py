"""The genetic algorithm: static `GAConfig`, numeric `GAParams`, `GAState` pytree; `init / ask / tell / step`.

One generation (`tell`), on the `[pop, D]` population and its `[pop]` fitness (maximised):

1. fitness for selection = fitness (+ frontier bonus, `evojax_rl.fitness.frontier`), then optionally shared
   (`evojax_rl.fitness.sharing`);
2. the `elites` fittest agents (by raw fitness) are carried over bit-identical and never mutated;
3. the other `pop - elites` places are children: parent pairs drawn by the selector, crossed over with
   probability `crossover_rate`, mutated with per-gene rate p_m;
4. each child is replaced by a fresh random agent with probability p_r(progress) (the paper's random agents).

Rates that decay are optax schedules over the generation count (`evojax_rl.schedules`), spanning
`config.generations`. All functions are pure, so `jax.jit`, `jax.lax.scan` over generations and `jax.vmap` over a
batch of `GAParams` (many runs in one program) all work.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import chex
import jax
import jax.numpy as jnp

from envs.core import Env
from evojax_rl import operators
from evojax_rl.fitness import frontier as frontier_fitness
from evojax_rl.fitness import sharing
from evojax_rl.operators import selection as selection_ops
from evojax_rl.policy import PolicySpec, random_genomes
from evojax_rl.rollout import RolloutStats, Shaping, evaluate
from evojax_rl.schedules import KINDS as SCHEDULE_KINDS
from evojax_rl.schedules import make_schedule


@dataclasses.dataclass(frozen=True)
class GAConfig:
    """Static choices and shapes (hashable; a change recompiles).

    Attributes:
      policy: the network every genome encodes.
      pop_size: agents per generation.
      generations: the run's planned length; schedules decay over it.
      episodes: evaluation episodes per agent and generation (fitness is their mean return).
      elites: agents carried over unchanged.
      selection: `truncation`, `tournament` or `roulette`.
      selection_size: truncation's breeding pool (the paper's "selection size").
      tournament_size: contestants per tournament draw.
      crossover: `single_point`, `multi_point`, `uniform` or `random`.
      crossover_points: cuts of `multi_point`.
      mutation: a mutation kind or a `+`-joined mixture, e.g. `random_reset+swap`.
      mutation_decay: schedule kind of the mutation rate and sigma.
      immigrant_decay: schedule kind of the random-agent probability p_r.
      sharing: whether selection uses shared fitness.
      sharing_reference: 0: exact niche counts over all pairs (chunked); n > 0: estimate against n sampled agents.
      frontier: whether selection adds the frontier exploration bonus.
      frontier_decay: schedule kind of the frontier weight.
      horizon_start: 0: full episodes. n > 0: episodes are cut at n steps at first, growing linearly to the
        env's time limit at `horizon_full` of the run (a truncation schedule; shapes stay static).
      horizon_full: fraction of the run after which episodes have their full length.
      chunk: agents evaluated at once per device.
      common_episodes: every agent of a generation plays the same episodes.
      compaction: shrink factors of the running-lane buffer during evaluation (`evojax_rl.rollout`); each level
        compiles the env step once more, so an env with a large step (LunarLander) may turn it off with ().
      skip_done: step only running lanes during evaluation (one compilation; for envs with an expensive step).
      refill: evaluate each device's episodes as a queue over `chunk * episodes` lanes (`rollout.evaluate`).
    """

    policy: PolicySpec
    pop_size: int = 1024
    generations: int = 100
    episodes: int = 1
    elites: int = 8
    selection: str = "tournament"
    selection_size: int = 64
    tournament_size: int = 4
    crossover: str = "uniform"
    crossover_points: int = 2
    mutation: str = "gaussian"
    mutation_decay: str = "constant"
    immigrant_decay: str = "gaussian"
    sharing: bool = False
    sharing_reference: int = 0
    frontier: bool = False
    frontier_decay: str = "constant"
    horizon_start: int = 0
    horizon_full: float = 0.5
    chunk: int = 4096
    common_episodes: bool = True
    compaction: tuple[int, ...] = (8, 8)
    skip_done: bool = False
    refill: bool = False

    def __post_init__(self):
        def fail(field, value, allowed):
            raise ValueError(f"{field}: {value!r} is not allowed; {allowed}")

        if self.pop_size < 2:
            fail("pop", self.pop_size, "it must be at least 2")
        if not 0 <= self.elites < self.pop_size:
            fail("elites", self.elites, f"it must be in [0, pop) = [0, {self.pop_size})")
        if self.generations < 1:
            fail("generations", self.generations, "it must be at least 1")
        if self.episodes < 1:
            fail("episodes", self.episodes, "it must be at least 1")
        if self.selection not in operators.SELECTORS:
            fail("selection.kind", self.selection, f"allowed: {', '.join(operators.SELECTORS)}")
        if self.selection == "truncation" and not 1 <= self.selection_size <= self.pop_size:
            fail("selection.size", self.selection_size, f"it must be in [1, pop] = [1, {self.pop_size}]")
        if self.selection == "tournament" and not 1 <= self.tournament_size <= self.pop_size:
            fail("selection.tournament_size", self.tournament_size, f"it must be in [1, pop] = [1, {self.pop_size}]")
        if self.crossover not in operators.CROSSOVERS:
            fail("crossover.kind", self.crossover, f"allowed: {', '.join(operators.CROSSOVERS)}")
        if self.crossover_points < 1:
            fail("crossover.points", self.crossover_points, "it must be at least 1")
        operators.parse_kind(self.mutation)
        for field, kind in (("mutation.decay", self.mutation_decay), ("immigrants.decay", self.immigrant_decay),
                            ("frontier.decay", self.frontier_decay)):
            if kind not in SCHEDULE_KINDS:
                fail(field, kind, f"allowed: {', '.join(SCHEDULE_KINDS)}")
        if self.sharing_reference < 0:
            fail("sharing.reference", self.sharing_reference, "it must be 0 (exact) or a positive sample size")
        if self.horizon_start < 0:
            fail("horizon.start", self.horizon_start, "it must be 0 (off) or a positive step count")
        if not 0.0 < self.horizon_full <= 1.0:
            fail("horizon.full_at", self.horizon_full, "it must be in (0, 1]")
        if self.chunk < 1:
            fail("eval.chunk", self.chunk, "it must be at least 1")
        if any(f < 2 for f in self.compaction):
            fail("eval.compaction", list(self.compaction), "each shrink factor must be at least 2 ([] turns it off)")

    @property
    def num_params(self) -> int:
        return self.policy.num_params


@chex.dataclass(frozen=True)
class GAParams:
    """Numeric hyperparameters (dynamic: vmap over a batch of these to run a sweep in one program).

    Attributes:
      crossover_rate: probability that a parent pair is crossed (paper: 0.6-0.8).
      mutation_rate: per-gene mutation probability p_m at the start of the run.
      mutation_sigma: gaussian mutation's step at the start of the run (genome units).
      mutation_decay_rate: decay parameter of `GAConfig.mutation_decay` (see `evojax_rl.schedules`).
      init_scale: random agents draw every gene from U(-init_scale, init_scale).
      immigrant_p_init: random-agent probability p_r at progress 0.
      immigrant_decay_rate: decay parameter of `GAConfig.immigrant_decay` (Gaussian: sigma).
      sharing_radius: niche radius in RMS per-gene distance.
      sharing_alpha: shape exponent of the sharing function.
      frontier_weight: weight of the frontier bonus at the start of the run.
      frontier_decay_rate: decay parameter of `GAConfig.frontier_decay`.
    """

    crossover_rate: Any = 0.5
    mutation_rate: Any = 0.1
    mutation_sigma: Any = 0.1
    mutation_decay_rate: Any = 0.1
    init_scale: Any = 1.0
    immigrant_p_init: Any = 0.0
    immigrant_decay_rate: Any = 0.3
    sharing_radius: Any = 0.1
    sharing_alpha: Any = 1.0
    frontier_weight: Any = 0.0
    frontier_decay_rate: Any = 0.1


def check_params(params: GAParams) -> None:
    """Raises ValueError naming the first out-of-range value of concrete `params`."""
    checks = (
        ("crossover.rate", params.crossover_rate, 0.0, 1.0),
        ("mutation.rate", params.mutation_rate, 0.0, 1.0),
        ("immigrants.p_init", params.immigrant_p_init, 0.0, 1.0),
        ("mutation.sigma", params.mutation_sigma, 0.0, None),
        ("sharing.radius", params.sharing_radius, 0.0, None),
        ("sharing.alpha", params.sharing_alpha, 0.0, None),
        ("frontier.weight", params.frontier_weight, 0.0, None),
        ("policy.init_scale", params.init_scale, 0.0, None),
        ("mutation.decay_rate", params.mutation_decay_rate, 0.0, None),
        ("immigrants.decay_rate", params.immigrant_decay_rate, 0.0, None),
        ("frontier.decay_rate", params.frontier_decay_rate, 0.0, None),
    )
    for field, value, low, high in checks:
        value = float(value)
        if not (value >= low and (high is None or value <= high)):
            allowed = f"[{low:g}, {high:g}]" if high is not None else f">= {low:g}"
            raise ValueError(f"{field}: {value:g} is out of range; allowed: {allowed}")


@chex.dataclass(frozen=True)
class GAState:
    """Everything a run needs to continue (a checkpoint is this pytree plus the config).

    Attributes:
      population: `[pop, D]` agents to evaluate next.
      fitness: `[pop]` raw fitness of the previous population (-inf before the first evaluation).
      best_genome: `[D]` fittest agent seen so far; `best_fitness` its fitness.
      generation: int32, generations told so far.
      key: PRNG key of the run.
      frontier_low, frontier_high: `[obs_size]` lowest / highest value of each observation dimension reached.
      env_steps: int32 `[2]` real env steps so far as (high, low) words of base 2**30 (no 64-bit ints on jax).
    """

    population: jax.Array
    fitness: jax.Array
    best_genome: jax.Array
    best_fitness: jax.Array
    generation: jax.Array
    key: jax.Array
    frontier_low: jax.Array
    frontier_high: jax.Array
    env_steps: jax.Array


_WORD = 2**30


def add_steps(counter: jax.Array, steps: jax.Array) -> jax.Array:
    """Adds `steps` (int32, < 2**30) to a (high, low) `[2]` counter."""
    low = counter[1] + steps
    return jnp.stack([counter[0] + low // _WORD, low % _WORD])


def total_steps(counter) -> int:
    """The (high, low) counter as a Python int."""
    high, low = (int(x) for x in counter)
    return high * _WORD + low


def init(key: jax.Array, config: GAConfig, params: GAParams) -> GAState:
    """A population of the paper's random agents."""
    k_pop, k_run = jax.random.split(key)
    obs_size = config.policy.obs_size
    return GAState(
        population=random_genomes(k_pop, config.pop_size, config.num_params, params.init_scale),
        fitness=jnp.full((config.pop_size,), -jnp.inf, jnp.float32),
        best_genome=jnp.zeros((config.num_params,), jnp.float32),
        best_fitness=jnp.float32(-jnp.inf),
        generation=jnp.int32(0),
        key=k_run,
        frontier_low=jnp.full((obs_size,), jnp.inf, jnp.float32),
        frontier_high=jnp.full((obs_size,), -jnp.inf, jnp.float32),
        env_steps=jnp.zeros((2,), jnp.int32),
    )


def ask(state: GAState, config: GAConfig, params: GAParams) -> jax.Array:
    """The `[pop, D]` population to evaluate."""
    del config, params
    return state.population


def _scheduled(kind, init_value, rate, config: GAConfig, generation):
    return make_schedule(kind, init_value, rate, config.generations)(generation)


def rates(state: GAState, config: GAConfig, params: GAParams) -> dict[str, jax.Array]:
    """The decayed rates in force for `state.generation`: p_m, sigma, p_r, frontier weight."""
    g = state.generation
    return dict(
        mutation_rate=_scheduled(config.mutation_decay, params.mutation_rate, params.mutation_decay_rate, config, g),
        mutation_sigma=_scheduled(config.mutation_decay, params.mutation_sigma, params.mutation_decay_rate, config, g),
        immigrant_p=_scheduled(config.immigrant_decay, params.immigrant_p_init, params.immigrant_decay_rate, config, g),
        frontier_weight=_scheduled(config.frontier_decay, params.frontier_weight, params.frontier_decay_rate,
                                   config, g),
    )


def tell(
    state: GAState,
    fitness: jax.Array,
    config: GAConfig,
    params: GAParams,
    stats: Optional[RolloutStats] = None,
    obs_scale: Optional[jax.Array] = None,
) -> GAState:
    """Breeds the next generation from the evaluated population (see the module docstring).

    Args:
      fitness: `[pop]` raw fitness of `ask(state)`'s population (NaN/inf count as the worst).
      stats: the evaluation's `RolloutStats`; needed when `config.frontier` (for the observation extremes) and to
        count env steps.
      obs_scale: `[obs_size]` scale of each observation dimension for the frontier bonus.
    """
    k_share, k_a, k_b, k_cross, k_mut, k_imm, k_next = jax.random.split(state.key, 7)
    now = rates(state, config, params)
    population = state.population
    fitness = selection_ops.finite_or_worst(jnp.asarray(fitness, jnp.float32))

    score = fitness
    frontier_low, frontier_high = state.frontier_low, state.frontier_high
    if stats is not None:
        if config.frontier:
            bonus = frontier_fitness.bonus(stats.obs_min, stats.obs_max, frontier_low, frontier_high, obs_scale)
            score = score + now["frontier_weight"] * bonus
        frontier_low, frontier_high = frontier_fitness.advance(stats.obs_min, stats.obs_max, frontier_low,
                                                               frontier_high)
    if config.sharing:
        score = sharing.share(k_share, score, population, params.sharing_radius, params.sharing_alpha,
                              config.sharing_reference)

    best = jnp.argmax(fitness)
    improved = fitness[best] > state.best_fitness
    elite_genomes = population[operators.elites(fitness, config.elites)]

    num_children = config.pop_size - config.elites
    pairs = -(-num_children // 2)
    select = operators.SELECTORS[config.selection]
    size = config.selection_size if config.selection == "truncation" else config.tournament_size
    first = population[select(k_a, score, pairs, size)]
    second = population[select(k_b, score, pairs, size)]
    child_a, child_b = operators.crossover(k_cross, first, second, config.crossover, params.crossover_rate,
                                           config.crossover_points)
    children = jnp.concatenate([child_a, child_b])[:num_children]
    children = operators.mutate(k_mut, children, config.mutation, now["mutation_rate"], now["mutation_sigma"],
                                params.init_scale)
    children, _ = operators.inject(k_imm, children, now["immigrant_p"], params.init_scale)

    return state.replace(
        population=jnp.concatenate([elite_genomes, children]),
        fitness=fitness,
        best_genome=jnp.where(improved, population[best], state.best_genome),
        best_fitness=jnp.where(improved, fitness[best], state.best_fitness),
        generation=state.generation + 1,
        key=k_next,
        frontier_low=frontier_low,
        frontier_high=frontier_high,
        env_steps=state.env_steps if stats is None else add_steps(state.env_steps, jnp.sum(stats.real_steps)),
    )


@dataclasses.dataclass(frozen=True)
class Task:
    """What `step` evaluates on: an env, its params, and the evaluation's options (static under jit).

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
        return jnp.asarray(self.env.obs_high, jnp.float32) - jnp.asarray(self.env.obs_low, jnp.float32)


def horizon(state: GAState, config: GAConfig, time_limit: int) -> jax.Array:
    """Episode step cap for `state.generation` (the truncation schedule; the full limit when it is off)."""
    if config.horizon_start <= 0:
        return jnp.int32(time_limit)
    progress = state.generation / (config.horizon_full * config.generations)
    grown = config.horizon_start + (time_limit - config.horizon_start) * jnp.minimum(progress, 1.0)
    return jnp.minimum(grown, time_limit).astype(jnp.int32)


def step(state: GAState, config: GAConfig, params: GAParams, task: Task) -> tuple[GAState, dict]:
    """Evaluates `ask(state)` on `task` and tells: one generation. Returns the new state and per-generation metrics.

    Metrics (scalars): `best`, `mean`, `std` of the raw fitness, `real_steps` and `computed_steps` of the
    evaluation, and the rates in force (`mutation_rate`, `mutation_sigma`, `immigrant_p`, `frontier_weight`).
    """
    k_eval, k_state = jax.random.split(state.key)
    population = ask(state, config, params)
    stats = evaluate(k_eval, population, task.env, config.policy, env_params=task.env_params,
                     episodes=config.episodes, chunk=config.chunk,
                     horizon=horizon(state, config, task.env.time_limit), common=config.common_episodes,
                     shaping=task.shaping, mesh=task.mesh, compaction=config.compaction,
                     skip_done=config.skip_done, refill=config.refill)
    fitness = selection_ops.finite_or_worst(stats.returns)
    metrics = dict(
        best=jnp.max(fitness),
        mean=jnp.mean(fitness),
        std=jnp.std(fitness),
        real_steps=jnp.sum(stats.real_steps),
        computed_steps=jnp.sum(stats.computed_steps),
        **rates(state, config, params),
    )
    new_state = tell(state.replace(key=k_state), stats.returns, config, params, stats=stats,
                     obs_scale=task.obs_scale)
    return new_state, metrics
