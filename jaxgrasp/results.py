"""Grasp records and their writers: JSONL, CSV and ``summary.json`` (the counting of a
summary: :mod:`jaxgrasp.summary`, its names re-exported here).

One record (a ``dict``, one line of ``grasps.jsonl``) per frame, with the keys of
docs/design.md (:data:`RECORD_KEYS`)::

    frame                  int, the frame's number in its recording (0-based)
    status                 one of :data:`STATUSES`: "ok" (a feasible grasp), "infeasible"
                           (a grasp was searched for, but the one returned does not meet
                           every constraint of the config: ``feasible`` false; its contacts
                           and terms stay in the record) or "failed" (no grasp searched
                           for: no object, a boundary too small, an unreadable frame ...)
    reason                 "" when ok, else why (``kind: detail``): for "infeasible"
                           :func:`infeasible_reason`, for "failed" the vision's reason
    contacts_px            [[x, y] x k] pixel (column, row) of the k contacts (four, or
                           the problem's ``fingers``), or null
    contacts_mm            [[x, y] x k] mm, x right, y up (vision.pixels_to_mm), or null
    normals                [[ax, ay] x k] inward unit normals (mm frame), or null
    objective              the configured objective (eq. 2's f in mm, or epsilon with
                           ``--objective epsilon``): the value when feasible, else
                           value + violations * -1e20; null when failed
    feasible               bool, the grasp meets every constraint of the config (form
                           closure, the robust margin, the separation): violations == 0
    epsilon                Ferrari-Canny quality (0 when not in form closure)
    form_closure           bool, the exact test (force closure under the friction with
                           ``--friction``)
    accessibility_closure  bool, the paper's translational test; null for frictional
                           grasps (the test is for frictionless contacts)
    generations            GA iterations run for this frame
    seconds                the frame's time: segmentation + its share of the GA (see pipeline)

and extras (:data:`EXTRA_KEYS`): ``indices`` (boundary point indices), ``points`` (the
boundary's point count), ``value``, ``violations``, ``robust_margin`` (epsilon minus the
largest wrench perturbation of the config's tolerance: > 0 means the grasp stays in form
closure under that perception error; epsilon itself without a tolerance), ``refined``
(the contacts were moved by ``refine``), ``stop_reason`` (a name of
``ga.STOP_REASONS``), ``warm`` (started from the previous grasp), ``retried`` (a warm
frame left without a feasible grasp and solved again cold: ``TrackConfig.cold_retry``),
``travel_mm`` (the fingers' total travel from the previous grasp, matched),
``touches_border``,
``image_shape`` ([H, W]), ``seconds_vision``, ``seconds_ga``, ``source`` (the file of
the frame, for image folders), ``notes``, the problem's ``fingers`` (k) and
``friction`` (mu; 0 for the paper's contacts), and ``held`` (a frictional frame kept the
previous grasp: ``--hold``; null for four fingers).

Counts: ``ok + infeasible + failed == frames`` in every summary
(:class:`SummaryAccumulator`); the grasp statistics (objective, epsilon, form closure,
generations, ...) are over the frames with a grasp, ok and infeasible.

Writers stream: :class:`JsonlWriter` appends and flushes every record as its frame
finishes (an interrupted run keeps what it did; :func:`finished_frames` lists it for
``--resume``), and :func:`write_csv` and :class:`SummaryAccumulator` read records one at
a time. Nothing here holds a whole run in memory. Annotated frames and videos are in
``jaxgrasp.annotate``.

This module imports neither JAX nor OpenCV: records can be read and summarised where
neither is installed or wanted.
"""
from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import warnings
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from .atomic import atomic_open
from .ga.config import STOP_REASONS
from .summary import SummaryAccumulator, failure_kind, summarize  # noqa: F401 (re-exported)
from .vision.units import mm_to_pixels

__all__ = [
    "STATUSES",
    "RECORD_KEYS",
    "EXTRA_KEYS",
    "CSV_COLUMNS",
    "ResultsWarning",
    "OutputError",
    "writing",
    "grasp_record",
    "failed_record",
    "JsonlWriter",
    "iter_jsonl",
    "read_jsonl",
    "records_by_frame",
    "finished_frames",
    "write_csv",
    "read_csv",
    "SummaryAccumulator",
    "summarize",
    "write_summary",
    "failure_kind",
    "infeasible_reason",
]

