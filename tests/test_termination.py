"""The stopping rules of a run (`evojax_rl.trainer.Termination`)."""

import envs
from evojax_rl import settings, trainer

_BEST_CANDIDATE = trainer.best_candidate


def _run(check_every: int, target: float = 500.0, generations: int = 40, **kwargs) -> trainer.Result:
    """A small CartPole-v1 run to `target` (default the maximal return, 500), checked every `check_every`
    generations."""
    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1", overrides={
        "pop": 64, "generations": generations, "episodes": 2, "elites": 4, "eval.episodes": 20,
        "termination.target": target, "termination.check_every": check_every})
    config, params, evaluation, termination = settings.build(resolved, env)
    return trainer.evolve(env, config, params, termination, evaluation=evaluation, seed=0, **kwargs)


def _checks(monkeypatch, check_every: int) -> tuple[list[int], list[tuple], trainer.Result]:
    """(generations whose champion check ran, each check's (genome, score, std), the run) of `_run`."""
    seen, checked, results = [], [], []

    def recording(*args):
        checked.append(seen[-1])
        results.append(_BEST_CANDIDATE(*args))
        return results[-1]

    monkeypatch.setattr(trainer, "best_candidate", recording)
    result = _run(check_every, progress_fn=lambda g, m: seen.append(g))
    return checked, results, result


def test_every_champion_evaluation_is_announced_before_it_runs(monkeypatch):
    """`status_fn` says "evaluating the champion" before each target check and before the final evaluation of a
    run that ends otherwise (here its generations run out), so a progress bar never sits silent through one."""
    announced = "evaluating the champion on 20 episodes"
    for target, generations, stop in ((500.0, 40, "target"), (1000.0, 3, "generations")):
        events = []

        def recording(*args):
            events.append("check")
            return _BEST_CANDIDATE(*args)

        monkeypatch.setattr(trainer, "best_candidate", recording)
        result = _run(1, target, generations, progress_fn=lambda g, m: events.append(g), status_fn=events.append)
        assert result.stop_reason == stop
        checked = [m["generation"] for m in result.history if m["best"] >= target]
        expected = []
        for g in range(len(result.history)):
            expected += [g] + ([announced, "check"] if g in checked else [])
        if stop != "target":
            expected += [announced, "check"]
        assert events == expected and announced in events


def test_target_checks_run_on_every_kth_generation_only(monkeypatch):
    every, _, every_run = _checks(monkeypatch, 1)
    fourth, _, fourth_run = _checks(monkeypatch, 4)
    assert every_run.stop_reason == fourth_run.stop_reason == "target"
    reached = [m["generation"] for m in every_run.history if m["best"] >= 500.0]
    assert every == reached and len(every) >= 1
    # The same generations up to the stop (the checks change no GA state); checks only on multiples of 4.
    assert all(g % 4 == 0 for g in fourth) and fourth[-1] == len(fourth_run.history) - 1
    assert [m["best"] for m in fourth_run.history[:len(every_run.history)]] == [m["best"] for m in every_run.history]
    assert fourth == [m["generation"] for m in fourth_run.history if m["best"] >= 500.0 and m["generation"] % 4 == 0]
    # Each check's seconds are in its generation's history entry, and their sum is the run's `check_s`.
    assert [m["generation"] for m in fourth_run.history if "check_s" in m] == fourth
    assert 0.0 < fourth_run.check_s == sum(m.get("check_s", 0.0) for m in fourth_run.history) < fourth_run.run_s


def test_a_target_stop_keeps_the_passing_checks_winner(monkeypatch):
    """The champion of a run stopped by its target is the agent that passed the check, with the check's score
    (no final evaluation after it), and a run resumed from its final snapshot reports the same champion."""
    checked, results, result = _checks(monkeypatch, 1)
    assert result.stop_reason == "target"
    assert checked == [m["generation"] for m in result.history if m["best"] >= 500.0]  # no call after the checks
    genome, score, std = results[-1]
    assert result.champion_score == score >= 500.0 and result.champion_std == std
    assert (result.champion == genome).all()
    monkeypatch.undo()
    snapshots = []
    _run(1, snapshot_fn=snapshots.append)
    resumed = _run(1, init_state=snapshots[-1])
    assert snapshots[-1].stop_reason == "target" and resumed.history == snapshots[-1].history
    assert (resumed.champion == result.champion).all() and resumed.champion_score == result.champion_score
