"""One recording's part of a tracking run: its frames read and segmented, its records and
annotated frames written, and what an earlier run left (resume)."""
from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

from ..annotate import AnnotatedWriter, annotate_frame, frame_name
from ..boundary import MAX_BUCKET
from ..results import (ResultsWarning, SummaryAccumulator, JsonlWriter, failed_record, grasp_record, iter_jsonl,
                       read_jsonl, write_csv)
from ..vision import Frame, FrameBoundary, Recording, SegmentParams, frame_boundary, iter_recording
from .chunk import ChunkFrame, ChunkResult
from .options import TrackOptions

#: Frames whose grey image is unknown (unreadable) are drawn as this grey, in the
#: recording's frame size, or this size before any frame was read.
_PLACEHOLDER_GREY, _PLACEHOLDER_SHAPE = 128, (100, 100)


class RecordingRun:
    """One recording's part of a run: its frames, its writers, its resume state.

    Args:
      recording: the recording.
      out: its output folder (created).
      opts: the run's options.
    """

    def __init__(self, recording: Recording, out: Path, opts: TrackOptions):
        self.recording, self.out, self.opts = recording, out, opts
        out.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = out / "grasps.jsonl"
        self.summary = SummaryAccumulator()
        self.finished: set[int] = set()
        self.missing_png: dict[int, dict] = {}  # finished frames whose PNG must be redrawn
        self.last_ok_record: dict | None = None  # the grasp a resumed run starts warm from
        self.last_ok_gray: np.ndarray | None = None
        if opts.resume and self.jsonl_path.exists():
            self.load_finished()
        self.records_before = len(self.finished)
        with warnings.catch_warnings():  # a cut truncated line is the frame redone now
            warnings.simplefilter("ignore", ResultsWarning)
            self.jsonl = JsonlWriter(self.jsonl_path, append=opts.resume)
        self.annotated = None
        if opts.annotate:
            self.annotated = AnnotatedWriter(out, fps=opts.fps or recording.fps or 10.0, pngs=opts.pngs,
                                             clear=not opts.resume)
        self.frames = iter_recording(recording)
        self.done = False
        self.first_shape = None
        self.processed = 0
        self.in_order = True
        self.last_written = -1

    # ----------------------------------------------------------------------- resume
    def load_finished(self) -> None:
        """Count the records of an earlier run and remember its last grasp."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResultsWarning)
            for record in iter_jsonl(self.jsonl_path):
                n = int(record["frame"])
                if n in self.finished:
                    continue
                self.finished.add(n)
                self.summary.add(record)
                if self.opts.annotate and self.opts.pngs and not (self.out / "annotated" / frame_name(n)).exists():
                    self.missing_png[n] = record
                last = self.last_ok_record
                if (record.get("status") == "ok" and record.get("indices") is not None
                        and (last is None or n > int(last["frame"]))):
                    self.last_ok_record = record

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
                items.append(self._pass_over(frame))
                continue
            boundary, reason, seconds = self.segment(frame, params)
            n_new += 1
            kind = "ok" if boundary is not None and boundary.ok else "failed"
            items.append(ChunkFrame(kind, frame, frame.number, boundary, reason, seconds))
        return items

    def _pass_over(self, frame: Frame) -> ChunkFrame:
        """A frame an earlier run finished: its size, its image when the resumed grasp was
        found on it, and the frame itself when its PNG must be redrawn."""
        if self.first_shape is None and frame.gray is not None:
            self.first_shape = frame.gray.shape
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
        return boundary, ("" if boundary.ok else boundary.reason), time.perf_counter() - t0

    # ------------------------------------------------------------------------- write
    def write_chunk(self, items: list[ChunkFrame], result: ChunkResult | None, si: int,
                    on_record: Callable[[dict, Any], None] | None) -> tuple[int, int]:
        """Write the records of a chunk's frames, in order.

        Args:
          items: the chunk's frames (:meth:`read_chunk`).
          result: the track step's answer (None when no frame of any recording was ok).
          si: this recording's index in the run.
          on_record: called as ``on_record(record, frame_boundary_or_None)`` after each.

        Returns:
          (frames ok, frames failed).
        """
        n_ok = n_failed = 0
        for item in items:
            if item.kind == "skip":
                self._redraw_finished(item)
            elif item.kind == "failed":
                self._emit(self._failed_record(item), item.boundary, item.frame.gray, on_record)
                n_failed += 1
            else:
                self._emit(self._grasp_record(item, result, si, n_ok), item.boundary, item.frame.gray, on_record)
                n_ok += 1
        self.processed += n_ok + n_failed
        return n_ok, n_failed

    def _failed_record(self, item: ChunkFrame) -> dict:
        fb, gray = item.boundary, item.frame.gray
        return failed_record(
            item.number, item.reason or "failed", seconds=item.seconds,
            image_shape=None if gray is None else gray.shape,
            touches_border=bool(fb.touches_border) if fb is not None else False,
            points=len(fb.contour_px) if fb is not None and len(fb.contour_px) else None,
            source=item.frame.source, notes=fb.notes if fb is not None else ())

    def _grasp_record(self, item: ChunkFrame, result: ChunkResult, si: int, t: int) -> dict:
        """The record of the recording's t-th ok frame of the chunk (scan step t)."""
        tracked = result.tracked
        grasp = jax.tree_util.tree_map(lambda x: x[si, t], tracked.grasp)
        seconds_ga = float(result.step_seconds[t])
        had_previous = t > 0 or bool(result.had_grasp[si])
        warm = self.opts.warm and (t > 0 or (bool(result.had_grasp[si]) and not result.cold_first))
        fb = item.boundary
        return grasp_record(
            item.number, grasp, image_shape=fb.image_shape, mm_per_px=self.opts.mm_per_px,
            seconds=item.seconds + seconds_ga, seconds_vision=item.seconds, seconds_ga=seconds_ga,
            points=int(fb.boundary.count), touches_border=fb.touches_border,
            travel_mm=float(tracked.total_travel[si, t]) if had_previous else None,
            warm=warm, retried=bool(tracked.retried[si, t]), source=item.frame.source, notes=fb.notes)

    def _emit(self, record: dict, fb: FrameBoundary | None, gray: np.ndarray | None,
              on_record: Callable[[dict, Any], None] | None) -> None:
        self.jsonl.write(record)
        self.summary.add(record)
        if record["frame"] < self.last_written:
            self.in_order = False
        self.last_written = record["frame"]
        if self.annotated is not None:
            if gray is None:  # an unreadable frame: a placeholder keeps the video in step
                gray = np.full(self.first_shape or _PLACEHOLDER_SHAPE, _PLACEHOLDER_GREY, np.uint8)
            image = annotate_frame(gray, record, contour_px=None if fb is None else fb.contour_px,
                                   scale=self.opts.scale, mm_per_px=self.opts.mm_per_px)
            self.annotated.write(record["frame"], image)
        if on_record is not None:
            on_record(record, fb)

    def _redraw_finished(self, item: ChunkFrame) -> None:
        """A frame finished by an earlier run: its PNG (or a re-drawn one) goes into the video."""
        if self.annotated is None or not self.annotated.video:
            return
        if self.annotated.rewrite_png(item.number):
            return
        record = self.missing_png.pop(item.number, None)
        if record is not None and item.frame is not None and item.frame.gray is not None:
            self.annotated.write(item.number, annotate_frame(item.frame.gray, record))

    # ------------------------------------------------------------------------ finish
    def close(self) -> dict:
        """The finish step of one recording: close its writers and write its grasps.csv
        (records in frame order).

        Returns:
          This recording's summary.
        """
        self.jsonl.close()
        video = self.annotated.close() if self.annotated is not None else None
        records = iter_jsonl(self.jsonl_path)
        if not self.in_order or self.records_before:
            records = iter(sorted(read_jsonl(self.jsonl_path), key=lambda r: int(r["frame"])))
        write_csv(records, self.out / "grasps.csv")
        opts, rec = self.opts, self.recording
        return self.summary.summary(
            name=rec.name, input=rec.path, kind=rec.kind, out=str(self.out),
            frames_this_run=self.processed, frames_resumed=self.records_before,
            files={"jsonl": "grasps.jsonl", "csv": "grasps.csv",
                   "annotated": "annotated/" if (opts.annotate and opts.pngs) else None,
                   "video": None if not video or not video["video"] else Path(video["video"]).name},
            video=video)


def segment_gray(gray: np.ndarray, opts: TrackOptions, params: SegmentParams, *, index: int) -> FrameBoundary:
    """The FrameBoundary of one grey frame with the run's vision options."""
    return frame_boundary(gray, index=index, mm_per_px=opts.mm_per_px, window=opts.window,
                          min_points=opts.min_points, resample_mm=opts.resample_mm, max_bucket=MAX_BUCKET,
                          params=params, model=opts.boundary_model)