#: The statuses of a record: a feasible grasp, a grasp that is not feasible under the
#: config (kept for inspection), no grasp at all.
STATUSES = ("ok", "infeasible", "failed")

#: The keys every record has (docs/design.md), in file order.
RECORD_KEYS = (
    "frame", "status", "reason", "contacts_px", "contacts_mm", "normals", "objective", "feasible",
    "epsilon", "form_closure", "accessibility_closure", "generations", "seconds",
)
#: Further keys of a record (present, possibly null).
EXTRA_KEYS = (
    "indices", "points", "value", "violations", "robust_margin", "refined", "stop_reason", "warm", "retried",
    "travel_mm", "touches_border", "image_shape", "seconds_vision", "seconds_ga", "source", "notes",
    "solver", "n_feasible", "n_quadruples", "incumbent", "fingers", "friction", "held",
)
#: The columns of ``grasps.csv``: contacts flattened (x1, y1 .. x4, y4 in pixels,
#: x1_mm .. y4_mm, nx1 .. ny4; a grasp of k < 4 fingers leaves the columns past k empty),
#: the rest as in the record.
CSV_COLUMNS = (
    ("frame", "status", "reason")
    + tuple(f"{a}{i}" for i in range(1, 5) for a in ("x", "y"))
    + tuple(f"{a}{i}_mm" for i in range(1, 5) for a in ("x", "y"))
    + tuple(f"{a}{i}" for i in range(1, 5) for a in ("nx", "ny"))
    + ("objective", "feasible", "epsilon", "form_closure", "accessibility_closure", "generations",
       "seconds", "points", "value", "violations", "robust_margin", "refined", "stop_reason", "warm", "retried", "travel_mm",
       "touches_border", "seconds_vision", "seconds_ga", "source", "solver", "n_feasible", "n_quadruples", "incumbent",
       "fingers", "friction", "held")
)


class ResultsWarning(UserWarning):
    """Something in an output file was skipped or repaired (a truncated last line, a
    video codec that is not available)."""


class OutputError(OSError):
    """An output file could not be written (a full disk, no permission): the message
    names the file. ``jaxgrasp`` exits with its own status for it (``cli.EXIT_OUTPUT``).

    Args:
      message: what could not be written, and why.
      errno: the operating system's error number, when there is one.
    """

    def __init__(self, message: str, errno: int | None = None):
        super().__init__(message)
        self.errno = errno


@contextlib.contextmanager
def writing(path) -> Iterator[None]:
    """Turn an ``OSError`` raised while writing ``path`` into an :class:`OutputError`
    that names it.

    >>> try:
    ...     with writing("out/grasps.csv"):
    ...         raise OSError(28, "No space left on device")
    ... except OutputError as err:
    ...     print(err)
    cannot write out/grasps.csv: No space left on device
    """
    try:
        yield
    except OutputError:
        raise
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err.strerror or err}", err.errno) from err


# ========================================================================== records
#: The decimals a record keeps of epsilon (and of the objective and value when they are epsilon).
EPSILON_DECIMALS = 7


def _f(x, nd: int | None = None):
    """A JSON-safe float (None for NaN/inf), optionally rounded."""
    v = float(x)
    if not math.isfinite(v):
        return None
    return round(v, nd) if nd is not None else v


def _pairs(a, nd: int) -> list:
    return [[round(float(p[0]), nd), round(float(p[1]), nd)] for p in np.asarray(a, np.float64)]


def _stop_name(code) -> str:
    return STOP_REASONS.get(int(code), str(int(code)))


