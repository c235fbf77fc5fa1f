"""The persistent compilation cache: where it lives, that it can be moved and disabled, that a hit gives the cold
run's results bit for bit, that a bad cache folder (compiled entries and stored traced programs) costs one
warning line, never a run, and that a folder shared by several kinds of CPU serves each its own code."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evojax_rl import compile_cache, machine, program_store

SMALL = ["CartPole-v1", "--pop", "64", "--generations", "3", "--set", "policy.hidden=[8]", "--set",
         "termination.target=1000", "--quiet"]


def _run(out: Path, *flags, env=None):
    proc = subprocess.run([sys.executable, "-m", "evojax_rl", "run", *SMALL, "--out", str(out), *flags],
                          capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr
    return proc, json.loads((out / "summary.json").read_text())


def _same_run(a: Path, b: Path) -> bool:
    with np.load(a / "champion.npz") as ca, np.load(b / "champion.npz") as cb:
        same_champion = ca["genome"].tobytes() == cb["genome"].tobytes()
    return same_champion and (a / "log.csv").read_text() == (b / "log.csv").read_text()


def _warnings(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "warning" in line.lower()]


def _entries(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")]


def test_location_follows_flag_then_environment_then_xdg(monkeypatch, tmp_path):
    for var in (compile_cache.ENV_VAR, "JAX_COMPILATION_CACHE_DIR"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compile_cache.location() == tmp_path / "xdg" / "evojax-rl" / "jax"
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    assert compile_cache.location() == tmp_path / "jax"
    monkeypatch.setenv(compile_cache.ENV_VAR, str(tmp_path / "ours"))
    assert compile_cache.location() == tmp_path / "ours"
    assert compile_cache.location(str(tmp_path / "flag")) == tmp_path / "flag"
    assert compile_cache.location("off") is None
    monkeypatch.setenv(compile_cache.ENV_VAR, "OFF")
    assert compile_cache.location() is None


def test_moved_cache_hits_with_identical_results_and_survives_corruption(tmp_path):
    cache = tmp_path / "cache"
    _, cold = _run(tmp_path / "cold", "--compile-cache", str(cache))
    assert cold["compile_cache"] == "miss" and cold["compile_cache_dir"] == str(cache)
    assert _entries(cache), "the cold run wrote no cache entry"
    assert _entries(cache / program_store.FOLDER), "the cold run stored no traced program"

    proc, warm = _run(tmp_path / "warm", "--compile-cache", str(cache))
    assert warm["compile_cache"] == "hit" and not _warnings(proc.stderr)
    assert _same_run(tmp_path / "cold", tmp_path / "warm")

    for entry in _entries(cache) + _entries(cache / program_store.FOLDER):
        entry.write_bytes(b"not a compiled program")
    proc, recovered = _run(tmp_path / "corrupt", "--compile-cache", str(cache))
    assert len(_warnings(proc.stderr)) == 1, proc.stderr
    assert recovered["compile_cache"] == "miss"
    assert _same_run(tmp_path / "cold", tmp_path / "corrupt")


def test_disabled_cache_writes_nothing(tmp_path):
    default = tmp_path / "default"
    default.mkdir()
    env = {**os.environ, compile_cache.ENV_VAR: str(default)}
    proc, summary = _run(tmp_path / "run", "--compile-cache", "off", env=env)
    assert summary["compile_cache"] == "off" and summary["compile_cache_dir"] is None
    assert not list(default.iterdir()) and not _warnings(proc.stderr)


def test_unwritable_cache_folder_costs_one_warning_line(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    proc, summary = _run(tmp_path / "run", "--compile-cache", str(blocker / "cache"))
    warnings = _warnings(proc.stderr)
    assert len(warnings) == 1 and "not writable" in warnings[0], proc.stderr
    assert summary["compile_cache"] == "off" and summary["champion_mean_return"] > 0


def _topology_fingerprint(max_isa: str) -> str:
    """The fingerprint of this machine's CPU topology that JAX hashes into every cache key, in a process whose XLA
    targets at most the instruction set `max_isa` (as a machine of an older CPU kind would)."""
    code = ("import jax; from jax._src.lib import xla_client; "
            "print(xla_client.get_topology_for_devices(jax.devices()).fingerprint())")
    env = {**os.environ, "XLA_FLAGS": f"--xla_cpu_max_isa={max_isa}"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


@pytest.mark.skipif(not machine.cpu_kind().endswith(("AVX2", "AVX-512")), reason="needs an x86 CPU with AVX2")
def test_cache_key_names_the_cpu_target_so_a_shared_folder_serves_each_cpu_kind_its_own_code():
    # One cache folder may serve machines of several CPU kinds (a shared home): XLA compiles for the host's
    # instruction set, so code compiled on one kind must never load on another. JAX keys an entry by its XLA
    # flags (the same on every machine: the CLI sets them) and by the CPU topology's fingerprint, which must then
    # name the CPU target; capping the target's instruction set stands in for a second kind of CPU here.
    assert _topology_fingerprint("AVX2") != _topology_fingerprint("SSE4_2")
