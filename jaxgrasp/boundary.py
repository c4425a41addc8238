"""Boundaries: ordered closed polygons in mm, padded into fixed-size buckets.

A :class:`Boundary` is a pytree (a ``NamedTuple``) of arrays, so it passes straight
through ``jax.jit`` and ``jax.vmap``. Every per-point array has the *bucket* length
(a multiple of 64) and ``count`` says how many entries are real; kernels index modulo
``count`` so padded slots are never read. Padded slots hold a copy of point
``j mod count`` so that even a careless reader sees valid geometry.

Conventions (docs/design.md): units mm, x right, y up, the polygon counter-clockwise
(interior on the left), no repeated consecutive points.

Everything here that builds a boundary runs on the host in numpy (it validates input
and raises ``ValueError``); the result holds ``jax`` arrays.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import jax

import numpy as np

from .checks import is_frame_boundary, wrong_type
# (defined where the command line can read them without JAX)
from .choices import BUCKET_MULTIPLE, DEFAULT_WINDOW, MAX_BUCKET
#: The fields with one entry per point (padded to the bucket); the others are per boundary.
PER_POINT_FIELDS = frozenset({"points", "normals", "moments", "arclength", "freedom_start", "freedom_width",
                              "turn_rate", "graspable"})
#: ``turn_rate`` looks this far (mm) along the boundary on either side of a point: the
#: largest contact slide a robust closure test may assume (closure.wrench_perturbation).
TURN_REACH_MM = 1.0


def bucket_for(n: int, multiple: int = BUCKET_MULTIPLE) -> int:
    """The smallest multiple of ``multiple`` that holds ``n`` points.

    >>> bucket_for(226), bucket_for(64), bucket_for(1)
    (256, 64, 64)
    """
    return max(multiple, -(-int(n) // multiple) * multiple)


class Boundary(NamedTuple):
    """A closed CCW boundary padded to a bucket, with its derived geometry.

    Fields (a batch of boundaries carries a leading axis on every field):
      points:     (bucket, 2) boundary points in mm; slots >= count are padding.
      normals:    (bucket, 2) inward unit normals, a_i = left normal of x[i+k] - x[i-k].
      count:      () int32, the number of real points N.
      centroid:   (2,) area centroid c of the polygon (centre of gravity).
      rho:        () max |x_i - c|, the torque arm that makes wrenches unit-free.
      moments:    (bucket,) m_i = (x_i - c) x a_i (z component); > 0 is counter-clockwise.
      arclength:  (bucket,) arc length from point 0 to point i along the polygon, mm.
      perimeter:  () polygon perimeter, mm.
      area:       () polygon area, mm^2 (> 0).
      freedom_start: (bucket,) angle (rad) of x_i - x_{i-k}: start of the freedom arc.
      freedom_width: (bucket,) CCW width (rad) of the freedom arc, from x_i - x_{i-k}
                  to x_i - x_{i+k}; pi on a straight edge, pi + turn at a corner.
      turn_rate:  (bucket,) rad/mm, the fastest the normal turns along the boundary within
                  TURN_REACH_MM of point i (how far a contact's normal can swing when the
                  contact slides: closure.wrench_perturbation).
      graspable:  (bucket,) bool, whether point i may be a contact. False where the point
                  is not the object's boundary (e.g. the frame's edge cutting an object
                  off: ``vision`` marks it); every solver's feasibility counts a contact on
                  such a point as a violated constraint (``objective.terms_of_contacts``).
    """

    points: jax.Array
    normals: jax.Array
    count: jax.Array
    centroid: jax.Array
    rho: jax.Array
    moments: jax.Array
    arclength: jax.Array
    perimeter: jax.Array
    area: jax.Array
    freedom_start: jax.Array
    freedom_width: jax.Array
    turn_rate: jax.Array
    graspable: jax.Array

    # ------------------------------------------------------------------ building
    @classmethod
    def from_points(
        cls,
        points_mm,
        *,
        normals=None,
        graspable=None,
        window: int = DEFAULT_WINDOW,
        bucket: int | None = None,
        max_bucket: int = MAX_BUCKET,
        _host: bool = False,
    ) -> "Boundary":
        """Build a boundary from an ordered closed point list in mm.

        The list may be clockwise or counter-clockwise (it is made CCW), may repeat its
        first point at the end, and may contain consecutive duplicates (removed).

        Args:
          points_mm: (N, 2) array-like of x, y in mm, in order along the boundary.
          normals: optional (N, 2) inward normals of the points (e.g. of a smooth curve the
            points were sampled from, ``vision.subpixel``); they follow the points through
            the clean-up and are normalised. Default: window-k normals.
          window: the normal smoothing window k >= 1: a_i is the left normal of
            x[i+k] - x[i-k] (also the window of the freedom arcs). Pixel boundaries need
            k > 1 (docs/performance.md, "Normals").
          bucket: the padded length; default the smallest multiple of 64 >= N.
          max_bucket: the largest bucket allowed.

        Returns:
          A ``Boundary`` with jax arrays.

        Raises:
          ValueError: if the input is not (N, 2), holds NaN or inf, has fewer than 4
            distinct points, has zero area, is not a simple polygon (two of its edges
            cross, touch or overlap: ``self_crossing``), or does not fit
            ``max_bucket``/``bucket`` (the message says how to resample it);
            if ``normals`` do not match the points, are zero, or point outward; if
            ``graspable`` does not have one entry per point.

        >>> b = Boundary.from_points([[0, 0], [10, 0], [10, 10], [0, 10]], window=1)
        >>> int(b.count), b.points.shape, [float(v) for v in b.centroid]
        (4, (64, 2), [5.0, 5.0])
        >>> [float(v) for v in b.normals[0]]  # corner (0,0): left normal of (0,10)-(10,0)... inward
        [0.7071067690849304, 0.7071067690849304]
        >>> sq = [[0, 0], [10, 0], [10, 10], [0, 10]]
        >>> Boundary.from_points(sq, graspable=[True, False, True, True], window=1).graspable[:4].tolist()
        [True, False, True, True]
        """
        pts, kept = _clean_points(points_mm)
        n = len(pts)
        if window < 1 or not isinstance(window, (int, np.integer)):
            raise ValueError(f"window must be a positive integer, got {window!r}")
        if bucket is None:
            bucket = bucket_for(n)
        if bucket % BUCKET_MULTIPLE or bucket <= 0:
            raise ValueError(f"bucket must be a positive multiple of {BUCKET_MULTIPLE}, got {bucket}")
        if n > max_bucket:
            raise ValueError(
                f"boundary has {n} points, more than max_bucket {max_bucket} allows: resample it to fewer "
                f"points, about {_spacing_to_fit(pts, max_bucket)} mm apart or more (a camera frame's: "
                "vision.frame_boundary(..., resample_mm=...) or boundaries_from_frames(..., resample_mm=...), "
                "--resample-mm MM on the command line; a point list: vision.resample(points_mm, spacing_mm)), "
                "or raise max_bucket"
            )
        if n > bucket:
            raise ValueError(f"boundary has {n} points, more than bucket {bucket} holds: pass bucket={bucket_for(n)} "
                             "or more, or resample it to fewer points")
        if bucket > max_bucket:
            raise ValueError(f"bucket {bucket} is above max_bucket {max_bucket}: pass a smaller bucket or raise "
                             "max_bucket")
        given = None if normals is None else _clean_normals(normals, kept, pts)
        mask = np.ones(n, bool) if graspable is None else _clean_mask(graspable, kept, points_mm)
        geom = _geometry(pts, int(window), given)
        idx = np.arange(bucket) % n
        f32 = np.float32
        host = cls(
            points=pts[idx].astype(f32),
            normals=geom["normals"][idx].astype(f32),
            count=np.int32(n),
            centroid=geom["centroid"].astype(f32),
            rho=f32(geom["rho"]),
            moments=geom["moments"][idx].astype(f32),
            arclength=geom["arclength"][idx].astype(f32),
            perimeter=f32(geom["perimeter"]),
            area=f32(geom["area"]),
            freedom_start=geom["freedom_start"][idx].astype(f32),
            freedom_width=geom["freedom_width"][idx].astype(f32),
            turn_rate=geom["turn_rate"][idx].astype(f32),
            graspable=mask[idx],
        )
        return host if _host else jax.device_put(host)  # one transfer for all fields

    # ------------------------------------------------------------------ helpers
    @property
    def bucket(self) -> int:
        """The padded length (the last-but-one axis of ``points``)."""
        return int(self.points.shape[-2])

    @property
    def is_batched(self) -> bool:
        """Whether the fields carry leading batch axes."""
        return self.points.ndim > 2

    def valid_points(self) -> np.ndarray:
        """The N real points of an unbatched boundary, as a numpy array (host)."""
        if self.is_batched:
            raise ValueError("valid_points() takes one boundary; index the batch first")
        return np.asarray(self.points)[: int(self.count)]

    def repad(self, bucket: int) -> "Boundary":
        """The same boundary (or batch, any leading axes) in another bucket.

        Padded slots hold point ``j mod count`` again. Host arrays stay on the host and
        device arrays come back as device arrays.

        >>> b = Boundary.from_points([[0, 0], [10, 0], [10, 10], [0, 10]], window=1)
        >>> b.repad(128).points.shape, pad_boundaries([b, b]).repad(128).points.shape
        ((128, 2), (2, 128, 2))
        """
        counts = np.asarray(self.count)
        if bucket % BUCKET_MULTIPLE or bucket <= 0 or bucket < int(counts.max()):
            raise ValueError(f"bucket {bucket} is not a multiple of {BUCKET_MULTIPLE} holding "
                             f"{int(counts.max())} points")
        if bucket == self.bucket:
            return self
        lead = counts.shape
        idx = np.arange(bucket) % counts[..., None]  # (..., bucket)
        on_host = isinstance(self.points, np.ndarray)

        def take(val, name):
            val = np.asarray(val)
            if name not in PER_POINT_FIELDS:
                return val
            per = idx.reshape(lead + (bucket,) + (1,) * (val.ndim - len(lead) - 1))
            return np.take_along_axis(val, per, axis=len(lead))

        out = Boundary(**{name: take(val, name) for name, val in self._asdict().items()})
        return out if on_host else jax.device_put(out)

    def to_host(self) -> "Boundary":
        """The boundary with numpy arrays (cheap to index and edit on the host)."""
        return jax.tree_util.tree_map(np.asarray, self)

    def select(self, i) -> "Boundary":
        """Boundary ``i`` (or a sub-batch for a slice/array) of a batch."""
        if not self.is_batched:
            raise ValueError("select() takes a batch of boundaries")
        return jax.tree_util.tree_map(lambda x: x[i], self)

    @property
    def batch_size(self) -> int:
        """The number of boundaries in a batch (1 for an unbatched boundary)."""
        return math.prod(self.points.shape[:-2])

    def all_graspable(self) -> bool:
        """Whether every point (of every boundary of a batch) may be a contact (host: the
        mask is copied from the device). The solvers then skip gathering the mask per
        generation (``GAStructure.masked``).

        >>> Boundary.from_points([[0, 0], [10, 0], [10, 10], [0, 10]], window=1).all_graspable()
        True
        """
        return bool(np.all(np.asarray(self.graspable)))


def pad_boundaries(boundaries: Sequence, *, bucket: int | None = None, shape: tuple | None = None,
                   **kwargs) -> Boundary:
    """Stack boundaries of different lengths into one batch on one bucket.

    Args:
      boundaries: ``Boundary`` objects (unbatched) or (N, 2) point arrays in mm (those are
        built with ``Boundary.from_points(points, **kwargs)``).
      bucket: the common bucket; default the largest bucket among them.
      shape: the batch's leading axes (default ``(len(boundaries),)``), e.g. (S, T) for S
        sequences of T frames (``track``).

    Returns:
      A batched ``Boundary``: every field has the leading axes ``shape``.

    >>> sq = [[0, 0], [10, 0], [10, 10], [0, 10]]
    >>> batch = pad_boundaries([sq, [[0, 0], [20, 0], [20, 5], [10, 9], [0, 5]]], window=1)
    >>> batch.points.shape, [int(c) for c in batch.count]
    ((2, 64, 2), [4, 5])
    >>> pad_boundaries([sq] * 6, shape=(2, 3), bucket=128, window=1).points.shape
    (2, 3, 128, 2)
    """
    what = "a sequence of jaxgrasp.Boundary objects or (N, 2) point arrays in mm"
    if isinstance(boundaries, Boundary):
        raise TypeError(wrong_type("pad_boundaries", "boundaries", boundaries, what,
                                   "pass [b]; a batch is padded already: .repad(bucket) changes its bucket"))
    if getattr(boundaries, "ndim", 3) < 3:
        raise TypeError(wrong_type("pad_boundaries", "boundaries", boundaries, what,
                                   f"of shape {boundaries.shape}: one boundary's points are [points]"))
    if isinstance(boundaries, (str, bytes, dict)) or not hasattr(boundaries, "__iter__"):
        raise TypeError(wrong_type("pad_boundaries", "boundaries", boundaries, what))
    boundaries = list(boundaries)
    if len(boundaries) == 0:
        raise ValueError("pad_boundaries needs at least one boundary")
    built = [_padded_item(i, b, kwargs) for i, b in enumerate(boundaries)]
    target = bucket if bucket is not None else max(b.bucket for b in built)
    built = [b.repad(target) for b in built]
    lead = (len(built),) if shape is None else tuple(shape)
    if math.prod(lead) != len(built):
        raise ValueError(f"shape {lead} does not hold {len(built)} boundaries")
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs).reshape(lead + xs[0].shape), *built)
    return jax.device_put(stacked)


def _padded_item(i: int, item, kwargs: dict) -> Boundary:
    """Item ``i`` of ``pad_boundaries``' list as an unbatched host ``Boundary``."""
    if isinstance(item, Boundary):
        if item.is_batched:
            raise ValueError(f"pad_boundaries takes unbatched boundaries: boundary {i} is a batch of shape "
                             f"{tuple(item.points.shape[:-2])} (its .select(j) are unbatched)")
        return item.to_host()
    if is_frame_boundary(item) or isinstance(item, (str, bytes, dict)) or not hasattr(item, "__len__"):
        raise TypeError(wrong_type("pad_boundaries", f"boundary {i}", item,
                                   "a jaxgrasp.Boundary or an (N, 2) array of points in mm"))
    try:
        return Boundary.from_points(item, _host=True, **kwargs)
    except ValueError as err:  # (which of the boundaries it is)
        raise ValueError(f"pad_boundaries: boundary {i}: {err}") from None