def grasp_record(frame: int, grasp, *, image_shape, mm_per_px=1.0, seconds: float = 0.0,
                 seconds_vision: float | None = None, seconds_ga: float | None = None,
                 points: int | None = None, touches_border: bool = False,
                 travel_mm: float | None = None, warm: bool | None = None, retried: bool = False,
                 source: str | None = None, notes: Iterable[str] = (), solver: str = "ga",
                 certificate=None, graspable: int | None = None, closure: str = "robust form closure",
                 objective: str = "paper", friction: float = 0.0) -> dict:
    """The record of a frame whose grasp was searched for: ``status`` "ok" when the grasp
    is feasible (no violated constraint), else "infeasible" with the reason
    (:func:`infeasible_reason`); an infeasible grasp's contacts and terms are kept.

    Args:
      frame: the frame number in its recording.
      grasp: one frame's solve result (``ga.SolveResult`` with unbatched numpy or jax
        fields, or a frictional ``friction.track.FrictionGrasp``: ``indices`` (k,),
        ``points`` (k, 2) mm, ``normals`` (k, 2), ``objective``, ``value``,
        ``violations``, ``epsilon``, ``form_closure``, ``accessibility_closure`` (None:
        not tested), ``generations``, ``stop_reason``, and optionally ``robust_margin``
        (default epsilon) and ``refined`` (default False)). Indices below 0 (a proof
        that found nothing feasible) leave the contacts null.
      image_shape: (H, W) of the frame (H maps mm back to pixel rows).
      mm_per_px: the scale s used for the boundary (scalar or (sx, sy)).
      seconds: the frame's total time.
      seconds_vision, seconds_ga: its parts, when known.
      points: the boundary's point count.
      touches_border: the object reaches the frame's edge.
      travel_mm: the fingers' total travel from the previous frame's grasp.
      warm: whether the GA was seeded with the previous grasp.
      retried: whether the warm frame was solved again cold (``TrackConfig.cold_retry``).
      source: the frame's file, for image folders.
      notes: remarks (several objects...).
      solver: ``"ga"``, or ``"exact"`` for a proven optimum.
      certificate: the exact solver's ``certified.Certificate`` (its ``n_feasible``, -1
        when not counted, ``n_quadruples`` and ``incumbent``, the warm start's objective).
      graspable: how many of the boundary's points may be contacts
        (``Boundary.graspable``), for the reason of an infeasible grasp; None: unknown.
      closure: what the config's feasibility calls closure, for that reason
        (``"robust form closure"``, ``"form closure"`` for the exact test alone).
      objective: the config's objective (``GAConfig.objective``): with ``"epsilon"`` the
        grasp's ``value`` (and a feasible grasp's ``objective``) are its epsilon, written
        from the one number to epsilon's decimals (:data:`EPSILON_DECIMALS`): the device
        computes them apart and may differ in the last bit.
      friction: the problem's mu (0: the paper's frictionless contacts).

    Returns:
      A dict with :data:`RECORD_KEYS` then :data:`EXTRA_KEYS`.

    >>> from types import SimpleNamespace as NS
    >>> g = NS(indices=[0, 5, 9, 14], points=[[1, 98], [6, 98], [9, 90], [1, 90]],
    ...        normals=[[0, -1], [0, -1], [-1, 0], [1, 0]], objective=6500.0, value=6500.0,
    ...        violations=0, epsilon=0.1, form_closure=True, accessibility_closure=True,
    ...        generations=120, stop_reason=1)
    >>> r = grasp_record(3, g, image_shape=(100, 100))
    >>> r["status"], r["contacts_px"][0], r["stop_reason"]
    ('ok', [1.0, 1.0], 'stall')
    >>> g.objective, g.violations = -1e20, 1
    >>> r = grasp_record(4, g, image_shape=(100, 100), points=40)
    >>> r["status"], r["reason"], r["contacts_px"][0]
    ('infeasible', 'no grasp in robust form closure: none found on this boundary', [1.0, 1.0])
    """
    indices = [int(i) for i in np.asarray(grasp.indices)]
    contacts = min(indices) >= 0
    pts = np.asarray(grasp.points, np.float64)
    px = mm_to_pixels(pts, int(image_shape[0]), mm_per_px) if contacts else None
    access = getattr(grasp, "accessibility_closure", None)
    feasible = bool(getattr(grasp, "feasible", int(grasp.violations) == 0))
    value_decimals, value, total = None, grasp.value, grasp.objective  # the paper's value: every digit
    if objective == "epsilon":  # one number: two device computations of it may differ in the last bit
        value_decimals, value = EPSILON_DECIMALS, grasp.epsilon
        total = value if feasible else grasp.objective
    record = {
        "frame": int(frame),
        "status": "ok" if feasible else "infeasible",
        "reason": "",
        "contacts_px": _pairs(px, 3) if contacts else None,
        "contacts_mm": _pairs(pts, 4) if contacts else None,
        "normals": _pairs(grasp.normals, 5) if contacts else None,
        "objective": _f(total, value_decimals),
        "feasible": feasible,
        "epsilon": _f(grasp.epsilon, EPSILON_DECIMALS),
        "form_closure": bool(grasp.form_closure),
        "accessibility_closure": None if access is None else bool(access),
        "generations": int(grasp.generations),
        "seconds": _f(seconds, 6),
        "indices": indices if contacts else None,
        "points": None if points is None else int(points),
        "value": _f(value, value_decimals),
        "violations": int(grasp.violations),
        "robust_margin": _f(getattr(grasp, "robust_margin", grasp.epsilon), 7) if contacts else None,
        "refined": bool(getattr(grasp, "refined", False)),
        "stop_reason": _stop_name(grasp.stop_reason),
        "warm": None if warm is None else bool(warm),
        "retried": bool(retried),
        "travel_mm": None if travel_mm is None else _f(travel_mm, 4),
        "touches_border": bool(touches_border),
        "image_shape": [int(image_shape[0]), int(image_shape[1])],
        "seconds_vision": None if seconds_vision is None else _f(seconds_vision, 6),
        "seconds_ga": None if seconds_ga is None else _f(seconds_ga, 6),
        "source": source,
        "notes": list(notes),
        "solver": solver,
        "n_feasible": None if certificate is None or certificate.n_feasible < 0 else int(certificate.n_feasible),
        "n_quadruples": None if certificate is None else int(certificate.n_quadruples),
        "incumbent": None if certificate is None or not np.isfinite(certificate.incumbent) else _f(certificate.incumbent),
        "fingers": len(indices),
        "friction": float(friction),
        "held": None if getattr(grasp, "held", None) is None else bool(grasp.held),
    }
    if not feasible:
        record["reason"] = infeasible_reason(record, graspable=graspable, closure=closure)
    return record


