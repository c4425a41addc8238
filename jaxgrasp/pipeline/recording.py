"""One recording's part of a tracking run: its frames read and segmented, its records and
annotated frames written, and what an earlier run left (resume)."""
from __future__ import annotations

import contextlib
import math
import time
import warnings
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

from ..annotate import (VIDEO_NAMES, AnnotatedWriter, annotate_frame, frame_name, remove_frame_pngs, video_frame_count,
                        whole_png)
from ..atomic import remove_partials
from ..boundary import MAX_BUCKET
from ..problem import problem_of
from ..results import (OutputError, ResultsWarning, JsonlWriter, failed_record, grasp_record, iter_jsonl,
                       records_by_frame, summarize, write_csv, writing)
from ..vision import Frame, FrameBoundary, PolarityWatch, Recording, SegmentParams, frame_boundary, iter_recording
from .chunk import ChunkFrame, ChunkResult
from .identity import check_resumable, recording_identity, write_identity
from .options import PipelineWarning, TrackOptions

#: Frames whose grey image is unknown (unreadable) are drawn as this grey, in the
#: recording's frame size, or this size before any frame was read.
_PLACEHOLDER_GREY, _PLACEHOLDER_SHAPE = 128, (100, 100)
#: The outputs a fresh run (``--overwrite``) removes first.
_OUTPUT_FILES = ("grasps.jsonl", "grasps.csv", "summary.json", "input.json", *VIDEO_NAMES)


def clear_outputs(out: Path) -> None:
    """Remove a recording's earlier outputs (``--overwrite``), its annotated frames too."""
    with writing(out / "annotated"):
        remove_frame_pngs(out / "annotated")
    with contextlib.suppress(OSError):  # (not empty: other files of the user's stay)
        (out / "annotated").rmdir()
    for name in _OUTPUT_FILES:
        with writing(out / name), contextlib.suppress(FileNotFoundError):
            (out / name).unlink()
    remove_partials(out)


