"""Checkpoints of a run: a `trainer.Snapshot` and the run's description in one file, written atomically.

    RUN/checkpoint.npz            the last good checkpoint
    RUN/.checkpoint.npz.partial   the one being written (renamed over checkpoint.npz once complete)

The file is a NumPy `.npz` (a zip of `.npy` arrays; `numpy.load` reads it without this package):

    state/<field>      each `GAState` leaf (a PRNG key as its raw `uint32` key data; `meta` names the key impl)
    evaluated          `[pop, D]` float32, the population `state/fitness` scored
    meta               JSON: format, the run's description (env id, resolved settings, seed, ...), the snapshot's
                       history, run seconds and stop reason, the key impl
    sha256             hex digest over every other entry's name, dtype, shape and bytes

Why not orbax-checkpoint: a GA state is a handful of arrays, a few MB at the largest populations, written by one
process. orbax would add tensorstore and an asynchronous directory-per-step layout for what one `np.savez`
and an `os.replace` do; its writes are atomic the same way (rename once complete), and it checks no checksum.
The zip's CRC-32 per entry catches a torn file; the SHA-256 also catches a file whose entries were swapped or
edited by hand.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from evojax_rl import hosts, run_dir
from evojax_rl.sharding import to_host
from evojax_rl.trainer import Snapshot

FORMAT = "evojax-rl checkpoint 1"
NAME = "checkpoint.npz"
PARTIAL = run_dir.partial_path(Path(NAME)).name


def _digest(entries: dict[str, np.ndarray]) -> str:
    sha = hashlib.sha256()
    for name in sorted(entries):
        array = np.ascontiguousarray(entries[name])
        sha.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        sha.update(array.tobytes())
    return sha.hexdigest()


def _is_key(x) -> bool:
    return jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _host(x) -> np.ndarray:
    return to_host(x) if isinstance(x, jax.Array) else np.asarray(x)


def save(run: Path, snapshot: Snapshot, description: dict[str, Any]) -> Path:
    """Writes `snapshot` and `description` (JSON-able) to `run/checkpoint.npz`.

    The file is written under a temporary name, flushed to disk and renamed over the previous checkpoint
    (`run_dir.write_atomically`), so a process killed at any moment leaves either the previous checkpoint or the
    new one, never a torn file. In a
    run of several processes every process must call it (the state's shards are gathered); process 0 writes.
    """
    run = Path(run)
    state = snapshot.state
    entries, key_impl = {}, None
    for field in state.__dataclass_fields__:
        value = getattr(state, field)
        if _is_key(value):
            key_impl = str(jax.random.key_impl(value))
            value = jax.random.key_data(value)
        entries[f"state/{field}"] = _host(value)
    entries["evaluated"] = _host(snapshot.evaluated)
    if not hosts.is_writer():
        return run / NAME
    meta = {"format": FORMAT, "run": description, "history": snapshot.history, "run_s": snapshot.run_s,
            "stop_reason": snapshot.stop_reason, "key_impl": key_impl}
    entries["meta"] = np.asarray(json.dumps(meta))
    entries["sha256"] = np.asarray(_digest(entries))
    buffer = io.BytesIO()
    np.savez(buffer, **entries)
    run_dir.write_atomically(run / NAME, buffer.getvalue())
    return run / NAME


def discard_partial(run: Path) -> None:
    """Removes a checkpoint left half-written by a killed process (the last good one is untouched)."""
    Path(run, PARTIAL).unlink(missing_ok=True)


def read_description(run: Path) -> dict[str, Any]:
    """The run description saved with `run`'s checkpoint (ValueError naming the file when missing or corrupt)."""
    return _read(run)[1]["run"]


def _read(run: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    file = Path(run) / NAME
    if not file.is_file():
        raise ValueError(f"--resume: {str(run)!r} has no {NAME}; is it an evojax-rl run folder?")
    try:
        with np.load(file, allow_pickle=False) as data:
            entries = {name: data[name] for name in data.files}
        digest = str(entries.pop("sha256"))
        meta = json.loads(str(entries["meta"]))
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as err:
        raise ValueError(f"--resume: {str(file)!r} is corrupt ({type(err).__name__}: {err})") from None
    if digest != _digest(entries):
        raise ValueError(f"--resume: {str(file)!r} is corrupt (its SHA-256 does not match its contents)")
    if meta.get("format") != FORMAT:
        raise ValueError(f"--resume: {str(file)!r} has format {meta.get('format')!r}; this version reads {FORMAT!r}")
    return entries, meta


def load(run: Path, template):
    """The `trainer.Snapshot` and the run description of `run`'s checkpoint.

    `template` is a `GAState` (or its `jax.eval_shape`) of the run as configured now: every saved leaf must have
    its shape and dtype, else ValueError (the checkpoint belongs to another configuration).
    """
    entries, meta = _read(run)
    file = Path(run) / NAME
    leaves = {}
    for field in template.__dataclass_fields__:
        want = getattr(template, field)
        name = f"state/{field}"
        if name not in entries:
            raise ValueError(f"--resume: {str(file)!r} does not match the configuration (no {field})")
        value = entries[name]
        if _is_key(want):
            value = jax.random.wrap_key_data(value, impl=meta["key_impl"])
        if value.shape != want.shape or value.dtype != want.dtype:
            raise ValueError(f"--resume: {str(file)!r} does not match the configuration ({field} is "
                             f"{value.dtype}{list(value.shape)}, the settings need {want.dtype}{list(want.shape)})")
        leaves[field] = value if _is_key(want) else jnp.asarray(value)
    evaluated = entries["evaluated"]
    if evaluated.shape != template.population.shape:
        raise ValueError(f"--resume: {str(file)!r} does not match the configuration (evaluated population is "
                         f"{list(evaluated.shape)})")
    snapshot = Snapshot(state=type(template)(**leaves), evaluated=jnp.asarray(evaluated), history=meta["history"],
                        run_s=meta["run_s"], stop_reason=meta["stop_reason"])
    return snapshot, meta["run"]


class Saver:
    """A `snapshot_fn` for `trainer.evolve` that checkpoints `run` when due.

    Due: at the first snapshot of a new run, every `every` generations (None: once `seconds` of work have passed
    since the last checkpoint, by process 0's clock in a run of several processes), and when the run stops (its
    final state). `every=0` never checkpoints. A resumed run passes `saved_at`, the run seconds of the checkpoint
    it resumed from.
    """

    def __init__(self, run: Path, description: dict[str, Any], every: int | None = None, seconds: float = 60.0,
                 saved_at: float | None = None):
        self.run, self.description, self.every, self.seconds = Path(run), description, every, seconds
        self._saved_at = saved_at

    def __call__(self, snapshot: Snapshot) -> None:
        if self.every == 0:
            return
        if self.every is None:
            due = hosts.agree(self._saved_at is None or snapshot.run_s - self._saved_at >= self.seconds)
        else:
            due = self._saved_at is None or len(snapshot.history) % self.every == 0
        if due or snapshot.stop_reason is not None:
            save(self.run, snapshot, self.description)
            self._saved_at = snapshot.run_s