def infeasible_reason(record: Mapping[str, Any], *, graspable: int | None = None,
                      closure: str = "robust form closure") -> str:
    """Why a frame's grasp is infeasible, in the user's terms (``kind: detail``, the kind
    before the colon: summary.json's ``infeasible_kinds``), from what its record knows.

    In order: fewer graspable points than the grasp's fingers (record ``fingers``, default
    4: no k distinct contacts exist); the
    object reaches the frame's edge (``touches_border``: the points there are not the
    object's and may not be contacts); else no grasp in ``closure`` on the boundary. The
    GA's search says "none found", the exact solver's proof (``solver`` "exact") "none
    exists ... (proven)". Where some points may not be contacts (the frame's edge, a part
    the camera does not resolve), the reason says on how many of them it looked.

    Args:
      record: the frame's record (its ``touches_border``, ``points`` and ``solver``).
      graspable: how many of the boundary's points may be contacts (None: unknown).
      closure: what feasibility calls closure (``"robust form closure"``, ``"form
        closure"``, ...).

    Returns:
      The reason, e.g.:

    >>> infeasible_reason({"points": 120, "solver": "exact"})
    'no grasp in robust form closure: none exists on this boundary (proven)'
    >>> infeasible_reason({"points": 120}, graspable=96)
    'no grasp in robust form closure: none found on its 96 graspable points of 120'
    >>> infeasible_reason({"points": 120, "touches_border": True}, graspable=70)
    'object cut by the frame border: no grasp in robust form closure found on the part in view (70 graspable points of 120)'
    >>> infeasible_reason({"points": 40, "touches_border": True}, graspable=3)
    'too few graspable points: 3 of 40 (a grasp needs 4)'
    """
    proven = record.get("solver") == "exact"
    points = record.get("points")
    of = "" if points is None else f" of {int(points)}"
    fingers = int(record.get("fingers") or 4)
    if graspable is not None and graspable < fingers:
        return f"too few graspable points: {int(graspable)}{of} (a grasp needs {fingers})"
    some = graspable is not None and (points is None or graspable < int(points))  # not every point graspable
    verb = "exists" if proven else "found"
    tail = " (proven)" if proven else ""
    if record.get("touches_border"):
        counts = f" ({int(graspable)} graspable points{of})" if some else ""
        return f"object cut by the frame border: no grasp in {closure} {verb} on the part in view{counts}{tail}"
    where = f"its {int(graspable)} graspable points{of}" if some else "this boundary"
    return f"no grasp in {closure}: none {verb} on {where}{tail}"


