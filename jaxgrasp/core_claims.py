"""Cores a Ray worker claims on its machine, so that workers sharing a machine do not share cores.

XLA sizes a process's CPU thread pool from the cores the process may run on. Ray does not
pin its workers, so every worker of a machine spreads its threads over every core: two
one-CPU tasks on a 2-core machine each ran a sweep chunk in 34.7-35.6 s, against 24.1-26.0 s
pinned one a core (docs/performance.md, "Ray past one machine"). A worker whose task asks
for fewer CPUs than its machine has therefore claims that many cores before JAX starts:
each core is a lock file (``fcntl.flock``, released when the process ends, however it
ends) in a folder of the machine's temporary directory that only the user can write
(``user_temp``), and the worker runs on the cores it locked.
Where it cannot lock enough (other workers hold them) or the platform has no CPU affinity,
it runs unpinned, as before. Pinning changes where threads run, not what they compute.
"""
from __future__ import annotations

import os
from pathlib import Path

from .user_temp import private_temp_folder

__all__ = ["claim_cores", "claimed_cores"]

_held: list = []  # this process's lock files, open for its life
_tried: list = []  # a process claims once: later, JAX's threads exist and would not follow the pin


def claimed_cores() -> list[int]:
    """The cores this process holds (empty: none claimed)."""
    return [cpu for cpu, _ in _held]


def claim_cores(count: int, folder: Path | None = None) -> list[int]:
    """Pin this process to ``count`` cores of its machine that no other claiming process
    holds; call before JAX's first operation (XLA sizes its thread pool then).

    Args:
      count: the cores the task asked for.
      folder: where the cores' lock files are (default ``user_temp.private_temp_folder``'s
        folder for them, shared by the user's processes; none there: nothing is pinned).

    Returns:
      The cores claimed, or [] where nothing was pinned: ``count`` covers every core the
      process may use, other processes hold too many, the platform has no affinity, or
      there is no folder for the locks of this user's alone (``user_temp``).
      A process claims once, on its first call (a reused worker keeps what it got, a
      claim or none: the threads JAX has started since would not follow a later pin).
    """
    if _tried:
        return claimed_cores()
    _tried.append(count)
    if not hasattr(os, "sched_setaffinity") or count < 1:
        return []
    import fcntl

    allowed = sorted(os.sched_getaffinity(0))
    if count >= len(allowed):
        return []  # the whole machine: nobody to share it with
    folder = private_temp_folder("cores") if folder is None else folder
    try:
        if folder is None:  # no folder of this user's alone: nothing to lock in
            return []
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return []
    got = []
    for cpu in allowed:
        try:
            f = open(folder / f"core-{cpu}.lock", "a")  # noqa: SIM115 (held open: the lock lives with it)
        except OSError:
            continue
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # another worker runs there
            f.close()
            continue
        got.append((cpu, f))
        if len(got) == count:
            break
    if len(got) < count:
        for _, f in got:
            f.close()  # (closing releases the lock)
        return []
    try:
        os.sched_setaffinity(0, {cpu for cpu, _ in got})
    except OSError:
        for _, f in got:
            f.close()
        return []
    _held.extend(got)
    return claimed_cores()
