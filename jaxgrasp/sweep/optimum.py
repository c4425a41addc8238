"""The exhaustive optimum of each shape, once per feasibility setting, cached in the sweep's
folder (``optima.jsonl``), and every row's gap to it.

What is optimal depends on the objective and on what is feasible: the separation and the
robust tolerances. The rates and limits do not change it, so a sweep over them needs one
``exact.exhaustive`` per shape (about 30 ms for the synthetic shapes on a 2-core CPU, after
one compile per bucket). A shape with more than ``gap_max_points`` points gets none.
The missing optima go through the sweep's backend (``backend.Backend.map_optima``): one
after another in this process (:func:`optima_one_by_one`), or as Ray tasks; each is
appended to the file as it arrives, so a stopped sweep keeps the optima that finished.
"""
from __future__ import annotations

import sys
import time
import warnings
from collections.abc import Callable, Iterable, Iterator

from ..problem import GraspProblem, problem_of
from ..results import JsonlWriter
from .shapes import ShapeSet, SweepWarning
from .spec import FEASIBILITY_FIELDS
from .table import iter_lines

__all__ = ["OptimumCache", "feasibility_key", "friction_score", "gap_of", "optima_one_by_one", "optimum_records"]



def feasibility_key(config) -> tuple:
    """The part of a configuration the optimum depends on (``GraspProblem.feasibility_key``):
    of a ``GraspProblem``, a ``GAConfig``'s problem, or a dict of :data:`FEASIBILITY_FIELDS`
    (a row: its other fields ignored, but ``fingers`` and ``friction`` where it has them)."""
    if isinstance(config, dict):
        fields = {k: config[k] for k in FEASIBILITY_FIELDS} | {k: config[k] for k in ("fingers", "friction")
                                                                if k in config}
        return GraspProblem.from_dict(fields, "row").feasibility_key()
    return problem_of("feasibility_key", config).feasibility_key()


def problem_of_key(key) -> GraspProblem:
    """The ``GraspProblem`` a :func:`feasibility_key` (a tuple, or its list in ``optima.jsonl``) was made of.

    >>> problem_of_key(feasibility_key(GraspProblem())) == GraspProblem()
    True
    """
    objective, sep, normal, slide, *rest = key
    return GraspProblem(*rest, objective=objective, normal_tolerance_deg=normal, slide_tolerance_mm=slide,
                        min_separation_mm=sep)


def gap_of(score, feasible: bool, optimum) -> float | None:
    """The relative gap ``(optimum - score) / |optimum|`` of a row: 0 at the optimum, 1
    when the GA's grasp is infeasible; None when the optimum is unknown, infeasible or 0.

    >>> gap_of(99.0, True, 100.0), gap_of(5.0, False, 100.0), gap_of(5.0, True, None)
    (0.01, 1.0, None)
    """
    if optimum is None or optimum == 0:
        return None
    if not feasible or score is None:
        return 1.0
    return round((optimum - score) / abs(optimum), 9)