class RecordingRun:
    """One recording's part of a run: its frames, its writers, its resume state.

    Args:
      recording: the recording.
      out: its output folder (created).
      opts: the run's options.
    """

    def __init__(self, recording: Recording, out: Path, opts: TrackOptions):
        self.recording, self.out, self.opts = recording, out, opts
        with writing(out):
            out.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = out / "grasps.jsonl"
        self.finished: set[int] = set()
        self.missing_png: dict[int, dict] = {}  # finished frames whose PNG must be redrawn
        # the grasp a resumed run starts warm from: the last record with one, ok or
        # infeasible (the carry of an uninterrupted run holds either)
        self.last_ok_record: dict | None = None
        self.last_ok_gray: np.ndarray | None = None
        # the first frame with a grasp: segmented again on resume, it gives back the
        # recording's polarity (--object auto), which the earlier run fixed
        self.first_ok_frame: int | None = None
        identity = recording_identity(recording)
        if opts.resume:
            check_resumable(out, identity)
            remove_partials(out)
            if self.jsonl_path.exists():
                self.load_finished()
        else:
            clear_outputs(out)
        write_identity(out, identity)
        self.records_before = len(self.finished)
        with warnings.catch_warnings(), writing(self.jsonl_path):  # a cut truncated line is the frame redone now
            warnings.simplefilter("ignore", ResultsWarning)
            self.jsonl = JsonlWriter(self.jsonl_path, append=opts.resume)
        self.annotated = None
        if opts.annotate:
            with writing(out / "annotated"):
                # (a fresh run's old PNGs went with clear_outputs above)
                self.annotated = AnnotatedWriter(out, fps=opts.fps or recording.fps or 10.0, pngs=opts.pngs)
        self.frames = iter_recording(recording)
        # --object auto: the first object's polarity is the recording's, explained once
        self.polarity = PolarityWatch(recording.name, opts.segment.get("object", "auto"))
        self.done = False
        self.first_shape = None
        self.processed = 0
        self.output_error: OutputError | None = None  # the video could not be finished (close)

    # ----------------------------------------------------------------------- resume
    def load_finished(self) -> None:
        """Note the frames of an earlier run, those whose annotated frame must be drawn
        again (missing, or cut short by a kill), and its last grasp (of an ok or an
        infeasible record: a run that goes on carries either to the next frame)."""
        redraw_all = self.opts.annotate and not self.opts.pngs  # the video needs every frame drawn
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResultsWarning)
            for record in iter_jsonl(self.jsonl_path):
                n = int(record["frame"])
                if n in self.finished:
                    continue
                self.finished.add(n)
                if redraw_all or (self.opts.annotate and not whole_png(self.out / "annotated" / frame_name(n))):
                    self.missing_png[n] = record
                last = self.last_ok_record
                if (record.get("status") in ("ok", "infeasible") and record.get("indices") is not None
                        and (last is None or n > int(last["frame"]))):
                    self.last_ok_record = record
                if record.get("status") in ("ok", "infeasible") and (self.first_ok_frame is None
                                                                     or n < self.first_ok_frame):
                    self.first_ok_frame = n

    # ------------------------------------------------------------------ read, segment
    def read_chunk(self, n_frames: int, params: SegmentParams) -> list[ChunkFrame]:
        """Read and segment up to ``n_frames`` frames without a record.

        Args:
          n_frames: the most new frames to read.
          params: the segmentation settings.

        Returns:
          The chunk's frames in order, finished ones as "skip".
        """
        items: list[ChunkFrame] = []
        n_new = 0
        while not self.done and n_new < n_frames:
            frame = next(self.frames, None)
            if frame is None:
                self.done = True
                break
            if frame.number in self.finished:
                items.append(self._pass_over(frame, params))
                continue
            boundary, reason, seconds = self.segment(frame, params)
            n_new += 1
            kind = "ok" if boundary is not None and boundary.ok else "failed"
            items.append(ChunkFrame(kind, frame, frame.number, boundary, reason, seconds))
        return items

    def _pass_over(self, frame: Frame, params: SegmentParams) -> ChunkFrame:
        """A frame an earlier run finished: its size, its image when the resumed grasp was
        found on it, the recording's polarity from its first frame with a grasp, and the
        frame itself when its PNG must be redrawn."""
        if self.first_shape is None and frame.gray is not None:
            self.first_shape = frame.gray.shape
        if frame.number == self.first_ok_frame and frame.gray is not None and self.polarity.polarity is None:
            info = segment_gray(frame.gray, self.opts, params, index=frame.number).segment_info
            if info is not None:
                self.polarity.check(info, frame.number)
        last = self.last_ok_record
        if last is not None and frame.number == int(last["frame"]) and frame.gray is not None:
            self.last_ok_gray = frame.gray
        keep = frame if frame.number in self.missing_png else None
        return ChunkFrame("skip", keep, frame.number, None, "", 0.0)

    def segment(self, frame: Frame, params: SegmentParams) -> tuple[FrameBoundary | None, str, float]:
        """One read frame -> (FrameBoundary or None, the reason it failed or "", seconds)."""
        t0 = time.perf_counter()
        if frame.gray is None:
            return None, frame.error, time.perf_counter() - t0
        gray = frame.gray
        if self.first_shape is None:
            self.first_shape = gray.shape
        elif gray.shape != self.first_shape:
            h0, w0 = self.first_shape
            return None, (f"frame size differs: {gray.shape[1]}x{gray.shape[0]} (width x height), the recording's "
                          f"first frame is {w0}x{h0}"), time.perf_counter() - t0
        boundary = segment_gray(gray, self.opts, params, index=frame.number)
        changed = self.polarity.check(boundary.segment_info, frame.number) if boundary.segment_info is not None else ""
        if changed:  # the other polarity than the recording's: one of the two frames took the background
            boundary = boundary._replace(status="failed", reason=changed, boundary=None)
        return boundary, ("" if boundary.ok else boundary.reason), time.perf_counter() - t0

    # ------------------------------------------------------------------------- write
    def write_chunk(self, items: list[ChunkFrame], result: ChunkResult | None, si: int,
                    on_record: Callable[[dict, Any], None] | None) -> tuple[int, int, int]:
        """Write the records of a chunk's frames, in order.

        Args:
          items: the chunk's frames (:meth:`read_chunk`).
          result: the track step's answer (None when no frame of any recording was ok).
          si: this recording's index in the run.
          on_record: called as ``on_record(record, frame_boundary_or_None)`` after each.

        Returns:
          (frames with a grasp, ok or infeasible; frames failed; of the first, the infeasible).
        """
        n_ok = n_failed = n_infeasible = 0
        for item in items:
            if item.kind == "skip":
                self._redraw_finished(item)
            elif item.kind == "failed":
                self._emit(self._failed_record(item), item.boundary, item.frame.gray, on_record)
                n_failed += 1
            else:
                record = self._grasp_record(item, result, si, n_ok)
                self._emit(record, item.boundary, item.frame.gray, on_record)
                n_ok += 1
                n_infeasible += record["status"] == "infeasible"
        self.processed += n_ok + n_failed
        return n_ok, n_failed, n_infeasible

    def _failed_record(self, item: ChunkFrame) -> dict:
        fb, gray = item.boundary, item.frame.gray
        problem = self.opts.grasp_problem
        return failed_record(
            item.number, item.reason or "failed", seconds=item.seconds,
            image_shape=None if gray is None else gray.shape,
            touches_border=bool(fb.touches_border) if fb is not None else False,
            points=len(fb.contour_px) if fb is not None and len(fb.contour_px) else None,
            source=item.frame.source, notes=fb.notes if fb is not None else (),
            fingers=problem.fingers, friction=problem.friction)

    def _grasp_record(self, item: ChunkFrame, result: ChunkResult, si: int, t: int) -> dict:
        """The record of the recording's t-th ok frame of the chunk (scan step t)."""
        tracked = result.tracked
        grasp = jax.tree_util.tree_map(lambda x: x[si, t], tracked.grasp)
        seconds_ga = float(result.frame_seconds[si, t])
        if result.previous is None:
            had_previous = t > 0 or bool(result.had_grasp[si])
            warm = self.opts.warm and had_previous
        else:
            had_previous, warm = bool(result.previous[si, t]), bool(result.warm[si, t])
        had_previous = had_previous and int(np.min(grasp.indices)) >= 0  # (no contacts: no travel)
        fb = item.boundary
        return grasp_record(
            item.number, grasp, image_shape=fb.image_shape, mm_per_px=self.opts.mm_per_px,
            seconds=item.seconds + seconds_ga, seconds_vision=item.seconds, seconds_ga=seconds_ga,
            points=int(fb.boundary.count), touches_border=fb.touches_border,
            travel_mm=float(tracked.total_travel[si, t]) if had_previous else None,
            warm=warm, retried=bool(tracked.retried[si, t]), source=item.frame.source, notes=fb.notes,
            solver=result.solver[si], certificate=None if result.certificates is None else result.certificates[si][t],
            graspable=int(np.sum(np.asarray(fb.boundary.graspable)[:int(fb.boundary.count)])),
            closure=closure_terms(self.opts.grasp_problem), objective=self.opts.grasp_problem.objective,
            friction=self.opts.grasp_problem.friction)

    def _emit(self, record: dict, fb: FrameBoundary | None, gray: np.ndarray | None,
              on_record: Callable[[dict, Any], None] | None) -> None:
        # the annotated frame first: a kill between the two leaves a frame without a
        # record, which the next run redoes, never a record whose frame is missing
        if self.annotated is not None:
            if gray is None:  # an unreadable frame: a placeholder keeps the video in step
                gray = np.full(self.first_shape or _PLACEHOLDER_SHAPE, _PLACEHOLDER_GREY, np.uint8)
            image = annotate_frame(gray, record, contour_px=None if fb is None else fb.contour_px,
                                   scale=self.opts.scale, mm_per_px=self.opts.mm_per_px)
            self._write_annotated(record["frame"], image)
        self.jsonl.write(record)
        if on_record is not None:
            on_record(record, fb)

    def _write_annotated(self, frame: int, image: np.ndarray, *, png: bool | None = None) -> None:
        with writing(self.annotated.png_path(frame)):
            self.annotated.write(frame, image, png=png)

    def _redraw_finished(self, item: ChunkFrame) -> None:
        """A frame finished by an earlier run: its PNG goes into the video, or, when it is
        missing or cut short, the frame is drawn again from its record."""
        if self.annotated is None:
            return
        record = self.missing_png.pop(item.number, None)
        if record is None:
            if self.annotated.video and not self.annotated.rewrite_png(item.number):
                warnings.warn(f"{self.annotated.png_path(item.number)} is unreadable: frame {item.number} is left "
                              "out of the video", PipelineWarning, stacklevel=3)
            return
        gray = item.frame.gray if item.frame is not None else None
        if gray is None:
            gray = np.full(self.first_shape or _PLACEHOLDER_SHAPE, _PLACEHOLDER_GREY, np.uint8)
        self._write_annotated(item.number, annotate_frame(gray, record, scale=self.opts.scale,
                                                          mm_per_px=self.opts.mm_per_px))

    # ------------------------------------------------------------------------ finish
    def close(self) -> dict:
        """The finish step of one recording: close its writers, and write its grasps.csv and
        its summary from the records on disk (one record per frame, in frame order), so the
        JSONL, the CSV and the summary always agree. A video that could not be finished is
        kept in :attr:`output_error` (``finish`` raises it after every summary is written).

        Returns:
          This recording's summary.
        """
        self.jsonl.close()
        video = None
        try:
            with writing(self.out / "annotated.mp4"):
                video = self.annotated.close() if self.annotated is not None else None
        except OutputError as err:  # the records, the CSV and the summary are still written; raised after
            self.output_error = err
            video = {"video": None, "codec": None, "note": str(err), "frames": 0}
        if video is not None and video["video"] is None:  # nothing drawn now: the earlier run's video stands
            video = _existing_video(self.out) or video
        records = records_by_frame(self.jsonl_path)
        write_csv(records, self.out / "grasps.csv")
        opts, rec = self.opts, self.recording
        return summarize(
            records, name=rec.name, input=rec.path, kind=rec.kind, out=str(self.out),
            frames_this_run=self.processed, frames_resumed=self.records_before,
            frames_expected=rec.n_frames, frames_read=self.frames.frames_read, frames_short=self.frames.shortfall,
            files={"jsonl": "grasps.jsonl", "csv": "grasps.csv",
                   "annotated": "annotated/" if (opts.annotate and opts.pngs) else None,
                   "video": None if not video or not video["video"] else Path(video["video"]).name},
            video=video)


