"""Where a sweep's chunks run: the backend seam.

A backend maps :func:`execute.execute_chunk` over ``ChunkTask`` s and yields each task
with its ``ChunkResult`` as it finishes (any order: rows carry their own identity). The
runner writes each result before it asks for the next, so a stopped or killed sweep keeps
every chunk a backend gave back. :class:`LocalBackend` runs them one after another in this
process (every local device takes a share of each chunk's frames); a backend over several
machines (Ray) needs only a ``map`` that ships the tasks (small, picklable) and the
``ShapeSet`` once, and calls ``execute_chunk`` there.
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Protocol

from .execute import ChunkResult, execute_chunk
from .plan import ChunkTask
from .shapes import ShapeSet

__all__ = ["Backend", "LocalBackend"]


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
