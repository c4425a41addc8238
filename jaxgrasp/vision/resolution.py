"""What the camera resolves: the points of a boundary model whose normal the image determines.

A frame of 100x100 pixels cannot show a tip, a corner or a part thinner than a pixel or two:
the sub-pixel model (``subpixel.curve_boundary``) rounds them, and its normal there may be
off by tens of degrees from the real object's, while its points stay within a pixel of the
real outline. The robust closure test (``closure.robust_of_contacts``) assumes every contact's
normal is within its tolerance; at such points nothing bounds it.

The model's positional error is bounded (a fraction of a pixel, measured): the real outline
lies within ``radius_px`` of the model's points. So the real normal where a finger lands can
be any normal of the model within that radius: the point's *normal spread*

    spread_i = max over model points j with |x_j - x_i| <= radius_px of angle(a_i, a_j).

A point is *resolved* when its spread is at most ``max_spread_deg``: the image then fixes
its normal to that angle whatever the real geometry inside the radius. Near a corner the
spread is the corner's whole turn; at a tip or a thin part the radius reaches the other side
of the object, whose normals point the other way (spread near 180 degrees). An unresolved
point is not graspable (``Boundary.graspable``), so every solver (the GA, its polish,
``refine``, ``exhaustive``, certified tracking) and every record reads the same test.

The two constants are measured (``experiments/real_silhouettes.py``, docs/performance.md,
"Grasps on real silhouettes"): the real outline's distance from the model's points, and the
normal error of the resolved points, on DAVIS, MPEG-7, Kimia and CTC silhouettes at 100x100
and 200x200.

Everything here is host-side numpy, in pixels (the camera's unit), whatever the mm scale.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["Resolution", "DEFAULT_RESOLUTION", "normal_spread", "resolved_points"]

class Resolution(NamedTuple):
    """What the camera resolves (``resolved_points``).

    Fields:
      radius_px: the model's largest position error, pixels: the real outline lies within
        this distance of the model's points.
      max_spread_deg: the largest normal spread (degrees) of a point that may be a contact.
    """

    radius_px: float
    max_spread_deg: float


#: The sub-pixel model's default (measured: docs/performance.md, "Grasps on real silhouettes").
DEFAULT_RESOLUTION = Resolution(radius_px=1.5, max_spread_deg=10.0)


def normal_spread(points_px, normals, radius_px: float, reference=None) -> np.ndarray:
    """Per point, the largest angle (radians) between its normal and the normal of any point
    of ``reference`` within ``radius_px`` of it (Euclidean: across a thin part too).

    Args:
      points_px: (N, 2) the model's points, pixels (any orientation of the axes).
      normals: (N, 2) their unit normals (any consistent orientation).
      radius_px: the neighbourhood's radius (> 0).
      reference: (points, normals) of the curve to compare with, sampled densely enough that
        the radius holds neighbours (about a point a pixel); default the points themselves.

    Returns:
      (N,) float64 radians in [0, pi].

    >>> sq = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2]], float)
    >>> n = np.array([[0, 1], [0, 1], [0, 1], [0, 1], [-1, 0], [-1, 0]], float)
    >>> np.round(np.degrees(normal_spread(sq, n, 1.0)), 1).tolist()
    [0.0, 0.0, 0.0, 90.0, 90.0, 0.0]
    """
    if not float(radius_px) > 0:
        raise ValueError(f"radius_px must be > 0, got {radius_px!r}")
    p = np.asarray(points_px, np.float64)
    a = _unit(normals)
    q, b = (p, a) if reference is None else (np.asarray(reference[0], np.float64), _unit(reference[1]))
    n = len(p)
    if n == 0 or len(q) == 0:
        return np.zeros(n)
    # the pairs within the radius lie in neighbouring cells of a grid of cells radius_px wide:
    # a few pairs a point, not all N^2, found by one sorted search for all nine cells
    itself = q is p  # (the usual call: the cells and keys once)
    lo = p.min(axis=0) if itself else np.minimum(p.min(axis=0), q.min(axis=0))
    cell_p = np.floor((p - lo) / float(radius_px)).astype(np.int64) + 1
    cell_q = cell_p if itself else np.floor((q - lo) / float(radius_px)).astype(np.int64) + 1
    rows = int(cell_p[:, 1].max() if itself else max(cell_p[:, 1].max(), cell_q[:, 1].max())) + 2
    key = cell_p[:, 0] * rows + cell_p[:, 1]
    ref_key = key if itself else cell_q[:, 0] * rows + cell_q[:, 1]
    order = np.argsort(ref_key, kind="stable")
    near = (key[:, None] + (np.array([-1, 0, 1])[:, None] * rows + np.array([-1, 0, 1])).ravel()).ravel()  # (N * 9)
    cells = int(max(key.max(), ref_key.max())) + rows + 2  # every key of near is below this
    if cells <= 64 * (n + len(q)) + 65536:  # a table of the cells: where each one's points start, how many
        in_cell = np.bincount(ref_key, minlength=cells)
        count = in_cell[near]
        first = (np.cumsum(in_cell) - in_cell)[near]
    else:  # (a sparse grid: search the sorted keys)
        sorted_key = ref_key[order]
        first = np.searchsorted(sorted_key, near, "left")
        count = np.searchsorted(sorted_key, near, "right") - first
    per = count.reshape(n, 9).sum(axis=1)
    owner = np.repeat(np.arange(n), per)  # point i of each candidate pair, in order
    start = np.repeat(np.cumsum(count) - count, count)
    other = order[np.repeat(first, count) + np.arange(owner.size) - start]
    diff = p[owner] - q[other]
    d2 = diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1]
    cos = np.where(d2 <= float(radius_px) ** 2, a[owner, 0] * b[other, 0] + a[owner, 1] * b[other, 1], 1.0)
    lowest = np.ones(n)  # the smallest cosine to a neighbour's normal (none: 1)
    has = np.flatnonzero(per)
    if len(has):
        lowest[has] = np.minimum(np.minimum.reduceat(cos, (np.cumsum(per) - per)[has]), 1.0)
    return np.arccos(np.clip(lowest, -1.0, 1.0))


def resolved_points(points_px, normals, resolution: Resolution = DEFAULT_RESOLUTION, reference=None) -> np.ndarray:
    """Whether each point's normal is resolved (its ``normal_spread`` within the resolution's
    radius, against ``reference`` (default: the points), at most its ``max_spread_deg``):
    (N,) bool.

    >>> t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    >>> disc = np.c_[30 * np.cos(t), 30 * np.sin(t)]   # radius 30 px: resolved everywhere
    >>> bool(resolved_points(disc, -disc / 30).all())
    True
    >>> thin = np.r_[np.c_[np.arange(20.0), np.zeros(20)], np.c_[np.arange(19.0, -1, -1), np.ones(20)]]
    >>> nrm = np.r_[np.tile([0.0, 1.0], (20, 1)), np.tile([0.0, -1.0], (20, 1))]
    >>> int(resolved_points(thin, nrm).sum())           # a part one pixel wide: nowhere
    0
    """
    spread = normal_spread(points_px, normals, resolution.radius_px, reference)
    return spread <= np.radians(resolution.max_spread_deg)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
