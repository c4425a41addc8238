"""One exact chunk of a sweep: the proven optimum of each of its shapes
(``exact.exhaustive_batch``, one compiled program per bucket and feasibility), and a row
for every configuration and seed of each shape.

A proof's answer depends on the shape and the feasibility (the objective, the separation,
the robust tolerances) alone, not on the seed nor on the GA's parameters, so each shape
of the chunk is proved once and its rows are written from that proof: ``generations`` 0,
``stop_reason`` ``"proven"``, and the certificate (``n_feasible``: -1, the proof does not
count; ``closing_bound``: the largest bound of a box never opened, null when every box was
opened; ``boxes_opened``, on ``certified.exact_tile``'s tiles). A row's ``seconds`` is its shape's proof time: the call's time
split over its shapes by the boxes each opened (compile excluded), the same on every row
of the shape. The first call of a program in this process is preceded by one that
compiles it, timed apart (``compile_seconds``): every frame cut to its first four points,
a one-box proof.
"""
from __future__ import annotations

import time

import jax
import numpy as np

from ..certified import exact_tile
from ..exact import exhaustive_batch
from ..ga import GAConfig
from ..ga.config import STOP_PROVEN, STOP_REASONS
from .execute import ChunkResult, answer_row, json_number
from .optimum import feasibility_key
from .plan import ChunkTask, exact_structure
from .shapes import ShapeSet

__all__ = ["prove_chunk"]

# compiled proofs of this process: (objective, robust, bucket, frames, devices)
_COMPILED: set = set()
#: Points a frame keeps in the compiling call: the fewest a quadruple needs.
_COMPILE_POINTS = 4


def prove_chunk(task: ChunkTask, shapes: ShapeSet) -> ChunkResult:
    """Prove one exact chunk: its shapes as the frames of one ``exhaustive_batch`` call.

    Args:
      task: the chunk (``solver == "exact"``; every configuration of one feasibility).
      shapes: the sweep's shapes.

    Returns:
      A ``ChunkResult``: a row per task row, in its order (the table's columns
      without the optimum and the gap), and the chunk's stats (``proofs``: the shapes
      proved; ``generations`` and ``evaluations`` 0).

    Raises:
      ValueError: a chunk whose configurations differ in what is feasible.
    """
    configs = {c: GAConfig(**fields) for c, fields in task.configs.items()}
    keys = {(feasibility_key(cfg), exact_structure(cfg)) for cfg in configs.values()}
    if len(keys) != 1:
        raise ValueError(f"chunk {task.chunk} mixes {len(keys)} feasibility settings")
    problem = next(iter(configs.values())).problem
    sids = list(dict.fromkeys(s for _, s, _ in task.rows))  # each shape once, in row order
    n = len(sids)
    if n > task.frames:
        raise ValueError(f"chunk {task.chunk} has {n} shapes for {task.frames} proofs")
    boundaries = shapes.batch(sids + [sids[-1]] * (task.frames - n))  # filled up: one program a group
    tile = exact_tile(task.bucket, problem)

    compile_seconds = 0.0
    signature = (*exact_structure(problem), task.bucket, task.frames, jax.local_device_count())
    if signature not in _COMPILED:  # a one-box proof of every frame compiles the program; its time is not a proof's
        t0 = time.perf_counter()
        tiny = boundaries._replace(count=np.full_like(np.asarray(boundaries.count), _COMPILE_POINTS))
        exhaustive_batch(tiny, problem, count=False, tile=tile)
        compile_seconds = time.perf_counter() - t0
        _COMPILED.add(signature)
    t0 = time.perf_counter()
    r = exhaustive_batch(boundaries, problem, count=False, tile=tile)
    wall = time.perf_counter() - t0

    opened = np.asarray(r.boxes_opened[:n], np.float64)
    share = wall * opened / max(float(opened.sum()), 1.0)  # the call's time split by boxes opened
    at = {s: j for j, s in enumerate(sids)}
    rows = []
    for c, sid, seed in task.rows:
        j = at[sid]
        row = answer_row(c, sid, seed, configs[c], "exact", shapes, task.bucket, r, j)
        row.update(
            generations=0, stop_reason=STOP_REASONS[STOP_PROVEN], evaluations=0,
            indices=[int(i) for i in r.indices[j]], seconds=round(float(share[j]), 6),
            n_feasible=int(r.n_feasible[j]), closing_bound=json_number(r.closing_bound[j]),
            boxes_opened=int(r.boxes_opened[j]))
        rows.append(row)
    stats = {"chunk": task.chunk, "group": task.group, "bucket": task.bucket, "frames": task.frames,
             "rows": len(task.rows), "compile_seconds": round(compile_seconds, 4), "solve_seconds": round(wall, 4),
             "generations": 0, "evaluations": 0, "solver": "exact", "proofs": n}
    return ChunkResult(rows, stats)