# ---------------------------------------------------------------------- host maths
def _clean_points(points_mm) -> np.ndarray:
    try:
        pts = np.asarray(points_mm, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"boundary points must be numbers: {err}") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"boundary points must have shape (N, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.sum(~np.isfinite(pts).all(axis=1)))
        raise ValueError(f"boundary has {bad} point(s) with NaN or inf")
    if len(pts) == 0:
        raise ValueError("boundary has no points")
    # drop consecutive duplicates, including a closing point equal to the first
    keep = np.ones(len(pts), bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    kept = np.flatnonzero(keep)
    pts = pts[keep]
    while len(pts) > 1 and np.all(pts[-1] == pts[0]):  # closing copies of point 0
        pts, kept = pts[:-1], kept[:-1]
    if len(np.unique(pts, axis=0)) < 4:
        raise ValueError(
            f"boundary needs at least 4 distinct points, got {len(np.unique(pts, axis=0))}"
        )
    area = _signed_area(pts)
    scale = np.ptp(pts, axis=0).max()
    if abs(area) <= 1e-12 * max(scale, 1e-300) ** 2:
        raise ValueError("boundary has zero area (its points are collinear or it folds onto itself)")
    crossing = self_crossing(pts)
    if crossing is not None:  # (before the reorientation: the edges are named by the input's points)
        (i, j), nxt = crossing, np.roll(kept, -1)
        raise ValueError(
            f"boundary is not a simple polygon: its edges {kept[i]} (points {kept[i]} -> {nxt[i]}) and "
            f"{kept[j]} (points {kept[j]} -> {nxt[j]}) cross, touch or overlap (the first such pair). Pass "
            "the points in order along the outline, once around, without the outline crossing or touching "
            "itself (two swapped points or a figure-eight cross; a point visited twice touches)"
        )
    if area < 0:  # make it counter-clockwise, keeping point 0 first
        order = np.concatenate([[0], np.arange(len(pts) - 1, 0, -1)])
        pts, kept = pts[order], kept[order]
    return pts, kept


#: Two edges meet where a cross product of their points is within this, relative to the
#: polygon's size squared: far above the rounding of float64 coordinates (taken from the
#: polygon's corner), far below any gap a boundary's points have.
CROSSING_RTOL = 1e-12
#: Candidate pairs of edges tested at once by ``self_crossing`` (bounds its memory).
CROSSING_CHUNK = 1 << 20


def self_crossing(points) -> tuple[int, int] | None:
    """The first two edges of a closed polygon that cross, touch or overlap; None when it
    is simple (what ``Boundary.from_points`` requires).

    Edge i joins point i to point i + 1 (the last to point 0). Adjacent edges share an
    endpoint, which is no crossing; any other two edges may not meet at all: a proper
    crossing, a point on another edge, a point visited twice and a collinear overlap make
    the polygon non-simple (a spike of zero width, an edge folding back along the one
    before, puts the next edge's start on it). "First" is the smallest pair (i, j), i < j,
    in lexicographic order.

    Only edges whose bounding boxes share a cell of a uniform grid (cells about an edge
    long, larger where long edges would span too many) are compared, so a boundary costs
    O(N log N), not the N^2 / 2 pairs (about 1 ms for 4,096 points, 0.2 ms for 300).

    Args:
      points: (N, 2) array, N >= 3, without two equal consecutive points.

    Returns:
      (i, j) with i < j, or None.

    >>> self_crossing([[0, 0], [2, 0], [2, 2], [0, 2]]) is None
    True
    >>> self_crossing([[0, 0], [2, 2], [2, 0], [0, 2]])  # a bow tie: edges 0 and 2 cross
    (0, 2)
    """
    p = np.asarray(points, np.float64)
    n = len(p)
    p = p - p.min(axis=0)  # (the rounding of the cross products then scales with the polygon)
    a, b = p, np.roll(p, -1, axis=0)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    scale = float(p.max())
    tol = CROSSING_RTOL * scale * scale
    cell = max(float(np.mean(np.linalg.norm(b - a, axis=1))), 1e-9 * scale)
    while True:  # at most 8 cells an edge on average (a few long edges among short ones: coarser)
        first_cell = np.floor(lo / cell).astype(np.int64)
        span = np.floor(hi / cell).astype(np.int64) - first_cell + 1
        per = span[:, 0] * span[:, 1]
        if per.sum() <= 8 * n:
            break
        cell *= 2.0
    total = int(per.sum())
    # one entry per (edge, cell of its box), sorted by cell
    edge = np.repeat(np.arange(n), per)
    local = np.arange(total) - np.repeat(np.cumsum(per) - per, per)
    cx = first_cell[edge, 0] + local % span[edge, 0]
    cy = first_cell[edge, 1] + local // span[edge, 0]
    key = cx * (int(cy.max()) + 1) + cy
    order = np.argsort(key, kind="stable")
    key, edge = key[order], edge[order]
    # entry e pairs with the entries after it in its cell
    starts = np.flatnonzero(np.diff(key)) + 1
    cell_end = np.repeat(np.append(starts, total), np.diff(np.concatenate([[0], starts, [total]])))
    count = cell_end - np.arange(total) - 1
    cum = np.cumsum(count)
    cuts = np.searchsorted(cum, np.arange(CROSSING_CHUNK, int(cum[-1]), CROSSING_CHUNK))
    found = []
    for e0, e1 in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [total]])):
        cnt = count[e0:e1]
        first = np.repeat(np.arange(e0, e1), cnt)
        second = first + 1 + np.arange(len(first)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        i, j = edge[first], edge[second]
        i, j = np.minimum(i, j), np.maximum(i, j)
        near = (j - i > 1) & ~((i == 0) & (j == n - 1))  # adjacent edges share an endpoint
        near &= np.all(lo[i] <= hi[j], axis=1) & np.all(lo[j] <= hi[i], axis=1)
        i, j = i[near], j[near]
        meet = _segments_meet(a[i], b[i], a[j], b[j], tol)
        if meet.any():
            k = int(np.min(i[meet] * n + j[meet]))
            found.append((k // n, k % n))
    return min(found) if found else None


def _segments_meet(a, b, c, d, tol: float) -> np.ndarray:
    """Whether segments ab and cd (arrays (K, 2)) share a point; a cross product within
    ``tol`` counts as collinear."""

    def side(p, q, r):
        o = (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])
        return np.where(np.abs(o) <= tol, 0.0, np.sign(o))

    def on(p, q, r):  # r, collinear with pq, lies on the segment pq
        return np.all((np.minimum(p, q) <= r) & (r <= np.maximum(p, q)), axis=1)

    s1, s2, s3, s4 = side(a, b, c), side(a, b, d), side(c, d, a), side(c, d, b)
    proper = (s1 * s2 < 0) & (s3 * s4 < 0)
    return (proper | ((s1 == 0) & on(a, b, c)) | ((s2 == 0) & on(a, b, d))
            | ((s3 == 0) & on(c, d, a)) | ((s4 == 0) & on(c, d, b)))


def _clean_normals(normals, kept: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Given normals, following the points through ``_clean_points`` (``kept``), normalised."""
    a = np.asarray(normals, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) <= int(kept.max()):
        raise ValueError(f"normals must have shape (N, 2) like the points, got {a.shape}")
    a = a[kept]
    norm = np.linalg.norm(a, axis=1)
    if not np.all(np.isfinite(a)) or np.any(norm == 0):
        raise ValueError("normals must be finite and non-zero")
    a = a / norm[:, None]
    chord = np.roll(pts, -1, axis=0) - np.roll(pts, 1, axis=0)
    left = np.stack([-chord[:, 1], chord[:, 0]], axis=1)
    if np.sum(np.einsum("ij,ij->i", a, left)) <= 0:
        raise ValueError("normals must point inward (to the left of a counter-clockwise boundary)")
    return a


def _clean_mask(graspable, kept: np.ndarray, points_mm) -> np.ndarray:
    """A given per-point mask, following the points through ``_clean_points`` (``kept``).

    A point the clean-up removes is a copy of one it keeps (the point before it, or point 0
    for a closing copy); the kept point is graspable only if every copy of it was."""
    raw = np.asarray(points_mm, dtype=np.float64)
    g = np.asarray(graspable)
    if g.shape != (len(raw),):
        raise ValueError(f"graspable must have one entry per point, shape ({len(raw)},), got {g.shape}")
    g = g.astype(bool)
    distinct = np.ones(len(raw), bool)
    distinct[1:] = np.any(raw[1:] != raw[:-1], axis=1)
    rep = np.maximum.accumulate(np.where(distinct, np.arange(len(raw)), 0))  # the run's first point
    is_kept = np.zeros(len(raw), bool)
    is_kept[kept] = True
    rep = np.where(is_kept[rep], rep, 0)  # the closing copies of point 0 (always kept)
    folded = np.ones(len(raw), bool)
    np.logical_and.at(folded, rep, g)
    return folded[kept]


def _spacing_to_fit(pts: np.ndarray, limit: int) -> str:
    """A resampling spacing (mm, two digits, rounded up) that leaves a polygon at most about
    95% of ``limit`` points (room for the resampler's rounding)."""
    need = float(np.sum(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1))) / (0.95 * limit)
    digit = 10.0 ** (math.floor(math.log10(need)) - 1)
    return f"{math.ceil(need / digit) * digit:g}"


def _signed_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(norm > 0, norm, 1.0)


def _turn_rate(normals: np.ndarray, pts: np.ndarray, reach: float = TURN_REACH_MM) -> np.ndarray:
    """Per point, the largest rate (rad/mm) at which the normal turns on a segment within
    ``reach`` mm along the boundary (between two points the normal is taken to turn
    uniformly; segment i runs from point i to point i + 1).

    >>> sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    >>> n = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) / np.sqrt(2)
    >>> np.round(_turn_rate(n, sq, reach=1.0), 3).tolist()  # pi/2 over every 4 mm side
    [0.393, 0.393, 0.393, 0.393]
    """
    nxt = np.roll(normals, -1, axis=0)
    turn = np.abs(np.arctan2(normals[:, 0] * nxt[:, 1] - normals[:, 1] * nxt[:, 0],
                             np.einsum("ij,ij->i", normals, nxt)))
    seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    rate = turn / np.maximum(seg, 1e-12)
    out = np.maximum(rate, np.roll(rate, 1))  # the segments that start and end at point i
    behind = np.zeros(len(pts))  # arc length from point i back to the end of segment i - k
    ahead = seg.copy()  # arc length from point i to the start of segment i + k
    for k in range(1, len(pts)):
        if k > 1:
            behind = behind + np.roll(seg, k - 1)
        reach_behind, reach_ahead = behind < reach, ahead < reach
        if not (reach_behind.any() or reach_ahead.any()):
            break
        out = np.maximum(out, np.where(reach_behind, np.roll(rate, k), 0.0))
        out = np.maximum(out, np.where(reach_ahead, np.roll(rate, -k), 0.0))
        ahead = ahead + np.roll(seg, -k)
    return out


def _geometry(pts: np.ndarray, window: int, given_normals: np.ndarray | None = None) -> dict:
    n = len(pts)
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    centroid = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
    k = min(window, max(1, (n - 1) // 2))
    ahead = np.roll(pts, -k, axis=0)  # x[i+k]
    behind = np.roll(pts, k, axis=0)  # x[i-k]
    chord = ahead - behind
    # a chord of zero length (a spike folding back on itself): fall back to window 1
    degenerate = np.linalg.norm(chord, axis=1) == 0
    if degenerate.any():
        chord[degenerate] = (np.roll(pts, -1, axis=0) - np.roll(pts, 1, axis=0))[degenerate]
    normals = _unit(np.stack([-chord[:, 1], chord[:, 0]], axis=1)) + 0.0  # left normal = inward
    if given_normals is not None:
        normals = given_normals
    rel = pts - centroid
    moments = rel[:, 0] * normals[:, 1] - rel[:, 1] * normals[:, 0]
    seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    arclength = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    back = pts - behind    # direction of x_i - x_{i-k}: start of the freedom arc
    fwd = pts - ahead      # direction of x_i - x_{i+k}: its end
    start = np.arctan2(back[:, 1], back[:, 0])
    end = np.arctan2(fwd[:, 1], fwd[:, 0])
    width = np.mod(end - start, 2 * np.pi)
    return dict(
        normals=normals,
        centroid=centroid,
        rho=float(np.max(np.linalg.norm(rel, axis=1))),
        moments=moments,
        arclength=arclength,
        perimeter=float(seg.sum()),
        area=float(area),
        freedom_start=start,
        freedom_width=width,
        turn_rate=_turn_rate(normals, pts),
    )
