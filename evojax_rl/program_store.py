"""Traced programs kept on disk (`jax.export`), so that a warm start skips tracing as the compile cache skips XLA.

JAX's persistent compilation cache keys a program by its lowered module, so even a run that finds every program
in it first traces them all again: for LunarLander-v3 that tracing was 6-7 s of a 9 s warm compile. This store
keeps each program's exported module (StableHLO, serialized) under a key of everything that went into tracing it,
so a later run with the same key deserializes it instead, and the compile cache then finds its compiled code.

A program is always compiled from its exported module, traced now or stored earlier, so a stored one gives the
same numbers as a fresh trace. The key (`key`) is a SHA-256 of: the program's name; the reprs of the objects it
closes over (configs, the env's id and params); the tree, shapes, dtypes and shardings of its arguments; the jax
version, backend and a few tracing flags; and the source of the `evojax_rl` and `envs` packages, so that editing
or upgrading either never reuses a program traced by other code. Whatever cannot be named that way (a caller's
own function, anything whose repr holds a memory address, an env not from `envs.make`) is traced every time.

The store is the folder `exported/` inside JAX's persistent cache folder, on when that cache is on
(`evojax_rl.compile_cache`). A stored file that cannot be read costs one warning line and a fresh trace; a folder
that cannot be written costs nothing but the saving. A file is a pickle (the module's bytes and its output tree):
like the compiled code in JAX's entries beside it, it runs as trusted code, so the folder must be the user's own.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any, Optional

import jax
import numpy as np

import envs
from evojax_rl import compile_cache

FOLDER = "exported"
SUFFIX = ".jaxexport"
# the folders of the packages whose code a program runs: this one (evojax_rl) and envs
_SOURCES = (Path(__file__).parent, Path(envs.__file__).parent)
_TRACING_FLAGS = ("jax_enable_x64", "jax_threefry_partitionable", "jax_default_matmul_precision",
                  "jax_numpy_rank_promotion", "jax_numpy_dtype_promotion")


def folder() -> Optional[Path]:
    """Where programs are stored: `exported/` in JAX's persistent cache folder; None while that cache is off, and
    in a run of several processes (`evojax_rl.hosts`: exporting for other processes' devices is not done here)."""
    if not jax.config.jax_enable_compilation_cache or not jax.config.jax_compilation_cache_dir:
        return None
    if jax.process_count() > 1:
        return None
    return Path(jax.config.jax_compilation_cache_dir) / FOLDER


@functools.cache
def source_digest() -> str:
    """SHA-256 of the `.py` files of the packages a program's code comes from (paths and contents)."""
    digest = hashlib.sha256()
    for root in _SOURCES:
        for path in sorted(root.rglob("*.py")):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def env_name(env) -> Optional[str]:
    """The id of `env` (an `envs.Env`) when `envs.make` builds it (so the key's source digest covers its code);
    None for a Brax task (Brax's code is not in the digest) or an env of the caller's own."""
    try:
        registered = not env.env_id.startswith("brax:") and env == envs.make(env.env_id)
    except ValueError:  # an id envs.make does not know
        registered = False
    return env.env_id if registered else None


def _describe(leaf) -> str:
    """A leaf's shape, dtype and (if set) sharding, as tracing sees them."""
    sharding = getattr(leaf, "sharding", None)
    return f"{getattr(leaf, 'shape', ())}:{getattr(leaf, 'dtype', type(leaf).__name__)}:{sharding!r}"


def _constant(leaf) -> str:
    """A closed-over leaf: an array by its shape, dtype and a digest of its bytes (a repr elides big ones)."""
    if hasattr(leaf, "shape") and hasattr(leaf, "dtype"):
        data = np.asarray(leaf)
        return f"{data.shape}:{data.dtype}:{hashlib.sha256(data.tobytes()).hexdigest()}"
    return repr(leaf)


def key(name: str, closed_over: Any, args: tuple) -> Optional[str]:
    """The store's key of program `name` tracing with `closed_over` (whatever its function reads besides its
    arguments: configs, env ids and params, a pytree) on `args`; None when some part has no stable description."""
    constants, constants_tree = jax.tree.flatten(closed_over)
    leaves, tree = jax.tree.flatten(args)
    parts = [name, str(constants_tree), ";".join(map(_constant, constants)), str(tree),
             ";".join(_describe(leaf) for leaf in leaves), jax.__version__,
             jax.default_backend(), repr([(flag, getattr(jax.config, flag)) for flag in _TRACING_FLAGS]),
             source_digest()]
    if any(" at 0x" in part for part in parts):  # a function's or object's repr: not the same in the next process
        return None
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def _load(path: Path) -> Optional[tuple[jax.export.Exported, Any]]:
    """The stored (exported module, output tree) at `path`; None when there is none or it cannot be read."""
    if not path.exists():
        return None
    try:
        module, out_tree = pickle.loads(path.read_bytes())
        return jax.export.deserialize(bytearray(module)), out_tree
    except Exception as err:  # noqa: BLE001 - any unreadable file means the same: trace afresh
        compile_cache.warn_once(f"stored program {path.name} unreadable: {type(err).__name__}")
        return None


def _save(path: Path, exported: jax.export.Exported, out_tree) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".tmp-", delete=False) as tmp:
            tmp.write(pickle.dumps((exported.serialize(), out_tree)))
        os.replace(tmp.name, path)  # atomic: a reader never sees half a file
    except OSError:
        pass  # an unwritable cache folder was reported by `compile_cache.enable`


