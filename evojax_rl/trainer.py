"""The training loop: the stopping rules (`Termination`) and `evolve`, which compiles a run's programs once
(`evojax_rl.programs`), steps generation by generation and stops on the first rule that fires.

`evolve` is the library's high-level entry point. It reports each generation to an optional
`progress_fn(generation, metrics)` (brax-style), so callers log or draw progress bars without the loop printing
anything itself, tells an optional `status_fn(line)` when it evaluates the champion between or after the
generations (seconds with no generation to show), and hands an optional `snapshot_fn` the run's `Snapshot` after
each generation, which `evojax_rl.checkpoint` saves and `evolve(..., init_state=snapshot)` continues
bit-identically. Compile time and run time are measured separately.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs.core import Env
from evojax_rl import compile_cache, ga, hosts, programs, schema
from evojax_rl.evaluation import EvalConfig, Task
from evojax_rl.ga import GAConfig, GAParams, GAState
from evojax_rl.operators import elites
from evojax_rl.rollout import Shaping
from evojax_rl.schema import setting
from evojax_rl.sharding import default_mesh, to_host

ProgressFn = Callable[[int, dict[str, Any]], None]
StatusFn = Callable[[str], None]


@dataclasses.dataclass
class Snapshot:
    """A run between two generations: all `evolve` needs to continue it as if it had never stopped.

    Attributes:
      state: the `GAState` after the last generation told (its `population` is the next one to evaluate).
      evaluated: `[pop, D]` the population `state.fitness` scored, where the champion candidates are picked.
      history: the metrics of every generation so far (plain Python numbers).
      run_s: seconds of generation loop so far (the time budget counts them).
      stop_reason: why the run stopped, once a stopping rule has fired (the loop then runs no more generations).
    """

    state: GAState
    evaluated: jax.Array
    history: list[dict[str, float]]
    run_s: float = 0.0
    stop_reason: Optional[str] = None


@dataclasses.dataclass(frozen=True)
class Termination:
    """When a run stops (whichever comes first), and how its champion is picked.

    Attributes:
      generations: generation count.
      time_budget: wall-clock seconds for the generation loop (0: none).
      target: stop once the generation's best agent reaches this mean return over `eval_episodes` fresh
        evaluation episodes (None: no target).
      stagnation: stop after this many generations without a new best fitness (0: never).
      check_every: the target is checked on generations 0, K, 2K, ... only (a check plays `candidates + 1`
        agents' `eval_episodes` episodes to pick the winner and the winner's own `eval_episodes` to score it, on
        LunarLander about a generation's time).
      eval_episodes: episodes of the target check and of the final champion evaluation (a run stopped by its
        target keeps the passing check's winner and score, without a final evaluation).
      candidates: how many of the generation's fittest agents (by training fitness) are re-evaluated on
        `eval_episodes` fresh episodes for those checks, beside the best genome so far.
    """

    generations: int = setting(100, "generations", "generations (also the length the schedules decay over)", low=1)
    time_budget: float = setting(0.0, "termination.time_budget", "wall-clock seconds (0: none)", low=0.0)
    target: Optional[float] = setting(None, "termination.target", "stop at this evaluated mean return", kind=float,
                                      optional=True)
    stagnation: int = setting(0, "termination.stagnation",
                              "stop after this many generations without improvement (0: never)", low=0)
    check_every: int = setting(1, "termination.check_every", "check the target on every K-th generation only",
                               low=1)
    eval_episodes: int = setting(100, "eval.episodes", "episodes of the target check and the final evaluation",
                                 low=1)
    candidates: int = setting(8, "eval.candidates",
                              "fittest agents re-evaluated for those (with the best genome so far)", low=1)

    def __post_init__(self):
        schema.check(self)

    def checks_target(self, generation: int, best: float) -> bool:
        """Whether the champion is checked against the target after `generation`, whose best fitness was `best`."""
        return self.target is not None and best >= self.target and generation % self.check_every == 0


@dataclasses.dataclass
class Result:
    """What `evolve` returns.

    Attributes:
      state: the final `GAState`.
      champion: `[D]` float32 numpy genome: after a target stop the winner of the check that passed, otherwise
        the best of the candidates re-evaluated at the end (`best_candidate`).
      champion_score: its mean return over `termination.eval_episodes` fresh episodes (at least the target after a
        target stop).
      champion_std: the standard deviation of those returns.
      history: one metrics dict per generation (plain Python numbers).
      stop_reason: "generations", "target", "time_budget" or "stagnation".
      compile_s: seconds spent compiling (or loading from the persistent cache); run_s: seconds of the generation
        loop (compile excluded).
      compile_cache: what the persistent compilation cache did for this run's programs: "off", "hit", "miss" or
        "partial" (`compile_cache.CacheUse.status`).
      env_steps: real env steps of the training generations (evaluation episodes excluded).
      check_s: seconds of `run_s` spent in target checks (a checked generation's `check_s` in `history`), whose
        episodes `env_steps` does not count.
    """

    state: GAState
    champion: np.ndarray
    champion_score: float
    champion_std: float
    history: list[dict[str, float]]
    stop_reason: str
    compile_s: float
    run_s: float
    env_steps: int
    compile_cache: str = "off"
    check_s: float = 0.0


def evolve(
    env: Union[str, Env],
    config: GAConfig,
    params: GAParams,
    termination: Optional[Termination] = None,
    *,
    evaluation: Optional[EvalConfig] = None,
    seed: int = 0,
    env_params=None,
    shaping: Optional[Shaping] = None,
    progress_fn: Optional[ProgressFn] = None,
    status_fn: Optional[StatusFn] = None,
    init_state: Optional[Snapshot] = None,
    snapshot_fn: Optional[Callable[[Snapshot], None]] = None,
    mesh="auto",
    layout: Optional[str] = None,
) -> Result:
    """Evolves a policy for `env` (an `envs.Env` or a Gymnasium id) and returns the champion.

    `evaluation` (default `EvalConfig()`) says how each generation is evaluated; `termination` (default: run
    `config.generations`) when to stop and how the champion is picked.

    `status_fn(line)`, if given, is called with "evaluating the champion on N episodes" before each target check
    and before the final champion evaluation, each of which takes seconds after the generation reported last.

    `init_state` continues a run from its `Snapshot` (same config, params, termination and seed: the result is
    bit-identical to the run that was not interrupted). `snapshot_fn(snapshot)` is called before the first
    generation of a new run and after each generation, with arrays still on the devices (a caller that saves only
    some of them pays no transfer for the others).

    `mesh="auto"` shards the population over all devices, those of every process of a multi-process run
    (`evojax_rl.hosts`), when there are several (see `default_mesh`);
    pass None to stay on one device or a `jax.sharding.Mesh` with axis "pop". `layout` picks the compiled
    programs (`evojax_rl.programs`: "queued" or "fused"; default: queued when `evaluation.refill`).
    """
    env = envs.make(env) if isinstance(env, str) else env
    termination = termination or Termination(generations=config.generations)
    evaluation = evaluation or EvalConfig()
    ga.check_params(params)
    mesh = default_mesh(config.pop_size) if mesh == "auto" else mesh
    task = Task(env=env, env_params=env_params, shaping=shaping, mesh=mesh)
    key_run, key_eval = run_keys(seed)
    resumed = init_state is not None
    if not resumed:
        state = ga.init(key_run, config, params)
        init_state = Snapshot(state=state, evaluated=state.population, history=[])
    state = init_state.state

    run, compile_s, cache_status = compiled_programs(config, params, evaluation, task, state, termination, layout)
    state = run.state
    hosts.wait_for_all("compiled")  # the processes' compilations end apart; their first collective waits 30 s

    history = [dict(m) for m in init_state.history]
    evaluated, stop_reason = init_state.evaluated, init_state.stop_reason
    best_so_far, since_best = -np.inf, 0
    for metrics in history:
        best_so_far, since_best = _record_best(metrics["best"], best_so_far, since_best)
    start = time.perf_counter() - init_state.run_s

    def check(generation):
        """`best_candidate` on generation `generation`'s key (`termination.generations`: the final evaluation's)."""
        if status_fn is not None:
            status_fn(f"evaluating the champion on {termination.eval_episodes} episodes")
        return best_candidate(run.returns, jax.random.fold_in(key_eval, generation), evaluated, state,
                              termination.candidates)

    checked = None
    if snapshot_fn is not None and not resumed:
        snapshot_fn(Snapshot(state, evaluated, [], 0.0, None))
    for generation in range(len(history), termination.generations if stop_reason is None else 0):
        evaluated = state.population
        state, metrics = run.step(state, params)
        metrics = {k: float(v) for k, v in metrics.items()}
        metrics["generation"] = generation
        history.append(metrics)
        if progress_fn is not None:
            progress_fn(generation, metrics)
        best_so_far, since_best = _record_best(metrics["best"], best_so_far, since_best)
        elapsed = time.perf_counter() - start
        if termination.checks_target(generation, metrics["best"]):
            check_start = time.perf_counter()
            checked = check(generation)
            stop_reason = "target" if checked[1] >= termination.target else None
            # In the history (and so in checkpoints) after the loggers saw the generation: the check came later.
            metrics["check_s"] = time.perf_counter() - check_start
        # Process 0 decides, so that no process of a multi-process run stops a generation before the others.
        if stop_reason is None and termination.time_budget and hosts.agree(elapsed >= termination.time_budget):
            stop_reason = "time_budget"
        if stop_reason is None and termination.stagnation and since_best >= termination.stagnation:
            stop_reason = "stagnation"
        if stop_reason is None and generation + 1 == termination.generations:
            stop_reason = "generations"
        if snapshot_fn is not None:
            snapshot_fn(Snapshot(state, evaluated, list(history), elapsed, stop_reason))
        if stop_reason is not None:
            break
    run_s = time.perf_counter() - start

    if stop_reason == "target":
        # The champion is the agent that passed the check, scored on its own fresh episodes; a run resumed from
        # its final snapshot replays that check (same key, same agents), so it reports the same champion.
        champion, score, std = checked if checked is not None else check(len(history) - 1)
    else:
        champion, score, std = check(termination.generations)
    return Result(state=state, champion=champion, champion_score=score, champion_std=std, history=history,
                  stop_reason=stop_reason, compile_s=compile_s, run_s=run_s,
                  env_steps=int(sum(m["real_steps"] for m in history)), compile_cache=cache_status,
                  check_s=sum(m.get("check_s", 0.0) for m in history))


def run_keys(seed) -> jax.Array:
    """`[2]` keys of the run `evolve(..., seed=seed)` makes: its GA's initial key, then its champion checks' key.
    `seed` may be traced (a sweep's seeds, vmapped)."""
    return jax.random.split(jax.random.key(seed))


def compiled_programs(config: GAConfig, params: GAParams, evaluation: EvalConfig, task: Task, state: GAState,
                      termination: Termination, layout: Optional[str] = None) -> tuple[Any, float, str]:
    """A run's programs (`programs.for_run`, for a run starting from `state`), compiled: (programs, seconds spent
    tracing and compiling or loading them from the persistent cache, `compile_cache.CacheUse.status`). Their
    `state` is `state` placed on the task's mesh; `step(state, params)` runs one generation."""
    t0 = time.perf_counter()
    run = programs.for_run(config, params, evaluation, task, state, termination.candidates,
                           termination.eval_episodes, layout)
    with compile_cache.watch() as cache_use:
        run.compile()
    return run, time.perf_counter() - t0, cache_use.status


def _record_best(best: float, best_so_far: float, since_best: int) -> tuple[float, int]:
    """(best fitness so far, generations since it improved) after a generation whose best was `best`."""
    return (best, 0) if best > best_so_far else (best_so_far, since_best + 1)


def best_candidate(evaluator, key, evaluated: jax.Array, state: GAState,
                   candidates: int) -> tuple[np.ndarray, float, float]:
    """Re-evaluates the last generation's `candidates` fittest agents and the best genome so far on fresh episodes,
    and scores the winner on a second set of fresh episodes.

    Training fitness comes from few episodes and is noisy; picking the champion on `eval_episodes` fresh ones
    keeps a lucky agent from winning. The winner's mean on the episodes that picked it is the largest of
    `candidates + 1` noisy means, so it overstates the champion (in the 2026-12-14 LunarLander runs it
    read 4-22 points above Gymnasium's 100-episode score); its own fresh episodes do not. Returns (genome,
    mean return, std of returns) of the winner on those.

    `evaluator(key, genomes, first=None)` gives the `[first, episodes]` returns of the first `first` (default all)
    of `genomes`, every genome on the same episodes of `key` (`programs.Queued.returns` / `Fused.returns`).
    """
    top = evaluated[elites(state.fitness, candidates)]
    # On the host: the compiled evaluator takes them wherever it was compiled for, whatever the state's sharding.
    genomes = to_host(jnp.concatenate([top, state.best_genome[None]]))
    key_pick, key_score = jax.random.split(key)
    best = int(np.argmax(np.asarray(evaluator(key_pick, genomes)).mean(axis=1)))
    # Only the winner plays the scoring episodes, moved to the first row: the queued layout then plays no episode
    # of the others (its calls cover the first rows' episodes), a ninth of the episodes with 8 candidates.
    order = np.concatenate([[best], np.delete(np.arange(genomes.shape[0]), best)])
    returns = np.asarray(evaluator(key_score, genomes[order], first=1))[0]
    return np.asarray(genomes[best]), float(returns.mean()), float(returns.std())
