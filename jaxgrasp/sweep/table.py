"""The sweep's folder: the rows table (JSONL appended per chunk, CSV rebuilt), the chunk
log, the identity that ``--resume`` checks, and the refusal to run over an earlier sweep.

    sweep.json    what the rows belong to: the sweep file's tables, the base config, the shapes
    rows.jsonl    one row per configuration x shape x seed, appended and flushed per chunk
    rows.csv      the same rows as CSV (rebuilt at the end, and when a sweep stops)
    chunks.jsonl  one line per compiled call: rows, frames, compile and solve seconds
    optima.jsonl  the exhaustive optimum of each shape and feasibility setting (a cache)
    summary.json  the best configurations and the throughput (summary.py)
    tradeoff.png, gaps.png   the figures (figures.py; with matplotlib)

A killed sweep leaves every finished chunk's rows (a cut last line is dropped on resume);
``--resume`` reads ``rows.jsonl`` and runs only the rows it lacks.
"""
from __future__ import annotations

import csv
import json
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from ..atomic import atomic_open, remove_partials, write_text
from ..pipeline.identity import ResumeError
from ..results import ResultsWarning, writing
from .figures import GAPS_FILE, TRADEOFF_FILE
from .plan import row_key
from .spec import GA_FIELDS

__all__ = ["ROW_COLUMNS", "SWEEP_FILES", "SweepFolder", "iter_lines", "write_rows_csv"]

#: The columns of a row, in file order (docs/sweeps.md gives their meaning and units).
ROW_COLUMNS = (("config", "shape", "seed") + tuple(GA_FIELDS)
               + ("solver", "fingers", "friction", "points", "bucket", "score", "optimum", "gap", "value", "penalized",
                  "feasible", "violations", "epsilon", "robust_margin", "form_closure", "generations", "stop_reason",
                  "evaluations", "seconds", "indices", "n_feasible", "closing_bound", "boxes_opened"))
IDENTITY = "sweep.json"
ROWS, CSV_FILE, CHUNKS, OPTIMA, SUMMARY = "rows.jsonl", "rows.csv", "chunks.jsonl", "optima.jsonl", "summary.json"
#: Every file a sweep writes into its folder.
SWEEP_FILES = (IDENTITY, ROWS, CSV_FILE, CHUNKS, OPTIMA, SUMMARY, TRADEOFF_FILE, GAPS_FILE)


def iter_lines(path) -> Iterator[dict]:
    """The JSON objects of a JSON-lines file, skipping a cut or corrupt line (the chunk a
    killed sweep was writing) with a ``ResultsWarning``; an absent file gives none."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                warnings.warn(f"{path}:{n}: skipped a truncated or corrupt line", ResultsWarning, stacklevel=2)
                continue
            if isinstance(obj, dict):
                yield obj


def write_rows_csv(rows: Iterable[Mapping], path) -> int:
    """Write rows as CSV with :data:`ROW_COLUMNS` (``indices`` as ``i j k l``), whole or not
    at all.

    Returns:
      The number of rows written.

    Raises:
      OutputError: the file cannot be written.
    """
    n = 0
    with writing(path), atomic_open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ROW_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for row in rows:
            out = {k: ("" if row.get(k) is None else row.get(k)) for k in ROW_COLUMNS}
            if isinstance(row.get("indices"), list):
                out["indices"] = " ".join(map(str, row["indices"]))
            w.writerow(out)
            n += 1
    return n


class SweepFolder:
    """The files of one sweep's output folder.

    Args:
      out: the folder.
    """

    def __init__(self, out):
        self.out = Path(out)
        self.rows, self.csv, self.chunks = self.out / ROWS, self.out / CSV_FILE, self.out / CHUNKS
        self.optima, self.summary, self.identity = self.out / OPTIMA, self.out / SUMMARY, self.out / IDENTITY

    def prepare(self, identity: dict, *, resume: bool, overwrite: bool) -> None:
        """Make the folder ready: refuse an earlier sweep without ``resume``/``overwrite``,
        delete it with ``overwrite``, check it is of the same sweep with ``resume``; then
        write ``sweep.json``.

        Args:
          identity: what the rows belong to (``{"data": ..., "shapes": ...}``).
          resume: continue the sweep in the folder.
          overwrite: delete its files first.

        Raises:
          ResumeError: an earlier sweep without either, or ``resume`` with another sweep
            (the message says what differs).
          OutputError: the folder cannot be written.
        """
        found = [name for name in SWEEP_FILES if (self.out / name).exists()]
        if overwrite:
            for name in found:
                (self.out / name).unlink()
        elif found and not resume:
            raise ResumeError(f"{self.out} holds an earlier sweep ({', '.join(found)}): continue it with --resume, "
                              "or start afresh with --overwrite (deletes its results)")
        elif resume and found:
            self._check_same(identity)
        with writing(self.out):
            self.out.mkdir(parents=True, exist_ok=True)
        remove_partials(self.out)
        with writing(self.identity):
            write_text(self.identity, json.dumps(identity, indent=2) + "\n")

    def _check_same(self, identity: dict) -> None:
        if not self.identity.exists():
            raise ResumeError(f"--resume: {self.out} has rows but no {IDENTITY}: cannot check they are of this sweep; "
                              "start afresh with --overwrite")
        try:
            before = json.loads(self.identity.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise ResumeError(f"cannot read {self.identity} ({err}): start afresh with --overwrite") from None
        differ = _differences(before.get("data", {}), identity["data"])
        if before.get("shapes") != identity["shapes"]:
            differ.append(f"the shapes: {before.get('shapes')} then, {identity['shapes']} now")
        for key, what in (("jaxgrasp", "the jaxgrasp version"), ("base_sha256", "the base config file's content")):
            if before.get(key) != identity.get(key):  # (absent: a sweep before it was recorded)
                then = repr(before[key]) if key in before else "not recorded"
                differ.append(f"{what} ({key}): {then} then, {identity.get(key)!r} now")
        if differ:
            shown = "; ".join(differ[:8]) + (f"; and {len(differ) - 8} more" if len(differ) > 8 else "")
            raise ResumeError(f"--resume: {self.out} holds another sweep ({before.get('source')}); the sweep "
                              f"changed since: {shown}. Resume with the same file, or start afresh with --overwrite")

    def done(self) -> dict:
        """The rows already written, by :func:`plan.row_key` (a repeated key: the last wins)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResultsWarning)  # a cut last line: the chunk a kill interrupted
            return {row_key(r["config"], r["shape"], r["seed"]): r for r in iter_lines(self.rows)
                    if {"config", "shape", "seed"} <= set(r)}


def _differences(before, now, where: str = "") -> list[str]:
    """The keys whose values differ between two nested tables, as ``[table] key: a then, b now``."""
    if isinstance(before, dict) and isinstance(now, dict):
        out = []
        for k in sorted(set(before) | set(now), key=str):
            sub = f"{where}.{k}" if where else str(k)
            if k not in before:
                out.append(f"{sub} added ({now[k]!r})")
            elif k not in now:
                out.append(f"{sub} removed (was {before[k]!r})")
            else:
                out.extend(_differences(before[k], now[k], sub))
        return out
    return [] if before == now else [f"{where}: {before!r} then, {now!r} now"]
