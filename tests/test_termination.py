"""The stopping rules of a run (`evojax_rl.trainer.Termination`)."""

import envs
from evojax_rl import settings, trainer


def _checks(monkeypatch, check_every: int) -> tuple[list[int], trainer.Result]:
    """(generations whose champion check ran, the run) of a small CartPole-v1 run to the maximal return, 500."""
    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1", overrides={
        "pop": 64, "generations": 40, "episodes": 2, "elites": 4, "eval.episodes": 20, "termination.target": 500.0,
        "termination.check_every": check_every})
    config, params, evaluation, termination = settings.build(resolved, env)
    seen, checked = [], []
    original = trainer.best_candidate

    def recording(*args):
        checked.append(seen[-1])
        return original(*args)

    monkeypatch.setattr(trainer, "best_candidate", recording)
    result = trainer.evolve(env, config, params, termination, evaluation=evaluation, seed=0,
                            progress_fn=lambda g, m: seen.append(g))
    return checked[:-1], result  # the last call picks the final champion


def test_target_checks_run_on_every_kth_generation_only(monkeypatch):
    every, every_run = _checks(monkeypatch, 1)
    fourth, fourth_run = _checks(monkeypatch, 4)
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
