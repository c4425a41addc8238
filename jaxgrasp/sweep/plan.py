"""The sweep's plan: configurations grouped by what compiles, and their rows cut into chunks.

A row is one (configuration, shape, seed). Configurations that differ only in traced
values (rates, limits, separation, tolerances: ``GAParams``) share one compiled program:
they run as per-frame parameters of the same ``solve_batch`` call. Those that differ in
the static ``GAStructure`` (generation size, encoding, selection, elitism, polish, gene
sampling, objective, robust or not), or whose shapes lie on another bucket, form another
group: one compile each. A group's rows (configuration-major, then seed, then shape) are
cut into :class:`ChunkTask` s of at most ``chunk`` rows; every chunk of a group runs the
same number of frames (the last one filled up), so a group compiles once, on a resume too.

A configuration whose ``solver`` is ``"exact"`` (or ``"auto"`` on a bucket that
``certified.solver_for`` proves) is proved instead (``exact.exhaustive_batch``): such
configurations form groups of their own, by objective, robust or not, and bucket (what
the proof compiles). The answer does not depend on the seed nor on the GA's parameters,
only on the shape and the feasibility (``optimum.feasibility_key``), so an exact chunk
holds the rows of up to ``frames`` shapes of one feasibility, every seed and every
configuration of it, and proves each shape once.

A configuration with friction (``SweepSpec.problems``: ``fingers`` or ``friction`` set) runs
frame by frame (``friction_rows``): its groups are by (solver, fingers, robust or not) and
bucket, what the frictional GA and proof compile; its tasks carry each configuration's
problem (``ChunkTask.problems``); ``"auto"`` proves the buckets
``choices.FRICTION_AUTO_MAX_POINTS`` gives for its fingers.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

from ..certified import AUTO_MAX_POINTS, solver_for
from ..choices import FRICTION_AUTO_MAX_POINTS
from ..exact import MAX_EXHAUSTIVE_BUCKET
from ..ga.config import GAConfig
from ..problem import FRICTIONLESS_FINGERS, GraspProblem, problem_of
from .shapes import ShapeSet
from .spec import SOLVER_KEY, SweepSpec, SweepSpecError

__all__ = ["ChunkTask", "Group", "Plan", "check_solvers", "exact_structure", "friction_structure", "make_plan",
           "row_key"]


class ChunkTask(NamedTuple):
    """One compiled call's work: small and picklable (no arrays), for any backend.

    Fields:
      chunk: the chunk's number in this run.
      group: its group's number.
      bucket: the boundary bucket of its shapes.
      frames: the frames the call runs (rows filled up with copies of the last one); for
        ``solver = "exact"``, the proofs (its shapes filled up with copies of the last).
      configs: the configurations its rows use, by number: ``GAConfig`` fields as a dict.
      rows: (configuration number, shape id, seed) per row.
      sweep_seed: the sweep's seed (each row's key is derived from it, the row's seed and
        its shape id, never from its position).
      slots: work-pool slots per device.
      solver: ``"ga"`` (one ``solve_batch`` call) or ``"exact"`` (one
        ``exhaustive_batch`` call over its shapes, all of one feasibility).
      problems: None (four frictionless fingers: each configuration's own problem), or,
        for a frictional group, each configuration's ``GraspProblem`` fields by number:
        its rows run frame by frame (``friction_rows.friction_chunk``).
    """

    chunk: int
    group: int
    bucket: int
    frames: int
    configs: dict
    rows: tuple
    sweep_seed: int
    slots: int
    solver: str = "ga"
    problems: dict | None = None


class Group(NamedTuple):
    """Configurations and shapes that run in one compiled program.

    Fields:
      number: the group's number.
      structure: the ``GAStructure`` of its configurations; for ``solver = "exact"``,
        (objective, robust): what the proof compiles.
      bucket: the bucket of its shapes.
      configs: its configuration numbers.
      shapes: its shape ids.
      frames: frames per call (min(chunk, the group's rows)); for ``solver = "exact"``,
        shapes proved per call (min(shapes, max(1, chunk // the most rows a shape has
        of one feasibility))).
      solver: ``"ga"`` or ``"exact"``.
    """

    number: int
    structure: tuple
    bucket: int
    configs: tuple
    shapes: tuple
    frames: int
    solver: str = "ga"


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
      solvers: each configuration's solver as given (``"ga"``, ``"exact"``, ``"auto"``).
      problems: each configuration's grasp problem (``SweepSpec.problems``).
    """

    configs: list[GAConfig]
    changes: list[dict]
    groups: list[Group]
    tasks: list[ChunkTask]
    total_rows: int
    done_rows: int
    seeds: tuple
    solvers: list = dataclasses.field(default_factory=list)
    problems: list = dataclasses.field(default_factory=list)

    @property
    def remaining_rows(self) -> int:
        """Rows the tasks will add."""
        return sum(len(t.rows) for t in self.tasks)


def row_key(config: int, shape: str, seed: int) -> tuple:
    """The identity of a row (one per configuration x shape x seed)."""
    return (int(config), str(shape), int(seed))


def exact_structure(config) -> tuple:
    """What a proof of a problem (or a ``GAConfig``'s) compiles: (objective, robust or not)."""
    problem = problem_of("exact_structure", config)
    return (problem.objective, bool(problem.robust))


def friction_structure(problem: GraspProblem) -> tuple:
    """What a frictional problem's GA or proof compiles: ("friction", fingers, robust or not)."""
    return ("friction", problem.fingers, bool(problem.robust))


def check_solvers(spec: SweepSpec, shapes: ShapeSet) -> None:
    """Refuse, before anything runs, an exact configuration on a bucket the exact solver
    does not take.

    Raises:
      SweepSpecError: naming the solver's key and the buckets.
    """
    too_large = sorted({b for b in map(shapes.bucket, shapes.ids) if b > MAX_EXHAUSTIVE_BUCKET})
    four = [s for s, p in zip(spec.solvers(), spec.problems()) if p.fingers == FRICTIONLESS_FINGERS]
    if too_large and "exact" in four:  # (the two- and three-finger frictional proofs take any bucket)
        table = spec.mode if SOLVER_KEY in spec.axes else "ga" if SOLVER_KEY in spec.data.get("ga", {}) else "sweep"
        raise SweepSpecError(spec.source, f"[{table}] {SOLVER_KEY}",
                             f"'exact' proves four fingers on buckets of up to {MAX_EXHAUSTIVE_BUCKET} points, but "
                             f"shapes lie on "
                             f"{too_large} (use 'auto': proofs up to {AUTO_MAX_POINTS}, the GA beyond)")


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
    solvers = spec.solvers()
    problems = spec.problems()
    by_bucket: dict = {}
    for sid in shapes.ids:
        by_bucket.setdefault(shapes.bucket(sid), []).append(sid)
    # (solver, compiled structure) -> bucket -> configurations; "auto" resolves per bucket
    by_program: dict = {}
    for i, cfg in enumerate(configs):
        frictional = not problems[i].frictionless  # (a problem without friction has four fingers)
        for bucket in sorted(by_bucket):
            if frictional:
                solver = solver_for(solvers[i], bucket, FRICTION_AUTO_MAX_POINTS[problems[i].fingers])
                structure = friction_structure(problems[i])
            else:
                solver = solver_for(solvers[i], bucket)
                structure = tuple(cfg.structure()) if solver == "ga" else exact_structure(cfg)
            by_program.setdefault((solver, structure), {}).setdefault(bucket, []).append(i)
    groups, tasks = [], []
    total = n_done = 0
    for (solver, structure), buckets in by_program.items():
        for bucket, members in sorted(buckets.items()):
            sids = by_bucket[bucket]
            number = len(groups)
            if solver == "ga":
                rows = [row_key(c, s, seed) for c in members for seed in spec.seeds for s in sids]
                group = Group(number, structure, bucket, tuple(members), tuple(sids), min(chunk, len(rows)))
                parts = _ga_parts([r for r in rows if r not in done], group.frames)
            else:
                group, rows, parts = _exact_group(number, structure, bucket, members, sids, problems, spec.seeds,
                                                  chunk, done)
            groups.append(group)
            total += len(rows)
            n_done += len(rows) - sum(len(p) for p in parts)
            frictional = structure[0] == "friction"
            for part in parts:
                used = sorted({c for c, _, _ in part})
                tasks.append(ChunkTask(len(tasks), number, bucket, group.frames,
                                       {c: dataclasses.asdict(configs[c]) for c in used}, part, spec.seed,
                                       spec.slots, solver,
                                       {c: problems[c].fields() for c in used} if frictional else None))
    return Plan(configs, changes, groups, tasks, total, n_done, spec.seeds, solvers, problems)


def _ga_parts(todo: list, frames: int) -> list[tuple]:
    """A GA group's missing rows cut into chunks of ``frames`` rows."""
    return [tuple(todo[start: start + frames]) for start in range(0, len(todo), frames)]


def _exact_group(number, structure, bucket, members, sids, problems, seeds, chunk, done):
    """An exact group, its rows, and its missing rows as chunks: per feasibility, up to
    ``frames`` shapes a chunk, each with all its rows (every configuration of that
    feasibility x every seed), so that each shape is proved once a chunk."""
    # optimum imports table, which imports this module: imported on use
    from .optimum import feasibility_key

    by_key: dict = {}
    for c in members:
        by_key.setdefault(feasibility_key(problems[c]), []).append(c)
    per_shape = max(len(cs) for cs in by_key.values()) * len(seeds)
    frames = min(len(sids), max(1, chunk // per_shape))
    group = Group(number, structure, bucket, tuple(members), tuple(sids), frames, "exact")
    rows, parts = [], []
    for cs in by_key.values():
        todo = []
        for s in sids:
            mine = [row_key(c, s, seed) for c in cs for seed in seeds]
            rows.extend(mine)
            if any(r not in done for r in mine):
                todo.append(tuple(r for r in mine if r not in done))
        parts.extend(tuple(r for shape_rows in todo[start: start + frames] for r in shape_rows)
                     for start in range(0, len(todo), frames))
    return group, rows, parts
