"""Is the region found an object? The checks that tell a piece of the background from an object.

Thresholding always finds *a* region. It is not an object when it

* fills most of the frame (``max_fill``),
* has most of its outline on the frame's edge (``max_border_share``): what is in view is
  mostly the frame's edge, not the object's,
* is one piece of a larger area of its polarity that reaches the frame's edge elsewhere too,
  broken into many stretches there (``min_edge_share``: of the frame's edge pixels of its
  polarity, the share that are its own; ``max_edge_runs``: how many separate stretches of
  its polarity the edge holds): a background of mixed brightness (the DAVIS swan's stone
  wall and leaves), where no single region is the object (two objects cut off by the
  frame hold few stretches, and are objects),
* or, over a recording segmented with ``object="auto"``, has the other polarity than the
  recording's first object (:class:`PolarityWatch`).

Such a frame fails with a reason whose kind is ``"not an object"``. The thresholds are set
from measurements on real sequences that show a proper object and on the DAVIS swan JPEGs
(``experiments/segmentation_checks.py``, docs/performance.md "Segmentation checks").
"""
from __future__ import annotations

import warnings
from typing import NamedTuple

import cv2
import numpy as np

from .errors import VisionWarning

__all__ = ["AUTO_SURE", "MAX_BORDER_SHARE", "MAX_EDGE_RUNS", "MAX_FILL", "MIN_EDGE_SHARE", "NOT_AN_OBJECT", "PolarityWatch",
           "RegionStats", "edge_ring", "explain_auto", "not_an_object", "region_stats"]

#: The kind (``summary.failure_kind``) of every reason these checks give.
NOT_AN_OBJECT = "not an object"
#: The most of a region's outline that may lie on the frame's edge (measured: at most 0.36
#: on the proper sequences, a cell cut off by the frame, 0.47 on MPEG-7's silhouettes; an
#: object over a whole side and up two others has 0.65).
MAX_BORDER_SHARE = 0.75
#: The most of the frame a region may fill (measured: at most 0.50 on the proper sequences,
#: 0.82 on MPEG-7's tightly cropped silhouettes: a disc inscribed in its frame fills 0.785).
MAX_FILL = 0.9
#: The least share of its polarity's pixels on the frame's edge that a region touching the
#: edge must hold itself, when that polarity is broken into more than MAX_EDGE_RUNS stretches
#: there (measured: at least 0.98 on the proper sequences but for one MPEG-7 silhouette,
#: 0.67 with 3 stretches; at most 0.51 on the DAVIS swan JPEGs, and 0.51 too for two
#: objects cut off at opposite edges, which hold 2 stretches).
MIN_EDGE_SHARE = 0.75
#: The most separate stretches of a region's polarity along the frame's edge before a region
#: holding under MIN_EDGE_SHARE of them is a piece of the background (measured: at most 8 on
#: the proper sequences and silhouettes, a dancer's feet and hands, at least 21 on the DAVIS
#: swan JPEGs).
MAX_EDGE_RUNS = 14
#: ``object="auto"`` calls its choice uncertain when less of the frame's edge than this is
#: on the background's side of the threshold.
AUTO_SURE = 0.9


def edge_ring(image: np.ndarray) -> np.ndarray:
    """The pixels of the frame's outermost ring in order around it (top row left to right,
    right column down, bottom row right to left, left column up), each once.

    >>> edge_ring(np.arange(9).reshape(3, 3)).tolist()
    [0, 1, 2, 5, 8, 7, 6, 3]
    """
    if image.shape[0] < 2 or image.shape[1] < 2:
        return image.reshape(-1)
    return np.concatenate([image[0, :], image[1:, -1], image[-1, -2::-1], image[-2:0:-1, 0]])


class RegionStats(NamedTuple):
    """What the checks measure of a region.

    Fields:
      border_share: of the region's outer outline pixels, the share on the frame's edge.
      fill: the region's area (holes filled) over the frame's.
      edge_share: of the frame's edge pixels of the region's polarity, the share that are
        the region's own (1 when the region does not touch the edge or nothing of its
        polarity is there).
      touches: the region reaches the frame's edge.
      edge_runs: the separate stretches of the region's polarity along the frame's edge.
    """

    border_share: float
    fill: float
    edge_share: float
    touches: bool
    edge_runs: int = 0


def region_stats(region: np.ndarray, polarity_pixels: np.ndarray, outline_px: np.ndarray) -> RegionStats:
    """Measure a region for :func:`not_an_object`.

    Args:
      region: the region with its holes filled, uint8 0/255 (H, W).
      polarity_pixels: every pixel of the region's polarity after the clean-up, uint8 0/255.
      outline_px: the region's outer outline, (N, 2) or (N, 1, 2) (column, row) pixels.

    Returns:
      A :class:`RegionStats`.
    """
    h, w = region.shape
    px = np.asarray(outline_px).reshape(-1, 2)
    col, row = px[:, 0], px[:, 1]
    on_edge = (col == 0) | (row == 0) | (col == w - 1) | (row == h - 1)
    border_share = float(np.mean(on_edge)) if len(px) else 0.0
    fill = cv2.countNonZero(region) / float(h * w)
    mine, theirs = edge_ring(region) > 0, edge_ring(polarity_pixels) > 0
    touches = bool(mine.any())
    edge_share = float(np.sum(mine & theirs) / np.sum(theirs)) if touches and theirs.any() else 1.0
    ring = edge_ring(polarity_pixels) > 0
    runs = int(np.sum(ring & ~np.roll(ring, 1))) or int(ring.all())  # (the whole ring: one stretch)
    return RegionStats(border_share, fill, edge_share, touches, runs)


