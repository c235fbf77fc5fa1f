"""The two program layouts of a run (`evojax_rl.programs`) give the same generations and champions."""

import jax
import numpy as np

import envs
from evojax_rl import ga, programs, settings, trainer
from evojax_rl.evaluation import Task
from evojax_rl.sharding import default_mesh


def test_queued_programs_give_the_fused_ones_results():
    """With `eval.refill` the champion check reuses the generation's queue program: a run's history, champion
    and its score are those of the two-program layout (CartPole is exact in either)."""
    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1", overrides={
        "pop": 64, "generations": 3, "episodes": 2, "elites": 4, "eval.refill": True, "eval.skip_done": True,
        "eval.chunk": 8, "eval.episodes": 150, "termination.target": None})
    config, params, evaluation, termination = settings.build(resolved, env)
    queued, fused = (trainer.evolve(env, config, params, termination, evaluation=evaluation, layout=layout)
                     for layout in ("queued", "fused"))
    assert [m["best"] for m in queued.history] == [m["best"] for m in fused.history]
    assert [m["real_steps"] for m in queued.history] == [m["real_steps"] for m in fused.history]
    np.testing.assert_array_equal(queued.champion, fused.champion)
    assert (queued.champion_score, queued.champion_std) == (fused.champion_score, fused.champion_std)


def _champion_programs(*layouts: str):
    """The compiled programs of each layout for a CartPole-v1 run of 64 agents (chunks of 8 agents x 2 episodes,
    champion checks of 8 candidates + 1 on 150 episodes) over the test's devices, and 9 of its random genomes."""
    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1", overrides={
        "pop": 64, "episodes": 2, "elites": 4, "eval.refill": True, "eval.skip_done": True, "eval.chunk": 8,
        "eval.episodes": 150})
    config, params, evaluation, _ = settings.build(resolved, env)
    task = Task(env, mesh=default_mesh(config.pop_size))
    state = ga.init(jax.random.key(0), config, params)
    runs = [programs.for_run(config, params, evaluation, task, state, 8, 150, layout) for layout in layouts]
    for run in runs:
        run.compile()
    return runs, np.asarray(state.population[:9])


def test_queued_champion_returns_are_the_fused_evaluators():
    """9 random genomes (padded to 10) x 150 episodes over 2 devices: 750 episodes per device, played in one call of
    the generation's queue program (its capacity raised from a generation's 64 episodes to hold them), give
    `rollout.episode_returns`' returns episode by episode."""
    (queued, fused), genomes = _champion_programs("queued", "fused")
    got, want = queued.returns(jax.random.key(5), genomes), fused.returns(jax.random.key(5), genomes)
    assert jax.device_count() == 2 and queued.capacity == 750 and got.shape == (9, 150)
    np.testing.assert_array_equal(got, want)
    assert len(np.unique(got)) > 20  # random agents: varied episodes, so a misplaced episode would show


def test_queued_champion_returns_play_only_the_first_genomes():
    """`returns(..., first=k)` plays the episodes of the first k genomes only, in one call, with the returns they
    get among all 9: the first genome's 150 episodes on device 0 and none on device 1, the first 6 (5 on device
    0, 1 on device 1) 750 and 150."""
    (queued,), genomes = _champion_programs("queued")
    evaluate, counts = queued._evaluate, []
    queued._evaluate = lambda queue, *args: counts.append(np.asarray(queue.count)) or evaluate(queue, *args)
    every = queued.returns(jax.random.key(5), genomes)
    played = {}
    for first in (1, 6):
        counts.clear()
        returns = queued.returns(jax.random.key(5), genomes, first=first)
        played[first] = [c.tolist() for c in counts], returns
    assert jax.device_count() == 2 and (played[1][0], played[6][0]) == ([[150, 0]], [[750, 150]])
    np.testing.assert_array_equal(played[1][1], every[:1])
    np.testing.assert_array_equal(played[6][1], every[:6])


def test_a_generation_rerun_from_its_state_is_the_same_generation():
    """`trainer.compiled_programs` steps `evolve`'s generations, and stepping one state again repeats its
    generation exactly: what `bench.sequential` relies on when it times each generation several times."""
    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1", overrides={"pop": 64, "generations": 2, "termination.target": None})
    config, params, evaluation, termination = settings.build(resolved, env)
    result = trainer.evolve(env, config, params, termination, evaluation=evaluation, seed=3)
    task = Task(env, mesh=default_mesh(config.pop_size))
    state = ga.init(trainer.run_keys(3)[0], config, params)
    run, compile_s, _ = trainer.compiled_programs(config, params, evaluation, task, state, termination)
    state = run.state
    assert compile_s > 0
    for generation in range(2):
        (again, again_metrics), (state, metrics) = run.step(state, params), run.step(state, params)
        np.testing.assert_array_equal(again.population, state.population)
        assert {k: float(v) for k, v in again_metrics.items()} == {k: float(v) for k, v in metrics.items()}
        assert float(metrics["best"]) == result.history[generation]["best"]
        assert float(metrics["real_steps"]) == result.history[generation]["real_steps"]
