"""Traced programs kept on disk beside the compiled ones: a later run skips tracing too.

JAX's persistent compilation cache keeps compiled programs, but a process must still trace
and lower a program before it can look it up: for the tracking program 2-3 s on a 2-core
CPU, the largest part of a cached run's first frame (docs/performance.md, "A cached run
without tracing"). With a folder enabled, ``call`` keeps each program's lowered form
(``jax.export``) there and a later process calls it without tracing it; the compiled
program then comes from JAX's own cache as before.

A program's file is named by a digest of what its trace depends on: the function's name,
its static arguments (by ``repr``), the tree, shapes, dtypes and weak types of its array
arguments, the source of every module of this package, the versions of Python, NumPy, JAX
and jaxlib, JAX's settings when the folder was enabled, the backend and its devices. A
process whose package files changed after it started keeps and loads nothing (plain
calls), and so does an install without the modules' source. The files are pickles: load
them only from a folder only you can write (the user's cache folder).

Each change of the package, Python, NumPy or JAX leaves a new set of files and never reads
the old ones again: a file not loaded or written for ``STALE_DAYS`` days is removed when a
folder is enabled.

Only the command turns this on (``enable``, with its compile cache): a library leaves
files to its user. Anything that fails (a program ``jax.export`` cannot take, an unreadable
or unusable file) falls back to the plain call.
"""
from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import pickle
import platform
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jaxlib
import numpy as np
from jax import export as jax_export

from .atomic import remove_older, remove_partials, write_bytes

__all__ = ["STALE_DAYS", "call", "enable", "enabled_folder", "precompile"]

#: A kept program neither loaded nor written for this many days is removed (``enable``).
STALE_DAYS = 30

#: Package files changed after this instant (this module's import, at the command's start)
#: may differ from the code this process runs: nothing is kept or loaded then.
_STARTED = time.time()

_folder: Path | None = None
_environment: str | None = None  # the digest's part that does not depend on the call
_sources: list[Path] = []  # the package's modules the digest read (their changes are checked)
_loaded: dict[str, Callable] = {}  # digest -> the jitted call of the program
_from_file: set[str] = set()  # digests loaded from a file and not yet called once
_failed: set[str] = set()  # digests to call plainly from now on


def enable(folder: Path | None) -> Path | None:
    """Keep traced programs in ``folder``/traces (None: off, the default). Returns the folder
    in use: None also when it cannot be created, or when this process cannot tell its
    package's source (changed since it started, or not there). The programs loaded before
    are let go."""
    global _folder, _environment, _sources
    _loaded.clear()
    _from_file.clear()
    _failed.clear()
    _folder, _environment = None, None  # (a call meanwhile, from another thread, is a plain one)
    if folder is None:
        return None
    target = Path(folder) / "traces"
    root = Path(__file__).resolve().parent
    paths = sorted(p for p in root.rglob("*.py") if not p.name.startswith(".") and p.is_file())
    try:
        target.mkdir(parents=True, exist_ok=True)
        remove_partials(target, older_than_s=3600)  # a killed writer's leftovers, not a live one's
        remove_older(target.glob("*.pickle"), STALE_DAYS * 86400.0)  # an older package's or JAX's
        source = _package_source(paths)
    except OSError:
        return None
    if source is None:
        return None
    settings = sorted((k, repr(v)) for k, v in jax.config.values.items())
    devices = [(d.platform, d.device_kind) for d in jax.devices()]
    _environment = repr((source, platform.python_version(), np.__version__, jax.__version__,
                         jaxlib.__version__, jax.default_backend(), devices, settings))
    _sources, _folder = paths, target
    return target


def enabled_folder() -> Path | None:
    """Where traced programs are kept, or None when off."""
    return _folder


def _changed_since_start(paths: list[Path]) -> bool:
    """Whether one of the package's modules ``paths`` changed after this process started (a
    module imported since may then differ from the source the digest read)."""
    try:
        return any(p.stat().st_mtime > _STARTED for p in paths)
    except OSError:
        return True


def _package_source(paths: list[Path]) -> str | None:
    """A digest of the package's modules ``paths``, or None when there are none (no source
    installed) or one changed after this process started."""
    if not paths or _changed_since_start(paths):
        return None
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in paths:
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _keepable(leaves: list) -> bool:
    """Concrete arrays, those on a device all on the default one: what a kept program
    (made for one device) runs as the plain call would."""
    default = jax.devices()[0]
    return all(not isinstance(x, jax.core.Tracer) and (not isinstance(x, jax.Array) or x.devices() == {default})
               for x in leaves)


