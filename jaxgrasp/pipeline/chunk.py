"""What passes between the steps of a chunk: the frames read and segmented, and the track
step's answer."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..regrasp import TrackResult
from ..vision import Frame, FrameBoundary


class ChunkFrame(NamedTuple):
    """One frame of a chunk after the read and segment steps.

    Fields:
      kind: "ok" (to track), "failed" (recorded with ``reason``) or "skip" (finished by an
        earlier run).
      frame: the frame as read (for "skip": only when its annotated PNG must be redrawn).
      number: its frame number.
      boundary: its FrameBoundary (None when it was not segmented).
      reason: why it failed ("" otherwise).
      seconds: its segmentation time.
    """

    kind: str
    frame: Frame | None
    number: int
    boundary: FrameBoundary | None
    reason: str
    seconds: float


class ChunkResult(NamedTuple):
    """The track step's answer for one chunk.

    Fields:
      tracked: the ``TrackResult`` with numpy fields (leading axes (S, T)), without carry.
      frame_seconds: (S, T) the GA time of each frame: its share of the call, by its
        generations among all the frames of the call.
      had_grasp: (S,) whether each recording's carry held a grasp before the chunk (its
        frame 0 was warm when it did, with warm starts on).
      solver: per recording, ``"ga"`` or ``"exact"`` (its frames were proved).
      certificates: where some were proved, ``[s][t]`` each frame's
        ``certified.Certificate`` (None for frames the GA planned); else None.
      previous: (S, T) whether each frame had a previous grasp to travel from, and
      warm: (S, T) whether it started from it; None: the four-finger rule (every frame after
        the first of a recording, or the first when ``had_grasp``; warm with warm starts on).
        The frictional track step sets both: a frame without contacts leaves the grasp
        before it, and a proof takes no warm start.
    """

    tracked: TrackResult
    frame_seconds: np.ndarray
    had_grasp: np.ndarray
    solver: list
    certificates: list | None = None
    previous: np.ndarray | None = None
    warm: np.ndarray | None = None