class OptimumCache:
    """Optima by (shape id, :func:`feasibility_key`), read from and appended to a file.

    Args:
      path: the ``optima.jsonl`` file.
    """

    def __init__(self, path):
        self.path = path
        self.values: dict[tuple, dict] = {}
        for rec in iter_lines(path):
            if "shape" in rec and "key" in rec:
                self.values[(rec["shape"], tuple(rec["key"]))] = rec
        self.seconds = 0.0

    def optimum(self, shape: str, key: tuple) -> float | None:
        """The optimal score of a shape (None: not computed, too large, or nothing feasible)."""
        rec = self.values.get((shape, tuple(key)))
        return None if rec is None else rec["optimum"]

    def compute(self, shapes: ShapeSet, needs: Iterable[tuple[str, tuple]], max_points: int, *,
                check: Callable[[], None] = lambda: None, quiet: bool = False,
                map_optima: Callable[[list, ShapeSet], Iterator[list[dict]]] | None = None) -> int:
        """Compute the missing optima, appending each to the file as it arrives.

        Args:
          shapes: the sweep's shapes.
          needs: (shape id, feasibility key) pairs the rows need.
          max_points: shapes with more points are skipped (a warning counts them).
          check: called before each result is waited for (the stop request: an interrupt
            stops here).
          quiet: print nothing.
          map_optima: ``(todo, shapes)`` to an iterator of lists of records, each as
            :func:`optimum_records` makes them, in any order (a backend's ``map_optima``;
            default :func:`optima_one_by_one`).

        Returns:
          The number computed.
        """
        todo = sorted({(s, tuple(k)) for s, k in needs if (s, tuple(k)) not in self.values})
        large = sorted({s for s, _ in todo if shapes.points(s) > max_points})
        todo = [(s, k) for s, k in todo if shapes.points(s) <= max_points]
        if large:
            warnings.warn(f"{len(large)} shapes have more than {max_points} points: no exhaustive optimum, gap null "
                          f"(raise [sweep] gap_max_points to compute them)", SweepWarning, stacklevel=2)
        if not todo:
            return 0
        if not quiet:
            print(f"exhaustive optima of {len(todo)} shape settings (cached in {self.path.name})",
                  file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        results = iter((map_optima or optima_one_by_one)(todo, shapes))
        try:
            with JsonlWriter(self.path, append=True) as out:
                while True:
                    check()
                    recs = next(results, None)
                    if recs is None:
                        break
                    for rec in recs:
                        out.write(rec)
                        self.values[(rec["shape"], tuple(rec["key"]))] = rec
        finally:
            close = getattr(results, "close", None)
            if close is not None:  # stopped early: the backend cancels what is unfinished
                close()
        self.seconds = time.perf_counter() - t0
        return len(todo)


def optimum_records(items: Iterable[tuple[str, tuple]], shapes: ShapeSet) -> list[dict]:
    """The exhaustive optimum of each (shape id, :func:`feasibility_key`), as the lines of
    ``optima.jsonl``: ``shape``, ``key``, ``optimum`` (the configured objective's score, as
    a row's; None when nothing is feasible), ``feasible``, ``indices``, ``n_within_1pct``,
    ``seconds``. Runs wherever it is called (the driver, or a Ray worker). A frictional key's
    optimum is ``friction.friction_optimum``'s (its epsilon, a frictional row's score;
    ``n_within_1pct`` null: that proof does not count)."""
    from ..exact import exhaustive

    out = []
    for sid, key in items:
        problem = problem_of_key(key)
        if not problem.frictionless:  # (a problem without friction has four fingers)
            out.append(_friction_record(sid, key, shapes, problem))
            continue
        r = exhaustive(shapes.boundary(sid), problem)
        score = r.value  # the configured objective's, as a row's score (execute.answer_row)
        out.append({"shape": sid, "key": list(key), "optimum": float(score) if r.feasible else None,
                    "feasible": bool(r.feasible), "indices": [int(i) for i in r.indices],
                    "n_within_1pct": int(r.n_within_1pct), "seconds": round(r.seconds, 4)})
    return out


def _friction_record(sid: str, key, shapes: ShapeSet, problem: GraspProblem) -> dict:
    import jax

    from ..friction import friction_optimum

    t0 = time.perf_counter()
    boundary = shapes.boundary(sid)
    r = jax.block_until_ready(friction_optimum(boundary, problem))
    feasible = bool(r.feasible)
    optimum = friction_score(boundary, r.indices, problem.friction) if feasible else None
    return {"shape": sid, "key": list(key), "optimum": optimum, "feasible": feasible,
            "indices": [int(i) for i in r.indices], "n_within_1pct": None,
            "seconds": round(time.perf_counter() - t0, 4)}


def friction_score(boundary, indices, mu: float) -> float:
    """A frictional grasp's score: its eps_1 by one kernel call (``friction.ferrari_canny_l1``)
    for every row and optimum, so that the GA's grasp and the proof's, when the same, score
    the same (their own programs round eps_1 apart by up to ~1e-7)."""
    import numpy as np

    from ..friction import ferrari_canny_l1

    return float(ferrari_canny_l1(boundary, np.asarray(indices, np.int32), np.float32(mu)))


def optima_one_by_one(todo: Iterable[tuple[str, tuple]], shapes: ShapeSet) -> Iterator[list[dict]]:
    """The optima in this process, in order, one a step: each is computed when the next
    item is asked for (so a stop request acts between shapes)."""
    for item in todo:
        yield optimum_records([item], shapes)
