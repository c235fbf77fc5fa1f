"""The compiled programs of a run: one generation, and the returns of champion candidates on fresh episodes.

Two layouts, with the same results:

* `Fused`: a generation is one program (evaluation and `tell`), and the champion check its own evaluation program;
  two copies of the env step, compiled side by side.
* `Queued` (with `eval.refill`): the generation's evaluation is a queue program (`evojax_rl.episode_queue`) that
  the champion check reuses, feeding it all the candidates' episodes in one call (the program is sized for them),
  so the env step is traced and compiled once. For LunarLander, whose step dominates compilation, that halves it.
"""

from __future__ import annotations

import concurrent.futures
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from evojax_rl import episode_queue, program_store
from evojax_rl.evaluation import EvalConfig, Task, horizon
from evojax_rl.ga import GAConfig, GAParams, GAState
from evojax_rl.generation import finish, generation_step, split_key
from evojax_rl.rollout import episode_returns, returns_chunk, rollout_stats
from evojax_rl.sharding import POP_AXIS, pad_rows, place, state_shardings, to_host


def compile_concurrently(*lowered):
    """Compiles the lowered programs at the same time, one thread each.

    XLA releases the GIL while it compiles, so programs that each hold a copy of the env step compile side by side
    on a multi-core host. Measured on 2 cores: MountainCar's two programs 1.07-1.33x faster than one after the
    other; LunarLander's took 99-124 s in the 2026-12-14 runs against 145-153 s sequentially in earlier runs of
    the same shapes.
    """
    with concurrent.futures.ThreadPoolExecutor(max_workers=len(lowered)) as pool:
        return list(pool.map(lambda program: program.compile(), lowered))


def _closed_over(config: GAConfig, evaluation: EvalConfig, task: Task, candidates: int, episodes: int):
    """What a run's programs read besides their arguments, for `program_store`'s key: None when the key cannot
    name the task's code (`program_store.env_name`; a shaping hook)."""
    env_id = program_store.env_name(task.env)
    if env_id is None or task.shaping is not None:
        return None
    env_params = task.env.default_params if task.env_params is None else task.env_params
    return (config, evaluation, env_id, env_params, repr(task.mesh), candidates, episodes)


class Fused:
    """A generation as one program; the champion candidates' evaluation as another."""

    def __init__(self, config: GAConfig, params: GAParams, evaluation: EvalConfig, task: Task, state: GAState,
                 candidates: int, episodes: int):
        def run_step(s, p):
            return generation_step(s, config, p, evaluation, task)

        def run_returns(key, genomes):
            return episode_returns(key, genomes, task.env, config.policy, episodes, env_params=task.env_params,
                                   chunk=evaluation.chunk, skip_done=evaluation.skip_done,
                                   tail_lanes=evaluation.tail_lanes, refill=evaluation.refill, mesh=task.mesh)

        shape = jax.ShapeDtypeStruct((candidates + 1, config.num_params), jnp.float32)
        if task.mesh is None:
            step_shardings = returns_shardings = {}
        else:
            # Shardings as pytree prefixes (the metrics' one for all of them), so that no program is traced just
            # to learn its output's structure; the champion's named too, so that the program lowered from a
            # stored one (`program_store`) runs on the mesh.
            shardings = state_shardings(state, config.pop_size, task.mesh)
            state = place(state, shardings)
            every = NamedSharding(task.mesh, PartitionSpec())
            step_shardings = dict(in_shardings=(shardings, every), out_shardings=(shardings, every))
            returns_shardings = dict(in_shardings=(every, every))
        self.state = state
        closed_over = _closed_over(config, evaluation, task, candidates, episodes)
        self._lowered = (program_store.lower("fused-step", run_step, (state, params), closed_over, **step_shardings),
                         program_store.lower("fused-returns", run_returns, (jax.random.key(0), shape), closed_over,
                                             **returns_shardings))

    def compile(self) -> None:
        """Compiles both programs, side by side."""
        self._step, self._returns = compile_concurrently(*self._lowered)

    def step(self, state: GAState, params: GAParams) -> tuple[GAState, dict]:
        """One generation: `(next state, metrics)`."""
        return self._step(state, params)

    def returns(self, key: jax.Array, genomes: np.ndarray, first: Optional[int] = None) -> np.ndarray:
        """`[first, episodes]` returns of the first `first` (default: all) of `genomes [candidates + 1, D]`, every
        genome on the same fresh episodes. All of them are played (one compiled program of that shape)."""
        return to_host(self._returns(key, genomes))[:first]


