"""``run_tracking``: the steps of a run in order, chunk by chunk, and the finish step."""
from __future__ import annotations

import dataclasses
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Sequence

from ..certified import auto_note, solver_for
from ..progress import ProgressBar
from ..regrasp import TrackConfig
from ..results import OutputError, write_summary
from ..vision import Recording, SegmentParams, scale_xy
from .identity import (IDENTITY_FILE, check_fresh, check_not_flat, check_settings, holds_flat_run, resume_folders,
                       run_settings, write_settings)
from .interrupts import Interrupted, stop_on_signals
from .options import PipelineWarning, TrackOptions
from .recording import RecordingRun, clear_outputs
from .tracker import ChunkTracker


def _prepare_output(out_dir: Path, folders: list[Path], opts: TrackOptions) -> None:
    """Create DIR; refuse to run over an earlier run unless resuming or overwriting; an
    earlier single-recording run in DIR itself (the layout before 0.2) cannot be resumed,
    and ``--overwrite`` deletes it."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create the output folder {out_dir}: {err.strerror or err}", err.errno) from None
    if not os.access(out_dir, os.W_OK):
        raise OutputError(f"the output folder {out_dir} is not writable", 13)
    if opts.overwrite:
        if holds_flat_run(out_dir):
            clear_outputs(out_dir)
        _clear_other_recordings(out_dir, folders)
    elif opts.resume:
        check_not_flat(out_dir, [f.name for f in folders])
    else:
        check_fresh([out_dir, *folders])


def _clear_other_recordings(out_dir: Path, folders: list[Path]) -> None:
    """``--overwrite``: the earlier run's folders of recordings not tracked now go too (the
    new summary over all would not count them); a folder left with files that are not a
    run's (the user's) is kept, with a warning."""
    keep = {f.name for f in folders}
    for folder in sorted(p for p in out_dir.iterdir() if p.is_dir() and p.name not in keep):
        if not (folder / IDENTITY_FILE).exists():  # a recording's folder (a sweep's or a run's DIR has none)
            continue
        clear_outputs(folder)
        try:
            folder.rmdir()
        except OSError:
            warnings.warn(f"--overwrite: removed the earlier run's results of {folder.name} from {folder}, which "
                          "keeps files that are not jaxgrasp's", PipelineWarning, stacklevel=4)


def _chunk_frames(recordings: Sequence[Recording], runs: Sequence[RecordingRun], chunk: int
                  ) -> tuple[int, int | None]:
    """(T, the frames left to track when every recording's length is known, else None):
    T is ``chunk``, or fewer when every recording is shorter."""
    remaining = [None if r.n_frames is None else max(0, r.n_frames - len(run.finished))
                 for r, run in zip(recordings, runs)]
    if any(n is None for n in remaining):
        return chunk, None
    return (max(1, min(chunk, max(remaining))) if max(remaining) > 0 else chunk), sum(remaining)


def prepare_run(recordings: Sequence[Recording], out_dir, opts: TrackOptions) -> tuple[list[Recording], list[Path]]:
    """The checks before a run touches a file, and each recording's output folder; then
    ``DIR/settings.json`` (``identity.run_settings``), what a later ``--resume`` checks.

    Args:
      recordings: from ``vision.resolve_inputs``.
      out_dir: DIR.
      opts: the run's options.

    Returns:
      (the recordings, a moved one renamed after its earlier folder; their folders
      ``DIR/<name>/``).

    Raises:
      ResumeError, OutputError, ValueError: as :func:`run_tracking`.
    """
    SegmentParams.from_kwargs(opts.segment)
    scale_xy(opts.mm_per_px)
    if opts.min_points < 4:
        raise ValueError(f"min_points must be >= 4, got {opts.min_points}")
    out_dir = Path(out_dir)
    folders = [out_dir / r.name for r in recordings]
    _prepare_output(out_dir, folders, opts)
    settings = run_settings(opts)
    if opts.resume:  # a moved or renamed recording keeps its folder (and its name)
        folders = resume_folders(out_dir, list(recordings))
        check_settings(out_dir, settings)
    write_settings(out_dir, settings)
    return ([r if r.name == f.name else dataclasses.replace(r, name=f.name) for r, f in zip(recordings, folders)],
            folders)


def run_tracking(recordings: Sequence[Recording], out_dir, opts: TrackOptions, *,
                 on_record: Callable[[dict, Any], None] | None = None, folders: Sequence[Path] | None = None,
                 overall: bool = True) -> dict:
    """Track every recording, writing its records, annotated frames, CSV and summary.

    Args:
      recordings: from ``vision.resolve_inputs``.
      out_dir: DIR; each recording writes into ``DIR/<name>/`` (its ``Recording.name``),
        one recording as several; ``DIR/summary.json`` sums them all.
      opts: the :class:`TrackOptions`.
      on_record: called as ``on_record(record, frame_boundary_or_None)`` after each
        record is written (the demo prints its table with it).
      folders: the recordings' folders from :func:`prepare_run`, for a driver that
        checked DIR itself and runs recordings elsewhere (``pipeline.distributed``);
        None: checked here.
      overall: write ``DIR/summary.json`` (a driver writes its own over all).

    Returns:
      The run's summary (also written to ``DIR/summary.json``), also when interrupted.

    Raises:
      Interrupted: SIGINT or SIGTERM arrived (a ``KeyboardInterrupt``; its ``signum``
        says which): the run stopped at the next safe point, after writing every output
        (``pipeline.interrupts``).
      OutputError: an output cannot be written (a full disk: the message names the
        file; every finished record is kept).
      ResumeError: DIR holds an earlier run (without ``resume`` or ``overwrite``), or
        ``resume`` with other inputs or other settings (``identity.check_settings``).
      OSError: an input cannot be read.
      VisionError: a video that no longer opens.
      ValueError: bad vision options.
    """
    params = SegmentParams.from_kwargs(opts.segment)
    out_dir = Path(out_dir)
    if folders is None:
        recordings, folders = prepare_run(recordings, out_dir, opts)
    runs = [RecordingRun(r, folder, opts) for r, folder in zip(recordings, folders)]
    tracking = opts.tracking
    chunk_frames, total = _chunk_frames(recordings, runs, opts.chunk)
    progress = ProgressBar(total, tty=opts.progress, quiet=opts.quiet)
    tracker = ChunkTracker(len(runs), chunk_frames, opts, tracking, params)
    if opts.frictional and opts.config.travel_weight > 0 and opts.solver != "ga" and not opts.quiet:
        warnings.warn(f"travel_weight {opts.config.travel_weight:g} weighs the frictional GA's plans only: the frames "
                      f"the proof plans (--solver {opts.solver}) maximise epsilon alone (--hold F keeps a proven grasp "
                      "near the previous one)", PipelineWarning, stacklevel=2)
    t_start = time.perf_counter()
    stopped: KeyboardInterrupt | None = None
    failed = False
    said_auto = opts.solver != "auto"

    def close(stopped: KeyboardInterrupt | None) -> dict | None:  # the finish step, also the interrupt path
        if stopped is None and not failed:
            tracker.close()  # (a compile ahead still running: its seconds are the run's compile time)
        stats = dict(wall_seconds=time.perf_counter() - t_start, **tracker.stats(), interrupted=stopped is not None,
                     signal=None if stopped is None else (str(stopped) if isinstance(stopped, Interrupted)
                                                          else "SIGINT"))
        summary = _finish_after(failed, runs, out_dir if overall else None, opts, tracking, stats)
        progress.update(final=True)
        return summary

    # (reading and the compiled call write nothing: under the command's exit guard a signal
    # may end the process during them, after the same interrupt path)
    with stop_on_signals() as stop:
        stop.abandon_with(lambda signum: close(Interrupted(signum)))
        try:
            while not all(run.done for run in runs):
                stop.check()
                with stop.abandonable():
                    chunks = [run.read_chunk(chunk_frames, params) for run in runs]
                stop.check()
                compiled_before = tracker.compile_seconds
                left = [None if r.n_frames is None else
                        max(0, r.n_frames - run.records_before - run.processed - sum(i.kind != "skip" for i in c))
                        for r, run, c in zip(recordings, runs, chunks)]
                with stop.abandonable():
                    result = tracker.track(runs, chunks, left)
                said_auto = said_auto or _say_auto(tracker.bucket, chunks, opts)
                progress.exclude(tracker.compile_seconds - compiled_before)
                for si, (run, chunk) in enumerate(zip(runs, chunks)):
                    progress.update(*run.write_chunk(chunk, result, si, on_record))
        except KeyboardInterrupt as err:  # Interrupted, or Python's own (a signal outside the main thread)
            stopped = err
        except BaseException:
            failed = True
            raise
        finally:
            summary = close(stopped)
    if stopped is not None:
        raise stopped
    return summary


def _say_auto(bucket: int | None, chunks, opts: TrackOptions) -> bool:
    """``--solver auto`` with a bucket too large to prove: say so once, with what to do
    (a warning; True once said)."""
    counts = [int(item.boundary.boundary.count) for chunk in chunks for item in chunk if item.kind == "ok"]
    if bucket is None or not counts or solver_for("auto", bucket, opts.auto_max_points) == "exact":
        return False
    warnings.warn(auto_note(bucket, max(counts), opts.resample_mm or opts.mm_per_px), PipelineWarning, stacklevel=3)
    return True


def _finish_after(failed: bool, runs, out_dir, opts, tracking, stats) -> dict | None:
    """The finish step; after an error, best effort (the error that stopped the run is the
    one to report; the records on disk are kept, and ``--resume`` finishes the rest)."""
    if not failed:
        return finish(runs, out_dir, opts, tracking, stats)
    try:
        return finish(runs, out_dir, opts, tracking, stats)
    except Exception as err:  # noqa: BLE001 (the first error wins)
        warnings.warn(f"after the error, the summary could not be written either: {err}", PipelineWarning,
                      stacklevel=2)
        return None


def finish(runs: Sequence[RecordingRun], out_dir: Path | None, opts: TrackOptions, tracking: TrackConfig,
           stats: dict) -> dict:
    """The finish step: close every recording (its grasps.csv and summary.json) and write
    DIR/summary.json over all.

    Args:
      runs: the recordings' runs.
      out_dir: DIR (None: no summary over all is written, only returned).
      opts: the run's options.
      tracking: the warm-frame policy used.
      stats: the run's timings and shapes (wall_seconds, compile_seconds, ...).

    Returns:
      The summary over all recordings.

    Raises:
      OutputError: a recording's video could not be finished (after every summary is
        written, and the CSVs).
    """
    per = []
    for run in runs:
        summary = run.close()
        per.append(summary)
        write_summary(summary, run.out / "summary.json")
    summary = summary_over(per, opts, tracking, stats)
    if out_dir is not None:
        write_summary(summary, out_dir / "summary.json")
    errors = [run.output_error for run in runs if run.output_error is not None]
    if errors:
        raise errors[0]
    return summary


def summary_over(per: list[dict], opts: TrackOptions, tracking: TrackConfig, stats: dict) -> dict:
    """DIR/summary.json: the recordings' counts summed (``ok + infeasible + failed ==
    frames``), the run's timings and its options.

    Args:
      per: each recording's summary.
      opts: the run's options.
      tracking: the warm-frame policy used.
      stats: the run's timings and shapes (wall_seconds, compile_seconds, ...).

    Returns:
      The summary over all recordings.
    """
    frames = sum(p["frames_this_run"] for p in per)
    # (tasks on several machines compile at once: their driver says what is busy time)
    busy = max(stats.get("busy_seconds", stats["wall_seconds"] - stats["compile_seconds"]), 1e-9)
    cfg = opts.config
    problem = opts.grasp_problem.fields()
    config = {"source": opts.config_source, "ga": dataclasses.asdict(cfg), "problem": problem,
              "warm_ga": dataclasses.asdict(tracking.warm_config(cfg)), "track": dataclasses.asdict(tracking)}
    if opts.frictional:  # the frictional GA plans (or the proof): the config's GA is not used
        config = {"source": opts.config_source, "problem": problem,
                  "friction_ga": dataclasses.asdict(opts.friction_config.for_fingers(opts.problem.fingers)),
                  "track": dataclasses.asdict(tracking)}
    summary = {
        "command": "jaxgrasp track",
        "recordings_count": len(per),
        "frames": sum(p["frames"] for p in per),
        "ok": sum(p["ok"] for p in per),
        "infeasible": sum(p["infeasible"] for p in per),
        "failed": sum(p["failed"] for p in per),
        "touches_border": sum(p["touches_border"] for p in per),
        "form_closure": sum(p["form_closure"] for p in per),
        "held": sum(p.get("held", 0) for p in per),
        "frames_this_run": frames,
        "frames_short": sum(p["frames_short"] for p in per),
        "fps": frames / busy if frames else None,
        "fps_including_compile": frames / max(stats["wall_seconds"], 1e-9) if frames else None,
        **stats,
        "config": config,
        "warm_start": opts.warm,
        "boundary_model": opts.boundary_model,
        "refine": None if opts.refine is None else dataclasses.asdict(opts.refine),
        "seed": opts.seed,
        "mm_per_px": opts.mm_per_px,
        "segment": dict(opts.segment),
        "window": opts.window,
        "min_points": opts.min_points,
        "resample_mm": opts.resample_mm,
        "recordings": per,
    }
    return summary


def print_report(summary: dict, out_dir) -> None:
    """The final lines of ``jaxgrasp track``: counts (ok, infeasible, failed) and frame
    rate on stdout, the kinds of infeasible and of failed frames on stderr."""
    n_rec = summary["recordings_count"]
    border = f", {summary['touches_border']} touching the border" if summary["touches_border"] else ""
    fps = f"; {summary['fps']:.1f} frames/s" if summary.get("fps") else ""
    where = (f"{summary['recordings'][0]['out']}{os.sep}" if n_rec == 1 else f"{Path(out_dir) / '<name>'}{os.sep} each")
    print(f"tracked {summary['frames']} frames of {n_rec} recording{'s' * (n_rec > 1)}: "
          f"{summary['ok']} ok, {summary['infeasible']} infeasible, {summary['failed']} failed{border}{fps}; "
          f"results in {where}, the summary over all in {Path(out_dir) / 'summary.json'}")
    for count, key, what in (("infeasible", "infeasible_kinds", "infeasible frames"),
                             ("failed", "failure_kinds", "failed frames")):
        if summary[count]:
            kinds: dict[str, int] = {}
            for p in summary["recordings"]:
                for k, v in p[key].items():
                    kinds[k] = kinds.get(k, 0) + v
            print(f"{what}: " + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())), file=sys.stderr)
