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

The fit's normal equations are cyclic-banded (a point touches four consecutive control
points) and are assembled and solved as such: a banded Cholesky factorisation (SciPy's
LAPACK ``dpbsv``), O(M), never a dense (K, M) design matrix.
"""
from __future__ import annotations

import functools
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


def _weights(t):
    """The four cubic B-spline weights at local parameter t."""
    s = 1.0 - t
    t2, t3 = t * t, t * t * t
    return (s * s * s) / 6.0, (3 * t3 - 6 * t2 + 4) / 6.0, (-3 * t3 + 3 * t2 + 3 * t + 1) / 6.0, t3 / 6.0


def _basis(t):
    """The four cubic B-spline weights and their derivatives at local parameter t."""
    s = 1.0 - t
    t2 = t * t
    dw = (-(s * s) / 2.0, (3 * t2 - 4 * t) / 2.0, (-3 * t2 + 2 * t + 1) / 2.0, t2 / 2.0)
    return _weights(t), dw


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


#: The (a, b), a <= b, pairs of a point's four basis weights, and their distance b - a.
_PAIR_A, _PAIR_B = np.triu_indices(4)
_PAIR_D = (_PAIR_B - _PAIR_A)[:, None]


def _normal_equations(u: np.ndarray, points: np.ndarray, m: int, penalty: float) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares system of the fit, without forming the (K, M) design matrix.

    Returns (band, rhs): band[d, c] = lhs[c, (c + d) mod M] for d = 0..3 (lhs is symmetric
    and cyclic-banded: a point touches four consecutive control points), rhs (M, 2).
    """
    j = np.floor(u).astype(np.int64)
    w = np.stack(_weights(u - j))  # (4, K)
    col = (j + np.arange(-1, 3)[:, None]) % m  # (4, K): the control points each weight multiplies
    band = np.bincount((_PAIR_D * m + col[_PAIR_A]).ravel(), (w[_PAIR_A] * w[_PAIR_B]).ravel(),
                       minlength=4 * m).reshape(4, m)
    band[0] += 6.0 * penalty  # the second differences' D^T D: (1, -4, 6, -4, 1) around the loop
    band[1] -= 4.0 * penalty
    band[2] += penalty
    flat = col.ravel()
    rhs = np.stack([np.bincount(flat, (w * points[:, k]).ravel(), minlength=m) for k in range(2)], axis=1)
    return band, rhs


#: Half-bandwidth of the fit's system once its control points are interleaved (0, M-1, 1,
#: M-2, ...): neighbours at most 3 apart around the loop are at most 6 apart in that order.
_KD = 6