def _digest(environment: str, name: str, static: dict, leaves: list, tree) -> str:
    avals = [(tuple(a.shape), str(a.dtype), bool(getattr(a, "weak_type", False)))
             for a in map(jax.typeof, leaves)]
    parts = (name, repr(sorted(static.items())), str(tree), repr(avals), environment)
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _load(path: Path):
    try:
        with open(path, "rb") as f:
            exported = pickle.load(f)
    except Exception:  # missing, partial or from another version: trace again
        return None
    return exported if isinstance(exported, jax_export.Exported) else None


def _save(path: Path, exported) -> None:
    try:  # the vjp rule is a closure (not picklable), and no gradient is taken of these programs
        data = pickle.dumps(dataclasses.replace(exported, _get_vjp=None))
    except Exception:  # a JAX whose Exported pickles otherwise: kept for this process only
        return
    try:
        write_bytes(path, data, unique=True)  # whole or not at all, whoever else writes it
    except OSError:  # a full disk, a folder gone: the next run traces again
        pass


def _program(folder: Path, digest: str, fun: Callable, args: tuple, kwargs: dict, static: dict,
             compiler_options: dict | None) -> Callable | None:
    """The jitted call of the kept program (loaded, or exported now and kept), or None."""
    if _changed_since_start(_sources):  # (checked again: modules are imported after enable)
        return None
    path = folder / f"{digest}.pickle"
    exported = _load(path)
    if exported is not None:
        _from_file.add(digest)
        with contextlib.suppress(OSError):  # used now: not stale (``STALE_DAYS``)
            os.utime(path)
    else:
        try:
            exported = jax_export.export(fun)(*args, **kwargs, **static)
        except Exception:  # a program export cannot take: the plain call
            return None
        _save(path, exported)
    return jax.jit(exported.call, compiler_options=compiler_options)


def _kept(fun: Callable, name: str, static: dict, args: tuple, kwargs: dict,
          compiler_options: dict | None) -> tuple[str, Path, Callable] | None:
    """(digest, folder, the kept program's jitted call) for these arguments, or None: the plain call."""
    folder, environment = _folder, _environment  # (enable may run meanwhile, from another thread)
    if folder is None or environment is None:
        return None
    leaves, tree = jax.tree_util.tree_flatten((args, kwargs))
    if not _keepable(leaves):  # traced, or placed on another device: the plain call
        return None
    digest = _digest(environment, name, static, leaves, tree)
    program = _loaded.get(digest)
    if program is None:
        if digest in _failed:
            return None
        program = _program(folder, digest, fun, args, kwargs, static, compiler_options)
        if program is None:
            _failed.add(digest)
            return None
        _loaded[digest] = program
    return digest, folder, program


def _drop(digest: str, folder: Path) -> None:
    """A file's program that failed: deleted, and plain calls from now on."""
    _failed.add(digest)
    _loaded.pop(digest, None)
    (folder / f"{digest}.pickle").unlink(missing_ok=True)


def call(fun: Callable, name: str, static: dict[str, Any], args: tuple, kwargs: dict | None = None,
         compiler_options: dict | None = None):
    """``fun(*args, **kwargs, **static)``, through the traced program kept on disk when enabled.

    Args:
      fun: a ``jax.jit`` function whose static arguments are the keywords ``static``.
      name: a stable name for it (part of the file's digest).
      static: its static arguments, each with a ``repr`` that says what it is.
      args, kwargs: its array arguments (pytrees; None leaves allowed).
      compiler_options: the options ``fun`` was jitted with (the loaded program gets them too).
    """
    kwargs = {} if kwargs is None else kwargs
    kept = _kept(fun, name, static, args, kwargs, compiler_options)
    if kept is None:
        return fun(*args, **kwargs, **static)
    digest, folder, program = kept
    if digest not in _from_file:
        return program(*args, **kwargs)
    try:  # a file's program, called the first time: one that cannot run is dropped
        out = program(*args, **kwargs)
    except Exception:
        _drop(digest, folder)
        return fun(*args, **kwargs, **static)
    _from_file.discard(digest)
    return out


def precompile(fun: Callable, name: str, static: dict[str, Any], args: tuple, kwargs: dict | None = None,
               compiler_options: dict | None = None) -> None:
    """Compile what ``call`` with these arguments runs, without running it (JAX keeps the
    executable: the call then starts at once). Arguments as ``call``'s."""
    kwargs = {} if kwargs is None else kwargs
    kept = _kept(fun, name, static, args, kwargs, compiler_options)
    if kept is not None:
        digest, folder, program = kept
        try:
            program.lower(*args, **kwargs).compile()
            return
        except Exception:
            if digest not in _from_file:
                raise
            _drop(digest, folder)
    fun.lower(*args, **kwargs, **static).compile()
