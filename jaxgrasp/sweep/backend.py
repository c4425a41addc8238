"""Where a sweep's chunks run: the backend seam.

A backend maps :func:`execute.execute_chunk` over ``ChunkTask`` s and yields each task
with its ``ChunkResult`` as it finishes (any order: rows carry their own identity). The
runner writes each result before it asks for the next, so a stopped or killed sweep keeps
every chunk a backend gave back. :class:`LocalBackend` runs them one after another in this
process (every local device takes a share of each chunk's frames); :class:`RayBackend`
ships the tasks (small, picklable) and the ``ShapeSet`` (once) to Ray workers, on a local
Ray instance or a cluster (``jaxgrasp.ray_engine``), and calls ``execute_chunk`` there.
It cuts a GA chunk into pieces when the plan has fewer chunks than the cluster runs at
once (:func:`split_for`), and gives the runner each chunk whole once its pieces are done.
A row's key depends only on the sweep's seed, its seed and its shape, and a chunk's
answer not on the devices that run it nor on the rows beside it, so both backends write
the same rows.
"""
from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterable, Iterator
from typing import Protocol

from ..compile_cache import ENV_VAR, cache_dir_from_env, enable_compile_cache
from ..ray_engine import ray_map, ray_session, task_cpus, task_slots
from .execute import ChunkResult, execute_chunk
from .plan import ChunkTask
from .shapes import ShapeSet

__all__ = ["Backend", "LocalBackend", "RayBackend", "execute_on_worker", "merge_pieces", "split_for"]

#: A GA piece has at least this many rows (smaller calls cost more in fixed overhead than they gain).
MIN_PIECE_ROWS = 64
#: Pieces wanted per task the cluster runs at once (so that a node never idles for long).
PIECES_PER_SLOT = 3


class Backend(Protocol):
    """What the runner needs of a backend."""

    name: str

    def map(self, tasks: Iterable[ChunkTask], shapes: ShapeSet) -> Iterator[tuple[ChunkTask, ChunkResult]]:
        """Run the tasks; yield (task, result) as each finishes."""
        ...


class LocalBackend:
    """Runs the chunks in this process, in order."""

    name = "local"

    def map(self, tasks: Iterable[ChunkTask], shapes: ShapeSet) -> Iterator[tuple[ChunkTask, ChunkResult]]:
        """Run the tasks one by one.

        Args:
          tasks: the chunks.
          shapes: the sweep's shapes.

        Returns:
          An iterator of (task, ``ChunkResult``); a chunk runs when the next item is asked for.
        """
        for task in tasks:
            yield task, execute_chunk(task, shapes)


def execute_on_worker(task: ChunkTask, shapes: ShapeSet, cpus: int = 1) -> ChunkResult:
    """:func:`execute.execute_chunk` in a Ray worker: JAX there with one CPU device per
    core the task holds (as the command does locally) and the driver's compilation cache."""
    from ..ga import use_cpu_cores

    if os.environ.get(ENV_VAR):  # the driver's command keeps compiled programs there
        enable_compile_cache(cache_dir_from_env())
    with contextlib.suppress(RuntimeError):  # a reused worker: JAX has started already
        use_cpu_cores(cpus)
    return execute_chunk(task, shapes)


def _execute_task(item, common) -> ChunkResult:
    import ray

    shapes, cpus = common
    result = execute_on_worker(item, shapes, cpus)
    result.stats["nodes"] = [ray.get_runtime_context().get_node_id()[:12]]  # where it ran (chunks.jsonl)
    return result


def split_for(tasks: list[ChunkTask], slots: int) -> list[tuple[ChunkTask, list[ChunkTask]]]:
    """Each task with the pieces it runs as: when the plan has fewer GA chunks than
    :data:`PIECES_PER_SLOT` per slot (the tasks the cluster runs at once), GA chunks cut
    into equal pieces (of at least :data:`MIN_PIECE_ROWS` rows, all of a group the same
    frames: one compile) to about that many; exact chunks stay whole (a shape's rows prove
    together).

    >>> from jaxgrasp.sweep.plan import ChunkTask
    >>> t = ChunkTask(0, 0, 64, 256, {}, tuple((0, f"s:{i}", 0) for i in range(256)), 0, 1)
    >>> [(p.frames, len(p.rows)) for p in split_for([t], 2)[0][1]]
    [(64, 64), (64, 64), (64, 64), (64, 64)]
    """
    ga = [t for t in tasks if t.solver == "ga"]
    if slots < 2 or len(ga) >= PIECES_PER_SLOT * slots:  # one task at a time, or enough chunks already
        return [(t, [t]) for t in tasks]
    rows = sum(len(t.rows) for t in ga)
    per_piece = max(MIN_PIECE_ROWS, math.ceil(rows / (PIECES_PER_SLOT * max(1, slots))))
    out = []
    for t in tasks:
        if t.solver != "ga" or t.frames <= per_piece:
            out.append((t, [t]))
            continue
        k = math.ceil(t.frames / per_piece)
        frames = math.ceil(t.frames / k)
        pieces = [t._replace(rows=t.rows[i:i + frames], frames=frames) for i in range(0, len(t.rows), frames)]
        out.append((t, pieces))
    return out


