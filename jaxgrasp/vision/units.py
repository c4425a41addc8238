"""Pixels and millimetres: image (column, row) against the mm frame (x right, y up).

Image rows grow downward and the mm frame has y up (docs/design.md), so the row is flipped
with the frame's height H: ``x = col * sx``, ``y = (H - 1 - row) * sy``; the bottom-left
pixel is the origin. This module needs only numpy: ``jaxgrasp.results`` imports it
without starting OpenCV or JAX.
"""
from __future__ import annotations

import numpy as np

__all__ = ["scale_xy", "pixels_to_mm", "mm_to_pixels"]


def scale_xy(mm_per_px) -> np.ndarray:
    """A scale as the pair (sx, sy) in mm per pixel, checked.

    Args:
      mm_per_px: a positive scalar (square pixels) or a pair (sx, sy).

    Returns:
      A (2,) float64 array.

    Raises:
      ValueError: a scale that is not finite and positive.

    >>> scale_xy(0.5).tolist(), scale_xy((0.5, 2)).tolist()
    ([0.5, 0.5], [0.5, 2.0])
    """
    s = np.broadcast_to(np.asarray(mm_per_px, np.float64), (2,))
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"mm_per_px must be positive, got {mm_per_px}")
    return s


def pixels_to_mm(contour_px, image_height: int, mm_per_px=1.0) -> np.ndarray:
    """Pixel (column, row) -> mm (x, y) with y up: ``x = col * s``, ``y = (H - 1 - row) * s``.

    Args:
      contour_px: (..., 2) array of (column, row).
      image_height: H, the number of rows of the frame.
      mm_per_px: s, a scalar or (sx, sy).

    Returns:
      (..., 2) float64 array of (x, y) in mm; the bottom-left pixel is the origin.

    >>> pixels_to_mm([[0, 99], [10, 0]], 100, 0.5).tolist()
    [[0.0, 0.0], [5.0, 49.5]]
    """
    px = np.asarray(contour_px, np.float64)
    s = scale_xy(mm_per_px)
    out = np.empty(px.shape, np.float64)
    out[..., 0] = px[..., 0] * s[0]
    out[..., 1] = (image_height - 1 - px[..., 1]) * s[1]
    return out


def mm_to_pixels(points_mm, image_height: int, mm_per_px=1.0, *, round: bool = False) -> np.ndarray:
    """The inverse of :func:`pixels_to_mm`: mm (x, y) -> pixel (column, row).

    Args:
      points_mm: (..., 2) array of (x, y) in mm.
      image_height: H, the number of rows of the frame.
      mm_per_px: s, a scalar or (sx, sy).
      round: round to the nearest pixel and return int64.

    Returns:
      (..., 2) float64 (or int64 with ``round``) array of (column, row).

    >>> mm_to_pixels([[5.0, 49.5]], 100, 0.5).tolist()
    [[10.0, 0.0]]
    """
    p = np.asarray(points_mm, np.float64)
    s = scale_xy(mm_per_px)
    out = np.empty(p.shape, np.float64)
    out[..., 0] = p[..., 0] / s[0]
    out[..., 1] = (image_height - 1) - p[..., 1] / s[1]
    return np.rint(out).astype(np.int64) if round else out
