"""Repairing an outline the front end traced or fitted that crosses or touches itself.

A region with a neck one pixel wide (two lobes that meet at a corner, leaves on a wall), or
a smooth curve fitted across such a neck, gives an outline whose edges cross or touch: not
a simple polygon, which ``Boundary.from_points`` rejects. :func:`largest_simple_loop` cuts
it at each crossing into two loops and keeps the one of larger area, until none is left:
the object's main body, without the lobe beyond the neck (which no finger could hold as one
object with it anyway). The points next to a cut are not graspable: the cut is no edge of
the object.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..boundary import self_crossing

__all__ = ["CUT_GUARD", "Repair", "largest_simple_loop"]

#: Points within this many places of a cut are marked not graspable.
CUT_GUARD = 2
#: The most cuts tried before giving up (a tangle, not a neck).
_MAX_CUTS = 64


class Repair(NamedTuple):
    """A repaired outline.

    Fields:
      keep: indices of the input's points kept, in order (a simple polygon).
      graspable: (len(keep),) bool, False next to the cuts.
      cuts: how many times it was cut.
    """

    keep: np.ndarray
    graspable: np.ndarray
    cuts: int


def _area(p: np.ndarray) -> float:
    return 0.5 * abs(float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])))


def largest_simple_loop(points) -> Repair | None:
    """Cut a closed polygon at its crossings and keep the largest simple loop.

    At the first crossing of edges i and j (i < j; edge k joins points k and k + 1), the
    polygon splits into the loop of points i+1..j and the loop of the rest; the larger
    in area is kept, and the test is repeated on it.

    Args:
      points: (N, 2) points in order, without two equal consecutive points.

    Returns:
      A :class:`Repair`, or None when the polygon is already simple or cannot be repaired
      (a loop of fewer than 4 points, or more than 64 cuts).

    >>> eight = np.array([[0, 0], [4, 0], [4, 4], [6, 6], [8, 6], [8, 8], [6, 8], [6, 6], [4, 4], [0, 4]], float)
    >>> r = largest_simple_loop(eight)  # a square with a small one hung at its corner (4, 4): the square
    >>> r.keep.tolist(), r.cuts
    ([0, 1, 8, 9], 1)
    """
    p = np.asarray(points, np.float64)
    idx = np.arange(len(p))
    guard = np.zeros(len(p), bool)  # True next to a cut
    cuts = 0
    while True:
        crossing = self_crossing(p[idx]) if len(idx) >= 3 else None
        if crossing is None:
            break
        if cuts >= _MAX_CUTS:
            return None
        i, j = crossing
        inner = np.arange(i + 1, j + 1)
        outer = np.concatenate([np.arange(j + 1, len(idx)), np.arange(0, i + 1)])
        keep = inner if _area(p[idx[inner]]) > _area(p[idx[outer]]) else outer
        guard[idx[[keep[0], keep[-1]]]] = True  # the new closing edge joins these two
        idx = _drop_repeats(p, idx[keep])  # (a touch at a shared point leaves it twice in a row)
        cuts += 1
        if len(np.unique(p[idx], axis=0)) < 4:
            return None
    if cuts == 0:
        return None
    # the outer loop's order starts after the cut: put the kept points back in input order
    idx = np.roll(idx, -int(np.argmin(idx)))
    near = np.zeros(len(idx), bool)
    marked = np.flatnonzero(guard[idx])
    for k in range(-CUT_GUARD, CUT_GUARD + 1):
        near[(marked + k) % len(idx)] = True
    return Repair(idx, ~near, cuts)


def _drop_repeats(p: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Drop kept points equal to the one before (also the last equal to the first)."""
    q = p[idx]
    same = np.all(q == np.roll(q, 1, axis=0), axis=1)
    return idx[~same] if same.any() and not same.all() else idx