def failed_record(frame: int, reason: str, *, image_shape=None, seconds: float = 0.0,
                  touches_border: bool = False, points: int | None = None,
                  source: str | None = None, notes: Iterable[str] = (), fingers: int | None = None,
                  friction: float | None = None) -> dict:
    """The record of a frame without a grasp (``status`` "failed").

    Args:
      frame: the frame number.
      reason: why (non-empty), e.g. "no object: ...", "boundary too small: ...".
      image_shape: (H, W) when the frame was read.
      seconds: time spent on it.
      touches_border, points, source, notes: as in :func:`grasp_record`.
      fingers, friction: the run's problem (None: not known). With friction the
        ``accessibility_closure`` is null (not a test of frictional contacts), else false.

    Returns:
      A dict with every key of :func:`grasp_record`; grasp fields are null.

    >>> failed_record(7, "no object: nothing left")["contacts_px"] is None
    True
    """
    if not reason:
        raise ValueError("a failed record needs a reason")
    rec = dict.fromkeys(RECORD_KEYS + EXTRA_KEYS)
    rec.update(frame=int(frame), status="failed", reason=str(reason), feasible=False, form_closure=False,
               accessibility_closure=False, generations=0, seconds=_f(seconds, 6),
               touches_border=bool(touches_border), source=source, notes=list(notes),
               points=None if points is None else int(points),
               image_shape=None if image_shape is None else [int(image_shape[0]), int(image_shape[1])],
               seconds_vision=_f(seconds, 6), fingers=None if fingers is None else int(fingers),
               friction=None if friction is None else float(friction))
    if friction:
        rec["accessibility_closure"] = None
    return rec


# ============================================================================ JSONL
def _repair_tail(path: Path) -> int:
    """Cut a truncated last line (a run killed mid-write); return the bytes dropped."""
    size = path.stat().st_size
    if size == 0:
        return 0
    with open(path, "rb+") as fh:
        fh.seek(-1, os.SEEK_END)
        if fh.read(1) == b"\n":
            return 0
        # find the last newline
        block = 4096
        pos = size
        keep = 0
        while pos > 0:
            step = min(block, pos)
            pos -= step
            fh.seek(pos)
            chunk = fh.read(step)
            k = chunk.rfind(b"\n")
            if k >= 0:
                keep = pos + k + 1
                break
        fh.truncate(keep)
        return size - keep


class JsonlWriter:
    """Append records to a JSON-lines file, one line per record, flushed at once.

    Every :meth:`write` flushes the line to the operating system, so a run that is
    interrupted (Ctrl-C, a crash, a killed job) leaves every finished frame on disk.

    Args:
      path: the ``.jsonl`` file (its folder is created).
      append: keep existing lines (``--resume``); a truncated last line is cut first.
        Otherwise the file is started afresh.
      fsync: also ``os.fsync`` after every record (survives a power cut; slower).

    >>> import tempfile; d = tempfile.mkdtemp()
    >>> with JsonlWriter(d + "/g.jsonl") as w:
    ...     w.write(failed_record(0, "no object"))
    >>> sorted(finished_frames(d + "/g.jsonl"))
    [0]
    """

    def __init__(self, path, *, append: bool = False, fsync: bool = False):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.dropped_bytes = 0
        if append and self.path.exists():
            self.dropped_bytes = _repair_tail(self.path)
            if self.dropped_bytes:
                warnings.warn(f"{self.path}: cut a truncated last line ({self.dropped_bytes} bytes)",
                              ResultsWarning, stacklevel=2)
        self._fh = open(self.path, "a" if append else "w", encoding="utf-8")
        self._size = os.fstat(self._fh.fileno()).st_size  # the bytes of whole records on disk
        self._fsync = fsync
        self.count = 0

    def write(self, record: Mapping[str, Any]) -> None:
        """Write one record as a line and flush it.

        Raises:
          OutputError: the line cannot be written (the records before it are kept).
        """
        line = json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n"
        with writing(self.path):
            try:
                self._fh.write(line)
                self._fh.flush()
            except OSError:
                self._cut_partial_line()
                raise
            if self._fsync:
                os.fsync(self._fh.fileno())
        self._size += len(line.encode("utf-8"))
        self.count += 1

    def _cut_partial_line(self) -> None:
        """After a failed write (a full disk): drop the part of the line that reached the
        file and the rest in the buffer, so the file ends with the last whole record."""
        with contextlib.suppress(OSError):
            self._fh.close()  # its flush fails again; the buffer goes with it
        with contextlib.suppress(OSError):
            os.truncate(self.path, self._size)
        self._fh = open(self.path, "a", encoding="utf-8")

    def close(self) -> None:
        """Close the file (idempotent)."""
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def iter_jsonl(path) -> Iterator[dict]:
    """Stream the records of a JSON-lines file; a truncated or corrupt line is skipped
    with a :class:`ResultsWarning` (it is the frame an interrupted run did not finish).

    Args:
      path: the ``.jsonl`` file.

    Returns:
      An iterator of dicts.
    """
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                warnings.warn(f"{path}:{n}: skipped a truncated or corrupt line", ResultsWarning,
                              stacklevel=2)
                continue
            if isinstance(rec, dict) and "frame" in rec:
                yield _current_status(rec)


