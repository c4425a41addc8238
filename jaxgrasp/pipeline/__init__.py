"""A tracking run: recordings -> grasp records, annotated frames, CSV and summaries.

    options     TrackOptions (the command's options)
    chunk       what passes between the steps of a chunk
    recording   one recording's part of a run: read, segment, write, resume state
    tracker     the track step: one compiled call a bucket per chunk, buckets and carries kept
    run         run_tracking (the steps in order) and the finish step (summaries)
    identity    what a run's outputs belong to: input.json, checked by --resume
    interrupts  SIGINT and SIGTERM as a request to stop at the next safe point

The steps, chunk by chunk, all recordings together (S of them)::

    read      up to ``chunk`` new frames of every recording (RecordingRun.read_chunk);
              frames an earlier run finished are passed over (resume)
    segment   every frame -> a FrameBoundary (vision), or the reason it has none
    track     one ``regrasp.track`` call for each bucket, over the ok boundaries of the
              recordings padded to it (ChunkTracker.track: each recording on its own
              bucket; vmap over recordings, lax.scan over frames); failed frames are
              left out of the scan and shorter recordings padded with ``lengths``; the
              carries pass to the next chunk
    write     one record per frame, flushed at once, after its annotated frame
              (RecordingRun.write_chunk); every rewritten file is written to a temporary
              name and renamed (``jaxgrasp.atomic``), so a kill leaves old or new files
    resume    ``--resume``: the inputs are checked against input.json, finished records
              are kept, annotated frames missing or cut short are drawn again, and
              tracking starts warm from the last recorded grasp
              (RecordingRun.load_finished, ChunkTracker.seed_resumed)
    finish    grasps.csv and summary.json per recording and over all, from the records
              on disk, so the JSONL, the CSV and the summaries agree (finish)

so memory stays bounded on long videos. Per-frame time (``seconds``): the frame's
segmentation time, measured, plus its share of its chunk's GA time: one compiled call
runs a whole chunk of a bucket's recordings, and its time is split over their frames by
their generations, so the frames' seconds add up to the call's. With ``chunk=1`` and one recording every
frame is its own call and its GA time is measured directly.
"""
from __future__ import annotations

from ..lazy import lazy_attributes

#: The public names and the submodule each lives in, imported on first use (the
#: command's ``pipeline.interrupts`` starts neither JAX nor OpenCV).
_EXPORTS = {
    **dict.fromkeys(["ChunkFrame", "ChunkResult"], "chunk"),
    "ResumeError": "identity",
    "Interrupted": "interrupts",
    **dict.fromkeys(["PipelineWarning", "TrackOptions"], "options"),
    **dict.fromkeys(["RecordingRun", "segment_gray"], "recording"),
    **dict.fromkeys(["finish", "print_report", "run_tracking"], "run"),
    "ChunkTracker": "tracker",
}

__all__ = ["PipelineWarning", "ResumeError", "Interrupted", "TrackOptions", "ChunkFrame", "RecordingRun", "segment_gray",
           "ChunkResult", "ChunkTracker", "run_tracking", "finish", "print_report"]

__getattr__, __dir__ = lazy_attributes(__name__, globals(), _EXPORTS)
