"""Compiled programs passed between the nodes of a Ray run, through Ray's object store.

A node compiles a program once for its persistent compilation cache (``compile_cache``),
but the nodes of a cluster rarely share a disk: without help, every node compiles every
program a run needs (3-15 s each on a small CPU). Here a task gives back the cache entries
it wrote (JAX's ``*-cache`` files, ~1 MB each), the driver keeps them, and every task it
submits later gets them and writes the ones its node lacks before it starts, so JAX finds
them where it looks. A node then loads in a fraction of a second what another one compiled
(the nodes of the first wave, which start before any task has finished, still compile).

- **Which folder a worker uses** (:func:`worker_cache_folder`): the node's own
  ``JAXGRASP_NODE_COMPILE_CACHE`` (set where ``ray start`` ran on that machine), else the
  driver's folder (``JAXGRASP_COMPILE_CACHE``, which the command hands to its tasks) when
  it can be created there, else a folder of the node's temporary directory that only the
  user can write; a worker whose environment sets JAX's own ``JAX_COMPILATION_CACHE_DIR``
  uses that; the driver's ``off`` (``--no-compile-cache``) turns the cache and the
  passing off.
- **Only between like machines**: a compiled CPU program is code for one instruction set,
  so entries are kept per :func:`machine_kind` (the OS, the architecture and the CPU's
  feature flags) and a node takes only its own kind's.
- **Bounded**: the driver keeps at most :data:`MAX_BYTES` of entries (the first ones
  given: a run's programs are few), and a task gives back only the entries that appeared
  in its folder while it ran (on a folder several machines share, also theirs: give each
  machine kind its own folder there).
- **Not checked**: an entry a writer left short (a process killed inside JAX's write)
  is passed as it is; JAX then warns and compiles, but keeps the short file.

The answers are the programs' either way (JAX's cache key is the program, its options
and the versions): passing them changes how long a node waits, not what it computes.
"""
from __future__ import annotations

import hashlib
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .compile_cache import ENV_VAR, cache_dir_from_env, enable_compile_cache
from .user_temp import private_temp_folder

__all__ = ["MAX_BYTES", "NODE_ENV_VAR", "CompiledExchange", "Package", "machine_kind", "run_sharing",
           "run_with_programs", "worker_cache_folder"]

#: A node's own folder for compiled programs (in the environment of its ``ray start``).
NODE_ENV_VAR = "JAXGRASP_NODE_COMPILE_CACHE"
#: The most bytes of compiled programs the driver keeps and hands out in one run.
MAX_BYTES = 64 * 2**20
#: JAX's persistent cache writes one file a program, named ``<program>-<key>-cache``.
_SUFFIX = "-cache"
_ATIME_SUFFIX = "-atime"
#: A file this young (seconds) may still be being written.
_SETTLE_SECONDS = 0.5


def machine_kind() -> str:
    """This machine's kind for compiled programs: the OS, the architecture, a hash of the
    CPU's feature flags (two machines of one kind run each other's programs).

    >>> machine_kind() == machine_kind() and machine_kind().count("-") >= 2
    True
    """
    flags = ""
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((ln for ln in f if ln.startswith(("flags", "Features"))), "")
    except OSError:  # not Linux: the processor's name stands in
        flags = platform.processor()
    digest = hashlib.sha1(" ".join(sorted(flags.split(":")[-1].split())).encode()).hexdigest()[:12]
    return f"{platform.system()}-{platform.machine()}-{digest}"


def worker_cache_folder(environ=os.environ) -> Path | None:
    """The compilation cache folder a Ray worker uses (turned on), or None: the driver
    turned the cache off, the task is not a ``jaxgrasp`` command's (JAX's configuration is
    then its caller's), or no folder can be made (see the module's docstring)."""
    node, driver = environ.get(NODE_ENV_VAR), environ.get(ENV_VAR)
    if driver is None and not node:
        return None
    if driver is not None and cache_dir_from_env(environ) is None:
        return None  # the driver's --no-compile-cache
    for candidate in (node, str(cache_dir_from_env(environ)) if driver is not None else None):
        if candidate:
            folder = enable_compile_cache(Path(candidate).expanduser())
            if folder is not None:
                return folder
    private = private_temp_folder("compiled")
    return None if private is None else enable_compile_cache(private)


def _entries(folder: Path) -> set[str]:
    try:
        return {p.name for p in folder.iterdir() if p.name.endswith(_SUFFIX)}
    except OSError:
        return set()


@dataclass
class Package:
    """What a task gives back besides its result: the entries its node wrote while it ran
    (name to bytes), that node's :func:`machine_kind`, and how many offered entries it
    wrote into its folder before it started (``taken``)."""

    kind: str
    entries: dict[str, bytes] = field(default_factory=dict)
    taken: int = 0


