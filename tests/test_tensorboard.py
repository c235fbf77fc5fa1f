"""`run --tensorboard`: the event file holds every generation's metrics, as the log does; without the extra it is
one line and exit 2."""

import csv
import io
import os
import struct
import subprocess
import sys

import pytest

pytest.importorskip("tensorboardX", reason="the tensorboard extra is not installed")
from tensorboardX.proto.event_pb2 import Event  # noqa: E402


def _events(folder):
    """Every event of the TFRecord event files in `folder` (length, its CRC, the record, its CRC)."""
    events = []
    for path in sorted(folder.glob("events.out.tfevents.*")):
        data = path.read_bytes()
        at = 0
        while at < len(data):
            (length,) = struct.unpack("<Q", data[at:at + 8])
            events.append(Event.FromString(data[at + 12:at + 12 + length]))
            at += 12 + length + 4
    return events


def _run(*args):
    return subprocess.run([sys.executable, "-m", "evojax_rl", "run", "CartPole-v1", "--pop", "32", "--generations",
                           "3", "--set", "policy.hidden=[4]", "--target", "1e9", "--quiet", *args],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"})


def test_the_event_file_holds_the_log(tmp_path):
    out = tmp_path / "run"
    proc = _run("--out", str(out), "--tensorboard")
    assert proc.returncode == 0, proc.stderr
    scalars = {}
    for event in _events(out / "tensorboard"):
        for value in event.summary.value:
            scalars[(value.tag, event.step)] = value.simple_value
    rows = list(csv.DictReader(io.StringIO((out / "log.csv").read_text())))
    assert len(rows) == 3
    for row in rows:
        generation = int(row["generation"])
        assert scalars[("fitness/best", generation)] == pytest.approx(float(row["best"]))
        assert scalars[("fitness/mean", generation)] == pytest.approx(float(row["mean"]))
        assert scalars[("env_steps/real_per_generation", generation)] == float(row["real_steps"])


def test_without_tensorboardx_it_is_one_line(tmp_path):
    code = ("import sys; sys.modules['tensorboardX'] = None\n"
            "from evojax_rl.cli import main\n"
            "sys.exit(main(['run', 'CartPole-v1', '--quiet', '--tensorboard', '--out', sys.argv[1]]))")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "--tensorboard: needs tensorboardX" in proc.stderr and not (tmp_path / "run").exists()