class Queued:
    """A generation as three programs (the queue of its episodes, their evaluation, `tell`), the middle one also
    evaluating the champion candidates."""

    def __init__(self, config: GAConfig, params: GAParams, evaluation: EvalConfig, task: Task, state: GAState,
                 candidates: int, episodes: int):
        self.devices = 1 if task.mesh is None else task.mesh.size
        self.config, self.evaluation, self.task, self.episodes = config, evaluation, task, episodes
        local = config.pop_size // self.devices
        self._per_device = -(-(candidates + 1) // self.devices)  # a check's genomes per device (rows padded)
        if self._per_device > local:
            raise ValueError(f"eval.candidates: {candidates} is not allowed; allowed: < pop ({config.pop_size})")
        lanes = episode_queue.lanes(config.pop_size, evaluation.episodes, evaluation.chunk, self.devices)
        env_params = task.env.default_params if task.env_params is None else task.env_params
        items = local * evaluation.episodes  # a generation's episodes per device
        # Items per device and call: room for a champion check's episodes too, so that its candidates play in one
        # call, where each call lasts as long as its longest episode (LunarLander's tuned check of 9 x 100
        # episodes: 500 per device, which took two calls of a generation's 384 and then 116 for a whole call's
        # time). The generation's queue is padded to it; the padding costs its resets only.
        self.capacity = max(items, self._per_device * episodes)

        def prepare(s):
            k_eval, s = split_key(s)
            queue = episode_queue.population_queue(k_eval, config.pop_size, evaluation.episodes, evaluation.chunk,
                                                   evaluation.common_episodes, self.devices)
            queue = episode_queue.padded(queue, self.devices, self.capacity)
            return s, queue, horizon(evaluation, s.generation, config.generations, task.env.time_limit)

        def evaluate(queue, genomes, step_cap):
            return episode_queue.run_sharded(queue, genomes, mesh=task.mesh, env=task.env,
                                             env_params=env_params, spec=config.policy, lanes=lanes,
                                             horizon=step_cap, shaping=task.shaping,
                                             buffers=evaluation.lane_buffers)

        def tell(s, sums, computed, p):
            sums = episode_queue.unpadded(sums, self.devices, items)
            stats = rollout_stats(*episode_queue.per_agent(sums, config.pop_size, evaluation.episodes), computed,
                                  evaluation.episodes)
            return finish(s, stats, config, p, task)

        if task.mesh is None:
            shardings = [{}, {}, {}, {}]
        else:
            # Shardings as pytree prefixes: one sharding for every leaf below it, so no program is traced just
            # to learn its output's structure (tracing the env step is most of a warm start).
            split = NamedSharding(task.mesh, PartitionSpec(POP_AXIS))
            every = NamedSharding(task.mesh, PartitionSpec())
            on_state = state_shardings(state, config.pop_size, task.mesh)
            state = place(state, on_state)
            shardings = [dict(in_shardings=(on_state,), out_shardings=(on_state, split, every)),
                         dict(in_shardings=(split, split, every), out_shardings=split),
                         dict(in_shardings=(on_state, split, split, every), out_shardings=(on_state, every)),
                         dict(out_shardings=split)]
        self.state = state
        closed_over = _closed_over(config, evaluation, task, candidates, episodes)
        prepared = program_store.lower("queued-prepare", prepare, (state,), closed_over, **shardings[0])
        _, queue, step_cap = prepared.out_info
        evaluated = program_store.lower("queued-evaluate", evaluate, (queue, state.population, step_cap),
                                        closed_over, **shardings[1])
        told = program_store.lower("queued-tell", tell, (state, *evaluated.out_info, params), closed_over,
                                   **shardings[2])
        candidates_shape = jax.ShapeDtypeStruct((candidates + 1, config.num_params), jnp.float32)
        self._lowered = (prepared, evaluated, told,
                         program_store.lower("queued-champion-inputs", self._champion_inputs,
                                             (jax.random.key(0), candidates_shape, jnp.int32(0)), closed_over,
                                             **shardings[3]))

    def _champion_inputs(self, key, genomes, first):
        """The queue of `returns`' one call (leaves `[devices * capacity]`) and the genome table it indexes
        (`[pop, D]`: each device's candidates in the first rows of its share). Its `count` covers the episodes of
        the first `first` (int32 scalar) genomes only."""
        devices, per_device = self.devices, self._per_device
        padded, _ = pad_rows(genomes, devices)
        chunk = returns_chunk(self.evaluation.chunk, self.episodes)
        queue = episode_queue.population_queue(key, padded.shape[0], self.episodes, chunk, True, devices)
        rows = self.config.pop_size // devices
        table = jnp.zeros((devices, rows, padded.shape[1]), jnp.float32)
        table = table.at[:, :per_device].set(padded.reshape(devices, per_device, -1)).reshape(-1, padded.shape[1])
        played = jnp.clip(first - jnp.arange(devices) * per_device, 0, per_device) * self.episodes  # [devices]
        queue = episode_queue.padded(queue.replace(count=played.astype(jnp.int32)), devices, self.capacity)
        return queue, table

    def compile(self) -> None:
        """Compiles the four programs, side by side."""
        self._prepare, self._evaluate, self._tell, self._inputs = compile_concurrently(*self._lowered)

    def step(self, state: GAState, params: GAParams) -> tuple[GAState, dict]:
        """One generation (queue, evaluation, tell): `(next state, metrics)`."""
        state, queue, step_cap = self._prepare(state)
        sums, computed = self._evaluate(queue, state.population, step_cap)
        return self._tell(state, sums, computed, params)

    def returns(self, key: jax.Array, genomes: np.ndarray, first: Optional[int] = None) -> np.ndarray:
        """`[first, episodes]` returns of the first `first` (default: all) of `genomes [candidates + 1, D]` on the
        episodes `rollout.episode_returns` gives them, played in one call of the generation's evaluation program
        (its `capacity` holds them all). The other genomes' episodes are not played."""
        n = genomes.shape[0]
        first = n if first is None else first
        # The queue comes laid out for the evaluation program: no eager indexing or re-layout here, each of which
        # would compile an op-by-op program on its first use in a process.
        queue, table = self._inputs(key, jnp.asarray(genomes), jnp.int32(first))
        sums, _ = self._evaluate(queue, table, jnp.int32(self.task.env.time_limit))
        ret = to_host(sums["ret"]).reshape(self.devices, self.capacity)[:, :self._per_device * self.episodes]
        # Each device's genomes one after another, device after device; the first `first` of them were played.
        return ret.reshape(-1, self.episodes)[:first]


def for_run(config: GAConfig, params: GAParams, evaluation: EvalConfig, task: Task, state: GAState,
            candidates: int, episodes: int, layout: Optional[str] = None):
    """The programs of a run (not compiled yet): `Queued` when the evaluation refills lanes, else `Fused`."""
    layouts = {"queued": Queued, "fused": Fused}
    layout = layout or ("queued" if evaluation.refill else "fused")
    if layout not in layouts:
        raise ValueError(f"layout: {layout!r} is not allowed; allowed: {', '.join(layouts)}")
    return layouts[layout](config, params, evaluation, task, state, candidates, episodes)