def _other(polarity: str) -> str:
    return "light" if polarity == "dark" else "dark"


def not_an_object(stats: RegionStats, polarity: str, *, max_fill: float = MAX_FILL,
                  max_border_share: float = MAX_BORDER_SHARE, min_edge_share: float = MIN_EDGE_SHARE,
                  max_edge_runs: int = MAX_EDGE_RUNS) -> str:
    """Why a region is not an object, in the user's terms ("" when it may be one).

    Args:
      stats: the region's :class:`RegionStats`.
      polarity: its polarity, ``"dark"`` or ``"light"``.
      max_fill, max_border_share, min_edge_share, max_edge_runs: the thresholds (the
        module's constants by default).

    Returns:
      A reason starting ``"not an object:"``, or "".

    >>> not_an_object(RegionStats(0.1, 0.95, 1.0, True, 1), "dark")[:60]
    'not an object: the dark region found fills 95% of the frame '
    >>> not_an_object(RegionStats(0.1, 0.2, 0.3, True, 2), "dark")  # two objects cut off by the frame
    ''
    """
    other = _other(polarity)
    if stats.fill > max_fill:
        return (f"{NOT_AN_OBJECT}: the {polarity} region found fills {stats.fill:.0%} of the frame (more than "
                f"{max_fill:.0%}): the background, not an object; try --object {other}, or frame the object "
                "with background around it")
    if stats.border_share > max_border_share:
        return (f"{NOT_AN_OBJECT}: {stats.border_share:.0%} of the {polarity} region's outline is the frame's edge "
                f"(more than {max_border_share:.0%}): the background or an object mostly out of view; "
                "move the camera so the object is in view, or try --object " + other)
    if stats.touches and stats.edge_share < min_edge_share and stats.edge_runs > max_edge_runs:
        return (f"{NOT_AN_OBJECT}: the {polarity} region found is one piece of a {polarity} area that reaches the "
                f"frame's edge in {stats.edge_runs} places (it holds {stats.edge_share:.0%} of the {polarity} pixels "
                f"there, less than {min_edge_share:.0%}): a background of mixed brightness with no single object to "
                f"grasp; try --object {other}, or a plain background")
    return ""


class PolarityWatch:
    """The polarity of one recording segmented with ``object="auto"``: the choice is
    explained once, at the recording's first frame (a :class:`VisionWarning`); the first
    object found fixes the recording's polarity, and a later frame whose object has the
    other one is not an object (one of the two frames took the background).

    Args:
      name: the recording's name, for the messages.
      asked: the polarity asked for (``SegmentParams.object``); only ``"auto"`` is watched.

    >>> from jaxgrasp.vision.segmentation import SegmentInfo
    >>> w = PolarityWatch("rec", "auto")
    >>> dark = SegmentInfo(100.0, "dark", 50.0, (10,), "", 100.0, 0.97)
    >>> with warnings.catch_warnings(record=True): w.check(dark, 0)
    ''
    >>> w.check(dark._replace(object="light"), 1)[:45]
    'not an object: frame 1 finds a light object, '
    """

    def __init__(self, name: str, asked: str):
        self.name, self.asked = name, asked
        self.explained = False
        self.polarity: str | None = None
        self.first_frame: int | None = None

    def check(self, info, frame: int) -> str:
        """Check one frame's segmentation (a ``SegmentInfo``); explain the first choice.

        Args:
          info: the frame's ``SegmentInfo``.
          frame: the frame's number, for the messages.

        Returns:
          A reason starting ``"not an object:"`` when the polarity changed, else "".
        """
        if self.asked != "auto":
            return ""
        if not self.explained:
            self.explained = True
            warnings.warn(f"{self.name}: {explain_auto(info)}", VisionWarning, stacklevel=2)
        if not info.found:
            return ""
        if self.polarity is None:
            self.polarity, self.first_frame = info.object, frame
            return ""
        if info.object == self.polarity:
            return ""
        return (f"{NOT_AN_OBJECT}: frame {frame} finds a {info.object} object, the recording a {self.polarity} one "
                f"(from frame {self.first_frame}): the polarity changed, so one of the two is the background; "
                f"pass --object {self.polarity} (or --object {info.object}) to fix it")


def explain_auto(info) -> str:
    """Why ``object="auto"`` chose its polarity, from a ``SegmentInfo``: the share of the
    frame's edge on the background's side of the threshold (the background is what touches
    the edge), and a doubt when that share is under 90%.

    >>> from jaxgrasp.vision.segmentation import SegmentInfo
    >>> print(explain_auto(SegmentInfo(107.0, "dark", 90.0, (5,), "", 107.0, 0.97)))
    --object auto chose a dark object on a light background: 97% of the frame's edge is lighter than the threshold 107, and the background is what touches the edge (--object dark or --object light sets it)
    """
    background = "lighter" if info.object == "dark" else "darker"
    level = "" if not np.isfinite(info.threshold) else f" than the threshold {info.threshold:.0f}"
    doubt = ("; a mixed edge, so the choice is uncertain" if info.edge_background < AUTO_SURE else "")
    return (f"--object auto chose a {info.object} object on a {_other(info.object)} background: "
            f"{info.edge_background:.0%} of the frame's edge is {background}{level}, and the background is what "
            f"touches the edge{doubt} (--object dark or --object light sets it)")