def _existing_video(out: Path) -> dict | None:
    for name in VIDEO_NAMES:
        if (out / name).exists():
            return {"video": str(out / name), "codec": None, "note": "", "frames": video_frame_count(out / name)}
    return None


def closure_terms(config) -> str:
    """What the config's (or a problem's) feasibility calls closure (``GraspProblem.closure_terms``
    of its problem), in the words of an infeasible record's reason.

    >>> from jaxgrasp.ga.config import GAConfig
    >>> closure_terms(GAConfig()), closure_terms(GAConfig.paper().replace(min_separation_mm=4))
    ('robust form closure', 'form closure with contacts at least 4 mm apart')
    """
    return problem_of("closure_terms", config).closure_terms()


def segment_gray(gray: np.ndarray, opts: TrackOptions, params: SegmentParams, *, index: int) -> FrameBoundary:
    """The FrameBoundary of one grey frame with the run's vision options; a boundary of more
    than MAX_BUCKET points fails with advice the command line can follow (``--resample-mm``)."""
    fb = frame_boundary(gray, index=index, mm_per_px=opts.mm_per_px, window=opts.window,
                        min_points=opts.min_points, resample_mm=opts.resample_mm, max_bucket=_NO_LIMIT,
                        params=params, model=opts.boundary_model)
    if fb.ok and int(fb.boundary.count) > MAX_BUCKET:
        return fb._replace(status="failed", reason=_too_many_points(fb.boundary, opts.resample_mm), boundary=None)
    return fb


#: (the library's own limit is a caller's to raise; the tracker's is MAX_BUCKET, checked above)
_NO_LIMIT = 1 << 30


def _too_many_points(boundary, resample_mm: float | None) -> str:
    """Why a boundary is too long to track, and the ``--resample-mm`` that fits it."""
    n = int(boundary.count)
    pts = np.asarray(boundary.points)[:n]
    need = float(np.sum(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1))) / (0.95 * MAX_BUCKET)
    digit = 10.0 ** (math.floor(math.log10(need)) - 1)  # two digits, rounded up: the spacing fits
    spacing = math.ceil(need / digit) * digit
    now = f" (now {resample_mm:g} mm)" if resample_mm else ""
    return (f"too many boundary points: {n}, more than the {MAX_BUCKET} a frame may have; resample the boundary "
            f"with --resample-mm {spacing:g}{now} or more (mm between points), or track smaller frames")
