"""Smooth closed curves: a periodic cubic B-spline fitted to a boundary's points (host, numpy).

A camera sees the object's outline as pixels; the outline itself is smooth (or piecewise
smooth). :func:`fit_closed_curve` fits a periodic uniform cubic B-spline to ordered points
(the sub-pixel edge of ``vision.subpixel``) by least squares with a small penalty on the
control polygon's second differences (a P-spline), and :func:`sample_curve` samples it
evenly in arc length, with its normals: the points and normals a grasp is planned with.

The curve ``C(u)`` of M control points Q_0..Q_{M-1} is, for u in [0, M) with j = floor(u)
and t = u - j,

    C(u) = B0(t) Q_{j-1} + B1(t) Q_j + B2(t) Q_{j+1} + B3(t) Q_{j+2}   (indices mod M)

with the uniform cubic B-spline basis B0 = (1-t)^3/6, B1 = (3t^3 - 6t^2 + 4)/6,
B2 = (-3t^3 + 3t^2 + 3t + 1)/6, B3 = t^3/6. The fit parameterises the points by their
cumulative length, so u is close to arc length / ``spacing``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: Default knot spacing of a fitted curve, in the points' units (pixels): wide enough to
#: average a pixel outline's noise (corners are restored apart: ``subpixel.sharpen_corners``).
DEFAULT_SPACING = 2.0
#: Default weight of the second-difference penalty (relative to the data term).
DEFAULT_SMOOTHING = 0.05


class ClosedCurve(NamedTuple):
    """A periodic cubic B-spline.

    Fields:
      control: (M, 2) control points.
      spacing: mean arc length per unit of the parameter u.
    """

    control: np.ndarray
    spacing: float


def _basis(t):
    """The four cubic B-spline weights and their derivatives at local parameter t."""
    s = 1.0 - t
    t2, t3 = t * t, t * t * t
    w = ((s * s * s) / 6.0, (3 * t3 - 6 * t2 + 4) / 6.0, (-3 * t3 + 3 * t2 + 3 * t + 1) / 6.0, t3 / 6.0)
    dw = (-(s * s) / 2.0, (3 * t2 - 4 * t) / 2.0, (-3 * t2 + 2 * t + 1) / 2.0, t2 / 2.0)
    return w, dw


def evaluate(curve: ClosedCurve, u, derivative: bool = False) -> np.ndarray:
    """C(u), or dC/du with ``derivative``: (..., 2) at parameters u (...), taken modulo M.

    >>> t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    >>> c = fit_closed_curve(np.c_[10 * np.cos(t), 10 * np.sin(t)], spacing=1.5)
    >>> r = np.linalg.norm(evaluate(c, np.linspace(0.0, len(c.control), 50)), axis=-1)
    >>> bool(np.all(np.abs(r - 10) < 0.02))
    True
    """
    m = len(curve.control)
    u = np.mod(np.asarray(u, np.float64), m)
    j = np.floor(u).astype(np.int64)
    q = curve.control[np.mod(j[..., None] + np.arange(-1, 3), m)]  # (..., 4, 2)
    w, dw = _basis(u - j)
    weights = dw if derivative else w
    return sum(weights[i][..., None] * q[..., i, :] for i in range(4))


def _design(u: np.ndarray, m: int) -> np.ndarray:
    """The (K, M) matrix of the basis weights of parameters u."""
    j = np.floor(u).astype(np.int64)
    w, _ = _basis(u - j)
    a = np.zeros((len(u), m))
    for i in range(4):
        np.add.at(a, (np.arange(len(u)), (j + i - 1) % m), w[i])
    return a


def fit_closed_curve(points, *, spacing: float = DEFAULT_SPACING, smoothing: float = DEFAULT_SMOOTHING
                     ) -> ClosedCurve:
    """Fit a periodic cubic B-spline to ordered closed points.

    Args:
      points: (K, 2) points in order along the closed outline (no repeated closing point
        needed), counter-clockwise for inward left normals.
      spacing: the knot spacing along the outline, in the points' units: M is the
        outline's length / spacing (at least 8, at most K).
      smoothing: the weight of the penalty on the control polygon's second differences.

    Returns:
      A :class:`ClosedCurve`.

    Raises:
      ValueError: fewer than 16 points, or a spacing or smoothing out of range.
    """
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 16 or not np.all(np.isfinite(p)):
        raise ValueError(f"fit_closed_curve needs (K >= 16, 2) finite points, got shape {p.shape}")
    if not spacing > 0 or not smoothing >= 0:
        raise ValueError(f"spacing must be > 0 and smoothing >= 0, got {spacing}, {smoothing}")
    if np.array_equal(p[0], p[-1]):
        p = p[:-1]
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    total = float(seg.sum())
    m = int(np.clip(round(total / spacing), 8, len(p)))
    u = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) * (m / total)
    a = _design(u, m)
    d2 = np.roll(np.eye(m), -1, axis=1) - 2 * np.eye(m) + np.roll(np.eye(m), 1, axis=1)
    lhs = a.T @ a + smoothing * (len(p) / m) * d2.T @ d2
    return ClosedCurve(np.linalg.solve(lhs, a.T @ p), total / m)


def sample_curve(curve: ClosedCurve, n: int, *, oversample: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n points of the curve evenly spaced in arc length.

    Args:
      curve: the curve.
      n: the number of points (>= 4).
      oversample: evaluations per control point used to measure arc length.

    Returns:
      (points (n, 2), inward unit normals (n, 2): the left normals of the tangent,
      parameters u (n,)).
    """
    m = len(curve.control)
    fine = np.arange(m * oversample) / oversample
    pts = evaluate(curve, fine)
    seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.interp(np.arange(n) * (s[-1] / n), s, np.concatenate([fine, [float(m)]]))
    d = evaluate(curve, u, derivative=True)
    normals = np.stack([-d[:, 1], d[:, 0]], -1)
    return evaluate(curve, u), normals / np.linalg.norm(normals, axis=-1, keepdims=True), u
