"""Traced programs kept on disk beside the compiled ones: a later run skips tracing too.

JAX's persistent compilation cache keeps compiled programs, but a process must still trace
and lower a program before it can look it up: for the tracking program 1.3-2.4 s on a
2-core CPU, the largest part of a cached run's first frame (docs/performance.md, "A cached
run without tracing"). With a folder enabled, ``call`` keeps each program's lowered form
(``jax.export``) there and a later process calls it without tracing it; the compiled
program then comes from JAX's own cache as before.

A program's file is named by a digest of everything its trace depends on: the function,
its static arguments (by ``repr``), the shapes, dtypes and tree of its array arguments,
the source of every module of this package, JAX's version and configuration and the
backend. A changed package, JAX or setting is a new file, never a stale program. Only the
command turns this on (``enable``, with the compile cache): a library leaves files to its
user. Anything that fails (a program ``jax.export`` cannot take, an unreadable file) falls
back to the plain call.
"""
from __future__ import annotations

import dataclasses
import hashlib
import pickle
from pathlib import Path
from typing import Any, Callable

import jax
import jaxlib
from jax import export as jax_export

from .atomic import write_bytes

__all__ = ["call", "enable", "enabled_folder"]

_folder: Path | None = None
_loaded: dict[str, Callable] = {}  # digest -> the jitted call of the loaded program
_failed: set[str] = set()  # digests jax.export could not take: plain calls from then on
_source_digest: str | None = None


def enable(folder: Path | None) -> Path | None:
    """Keep traced programs in ``folder``/traces (None: off, the default). Returns the folder
    in use (None also when it cannot be created). The programs loaded before are let go."""
    global _folder
    _loaded.clear()
    _failed.clear()
    if folder is None:
        _folder = None
        return None
    target = Path(folder) / "traces"
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:
        _folder = None
        return None
    _folder = target
    return target


def enabled_folder() -> Path | None:
    """Where traced programs are kept, or None when off."""
    return _folder


def _package_source() -> str:
    """A digest of every module of this package (read once a process, ~100 files)."""
    global _source_digest
    if _source_digest is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
        _source_digest = h.hexdigest()
    return _source_digest


def _keepable(leaves: list) -> bool:
    """Concrete arrays, those on a device all on the default one: what a kept program
    (made for one device) runs as the plain call would."""
    default = jax.devices()[0]
    return all(not isinstance(x, jax.core.Tracer) and (not isinstance(x, jax.Array) or x.devices() == {default})
               for x in leaves)


def _digest(name: str, static: dict, leaves: list, tree) -> str:
    avals = [(tuple(a.shape), str(a.dtype), bool(getattr(a, "weak_type", False)))
             for a in map(jax.typeof, leaves)]
    settings = sorted((k, repr(v)) for k, v in jax.config.values.items())
    parts = (name, repr(sorted(static.items())), str(tree), repr(avals), _package_source(), jax.__version__,
             jaxlib.__version__, jax.default_backend(), jax.device_count(), repr(settings))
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
        write_bytes(path, data)  # whole or not at all
    except OSError:  # a full disk, a folder gone: the next run traces again
        pass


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
    if _folder is None:
        return fun(*args, **kwargs, **static)
    leaves, tree = jax.tree_util.tree_flatten((args, kwargs))
    if not _keepable(leaves):  # traced, or placed on another device: the plain call
        return fun(*args, **kwargs, **static)
    digest = _digest(name, static, leaves, tree)
    program = _loaded.get(digest)
    if program is None:
        if digest in _failed:
            return fun(*args, **kwargs, **static)
        path = _folder / f"{digest}.pickle"
        exported = _load(path)
        if exported is None:
            try:
                exported = jax_export.export(fun)(*args, **kwargs, **static)
            except Exception:  # a program export cannot take: the plain call, traced each run
                _failed.add(digest)
                return fun(*args, **kwargs, **static)
            _save(path, exported)
        program = jax.jit(exported.call, compiler_options=compiler_options)
        _loaded[digest] = program
    return program(*args, **kwargs)
