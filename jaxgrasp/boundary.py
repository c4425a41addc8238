"""Boundaries: ordered closed polygons in mm, padded into fixed-size buckets.

A :class:`Boundary` is a pytree (a ``NamedTuple``) of arrays, so it passes straight
through ``jax.jit`` and ``jax.vmap``. Every per-point array has the *bucket* length
(a multiple of 64) and ``count`` says how many entries are real; kernels index modulo
``count`` so padded slots are never read. Padded slots hold a copy of point
``j mod count`` so that even a careless reader sees valid geometry.

Conventions (DESIGN.md): units mm, x right, y up, the polygon counter-clockwise
(interior on the left), no repeated consecutive points.

Everything here that builds a boundary runs on the host in numpy (it validates input
and raises ``ValueError``); the result holds ``jax`` arrays.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import jax

import numpy as np

BUCKET_MULTIPLE = 64
#: The largest bucket allowed by default (points per boundary).
MAX_BUCKET = 4096
#: Default normal smoothing window k (measured on pixel boundaries: docs/performance.md,
#: "Normals").
DEFAULT_WINDOW = 3
#: The fields with one entry per point (padded to the bucket); the others are per boundary.
PER_POINT_FIELDS = frozenset({"points", "normals", "moments", "arclength", "freedom_start", "freedom_width",
                              "turn_rate"})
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

    # ------------------------------------------------------------------ building
    @classmethod
    def from_points(
        cls,
        points_mm,
        *,
        normals=None,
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
            distinct points, has zero area, or does not fit ``max_bucket``/``bucket``;
            if ``normals`` do not match the points, are zero, or point outward.

        >>> b = Boundary.from_points([[0, 0], [10, 0], [10, 10], [0, 10]], window=1)
        >>> int(b.count), b.points.shape, [float(v) for v in b.centroid]
        (4, (64, 2), [5.0, 5.0])
        >>> [float(v) for v in b.normals[0]]  # corner (0,0): left normal of (0,10)-(10,0)... inward
        [0.7071067690849304, 0.7071067690849304]
        """
        pts, kept = _clean_points(points_mm)
        n = len(pts)
        if window < 1 or not isinstance(window, (int, np.integer)):
            raise ValueError(f"window must be a positive integer, got {window!r}")
        if bucket is None:
            bucket = bucket_for(n)
        if bucket % BUCKET_MULTIPLE or bucket <= 0:
            raise ValueError(f"bucket must be a positive multiple of {BUCKET_MULTIPLE}, got {bucket}")
        if n > bucket or bucket > max_bucket:
            raise ValueError(
                f"boundary has {n} points, more than the bucket/limit allows "
                f"(bucket {bucket}, max_bucket {max_bucket}); resample it to fewer points"
            )
        given = None if normals is None else _clean_normals(normals, kept, pts)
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
    if len(boundaries) == 0:
        raise ValueError("pad_boundaries needs at least one boundary")
    built = [
        b.to_host() if isinstance(b, Boundary)
        else Boundary.from_points(b, _host=True, **kwargs)
        for b in boundaries
    ]
    for b in built:
        if b.is_batched:
            raise ValueError("pad_boundaries takes unbatched boundaries")
    target = bucket if bucket is not None else max(b.bucket for b in built)
    built = [b.repad(target) for b in built]
    lead = (len(built),) if shape is None else tuple(shape)
    if math.prod(lead) != len(built):
        raise ValueError(f"shape {lead} does not hold {len(built)} boundaries")
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs).reshape(lead + xs[0].shape), *built)
    return jax.device_put(stacked)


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
    if area < 0:  # make it counter-clockwise, keeping point 0 first
        order = np.concatenate([[0], np.arange(len(pts) - 1, 0, -1)])
        pts, kept = pts[order], kept[order]
    return pts, kept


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
