"""One generation of the GA on a task: ask, evaluate, tell. Pure functions, so they can be jitted, scanned over
generations (`evojax_rl.experiments`) or vmapped over a batch of `GAParams`."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from evojax_rl import ga
from evojax_rl.evaluation import EvalConfig, Task, evaluate_population, horizon
from evojax_rl.ga import GAConfig, GAParams, GAState
from evojax_rl.operators import finite_or_worst
from evojax_rl.rollout import RolloutStats


def generation_step(state: GAState, config: GAConfig, params: GAParams, evaluation: EvalConfig,
                    task: Task) -> tuple[GAState, dict]:
    """Evaluates `ga.ask(state)` on `task` and tells the GA; returns the new state and `finish`'s metrics."""
    k_eval, state = split_key(state)
    step_cap = horizon(evaluation, state.generation, config.generations, task.env.time_limit)
    stats = evaluate_population(k_eval, ga.ask(state, config, params), config.policy, evaluation, task, step_cap)
    return finish(state, stats, config, params, task)


def split_key(state: GAState) -> tuple[jax.Array, GAState]:
    """(the key of this generation's evaluation, `state` with the key its `tell` draws from)."""
    k_eval, k_state = jax.random.split(state.key)
    return k_eval, state.replace(key=k_state)


def finish(state: GAState, stats: RolloutStats, config: GAConfig, params: GAParams, task: Task) -> tuple[GAState, dict]:
    """Tells the GA the evaluation `stats` of `state`'s population. Returns the new state and metrics (scalars):
    `best`, `mean`, `std` of the raw fitness, `real_steps` (env steps of running episodes) and `computed_steps` of
    the evaluation, and the rates in force (`mutation_rate`, `mutation_sigma`, `immigrant_p`, `frontier_weight`)."""
    fitness = finite_or_worst(stats.returns)
    metrics = dict(
        best=jnp.max(fitness),
        mean=jnp.mean(fitness),
        std=jnp.std(fitness),
        real_steps=jnp.sum(stats.real_steps),
        computed_steps=jnp.sum(stats.computed_steps),
        **ga.rates(state, config, params),
    )
    new_state = ga.tell(state, stats.returns, config, params, obs_min=stats.obs_min, obs_max=stats.obs_max,
                        obs_scale=task.obs_scale)
    return new_state, metrics
