"""The object's outline at sub-pixel precision: where the grey image crosses the threshold.

The traced contour (``contours.extract_boundary``) is a chain of pixel centres: its points
sit up to half a pixel off the real edge, and the normals of such a staircase swing by tens
of degrees from one pixel to the next. The grey image knows better: an edge blurred by the
optics crosses the segmentation threshold where the object's outline is. For every contour
pixel, :func:`subpixel_edge` samples the grey level along the contour's (smoothed) outward
normal and interpolates the threshold crossing; :func:`curve_boundary` fits a smooth closed
curve to those points (``curve.fit_closed_curve``), restores the corners the blur rounded
(:func:`sharpen_corners`), and samples the ``Boundary`` the GA plans on from it, with the
curve's normals. The Boundary's points are close enough (about one a pixel) that the
polyline through them, with its normals interpolated, is the continuous model ``refine``
moves contacts on.

Everything here is host-side numpy (no OpenCV, no JAX but the curve's evaluation).
"""
from __future__ import annotations

import numpy as np

from ..boundary import MAX_BUCKET, Boundary, self_crossing
from ..choices import BOUNDARY_MODELS  # (defined where the command line reads it without NumPy)
from .contours import on_border
from .curve import DEFAULT_SPACING, fit_closed_curve, sample_curve
from .resolution import DEFAULT_RESOLUTION, Resolution, resolved_points
from .units import scale_xy

__all__ = ["subpixel_edge", "sharpen_corners", "curve_samples", "curve_boundary", "BOUNDARY_MODELS"]

#: A sample that the corner restoration moved further than this (pixels) is not resolved.
MOVED_PX = 0.1