def _take(folder: Path, offered: dict[str, dict[str, bytes]], kind: str) -> int:
    """Write the offered entries of this machine's kind that the folder lacks (each whole:
    a temporary name, then a rename, so JAX never reads half a file)."""
    have = _entries(folder)
    taken = 0
    for name, data in offered.get(kind, {}).items():
        if name in have or "/" in name or not name.endswith(_SUFFIX):
            continue
        tmp = folder / f".{name}.{os.getpid()}.tmp"
        try:
            tmp.write_bytes(data)
            os.replace(tmp, folder / name)
            # JAX's eviction (a cache of limited size) reads each entry's access time from this file
            (folder / (name[: -len(_SUFFIX)] + _ATIME_SUFFIX)).write_bytes(time.time_ns().to_bytes(8, "little"))
            taken += 1
        except OSError:  # a full or read-only disk: the node compiles instead
            tmp.unlink(missing_ok=True)
    return taken


def run_with_programs(folder: Path, offered: dict[str, dict[str, bytes]] | None, call) -> tuple[Any, Package]:
    """``call()`` with the offered compiled programs in ``folder`` (the ones of this
    machine's kind that it lacks, written first), giving back those ``call`` wrote.

    >>> import tempfile
    >>> a, b = Path(tempfile.mkdtemp()), Path(tempfile.mkdtemp())
    >>> _, pkg = run_with_programs(a, None, lambda: (a / "jit_f-1-cache").write_bytes(b"xla"))
    >>> sorted(pkg.entries), pkg.taken
    (['jit_f-1-cache'], 0)
    >>> _, again = run_with_programs(b, {pkg.kind: pkg.entries}, lambda: None)
    >>> (b / "jit_f-1-cache").read_bytes(), again.taken, again.entries
    (b'xla', 1, {})
    """
    kind = machine_kind()
    taken = _take(folder, offered or {}, kind)
    before = _entries(folder)
    result = call()
    return result, Package(kind, _written(folder, _entries(folder) - before), taken)


def _written(folder: Path, names: set[str]) -> dict[str, bytes]:
    """The entries ``names`` whole: JAX writes a file in place, so one younger than
    :data:`_SETTLE_SECONDS` is given time first, and one whose size changed while it was
    read (another process still writing it) is left out (that node compiles it)."""
    stats = {}
    for name in names:
        try:
            stats[name] = (folder / name).stat()
        except OSError:  # evicted meanwhile
            pass
    if stats:
        youngest = time.time() - max(st.st_mtime for st in stats.values())
        if youngest < _SETTLE_SECONDS:  # (a clock ahead of this one: still at most the settle time)
            time.sleep(min(_SETTLE_SECONDS, _SETTLE_SECONDS - youngest))
    out = {}
    for name in sorted(stats):
        try:
            data = (folder / name).read_bytes()
            if len(data) == (folder / name).stat().st_size:
                out[name] = data
        except OSError:
            pass
    return out


def run_sharing(fn, item, common, offered: dict[str, dict[str, bytes]] | None) -> tuple[Any, Package]:
    """A Ray task (``ray_engine.ray_map`` runs every task so): ``fn(item, common)`` with
    the run's compiled programs in the worker's cache folder (:func:`worker_cache_folder`,
    :func:`run_with_programs`).

    Args:
      fn: the task's function.
      item, common: its arguments.
      offered: :meth:`CompiledExchange.offer`'s entries, by machine kind (None: none).

    Returns:
      (``fn``'s result, a :class:`Package`).
    """
    folder = worker_cache_folder()
    if folder is None:
        return fn(item, common), Package(machine_kind())
    return run_with_programs(folder, offered, lambda: fn(item, common))


class CompiledExchange:
    """The driver's side: the entries tasks gave back, by machine kind, offered to every
    task submitted after them (one object in Ray's object store, put again only when it
    grows).

    Attributes:
      stats: ``programs_given`` (entries tasks gave back and were kept), ``bytes``,
        ``programs_taken`` (entries nodes wrote into their folders from the offer).
    """

    def __init__(self):
        self._entries: dict[str, dict[str, bytes]] = {}
        self._bytes = 0
        self._ref = None
        self.stats = {"programs_given": 0, "bytes": 0, "programs_taken": 0}

    def offer(self, ray):
        """The entries so far as an object reference (None while there are none)."""
        if not self._entries:
            return None
        if self._ref is None:
            self._ref = ray.put(self._entries)
        return self._ref

    def absorb(self, package: Package) -> None:
        """Keep a task's entries (within :data:`MAX_BYTES`) and count what it took."""
        self.stats["programs_taken"] += package.taken
        mine = self._entries.get(package.kind, {})
        for name, data in package.entries.items():
            if name in mine or self._bytes + len(data) > MAX_BYTES:
                continue
            mine[name] = data
            self._bytes += len(data)
            self.stats["programs_given"] += 1
            self._ref = None  # the next offer puts the larger set
        if mine:
            self._entries[package.kind] = mine
        self.stats["bytes"] = self._bytes
