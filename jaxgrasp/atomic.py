"""Files written whole or not at all: a kill at any instant leaves the old file or the new one.

Every output of a run that is rewritten (``grasps.csv``, ``summary.json``, annotated PNGs,
the video) is written to a temporary name beside its target and renamed over it
(``os.replace`` is atomic on one file system). A leftover temporary file is the trace of a
kill mid-write; :func:`remove_partials` clears them.
"""
from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

__all__ = ["PARTIAL_SUFFIX", "atomic_open", "partial_path", "remove_older", "remove_partials", "write_bytes",
           "write_text"]

#: The ending of a file being written (``name.part``, ``annotated.mp4.part.mp4``).
PARTIAL_SUFFIX = ".part"


def partial_path(path, unique: bool = False) -> Path:
    """The temporary name of ``path`` while it is written: ``.NAME.part`` beside it, or
    ``.NAME.PID-THREAD.part`` when ``unique`` (several writers of the same file at once).

    >>> partial_path("out/summary.json").name
    '.summary.json.part'
    """
    p = Path(path)
    writer = f".{os.getpid()}-{threading.get_ident()}" if unique else ""
    return p.with_name(f".{p.name}{writer}{PARTIAL_SUFFIX}")


@contextlib.contextmanager
def atomic_open(path, mode: str = "w", *, fsync: bool = False, unique: bool = False, **kwargs) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on a clean exit, flush it and rename it to
    ``path``; on an exception, remove it (``path`` keeps its old content).

    The rename makes the write whole under a killed process; ``fsync`` also makes it
    durable under a power cut (slower: off by default); ``unique`` gives each writer its
    own temporary file, for a file that several processes or threads may write at once.

    >>> import tempfile; d = Path(tempfile.mkdtemp())
    >>> with atomic_open(d / "a.txt") as fh:
    ...     _ = fh.write("new")
    >>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('new', ['a.txt'])
    """
    path = Path(path)
    tmp = partial_path(path, unique)
    fh = open(tmp, mode, **kwargs)
    try:
        yield fh
        fh.flush()
        if fsync:
            os.fsync(fh.fileno())
        fh.close()
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):  # its flush fails again on a full disk
            fh.close()
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_bytes(path, data: bytes, unique: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (``unique``: as ``atomic_open``); returns ``path``."""
    with atomic_open(path, "wb", unique=unique) as fh:
        fh.write(data)
    return Path(path)


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return Path(path)


def remove_partials(folder, older_than_s: float | None = None) -> int:
    """Remove the temporary files a killed run left in ``folder`` (not recursive); with
    ``older_than_s``, only those not written to for that long (another writer's are young).

    Returns:
      How many were removed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    partials = (p for p in folder.iterdir() if p.name.startswith(".") and PARTIAL_SUFFIX in p.name and p.is_file())
    return remove_older(partials, older_than_s)


def remove_older(paths, older_than_s: float | None) -> int:
    """Remove each of ``paths`` last written at least ``older_than_s`` seconds ago (None:
    every one); one another process removed or renamed meanwhile is passed over. Returns
    how many were removed."""
    n, now = 0, time.time()
    for p in paths:
        with contextlib.suppress(OSError):  # (gone meanwhile)
            if older_than_s is not None and now - p.stat().st_mtime < older_than_s:
                continue
            p.unlink()
            n += 1
    return n