def merge_pieces(task: ChunkTask, results: list[ChunkResult]) -> ChunkResult:
    """A chunk's result from its pieces' (in order): their rows, their times and counts
    added up (``pieces`` says how many)."""
    if len(results) == 1:
        return results[0]
    rows = [r for res in results for r in res.rows]
    stats = dict(results[0].stats)
    for key in ("frames", "rows", "generations", "evaluations"):
        stats[key] = sum(res.stats[key] for res in results)
    for key in ("compile_seconds", "solve_seconds"):
        stats[key] = round(sum(res.stats[key] for res in results), 4)
    if "nodes" in stats:
        stats["nodes"] = [n for res in results for n in res.stats.get("nodes", [])]
    stats.update(chunk=task.chunk, pieces=len(results))
    return ChunkResult(rows, stats)


class RayBackend:
    """Runs the chunks as Ray tasks, as many at once as the cluster's nodes hold.

    The cluster is joined (or the local instance started) when the backend is made, before
    the sweep touches its folder or computes an optimum: a cluster that cannot be joined
    is a ``RayUnavailable`` at once. :meth:`map` leaves it (or :meth:`close`).

    Args:
      address: None (a local Ray instance for the sweep: 127.0.0.1 only) or a cluster's
        address (``HOST:PORT`` or ``auto``).
      cpus_per_task: CPUs a chunk asks for (default this machine's cores, capped at the
        largest node's: JAX runs a chunk over all the cores it is given).
      env: environment variables for the workers.
      poll: called while waiting on the tasks (a stop request raises there).

    Raises:
      RayUnavailable: the cluster cannot be joined, or no node can run a chunk of
        ``cpus_per_task`` CPUs.

    A chunk's ``stats`` (``chunks.jsonl``) name the nodes its pieces ran on (``nodes``).
    """

    name = "ray"

    def __init__(self, address: str | None = None, cpus_per_task: int | None = None, env: dict | None = None,
                 poll=None):
        self.address, self.poll = address, poll
        self.session = ray_session(address, env)
        self.ray = self.session.__enter__()
        try:
            self.cpus_per_task = task_cpus(self.ray, cpus_per_task)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Leave the cluster (stop a local instance); idempotent."""
        if self.ray is not None:
            self.ray = None
            self.session.__exit__(None, None, None)

    def map(self, tasks: Iterable[ChunkTask], shapes: ShapeSet) -> Iterator[tuple[ChunkTask, ChunkResult]]:
        """Run the tasks on Ray; yield (task, result) as each finishes.

        Args:
          tasks: the chunks.
          shapes: the sweep's shapes (put into Ray's object store once).

        Returns:
          An iterator of (task, ``ChunkResult``) in the order they finish; closing it early
          cancels the unfinished tasks. At its end the backend leaves the cluster.

        Raises:
          RayUnavailable: the head was lost (the chunks given back so far are the runner's).
        """
        if self.ray is None:
            raise RuntimeError("this RayBackend is closed: make another")
        try:
            cpus = self.cpus_per_task
            split = split_for(list(tasks), task_slots(self.ray, cpus))
            owner = {id(p): (t, i) for t, pieces in split for i, p in enumerate(pieces)}
            done: dict[int, dict] = {}
            wanted = {t.chunk: len(pieces) for t, pieces in split}
            items = [p for _, pieces in split for p in pieces]
            for piece, result in ray_map(self.ray, _execute_task, items, common=(shapes, cpus), cpus_per_task=cpus,
                                         poll=self.poll, head=self.session.head):
                task, i = owner[id(piece)]
                parts = done.setdefault(task.chunk, {})
                parts[i] = result
                if len(parts) == wanted[task.chunk]:
                    yield task, merge_pieces(task, [parts[j] for j in range(len(parts))])
                    del done[task.chunk]
        finally:
            self.close()