@functools.lru_cache(maxsize=256)
def _band_layout(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For M control points: the interleaved order 0, M-1, 1, M-2, ... that makes the cyclic
    band an ordinary one, its inverse, and where band[d, c] goes in LAPACK's upper band
    storage (flat indices into the (_KD + 1, M) array)."""
    order = np.empty(m, np.int64)
    order[0::2] = np.arange((m + 1) // 2)
    order[1::2] = m - 1 - np.arange(m // 2)
    position = np.empty(m, np.int64)
    position[order] = np.arange(m)
    i = np.broadcast_to(position, (4, m))
    k = position[(np.arange(m) + np.arange(4)[:, None]) % m]
    lo, hi = np.minimum(i, k), np.maximum(i, k)
    return order, position, ((_KD + lo - hi) * m + hi).ravel()


def _solve_cyclic_band(band: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve the symmetric positive definite cyclic-banded system (``_normal_equations``) by
    a banded Cholesky factorisation (LAPACK's dpbsv, O(M)); a dense solve if it is not
    positive definite."""
    from scipy.linalg import lapack  # (imported on the first fit: scipy.linalg takes ~0.3 s to import)

    m = band.shape[1]
    order, position, slots = _band_layout(m)
    ab = np.zeros((_KD + 1) * m)
    ab[slots] = band.ravel()
    _, x, info = lapack.dpbsv(ab.reshape(_KD + 1, m), rhs[order], lower=0)
    if info == 0:
        return x[position]
    c = np.arange(m)
    dense = np.zeros((m, m))
    for d in range(4):
        dense[c, (c + d) % m] = dense[(c + d) % m, c] = band[d]
    return np.linalg.solve(dense, rhs)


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
    if p[0, 0] == p[-1, 0] and p[0, 1] == p[-1, 1]:
        p = p[:-1]
    step = np.roll(p, -1, axis=0) - p
    seg = np.sqrt(step[:, 0] * step[:, 0] + step[:, 1] * step[:, 1])  # (np.linalg.norm's sum, without its checks)
    total = float(seg.sum())
    m = int(min(max(round(total / spacing), 8), len(p)))
    u = np.zeros(len(p))
    np.cumsum(seg[:-1], out=u[1:])
    u *= m / total
    # the normal equations (A^T A + lambda D^T D) Q = A^T p, assembled and solved as the
    # band they are: a dense (K, M) design matrix and its products cost milliseconds (and
    # a threaded BLAS stalls on a busy machine), the band tens of microseconds
    band, rhs = _normal_equations(u, p, m, smoothing * (len(p) / m))
    return ClosedCurve(_solve_cyclic_band(band, rhs), total / m)


@functools.lru_cache(maxsize=8)
def _fine_weights(oversample: int) -> tuple[np.ndarray, ...]:
    """The four basis weights at t = r / oversample, r = 0 .. oversample - 1."""
    return tuple(_weights(np.arange(oversample) / oversample))


@functools.lru_cache(maxsize=256)
def _ring(m: int) -> np.ndarray:
    """(4, M) indices (j + i - 1) mod M: the control points that term i of segment j multiplies."""
    return (np.arange(m)[None, :] + np.arange(-1, 3)[:, None]) % m


def _fine_points(control: np.ndarray, oversample: int) -> np.ndarray:
    """(2, M * oversample): the x and y of C(k / oversample), k = 0 .. M * oversample - 1, as
    ``evaluate`` gives them (the same products summed in the same order), with the basis
    weights computed once: at a power of two, k / oversample - floor(k / oversample) is
    exactly r / oversample, r = k mod oversample."""
    m = len(control)
    w = _fine_weights(oversample)
    q = control[_ring(m)].transpose(2, 1, 0)  # (2, M, 4): the control points of segment j, term i
    pts = np.multiply.outer(q[..., 0], w[0])  # (2, M, oversample)
    for i in (1, 2, 3):
        pts = pts + np.multiply.outer(q[..., i], w[i])
    return pts.reshape(2, m * oversample)


def _points_and_tangents(control: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
    """(x, y, dx/du, dy/du) of C at u in [0, M), as two ``evaluate`` calls give them, gathered once."""
    m = len(control)
    j = np.floor(u).astype(np.int64)
    q = control[(j + np.arange(-1, 3)[:, None]) % m]  # (4, n, 2)
    w, dw = _basis(u - j)
    qx, qy = q[..., 0], q[..., 1]
    x = w[0] * qx[0] + w[1] * qx[1] + w[2] * qx[2] + w[3] * qx[3]
    y = w[0] * qy[0] + w[1] * qy[1] + w[2] * qy[2] + w[3] * qy[3]
    tx = dw[0] * qx[0] + dw[1] * qx[1] + dw[2] * qx[2] + dw[3] * qx[3]
    ty = dw[0] * qy[0] + dw[1] * qy[1] + dw[2] * qy[2] + dw[3] * qy[3]
    return x, y, tx, ty


def _closed_diff(v: np.ndarray) -> np.ndarray:
    """v[k + 1] - v[k] around the loop (np.roll(v, -1) - v)."""
    d = np.empty_like(v)
    np.subtract(v[1:], v[:-1], out=d[:-1])
    d[-1] = v[0] - v[-1]
    return d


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
    if oversample > 0 and oversample & (oversample - 1) == 0:
        x, y = _fine_points(curve.control, oversample)
    else:
        x, y = evaluate(curve, fine).T
    dx, dy = _closed_diff(x), _closed_diff(y)
    s = np.empty(len(fine) + 1)
    s[0] = 0.0
    np.cumsum(np.sqrt(dx * dx + dy * dy), out=s[1:])  # (np.linalg.norm's sum, without its checks)
    u = np.interp(np.arange(n) * (s[-1] / n), s, np.append(fine, float(m)))
    x, y, tx, ty = _points_and_tangents(curve.control, np.mod(u, m))
    length = np.sqrt(ty * ty + tx * tx)
    return np.stack([x, y], axis=1), np.stack([-ty / length, tx / length], axis=1), u
