"""Where a sweep's chunks run: the backend seam.

A backend maps :func:`execute.execute_chunk` over ``ChunkTask`` s and yields each task
with its ``ChunkResult`` as it finishes (any order: rows carry their own identity). The
runner writes each result before it asks for the next, so a stopped or killed sweep keeps
every chunk a backend gave back. :class:`LocalBackend` runs them one after another in this
process (every local device takes a share of each chunk's frames); :class:`RayBackend`
ships the tasks (small, picklable) and the ``ShapeSet`` (once) to Ray workers, on a local
Ray instance or a cluster (``jaxgrasp.ray_engine``), and calls ``execute_chunk`` there.
A row's key depends only on the sweep's seed, its seed and its shape, and a chunk's
answer not on the devices that run it, so both backends write the same rows.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from typing import Protocol

from ..compile_cache import ENV_VAR, cache_dir_from_env, enable_compile_cache
from ..ray_engine import cpus_per_task_default, ray_map, ray_session
from .execute import ChunkResult, execute_chunk
from .plan import ChunkTask
from .shapes import ShapeSet

__all__ = ["Backend", "LocalBackend", "RayBackend", "execute_on_worker"]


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
    shapes, cpus = common
    return execute_on_worker(item, shapes, cpus)


class RayBackend:
    """Runs the chunks as Ray tasks, as many at once as the cluster's CPUs hold.

    Args:
      address: None (a local Ray instance for the sweep: 127.0.0.1 only) or a cluster's
        address (``HOST:PORT`` or ``auto``).
      cpus_per_task: CPUs a chunk asks for (default every core of this machine: JAX runs a
        chunk over all the cores it is given).
      env: environment variables for the workers.
    """

    name = "ray"

    def __init__(self, address: str | None = None, cpus_per_task: int | None = None, env: dict | None = None):
        self.address, self.env = address, env
        self.cpus_per_task = cpus_per_task or cpus_per_task_default()

    def map(self, tasks: Iterable[ChunkTask], shapes: ShapeSet) -> Iterator[tuple[ChunkTask, ChunkResult]]:
        """Run the tasks on Ray; yield (task, result) as each finishes.

        Args:
          tasks: the chunks.
          shapes: the sweep's shapes (put into Ray's object store once).

        Returns:
          An iterator of (task, ``ChunkResult``) in the order they finish; closing it early
          cancels the unfinished tasks (and stops a local Ray instance).
        """
        with ray_session(self.address, self.env) as ray:
            yield from ray_map(ray, _execute_task, list(tasks), common=(shapes, self.cpus_per_task),
                               cpus_per_task=self.cpus_per_task)
