"""Stored traced programs (`evojax_rl.program_store`): a run that loads them traces none of them and gives the
results of a run that traces them, bit for bit; an unreadable one is traced afresh after one warning line; what a
key cannot name is never stored."""

import dataclasses

import jax
import numpy as np
import pytest

import envs
from evojax_rl import compile_cache, program_store, programs, settings, trainer
from evojax_rl.evaluation import Task


def _small_run(layout: str):
    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1", overrides={
        "pop": 32, "generations": 2, "episodes": 2, "elites": 4, "eval.refill": layout == "queued",
        "eval.skip_done": True, "eval.chunk": 8, "eval.episodes": 20, "termination.target": None,
        "policy.hidden": [4]})
    config, params, evaluation, termination = settings.build(resolved, env)
    result = trainer.evolve(env, config, params, termination, evaluation=evaluation, layout=layout)
    return [m["best"] for m in result.history], result.champion, result.champion_score


@pytest.fixture
def store(monkeypatch, tmp_path):
    """The store in a folder of its own (JAX's persistent cache stays as it is)."""
    folder = tmp_path / "exported"
    monkeypatch.setattr(program_store, "folder", lambda: folder)
    monkeypatch.setattr(compile_cache, "_warned", [])
    return folder


def _same(a, b):
    assert a[0] == b[0]
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] == b[2]


@pytest.mark.parametrize("layout", ["queued", "fused"])
def test_stored_programs_are_not_traced_again_and_give_the_same_run(store, monkeypatch, layout):
    traced = _small_run(layout)
    assert len(list(store.glob(f"*{program_store.SUFFIX}"))) == (4 if layout == "queued" else 2)

    def no_tracing(*_):
        raise AssertionError("a stored program was traced again")

    with monkeypatch.context() as patch:
        patch.setattr(program_store, "_export", no_tracing)
        loaded = _small_run(layout)
    _same(traced, loaded)
    monkeypatch.setattr(program_store, "folder", lambda: None)
    _same(traced, _small_run(layout))  # the store off: traced and lowered as before


def test_unreadable_stored_program_costs_one_warning_and_a_fresh_trace(store, capsys):
    first = _small_run("queued")
    files = sorted(store.glob(f"*{program_store.SUFFIX}"))
    for path in files:
        path.write_bytes(b"not an exported program")
    capsys.readouterr()
    again = _small_run("queued")
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "compile cache could not be used" in warnings[0], warnings
    _same(first, again)
    assert all(path.read_bytes() != b"not an exported program" for path in files), "not stored afresh"


def test_key_names_every_input_of_the_trace(monkeypatch):
    config = settings.build(settings.resolve("CartPole-v1"), envs.make("CartPole-v1"))[0]
    args = (np.zeros((4, 3), np.float32),)
    base = program_store.key("p", (config, 1), args)
    assert base == program_store.key("p", (config, 1), args)
    others = [program_store.key("q", (config, 1), args), program_store.key("p", (config, 2), args),
              program_store.key("p", (dataclasses.replace(config, pop_size=config.pop_size * 2), 1), args),
              program_store.key("p", (config, 1), (np.zeros((4, 3), np.int32),)),
              program_store.key("p", (config, np.arange(3.0)), args),
              program_store.key("p", (config, np.arange(3.0) + 1), args)]
    with monkeypatch.context() as patch:
        patch.setattr(program_store, "source_digest", lambda: "the digest of edited code")
        others.append(program_store.key("p", (config, 1), args))
    assert len({base, *others}) == len(others) + 1
    assert program_store.key("p", (config, lambda x: x), args) is None  # a function has no stable name


def test_tasks_the_key_cannot_name_are_traced_every_time():
    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1")
    config, _, evaluation, _ = settings.build(resolved, env)
    assert programs._closed_over(config, evaluation, Task(env), 8, 100) is not None
    own_env = dataclasses.replace(env, step=lambda *a: env.step(*a))
    shaped = Task(env, shaping=lambda obs, action, reward, done: reward)
    assert program_store.env_name(env) == "CartPole-v1" and program_store.env_name(own_env) is None
    assert programs._closed_over(config, evaluation, Task(own_env), 8, 100) is None
    assert programs._closed_over(config, evaluation, shaped, 8, 100) is None
    assert jax.tree.leaves(programs._closed_over(config, evaluation, Task(env, env_params=env.default_params), 8,
                                                 100))
