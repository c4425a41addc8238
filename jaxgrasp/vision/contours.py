"""Contours: the ordered outline of a mask's object, its orientation, and resampling.

Contours are ``(N, 2)`` int32 arrays of ``(column, row)``, without a repeated closing
pixel, counter-clockwise *as seen on screen* (interior on the left when walking along
it). That is counter-clockwise in the y-up mm frame too, so ``Boundary.from_points``
keeps their order: ``boundary.points[i] == pixels_to_mm(contour_px[i])``.
"""
from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from .errors import VisionError

__all__ = ["Contour", "extract_boundary", "ccw_on_screen", "largest_loop", "on_border", "touches_border", "resample"]


class Contour(NamedTuple):
    """The outer contour of a mask's object.

    Fields:
      pixels: (N, 2) int32 (column, row) of every boundary pixel, 8-connected, in order,
        counter-clockwise on screen (= CCW in y-up mm), no repeated closing pixel; it
        starts at the top-most (then left-most) pixel, as OpenCV traces it.
      touches_border: whether a contour pixel lies on the frame's edge (the object may
        be cut off by the field of view).
      image_shape: (H, W) of the mask.
    """

    pixels: np.ndarray
    touches_border: bool
    image_shape: tuple


def on_border(points_px, image_shape) -> np.ndarray:
    """Which (column, row) points lie on the edge of an (H, W) frame: in its outermost ring
    of pixels (row 0, row H - 1, column 0 or column W - 1), i.e. within half a pixel of
    those pixels' centres. For contour pixels these are the pixels on the border; for
    sub-pixel points the same ring (an object cut off by the field of view has its cut
    there: the frame's edge, not the object's).

    >>> on_border(np.array([[0, 5], [3, 5], [9, 5], [4.6, 0.4], [4.6, 0.6]]), (10, 10)).tolist()
    [True, False, True, True, False]
    """
    h, w = image_shape
    p = np.asarray(points_px)
    col, row = p[:, 0], p[:, 1]
    return (col < 0.5) | (row < 0.5) | (col > w - 1.5) | (row > h - 1.5)


def touches_border(contour_px: np.ndarray, image_shape) -> bool:
    """Whether a (column, row) contour has a pixel on the edge of an (H, W) frame
    (:func:`on_border`)."""
    return bool(np.any(on_border(contour_px, image_shape)))


def ccw_on_screen(contour_px: np.ndarray) -> np.ndarray:
    """The contour ordered counter-clockwise on screen (negative shoelace sum in (column,
    row)), reversed if needed with its first pixel kept first.

    >>> ccw_on_screen(np.array([[0, 0], [1, 0], [1, 1]])).tolist()
    [[0, 0], [1, 1], [1, 0]]
    """
    px = contour_px
    if len(px) < 3:
        return px
    x = px[:, 0].astype(np.float64)
    y = px[:, 1].astype(np.float64)
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0:
        px = np.concatenate([px[:1], px[:0:-1]])
    return px


def _area(px: list) -> float:
    p = np.asarray(px, np.float64)
    return 0.5 * abs(float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])))


def largest_loop(contour_px) -> np.ndarray:
    """A traced contour without repeated pixels: where it visits a pixel twice (a one-pixel
    spur traced out and back, a neck one pixel wide), it is cut there into two loops and
    the one of larger area kept, until no pixel repeats. A polygon through a pixel twice
    is not simple (``boundary.self_crossing``), and a spur has zero width: no finger
    holds it.

    Args:
      contour_px: (N, 2) integer (column, row) pixels in order.

    Returns:
      (M, 2) pixels, M <= N, the same order; the input itself when no pixel repeats.

    >>> spur = [[0, 0], [1, 0], [2, 0], [3, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1]]
    >>> largest_loop(np.array(spur)).tolist()
    [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1]]
    """
    px = np.asarray(contour_px)
    keys = px[:, 0].astype(np.int64) * (1 << 32) + px[:, 1].astype(np.int64)
    if len(np.unique(keys)) == len(keys):
        return px
    pts = [tuple(p) for p in px.tolist()]
    while True:
        seen: dict = {}
        for i, p in enumerate(pts):
            if p in seen:
                a = seen[p]
                inner, outer = pts[a:i], pts[:a] + pts[i:]
                pts = inner if _area(inner) > _area(outer) else outer
                break
            seen[p] = i
        else:
            return np.asarray(pts, px.dtype)


