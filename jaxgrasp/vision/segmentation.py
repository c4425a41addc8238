"""Segmentation: one grey frame -> the mask of its object (the largest dark or light blob).

Threshold (Otsu, fixed or adaptive), morphological clean-up, the largest 8-connected
component with its holes filled, a check that it is not the background (which is what
touches the frame's edge: the polarity, ``"auto"`` by default, is decided by it too), a
contrast check that rejects empty scenes, and the checks that the region is an object
(``objectness``: not most of the frame, not mostly the frame's edge, not a piece of a
background of mixed brightness).
"""
from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import NamedTuple

import cv2
import numpy as np

from .errors import VisionWarning
from .frames import to_gray
from .objectness import (MAX_BORDER_SHARE, MAX_EDGE_RUNS, MAX_FILL, MIN_EDGE_SHARE, RegionStats, edge_ring,
                         not_an_object, region_stats)

__all__ = ["METHODS", "OBJECTS", "SegmentInfo", "SegmentParams", "segment", "segment_with_contour"]

METHODS = ("otsu", "fixed", "adaptive")
OBJECTS = ("dark", "light", "auto")


@dataclasses.dataclass(frozen=True)
class SegmentParams:
    """The settings of :func:`segment` (see there for their meaning), checked when made."""

    method: str = "otsu"
    threshold: float | None = None
    object: str = "auto"
    open_px: int = 1
    close_px: int = 1
    fill_holes: bool = True
    blur_px: int = 0
    block_size: int | None = None
    offset: float = 5.0
    min_contrast: float = 20.0
    significant: float = 0.1
    max_fill: float = MAX_FILL
    max_border_share: float = MAX_BORDER_SHARE
    min_edge_share: float = MIN_EDGE_SHARE
    max_edge_runs: int = MAX_EDGE_RUNS

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.object not in OBJECTS:
            raise ValueError(f"object must be one of {OBJECTS}, got {self.object!r}")
        if self.method == "fixed":
            if self.threshold is None:
                raise ValueError("method='fixed' needs a threshold in [0, 255]")
            if not 0 <= float(self.threshold) <= 255:
                raise ValueError(f"threshold must lie in [0, 255], got {self.threshold}")
        elif self.threshold is not None:
            raise ValueError(f"method={self.method!r} chooses its own threshold; pass method='fixed' to set one")
        for name in ("open_px", "close_px", "blur_px"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
        if self.block_size is not None and (self.block_size < 3 or self.block_size % 2 == 0):
            raise ValueError(f"block_size must be odd and >= 3, got {self.block_size}")
        if self.min_contrast < 0:
            raise ValueError(f"min_contrast must be >= 0, got {self.min_contrast}")
        if not 0 < self.significant <= 1:
            raise ValueError(f"significant must lie in (0, 1], got {self.significant}")
        for name in ("max_fill", "max_border_share", "min_edge_share"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must lie in [0, 1], got {getattr(self, name)}")
        if not isinstance(self.max_edge_runs, (int, np.integer)) or self.max_edge_runs < 0:
            raise ValueError(f"max_edge_runs must be a non-negative integer, got {self.max_edge_runs!r}")

    @classmethod
    def from_kwargs(cls, kwargs: dict) -> SegmentParams:
        """Settings from keyword arguments (``**segment_kwargs`` of the boundary functions).

        Raises:
          TypeError: an unknown name. ValueError: a value out of range.
        """
        unknown = set(kwargs) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise TypeError(f"unknown segmentation argument(s): {sorted(unknown)}")
        return cls(**kwargs)


class SegmentInfo(NamedTuple):
    """What :func:`segment` decided.

    Fields:
      threshold: the grey threshold used (NaN for ``"adaptive"``).
      object: the polarity used, ``"dark"`` or ``"light"`` (resolved for ``"auto"``).
      contrast: mean background grey minus mean object grey (sign flipped for light
        objects): how far the object stands out; 0 when nothing was found.
      areas: pixel areas (holes filled) of the significant connected components, largest
        first; the largest is counted exactly, the others estimated from their outer
        contours (polygon area + N/2 + 1, Pick's theorem).
      reason: "" when an object was found, else why not ("no object: ...", e.g. the
        region found is the background: the wrong polarity).
      edge_level: the grey level at the object's edge, where the sub-pixel outline is
        found (``subpixel.subpixel_edge``): the threshold, or for ``"adaptive"`` the mean
        of the object's and the background's mean grey; NaN when nothing was found.
      edge_background: the share of the frame's edge pixels on the background's side of
        the (Otsu or fixed) threshold: what ``"auto"`` decides the polarity by.
      notes: remarks that are not failures: several significant objects (which was kept),
        holes filled.
      region: what the object checks measured of the region (``objectness.RegionStats``),
        or None when they were not reached.
    """

    threshold: float
    object: str
    contrast: float
    areas: tuple
    reason: str
    edge_level: float = float("nan")
    edge_background: float = float("nan")
    notes: tuple = ()
    region: RegionStats | None = None

    @property
    def found(self) -> bool:
        return not self.reason


@functools.lru_cache(maxsize=32)
def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


# the background is what touches the edge (auto's rule), so the polarity on over half of it is the background's
_MAX_EDGE_SHARE = 0.5


def _other(polarity: str) -> str:
    return "light" if polarity == "dark" else "dark"


def _try_instead(asked: str, polarity: str) -> str:
    """What to try instead of the polarity used (``asked`` may be "auto")."""
    if asked == "auto":
        return f"auto chose {polarity}; try --object {_other(polarity)}"
    return f"try --object {_other(polarity)} or --object auto"


def _background_reason(region: np.ndarray, cleaned: np.ndarray, asked: str, polarity: str) -> str:
    """Why the chosen region is the background rather than an object ("" when it is not).

    The region is the background when it fills the frame, or when it reaches the frame's
    edge and its polarity covers more than half of the edge. An object cut off by the
    field of view meets the edge on a shorter stretch; a background cut into pieces by an
    object that spans the frame (an MPEG-7 bat's wings) still covers most of it.

    Args:
      region: the chosen region, uint8 0/255.
      cleaned: every pixel of its polarity after the clean-up, uint8 0/255.
      asked: the polarity asked for (``SegmentParams.object``).
      polarity: the polarity used, ``"dark"`` or ``"light"``.

    Returns:
      A reason starting "no object:", or "".
    """
    h, w = region.shape
    if cv2.countNonZero(region) == h * w:
        return f"no object: the whole frame is foreground (wrong polarity or threshold? {_try_instead(asked, polarity)})"
    share = float(np.mean(edge_ring(cleaned) > 0))
    if share > _MAX_EDGE_SHARE and edge_ring(region).any():
        return (f"no object: the {polarity} region found is the background ({polarity} covers {share:.0%} of the "
                f"frame's edge); {_try_instead(asked, polarity)}")
    return ""


def segment_with_contour(frame, params: SegmentParams, *, where: str = "frame"):
    """Segment one frame and keep the traced outer contour of its object.

    Args:
      frame: a grey or colour frame (see ``to_gray``).
      params: the settings.
      where: a name for the frame in error messages.

    Returns:
      (uint8 0/255 mask, :class:`SegmentInfo`, the object's outer contour as OpenCV gives
      it, (N, 1, 2) (column, row), or None when no object was found, and the grey frame
      the threshold was applied to).
    """
    p = params
    gray = to_gray(frame, where=where)
    h, w = gray.shape
    if p.blur_px:
        gray = cv2.GaussianBlur(gray, (2 * p.blur_px + 1, 2 * p.blur_px + 1), 0)

    # ---- threshold and polarity
    if p.method == "fixed":
        t = float(p.threshold)
    else:
        t = float(cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)[0])
    polarity = p.object
    light_edge = float(np.mean(edge_ring(gray) > t))
    if p.object == "auto":  # the background touches the border: a light border, a dark object
        polarity = "dark" if light_edge >= 0.5 else "light"
    edge_background = light_edge if polarity == "dark" else 1.0 - light_edge
    dark = polarity == "dark"
    if p.method == "adaptive":
        bs = p.block_size or max(3, (min(h, w) // 2) | 1)
        mask = cv2.adaptiveThreshold(
            gray, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C,
            cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY, bs,
            float(p.offset) if dark else -float(p.offset))
        t = float("nan")
    else:  # dark object: gray <= t; light object: gray > t
        mask = cv2.threshold(gray, t, 255, cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY)[1]

    def nothing(reason, areas=(), region=None):
        empty = np.zeros((h, w), np.uint8)
        info = SegmentInfo(t, polarity, 0.0, tuple(areas), reason, edge_background=edge_background, region=region)
        return empty, info, None, gray

    # ---- clean-up: open (drop specks), close (bridge gaps)
    if p.open_px:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disk(p.open_px))
    if p.close_px:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disk(p.close_px))

    cleaned = mask  # every pixel of the polarity: on most of the edge, it is the background's

    # ---- the largest 8-connected component, from the outer contours: one per component
    # not inside another's hole (RETR_EXTERNAL), so "fill holes, then keep the largest"
    # is "fill the largest outer contour" (islands in holes merge into their host).
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return nothing("no object: nothing left after thresholding and clean-up")
    # pixel area of a filled lattice contour (Pick): polygon area + N / 2 + 1
    areas = np.array([abs(cv2.contourArea(c)) + 0.5 * len(c) + 1.0 for c in contours])
    order = np.argsort(-areas, kind="stable")
    best = contours[order[0]]
    filled = np.zeros((h, w), np.uint8)
    cv2.drawContours(filled, [best], 0, 255, cv2.FILLED)
    if p.fill_holes:
        mask = filled
    else:  # the component itself, holes kept, islands in its holes dropped
        _, labels = cv2.connectedComponents(mask, connectivity=8)
        col, row = best[0, 0]
        mask = np.where(labels == labels[row, col], np.uint8(255), np.uint8(0))
    largest = cv2.countNonZero(filled)
    # int(): NumPy 1.x rounds a float64 to a float64
    sig = (largest,) + tuple(int(round(a)) for a in areas[order[1:]] if a >= p.significant * largest)  # noqa: RUF046
    background = _background_reason(mask, cleaned, p.object, polarity)
    if background:
        return nothing(background, sig)

    # ---- does it stand out? (rules out thresholded noise on an empty scene)
    inside = cv2.mean(gray, mask)[0]
    outside = cv2.mean(gray, cv2.bitwise_not(mask))[0]
    contrast = (outside - inside) if dark else (inside - outside)
    if contrast < p.min_contrast:
        return nothing(
            f"no object: contrast {contrast:.1f} grey levels < min_contrast {p.min_contrast:g} (a faint object, "
            "e.g. 16-bit microscopy scaled to 8 bits: lower it with --min-contrast, or min_contrast=)", sig)
    # ---- is it an object? (not most of the frame, not mostly its edge, not a piece of the background)
    stats = region_stats(filled, cleaned, best)
    why = not_an_object(stats, polarity, max_fill=p.max_fill, max_border_share=p.max_border_share,
                        min_edge_share=p.min_edge_share, max_edge_runs=p.max_edge_runs)
    if why:
        return nothing(why, sig, stats)
    edge = t if np.isfinite(t) else 0.5 * (inside + outside)
    notes = _notes(sig, best, filled, cleaned, holes_filled=p.fill_holes)
    return (mask, SegmentInfo(t, polarity, float(contrast), sig, "", float(edge), edge_background, notes, stats),
            best, gray)


#: Two objects whose areas differ by at most this fraction are "about equal": which one is
#: kept is then no statement about the scene.
_EQUAL_AREAS = 0.05
#: A filled hole is noted from this fraction of the object's area (smaller ones are specks).
_NOTED_HOLE = 0.01


def _notes(areas: tuple, best: np.ndarray, filled: np.ndarray, cleaned: np.ndarray, *, holes_filled: bool) -> tuple:
    """The remarks on a found object: several significant objects, holes filled.

    Args:
      areas: the significant components' areas, largest first.
      best: the kept object's outer contour (OpenCV's (N, 1, 2)).
      filled: the kept object, holes filled (uint8 0/255).
      cleaned: every pixel of its polarity after the clean-up.
      holes_filled: the object's holes were filled (``SegmentParams.fill_holes``).
    """
    notes = []
    if len(areas) > 1:
        col, row = (int(v) for v in best[0, 0])  # OpenCV starts a contour at its top-most, then left-most pixel
        if areas[1] >= (1.0 - _EQUAL_AREAS) * areas[0]:
            notes.append(f"{len(areas)} significant objects (areas {list(areas)} px); the two largest are about "
                         f"equal, so the one kept (top at column {col}, row {row}) may not be the one meant: crop "
                         "the frame to one object")
        else:
            notes.append(f"{len(areas)} significant objects (areas {list(areas)} px); kept the largest")
    holes = cv2.bitwise_and(filled, cv2.bitwise_not(cleaned))
    if holes_filled and cv2.countNonZero(holes):
        n, _, st, _ = cv2.connectedComponentsWithStats(holes, connectivity=4)
        sizes = sorted((int(a) for a in st[1:n, cv2.CC_STAT_AREA] if a >= _NOTED_HOLE * areas[0]), reverse=True)
        if sizes:
            what = f"a hole of {sizes[0]} px" if len(sizes) == 1 else f"{len(sizes)} holes ({sizes} px)"
            notes.append(f"filled {what} in the object: only its outer outline is grasped")
    return tuple(notes)


def segment(frame, *, method: str = "otsu", threshold: float | None = None, object: str = "auto",
            open_px: int = 1, close_px: int = 1, fill_holes: bool = True, blur_px: int = 0,
            block_size: int | None = None, offset: float = 5.0, min_contrast: float = 20.0,
            significant: float = 0.1, max_fill: float = MAX_FILL, max_border_share: float = MAX_BORDER_SHARE,
            min_edge_share: float = MIN_EDGE_SHARE, max_edge_runs: int = MAX_EDGE_RUNS, return_info: bool = False):
    """Segment one grey frame into object (True) and background.

    Steps: optional Gaussian blur; threshold; morphological opening (removes specks
    thinner than ``2 * open_px + 1``) then closing (bridges gaps); the largest
    8-connected component (by the area inside its outer contour; a component lying in
    another's hole counts as part of it); hole filling; a check that it is not the
    background (the whole frame, or on the edge, most of which has its polarity); a
    contrast check; the checks that it is an object (``objectness.not_an_object``: the
    reason's kind is then ``"not an object"``).

    Args:
      frame: a grey or colour frame (see :func:`to_gray`).
      method: ``"otsu"`` (Otsu's threshold, the default), ``"fixed"`` (``threshold``)
        or ``"adaptive"`` (Gaussian local mean over ``block_size`` minus ``offset``).
      threshold: the grey level for ``"fixed"``: a dark object is ``gray <= threshold``,
        a light one ``gray > threshold``.
      object: ``"auto"`` (the default): decided from the border pixels, which belong to
        the background (at least half above the Otsu/fixed threshold -> a dark object,
        else a light one); ``"dark"`` (a dark object on a light background, the paper's
        black cloth) or ``"light"`` (a white silhouette on black, MPEG-7's) force it.
        Whatever the polarity, a region that reaches the frame's edge when its polarity
        covers more than half of the edge is the background: no object (an object cut
        off by the field of view meets the edge on a shorter stretch and is found).
      open_px, close_px: radii (px) of the disks for opening and closing; 0 skips.
      fill_holes: fill background regions not connected to the frame border.
      blur_px: radius of a Gaussian blur before thresholding; 0 skips.
      block_size: odd window (px) for ``"adaptive"``; default about half the frame.
      offset: how far (grey levels) past the local mean ``"adaptive"`` needs.
      min_contrast: the least difference (grey levels) between the mean background and
        the mean object; below it the frame has no object. The default sits above what
        thresholding sensor noise alone gives (docs/performance.md, "Vision front end").
      significant: a component with at least this fraction of the largest one's area is
        significant; when there are several, the largest is kept with a warning.
      max_fill: the most of the frame the region may fill.
      max_border_share: the most of the region's outline that may lie on the frame's edge.
      min_edge_share, max_edge_runs: a region that touches the frame's edge must hold at
        least ``min_edge_share`` of its polarity's pixels there when that polarity meets the
        edge in more than ``max_edge_runs`` separate stretches (else it is a piece of a
        background of mixed brightness). The defaults are measured (``objectness``).
      return_info: also return a :class:`SegmentInfo`.

    Returns:
      An (H, W) bool mask, object = True, all False when no object was found (the info's
      ``reason`` says why); with ``return_info``, ``(mask, info)``.

    Warns:
      VisionWarning: when several significant components were found.

    >>> f = np.full((20, 20), 200, np.uint8); f[5:15, 4:12] = 30
    >>> m = segment(f)  # the opening (a 3x3 cross for open_px=1) rounds the 4 corners
    >>> int(m.sum()), bool(m[10, 8]), bool(m[0, 0])
    (76, True, False)
    >>> int(segment(f, open_px=0).sum())
    80
    >>> bool(segment(255 - f, object="auto")[10, 8])
    True
    """
    params = SegmentParams(method=method, threshold=threshold, object=object, open_px=open_px,
                           close_px=close_px, fill_holes=fill_holes, blur_px=blur_px, block_size=block_size,
                           offset=offset, min_contrast=min_contrast, significant=significant, max_fill=max_fill,
                           max_border_share=max_border_share, min_edge_share=min_edge_share,
                           max_edge_runs=max_edge_runs)
    mask, info, _, _ = segment_with_contour(frame, params)
    if info.found and len(info.areas) > 1:
        warnings.warn(info.notes[0], VisionWarning, stacklevel=2)
    out = mask.astype(bool)
    return (out, info) if return_info else out
