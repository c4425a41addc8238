"""A tracking run: recordings -> grasp records, annotated frames, CSV and summaries.

    options     TrackOptions (the command's options)
    chunk       what passes between the steps of a chunk
    recording   one recording's part of a run: read, segment, write, resume state
    tracker     the track step: one compiled call per chunk, bucket and carry kept
    run         run_tracking (the steps in order) and the finish step (summaries)

The steps, chunk by chunk, all recordings together (S of them)::

    read      up to ``chunk`` new frames of every recording (RecordingRun.read_chunk);
              frames an earlier run finished are passed over (resume)
    segment   every frame -> a FrameBoundary (vision), or the reason it has none
    track     one ``regrasp.track`` call over the ok boundaries of all recordings
              (ChunkTracker.track: vmap over recordings, lax.scan over frames); failed
              frames are left out of the scan and shorter recordings padded with
              ``lengths``; the carry passes to the next chunk
    write     one record per frame, flushed at once, and its annotated frame
              (RecordingRun.write_chunk)
    resume    ``--resume``: finished records are kept and counted, and tracking starts
              warm from the last recorded grasp (RecordingRun.load_finished,
              ChunkTracker.seed_resumed)
    finish    grasps.csv and summary.json per recording and over all (finish)

so memory stays bounded on long videos. Per-frame time (``seconds``): the frame's
segmentation time, measured, plus its share of its chunk's GA time: one compiled call
runs a whole chunk, and the time of scan step t is split by the most generations any
recording ran at that step (the step's latency). With ``chunk=1`` every frame is its own
call and its GA time is measured directly.
"""
from .chunk import ChunkFrame, ChunkResult
from .options import PipelineWarning, TrackOptions
from .recording import RecordingRun, segment_gray
from .run import finish, print_report, run_tracking
from .tracker import ChunkTracker

__all__ = ["PipelineWarning", "TrackOptions", "ChunkFrame", "RecordingRun", "segment_gray",
           "ChunkResult", "ChunkTracker", "run_tracking", "finish", "print_report"]
