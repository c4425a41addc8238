"""One frictional chunk of a sweep: its rows planned frame by frame by the frictional GA, or
each shape proved once (``friction.track.plan_frame``, what ``jaxgrasp track --friction``
runs for a frame).

A row of a configuration with friction (``SweepSpec.problems``) is one ``plan_frame`` of its
shape's boundary with its problem: the GA (``FrictionGAConfig``'s defaults, keyed as a GA
row is: ``execute.row_keys``; the row's GA columns are its parameters, null where it has no
such field) or the proof, whose answer depends on the shape and the
feasibility alone (``optimum.feasibility_key``: each shape of an exact chunk is proved once
and its rows written from that proof, as ``prove`` does). A row's ``seconds`` is its frame's
wall time, its ``score`` the grasp's eps_1 (``optimum.friction_score``); the first frame of
each compiled program in this process (fingers, bucket, robust or not, solver) is run once
before it, timed apart (``compile_seconds``: the compile and that frame's solve).
"""
from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from ..friction.ga import FrictionGAConfig
from ..friction.track import plan_frame
from ..ga import GAConfig
from ..ga.config import STOP_REASONS
from ..problem import GraspProblem
from .execute import ChunkResult, answer_row, row_keys
from .optimum import feasibility_key, friction_score
from .plan import ChunkTask
from .shapes import ShapeSet
from .spec import FEASIBILITY_FIELDS, GA_FIELDS

__all__ = ["friction_chunk"]

# compiled programs of this process: (solver, fingers, robust, bucket)
_COMPILED: set = set()
#: The frictional GA every frictional row runs (its measured defaults).
GA_CONFIG = FrictionGAConfig()
#: A frictional row's GA columns: the frictional GA's parameters where it has the field, else
#: null (the problem's columns, objective, separation and tolerances, are its problem's).
_GA_COLUMNS = {name: getattr(GA_CONFIG, name, None) for name in GA_FIELDS if name not in FEASIBILITY_FIELDS}


def friction_chunk(task: ChunkTask, shapes: ShapeSet) -> ChunkResult:
    """Run one frictional chunk (``task.problems`` set): a ``plan_frame`` per GA row, one
    per shape and feasibility for an exact chunk.

    Args:
      task: the chunk.
      shapes: the sweep's shapes.

    Returns:
      A ``ChunkResult``: a row per task row, in its order (the table's columns without the
      optimum and the gap), and the chunk's stats (``proofs`` for an exact chunk).
    """
    configs = {c: GAConfig(**fields) for c, fields in task.configs.items()}
    problems = {c: GraspProblem(**fields) for c, fields in task.problems.items()}
    rows = list(task.rows)
    keys = row_keys(task.sweep_seed, [seed for _, _, seed in rows], [s for _, s, _ in rows])
    compile_seconds = solve_seconds = 0.0
    proofs: dict = {}  # (shape, feasibility key) -> (grasp, seconds): an exact chunk proves each once
    out = []
    for j, (c, sid, seed) in enumerate(rows):
        problem, boundary = problems[c], shapes.boundary(sid)
        signature = (task.solver, problem.fingers, problem.robust, task.bucket)
        if signature not in _COMPILED:  # the program's first call compiles it: its time is not a frame's
            t0 = time.perf_counter()
            plan_frame(boundary, problem, keys[j], solver=task.solver, config=GA_CONFIG)
            compile_seconds += time.perf_counter() - t0
            _COMPILED.add(signature)
        at = (sid, feasibility_key(problem))
        if task.solver == "ga" or at not in proofs:
            grasp, seconds = plan_frame(boundary, problem, keys[j], solver=task.solver, config=GA_CONFIG)
            solve_seconds += seconds
            if task.solver == "exact":
                proofs[at] = grasp, seconds
        else:
            grasp, seconds = proofs[at]
        # the frame's fields as answer_row reads a batch's (out.value[j])
        frame = SimpleNamespace(**{f: np.asarray([getattr(grasp, f)]) for f in
                                   ("value", "objective", "feasible", "violations", "epsilon", "robust_margin",
                                    "form_closure")})
        row = answer_row(c, sid, seed, configs[c], task.solver, shapes, task.bucket, frame, 0, problem)
        if grasp.feasible:  # the score every frictional row and optimum gets (optimum.friction_score)
            row.update(score=friction_score(boundary, grasp.indices, problem.friction))
        row.update(_GA_COLUMNS)  # the frictional GA's parameters, not the config's four-finger GA's
        gens = int(grasp.generations)
        row.update(
            generations=gens, stop_reason=STOP_REASONS.get(int(grasp.stop_reason), str(int(grasp.stop_reason))),
            evaluations=gens * GA_CONFIG.generation_size * GA_CONFIG.for_fingers(problem.fingers).islands,
            indices=[int(i) for i in grasp.indices], seconds=round(float(seconds), 6), n_feasible=None,
            closing_bound=None, boxes_opened=int(grasp.boxes_evaluated) if task.solver == "exact" else None)
        out.append(row)
    stats = {"chunk": task.chunk, "group": task.group, "bucket": task.bucket, "frames": len(rows),
             "rows": len(rows), "compile_seconds": round(compile_seconds, 4), "solve_seconds": round(solve_seconds, 4),
             "generations": sum(r["generations"] for r in out), "evaluations": sum(r["evaluations"] for r in out),
             "solver": task.solver}
    if task.solver == "exact":
        stats["proofs"] = len(proofs)
    return ChunkResult(out, stats)
