"""The genetic algorithm: static `GAConfig`, numeric `GAParams`, `GAState` pytree; `init / ask / tell`.

The strategy knows genomes and their fitness, not how fitness was obtained (evosax's split): evaluating a
population on an env is `evojax_rl.evaluation`, and a whole generation (ask, evaluate, tell) is
`evojax_rl.trainer.generation_step`.

One generation (`tell`), on the `[pop, D]` population and its `[pop]` fitness (maximised):

1. fitness for selection = fitness (+ frontier bonus, `evojax_rl.fitness.frontier`), then optionally shared
   (`evojax_rl.fitness.sharing`);
2. the `elites` fittest agents (by raw fitness) are carried over bit-identical and never mutated;
3. the other `pop - elites` places are children: parent pairs drawn by the selector, crossed over with
   probability `crossover_rate`, mutated with per-gene rate p_m;
4. each child is replaced by a fresh random agent with probability p_r(progress) (the paper's random agents).

Steps 3-4 run on `BREED_BLOCK` children at a time once the population is larger, so their temporaries (parents,
masks, random draws) stay those of one block however large the population grows.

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

from evojax_rl import operators, schema
from evojax_rl.fitness import frontier as frontier_fitness
from evojax_rl.fitness import sharing
from evojax_rl.operators import selection as selection_ops
from evojax_rl.policy import PolicySpec, random_genomes
from evojax_rl.schedules import KINDS as SCHEDULE_KINDS
from evojax_rl.schedules import make_schedule
from evojax_rl.schema import setting


@dataclasses.dataclass(frozen=True)
class GAConfig:
    """Static choices and shapes of the strategy (hashable; a change recompiles). How fitness is obtained is not
    the strategy's business: see `evojax_rl.evaluation`.

    The genome is either a policy's (`policy`: the RL path, `evojax_rl.trainer.evolve`) or a plain vector of
    `genome_size` genes for any black-box fitness that `ask` / `tell` serve (for a parameter pytree, flatten it
    with `jax.flatten_util.ravel_pytree` and pass the flat size: see `examples/`).

    Attributes:
      policy: the network every genome encodes (its genome length and observation size); None with
        `genome_size`.
      genome_size: genes per genome without a policy (None with `policy`).
      pop_size: agents per generation.
      generations: the run's planned length; schedules decay over it.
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
    """

    policy: Optional[PolicySpec] = None
    pop_size: int = setting(1024, "pop", "population size", low=2)
    generations: int = setting(100, "generations", "generations (also the length the schedules decay over)", low=1)
    elites: int = setting(8, "elites", "fittest agents carried over unchanged", low=0)
    selection: str = setting("tournament", "selection.kind", "parent selection",
                             choices=tuple(operators.SELECTORS))
    selection_size: int = setting(64, "selection.size", "truncation's breeding pool", low=1)
    tournament_size: int = setting(4, "selection.tournament_size", "contestants per tournament", low=1)
    crossover: str = setting("uniform", "crossover.kind", "crossover of a parent pair",
                             choices=tuple(operators.CROSSOVERS))
    crossover_points: int = setting(2, "crossover.points", "cuts of multi_point crossover", low=1)
    mutation: str = setting("gaussian", "mutation.kind", "mutation operator, or several applied in turn",
                            allowed_text=f"{', '.join(operators.MUTATORS)}, or a '+'-joined mixture such as "
                                         "random_reset+swap")
    mutation_decay: str = setting("constant", "mutation.decay", "schedule of p_m and sigma", choices=SCHEDULE_KINDS)
    immigrant_decay: str = setting("gaussian", "immigrants.decay", "schedule of the random-agent probability",
                                   choices=SCHEDULE_KINDS)
    sharing: bool = setting(False, "sharing.enabled", "fitness sharing on/off")
    sharing_reference: int = setting(0, "sharing.reference",
                                     "0: exact niche counts; n: estimate against n sampled agents", low=0)
    frontier: bool = setting(False, "frontier.enabled", "frontier exploration bonus on/off")
    frontier_decay: str = setting("constant", "frontier.decay", "schedule of the bonus weight", choices=SCHEDULE_KINDS)
    genome_size: Optional[int] = None

    def __post_init__(self):
        schema.check(self)
        if (self.policy is None) == (self.genome_size is None):
            raise ValueError("GAConfig: give either policy (an RL policy's genome) or genome_size (a plain genome)")
        if self.genome_size is not None and (isinstance(self.genome_size, bool) or not isinstance(
                self.genome_size, int) or self.genome_size < 1):
            raise ValueError(f"genome_size: {self.genome_size!r} is not allowed; allowed: an integer >= 1")
        if self.frontier and self.policy is None:
            raise ValueError("frontier.enabled: True is not allowed without a policy (the frontier is over "
                             "observations)")
        operators.parse_kind(self.mutation)
        if self.elites >= self.pop_size:
            raise ValueError(f"elites: {self.elites!r} is not allowed; allowed: < pop ({self.pop_size})")
        for key, value, used in (("selection.size", self.selection_size, self.selection == "truncation"),
                                 ("selection.tournament_size", self.tournament_size, self.selection == "tournament")):
            if used and value > self.pop_size:
                raise ValueError(f"{key}: {value!r} is not allowed; allowed: <= pop ({self.pop_size})")

    @property
    def num_params(self) -> int:
        """Genes per genome."""
        return self.genome_size if self.policy is None else self.policy.num_params

    @property
    def obs_size(self) -> int:
        """Observation entries the frontier tracks (0 without a policy)."""
        return 0 if self.policy is None else self.policy.obs_size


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

    crossover_rate: Any = setting(0.5, "crossover.rate", "probability a parent pair is crossed", low=0.0, high=1.0)
    mutation_rate: Any = setting(0.1, "mutation.rate", "per-gene mutation probability p_m", low=0.0, high=1.0)
    mutation_sigma: Any = setting(0.1, "mutation.sigma", "gaussian mutation step", low=0.0)
    mutation_decay_rate: Any = setting(0.1, "mutation.decay_rate", "decay parameter of the mutation schedule",
                                       low=0.0)
    init_scale: Any = setting(1.0, "policy.init_scale", "random agents draw genes from U(-s, s)", low=0.0)
    immigrant_p_init: Any = setting(0.0, "immigrants.p_init", "random-agent probability at the start",
                                    low=0.0, high=1.0)
    immigrant_decay_rate: Any = setting(0.3, "immigrants.decay_rate",
                                        "decay parameter (gaussian: sigma, exponential: fraction left)", low=0.0)
    sharing_radius: Any = setting(0.1, "sharing.radius", "niche radius (RMS per-gene distance)", low=0.0)
    sharing_alpha: Any = setting(1.0, "sharing.alpha", "sharing exponent", low=0.0)
    frontier_weight: Any = setting(0.0, "frontier.weight", "bonus weight at the start", low=0.0)
    frontier_decay_rate: Any = setting(0.1, "frontier.decay_rate", "decay parameter of the bonus schedule", low=0.0)


def check_params(params: GAParams) -> None:
    """Raises ValueError naming the first out-of-range value of concrete scalar `params`."""
    schema.check(params)


@chex.dataclass(frozen=True)
class GAState:
    """Everything a run needs to continue (a checkpoint is this pytree plus the config).

    Attributes:
      population: `[pop, D]` agents to evaluate next.
      fitness: `[pop]` raw fitness of the previous population (-inf before the first evaluation).
      best_genome: `[D]` fittest agent seen so far; `best_fitness` its fitness.
      generation: int32, generations told so far.
      key: PRNG key of the run.
      frontier_low, frontier_high: `[obs_size]` lowest / highest value of each observation dimension reached
        (`[0]` without a policy).
    """

    population: jax.Array
    fitness: jax.Array
    best_genome: jax.Array
    best_fitness: jax.Array
    generation: jax.Array
    key: jax.Array
    frontier_low: jax.Array
    frontier_high: jax.Array


def init(key: jax.Array, config: GAConfig, params: GAParams) -> GAState:
    """A population of the paper's random agents."""
    k_pop, k_run = jax.random.split(key)
    obs_size = config.obs_size
    return GAState(
        population=random_genomes(k_pop, config.pop_size, config.num_params, params.init_scale),
        fitness=jnp.full((config.pop_size,), -jnp.inf, jnp.float32),
        best_genome=jnp.zeros((config.num_params,), jnp.float32),
        best_fitness=jnp.float32(-jnp.inf),
        generation=jnp.int32(0),
        key=k_run,
        frontier_low=jnp.full((obs_size,), jnp.inf, jnp.float32),
        frontier_high=jnp.full((obs_size,), -jnp.inf, jnp.float32),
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
    obs_min: Optional[jax.Array] = None,
    obs_max: Optional[jax.Array] = None,
    obs_scale: Optional[jax.Array] = None,
) -> GAState:
    """Breeds the next generation from the evaluated population (see the module docstring).

    Args:
      fitness: `[pop]` raw fitness of `ask(state)`'s population (NaN/inf count as the worst).
      obs_min, obs_max: `[pop, obs_size]` extremes of the observations each agent saw while it was evaluated;
        they advance the frontier, and `config.frontier` needs them for its bonus.
      obs_scale: `[obs_size]` scale of each observation dimension for the frontier bonus.
    """
    k_share, k_a, k_b, k_cross, k_mut, k_imm, k_next = jax.random.split(state.key, 7)
    now = rates(state, config, params)
    population = state.population
    fitness = selection_ops.finite_or_worst(jnp.asarray(fitness, jnp.float32))

    score = fitness
    frontier_low, frontier_high = state.frontier_low, state.frontier_high
    if obs_min is not None:
        if config.frontier:
            bonus = frontier_fitness.bonus(obs_min, obs_max, frontier_low, frontier_high, obs_scale)
            score = score + now["frontier_weight"] * bonus
        frontier_low, frontier_high = frontier_fitness.advance(obs_min, obs_max, frontier_low, frontier_high)
    if config.sharing:
        score = sharing.share(k_share, score, population, params.sharing_radius, params.sharing_alpha,
                              config.sharing_reference)

    best = jnp.argmax(fitness)
    improved = fitness[best] > state.best_fitness
    elite_genomes = population[operators.elites(fitness, config.elites)]

    num_children = config.pop_size - config.elites
    keys = (k_a, k_b, k_cross, k_mut, k_imm)
    if num_children <= BREED_BLOCK:
        children = _breed(keys, num_children, population, score, config, params, now)
    else:
        # Bred BREED_BLOCK children at a time, so the temporaries (parents, masks, random draws: about ten copies
        # of what is bred) stay those of one block. CartPole-v1 at 2^20 agents: 3.5 GiB peak, 8.0 GiB when they
        # were bred at once (benchmarks/results/scaling-CartPole-v1.md).
        blocks = -(-num_children // BREED_BLOCK)
        children = jax.lax.map(
            lambda b: _breed(tuple(jax.random.fold_in(k, b) for k in keys), BREED_BLOCK, population, score, config,
                             params, now), jnp.arange(blocks))
        children = children.reshape(blocks * BREED_BLOCK, -1)[:num_children]

    return state.replace(
        population=jnp.concatenate([elite_genomes, children]),
        fitness=fitness,
        best_genome=jnp.where(improved, population[best], state.best_genome),
        best_fitness=jnp.where(improved, fitness[best], state.best_fitness),
        generation=state.generation + 1,
        key=k_next,
        frontier_low=frontier_low,
        frontier_high=frontier_high,
    )


# Children bred at a time (`tell`). Up to this many children the draws are those of one block; a larger population
# breeds block b with each of the generation's keys folded with b.
BREED_BLOCK = 32768


def _breed(keys, num_children: int, population: jax.Array, score: jax.Array, config: GAConfig, params: GAParams,
           now: dict) -> jax.Array:
    """`[num_children, D]` children of `population [pop, D]`: parent pairs selected by `score`, crossed, mutated,
    some replaced by random agents; `keys` are those of selection (two), crossover, mutation and immigrants."""
    k_a, k_b, k_cross, k_mut, k_imm = keys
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
    return operators.inject(k_imm, children, now["immigrant_p"], params.init_scale)[0]