def _bilinear(gray: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Grey levels at xy = (x = column, y = row) stacked on the first axis, (2, ...),
    bilinearly interpolated (clamped at the edges)."""
    h, w = gray.shape
    top_left = np.array([w - 2 if w > 1 else 0, h - 2 if h > 1 else 0], np.float64).reshape((2,) + (1,) * (xy.ndim - 1))
    xy = np.minimum(np.maximum(xy, 0.0), np.array([w - 1.0, h - 1.0]).reshape(top_left.shape))  # (np.clip's value)
    xy0 = np.minimum(np.floor(xy), top_left)
    fx, fy = xy - xy0
    gx = 1 - fx
    flat = np.ravel(gray).astype(np.float64)
    i00 = (xy0[1] * w + xy0[0]).astype(np.int64)  # the four neighbours by flat index (x0 + 1 <= w - 1: no clamp)
    dx, dy = (1 if w > 1 else 0), (w if h > 1 else 0)
    top = flat[i00] * gx + flat[i00 + dx] * fx
    bottom = flat[i00 + dy] * gx + flat[i00 + (dy + dx)] * fx
    return top * (1 - fy) + bottom * fy


def _outward_normals(px: np.ndarray, window: int) -> np.ndarray:
    """Unit outward normals (column, row) of a closed pixel chain from chords of +-window."""
    ext = np.concatenate([px[-window:], px, px[:window]]) if window > 0 else px
    chord = ext[2 * window:] - ext[:len(ext) - 2 * window]  # px[i + window] - px[i - window], around the loop
    n = np.empty((len(px), 2))
    n[:, 0], n[:, 1] = chord[:, 1], -chord[:, 0]
    n /= np.maximum(np.sqrt(n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1]), 1e-12)[:, None]
    x, y = px[:, 0].astype(np.float64), px[:, 1].astype(np.float64)
    screen_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return -n if screen_area < 0 else n  # (counter-clockwise on screen: area < 0, interior on (ty, -tx))


def subpixel_edge(gray: np.ndarray, contour_px, threshold: float, *, dark: bool = True, window: int = 3,
                  reach: float = 2.5, step: float = 0.125) -> np.ndarray:
    """The threshold crossings of the grey image next to an object's contour pixels.

    For contour pixel i, the grey level is sampled (bilinearly) at p_i + s n_i for s in
    [-reach, reach] (n_i the outward normal of the chord over +-``window`` pixels), and
    the crossing of ``threshold`` nearest to s = 0.5 (the pixel's outer edge) is found by
    linear interpolation between samples. A profile without a crossing (an object cut off
    by the frame, a sliver thinner than the blur) keeps the pixel's outer edge, p_i + 0.5 n_i.

    Args:
      gray: the (H, W) grey frame.
      contour_px: (N, 2) (column, row) contour pixels of the object, in order.
      threshold: the grey level of the object's edge (the segmentation's threshold).
      dark: the object is darker than the background (the grey level rises outward).
      window: the chord half-width of the normals, pixels.
      reach: how far along the normal to look, pixels.
      step: the sampling step along the normal, pixels.

    Returns:
      (N, 2) float64 (column, row) edge points, in the contour's order.

    >>> g = np.full((20, 20), 200.0); g[5:15, 5:15] = 40.0  # a sharp square: edges at 4.5, 14.5
    >>> px = np.array([[5, r] for r in range(5, 15)] + [[c, 14] for c in range(6, 15)]
    ...               + [[14, r] for r in range(13, 4, -1)] + [[c, 5] for c in range(13, 5, -1)])
    >>> np.round(subpixel_edge(g, px, 120.0)[4], 2).tolist()  # the left edge, between columns 4 and 5
    [4.5, 9.0]
    """
    px = np.asarray(contour_px, np.int64)
    n = _outward_normals(px, window)
    s = np.arange(-reach, reach + 1e-9, step)
    g = _bilinear(np.asarray(gray), px.T[:, :, None] + s * n.T[:, :, None])  # (2, N, samples): x and y
    # the intervals that bracket the crossing, inside (level - threshold <= 0 where dark) to
    # outside (> 0): the sign of a difference is the comparison's, so the few found are
    # interpolated alone
    if dark:
        row, col = np.nonzero((g[:, :-1] <= threshold) & (g[:, 1:] > threshold))
        lo, hi = g[row, col] - threshold, g[row, col + 1] - threshold
    else:
        row, col = np.nonzero((g[:, :-1] >= threshold) & (g[:, 1:] < threshold))
        lo, hi = threshold - g[row, col], threshold - g[row, col + 1]
    where = s[col] + (-lo / (hi - lo)) * step  # the crossing's s on every bracketing interval (hi > 0 >= lo)
    # per pixel, the crossing nearest to s = 0.5 (the first of equals, as argmin takes it)
    pick = np.lexsort((np.abs(where - 0.5), row))
    first = pick[np.r_[True, row[pick][1:] != row[pick][:-1]]] if len(pick) else pick
    offset = np.full(len(px), 0.5)
    offset[row[first]] = where[first]
    return px + offset[:, None] * n


#: A corner: the normal of the fitted curve turns by more than CORNER_TURN_DEG within
#: CORNER_WINDOW_PX (a smooth outline would need a radius under 5 px to do so). Near a
#: corner the blurred image rounds the outline; the model takes lines fitted to the edge
#: points CORNER_GAP_PX to CORNER_GAP_PX + CORNER_FIT_PX away on either side instead.
CORNER_TURN_DEG, CORNER_WINDOW_PX, CORNER_GAP_PX, CORNER_FIT_PX = 30.0, 2.5, 3.0, 4.0
#: A restored vertex becomes two samples this fraction of the spacing apart, one with each
#: line's normal, so that the boundary's turn rate is the vertex's own (Boundary.turn_rate).
VERTEX_SPLIT = 0.01


def _lines(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares lines of (k, f, 2) point sets: (k, 2) points on them (the centroids)
    and (k, 2) unit directions (the principal axes of the scatter, of either sign)."""
    centre = points.mean(axis=1)
    d = points - centre[:, None, :]
    sxx, syy, sxy = np.sum(d[..., 0] ** 2, axis=1), np.sum(d[..., 1] ** 2, axis=1), np.sum(d[..., 0] * d[..., 1], axis=1)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # the larger eigenvalue's axis of [[sxx, sxy], [sxy, syy]]
    return centre, np.stack([np.cos(theta), np.sin(theta)], axis=1)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def sharpen_corners(points: np.ndarray, normals: np.ndarray, spacing: float,
                    flags: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """Restore the corners a blurred image rounds: at every corner of a closed curve sampled
    every ``spacing`` (its normal turns by more than CORNER_TURN_DEG within
    CORNER_WINDOW_PX), the samples within CORNER_GAP_PX are moved onto the lines fitted on
    either side, with those lines' normals, and the sample nearest the corner becomes the
    lines' intersection, twice (VERTEX_SPLIT apart, one with each normal).

    Args:
      points: (n, 2) samples of the closed curve, CCW (pixel units of ``spacing``).
      normals: (n, 2) inward unit normals.
      spacing: the samples' spacing.
      flags: optional (n,) per-sample values that travel with the samples (a corner's second
        vertex takes its twin's).

    Returns:
      (points, normals), one more of each a corner; (points, normals, flags) with ``flags``.
    """
    n = len(points)
    angle = np.unwrap(np.arctan2(normals[:, 1], normals[:, 0]))
    closing = np.arctan2(normals[-1, 0] * normals[0, 1] - normals[-1, 1] * normals[0, 0], normals[-1] @ normals[0])
    total = angle[-1] - angle[0] + closing  # the normal's turn once around (2 pi for a simple curve)
    lifted = np.concatenate([angle - total, angle, angle + total])  # the angle around the loop, thrice
    half = max(1, int(round(0.5 * CORNER_WINDOW_PX / spacing)))
    turn = np.abs(lifted[n + half:2 * n + half] - lifted[n - half:2 * n - half])
    gap, fit = max(1, int(round(CORNER_GAP_PX / spacing))), max(2, int(round(CORNER_FIT_PX / spacing)))
    candidates = np.flatnonzero(turn > np.radians(CORNER_TURN_DEG))
    if len(candidates):  # a corner is the largest turn within +-half of it
        around = turn[(candidates[:, None] + np.arange(-half, half + 1)) % n]
        candidates = candidates[turn[candidates] >= around.max(axis=1)]
    if not len(candidates):
        return (points.copy(), normals.copy()) if flags is None else (points.copy(), normals.copy(), flags)
    # every candidate's lines, vertex and checks, from the samples as given: a corner is skipped
    # when its zone meets an earlier restored one's, so none reads a sample another moved
    c = candidates[:, None]
    before = points[(c + np.arange(-gap - fit, -gap)) % n]  # (k, fit, 2)
    after = points[(c + np.arange(gap + 1, gap + fit + 1)) % n]
    (p0, d0), (p1, d1) = _lines(before), _lines(after)
    forward = after.mean(axis=1) - before.mean(axis=1)
    d0 = np.where((np.sum(d0 * forward, axis=1) > 0)[:, None], d0, -d0)
    d1 = np.where((np.sum(d1 * forward, axis=1) > 0)[:, None], d1, -d1)
    det = d0[:, 1] * d1[:, 0] - d0[:, 0] * d1[:, 1]
    safe = np.where(det != 0, det, 1.0)
    t = ((p1 - p0)[:, 1] * d1[:, 0] - (p1 - p0)[:, 0] * d1[:, 1]) / safe
    vertex = p0 + t[:, None] * d0
    ok = (np.abs(det) >= np.sin(np.radians(CORNER_TURN_DEG / 2)))
    ok &= np.linalg.norm(vertex - points[candidates], axis=1) <= 2 * CORNER_GAP_PX  # a corner the lines explain
    # the samples moved onto the lines must keep their order through the vertex: one before
    # it beyond the vertex (or after it, short of it) would fold the curve back
    along0 = np.sum((points[(c + np.arange(-gap - fit, 0)) % n] - vertex[:, None]) * d0[:, None], axis=2)
    along1 = np.sum((points[(c + np.arange(1, gap + fit + 1)) % n] - vertex[:, None]) * d1[:, None], axis=2)
    ok &= ~np.any(along0 >= 0, axis=1) & ~np.any(along1 <= 0, axis=1)
    chosen = _separated(candidates.tolist(), ok.tolist(), gap + fit, n)
    if not chosen:
        return (points.copy(), normals.copy()) if flags is None else (points.copy(), normals.copy(), flags)
    k = np.asarray(chosen)
    cc, p0, d0, p1, d1, vertex = candidates[k], p0[k], d0[k], p1[k], d1[k], vertex[k]
    n0, n1 = np.stack([-d0[:, 1], d0[:, 0]], 1), np.stack([-d1[:, 1], d1[:, 0]], 1)  # left normals: inward (CCW)
    points, normals = points.copy(), normals.copy()
    side0 = (cc[:, None] + np.arange(-gap, 0)) % n  # moved onto the first line, then the second
    side1 = (cc[:, None] + np.arange(1, gap + 1)) % n
    points[side0] = p0[:, None] + np.sum((points[side0] - p0[:, None]) * d0[:, None], axis=2)[..., None] * d0[:, None]
    points[side1] = p1[:, None] + np.sum((points[side1] - p1[:, None]) * d1[:, None], axis=2)[..., None] * d1[:, None]
    normals[side0], normals[side1] = n0[:, None], n1[:, None]
    # the vertex, twice: the normal turns there and nowhere else
    points[cc], normals[cc] = vertex - VERTEX_SPLIT * spacing * d0, n0
    slot = cc + 1 + np.arange(len(cc))  # where each second vertex lands once they are in (cc ascends)
    kept = np.ones(n + len(cc), bool)
    kept[slot] = False
    points = _interleave(points, kept, slot, vertex + VERTEX_SPLIT * spacing * d1)
    normals = _interleave(normals, kept, slot, n1)
    if flags is not None:
        flags = _interleave(np.asarray(flags), kept, slot, np.asarray(flags)[cc])
    return (points, normals) if flags is None else (points, normals, flags)


def _separated(candidates: list, ok: list, reach: int, n: int) -> list:
    """The corners restored, in order: candidate k is when it passed its checks (``ok``) and
    its zone (+-reach samples around the loop of n) meets no zone restored before it."""
    chosen, centres = [], []
    if 2 * reach + 1 > n:  # (zones that wrap onto themselves: mark the samples)
        taken = np.zeros(n, bool)
        for k, c in enumerate(candidates):
            zone = np.arange(c - reach, c + reach + 1) % n
            if ok[k] and not taken[zone].any():
                chosen.append(k)
                taken[zone] = True
        return chosen
    for k, c in enumerate(candidates):
        # two arcs of 2 reach + 1 samples meet when their centres are at most 2 reach apart around the loop
        if ok[k] and all(min(abs(c - e), n - abs(c - e)) > 2 * reach for e in centres):
            chosen.append(k)
            centres.append(c)
    return chosen


def _interleave(values: np.ndarray, kept: np.ndarray, slot: np.ndarray, inserted: np.ndarray) -> np.ndarray:
    """``values`` with ``inserted`` at the positions ``slot`` of the result (``kept``: the others)."""
    out = np.empty((len(kept),) + values.shape[1:], values.dtype)
    out[kept] = values
    out[slot] = inserted
    return out


def curve_samples(edge_px: np.ndarray, image_height: int, mm_per_px=1.0, *, spacing_px: float = DEFAULT_SPACING,
                  samples: int | None = None, image_width: int | None = None,
                  resolution: Resolution | None = DEFAULT_RESOLUTION) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points, normals and graspable flags :func:`curve_boundary` makes its Boundary of
    (the front end repairs an outline that crosses itself first: ``repair``). The
    arguments are :func:`curve_boundary`'s.

    Returns:
      ((n, 2) points in mm (y up), (n, 2) inward normals, (n,) bool graspable).

    Raises:
      ValueError: too few points.
    """
    edge = np.asarray(edge_px, np.float64)
    flipped = np.stack([edge[:, 0], -edge[:, 1]], axis=1)  # y up: the pixel chain's screen CCW becomes CCW
    curve = fit_closed_curve(flipped, spacing=spacing_px)
    measured = len(edge)  # about a sample a pixel: the density the resolution test is judged at
    n = int(samples or measured)
    points, normals, _ = sample_curve(curve, n)
    length = float(np.sum(np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)))
    # what the camera resolves is judged on the curve as measured: a restored corner's lines
    # are a hypothesis (an acute tip's lines meet beyond the real tip), not a measurement; and
    # at a pixel's density, whatever the samples' (a coarse resampling has no neighbour within r)
    resolved = np.ones(n, bool)
    if resolution is not None:
        reference = None if n == measured else sample_curve(curve, measured)[:2]  # (None: the points themselves)
        resolved = resolved_points(points, normals, resolution, reference=reference)
    sharp, sharp_normals, source = sharpen_corners(points, normals, length / n, flags=np.arange(n))
    if len(sharp) > n and self_crossing(sharp) is None:  # (no corner restored: sharp is points)
        # a corner restored across a neighbour's would make it cross
        resolved = resolved[source]
        if resolution is not None:  # and a sample the restoration moved is where the lines say, not the image
            resolved &= np.linalg.norm(sharp - points[source], axis=1) <= MOVED_PX
        points, normals = sharp, sharp_normals
    s = scale_xy(mm_per_px)
    mm = np.stack([points[:, 0] * s[0], (points[:, 1] + image_height - 1) * s[1]], axis=1)
    scaled = normals / s  # a normal maps with the inverse scale (the same for square pixels)
    graspable = resolved  # in pixels: what the camera resolves does not depend on the mm scale
    if image_width is not None:  # (column, row) of the samples: row = -y of the flipped curve
        graspable = graspable & ~on_border(np.stack([points[:, 0], -points[:, 1]], axis=1), (image_height, image_width))
    return mm, scaled, graspable


def curve_boundary(edge_px: np.ndarray, image_height: int, mm_per_px=1.0, *, spacing_px: float = DEFAULT_SPACING,
                   samples: int | None = None, window: int = 3, bucket: int | None = None,
                   max_bucket: int = MAX_BUCKET, image_width: int | None = None,
                   resolution: Resolution | None = DEFAULT_RESOLUTION) -> Boundary:
    """A Boundary sampled from a smooth closed curve fitted to sub-pixel edge points, its
    corners restored (:func:`sharpen_corners`; the curve as fitted where restoring them would
    make it cross itself).

    Args:
      edge_px: (N, 2) (column, row) edge points in order (``subpixel_edge``).
      image_height: H of the frame (y = (H - 1 - row) mm_per_px, y up).
      mm_per_px: the scale, a scalar or (sx, sy).
      spacing_px: the curve's knot spacing, pixels.
      samples: the Boundary's number of points (default N: about one a pixel).
      window: the window of the freedom arcs (``Boundary.from_points``).
      bucket, max_bucket: the Boundary's bucket (default the smallest) and its limit.
      image_width: W of the frame, for an object cut off by the frame's edge: the samples
        in its outermost pixels (``contours.on_border``) are not graspable
        (``Boundary.graspable``). None: every sample is.
      resolution: what the camera resolves (``resolution.Resolution``): the samples whose
        normal the image does not fix (tips, corners, thin parts:
        ``resolution.resolved_points``) are not graspable either. None: no such test.

    Returns:
      The Boundary in mm (y up), with the curve's inward normals.

    Raises:
      ValueError: too few points, or a boundary the Boundary rejects.
    """
    mm, normals, graspable = curve_samples(edge_px, image_height, mm_per_px, spacing_px=spacing_px, samples=samples,
                                           image_width=image_width, resolution=resolution)
    return Boundary.from_points(mm, normals=normals, graspable=graspable, window=window, bucket=bucket,
                                max_bucket=max_bucket)
