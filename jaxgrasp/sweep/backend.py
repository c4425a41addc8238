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

The sweep's missing exhaustive optima (``gap = true``) go through the same backend, before
the chunks: :meth:`Backend.map_optima` yields their records as they finish.
:class:`LocalBackend` computes them one after another here; :class:`RayBackend` as Ray
tasks of a few shapes each (:func:`group_optima`), every record naming the node it ran on.
Both make the same ``exact.exhaustive`` call, so the optima are the same, bit for bit.
"""
from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Iterator
from typing import Protocol

from ..ray_compiled import CompiledExchange
from ..ray_engine import ray_map, ray_session, task_cpus, task_slots
from .execute import ChunkResult, execute_chunk
from .optimum import optima_one_by_one, optimum_records
from .plan import ChunkTask
from .shapes import ShapeSet

__all__ = ["Backend", "LocalBackend", "RayBackend", "execute_on_worker", "group_optima", "merge_pieces",
           "split_for"]

#: A GA piece has at least this many rows (smaller calls cost more in fixed overhead than they gain).
MIN_PIECE_ROWS = 64
#: Pieces wanted per task the cluster runs at once (so that a node never idles for long).
PIECES_PER_SLOT = 3
#: A Ray task computes at least this many optima (one is ~30 ms once its bucket is compiled:
#: fewer would cost more in task overhead than they gain).
MIN_OPTIMA_PER_TASK = 4


class Backend(Protocol):
    """What the runner needs of a backend."""

    name: str

    def map(self, tasks: Iterable[ChunkTask], shapes: ShapeSet) -> Iterator[tuple[ChunkTask, ChunkResult]]:
        """Run the tasks; yield (task, result) as each finishes."""
        ...

    def map_optima(self, todo: list[tuple[str, tuple]], shapes: ShapeSet) -> Iterator[list[dict]]:
        """Compute the exhaustive optima of (shape id, feasibility key) pairs; yield lists
        of their records (``optimum.optimum_records``) as they finish, in any order."""
        ...

    def engine(self) -> dict:
        """What ran the sweep, for its summary (``engine``): the backend's name and its own figures."""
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

    def map_optima(self, todo: list[tuple[str, tuple]], shapes: ShapeSet) -> Iterator[list[dict]]:
        """The optima one after another in this process (``optimum.optima_one_by_one``):
        one record a step, computed when the next is asked for."""
        return optima_one_by_one(todo, shapes)

    def engine(self) -> dict:
        """``{"name": "local"}``."""
        return {"name": self.name}


def _prepare_worker(cpus: int) -> None:
    """JAX in a Ray worker: one CPU device per core the task holds (as the command does
    locally; ``ray_engine.ray_map`` has turned on the compilation cache)."""
    from ..ga import use_cpu_cores

    with contextlib.suppress(RuntimeError):  # a reused worker: JAX has started already
        use_cpu_cores(cpus)


def execute_on_worker(task: ChunkTask, shapes: ShapeSet, cpus: int = 1) -> ChunkResult:
    """:func:`execute.execute_chunk` in a Ray worker: JAX there with one CPU device per
    core the task holds (as the command does locally)."""
    _prepare_worker(cpus)
    return execute_chunk(task, shapes)


def _execute_task(item, common) -> ChunkResult:
    import ray

    shapes, cpus = common
    result = execute_on_worker(item, shapes, cpus)
    result.stats["nodes"] = [ray.get_runtime_context().get_node_id()[:12]]  # where it ran (chunks.jsonl)
    return result


def _optima_task(items, common) -> list[dict]:
    import ray

    shapes, cpus = common
    _prepare_worker(cpus)
    node = ray.get_runtime_context().get_node_id()[:12]  # where it ran (optima.jsonl)
    return [dict(rec, node=node) for rec in optimum_records(items, shapes)]


