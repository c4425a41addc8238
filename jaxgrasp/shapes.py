"""The paper's synthetic, slowly deforming polygons (section 4, "Simulation").

Dutta et al. (2007) tested the regrasp planner on 200 synthetic shapes: closed objects
"constructed using straight line segments", which deform slowly: "each time a side of the
object was expanded by dividing it into two or more segments and expanding it" (a rectangle
slowly grows towards an octagon; it never jumps to a circle). This module rebuilds that
suite, deterministically for a seed, in plain numpy (host code, no I/O):

* :func:`starting_polygon` draws a rectangle, a triangle or an irregular (convex or
  concave, star-shaped) polygon whose diameter (largest vertex-to-vertex distance) is
  ``size_mm`` = 55..100 mm by default, inside the paper's 100 x 100-pixel (1 mm/pixel)
  field of view;
* :func:`deform_step` is one step of the paper's deformation: one side, chosen with a
  probability proportional to its length, is split into 2 or 3 segments and the new
  vertices are pushed outward (along the side's outward normal) by a few mm. The step is
  rejected and redrawn unless the polygon stays simple (non-self-intersecting, with a
  clearance between non-adjacent sides), its diameter stays <= 120 mm and its area grows by
  at most 12%; the new polygon contains the old one, so consecutive frames overlap strongly;
* :func:`sample_polygon` samples the polygon like a camera: a point every ~``spacing_mm``
  along each side (the gap is never larger than ``spacing_mm``), vertices included;
* :func:`synthetic_suite` chains them: ``n_sequences`` sequences of ``frames`` frames
  (20 x 10 = 200 shapes by default), frame 0 the starting polygon and frame t the result of
  t deformation steps.

Everything is counter-clockwise (interior on the left), in mm, x right, y up, without
repeated consecutive points and without a closing duplicate (docs/design.md).

>>> suite = synthetic_suite(0)
>>> len(suite), len(suite.sequences), len(suite.sequences[0])
(200, 20, 10)
>>> suite.kinds[:3]
('rectangle', 'triangle', 'polygon')
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import jax
import numpy as np

from .boundary import Boundary, bucket_for, pad_boundaries

__all__ = [
    "KINDS",
    "SyntheticSuite",
    "deform_step",
    "diameter",
    "is_simple",
    "polygon_area",
    "polygon_clearance",
    "sample_polygon",
    "starting_polygon",
    "synthetic_suite",
]

#: The starting kinds, cycled over the sequences of a suite.
KINDS = ("rectangle", "triangle", "polygon")

#: Default field-of-view centre (mm): the middle of a 120 mm square.
_CENTRE = np.array([60.0, 60.0])


# ---------------------------------------------------------------------- geometry
def polygon_area(vertices) -> float:
    """Signed area (shoelace formula) of a closed polygon, mm^2; > 0 iff CCW.

    Args:
      vertices: (n, 2) vertices in order, without a closing duplicate.

    Returns:
      ``0.5 * sum_i (x_i y_{i+1} - x_{i+1} y_i)`` as a float.

    >>> polygon_area([[0, 0], [2, 0], [2, 1], [0, 1]])
    2.0
    """
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def diameter(points) -> float:
    """The largest distance between two of the points (the size "across"), mm.

    >>> diameter([[0, 0], [3, 0], [3, 4]])
    5.0
    """
    p = np.asarray(points, dtype=np.float64)
    d = p[:, None, :] - p[None, :, :]
    return float(np.sqrt(np.max(np.einsum("ijk,ijk->ij", d, d))))


def _ccw(vertices) -> np.ndarray:
    v = np.array(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
        raise ValueError(f"a polygon needs vertices of shape (n >= 3, 2), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("polygon vertices hold NaN or inf")
    if polygon_area(v) < 0:  # clockwise: reverse, keeping vertex 0 first
        v = np.concatenate([v[:1], v[:0:-1]])
    return v


def _point_segment_distance(p, a, b):
    """Distance from points p to segments [a, b] (all broadcast, shape (..., 2))."""
    ab = b - a
    denom = np.einsum("...k,...k->...", ab, ab)
    t = np.einsum("...k,...k->...", p - a, ab) / np.where(denom > 0, denom, 1.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[..., None] * ab
    return np.linalg.norm(p - q, axis=-1)


def polygon_clearance(vertices) -> float:
    """The smallest distance between two non-adjacent sides of a closed polygon, mm.

    Two sides that cross or touch are at distance 0, so a polygon is simple (not
    self-intersecting) iff this is > 0 and no two adjacent sides fold back onto each other.
    A triangle has no non-adjacent sides: its clearance is ``inf``.

    Args:
      vertices: (n, 2) polygon vertices in order, without a closing duplicate.

    Returns:
      ``min over non-adjacent sides (i, j) of dist(side_i, side_j)``, where the distance of
      two segments is 0 if they properly cross, else the least endpoint-to-segment distance.

    >>> polygon_clearance([[0, 0], [10, 0], [10, 10], [0, 10]])
    10.0
    >>> polygon_clearance([[0, 0], [10, 10], [10, 0], [0, 10]])  # a bow tie
    0.0
    """
    v = np.asarray(vertices, dtype=np.float64)
    n = len(v)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # the last and the first side are adjacent
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return float("inf")
    a, b = v[i], v[(i + 1) % n]
    c, d = v[j], v[(j + 1) % n]

    def orient(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    crossing = (o1 * o2 < 0) & (o3 * o4 < 0)
    dist = np.minimum.reduce([
        _point_segment_distance(a, c, d),
        _point_segment_distance(b, c, d),
        _point_segment_distance(c, a, b),
        _point_segment_distance(d, a, b),
    ])
    return float(np.min(np.where(crossing, 0.0, dist)))


def is_simple(vertices, *, clearance_mm: float = 0.0) -> bool:
    """Whether a closed polygon is simple (no two sides cross, touch or overlap).

    Args:
      vertices: (n, 2) vertices in order, without a closing duplicate.
      clearance_mm: also require non-adjacent sides to be more than this far apart.

    Returns:
      True iff all vertices are distinct, no two adjacent sides fold back onto each other
      and :func:`polygon_clearance` is ``> clearance_mm``.

    >>> is_simple([[0, 0], [10, 0], [10, 10], [0, 10]])
    True
    >>> is_simple([[0, 0], [10, 10], [10, 0], [0, 10]])
    False
    """
    v = np.asarray(vertices, dtype=np.float64)
    if len(v) < 3:
        return False
    e = np.roll(v, -1, axis=0) - v
    length = np.linalg.norm(e, axis=1)
    if np.any(length <= 0):
        return False
    ep = np.roll(e, 1, axis=0)  # the side before each vertex
    cross = ep[:, 0] * e[:, 1] - ep[:, 1] * e[:, 0]
    dot = np.einsum("ij,ij->i", ep, e)
    scale = length * np.roll(length, 1)
    if np.any((np.abs(cross) <= 1e-12 * scale) & (dot < 0)):  # a spike folding back
        return False
    return polygon_clearance(v) > clearance_mm


def sample_polygon(vertices, spacing_mm: float = 1.0) -> np.ndarray:
    """Points every ~``spacing_mm`` along each side of a closed polygon, vertices included.

    Side ``v_i -> v_{i+1}`` of length L is cut into ``m = ceil(L / spacing_mm)`` equal
    pieces and contributes ``v_i + (j / m)(v_{i+1} - v_i)``, j = 0..m-1, so consecutive
    points are ``L / m <= spacing_mm`` apart (and > spacing_mm / 2 on sides longer than
    spacing_mm). This imitates the paper's 100 x 100-pixel camera at 1 mm per pixel.

    Args:
      vertices: (n, 2) vertices in mm, in order (a clockwise polygon is reversed, keeping
        vertex 0 first), without a closing duplicate.
      spacing_mm: the largest gap between consecutive points, > 0.

    Returns:
      (N, 2) float64 points, counter-clockwise, starting at vertex 0, with no repeated
      consecutive points and no closing duplicate.

    >>> sample_polygon([[0, 0], [2, 0], [2, 1], [0, 1]], 1.0).tolist()
    [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [0.0, 1.0]]
    """
    if not spacing_mm > 0 or not np.isfinite(spacing_mm):
        raise ValueError(f"spacing_mm must be a positive number, got {spacing_mm!r}")
    v = _ccw(vertices)
    nxt = np.roll(v, -1, axis=0)
    length = np.linalg.norm(nxt - v, axis=1)
    if np.any(length <= 0):
        raise ValueError("polygon has repeated consecutive vertices")
    m = np.maximum(1, np.ceil(length / spacing_mm - 1e-9)).astype(np.int64)
    side = np.repeat(np.arange(len(v)), m)
    start = np.concatenate([[0], np.cumsum(m)[:-1]])
    frac = (np.arange(int(m.sum())) - start[side]) / m[side]
    return v[side] + frac[:, None] * (nxt[side] - v[side])


# ---------------------------------------------------------------------- shapes
def _rotate(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return v @ np.array([[c, s], [-s, c]])


def starting_polygon(
    rng,
    kind: str,
    *,
    size_mm: tuple[float, float] = (55.0, 100.0),
    centre_mm=(60.0, 60.0),
    clearance_mm: float = 2.0,
) -> np.ndarray:
    """A random starting shape of a deformation sequence.

    Args:
      rng: a ``numpy.random.Generator`` (advanced in place) or a seed for one.
      kind: "rectangle" (aspect ratio 0.4..1), "triangle" (every angle >= 30 degrees) or
        "polygon" (5..9 vertices, star-shaped about its centre at radii 0.5..1, hence
        irregular and often concave); each is rotated by a uniform random angle.
      size_mm: the range of the diameter (largest vertex-to-vertex distance), mm.
      centre_mm: where the centre of the vertices' bounding box goes, mm.
      clearance_mm: the least distance between non-adjacent sides (the draw is repeated
        until it holds).

    Returns:
      (n, 2) float64 vertices, counter-clockwise, simple, diameter within ``size_mm``.

    >>> v = starting_polygon(0, "rectangle")
    >>> v.shape, 55 <= diameter(v) <= 100, polygon_area(v) > 0
    ((4, 2), True, True)
    """
    rng = np.random.default_rng(rng)
    lo, hi = float(size_mm[0]), float(size_mm[1])
    if not 0 < lo <= hi:
        raise ValueError(f"size_mm must be 0 < lo <= hi, got {size_mm!r}")
    for _ in range(1000):
        d = rng.uniform(lo, hi)
        if kind == "rectangle":
            r = rng.uniform(0.4, 1.0)
            a = d / np.hypot(1.0, r)
            b = r * a
            v = np.array([[-a, -b], [a, -b], [a, b], [-a, b]]) / 2.0
        elif kind == "triangle":
            # angles >= 30 degrees; the side p0 -> p1 (length d) faces the largest one
            ang = np.deg2rad(30.0 + 90.0 * rng.dirichlet(np.ones(3)))
            ang = np.roll(ang, 2 - int(np.argmax(ang)))  # ang[2], at p2, is the largest
            side12 = d * np.sin(ang[0]) / np.sin(ang[2])  # law of sines: |p1 p2| faces p0
            p1 = np.array([d, 0.0])
            p2 = p1 + side12 * np.array([-np.cos(ang[1]), np.sin(ang[1])])
            v = np.stack([np.zeros(2), p1, p2])
        elif kind == "polygon":
            n = int(rng.integers(5, 10))
            theta = 2 * np.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n
            radius = rng.uniform(0.5, 1.0, n)
            v = np.stack([radius * np.cos(theta), radius * np.sin(theta)], axis=1)
        else:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        v = _rotate(v, rng.uniform(0.0, 2 * np.pi))
        v = v * (d / diameter(v))
        v = v - (v.min(axis=0) + v.max(axis=0)) / 2 + np.asarray(centre_mm, dtype=np.float64)
        v = _ccw(v)
        if is_simple(v, clearance_mm=clearance_mm) and lo <= diameter(v) <= hi + 1e-9:
            return v
    raise RuntimeError(f"could not draw a simple {kind} with clearance {clearance_mm} mm")


def deform_step(
    rng,
    vertices,
    *,
    push_mm: tuple[float, float] = (2.0, 6.0),
    max_segments: int = 3,
    min_side_mm: float = 15.0,
    max_diameter_mm: float = 120.0,
    max_area_growth: float = 0.12,
    clearance_mm: float = 2.0,
    max_tries: int = 100,
) -> np.ndarray:
    """One step of the paper's slow deformation: split one side and push it outward.

    A side ``A -> B`` of length L >= ``min_side_mm`` is chosen with probability
    proportional to L and split into k segments (k uniform in 2..``max_segments``, limited
    so that each piece is >= ``min_side_mm / 5``) at cut fractions
    ``t_j = (j + u_j) / k``, u_j ~ U(-0.3, 0.3). The k-1 new vertices are pushed outward:

        P_j = A + t_j (B - A) + h_j n,   n = the outward unit normal of A -> B,

    with h_j = h * U(0.75, 1) and h ~ U(``push_mm``), capped at L / 4 and scaled down so
    that the area grows by at most ``max_area_growth`` (the cap is linear in h). A side of
    a rectangle thus becomes a tent (k = 2) or a trapezoidal bump (k = 3); four steps can
    turn a rectangle into an octagon. The step is redrawn (another side, cut and push)
    until the polygon is simple with ``clearance_mm`` between non-adjacent sides and its
    diameter is <= ``max_diameter_mm``. The result contains the input polygon, so the
    symmetric difference of the two is the added area and their Hausdorff distance is
    <= max h_j.

    Args:
      rng: a ``numpy.random.Generator`` (advanced in place) or a seed for one.
      vertices: (n, 2) vertices in mm (a clockwise polygon is made CCW), simple.
      push_mm: the range of the outward push h, mm.
      max_segments: the most segments a side is split into (>= 2).
      min_side_mm: sides shorter than this are never split.
      max_diameter_mm: the largest diameter the polygon may grow to.
      max_area_growth: the largest relative area increase of one step.
      clearance_mm: the least distance kept between non-adjacent sides.
      max_tries: how many draws to make before giving up.

    Returns:
      (n + k - 1, 2) float64 vertices, counter-clockwise: the k - 1 new vertices are
      inserted after vertex i (the start of the split side); the others are unchanged.

    Raises:
      ValueError: if no side is long enough to split.
      RuntimeError: if no valid step was found in ``max_tries`` draws.

    >>> square = [[0, 0], [40, 0], [40, 40], [0, 40]]
    >>> new = deform_step(1, square)
    >>> len(new) > 4, polygon_area(new) > 1600, is_simple(new)
    (True, True, True)
    """
    rng = np.random.default_rng(rng)
    if max_segments < 2:
        raise ValueError(f"max_segments must be >= 2, got {max_segments}")
    v = _ccw(vertices)
    n = len(v)
    edge = np.roll(v, -1, axis=0) - v
    length = np.linalg.norm(edge, axis=1)
    eligible = length >= min_side_mm
    if not eligible.any():
        raise ValueError(f"no side is at least min_side_mm = {min_side_mm} mm long")
    prob = np.where(eligible, length, 0.0)
    prob = prob / prob.sum()
    area = polygon_area(v)
    min_piece = min_side_mm / 5.0
    for _ in range(max_tries):
        i = int(rng.choice(n, p=prob))
        big_l = length[i]
        k_max = int(max(2, min(max_segments, np.floor(0.4 * big_l / min_piece))))
        k = int(rng.integers(2, k_max + 1))
        t = (np.arange(1, k) + rng.uniform(-0.3, 0.3, k - 1)) / k
        h = min(rng.uniform(*push_mm), big_l / 4.0)
        rel = rng.uniform(0.75, 1.0, k - 1)
        d = edge[i] / big_l
        outward = np.array([d[1], -d[0]])  # right normal of a CCW side
        base = v[i] + t[:, None] * edge[i]
        unit_new = base + rel[:, None] * outward  # the polygon with h = 1 (area linear in h)
        unit = np.concatenate([v[: i + 1], unit_new, v[i + 1:]])
        gain_per_mm = polygon_area(unit) - area
        if gain_per_mm > 0:
            h = min(h, max_area_growth * area / gain_per_mm)
        new = np.concatenate([v[: i + 1], base + (h * rel)[:, None] * outward, v[i + 1:]])
        if diameter(new) <= max_diameter_mm and is_simple(new, clearance_mm=clearance_mm):
            return new
    raise RuntimeError(f"no valid deformation step found in {max_tries} tries")


# ---------------------------------------------------------------------- the suite
def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SyntheticSuite:
    """The paper's synthetic deformation sequences (section 4), host-side numpy arrays.

    Attributes:
      sequences: ``sequences[s][t]`` is frame t of sequence s: (N, 2) float64 boundary
        points in mm, CCW, a point every ~``spacing_mm`` (read-only arrays).
      vertices: the polygon vertices of each frame, same nesting ((n, 2) arrays).
      kinds: the starting kind of each sequence ("rectangle", "triangle", "polygon").
      seed: the seed the suite was drawn with.
      spacing_mm: the sampling spacing along the sides.

    >>> suite = synthetic_suite(0, n_sequences=3, frames=4, spacing_mm=4.0)
    >>> len(suite), suite.kinds
    (12, ('rectangle', 'triangle', 'polygon'))
    >>> suite.sequence_boundaries().points.shape[:2]
    (3, 4)
    """

    sequences: tuple[tuple[np.ndarray, ...], ...]
    vertices: tuple[tuple[np.ndarray, ...], ...]
    kinds: tuple[str, ...]
    seed: int
    spacing_mm: float

    @property
    def n_sequences(self) -> int:
        """The number of deformation sequences."""
        return len(self.sequences)

    @property
    def frames(self) -> int:
        """The number of frames per sequence."""
        return len(self.sequences[0]) if self.sequences else 0

    def __len__(self) -> int:
        """The number of shapes, ``n_sequences * frames``."""
        return sum(len(seq) for seq in self.sequences)

    def shapes(self) -> list[np.ndarray]:
        """All point arrays, sequence-major: shape ``s * frames + t`` is frame t of s."""
        return [pts for seq in self.sequences for pts in seq]

    def counts(self) -> np.ndarray:
        """(n_sequences, frames) int array: the number of points of every shape."""
        return np.array([[len(p) for p in seq] for seq in self.sequences], dtype=np.int64)

    def boundaries(self, *, bucket: int | None = None, **kwargs) -> Boundary:
        """One batched :class:`Boundary` over all shapes, on one common bucket.

        Args:
          bucket: the common bucket; default the smallest multiple of 64 that holds the
            largest shape.
          **kwargs: passed to ``Boundary.from_points`` (e.g. ``window``).

        Returns:
          A ``Boundary`` whose fields have a leading axis of ``len(self)`` (shape order as
          :meth:`shapes`).
        """
        shapes = self.shapes()
        if bucket is None:
            bucket = bucket_for(max(len(p) for p in shapes))
        return pad_boundaries(shapes, bucket=bucket, **kwargs)


    def sequence_boundaries(self, *, bucket: int | None = None, **kwargs) -> Boundary:
        """All shapes as a :class:`Boundary` with leading axes (n_sequences, frames).

        Args:
          bucket: the common bucket (default as in :meth:`boundaries`).
          **kwargs: passed to ``Boundary.from_points``.

        Returns:
          A ``Boundary`` whose every field has shape ``(n_sequences, frames, ...)``, e.g.
          ``points`` is (n_sequences, frames, bucket, 2): ready for a ``lax.scan`` over
          frames inside a ``vmap`` over sequences.
        """
        flat = self.boundaries(bucket=bucket, **kwargs)
        lead = (self.n_sequences, self.frames)
        return jax.tree_util.tree_map(lambda x: x.reshape(lead + x.shape[1:]), flat)


def synthetic_suite(
    seed: int = 0,
    *,
    n_sequences: int = 20,
    frames: int = 10,
    spacing_mm: float = 1.0,
    kinds: Sequence[str] = KINDS,
    size_mm: tuple[float, float] = (55.0, 100.0),
    **deform_kwargs,
) -> SyntheticSuite:
    """The paper's 200 synthetic slowly deforming shapes (20 sequences x 10 frames).

    Sequence s starts from a ``kinds[s % len(kinds)]`` (:func:`starting_polygon`) and each
    next frame is one :func:`deform_step` of the previous; every frame is sampled with
    :func:`sample_polygon`. Sequence s is drawn from its own generator,
    ``numpy.random.default_rng(numpy.random.SeedSequence(seed).spawn(n_sequences)[s])``, so
    a suite is deterministic for a seed, the vertices do not depend on ``spacing_mm``, and
    the first sequences of a smaller suite equal those of a larger one.

    Args:
      seed: the seed (a non-negative int).
      n_sequences: the number of deformation sequences.
      frames: frames per sequence (frame 0 is the starting polygon).
      spacing_mm: the largest gap between consecutive boundary points (1 mm is the paper's
        100 x 100-pixel camera; 4 mm gives about a quarter as many points).
      kinds: the starting kinds, cycled over the sequences.
      size_mm: the range of the starting diameter, mm.
      **deform_kwargs: passed to :func:`deform_step` (``push_mm``, ``max_area_growth``...).

    Returns:
      A :class:`SyntheticSuite`.

    >>> suite = synthetic_suite(0); len(suite)
    200
    >>> suite.sequences[0][0].shape[1], suite.boundaries().points.shape[0]
    (2, 200)
    """
    if n_sequences < 1 or frames < 1:
        raise ValueError(f"need n_sequences >= 1 and frames >= 1, got {n_sequences}, {frames}")
    for kind in kinds:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    children = np.random.SeedSequence(int(seed)).spawn(int(n_sequences))
    all_vertices, all_points, seq_kinds = [], [], []
    for s in range(n_sequences):
        rng = np.random.default_rng(children[s])
        kind = kinds[s % len(kinds)]
        for _ in range(100):  # redraw the whole sequence if it gets stuck
            frame_vertices = [starting_polygon(rng, kind, size_mm=size_mm)]
            try:
                for _t in range(1, frames):
                    frame_vertices.append(deform_step(rng, frame_vertices[-1], **deform_kwargs))
            except (RuntimeError, ValueError):
                continue
            break
        else:
            raise RuntimeError(f"could not draw deformation sequence {s}")
        all_vertices.append(tuple(_freeze(v) for v in frame_vertices))
        all_points.append(tuple(_freeze(sample_polygon(v, spacing_mm)) for v in frame_vertices))
        seq_kinds.append(kind)
    return SyntheticSuite(
        sequences=tuple(all_points),
        vertices=tuple(all_vertices),
        kinds=tuple(seq_kinds),
        seed=int(seed),
        spacing_mm=float(spacing_mm),
    )
