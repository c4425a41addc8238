"""Parameter sweeps of the GA (and of the solver: GA or proof) over shapes and seeds
(``jaxgrasp sweep``; docs/sweeps.md).

    spec      the sweep file: read, checked key by key (SweepSpecError), expanded
    shapes    the shape sources (synthetic suite, datasets, recordings) as a ShapeSet
    plan      configurations grouped by compiled program and bucket; ChunkTasks
    execute   one chunk: one solve_batch call with per-frame parameters -> rows
    prove     one exact chunk (solver "exact"/"auto"): exhaustive_batch over its shapes -> rows
    backend   where chunks run (LocalBackend; the seam for a distributed one)
    optimum   the exhaustive optimum per shape and feasibility setting, cached; the gap
    table     the output folder: rows.jsonl / rows.csv, chunks.jsonl, sweep.json, resume
    summary   best configurations by quality, by time, the Pareto front, throughput
    run       run_sweep and the final report

Names are imported on first use: ``jaxgrasp.sweep.spec`` needs no JAX.
"""
from __future__ import annotations

from ..lazy import lazy_attributes

_EXPORTS = {
    **dict.fromkeys(["SweepSpec", "SweepSpecError", "ShapeSpec", "load_spec", "parse_spec"], "spec"),
    **dict.fromkeys(["ShapeSet", "SweepWarning", "load_shapes"], "shapes"),
    **dict.fromkeys(["ChunkTask", "Plan", "make_plan", "row_key"], "plan"),
    **dict.fromkeys(["ChunkResult", "execute_chunk", "row_keys"], "execute"),
    **dict.fromkeys(["prove_chunk"], "prove"),
    **dict.fromkeys(["Backend", "LocalBackend"], "backend"),
    **dict.fromkeys(["OptimumCache", "gap_of"], "optimum"),
    **dict.fromkeys(["ROW_COLUMNS", "SweepFolder"], "table"),
    **dict.fromkeys(["summarize", "pareto_front"], "summary"),
    **dict.fromkeys(["run_sweep", "print_report"], "run"),
}

__all__ = [
    "ROW_COLUMNS",
    "Backend",
    "ChunkResult",
    "ChunkTask",
    "LocalBackend",
    "OptimumCache",
    "Plan",
    "ShapeSet",
    "ShapeSpec",
    "SweepFolder",
    "SweepSpec",
    "SweepSpecError",
    "SweepWarning",
    "execute_chunk",
    "gap_of",
    "load_shapes",
    "load_spec",
    "make_plan",
    "pareto_front",
    "parse_spec",
    "print_report",
    "prove_chunk",
    "row_key",
    "row_keys",
    "run_sweep",
    "summarize",
]

__getattr__, __dir__ = lazy_attributes(__name__, globals(), _EXPORTS)