def group_optima(todo: list[tuple[str, tuple]], bucket: Callable[[str], int], slots: int) -> list[tuple]:
    """The optima cut into the Ray tasks that compute them: sorted by ``bucket`` (a shape
    id's, ``ShapeSet.bucket``: a task compiles few programs), about :data:`PIECES_PER_SLOT`
    tasks per slot, each of at least :data:`MIN_OPTIMA_PER_TASK` optima (the last may have
    fewer).

    >>> todo = [(f"s:{i}", ("paper", 0.0, 0.0, 0.0)) for i in range(20)]
    >>> [len(g) for g in group_optima(todo, lambda s: 64, 2)], [len(g) for g in group_optima(todo, lambda s: 64, 1)]
    ([4, 4, 4, 4, 4], [7, 7, 6])
    >>> [s for s, _ in group_optima(todo[:5], lambda s: -int(s[2:]), 1)[0]]
    ['s:4', 's:3', 's:2', 's:1']
    """
    items = sorted(todo, key=lambda t: (bucket(t[0]), t))
    size = max(MIN_OPTIMA_PER_TASK, math.ceil(len(items) / (PIECES_PER_SLOT * max(1, slots))))
    return [tuple(items[i:i + size]) for i in range(0, len(items), size)]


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
    is a ``RayUnavailable`` at once. :meth:`map_optima` runs the optima on it (and leaves
    it only when stopped or failed); :meth:`map` runs the chunks and then leaves it (or
    :meth:`close`).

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

    A chunk's ``stats`` (``chunks.jsonl``) name the nodes its pieces ran on (``nodes``), an
    optimum's record (``optima.jsonl``) the node it ran on (``node``). A program compiled on
    one node is loaded by the others (``exchange``, a ``ray_compiled.CompiledExchange``;
    its ``stats`` are the summary's ``engine.programs_shared``).
    """

    name = "ray"

    def __init__(self, address: str | None = None, cpus_per_task: int | None = None, env: dict | None = None,
                 poll=None):
        self.address, self.poll = address, poll
        self.exchange = CompiledExchange()  # programs compiled on one node, loaded on the others
        self.session = ray_session(address, env)
        self.ray = self.session.__enter__()
        try:
            self.cpus_per_task = task_cpus(self.ray, cpus_per_task)
        except BaseException:
            self.close()
            raise

    def engine(self) -> dict:
        """The summary's ``engine``: ``ray``, the address (None: a local instance), the CPUs
        a task asked for, and the compiled programs passed between the nodes."""
        return {"name": self.name, "address": self.address, "cpus_per_task": self.cpus_per_task,
                "programs_shared": dict(self.exchange.stats)}

    def close(self) -> None:
        """Leave the cluster (stop a local instance); idempotent."""
        if self.ray is not None:
            self.ray = None
            self.session.__exit__(None, None, None)

    def map_optima(self, todo: list[tuple[str, tuple]], shapes: ShapeSet) -> Iterator[list[dict]]:
        """Compute the optima as Ray tasks of a few each (:func:`group_optima`); yield each
        task's records as it finishes.

        Args:
          todo: (shape id, feasibility key) pairs.
          shapes: the sweep's shapes (put into Ray's object store once).

        Returns:
          An iterator of lists of records (``optimum.optimum_records``, with ``node``), in
          the order the tasks finish; closing it early cancels the unfinished tasks and
          leaves the cluster, as an error does. At its end the cluster stays joined for
          :meth:`map`.

        Raises:
          RayUnavailable: the head was lost (the optima given back so far are the runner's).
        """
        if self.ray is None:
            raise RuntimeError("this RayBackend is closed: make another")
        try:
            cpus = self.cpus_per_task
            groups = group_optima(list(todo), shapes.bucket, task_slots(self.ray, cpus))
            with contextlib.closing(ray_map(self.ray, _optima_task, groups, common=(shapes, cpus), cpus_per_task=cpus,
                                            poll=self.poll, head=self.session.head,
                                            exchange=self.exchange)) as results:
                for _, recs in results:
                    yield recs
        except BaseException:  # stopped or failed: the run ends here, and so does its Ray session
            self.close()
            raise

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
                                         poll=self.poll, head=self.session.head, exchange=self.exchange):
                task, i = owner[id(piece)]
                parts = done.setdefault(task.chunk, {})
                parts[i] = result
                if len(parts) == wanted[task.chunk]:
                    yield task, merge_pieces(task, [parts[j] for j in range(len(parts))])
                    del done[task.chunk]
        finally:
            self.close()
