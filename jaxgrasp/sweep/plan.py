"""The sweep's plan: configurations grouped by what compiles, and their rows cut into chunks.

A row is one (configuration, shape, seed). Configurations that differ only in traced
values (rates, limits, separation, tolerances: ``GAParams``) share one compiled program:
they run as per-frame parameters of the same ``solve_batch`` call. Those that differ in
the static ``GAStructure`` (generation size, encoding, selection, elitism, polish, gene
sampling, objective, robust or not), or whose shapes lie on another bucket, form another
group: one compile each. A group's rows (configuration-major, then seed, then shape) are
cut into :class:`ChunkTask` s of at most ``chunk`` rows; every chunk of a group runs the
same number of frames (the last one filled up), so a group compiles once, on a resume too.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from ..ga.config import GAConfig
from .shapes import ShapeSet
from .spec import SweepSpec

__all__ = ["ChunkTask", "Group", "Plan", "make_plan", "row_key"]


class ChunkTask(NamedTuple):
    """One compiled call's work: small and picklable (no arrays), for any backend.

    Fields:
      chunk: the chunk's number in this run.
      group: its group's number.
      bucket: the boundary bucket of its shapes.
      frames: the frames the call runs (rows filled up with copies of the last one).
      configs: the configurations its rows use, by number: ``GAConfig`` fields as a dict.
      rows: (configuration number, shape id, seed) per row.
      sweep_seed: the sweep's seed (each row's key is derived from it, the row's seed and
        its shape id, never from its position).
      slots: work-pool slots per device.
    """

    chunk: int
    group: int
    bucket: int
    frames: int
    configs: dict
    rows: tuple
    sweep_seed: int
    slots: int


class Group(NamedTuple):
    """Configurations and shapes that run in one compiled program.

    Fields:
      number: the group's number.
      structure: the ``GAStructure`` of its configurations.
      bucket: the bucket of its shapes.
      configs: its configuration numbers.
      shapes: its shape ids.
      frames: frames per call (min(chunk, the group's rows)).
    """

    number: int
    structure: tuple
    bucket: int
    configs: tuple
    shapes: tuple
    frames: int


@dataclasses.dataclass
class Plan:
    """What a sweep runs.

    Attributes:
      configs: every configuration, by number.
      changes: each configuration's varied fields.
      groups: the compile groups.
      tasks: the chunks still to run (rows already in the table left out).
      total_rows: rows of the whole sweep.
      done_rows: rows already in the table.
      seeds: the GA seeds.
    """

    configs: list[GAConfig]
    changes: list[dict]
    groups: list[Group]
    tasks: list[ChunkTask]
    total_rows: int
    done_rows: int
    seeds: tuple

    @property
    def remaining_rows(self) -> int:
        """Rows the tasks will add."""
        return sum(len(t.rows) for t in self.tasks)


def row_key(config: int, shape: str, seed: int) -> tuple:
    """The identity of a row (one per configuration x shape x seed)."""
    return (int(config), str(shape), int(seed))


def make_plan(spec: SweepSpec, shapes: ShapeSet, done: set = frozenset(), *, chunk: int | None = None) -> Plan:
    """Expand a sweep into groups and chunks.

    Args:
      spec: the checked sweep.
      shapes: its shapes.
      done: :func:`row_key` s already in the table (``--resume``): left out of the tasks.
      chunk: rows per call (default ``spec.chunk``).

    Returns:
      A :class:`Plan`.
    """
    chunk = spec.chunk if chunk is None else chunk
    configs = spec.configurations()
    changes = spec.changes()
    by_structure: dict = {}
    for i, cfg in enumerate(configs):
        by_structure.setdefault(tuple(cfg.structure()), []).append(i)
    by_bucket: dict = {}
    for sid in shapes.ids:
        by_bucket.setdefault(shapes.bucket(sid), []).append(sid)
    groups, tasks, total, n_done = [], [], 0, 0
    for structure, members in by_structure.items():
        for bucket, sids in sorted(by_bucket.items()):
            rows = [row_key(c, s, seed) for c in members for seed in spec.seeds for s in sids]
            group = Group(len(groups), structure, bucket, tuple(members), tuple(sids), min(chunk, len(rows)))
            groups.append(group)
            total += len(rows)
            todo = [r for r in rows if r not in done]
            n_done += len(rows) - len(todo)
            for start in range(0, len(todo), group.frames):
                part = tuple(todo[start: start + group.frames])
                used = sorted({c for c, _, _ in part})
                tasks.append(ChunkTask(len(tasks), group.number, bucket, group.frames,
                                       {c: dataclasses.asdict(configs[c]) for c in used}, part, spec.seed,
                                       spec.slots))
    return Plan(configs, changes, groups, tasks, total, n_done, spec.seeds)
