"""One GA over several processes (`evojax_rl.hosts`): two processes of one CPU device each, joined over
127.0.0.1 with gloo, give the run of one process with two CPU devices, bit for bit.

The runs are subprocesses (a process joins a run before jax starts, once); this file is also their script.
"""

import hashlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, NamedTuple

import pytest

from evojax_rl import hosts

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 240  # per run: a hang (a process waiting for a collective the other never joins) fails the test
OVERRIDES = {"pop": 64, "generations": 3, "episodes": 2, "elites": 4, "policy.hidden": [8], "eval.chunk": 8,
             "eval.common_episodes": False, "eval.episodes": 12, "eval.candidates": 4,
             "termination.target": None, "termination.time_budget": 1e6}


LAYOUTS = ("fused", "queued")


def run_here(layout: str) -> dict:
    """The small CartPole-v1 run of this file in `layout`, as JSON-ready numbers (every process prints them)."""
    import envs
    from evojax_rl import settings, trainer
    from evojax_rl.sharding import to_host

    env = envs.make("CartPole-v1")
    resolved = settings.resolve("CartPole-v1", overrides={**OVERRIDES, "eval.refill": layout == "queued"})
    config, params, evaluation, termination = settings.build(resolved, env)
    result = trainer.evolve(env, config, params, termination, evaluation=evaluation, seed=7, layout=layout)
    population = to_host(result.state.population)
    return dict(history=result.history, champion=result.champion.tolist(), score=result.champion_score,
                std=result.champion_std, fitness=to_host(result.state.fitness).tolist(),
                population=hashlib.sha256(population.tobytes()).hexdigest(), stop_reason=result.stop_reason)


def main(argv: list[str]) -> None:
    """`python test_hosts.py COORDINATOR NUM_PROCESSES PROCESS_ID [LATE_S]`: both layouts' runs, as one JSON line;
    the last process starts them `LATE_S` seconds after the others (a slower compilation)."""
    hosts.initialize(argv[0], int(argv[1]), int(argv[2]))
    import jax

    if len(argv) > 3 and jax.process_index() == jax.process_count() - 1:
        time.sleep(float(argv[3]))
    from evojax_rl.sharding import default_mesh

    out = dict(process=jax.process_index(), devices=jax.device_count(), local=jax.local_device_count(),
               writer=hosts.is_writer())
    try:
        default_mesh(OVERRIDES["pop"] + 1)
    except ValueError as err:
        out["odd_pop"] = str(err)
    out.update({layout: run_here(layout) for layout in LAYOUTS})
    print(json.dumps(out), flush=True)


class _Process(NamedTuple):
    popen: subprocess.Popen
    out: IO[str]
    err: IO[str]


def _launch(*args: str, devices: int = 1, script: tuple[str, ...] = (__file__,)) -> _Process:
    """This file as a script (or `script`, e.g. the CLI), with `devices` CPU devices (not the suite's two); its
    output goes to temporary files, which never fill up and stall it as pipes would."""
    env = {k: v for k, v in os.environ.items() if not k.lower().endswith("_proxy")}  # gRPC to 127.0.0.1 direct
    flags = [f for f in env.get("XLA_FLAGS", "").split() if not f.startswith("--xla_force_host_platform_device")]
    env.update(XLA_FLAGS=" ".join([*flags, f"--xla_force_host_platform_device_count={devices}"]),
               JAX_PLATFORMS="cpu", PYTHONPATH=os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]))
    out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
    return _Process(subprocess.Popen([sys.executable, *script, *args], stdout=out, stderr=err, text=True, env=env),
                    out, err)


def _stop(procs: list[_Process]) -> None:
    for proc in procs:
        if proc.popen.poll() is None:
            proc.popen.kill()
            proc.popen.wait()


def _read(file: IO[str]) -> str:
    file.seek(0)
    return file.read()


def _results(procs: list[_Process]) -> list[dict]:
    """Each process's JSON line (see `_wait`)."""
    _wait(procs)
    return [json.loads(_read(proc.out).strip().splitlines()[-1]) for proc in procs]


def _wait(procs: list[_Process]) -> None:
    """Returns once every process has exited 0. Fails as soon as one process fails, killing the others (they
    would wait for it in a collective until jax's own timeouts, minutes later), or once they outlive
    `TIMEOUT_S`."""
    deadline = time.monotonic() + TIMEOUT_S
    try:
        while (codes := [proc.popen.poll() for proc in procs]).count(0) < len(procs):
            failed = [proc for proc, code in zip(procs, codes) if code not in (None, 0)]
            assert not failed and time.monotonic() < deadline, "\n".join(
                f"exit {proc.popen.returncode}: {_read(proc.err)[-3000:]}" for proc in (failed or procs))
            time.sleep(0.2)
    finally:
        _stop(procs)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_two_processes_give_the_two_device_run():
    """Fused (CartPole's default) and queued (`eval.refill`) layouts: the per-generation metrics, the final
    population and fitness, the champion and its score agree exactly, on both processes, with those of this
    process's two devices (tests/conftest.py)."""
    import jax

    coordinator = f"127.0.0.1:{_free_port()}"
    procs = [_launch(coordinator, "2", str(i)) for i in range(2)]
    try:
        one = {layout: run_here(layout) for layout in LAYOUTS}  # meanwhile
    except BaseException:
        _stop(procs)
        raise
    first, second = _results(procs)
    assert jax.device_count() == 2
    assert [(r["process"], r["devices"], r["local"], r["writer"]) for r in (first, second)] == [
        (0, 2, 1, True), (1, 2, 1, False)]
    assert "pop: 65 is not allowed" in first["odd_pop"]
    for layout in LAYOUTS:
        assert first[layout] == second[layout] == one[layout], layout
        assert len(one[layout]["history"]) == 3 and one[layout]["stop_reason"] == "generations"


