"""``jaxgrasp track --ray``: the recordings of a run tracked as Ray tasks, one recording a
task, on a local Ray instance or a cluster (``jaxgrasp.ray_engine``).

The driver (this process) checks DIR as :func:`run.run_tracking` does (a rerun refused,
``--resume`` mapped onto the earlier folders) and writes ``DIR/summary.json``; each task
runs :func:`run.run_tracking` of its one recording into ``DIR/<name>/`` (its records,
annotated frames, CSV and summary, crash-safe as in a local run). Tasks read the inputs and
write DIR themselves, in the driver's working folder (relative paths mean what they mean to
the driver): on a cluster both must be on a filesystem every machine sees. The records are
those of a local run of each recording alone, and of a local run of them all (a recording's
random numbers do not depend on the recordings batched with it: ``tracker.ChunkTracker``).
A node lost mid-run loses its task, which Ray runs again elsewhere, from the recording's
first frame (the lost attempt's records are cleared: the records are those of a run without
the fault); a lost head stops the run with the summary of what finished.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ..ray_compiled import CompiledExchange
from ..ray_engine import RayUnavailable, ray_map, ray_session
from ..results import records_by_frame, summarize, write_summary
from ..vision import Recording
from .interrupts import Interrupted, stop_on_signals
from .options import TrackOptions
from .recording import clear_outputs
from .run import prepare_run, run_tracking, summary_over

__all__ = ["run_tracking_on_ray", "track_one"]


def track_one(item: tuple[Recording, Path], opts: TrackOptions) -> dict:
    """A Ray task: ``run_tracking`` of one recording into its folder (checked by the driver).

    Args:
      item: (the recording, its output folder ``DIR/<name>/``).
      opts: the run's options.

    Returns:
      The task's summary (``recordings`` holds the recording's own).
    """
    import ray

    recording, folder, cwd = item
    try:
        os.chdir(cwd)  # the driver's relative paths: its inputs, its DIR
    except OSError:
        raise RayUnavailable(f"the driver's working folder {cwd} is not on this node: on a cluster, the inputs and "
                             "DIR must be on a filesystem every machine sees") from None
    if not opts.resume and (folder / "grasps.jsonl").exists():
        # Ray runs again a task whose node was lost: start the recording afresh (a resumed
        # recording's warm start is not bit-identical to an uninterrupted one's)
        clear_outputs(folder)
    summary = run_tracking([recording], folder.parent, opts, folders=[folder], overall=False)
    summary["node"] = ray.get_runtime_context().get_node_id()[:12]
    return summary


def _on_disk(recording: Recording, folder: Path) -> dict:
    """A recording's summary from its records on disk (a task that did not finish)."""
    return summarize(records_by_frame(folder / "grasps.jsonl"), name=recording.name, input=recording.path,
                     kind=recording.kind, out=str(folder), frames_this_run=0, frames_resumed=0,
                     frames_expected=recording.n_frames, frames_read=None, frames_short=0,
                     files={"jsonl": "grasps.jsonl"}, video=None, unfinished=True)


def run_tracking_on_ray(recordings: Sequence[Recording], out_dir, opts: TrackOptions, *,
                        address: str | None = None, cpus_per_task: int | None = None, env: dict | None = None) -> dict:
    """Track every recording as a Ray task; the same outputs as :func:`run.run_tracking`.

    Args:
      recordings: from ``vision.resolve_inputs``.
      out_dir: DIR.
      opts: the run's options.
      address: None (a local Ray instance for this run) or a cluster's address.
      cpus_per_task: CPUs a task asks for (default ``ray_engine.task_cpus``: this machine's
        cores, at most the largest node's).
      env: environment variables for the workers.

    Returns:
      The summary over all (also ``DIR/summary.json``), also when interrupted.

    Raises:
      Interrupted: SIGINT or SIGTERM: unfinished tasks are cancelled (each stops at its
        next safe point; ``--resume`` continues).
      RayUnavailable: no Ray, no cluster at ``address`` (DIR untouched), no node that can
        run a task, or the head lost mid-run (``DIR/summary.json`` written first).
      ResumeError, OutputError, ValueError: as :func:`run.run_tracking`.
    """
    out_dir = Path(out_dir)
    session = ray_session(address, env)
    with session as ray:  # joined first: a cluster that cannot be joined leaves DIR untouched
        return _run(ray, session.head, recordings, out_dir, opts, address, cpus_per_task)


def _run(ray, head, recordings, out_dir: Path, opts: TrackOptions, address, cpus_per_task) -> dict:
    recordings, folders = prepare_run(recordings, out_dir, opts)
    task_opts = dataclasses.replace(opts, progress=False, quiet=True)
    by_folder: dict[Path, dict] = {}
    t0 = time.perf_counter()
    stopped = lost = None
    cwd = os.getcwd()
    exchange = CompiledExchange()  # a program compiled on one node is loaded by the others
    try:
        with stop_on_signals() as stop:
            finished = ray_map(ray, track_one, [(r, f, cwd) for r, f in zip(recordings, folders)], common=task_opts,
                               cpus_per_task=cpus_per_task, poll=stop.check, head=head, exchange=exchange)
            for done, ((_, folder, _), summary) in enumerate(finished, 1):
                by_folder[folder] = summary
                if not opts.quiet:
                    rec = summary["recordings"][0]
                    print(f"jaxgrasp: {done}/{len(folders)} recordings: {rec['name']} {rec['frames']} frames, "
                          f"{rec['ok']} ok, {rec['infeasible']} infeasible, {rec['failed']} failed", file=sys.stderr,
                          flush=True)
    except Interrupted as err:
        stopped = err
    except RayUnavailable as err:
        lost = err
    finally:
        per = [by_folder[f]["recordings"][0] if f in by_folder else _on_disk(r, f)
               for r, f in zip(recordings, folders)]
        finished = list(by_folder.values())
        wall = time.perf_counter() - t0
        stats = {"wall_seconds": wall, "busy_seconds": wall,  # the tasks' compiles overlap: fps over the wall time
                 "compile_seconds": sum(s["compile_seconds"] for s in finished),
                 "compile_seconds_by_program": _summed([s.get("compile_seconds_by_program", {}) for s in finished]),
                 "ga_seconds": sum(s["ga_seconds"] for s in finished),
                 "chunks": sum(s["chunks"] for s in finished), "chunk_frames": opts.chunk,
                 "bucket": sorted({s["bucket"] for s in finished if s["bucket"]}) or None,
                 "padded_slots": sum(s["padded_slots"] for s in finished),
                 "interrupted": stopped is not None, "signal": None if stopped is None else str(stopped),
                 "engine": {"name": "ray", "address": address, "tasks": len(folders),
                            "tasks_per_node": _per_node(finished), "programs_shared": dict(exchange.stats),
                            "error": None if lost is None else str(lost)}}
        summary = summary_over(per, opts, opts.tracking, stats)
        write_summary(summary, out_dir / "summary.json")
    if stopped is not None:
        raise stopped
    if lost is not None:  # the summary of what finished is written: the command says why it stopped
        raise lost
    return summary


def _summed(tables: list[dict]) -> dict[str, float]:
    """The tables' values added key by key."""
    total: dict[str, float] = {}
    for table in tables:
        for k, v in table.items():
            total[k] = total.get(k, 0.0) + v
    return total


def _per_node(summaries: list[dict]) -> dict[str, int]:
    """Tasks finished per node (``track_one`` names its node)."""
    count: dict[str, int] = {}
    for s in summaries:
        count[s.get("node", "?")] = count.get(s.get("node", "?"), 0) + 1
    return count
