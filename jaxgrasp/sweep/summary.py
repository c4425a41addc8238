"""The sweep's summary: every configuration's means, the best by quality and by time, the
Pareto front of quality against time, and the throughput (``summary.json``).

Quality is the mean gap to the exhaustive optimum when every row of the configuration has
one (lower is better), else the mean score (higher is better); time is the mean seconds
per row (a GA run, or a proof for ``solver = "exact"``: such configurations are points
like any other). A configuration is on the Pareto front when no other is at least as good in both
and better in one.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

__all__ = ["config_table", "pareto_front", "summarize"]

#: How many configurations the best-by lists keep.
TOP = 5


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def config_table(rows: Iterable[Mapping], changes: list[dict]) -> list[dict]:
    """One entry per configuration that has rows: its varied fields and its means.

    Args:
      rows: the table's rows.
      changes: each configuration's varied fields (``Plan.changes``).

    Returns:
      Dicts with ``config``, ``changes``, ``solvers`` (the solvers its rows ran: ``ga``,
      ``exact``, both for ``auto`` over buckets), ``rows``, ``feasible_rate``, ``mean_score``,
      ``mean_gap`` (None unless every row has a gap), ``within_0.1pct`` and ``within_1pct``
      (shares of rows with a gap at most 0.001 and 0.01), ``mean_generations``,
      ``mean_seconds`` and ``seconds``.
    """
    by: dict[int, list] = {}
    for r in rows:
        by.setdefault(int(r["config"]), []).append(r)
    out = []
    for c in sorted(by):
        rs = by[c]
        gaps = [r.get("gap") for r in rs]
        known = all(g is not None for g in gaps)
        secs = [r["seconds"] for r in rs]
        out.append({
            "config": c, "changes": changes[c] if c < len(changes) else {},
            "solvers": sorted({r.get("solver") or "ga" for r in rs}), "rows": len(rs),
            "feasible_rate": sum(bool(r["feasible"]) for r in rs) / len(rs),
            "mean_score": _mean([r["score"] if r["feasible"] else None for r in rs]),
            "mean_gap": _mean(gaps) if known else None,
            "within_0.1pct": sum(g <= 1e-3 for g in gaps) / len(rs) if known else None,
            "within_1pct": sum(g <= 1e-2 for g in gaps) / len(rs) if known else None,
            "mean_generations": _mean([r["generations"] for r in rs]),
            "mean_seconds": _mean(secs), "seconds": sum(secs),
        })
    return out


def _quality(entry: dict, by_gap: bool) -> float:
    """Lower is better."""
    if by_gap:
        return entry["mean_gap"]
    s = entry["mean_score"]
    return -s if s is not None else math.inf


def pareto_front(entries: list[dict], by_gap: bool) -> list[dict]:
    """The entries no other beats in quality and mean seconds at once, fastest first."""
    pts = [(_quality(e, by_gap), e["mean_seconds"], e) for e in entries]
    front = [e for q, t, e in pts
             if not any(q2 <= q and t2 <= t and (q2 < q or t2 < t) for q2, t2, _ in pts)]
    return sorted(front, key=lambda e: e["mean_seconds"])


def summarize(rows: list[Mapping], changes: list[dict], chunks: list[Mapping], **meta) -> dict:
    """The summary of a sweep's rows.

    Args:
      rows: every row of the table.
      changes: each configuration's varied fields.
      chunks: every chunk line (``chunks.jsonl``: of this run and the runs it resumed).
      **meta: further fields (sweep, counts, wall times, complete).

    Returns:
      A dict: ``meta``, ``rows``, ``quality`` ("gap" or "score"), ``compile_seconds``,
      ``solve_seconds`` (the GA's chunks), ``proof_seconds`` (the exact chunks'),
      ``evaluations``, ``evaluations_per_second`` (of GA solve time), ``configs`` (the
      table of :func:`config_table`), ``best_by_quality``, ``best_by_time`` and ``pareto``.
    """
    table = config_table(rows, changes)
    by_gap = bool(table) and all(e["mean_gap"] is not None for e in table)
    exact = [c.get("solver") == "exact" for c in chunks]  # a chunk line without a solver: the GA's
    solve = sum(float(c["solve_seconds"]) for c, e in zip(chunks, exact) if not e)
    proofs = sum(float(c["solve_seconds"]) for c, e in zip(chunks, exact) if e)
    evaluations = sum(int(c["evaluations"]) for c in chunks)
    best_q = sorted(table, key=lambda e: (_quality(e, by_gap), e["mean_seconds"]))[:TOP]
    # a configuration that found no feasible grasp is not fast at anything
    found = [e for e in table if math.isfinite(_quality(e, by_gap))]
    best_t = sorted(found, key=lambda e: (e["mean_seconds"], _quality(e, by_gap)))[:TOP]
    return {
        **meta,
        "rows": len(rows),
        "quality": "gap" if by_gap else "score",
        "feasible_rate": sum(bool(r["feasible"]) for r in rows) / len(rows) if rows else None,
        "chunks": len(chunks),
        "compile_seconds": round(sum(float(c["compile_seconds"]) for c in chunks), 3),
        "solve_seconds": round(solve, 3),
        "proof_seconds": round(proofs, 3),
        "evaluations": evaluations,
        "evaluations_per_second": evaluations / solve if solve > 0 else None,
        "best_by_quality": [e["config"] for e in best_q],
        "best_by_time": [e["config"] for e in best_t],
        "pareto": [e["config"] for e in pareto_front(found, by_gap)],
        "configs": table,
    }