def _current_status(rec: dict) -> dict:
    """A record as this version writes it: runs before the "infeasible" status wrote a grasp
    that was not feasible as "ok"; it is "infeasible", with its reason, so that a resumed
    run counts it apart and exits 3."""
    if rec.get("status") == "ok" and rec.get("feasible") is False:
        rec = {**rec, "status": "infeasible"}
        rec["reason"] = rec.get("reason") or infeasible_reason(rec)
    return rec


def read_jsonl(path) -> list[dict]:
    """All records of a JSON-lines file (see :func:`iter_jsonl`)."""
    return list(iter_jsonl(path))


def records_by_frame(path) -> list[dict]:
    """The records of a ``grasps.jsonl`` in frame order, one per frame (the last written
    wins; a cut last line is skipped silently: it is the frame a killed run redoes). An
    absent file gives the empty list."""
    if not Path(path).exists():
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResultsWarning)
        by_frame = {int(r["frame"]): r for r in iter_jsonl(path)}
    return [by_frame[n] for n in sorted(by_frame)]


def finished_frames(path) -> set[int]:
    """The frame numbers that already have a record (ok, infeasible or failed): what
    ``--resume`` skips. An absent file gives the empty set.

    Args:
      path: the ``grasps.jsonl`` file.

    Returns:
      A set of ints.
    """
    p = Path(path)
    if not p.exists():
        return set()
    return {int(r["frame"]) for r in iter_jsonl(p)}


# ============================================================================== CSV
def _csv_row(rec: Mapping[str, Any]) -> dict:
    row = {k: rec.get(k) for k in CSV_COLUMNS if k in rec}
    for key, names in (("contacts_px", ("x", "y")), ("normals", ("nx", "ny"))):
        pts = rec.get(key)
        for i in range(4):
            for j, a in enumerate(names):
                row[f"{a}{i + 1}"] = None if pts is None or i >= len(pts) else pts[i][j]
    pts = rec.get("contacts_mm")
    for i in range(4):
        for j, a in enumerate(("x", "y")):
            row[f"{a}{i + 1}_mm"] = None if pts is None or i >= len(pts) else pts[i][j]
    return {k: ("" if v is None else v) for k, v in row.items()}


def write_csv(records: Iterable[Mapping[str, Any]], path) -> int:
    """Write records as CSV with the columns :data:`CSV_COLUMNS` (streaming), whole or
    not at all (a temporary file renamed over ``path``).

    Args:
      records: an iterable of records (e.g. ``iter_jsonl("grasps.jsonl")``).
      path: the ``.csv`` file.

    Returns:
      The number of rows written.

    Raises:
      OutputError: the file cannot be written (``path`` keeps its old content).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    with writing(path), atomic_open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(CSV_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for rec in records:
            w.writerow(_csv_row(rec))
            n += 1
    return n


def read_csv(path) -> list[dict]:
    """The rows of a ``grasps.csv`` as dicts of strings (a convenience for tests and scripts)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# ===================================================================== summary.json
def write_summary(summary: Mapping[str, Any], path) -> Path:
    """Write a summary dict as indented JSON (NaN/inf become null), whole or not at all.

    Raises:
      OutputError: the file cannot be written (``path`` keeps its old content).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_json_safe(summary), indent=2) + "\n"
    with writing(path), atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def _json_safe(x):
    if isinstance(x, Mapping):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, np.bool_):
        return bool(x)
    return x
