"""JAX's persistent compilation cache, so a program is compiled once per machine rather than once per run.

Compiling LunarLander's generation step takes most of a minute; with the cache a later run of the same shapes
skips XLA's compilation (a 2-generation LunarLander-v3 run: compile_s 62.6 s cold, 15.9 s with a hit, most of it
tracing the program, which JAX needs for the cache key; `evojax_rl.program_store` keeps the traced programs in
the same folder, so that a later run skips tracing too). The CLI turns it on by default; library users call
`enable()` themselves (or set JAX's own `jax_compilation_cache_dir`).

Where the cache lives, first match wins:

1. the CLI's `--compile-cache DIR` (`off` disables it);
2. the environment variable `EVOJAX_RL_COMPILE_CACHE` (a folder, or `off`);
3. JAX's own `JAX_COMPILATION_CACHE_DIR`;
4. `$XDG_CACHE_HOME/evojax-rl/jax`, `XDG_CACHE_HOME` defaulting to `~/.cache`.

A folder that cannot be written costs one warning line and a cold compile, never a failed run; so does a corrupt
entry (JAX then compiles afresh and overwrites it). One folder may serve machines of several kinds of CPU (a shared
home): JAX's key of an entry hashes the CPU topology's fingerprint, which names the compiler's CPU target and its
instruction set, so each kind compiles and finds its own entries (tests/test_compile_cache.py).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Iterator, Optional

ENV_VAR = "EVOJAX_RL_COMPILE_CACHE"
OFF = "off"
_HIT = "/jax/compilation_cache/cache_hits"
_REQUEST = "/jax/compilation_cache/compile_requests_use_cache"
_warned: list[str] = []


def location(setting: Optional[str] = None) -> Optional[Path]:
    """The cache folder chosen by `setting` (a folder or "off"), the environment and the defaults (see the
    module docstring); None when disabled."""
    for value in (setting, os.environ.get(ENV_VAR), os.environ.get("JAX_COMPILATION_CACHE_DIR")):
        if value:
            return None if value.strip().lower() == OFF else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "evojax-rl" / "jax"


def _writable(folder: Path) -> Optional[str]:
    """None if `folder` can be created and written, else why not."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
    except OSError as err:
        return f"{type(err).__name__}: {err.strerror or err}"
    return None


def enable(setting: Optional[str] = None) -> Optional[Path]:
    """Turns JAX's persistent compilation cache on in `location(setting)` and returns that folder; None when it is
    disabled or cannot be written (then one warning line on stderr). Call it before the first compilation."""
    import jax

    folder = location(setting)
    if folder is None:
        jax.config.update("jax_enable_compilation_cache", False)
        return None
    problem = _writable(folder)
    if problem is not None:
        print(f"evojax-rl: warning: compile cache {str(folder)!r} is not writable ({problem}); compiling without "
              "it", file=sys.stderr)
        jax.config.update("jax_enable_compilation_cache", False)
        return None
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # Cache every program: CartPole's compile in about a second each, and they add up to most of a short run.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    _fold_cache_warnings()
    return folder


@dataclasses.dataclass
class CacheUse:
    """What the persistent cache did during a `watch()` block: programs looked up (`requests`) and found (`hits`)."""

    requests: int = 0
    hits: int = 0

    @property
    def status(self) -> str:
        """"off" (no lookup), "hit" (every program loaded), "miss" (none), or "partial"."""
        if not self.requests:
            return "off"
        return "hit" if self.hits == self.requests else "miss" if not self.hits else "partial"


@contextlib.contextmanager
def watch() -> Iterator[CacheUse]:
    """Counts the cache's lookups and hits during the block (JAX's monitoring events, from any thread)."""
    import jax.monitoring

    use = CacheUse()

    def listen(event: str, **_):
        if event == _REQUEST:
            use.requests += 1
        elif event == _HIT:
            use.hits += 1

    jax.monitoring.register_event_listener(listen)
    try:
        yield use
    finally:
        jax.monitoring.unregister_event_listener(listen)


def warn_once(reason: str) -> None:
    """The one warning line a run gives for an unusable cache (the first `reason` said; later ones are not)."""
    if not _warned:
        _warned.append(reason)
        print(f"evojax-rl: warning: the compile cache could not be used ({reason}); compiling afresh",
              file=sys.stderr)


def _fold_cache_warnings() -> None:
    """Shows JAX's cache warnings (one per program that found a corrupt entry or failed to write one) as a single
    line (`warn_once`, the first one's reason); every other warning is shown as before."""
    show = warnings.showwarning
    if getattr(show, "folds_cache_warnings", False):  # enable() called again: one folding hook is enough
        return

    def show_folded(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if "persistent compilation cache" not in text:
            return show(message, category, filename, lineno, file, line)
        warn_once(text.split("': ", 1)[-1][:200])

    show_folded.folds_cache_warnings = True
    warnings.showwarning = show_folded