def extract_boundary(mask) -> Contour:
    """The ordered outer contour of the largest object in a mask.

    ``cv2.findContours`` with ``RETR_EXTERNAL`` (holes ignored) and ``CHAIN_APPROX_NONE``
    (every pixel). With several objects, the one of largest contour area is taken
    (:func:`segment` leaves only one).

    Args:
      mask: (H, W) bool or uint8 array, object = non-zero.

    Returns:
      A :class:`Contour` (pixels (N, 2) int32 (column, row), touches_border, image_shape).

    Raises:
      VisionError: when the mask is empty or not 2D.

    >>> m = np.zeros((6, 6), bool); m[1:4, 2:5] = True
    >>> c = extract_boundary(m)
    >>> c.pixels.tolist(), c.touches_border
    ([[2, 1], [2, 2], [2, 3], [3, 3], [4, 3], [4, 2], [4, 1], [3, 1]], False)
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise VisionError(f"a mask must be 2D, got shape {m.shape}")
    u8 = m.view(np.uint8) if m.dtype == np.bool_ else (m != 0).astype(np.uint8)
    contours, _ = cv2.findContours(np.ascontiguousarray(u8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise VisionError("the mask is empty: no object to trace")
    c = contours[0] if len(contours) == 1 else max(contours, key=lambda c: (cv2.contourArea(c), len(c)))
    px = ccw_on_screen(c[:, 0, :].astype(np.int32))
    return Contour(px, touches_border(px, m.shape), tuple(m.shape))


def resample(points_mm, spacing_mm: float | None = None, *, n: int | None = None, graspable=None):
    """Resample a closed polygon to points evenly spaced in arc length.

    Args:
      points_mm: (N, 2) ordered closed polygon (no repeated closing point needed).
      spacing_mm: the target spacing; the count is ``round(perimeter / spacing)``, >= 4.
      n: the number of points instead of a spacing.
      graspable: optional (N,) bools, whether each point may be a contact
        (``Boundary.graspable``): a new point on an old one takes its flag, one between two
        old points is graspable only if both are.

    Returns:
      (M, 2) float64 points, the first at ``points_mm[0]``, same orientation; with
      ``graspable``, (points, (M,) bool flags).

    >>> resample([[0, 0], [4, 0], [4, 4], [0, 4]], 2.0).tolist()[:3]
    [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]
    >>> len(resample([[0, 0], [4, 0], [4, 4], [0, 4]], n=5))
    5
    >>> resample([[0, 0], [4, 0], [4, 4], [0, 4]], 2.0, graspable=[True, True, False, True])[1].tolist()
    [True, True, True, False, False, False, True, True]
    """
    pts = np.asarray(points_mm, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"resample needs (N >= 2, 2) points, got shape {pts.shape}")
    if (spacing_mm is None) == (n is None):
        raise ValueError("give exactly one of spacing_mm and n")
    flags = None
    if graspable is not None:
        flags = np.asarray(graspable, bool)
        if flags.shape != (len(pts),):
            raise ValueError(f"graspable must have one entry per point, shape ({len(pts)},), got {flags.shape}")
    if np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
        if flags is not None:  # the closing copy is point 0 again
            flags = np.concatenate([flags[:1] & flags[-1:], flags[1:-1]])
    closed = np.concatenate([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    perimeter = s[-1]
    if perimeter <= 0:
        raise ValueError("resample: the polygon has zero length")
    if n is None:
        if not spacing_mm > 0:
            raise ValueError(f"spacing_mm must be positive, got {spacing_mm}")
        n = int(np.rint(perimeter / spacing_mm))
    n = max(4, int(n))
    t = np.arange(n) * (perimeter / n)
    out = np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)
    if flags is None:
        return out
    # the segment each new point lies on (the last one starting at or before it)
    k = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(pts) - 1)
    on_start = t == s[k]
    flags_closed = np.concatenate([flags, flags[:1]])
    return out, flags_closed[k] & (on_start | flags_closed[k + 1])