def _export(fn, args: tuple, in_shardings, out_shardings) -> tuple[jax.export.Exported, Any]:
    """`fn` on `args` traced and exported as a function of the arguments' leaves to its outputs' leaves (the
    serialized form names no Python type of ours), and the tree of its outputs.

    The shardings are pytree prefixes, as `jax.jit` takes them: the inputs' broadcast over the leaves, the
    outputs' set inside the program (the output tree is known only once it is traced)."""
    leaves, in_tree = jax.tree.flatten(args)
    out_trees = []

    def on_leaves(*leaves):
        out = fn(*jax.tree.unflatten(in_tree, leaves))
        if out_shardings is not None:
            out = jax.lax.with_sharding_constraint(out, out_shardings)
        out_leaves, out_tree = jax.tree.flatten(out)
        out_trees.append(out_tree)
        return out_leaves

    jit_kwargs = {} if in_shardings is None else {
        "in_shardings": tuple(jax.tree.leaves(jax.tree.broadcast(in_shardings, args)))}
    exported = jax.export.export(jax.jit(on_leaves, **jit_kwargs))(*leaves)
    return exported, out_trees[0]


def lower(name: str, fn, args: tuple, closed_over: Any = None, in_shardings=None,
          out_shardings=None) -> jax.stages.Lowered:
    """`jax.jit(fn, in_shardings=, out_shardings=).lower(*args)` (shardings as `jax.jit` takes them; None: not
    given), through the store: the exported module of `fn` on `args` is loaded when stored under
    `key(name, closed_over, args)`, else traced (and stored), and the program lowered from it. Traced directly
    when the store is off or `closed_over` is None (a caller that cannot name what `fn` reads).

    A program on several devices (a mesh inside `fn`) must name its shardings: the program lowered from an
    exported module runs on the devices its shardings or committed arguments give it, one device without."""
    jit_kwargs = {k: v for k, v in (("in_shardings", in_shardings), ("out_shardings", out_shardings))
                  if v is not None}
    where = folder()
    name_key = None if where is None or closed_over is None else key(name, closed_over, args)
    if name_key is None:
        return jax.jit(fn, **jit_kwargs).lower(*args)
    path = where / f"{name}-{name_key[:32]}{SUFFIX}"
    stored = _load(path)
    if stored is None:
        stored = _export(fn, args, in_shardings, out_shardings)
        _save(path, *stored)
    exported, out_tree = stored

    def call(*args):
        return jax.tree.unflatten(out_tree, exported.call(*jax.tree.leaves(args)))

    return jax.jit(call, **jit_kwargs).lower(*args)
