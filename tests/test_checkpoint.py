"""Checkpoint and resume: a killed run continues bit-identically; a bad checkpoint or resume is one line, exit 2,
and never touches the checkpoint on disk."""

import os
import random
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

import envs
from evojax_rl import checkpoint, settings, trainer
from evojax_rl.cli import main

# 12 generations of CartPole that never stop early (the target is out of reach), a checkpoint after each one.
RUN = ["run", "CartPole-v1", "--pop", "256", "--generations", "12", "--set", "policy.hidden=[8]", "--target", "1e9",
       "--quiet", "--checkpoint-every", "1"]
ENV = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}


def _start(*args):
    return subprocess.Popen([sys.executable, "-m", "evojax_rl", *args], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(*args):
    proc = _start(*args)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return out


def _logged(run, rows, process, deadline=120.0):
    """Waits until `run`'s log holds `rows` generations (fails if the run ends or stalls first)."""
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        log = run / "log.csv"
        if log.is_file() and len(log.read_text().splitlines()) - 1 >= rows:
            return
        assert process.poll() is None, "the run ended before it could be killed"
        time.sleep(0.01)
    raise AssertionError(f"no {rows} generations logged within {deadline} s")


def _kill_during_checkpoint_write(run, process, deadline=120.0):
    """SIGKILLs `process` while it is writing a checkpoint, part of the file written.

    The partial file's name is made a FIFO: the writer's `open` waits for this reader, its `write` blocks once
    the pipe is full (64 KiB: the checkpoint of 256 agents is larger), and the kill lands in the middle of it.
    """
    partial = run / checkpoint.PARTIAL
    end = time.monotonic() + deadline
    while True:
        try:
            os.mkfifo(partial)
            break
        except FileExistsError:  # a regular partial checkpoint is being written: wait for its rename
            assert time.monotonic() < end
    fd = os.open(partial, os.O_RDONLY | os.O_NONBLOCK)
    try:
        while time.monotonic() < end:
            try:
                if os.read(fd, 4096):
                    break  # the writer is inside `write`, its file part written
            except BlockingIOError:
                pass
            assert process.poll() is None, "the run ended before its next checkpoint"
            time.sleep(0.001)
        else:
            raise AssertionError("no checkpoint write began")
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        os.close(fd)


def _same_run(a, b):
    assert (a / "log.csv").read_text() == (b / "log.csv").read_text()
    for name in ("champion.npz", "checkpoint.npz"):
        with np.load(a / name) as x, np.load(b / name) as y:
            for entry in x.files:
                if entry not in ("meta", "sha256"):  # meta holds the run's seconds
                    assert x[entry].tobytes() == y[entry].tobytes(), (name, entry)


def test_killed_runs_resume_bit_identically(tmp_path):
    whole = tmp_path / "whole"
    _finish(*RUN, "--out", str(whole))
    rows = random.Random(os.getpid()).randint(1, 10)  # a random moment, different on every test run
    for name, kill in (("random", lambda run, p: (_logged(run, rows, p), p.send_signal(signal.SIGKILL), p.wait())),
                       ("writing", lambda run, p: (_logged(run, 3, p), _kill_during_checkpoint_write(run, p)))):
        run = tmp_path / name
        process = _start(*RUN, "--out", str(run))
        kill(run, process)
        assert process.returncode == -signal.SIGKILL, f"{name}: the run was not killed but ended"
        assert not (run / "summary.json").exists()
        _finish("run", "--resume", str(run), "--quiet")
        _same_run(whole, run)
        assert not (run / checkpoint.PARTIAL).exists()


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    """A run folder whose process was killed after a few generations (its checkpoint is on disk)."""
    run = tmp_path_factory.mktemp("killed") / "run"
    process = _start(*RUN, "--out", str(run))
    _logged(run, 4, process)
    process.send_signal(signal.SIGKILL)
    process.wait()
    return run


def _bad_resume(run, capsys, *args):
    before = (run / checkpoint.NAME).read_bytes()
    assert main(["run", "--resume", str(run), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("evojax-rl: error: ")
    assert (run / checkpoint.NAME).read_bytes() == before
    return err


def test_settings_given_beside_resume_must_match_the_run(killed_run, capsys):
    assert "mutation.rate: 0.9 does not match the run's 0.1" in _bad_resume(killed_run, capsys, "--set",
                                                                            "mutation.rate=0.9")
    assert "pop: 64 does not match the run's 256" in _bad_resume(killed_run, capsys, "--pop", "64")
    assert "ENV_ID: 'MountainCar-v0' does not match" in _bad_resume(killed_run, capsys, "MountainCar-v0")


@pytest.mark.parametrize("damage", ["truncated", "flipped byte", "edited entry"])
def test_a_damaged_checkpoint_is_one_line_and_left_alone(killed_run, tmp_path, capsys, damage):
    run = tmp_path / "run"
    run.mkdir()
    data = bytearray((killed_run / checkpoint.NAME).read_bytes())
    if damage == "truncated":
        data = data[: len(data) // 2]
    elif damage == "flipped byte":
        data[len(data) // 3] ^= 0xFF
    else:  # a well-formed file whose population was changed after it was written
        with np.load(killed_run / checkpoint.NAME) as saved:
            entries = {name: saved[name] for name in saved.files}
        entries["state/population"] = entries["state/population"] + 1.0
        np.savez(run / checkpoint.NAME, **entries)
        data = bytearray((run / checkpoint.NAME).read_bytes())
    (run / checkpoint.NAME).write_bytes(bytes(data))
    assert "is corrupt" in _bad_resume(run, capsys)


def test_a_finished_run_or_a_folder_without_checkpoint_is_not_resumed(tmp_path, capsys):
    finished = tmp_path / "finished"
    assert main(["run", "CartPole-v1", "--pop", "32", "--generations", "2", "--quiet", "--out", str(finished)]) == 0
    capsys.readouterr()
    assert "is a finished run" in _bad_resume(finished, capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["run", "--resume", str(empty), "--quiet"]) == 2
    assert f"has no {checkpoint.NAME}" in capsys.readouterr().err


@pytest.mark.parametrize("refill", [False, True], ids=["fused", "queued"])
def test_evolve_continues_from_any_snapshot(refill):
    """Library users get the same: `snapshot_fn` hands out the run's state, `init_state` continues it."""
    resolved = settings.resolve("CartPole-v1", overrides={"pop": 32, "generations": 5, "eval.refill": refill,
                                                          "eval.chunk": 16, "termination.target": None})
    config, params, evaluation, termination = settings.build(resolved, envs.make("CartPole-v1"))
    snapshots = []
    whole = trainer.evolve("CartPole-v1", config, params, termination, evaluation=evaluation, seed=1,
                           snapshot_fn=snapshots.append)
    assert [len(s.history) for s in snapshots] == list(range(6))
    resumed = trainer.evolve("CartPole-v1", config, params, termination, evaluation=evaluation, seed=1,
                             init_state=snapshots[2])
    assert resumed.history == whole.history and resumed.stop_reason == whole.stop_reason == "generations"
    assert resumed.champion.tobytes() == whole.champion.tobytes()
    assert np.array_equal(jax.random.key_data(resumed.state.key), jax.random.key_data(whole.state.key))
    assert np.asarray(resumed.state.population).tobytes() == np.asarray(whole.state.population).tobytes()
