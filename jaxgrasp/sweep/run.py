"""A sweep run: shapes, plan, folder, optima, chunks through a backend, table and summary.

Every finished chunk's rows are appended to ``rows.jsonl`` and flushed before the next
chunk runs; SIGINT and SIGTERM stop the run after the chunk in progress
(``pipeline.interrupts``), with ``rows.csv`` and ``summary.json`` written for the rows so
far. ``--resume`` runs only the rows the table lacks.
"""
from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

from .. import __version__
from ..pipeline.interrupts import stop_on_signals
from ..progress import ProgressBar
from ..results import JsonlWriter, write_summary
from .backend import Backend, LocalBackend
from .figures import write_figures
from .optimum import OptimumCache, feasibility_key, gap_of
from .plan import Plan, check_solvers, make_plan
from .shapes import ShapeSet, load_shapes
from .spec import SweepSpec
from .summary import summarize
from .table import ROW_COLUMNS, SweepFolder, iter_lines, write_rows_csv

__all__ = ["print_report", "run_sweep"]


def run_sweep(spec: SweepSpec, out, *, resume: bool = False, overwrite: bool = False, backend: Backend | None = None,
              progress: bool | None = None, quiet: bool = False, chunk: int | None = None) -> dict:
    """Run a sweep into a folder.

    Args:
      spec: the checked sweep (``spec.load_spec``).
      out: the output folder.
      resume: continue the sweep in ``out`` (refused if its sweep file changed).
      overwrite: delete an earlier sweep's files in ``out`` first.
      backend: where chunks run (default :class:`LocalBackend`).
      progress: draw the bar in place (default: when stderr is a terminal).
      quiet: print nothing.
      chunk: rows per compiled call (default the file's ``[sweep] chunk``).

    Returns:
      The summary (also ``out/summary.json``).

    Raises:
      SweepSpecError: ``solver = "exact"`` on shapes whose bucket the exact solver does
        not take (``plan.check_solvers``).
      ResumeError: an earlier sweep in ``out`` without ``resume``/``overwrite``, or
        ``resume`` with another sweep file.
      OutputError: a file cannot be written (the finished rows are kept).
      pipeline.Interrupted: SIGINT or SIGTERM (after the outputs are written).
    """
    t_start = time.perf_counter()
    backend = LocalBackend() if backend is None else backend
    shapes = load_shapes(spec.shapes, spec.source)
    check_solvers(spec, shapes)  # an exact configuration on a bucket too large: refused before the folder is touched
    folder = SweepFolder(out)
    # the package version and the base config file's text are the sweep's too (table.SweepFolder compares them)
    identity = {"source": spec.source, "digest": spec.digest(), "data": spec.data, "shapes": shapes.fingerprint(),
                "jaxgrasp": __version__, "base_sha256": spec.base_sha256}
    folder.prepare(identity, resume=resume, overwrite=overwrite)
    done = folder.done() if resume else {}
    plan = make_plan(spec, shapes, set(done), chunk=chunk)
    if not quiet:
        print(_plan_line(spec, plan, shapes), file=sys.stderr, flush=True)
    cache = OptimumCache(folder.optima) if spec.gap else None
    # rows of an earlier run in the table's columns (one written before the solver key lacks it)
    rows = [_with_gap(done[k], cache) for k in sorted(done, key=lambda k: (k[0], k[2], k[1]))]
    # (a caller's own backend may predate engine(): its name stands for it)
    engine = getattr(backend, "engine", lambda: {"name": backend.name})
    run = {"optimum_seconds": 0.0, "stopped": True}
    try:
        # (the command's exit guard may end the process in the abandonable steps, after this same finish)
        with stop_on_signals() as stop:
            stop.abandon_with(lambda _: _finish(folder, spec, plan, rows, run, engine, time.perf_counter() - t_start))
            if cache is not None:
                needs = {(s, feasibility_key(plan.problems[c])) for t in plan.tasks for c, s, _ in t.rows}
                with stop.abandonable():  # (optima.jsonl gets a flushed line at a time, as a kill would leave it)
                    cache.compute(shapes, needs, spec.gap_max_points, check=stop.check, quiet=quiet,
                                  map_optima=backend.map_optima)  # where the chunks run: Ray tasks too
                run["optimum_seconds"] = cache.seconds
                rows = [_with_gap(r, cache) for r in rows]  # rows of an earlier run, their gaps up to date
            bar = ProgressBar(plan.remaining_rows, tty=progress, quiet=quiet)
            with JsonlWriter(folder.rows, append=True) as table, JsonlWriter(folder.chunks, append=True) as log:
                results = iter(backend.map(plan.tasks, shapes))
                while True:
                    with stop.abandonable():  # a chunk's compile and run write nothing
                        item = next(results, None)
                    if item is None:
                        break
                    task, result = item
                    new = [_with_gap(r, cache) for r in result.rows]
                    for r in new:
                        table.write(r)
                    log.write({**result.stats, "backend": backend.name})
                    rows.extend(new)
                    bar.exclude(result.stats["compile_seconds"])
                    feasible = sum(r["feasible"] for r in new)
                    bar.update(ok=feasible, failed=len(new) - feasible)
                    stop.check()
            bar.update(final=True)
        run["stopped"] = False
    except BaseException:
        # the rows so far as CSV and summary; a failure here must not hide the first one
        with contextlib.suppress(Exception):
            _finish(folder, spec, plan, rows, run, engine, time.perf_counter() - t_start)
        raise
    _finish(folder, spec, plan, rows, run, engine, time.perf_counter() - t_start)
    return run["summary"]


