"""Summaries of records: counts by status (``ok + infeasible + failed == frames``), the kinds
of the failed and the infeasible frames' reasons, and statistics of the grasps, in bounded
memory. Pure counting, no I/O: ``results.write_summary`` writes a summary; ``results``
re-exports these names.
"""
from __future__ import annotations

from array import array
from typing import Any, Iterable, Mapping

import numpy as np

__all__ = ["failure_kind", "SummaryAccumulator", "summarize"]


def _stats(values: array) -> dict | None:
    if not len(values):
        return None
    v = np.frombuffer(values, dtype=np.float64)
    return {"count": len(v), "mean": float(v.mean()), "median": float(np.median(v)), "min": float(v.min()),
            "max": float(v.max()), "p90": float(np.percentile(v, 90))}


def failure_kind(reason: str) -> str:
    """The kind of a failure: the text before the first colon.

    >>> failure_kind("no object: contrast 3.1 grey levels < min_contrast 20")
    'no object'
    """
    return reason.split(":", 1)[0].strip() or reason


class SummaryAccumulator:
    """Running totals over records, in bounded memory (a few floats per frame).

    Every record counts once, by its status: ``ok + infeasible + failed == frames`` (a
    record of an unknown status counts as failed). The grasp statistics (``form_closure``,
    ``objective``, ``epsilon``, ``generations``, ``stop_reasons``, ...) are over the
    frames with a grasp: ok and infeasible.

    >>> from jaxgrasp.results import failed_record
    >>> acc = SummaryAccumulator()
    >>> acc.add(failed_record(0, "no object: empty"))
    >>> s = acc.summary(); s["frames"], s["failed"], s["failure_kinds"]
    (1, 1, {'no object': 1})
    """

    MAX_LISTED_FAILURES = 50

    def __init__(self):
        self.frames = self.ok = self.failed = self.infeasible = 0
        self.touches_border = self.form_closure = self.accessibility = self.disagree = 0
        self.accessibility_tested = 0  # grasp records with the paper's second test (frictional ones have none)
        self.held = 0  # frictional frames that kept the previous grasp (--hold)
        self.warm = 0
        self.stop = {}
        self.kinds = {}
        self.failures = []
        self.infeasible_kinds = {}
        self.infeasible_frames = []
        self.border_frames = []
        self._obj, self._eps, self._gen, self._sec = array("d"), array("d"), array("d"), array("d")
        self._margin = array("d")
        self.refined = self.retried = 0
        self._travel = array("d")

    def _tally(self, rec: dict, default: str, kinds: dict, listed: list) -> None:
        """Count a frame's reason by kind and list the first MAX_LISTED_FAILURES frames."""
        reason = str(rec.get("reason") or default)
        kind = failure_kind(reason)
        kinds[kind] = kinds.get(kind, 0) + 1
        if len(listed) < self.MAX_LISTED_FAILURES:
            listed.append({"frame": int(rec["frame"]), "reason": reason})

    def add(self, rec: Mapping[str, Any]) -> None:
        """Count one record."""
        self.frames += 1
        self._sec.append(float(rec.get("seconds") or 0.0))
        if rec.get("touches_border"):
            self.touches_border += 1
            if len(self.border_frames) < self.MAX_LISTED_FAILURES:
                self.border_frames.append(int(rec["frame"]))
        status = rec.get("status")
        if status not in ("ok", "infeasible"):
            self.failed += 1
            self._tally(rec, "failed", self.kinds, self.failures)
            return
        if status == "ok":
            self.ok += 1
        else:
            self.infeasible += 1
            self._tally(rec, "infeasible", self.infeasible_kinds, self.infeasible_frames)
        fc, ac = bool(rec.get("form_closure")), rec.get("accessibility_closure")
        self.form_closure += fc
        if ac is not None:  # null: a frictional grasp, where the paper's second test does not apply
            self.accessibility_tested += 1
            self.accessibility += bool(ac)
            self.disagree += fc != bool(ac)
        self.warm += bool(rec.get("warm"))
        self.held += bool(rec.get("held"))
        sr = rec.get("stop_reason") or "unknown"
        self.stop[sr] = self.stop.get(sr, 0) + 1
        if rec.get("objective") is not None:
            self._obj.append(float(rec["objective"]))
        if rec.get("epsilon") is not None:
            self._eps.append(float(rec["epsilon"]))
        if rec.get("robust_margin") is not None:
            self._margin.append(float(rec["robust_margin"]))
        self.refined += bool(rec.get("refined"))
        self.retried += bool(rec.get("retried"))
        self._gen.append(float(rec.get("generations") or 0))
        # (four fingers: the warm frames' travel; frictional frames travel whatever planned them)
        if rec.get("travel_mm") is not None and (rec.get("warm") or rec.get("friction")):
            self._travel.append(float(rec["travel_mm"]))

    def _untested(self) -> bool:
        return self.ok + self.infeasible > 0 and self.accessibility_tested == 0

    def summary(self, **meta) -> dict:
        """The summary dict (``meta`` entries first)."""
        feasible = array("d", (v for v in self._obj if v > -1e19))
        return {
            **meta,
            "frames": self.frames,
            "ok": self.ok,
            "infeasible": self.infeasible,
            "failed": self.failed,
            "touches_border": self.touches_border,
            "form_closure": self.form_closure,
            # null where grasps were planned and none had the test (a frictional run)
            "accessibility_closure": None if self._untested() else self.accessibility,
            "accessibility_disagrees": None if self._untested() else self.disagree,
            "warm_started": self.warm,
            "held": self.held,
            "objective": _stats(self._obj),
            "objective_feasible": _stats(feasible),
            "epsilon": _stats(self._eps),
            "robust_margin": _stats(self._margin),
            "refined": self.refined,
            "retried": self.retried,
            "generations": _stats(self._gen),
            "seconds": _stats(self._sec),
            "travel_mm": _stats(self._travel),
            "stop_reasons": dict(sorted(self.stop.items())),
            "failure_kinds": dict(sorted(self.kinds.items())),
            "failures": list(self.failures),
            "failures_listed": "all" if len(self.failures) == self.failed else f"first {len(self.failures)}",
            "infeasible_kinds": dict(sorted(self.infeasible_kinds.items())),
            "infeasible_frames": list(self.infeasible_frames),
            "infeasible_listed": ("all" if len(self.infeasible_frames) == self.infeasible
                                  else f"first {len(self.infeasible_frames)}"),
            "border_frames": list(self.border_frames),
        }


def summarize(records: Iterable[Mapping[str, Any]], **meta) -> dict:
    """The summary of records (counts: ok, infeasible, failed; objective, epsilon,
    generations and seconds statistics; the kinds of failed and of infeasible frames):
    :class:`SummaryAccumulator` over an iterable.

    Args:
      records: an iterable of records.
      **meta: entries to put first (input, config, timings...).

    Returns:
      A JSON-ready dict.
    """
    acc = SummaryAccumulator()
    for r in records:
        acc.add(r)
    return acc.summary(**meta)
