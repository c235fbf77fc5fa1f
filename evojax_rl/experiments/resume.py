"""A study's finished programs kept on disk, so that a killed study resumes (`evojax-rl experiment NAME --resume`).

A study runs one program per static configuration, one after another; on LunarLander each takes many minutes.
After each, its series go to `OUT/NAME.partial/program-G.npz` (G counts from 1, in the study's order), written
atomically (a kill leaves a whole file or none). A file holds the program's series, the seconds it took, and its
key: a JSON text of everything its numbers depend on (the study, the env, every member variant's resolved
settings, the seeds, jax's version and backend, the device count, and the source of `evojax_rl` and `envs`). A
resumed study takes a program from its file only if the keys are equal, and runs it otherwise. Once the study has
written its results the folder is removed.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any, Optional

import jax
import numpy as np

from evojax_rl import run_dir
from evojax_rl.program_store import source_digest

SUFFIX = ".partial"


def folder(out: Path, study: str) -> Path:
    """Where a study named `study`, written to `out`, keeps its finished programs."""
    return out / f"{study}{SUFFIX}"


def program_key(study: str, env_id: str, seeds: int, members: dict[str, dict[str, Any]]) -> str:
    """The key of one program: `members` maps each of its variants' labels to the variant's resolved settings."""
    return json.dumps({"study": study, "env_id": env_id, "seeds": seeds, "variants": members,
                       "jax": jax.__version__, "backend": jax.default_backend(), "devices": jax.device_count(),
                       "source": source_digest()}, sort_keys=True, default=repr)


def _path(where: Path, program: int) -> Path:
    return where / f"program-{program}.npz"


def save(where: Path, program: int, key: str, series: dict[str, np.ndarray], seconds: float) -> None:
    """Keeps program number `program` (from 1): its `series` (`run_group`'s arrays) and `seconds`, under `key`
    (`run_dir.write_atomically`)."""
    where.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez(buffer, __key__=np.array(key), __seconds__=np.array(seconds), **series)
    run_dir.write_atomically(_path(where, program), buffer.getvalue())


def load(where: Path, program: int, key: str) -> Optional[tuple[dict[str, np.ndarray], float]]:
    """`(series, seconds)` of program number `program` kept under `key`; None if there is none, if it was kept
    under another key (other settings or code), or if its file cannot be read."""
    path = _path(where, program)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as kept:
            if str(kept["__key__"]) != key:
                return None
            return ({name: kept[name] for name in kept.files if not name.startswith("__")},
                    float(kept["__seconds__"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):  # unreadable: the program runs again
        return None


def is_kept(where: Path, program: int) -> bool:
    """Whether a file of program number `program` is in `where` (whatever its key)."""
    return _path(where, program).is_file()


def holds_programs(where: Path) -> bool:
    """Whether `where` holds a kept program."""
    return where.is_dir() and any(where.glob("program-*.npz"))