def _with_gap(row: dict, cache: OptimumCache | None) -> dict:
    optimum = None if cache is None else cache.optimum(row["shape"], feasibility_key(row))
    row = dict(row, optimum=optimum, gap=gap_of(row["score"], row["feasible"], optimum))
    row.setdefault("solver", "ga")  # a row of a sweep before the solver key: the GA's
    row.setdefault("fingers", 4)  # (and before the problem's keys: the paper's contacts)
    row.setdefault("friction", 0.0)
    return {k: row.get(k) for k in ROW_COLUMNS}  # the table's column order


def _finish(folder: SweepFolder, spec: SweepSpec, plan: Plan, rows: list, run: dict, engine: Callable[[], dict],
            wall: float) -> None:
    """Write ``rows.csv`` and ``summary.json`` (also after a stop: the rows so far), the
    summary's ``engine`` from ``engine()``."""
    key = lambda r: (r["config"], r["seed"], r["shape"])
    rows.sort(key=key)
    write_rows_csv(rows, folder.csv)
    chunks = list(iter_lines(folder.chunks))
    summary = summarize(
        rows, plan.changes, chunks, sweep=spec.name, source=spec.source, out=str(folder.out),
        complete=len(rows) == plan.total_rows and not run["stopped"], total_rows=plan.total_rows,
        configs_count=len(plan.configs), shapes_count=len({s for g in plan.groups for s in g.shapes}),
        seeds=list(plan.seeds), groups=[{"group": g.number, "solver": g.solver,
                                         "structure": dict(zip(_labels(g), g.structure)),
                                         "bucket": g.bucket, "configs": len(g.configs), "frames": g.frames}
                                        for g in plan.groups],
        resumed_rows=plan.done_rows, wall_seconds=round(wall, 3),
        optimum_seconds=round(run["optimum_seconds"], 3), engine=engine())
    try:
        summary["figures"] = [p.name for p in write_figures(rows, folder.out)]
    except ImportError:  # the plot extra is optional: the table is the result
        summary["figures"] = []
    write_summary(summary, folder.summary)
    run["summary"] = summary


_STRUCTURE = ("generation_size", "encoding", "selection", "elitism", "polish", "gene_sampling", "objective", "robust",
              "masked")
_EXACT = ("objective", "robust")  # plan.exact_structure
_FRICTION = ("kind", "fingers", "robust")  # plan.friction_structure


def _labels(group) -> tuple:
    """The names of a group's structure's fields (summary.json's ``groups``)."""
    if group.structure and group.structure[0] == "friction":
        return _FRICTION
    return _STRUCTURE if group.solver == "ga" else _EXACT


def _plan_line(spec: SweepSpec, plan: Plan, shapes: ShapeSet) -> str:
    n_cfg, n_seeds = len(plan.configs), len(plan.seeds)
    line = (f"sweep {spec.name}: {n_cfg} configuration{'s' * (n_cfg != 1)} x {len(shapes)} shapes x "
            f"{n_seeds} seed{'s' * (n_seeds != 1)} = {plan.total_rows} rows in {len(plan.groups)} compile "
            f"group{'s' * (len(plan.groups) != 1)}, {len(plan.tasks)} chunks")
    if plan.done_rows:
        line += f" ({plan.done_rows} rows done, {plan.remaining_rows} to run)"
    return line


def print_report(summary: dict, out) -> None:
    """The final lines: rows, times, throughput, the best configurations, where the files are."""
    eps = summary["evaluations_per_second"]
    proofs = f", proofs {summary['proof_seconds']:.1f} s" if summary.get("proof_seconds") else ""
    print(f"{summary['rows']} rows{'' if summary['complete'] else ' (incomplete: continue with --resume)'} "
          f"in {summary['wall_seconds']:.1f} s: compile {summary['compile_seconds']:.1f} s, exhaustive optima "
          f"{summary['optimum_seconds']:.1f} s, GA {summary['solve_seconds']:.1f} s{proofs}")
    by = {e["config"]: e for e in summary["configs"]}
    for label, key in (("best by quality", "best_by_quality"), ("best by time", "best_by_time")):
        if summary[key]:
            e = by[summary[key][0]]
            quality = (f"mean gap {e['mean_gap']:.4%}" if summary["quality"] == "gap" and e["mean_gap"] is not None
                       else f"mean score {e['mean_score']}")
            # the solver, when the changes do not say it (fixed, and not the GA's alone)
            how = "" if "solver" in e["changes"] or e.get("solvers", ["ga"]) == ["ga"] else f" ({'+'.join(e['solvers'])})"
            print(f"{label}: config {e['config']} {e['changes']}{how}: {quality}, {e['mean_seconds'] * 1e3:.2f} ms a row")
    print(f"pareto front: configs {summary['pareto']}")
    out = Path(out)
    figures = "".join(f", {out / name}" for name in summary.get("figures", []))
    print(f"results: {out / 'rows.csv'}, {out / 'summary.json'}{figures}"
          + (f"; {eps:.3g} genome evaluations/s" if eps else ""))
