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

__all__ = ["Contour", "extract_boundary", "ccw_on_screen", "touches_border", "resample"]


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


def touches_border(contour_px: np.ndarray, image_shape) -> bool:
    """Whether a (column, row) contour has a pixel on the edge of an (H, W) frame."""
    h, w = image_shape
    px = contour_px
    return bool(np.any((px[:, 0] == 0) | (px[:, 1] == 0) | (px[:, 0] == w - 1) | (px[:, 1] == h - 1)))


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


def resample(points_mm, spacing_mm: float | None = None, *, n: int | None = None) -> np.ndarray:
    """Resample a closed polygon to points evenly spaced in arc length.

    Args:
      points_mm: (N, 2) ordered closed polygon (no repeated closing point needed).
      spacing_mm: the target spacing; the count is ``round(perimeter / spacing)``, >= 4.
      n: the number of points instead of a spacing.

    Returns:
      (M, 2) float64 points, the first at ``points_mm[0]``, same orientation.

    >>> resample([[0, 0], [4, 0], [4, 4], [0, 4]], 2.0).tolist()[:3]
    [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]
    >>> len(resample([[0, 0], [4, 0], [4, 4], [0, 4]], n=5))
    5
    """
    pts = np.asarray(points_mm, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"resample needs (N >= 2, 2) points, got shape {pts.shape}")
    if (spacing_mm is None) == (n is None):
        raise ValueError("give exactly one of spacing_mm and n")
    if np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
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
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)