def _cli_on_two_processes(tmp_path, command: list[str]) -> tuple[Path, Path]:
    """`evojax-rl COMMAND` on two one-device processes joined over 127.0.0.1 and, meanwhile, on one process with
    two devices; returns their output folders (process 0's, the one process's) once all three have exited 0.
    Process 1 is given a folder too, and must not create it."""
    cli = ("-m", "evojax_rl")
    coordinator = f"127.0.0.1:{_free_port()}"
    procs = [_launch(*command, "--out", str(tmp_path / f"process{i}"), "--coordinator", coordinator,
                     "--num-processes", "2", "--process-id", str(i), script=cli) for i in range(2)]
    procs.append(_launch(*command, "--out", str(tmp_path / "one"), devices=2, script=cli))
    _wait(procs)
    assert not (tmp_path / "process1").exists()
    return tmp_path / "process0", tmp_path / "one"


def test_the_cli_runs_one_ga_on_two_processes_and_only_process_0_writes(tmp_path):
    """`evojax-rl run --coordinator --num-processes --process-id` on two one-device processes writes the run
    folder (log, champion, checkpoint) of the same command on one process with two devices."""
    import numpy as np

    two, one = _cli_on_two_processes(tmp_path, ["run", "CartPole-v1", "--pop", "64", "--generations", "3", "--set",
                                                "policy.hidden=[8]", "--target", "1e9", "--quiet",
                                                "--checkpoint-every", "1"])
    assert (two / "log.csv").read_text() == (one / "log.csv").read_text()
    for name in ("champion.npz", "checkpoint.npz"):
        with np.load(two / name) as a, np.load(one / name) as b:
            for entry in a.files:
                if entry not in ("meta", "sha256"):
                    assert a[entry].tobytes() == b[entry].tobytes(), (name, entry)
    assert json.loads((two / "summary.json").read_text())["platform"]["processes"] == 2


def test_a_sweep_spreads_its_runs_over_two_processes(tmp_path):
    """`evojax-rl sweep --coordinator ...`: the batched runs split over both processes' devices give the rows of
    one process with two devices; only process 0 writes."""
    import csv

    two, one = _cli_on_two_processes(tmp_path, ["sweep", "CartPole-v1", "--grid", "mutation.rate=0.05,0.2",
                                                "--seeds", "3", "--set", "pop=32", "--set", "generations=3", "--set",
                                                "policy.hidden=[4]", "--quiet"])
    timing = ("group_compile_s", "group_run_s", "run_s")

    def rows(folder):
        with open(folder / "runs.csv") as f:
            return [{k: v for k, v in row.items() if k not in timing} for row in csv.DictReader(f)]

    assert len(rows(one)) == 6 and rows(two) == rows(one)
    assert (two / "curves.csv").read_text() == (one / "curves.csv").read_text()


@pytest.mark.slow
def test_a_process_late_by_more_than_gloos_30_s_still_joins():
    """Gloo gives a run's first collective 30 s to gather every process; `evolve` waits for them all first
    (`hosts.wait_for_all`), so a process whose compilation ends 40 s after the other's still joins the run."""
    coordinator = f"127.0.0.1:{_free_port()}"
    first, second = _results([_launch(coordinator, "2", str(i), "40") for i in range(2)])
    for layout in LAYOUTS:
        assert first[layout] == second[layout] and len(first[layout]["history"]) == 3, layout


BAD = [
    (dict(coordinator="127.0.0.1"), "coordinator"),
    (dict(coordinator=":1234"), "coordinator"),
    (dict(coordinator="localhost:0"), "coordinator"),
    (dict(coordinator="localhost:http"), "coordinator"),
    (dict(coordinator="localhost:1234", num_processes=0, process_id=0), "num_processes"),
    (dict(coordinator="localhost:1234", num_processes=2, process_id=2), "process_id"),
    (dict(coordinator="localhost:1234", num_processes=2, process_id=-1), "process_id"),
]


@pytest.mark.parametrize("kwargs, name", BAD)
def test_initialize_refuses_bad_input_in_one_line(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}: .* is not allowed; allowed: [^\n]+$"):
        hosts.initialize(**kwargs)


def test_initialize_without_a_coordinator_leaves_a_one_process_run(monkeypatch):
    import jax

    monkeypatch.delenv("JAX_COORDINATOR_ADDRESS", raising=False)
    assert hosts.initialize() is False
    assert not jax.distributed.is_initialized() and hosts.is_writer() and hosts.agree(True) and not hosts.agree(False)


if __name__ == "__main__":
    main(sys.argv[1:])
