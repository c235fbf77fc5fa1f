"""The run folder: resolved config, per-generation CSV log, champion genome, summary.

    RUN/config.toml    the resolved settings (feed it back with --config to rerun)
    RUN/log.csv        one row per generation, written as the run goes (no wall-clock columns: deterministic)
    RUN/champion.npz   genome [D] float32, policy (JSON of PolicySpec), env_id
    RUN/summary.json   scores, env steps, compile and run time, the platform (jax, jaxlib, devices, CPU)
    RUN/checkpoint.npz the run's last checkpoint (`evojax_rl.checkpoint`), to continue it with --resume
"""

from __future__ import annotations

import csv
import json
import os
import zipfile
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from evojax_rl.policy import PolicySpec
from evojax_rl.settings import nest

try:
    import tomli_w
except ImportError:  # pragma: no cover
    tomli_w = None

LOG_COLUMNS = ("generation", "best", "mean", "std", "real_steps", "computed_steps", "mutation_rate",
               "mutation_sigma", "immigrant_p", "frontier_weight")
RUN_FILES = ("config.toml", "log.csv", "champion.npz", "summary.json", "checkpoint.npz")


def partial_path(path: Path) -> Path:
    """Where `write_atomically` writes `path` before renaming it: `.NAME.partial` beside it."""
    return path.with_name(f".{path.name}.partial")


def write_atomically(path: Path, data: bytes) -> None:
    """Writes `data` to `path` so that a process killed at any moment leaves the old file or the new one, never a
    torn one: under `partial_path(path)`, flushed to disk, renamed over `path`, and the rename made durable."""
    partial = partial_path(Path(path))
    with open(partial, "wb") as file:
        file.write(data)
        file.flush()
        os.fsync(file.fileno())
    os.replace(partial, path)
    directory = os.open(partial.parent, os.O_RDONLY)
    try:
        os.fsync(directory)  # the rename itself survives a power cut
    finally:
        os.close(directory)


def prepare(path: Path, force: bool) -> Path:
    """Creates the run folder; refuses (ValueError) a folder holding run files unless `force`."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"--out: {str(path)!r} exists and is not a folder")
    existing = [name for name in RUN_FILES if (path / name).exists()]
    if existing and not force:
        raise ValueError(f"--out: {str(path)!r} already holds a run ({', '.join(existing)}); "
                         "choose another folder or pass --force to overwrite it")
    path.mkdir(parents=True, exist_ok=True)
    for name in existing:  # --force: a resume must never find the overwritten run's files
        (path / name).unlink()
    return path


CONFIG_HEADER = "# evojax-rl run"  # config.toml's first line, followed by the env id


def write_config(path: Path, env_id: str, settings: dict[str, Any]) -> None:
    """Writes `config.toml`: the resolved settings, to feed back with `--config`."""
    (path / "config.toml").write_text(f"{CONFIG_HEADER} {env_id}\n" + tomli_w.dumps(nest(settings)))


def env_id_of(path: Path) -> Optional[str]:
    """The run's env id: from `config.toml`'s first line (written when the run starts), else from `champion.npz`;
    None when the folder has neither."""
    path = Path(path)
    config = path / "config.toml"
    if config.is_file():
        with open(config) as f:
            words = f.readline().split()
        if words[:-1] == CONFIG_HEADER.split():  # the header, then one word: the id
            return words[-1]
    if (path / "champion.npz").is_file():
        return load_champion(path)[0]
    return None


class LogWriter:
    """Appends one CSV row per generation and flushes, so a killed run keeps its log.

    `history` (a resumed run's generations so far) is written first: the log then holds exactly the rows of the
    checkpoint it continues from, whatever a killed process had appended after it.
    """

    def __init__(self, path: Path, history: Sequence[dict[str, float]] = ()):
        self._file = open(path / "log.csv", "w", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=LOG_COLUMNS, extrasaction="ignore")
        self._csv.writeheader()
        for metrics in history:
            self(int(metrics["generation"]), metrics)

    def __call__(self, generation: int, metrics: dict[str, float]) -> None:
        self._csv.writerow({k: (int(v) if k in ("generation", "real_steps", "computed_steps") else repr(v))
                            for k, v in metrics.items()})
        self._file.flush()

    def close(self) -> None:
        """Closes the CSV file."""
        self._file.close()


def write_champion(path: Path, env_id: str, spec: PolicySpec, genome: np.ndarray) -> None:
    """Writes `champion.npz`: the genome, its policy description and the env id."""
    np.savez(path / "champion.npz", genome=np.asarray(genome, np.float32), policy=json.dumps(spec.to_dict()),
             env_id=env_id)


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """Writes `summary.json`."""
    (path / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def load_champion(path: Path) -> tuple[str, PolicySpec, np.ndarray]:
    """(env_id, policy, genome) of a run folder; ValueError with one clear line when missing or corrupt."""
    file = Path(path) / "champion.npz"
    if not Path(path).is_dir():
        raise ValueError(f"RUN_DIR: {str(path)!r} is not a run folder (no such directory)")
    if not file.is_file():
        raise ValueError(f"RUN_DIR: {str(path)!r} has no champion.npz; is it a finished evojax-rl run?")
    try:
        with np.load(file, allow_pickle=False) as data:
            env_id = str(data["env_id"])
            spec = PolicySpec.from_dict(json.loads(str(data["policy"])))
            genome = np.asarray(data["genome"], np.float32)
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile, json.JSONDecodeError) as err:
        raise ValueError(f"RUN_DIR: {str(file)!r} is corrupt ({type(err).__name__}: {err})") from None
    if genome.shape != (spec.num_params,):
        raise ValueError(f"RUN_DIR: {str(file)!r} is corrupt (genome has shape {genome.shape}, "
                         f"the policy needs ({spec.num_params},))")
    return env_id, spec, genome
