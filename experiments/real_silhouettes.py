"""Grasps on real silhouettes: planned on camera frames of real masks, tested on the truth.

Real masks (``../shared/data``, read through ``jaxgrasp.datasets``) become camera frames as
the paper's camera would see them:

* ``mpeg7``: MPEG-7 CE-Shape-1 silhouettes at their native resolution (the default run: one
  shape per class, drawn with the seed);
* ``kimia``: the 99 Kimia-99 silhouettes;
* ``davis``: the DAVIS 2016 annotations of blackswan, dance-twirl and breakdance, every
  second frame, each sequence tracked with warm starts (``jg.track``);
* ``ctc``: the Cell Tracking Challenge gold-truth cells (``wkt/*_GT/SEG/*.wkt``, every
  frame of every cell).

**The truth** is the native mask's outer outline: the largest connected component, its outer
contour (``cv2.findContours``, ``CHAIN_APPROX_NONE``) traced on the mask upsampled 2x (so a
part one native pixel wide keeps its width), smoothed along the closed contour by a Gaussian
of ``SMOOTH_SIGMA_NATIVE`` native pixels, or ``SMOOTH_SIGMA_FRAME_PX`` frame pixels where
that is more (a pixel staircase has no true normals; tips and corners are kept to that
scale), and moved out by the upsampling's quarter pixel, so that it runs along the pixels'
edges. Its normals are the smoothed curve's. Where the smoothing pulls the sides of a notch
one pixel wide across each other, the small loop is cut out (:func:`truth_of_mask`). A square box around the
object (one box for a whole DAVIS sequence: the camera does not move) is mapped onto the
frame so the object fills ``FILL`` of it, with the pixel-centre convention
x_f = (x_n + 0.5 - x_0) s - 0.5.

**The frame** is the truth drawn by ``render.render_outline`` (exact area coverage, a lit
background, blur 0.8 px, noise 5 grey levels) at ``--sizes`` (100: the paper's camera, and
200); 1 px = 1 mm. Its boundary is ``vision.frame_boundary`` (the default model); the
grasp is the default config's, ``jg.GAConfig()``: ``jg.solve_batch`` over the single frames
(one padded batch), ``jg.track`` over the DAVIS sequences (one padded (3, T) batch).

**Scoring on the truth** (float64, :func:`score_on_truth`): each planned contact p (planned
inward normal a) becomes the point of the true outline that faces the finger, the nearest
to p among those whose true inward normal n has n . a > 0, with that true normal; with the
true centroid and rho, the wrenches (n, m / rho), the exact form-closure test (the four
cofactors of one sign, |c| > FORM_CLOSURE_TOL) and the paper's objective. A grasp *holds*
when it is in form closure on the truth. The reference is the truth's own robust optimum
(``jg.exhaustive`` on the truth resampled about a frame pixel apart with its true normals,
the config's separation and tolerances: :func:`true_optimum`).

**The error model** (:func:`point_errors`, :func:`error_table`): for every point of the
planned boundary, its position error and its normal error against the truth, beside what
the frame itself shows there (the spread of the model's normals within r px, its curvature)
and what the truth has there (the distance to its nearest corner, its local width).

Reported per source and frame size: ``valid`` (the share of delivered grasps, feasible as
planned, that hold on the truth), ``coverage`` (the share of frames with a delivered grasp),
``ratio`` (the true objective over the truth's robust optimum: median over the frames whose
truth has one, 0 for a frame without a holding grasp; and the median over the holding
grasps), and the failures drawn (``docs/figures/real_silhouettes.png``).

Usage::

    python experiments/real_silhouettes.py                       # everything: 3-7 min a size (2 cores)
    python experiments/real_silhouettes.py --quick               # 6 cases a source, 100x100: ~3 min
    python experiments/real_silhouettes.py --sources mpeg7,ctc --sizes 100
    python experiments/real_silhouettes.py --errors-only         # the error model only (no GA): ~1 min a size
    python experiments/real_silhouettes.py --no-optima           # validity and coverage only
    python experiments/real_silhouettes.py --out results/real_silhouettes_now.json
    JAXGRASP_CHECKOUT=/work/base python experiments/real_silhouettes.py \
        --out results/real_silhouettes_base.json --figure results/real_silhouettes_base.png  # another checkout
    python experiments/real_silhouettes.py --markdown results/real_silhouettes_now.json \
        results/real_silhouettes_base.json                # the tables of docs/performance.md, from saved runs

    -> a table per source and size, the error tables, results/real_silhouettes.json (or --out),
       docs/figures/real_silhouettes.png (--figure)

From another script::

    sys.path.insert(0, "experiments"); import real_silhouettes as RS
    for case in RS.cases("kimia", 100, n=5):
        fb = jaxgrasp.vision.frame_boundary(case.frame)
        errs = RS.point_errors(case.truth, fb.boundary)
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

_common.use_checkout()

import cv2  # noqa: E402
import jax  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import datasets, render, vision  # noqa: E402
from jaxgrasp.boundary import self_crossing  # noqa: E402
from jaxgrasp.closure import FORM_CLOSURE_TOL  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("mpeg7", "kimia", "davis", "ctc")
SIZES = (100, 200)
DAVIS_SEQUENCES = ("blackswan", "dance-twirl", "breakdance")
#: The share of the frame's side the object's longer side fills.
FILL = 0.84
#: The Gaussian along the contour that smooths the pixel outline: SMOOTH_SIGMA_NATIVE native
#: pixels, or SMOOTH_SIGMA_FRAME_PX frame pixels where that is more (a native pixel much
#: smaller than the frame's). A pixel staircase smoothed by 2 native px still has normal
#: errors of 1.5-2 degrees mean, 4-5 p95 (a digital disc of radius 20-100 px); by 4 native
#: px, 0.6-1.1 mean, 1.3-2 p95 (measured; see the module's notes in docs/performance.md).
SMOOTH_SIGMA_NATIVE, SMOOTH_SIGMA_FRAME_PX = 2.0, 0.5
#: The most self-crossing loops cut out of a truth (``truth_of_mask``).
MAX_LOOPS = 50
#: The native contour is traced on the mask upsampled this many times.
UPSAMPLE = 2
#: The truth's points are at most this far apart (frame pixels) and at most half a native
#: pixel apart where that is denser (down to TRUTH_MIN_SPACING_PX).
TRUTH_SPACING_PX, TRUTH_MIN_SPACING_PX = 0.2, 0.05
#: A true corner (or tip): the true normal turns by more than CORNER_TURN_DEG between
#: CORNER_REACH_PX before and after the point (along the outline, frame pixels).
CORNER_TURN_DEG, CORNER_REACH_PX = 30.0, 1.0
#: A truth point faces a finger when its normal n has n . a > FACING_TOL (a: the finger's
#: planned normal; the tolerance only breaks exact ties of perpendicular normals).
FACING_TOL = 1e-9
#: The radii (frame pixels) of the model's normal spread.
SPREAD_RADII = (0.5, 1.0, 1.5, 2.0)
SPREAD_BINS_DEG = (0.0, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 45.0, 90.0, 180.01)
CORNER_BINS_PX = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, np.inf)
#: The truth's optimum: its outline resampled this far apart (frame px; coarser where the
#: outline would not fit OPTIMUM_MAX_POINTS points: a truth without a robust grasp makes
#: ``exhaustive`` visit every box, 176 s for 822 points on the 2-core CPU under load, and
#: such a search grows as N^4).
OPTIMUM_SPACING_PX, OPTIMUM_MAX_POINTS = 1.0, 512
#: The default selection: MPEG-7 shapes per class, DAVIS frame step.
MPEG7_PER_CLASS, DAVIS_STEP = 1, 2
QUICK_N = 6
FIGURE = REPO / "docs" / "figures" / "real_silhouettes.png"


# ================================================================================ truth
class Truth:
    """The true outline of one case, in the frame's pixels and in mm (1 px = 1 mm).

    Attributes:
      size: the frame's side S (pixels).
      scale: frame pixels per native pixel.
      points_px, normals_px: (M, 2) the outline (column, row; row down) and its inward unit
        normals in pixel axes, ordered CCW in mm (clockwise on the screen).
      points, normals: (M, 2) the same in mm (x right, y up).
      arclength: (M,) frame pixels from point 0; perimeter: the total.
      centroid: (2,) the area centroid (mm); rho: the largest distance from it (mm).
      corner: (M,) bool, the points where the true normal turns by more than
        CORNER_TURN_DEG within CORNER_REACH_PX on either side (corners and tips).
    """

    def __init__(self, points_mm: np.ndarray, normals_mm: np.ndarray, size: int, scale: float):
        p = np.asarray(points_mm, np.float64)
        n = np.asarray(normals_mm, np.float64)
        self.size, self.scale = int(size), float(scale)
        self.sigma = None  # the smoothing used, native px (build_truth)
        self.loops_cut = 0  # self-crossing loops cut out of the smoothed outline (truth_of_mask)
        self.points, self.normals = p, n / np.linalg.norm(n, axis=1, keepdims=True)
        self.points_px = vision.mm_to_pixels(p, self.size)
        self.normals_px = np.c_[self.normals[:, 0], -self.normals[:, 1]]
        x, y = p[:, 0], p[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        self.area = 0.5 * float(cross.sum())
        self.centroid = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * self.area)
        self.rho = float(np.max(np.linalg.norm(p - self.centroid, axis=1)))
        seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
        self.arclength = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
        self.perimeter = float(seg.sum())
        self.corner = self._corners()
        self._tree = None
        self._coarse = None

    # ---------------------------------------------------------------- geometry
    def _corners(self) -> np.ndarray:
        m, s, L = len(self.points), self.arclength, self.perimeter
        ahead = np.searchsorted(s, (s + CORNER_REACH_PX) % L) % m
        behind = (np.searchsorted(s, (s - CORNER_REACH_PX) % L, side="right") - 1) % m
        a, b = self.normals[behind], self.normals[ahead]
        turn = np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))
        return turn > CORNER_TURN_DEG

    @property
    def corner_points(self) -> np.ndarray:
        """(K, 2) mm: the truth's corner and tip points."""
        return self.points[self.corner]

    def tree(self):
        from scipy.spatial import cKDTree

        if self._tree is None:
            self._tree = cKDTree(self.points)
        return self._tree

    def _project(self, q: np.ndarray, j: np.ndarray, facing: np.ndarray | None = None):
        """Refine nearest vertices j of points q (K, 2) onto the two segments at j: the foot,
        its interpolated unit normal and the distance. ``facing`` (K, 2): keep only the
        parts whose normal faces it (a segment whose interpolated normal does not is left
        for its vertex)."""
        m = len(self.points)
        best_p, best_n = self.points[j].copy(), self.normals[j].copy()
        best_d = np.linalg.norm(q - best_p, axis=1)
        for lo in (j - 1, j):
            lo = lo % m
            hi = (lo + 1) % m
            a, b = self.points[lo], self.points[hi]
            d = b - a
            t = np.clip(np.einsum("ij,ij->i", q - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
            foot = a + t[:, None] * d
            nrm = (1 - t)[:, None] * self.normals[lo] + t[:, None] * self.normals[hi]
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
            dist = np.linalg.norm(q - foot, axis=1)
            ok = dist < best_d
            if facing is not None:
                ok &= np.einsum("ij,ij->i", nrm, facing) > FACING_TOL
            best_p[ok], best_n[ok], best_d[ok] = foot[ok], nrm[ok], dist[ok]
        return best_p, best_n, best_d

    def nearest(self, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nearest outline points of mm points q (K, 2): (feet, their normals, distances)."""
        q = np.atleast_2d(np.asarray(q, np.float64))
        _, j = self.tree().query(q)
        return self._project(q, np.asarray(j))

    def facing(self, q, a) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where fingers at q (K, 2) pressing along inward normals a (K, 2) touch the truth:
        the nearest outline point whose true normal n has n . a > 0. Returns (feet, normals,
        distances); a point with no facing truth point at all gets the nearest, distance inf."""
        q = np.atleast_2d(np.asarray(q, np.float64))
        a = np.atleast_2d(np.asarray(a, np.float64))
        m = len(self.points)
        k = min(32, m)
        _, jj = self.tree().query(q, k=k)
        jj = np.asarray(jj).reshape(len(q), k)
        ok = np.einsum("ikj,ij->ik", self.normals[jj], a) > FACING_TOL
        first = np.argmax(ok, axis=1)
        j = jj[np.arange(len(q)), first]
        missing = ~ok.any(axis=1)
        for i in np.flatnonzero(missing):  # none of the k nearest faces it: all points
            good = self.normals @ a[i] > FACING_TOL
            if not good.any():
                j[i] = jj[i, 0]
                continue
            cand = np.flatnonzero(good)
            j[i] = cand[np.argmin(np.linalg.norm(self.points[cand] - q[i], axis=1))]
        feet, nrm, dist = self._project(q, j, facing=a)
        for i in np.flatnonzero(missing):
            if not np.any(self.normals @ a[i] > FACING_TOL):
                dist[i] = np.inf
        return feet, nrm, dist

    def fingertip(self, q, a, radius: float, lead: float = 2.0, samples: int = 400):
        """Where round fingertips of ``radius`` (frame px = mm) touch the truth: each centre
        starts ``radius + lead`` outside planned contact q (K, 2) and moves along its inward
        normal a (K, 2) until the disc first meets the outline's arc, the points within
        2 radius + lead + 3 px along the outline of q's nearest truth point (other parts of
        the object are left out: whether the finger can reach is accessibility's question).
        ``radius`` 0: a point finger moving along the line, its contact the line's first
        meeting with the arc, with the truth's normal there (the limit of small discs; not
        :meth:`facing`'s nearest facing point).

        Returns (feet, normals, ok); the normals are the centre-to-foot directions (a disc's
        contact normal, inward), the truth's at the foot for radius 0. ok is False where the
        disc already meets the arc at its start (q more than ``lead`` inside the truth, or a
        concavity tighter than the disc), meets nothing of it within 2 (radius + lead) px of
        travel, or meets it from inside (the truth's normal at the foot against the disc's:
        the near side of a thin part left out of the arc). On a smooth curve a disc touches
        where the curve's normal is its own."""
        q = np.atleast_2d(np.asarray(q, np.float64))
        a = np.atleast_2d(np.asarray(a, np.float64))
        m, span = len(self.points), 2 * radius + lead + 3.0
        feet, nrm, ok = np.zeros_like(q), np.zeros_like(q), np.zeros(len(q), bool)
        _, near = self.tree().query(q)
        steps = np.linspace(0.0, 2 * (radius + lead), samples)
        for i, j0 in enumerate(np.asarray(near)):
            along = (self.arclength - self.arclength[j0] + 0.5 * self.perimeter) % self.perimeter - 0.5 * self.perimeter
            lo = np.flatnonzero(np.abs(along) <= span)
            lo = lo[np.isin((lo + 1) % m, lo)]
            hi = (lo + 1) % m
            seg_a, seg_b = self.points[lo], self.points[hi]
            start = q[i] - a[i] * (radius + lead)
            if radius == 0:
                hit = _ray_hit(start, a[i], seg_a, seg_b, steps[-1])
                if hit is None:
                    continue
                k, u = hit
                foot = (1 - u) * seg_a[k] + u * seg_b[k]
                normal = (1 - u) * self.normals[lo[k]] + u * self.normals[hi[k]]
                normal /= np.linalg.norm(normal)
                facing = normal
            else:
                inside = _segment_distance(start + steps[:, None] * a[i], seg_a, seg_b)[0].min(axis=1) <= radius
                if inside[0] or not inside.any():
                    continue
                k = int(np.argmax(inside))
                s_out, s_in = steps[k - 1], steps[k]
                for _ in range(40):  # bisect the first contact to ~1e-12 px
                    mid = 0.5 * (s_out + s_in)
                    if _segment_distance((start + mid * a[i])[None], seg_a, seg_b)[0].min() <= radius:
                        s_in = mid
                    else:
                        s_out = mid
                centre = start + s_in * a[i]
                dist, feet_all, t = _segment_distance(centre[None], seg_a, seg_b)
                k = int(np.argmin(dist[0]))
                foot, u = feet_all[0, k], t[0, k]
                normal = (foot - centre) / np.linalg.norm(foot - centre)
                facing = (1 - u) * self.normals[lo[k]] + u * self.normals[hi[k]]
            if float(np.dot(facing, normal if radius else a[i])) <= 0:  # met from inside
                continue
            feet[i], nrm[i], ok[i] = foot, normal, True
        return feet, nrm, ok

    def corner_distance(self, q) -> np.ndarray:
        """Distances (px) from mm points q (K, 2) to the nearest true corner (inf: none)."""
        q = np.atleast_2d(np.asarray(q, np.float64))
        c = self.corner_points
        if len(c) == 0:
            return np.full(len(q), np.inf)
        from scipy.spatial import cKDTree

        return cKDTree(c).query(q)[0]

    def width(self, q, n) -> np.ndarray:
        """The local width (px) at outline points q (K, 2) with inward normals n: the
        distance along n to where the ray next meets the truth (the opposite side)."""
        q = np.atleast_2d(np.asarray(q, np.float64))
        n = np.atleast_2d(np.asarray(n, np.float64))
        if self._coarse is None:  # the outline about half a pixel apart is enough for this
            step = max(1, int(round(0.5 / max(self.perimeter / len(self.points), 1e-9))))
            c = self.points[::step]
            self._coarse = (c, np.roll(c, -1, axis=0) - c)
        a, d = self._coarse
        out = np.full(len(q), np.inf)
        for lo in range(0, len(q), 256):
            t, u = _ray_segment(q[lo:lo + 256], n[lo:lo + 256], a, d)
            hit = (u >= 0) & (u <= 1) & (t > 0.05)
            out[lo:lo + 256] = np.where(hit, t, np.inf).min(axis=1)
        return out

    def sampled(self, spacing_px: float) -> tuple[np.ndarray, np.ndarray]:
        """The outline resampled every ~``spacing_px`` along its length: (points mm, normals)."""
        k = max(16, int(round(self.perimeter / spacing_px)))
        targets = np.arange(k) * (self.perimeter / k)
        j = np.searchsorted(self.arclength, targets, side="right") - 1
        nxt = (j + 1) % len(self.points)
        seg = np.where(nxt == 0, self.perimeter, self.arclength[nxt]) - self.arclength[j]
        t = ((targets - self.arclength[j]) / np.maximum(seg, 1e-300))[:, None]
        pts = (1 - t) * self.points[j] + t * self.points[nxt]
        nrm = (1 - t) * self.normals[j] + t * self.normals[nxt]
        return pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def _segment_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distances (S, M) from points c (S, 2) to the segments a -> b (M, 2), the feet
    (S, M, 2) and their places t (S, M) in [0, 1] along the segments."""
    d = b - a
    t = np.clip(np.einsum("smk,mk->sm", c[:, None] - a[None], d) / np.maximum((d * d).sum(axis=1), 1e-300), 0, 1)
    foot = a[None] + t[..., None] * d[None]
    return np.linalg.norm(c[:, None] - foot, axis=2), foot, t


def _ray_segment(q: np.ndarray, n: np.ndarray, a: np.ndarray, d: np.ndarray):
    """Where the rays q + t n (K, 2) meet the lines a + u d (M, 2): (t, u), each (K, M);
    parallel pairs get t = u = inf. The segment a -> a + d is met where 0 <= u <= 1."""
    # q + t n = a + u d  ->  t = cross(a - q, d) / cross(n, d), u = cross(a - q, n) / cross(n, d)
    den = n[:, None, 0] * d[None, :, 1] - n[:, None, 1] * d[None, :, 0]
    parallel = den == 0
    den = np.where(parallel, 1.0, den)
    aq = a[None] - q[:, None]
    t = (aq[..., 0] * d[None, :, 1] - aq[..., 1] * d[None, :, 0]) / den
    u = (aq[..., 0] * n[:, None, 1] - aq[..., 1] * n[:, None, 0]) / den
    return np.where(parallel, np.inf, t), np.where(parallel, np.inf, u)


def _ray_hit(start: np.ndarray, direction: np.ndarray, a: np.ndarray, b: np.ndarray, reach: float):
    """The first segment a -> b (M, 2) the ray start + s direction (0 <= s <= reach) meets:
    (its index, the place u in [0, 1] along it), or None."""
    s, u = (x[0] for x in _ray_segment(start[None], direction[None], a, b - a))
    s = np.where((u >= 0) & (u <= 1) & (s >= 0) & (s <= reach), s, np.inf)
    k = int(np.argmin(s))
    return None if not np.isfinite(s[k]) else (k, float(u[k]))


def _resample_closed(p: np.ndarray, spacing: float) -> np.ndarray:
    """A closed polyline resampled uniformly in arc length (about ``spacing`` apart)."""
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    keep = seg > 0
    p, seg = p[keep], seg[keep]
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    m = max(8, int(round(total / spacing)))
    t = np.arange(m) * (total / m)
    closed = np.vstack([p, p[:1]])
    return np.c_[np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])]


def smooth_outline(contour: np.ndarray, sigma: float, spacing_out: float, *, shift: float = 0.0,
                   h: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """A closed contour (N, 2) smoothed by a Gaussian of ``sigma`` (its units) along its
    length, sampled about ``spacing_out`` apart, moved ``shift`` along its outward normal.

    The contour is resampled every ``h``, the Gaussian applied to its Fourier series (a
    periodic convolution), and the series evaluated (zero-padded where the output is
    denser, every k-th point where it is coarser) with its derivative.

    Returns:
      (points, unit tangents), in the contour's order and units.
    """
    p = _resample_closed(np.asarray(contour, np.float64), h)
    m = len(p)
    length = float(np.sum(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)))
    z = np.fft.fft(p[:, 0] + 1j * p[:, 1])
    k = np.fft.fftfreq(m, 1.0 / m)  # integer wavenumbers
    w = 2 * np.pi * k / length
    z = z * np.exp(-0.5 * (w * sigma) ** 2)
    dz = z * 1j * w
    out = max(8, int(math.ceil(length / spacing_out)))
    if out > m:  # zero-pad: band-limited interpolation of the smoothed curve
        def ev(c):
            full = np.zeros(out, complex)
            half = m // 2
            full[:half] = c[:half]
            full[-(m - half):] = c[half:]
            return np.fft.ifft(full) * (out / m)
        zs, dzs = ev(z), ev(dz)
    else:
        step = max(1, m // out)
        zs, dzs = np.fft.ifft(z)[::step], np.fft.ifft(dz)[::step]
    pts = np.c_[zs.real, zs.imag]
    tan = np.c_[dzs.real, dzs.imag]
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
    if shift:
        x, y = pts[:, 0], pts[:, 1]
        area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        # the outward normal: right of the tangent for a CCW curve (area > 0 in these axes)
        outward = np.c_[tan[:, 1], -tan[:, 0]] * (1.0 if area > 0 else -1.0)
        pts = pts + shift * outward
    return pts, tan


def _largest_component(mask: np.ndarray) -> np.ndarray:
    m = np.ascontiguousarray(mask, np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        raise ValueError("empty mask")
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == best


def native_contour(mask: np.ndarray) -> np.ndarray:
    """The outer outline of a mask's largest connected component, in native pixel
    coordinates (column, row; pixel centres at integers): the contour traced on the mask
    upsampled UPSAMPLE times, as float (N, 2). It runs 1 / (2 UPSAMPLE) px inside the
    pixels' edges (``build_truth`` moves it out)."""
    comp = _largest_component(mask)
    up = np.kron(comp.astype(np.uint8), np.ones((UPSAMPLE, UPSAMPLE), np.uint8))
    up = np.pad(up, 1)
    found = cv2.findContours(up, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    contours = found[-2]
    c = max(contours, key=cv2.contourArea)[:, 0, :].astype(np.float64) - 1.0
    return (c + 0.5) / UPSAMPLE - 0.5


def box_of(contours: list[np.ndarray]) -> tuple[float, float, float]:
    """The square box (x0, y0, side), edge coordinates of native pixels, that holds the
    contours with the object's longer side FILL of it, centred on their bounding box."""
    allp = np.vstack(contours)
    lo, hi = allp.min(axis=0) - 0.5, allp.max(axis=0) + 0.5
    side = float(np.max(hi - lo)) / FILL
    c = (lo + hi) / 2
    return float(c[0] - side / 2), float(c[1] - side / 2), side


def build_truth(contour_native: np.ndarray, box: tuple[float, float, float], size: int,
                sigma: float | None = None) -> Truth:
    """The truth of one native contour (``native_contour``), mapped into an S x S frame;
    ``sigma``: the smoothing in native pixels (default SMOOTH_SIGMA_NATIVE, or
    SMOOTH_SIGMA_FRAME_PX frame pixels where that is more). The outline may cross itself
    (``truth_of_mask`` makes it simple)."""
    x0, y0, side = box
    s = size / side  # frame px per native px
    if sigma is None:
        sigma = max(SMOOTH_SIGMA_NATIVE, SMOOTH_SIGMA_FRAME_PX / s)
    spacing_native = float(np.clip(0.5 * s, TRUTH_MIN_SPACING_PX, TRUTH_SPACING_PX)) / s
    pts, tan = smooth_outline(contour_native, sigma, spacing_native, shift=0.5 / UPSAMPLE)
    frame_px = np.c_[(pts[:, 0] + 0.5 - x0) * s - 0.5, (pts[:, 1] + 0.5 - y0) * s - 0.5]
    mm = vision.pixels_to_mm(frame_px, size)
    tan_mm = np.c_[tan[:, 0], -tan[:, 1]]  # (the row axis flips; the scale keeps directions)
    x, y = mm[:, 0], mm[:, 1]
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:  # make it CCW in mm
        mm, tan_mm = mm[::-1].copy(), -tan_mm[::-1]
    normals = np.c_[-tan_mm[:, 1], tan_mm[:, 0]]  # the left normal of a CCW outline: inward
    truth = Truth(mm, normals, size, s)
    truth.sigma = float(sigma)
    return truth


def truth_of_mask(mask: np.ndarray, box, size: int) -> Truth:
    """The truth of a native mask (``native_contour``, ``build_truth``), made simple: the
    Gaussian pulls the two sides of a notch or spur one or two native pixels wide across
    each other at its tip, a loop of a few points (8 of the 960 frames of the default run);
    each such loop is cut out (the outline goes from the edge before the crossing straight
    to the edge after it; ``Truth.loops_cut`` counts them)."""
    truth = build_truth(native_contour(mask), box, size)
    pts, nrm, cut = truth.points, truth.normals, 0
    while cut < MAX_LOOPS:
        crossing = self_crossing(pts)
        if crossing is None:
            break
        i, j = crossing  # edges i (i -> i + 1) and j (j -> j + 1) meet: drop the shorter loop between
        m = len(pts)
        inner = np.arange(i + 1, j + 1)
        outer = np.r_[np.arange(j + 1, m), np.arange(0, i + 1)]
        keep = outer if len(inner) <= len(outer) else inner
        pts, nrm, cut = pts[keep], nrm[keep], cut + 1
    if cut:
        sigma = truth.sigma
        truth = Truth(pts, nrm, size, truth.scale)
        truth.sigma = sigma
    truth.loops_cut = cut
    return truth


# ================================================================================ cases
class Case(NamedTuple):
    """One camera frame of a real mask and its truth.

    Fields:
      source: "mpeg7", "kimia", "davis" or "ctc".
      name: the mask's name ("apple-1", "trainimage1_1", "blackswan/00010", "01_GT/cell3/t021").
      size: the frame's side S.
      frame: (S, S) uint8, the camera frame.
      truth: the :class:`Truth` (pixels and mm).
      sequence: the DAVIS sequence the frame belongs to (None for single frames).
      index: the frame's number in its sequence (0 for single frames).
      native_border: the native mask reaches its image's edge (the object is cut off there:
        the cut is then part of the truth's outline).
    """

    source: str
    name: str
    size: int
    frame: np.ndarray
    truth: Truth
    sequence: str | None = None
    index: int = 0
    native_border: bool = False

    @property
    def points_px(self) -> np.ndarray:
        return self.truth.points_px

    @property
    def normals_px(self) -> np.ndarray:
        return self.truth.normals_px

    @property
    def points_mm(self) -> np.ndarray:
        return self.truth.points

    @property
    def normals_mm(self) -> np.ndarray:
        return self.truth.normals


def _touches(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _spread(items: list, n: int | None) -> list:
    if n is None or n >= len(items):
        return items
    return [items[int(i)] for i in np.linspace(0, len(items) - 1, n).round().astype(int)]


def native_items(source: str, n: int | None = None, seed: int = 0) -> list[dict]:
    """The native masks of a source: dicts (name, mask, sequence, index), in order.

    ``n``: at most n items, spread evenly over the source (DAVIS: ceil(n / 3) frames of each
    sequence, every DAVIS_STEP-th from its start). None: the default selection (MPEG-7:
    MPEG7_PER_CLASS shapes of each class drawn with ``seed``; Kimia: all 99; DAVIS: every
    DAVIS_STEP-th frame; CTC: every gold-truth cell of every frame).
    """
    if source == "mpeg7":
        paths = datasets.mpeg7_paths()
        by_class: dict[str, list] = {}
        for p in paths:
            by_class.setdefault(p.stem.rsplit("-", 1)[0], []).append(p)
        rng = np.random.default_rng(seed)
        chosen = []
        for cls in sorted(by_class, key=str.lower):
            members = by_class[cls]
            pick = rng.choice(len(members), size=min(MPEG7_PER_CLASS, len(members)), replace=False)
            chosen += [members[int(i)] for i in sorted(pick)]
        chosen = _spread(chosen, n)
        return [dict(name=p.stem, mask=datasets.read_silhouette(p), sequence=None, index=0) for p in chosen]
    if source == "kimia":
        root = datasets.data_path("kimia99")
        paths = sorted(root.glob("*.png"), key=vision.natural_key)
        return [dict(name=p.stem, mask=datasets.read_silhouette(p), sequence=None, index=0)
                for p in _spread(paths, n)]
    if source == "davis":
        out = []
        per = None if n is None else max(1, -(-n // len(DAVIS_SEQUENCES)))
        for seq in DAVIS_SEQUENCES:
            files = sorted(datasets.davis_annotations_dir(seq).glob("*.png"), key=vision.natural_key)
            files = files[::DAVIS_STEP]
            if per is not None:
                files = files[:per]
            for k, f in enumerate(files):
                out.append(dict(name=f"{seq}/{f.stem}", mask=datasets.read_silhouette(f), sequence=seq, index=k))
        return out
    if source == "ctc":
        root = datasets.data_path("ctc-u373", "wkt")
        items = []
        for track in sorted(root.glob("*_GT/SEG/*.wkt"), key=lambda p: vision.natural_key(str(p))):
            seq = track.parts[-3]
            for f in datasets.read_ctc_track(track):
                items.append((f"{seq}/{track.stem}/t{f.t:03d}", f.contour_px))
        out = []
        for name, px in _spread(items, n):
            h, w = datasets.CTC_FRAME_SHAPE
            mask = np.zeros((h, w), np.uint8)
            cv2.fillPoly(mask, [px.astype(np.int32).reshape(-1, 1, 2)], 1)
            cv2.polylines(mask, [px.astype(np.int32).reshape(-1, 1, 2)], True, 1)
            out.append(dict(name=name, mask=mask.astype(bool), sequence=None, index=0))
        return out
    raise ValueError(f"unknown source {source!r}; choose from {SOURCES}")


def cases(source: str, size: int, n: int | None = None, seed: int = 0) -> list[Case]:
    """The camera frames of a source at S = ``size`` with their truths (``native_items`` for
    ``n`` and the selection). The frames' noise is drawn from ``seed`` and the case's
    position in the list, so the same call gives the same frames."""
    items = native_items(source, n, seed)
    contours = [native_contour(it["mask"]) for it in items]
    boxes = [box_of([c]) for c in contours]
    if source == "davis":  # one box a sequence: the camera stays where it is
        for seq in DAVIS_SEQUENCES:
            ids = [i for i, it in enumerate(items) if it["sequence"] == seq]
            if ids:
                box = box_of([contours[i] for i in ids])
                for i in ids:
                    boxes[i] = box
    out = []
    background = render.lit_background((size, size))
    for i, (it, box) in enumerate(zip(items, boxes)):
        truth = truth_of_mask(it["mask"], box, size)
        rng = np.random.default_rng([seed, size, SOURCES.index(source), i])
        frame = render.render_outline(truth.points_px, background, rng=rng)
        out.append(Case(source, it["name"], size, frame, truth, it["sequence"], it["index"], _touches(it["mask"])))
    return out


# ================================================================================ scoring
def _cofactors(w: np.ndarray) -> np.ndarray:
    """c_i = (-1)^(i+1) det(W without column i) of (4, 3) wrenches, float64."""
    return np.array([(-1) ** i * np.linalg.det(np.delete(w, i, axis=0)) for i in range(4)])


def wrenches(points: np.ndarray, normals: np.ndarray, centroid, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """The unit-free wrenches (n, m / rho) of contacts (K, 2) with unit normals, float64, and
    their moments m = (p - c) x n: ((K, 3), (K,))."""
    d = np.asarray(points, np.float64) - np.asarray(centroid, np.float64)
    m = d[:, 0] * normals[:, 1] - d[:, 1] * normals[:, 0]
    return np.c_[normals, m / float(rho)], m


def form_closed(w: np.ndarray, cofactors: np.ndarray | None = None) -> bool:
    """The exact test of (4, 3) float64 wrenches: the four cofactors of one sign, |c| >
    FORM_CLOSURE_TOL (``cofactors``: those of ``w``, when already computed)."""
    c = _cofactors(w) if cofactors is None else cofactors
    return bool(np.all(np.abs(c) > FORM_CLOSURE_TOL) and (np.all(c > 0) or np.all(c < 0)))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def wrench_terms(truth: Truth, points: np.ndarray, normals: np.ndarray) -> dict:
    """Closure, the paper's value and epsilon of four contacts (mm) with unit normals, with
    the truth's centroid and rho, in float64."""
    w, m = wrenches(points, normals, truth.centroid, truth.rho)
    c = _cofactors(w)
    closed = form_closed(w, c)
    n_cw, n_ccw = int(np.sum(m < 0)), int(np.sum(m > 0))
    value = float(np.sum(np.abs(m)) / (n_cw - n_ccw + 0.01))
    eps = 0.0
    if closed:
        eps = min(abs(c[i]) / np.linalg.norm(np.cross(w[k] - w[j], w[l] - w[j])) for i in range(4)
                  for j, k, l in [[t for t in range(4) if t != i]])
    return dict(form_closure=closed, value=value, epsilon=float(eps), cofactors=c, moments=m,
                both_senses=n_cw > 0 and n_ccw > 0)


def score_on_truth(truth: Truth, contacts_mm, normals_mm) -> dict:
    """A planned grasp executed on the truth.

    Each contact p (mm) with planned inward normal a touches the true outline where it faces
    the finger: the nearest truth point whose true inward normal n has n . a > 0, with n.
    Then the float64 wrenches (n, m / rho) with the true centroid and rho, the exact test
    and the paper's value.

    Args:
      truth: the case's :class:`Truth`.
      contacts_mm: (4, 2) planned contacts, mm.
      normals_mm: (4, 2) their planned inward normals (the model's).

    Returns:
      dict: ``holds`` (form closure on the truth), ``form_closure`` (the same),
      ``feasible`` (holds, four distinct contacts, both moment senses), ``value`` (the
      paper's value on the truth, None unless feasible), ``epsilon``, ``points`` and
      ``normals`` (the true contacts, mm), and per contact ``gap_px`` (planned to true
      contact), ``normal_error_deg`` (planned against true normal), ``corner_px``
      (distance to the nearest true corner or tip), ``width_px`` (the truth's width along
      the true normal there).
    """
    p = np.asarray(contacts_mm, np.float64).reshape(4, 2)
    a = np.asarray(normals_mm, np.float64).reshape(4, 2)
    feet, nrm, gap = truth.facing(p, a)
    t = wrench_terms(truth, feet, nrm)
    distinct = len({tuple(np.round(f, 9)) for f in feet}) == 4
    feasible = t["form_closure"] and distinct and t["both_senses"]
    return dict(holds=t["form_closure"], form_closure=t["form_closure"], feasible=feasible,
                value=t["value"] if feasible else None, epsilon=t["epsilon"],
                points=feet, normals=nrm, gap_px=gap, normal_error_deg=_angle_deg(a, nrm),
                corner_px=truth.corner_distance(feet), width_px=truth.width(feet, nrm))


def score_fingertip(truth: Truth, contacts_mm, normals_mm, radius: float) -> dict:
    """A planned grasp executed on the truth by round fingertips of ``radius`` px
    (:meth:`Truth.fingertip`): ``holds`` (form closure with the discs' contacts and
    normals, the true centroid and rho), ``reached`` (every disc met the outline where it
    was sent), ``normal_error_deg`` (planned against the disc's normal, None unless
    reached), ``points`` and ``normals``."""
    p = np.asarray(contacts_mm, np.float64).reshape(4, 2)
    a = np.asarray(normals_mm, np.float64).reshape(4, 2)
    feet, nrm, ok = truth.fingertip(p, a, radius)
    if not ok.all():
        return dict(holds=False, reached=False, normal_error_deg=None, points=feet, normals=nrm)
    return dict(holds=wrench_terms(truth, feet, nrm)["form_closure"], reached=True,
                normal_error_deg=_angle_deg(a, nrm), points=feet, normals=nrm)


# ================================================================================ error model
def _spread_deg(points: np.ndarray, normals: np.ndarray, radius: float) -> np.ndarray:
    """Per point, the largest angle (degrees) between its normal and the normals of the
    points within ``radius`` (Euclidean)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    low = np.ones(len(points))
    if len(pairs):
        cos = np.sum(normals[pairs[:, 0]] * normals[pairs[:, 1]], axis=1)
        np.minimum.at(low, pairs[:, 0], cos)
        np.minimum.at(low, pairs[:, 1], cos)
    return np.degrees(np.arccos(np.clip(low, -1.0, 1.0)))


def _curvature(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The model's signed curvature (1/px, > 0 convex) from its normals' turn between the
    neighbours i - 1 and i + 1 over the arc between them."""
    a, b = np.roll(normals, 1, axis=0), np.roll(normals, -1, axis=0)
    turn = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))
    arc = (np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1)
           + np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1))
    return turn / np.maximum(arc, 1e-12)


def point_errors(truth: Truth, boundary) -> dict:
    """The planned boundary's error model: for every point of the model (``boundary``: a
    ``jg.Boundary`` in mm, or a ``FrameBoundary``), against the truth.

    Returns:
      dict of (N,) arrays: ``position_px`` (distance to the true outline), ``offset_px``
      (the same, signed: > 0 outside the truth), ``normal_error_deg`` (the model's normal
      against the true normal at the nearest facing truth point), ``facing_gap_px`` (the
      distance to that point), ``spread_deg_r{r}`` for r in SPREAD_RADII (the largest angle
      between the point's normal and the model's normals within r px), ``curvature`` (the
      model's, 1/px, > 0 convex), ``turn_rate`` (the Boundary's, rad/mm), ``corner_px``
      (distance to the nearest true corner or tip; inf: none), ``width_px`` (the truth's
      width at the facing point), ``graspable`` (the model's flag).
    """
    b = boundary.boundary if hasattr(boundary, "boundary") and not isinstance(boundary, jg.Boundary) else boundary
    n = int(b.count)
    p = np.asarray(b.points, np.float64)[:n]
    a = np.asarray(b.normals, np.float64)[:n]
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    near, near_n, dist = truth.nearest(p)
    offset = np.sign(np.einsum("ij,ij->i", near - p, near_n)) * dist  # p outside: p - near against n < 0
    feet, nrm, gap = truth.facing(p, a)
    out = dict(position_px=dist, offset_px=offset, normal_error_deg=_angle_deg(a, nrm), facing_gap_px=gap)
    for r in SPREAD_RADII:
        out[f"spread_deg_r{r}"] = _spread_deg(p, a, r)
    out["curvature"] = _curvature(p, a)
    out["turn_rate"] = np.asarray(b.turn_rate, np.float64)[:n]
    out["corner_px"] = truth.corner_distance(feet)
    out["width_px"] = truth.width(feet, nrm)
    out["graspable"] = np.asarray(b.graspable, bool)[:n]
    return out


def _quantiles(x: np.ndarray) -> dict:
    if len(x) == 0:
        return dict(points=0, p50=None, p95=None, p99=None, max=None)
    return dict(points=int(len(x)), p50=float(np.percentile(x, 50)), p95=float(np.percentile(x, 95)),
                p99=float(np.percentile(x, 99)), max=float(np.max(x)))


def _bin_label(lo: float, hi: float) -> str:
    return f"[{lo:g}, {hi:g})" if np.isfinite(hi) else f">= {lo:g}"


def concat_errors(errors: list[dict]) -> dict:
    """The per-point arrays of several ``point_errors`` results, concatenated."""
    if not errors:
        return {}
    return {k: np.concatenate([e[k] for e in errors]) for k in errors[0]}


def error_table(errors, *, value: str = "normal_error_deg", graspable_only: bool = False) -> list[dict]:
    """Quantiles (p50, p95, p99, max) of ``value`` (default the normal error, degrees) over
    the model's points, binned by their normal spread (each radius of SPREAD_RADII, the
    bins SPREAD_BINS_DEG) and by their distance to the nearest true corner (CORNER_BINS_PX),
    and over all points. ``errors``: a ``point_errors`` dict or a list of them.

    Returns:
      rows: dict(by, bin, points, p50, p95, p99, max).
    """
    e = concat_errors(errors) if isinstance(errors, list) else errors
    if not e:
        return []
    keep = e["graspable"] if graspable_only else np.ones(len(e[value]), bool)
    v = e[value][keep]
    rows = [dict(by="all", bin="", **_quantiles(v))]
    for r in SPREAD_RADII:
        s = e[f"spread_deg_r{r}"][keep]
        for lo, hi in zip(SPREAD_BINS_DEG[:-1], SPREAD_BINS_DEG[1:]):
            sel = (s >= lo) & (s < hi)
            if sel.any():
                rows.append(dict(by=f"spread r={r} px (deg)", bin=_bin_label(lo, hi), **_quantiles(v[sel])))
    c = e["corner_px"][keep]
    for lo, hi in zip(CORNER_BINS_PX[:-1], CORNER_BINS_PX[1:]):
        sel = (c >= lo) & ((c < hi) | np.isinf(hi))  # (the last bin holds "no corner": inf)
        if sel.any():
            rows.append(dict(by="corner distance (px)", bin=_bin_label(lo, hi), **_quantiles(v[sel])))
    return rows


# ================================================================================ planning
def _numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def _grasp(r, i) -> dict:
    """Frame i of a batched SolveResult (numpy) as a dict."""
    return dict(indices=r.indices[i], points=np.asarray(r.points[i], np.float64),
                normals=np.asarray(r.normals[i], np.float64), value=float(r.value[i]),
                violations=int(r.violations[i]), robust_margin=float(r.robust_margin[i]),
                form_closure=bool(r.form_closure[i]), generations=int(r.generations[i]))


def plan_frames(boundaries: list, config, seed: int, bucket: int | None = None) -> list[dict]:
    """The default GA on single frames: one ``solve_batch`` over all of them, padded to one
    bucket; frame i's key is ``fold_in(key(seed), i)``. Returns one grasp dict per boundary."""
    if not boundaries:
        return []
    bucket = bucket or max(b.bucket for b in boundaries)
    batch = jg.pad_boundaries(boundaries, bucket=bucket)
    base = jax.random.key(seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(np.arange(len(boundaries)))
    r = _numpy(jg.solve_batch(batch, config, keys))
    return [_grasp(r, i) for i in range(len(boundaries))]


def plan_sequences(sequences: list[list], config, seed: int, bucket: int | None = None) -> list[list[dict]]:
    """The default GA tracking sequences with warm starts: one ``jg.track`` over an (S, T)
    batch (shorter sequences padded with their last frame, ``lengths``)."""
    sequences = [s for s in sequences]
    if not sequences:
        return []
    t_max = max(len(s) for s in sequences)
    bucket = bucket or max(b.bucket for s in sequences for b in s)
    flat = [s[min(t, len(s) - 1)] for s in sequences for t in range(t_max)]
    frames = jg.pad_boundaries(flat, bucket=bucket, shape=(len(sequences), t_max))
    tr = jg.track(frames, config, jax.random.key(seed), lengths=np.array([len(s) for s in sequences]))
    g = _numpy(tr.grasp)
    out = []
    for si, s in enumerate(sequences):
        flat_g = jax.tree_util.tree_map(lambda x: x[si], g)
        out.append([_grasp(flat_g, t) for t in range(len(s))])
    return out


def truth_boundary(truth: Truth, spacing_px: float = OPTIMUM_SPACING_PX,
                   max_points: int = OPTIMUM_MAX_POINTS) -> tuple[jg.Boundary, float]:
    """The truth's own boundary for ``exhaustive``: its outline resampled about
    ``spacing_px`` apart (coarser where it would not fit ``max_points``), with the true
    normals, window 1, on a bucket rounded up to 256. Returns (boundary, spacing used)."""
    spacing = max(spacing_px, truth.perimeter / (max_points - 1))
    pts, nrm = truth.sampled(spacing)
    bucket = 256 * -(-len(pts) // 256)
    return jg.Boundary.from_points(pts, normals=nrm, window=1, bucket=bucket, max_bucket=1024), spacing


def true_optimum(truth: Truth, config, spacing_px: float = OPTIMUM_SPACING_PX,
                 max_points: int = OPTIMUM_MAX_POINTS) -> dict:
    """The truth's own robust optimum: ``jg.exhaustive`` on ``truth_boundary`` with the
    config's separation and tolerances. Returns dict(value (None: no feasible grasp),
    indices, points, spacing_px, points_n, seconds, reason)."""
    t0 = time.perf_counter()
    try:
        b, spacing = truth_boundary(truth, spacing_px, max_points)
    except ValueError as err:
        return dict(value=None, reason=f"truth boundary: {err}", seconds=time.perf_counter() - t0)
    r = jg.exhaustive(b, min_separation_mm=config.min_separation_mm, normal_tolerance_deg=config.normal_tolerance_deg,
                      slide_tolerance_mm=config.slide_tolerance_mm, count=False)
    feasible = int(r.violations) == 0
    idx = np.asarray(r.indices)
    return dict(value=float(r.value) if feasible else None, indices=idx.tolist(),
                points=np.asarray(b.points, np.float64)[idx], spacing_px=spacing, points_n=int(b.count),
                seconds=time.perf_counter() - t0, reason="" if feasible else "no robust grasp on the truth")


# ================================================================================ the run
def _contacts(s: dict) -> dict:
    return dict(gap_px=s["gap_px"], normal_error_deg=s["normal_error_deg"], corner_px=s["corner_px"],
                width_px=s["width_px"], true_points=s["points"], true_normals=s["normals"])


def run_size(size: int, sources, *, n: int | None, seed: int, config, optima: bool = True, errors_only: bool = False,
             verbose: bool = True, optimum_points: int = OPTIMUM_MAX_POINTS) -> dict:
    """Every case of ``sources`` at one frame size: the frames, their boundaries, the error
    model, the grasps (single frames in one ``solve_batch``, DAVIS in one ``track``), their
    scores on the truth and the truths' optima. Returns dict(rows, errors (per source: the
    concatenated ``point_errors``), cases (by (source, name): for the figure), seconds)."""
    seconds = {}
    t0 = time.perf_counter()
    all_cases = [c for src in sources for c in cases(src, size, n, seed)]
    seconds["frames"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    fbs = [vision.frame_boundary(c.frame) for c in all_cases]
    seconds["boundaries"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    errors: dict[str, list] = {}
    for c, fb in zip(all_cases, fbs):
        if fb.ok:
            errors.setdefault(c.source, []).append(point_errors(c.truth, fb.boundary))
    errors = {k: concat_errors(v) for k, v in errors.items()}
    seconds["errors"] = time.perf_counter() - t0
    if verbose:
        print(f"S={size}: {len(all_cases)} frames, {sum(fb.ok for fb in fbs)} boundaries; " +
              ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items()), file=sys.stderr, flush=True)
    rows = []
    for c, fb in zip(all_cases, fbs):
        rows.append(dict(source=c.source, size=size, name=c.name, sequence=c.sequence, index=c.index,
                         native_border=c.native_border, truth_points=len(c.truth.points),
                         truth_sigma=c.truth.sigma, truth_loops_cut=c.truth.loops_cut,
                         truth_simple=self_crossing(c.truth.points) is None,
                         truth_corners=int(c.truth.corner.sum()), ok=fb.ok, reason=fb.reason,
                         points=int(fb.boundary.count) if fb.ok else 0,
                         graspable=int(np.sum(np.asarray(fb.boundary.graspable)[:int(fb.boundary.count)]))
                         if fb.ok else 0))
    if errors_only:
        return dict(rows=rows, errors=errors, cases={}, seconds=seconds)
    # ------------------------------------------------------------------ the grasps
    grasps: list[dict | None] = [None] * len(all_cases)
    ok = [i for i, fb in enumerate(fbs) if fb.ok]
    singles = [i for i in ok if all_cases[i].sequence is None]
    t0 = time.perf_counter()
    for i, g in zip(singles, plan_frames([fbs[i].boundary for i in singles], config, seed)):
        grasps[i] = g
    seconds["ga_frames"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    seqs = list(dict.fromkeys(all_cases[i].sequence for i in ok if all_cases[i].sequence is not None))
    members = [[i for i in ok if all_cases[i].sequence == s] for s in seqs]
    for ids, gs in zip(members, plan_sequences([[fbs[i].boundary for i in ids] for ids in members], config, seed)):
        for i, g in zip(ids, gs):
            grasps[i] = g
    seconds["ga_track"] = time.perf_counter() - t0
    if verbose:
        print(f"S={size}: GA {len(singles)} single frames {seconds['ga_frames']:.0f} s, "
              f"{sum(map(len, members))} tracked frames {seconds['ga_track']:.0f} s", file=sys.stderr, flush=True)
    # ------------------------------------------------------------------ scores and optima
    t0 = time.perf_counter()
    opt_seconds = 0.0
    keep = {}
    for i, (c, row) in enumerate(zip(all_cases, rows)):
        g = grasps[i]
        if g is None:
            row.update(delivered=False, holds=False)
            continue
        s = score_on_truth(c.truth, g["points"], g["normals"])
        delivered = g["violations"] == 0
        row.update(delivered=delivered, holds=bool(s["holds"]), true_feasible=bool(s["feasible"]),
                   true_value=s["value"], true_epsilon=s["epsilon"], planned_value=g["value"],
                   violations=g["violations"], robust_margin=g["robust_margin"], generations=g["generations"],
                   planned_points=g["points"], planned_normals=g["normals"], **_contacts(s))
        if optima:
            o = true_optimum(c.truth, config, max_points=optimum_points)
            opt_seconds += o["seconds"]
            if verbose and o["seconds"] > 5:
                print(f"  optimum of {c.source} {c.name} (S={size}, {o.get('points_n')} points): "
                      f"{o['seconds']:.0f} s{', ' + o['reason'] if o['reason'] else ''}", file=sys.stderr, flush=True)
            row.update(optimum=o["value"], optimum_points=o.get("points_n"), optimum_spacing_px=o.get("spacing_px"),
                       optimum_seconds=o["seconds"], optimum_reason=o["reason"])
            if o["value"] is not None:
                got = s["value"] if (delivered and s["holds"] and s["value"] is not None) else 0.0
                row["ratio"] = got / o["value"]
        if delivered and not s["holds"]:
            keep[(c.source, c.name)] = (c, fbs[i])
    seconds["scores"] = time.perf_counter() - t0 - opt_seconds
    seconds["optima"] = opt_seconds
    if verbose:
        print(f"S={size}: scores {seconds['scores']:.0f} s, optima {opt_seconds:.0f} s", file=sys.stderr, flush=True)
    return dict(rows=rows, errors=errors, cases=keep, seconds=seconds)


def _median(x):
    x = [v for v in x if v is not None]
    return float(np.median(x)) if x else None


def summarize(rows: list[dict]) -> list[dict]:
    """Per source and frame size, and over all sources: ``valid`` (holding among delivered),
    ``coverage`` (delivered among all frames), ``ratio_median`` (true value over the truth's
    robust optimum, over the frames whose truth has one, 0 without a holding grasp),
    ``ratio_holding`` (the same median over the holding grasps only), the contacts' normal
    error (p50, p95 over the delivered grasps' contacts)."""
    out = []
    sizes = sorted({r["size"] for r in rows})
    sources = list(dict.fromkeys(r["source"] for r in rows))
    for size in sizes:
        for src in sources + ["all"]:
            sel = [r for r in rows if r["size"] == size and (src == "all" or r["source"] == src)]
            if not sel:
                continue
            given = [r for r in sel if r.get("delivered")]
            holding = [r for r in given if r["holds"]]
            with_opt = [r for r in sel if r.get("optimum") is not None]
            nerr = np.concatenate([r["normal_error_deg"] for r in given]) if given else np.zeros(0)
            out.append(dict(
                source=src, size=size, frames=len(sel), boundaries=sum(r["ok"] for r in sel),
                delivered=len(given), holding=len(holding),
                valid=len(holding) / len(given) if given else None,
                coverage=len(given) / len(sel),
                truth_optima=len(with_opt),
                ratio_median=_median([r["ratio"] for r in with_opt]) if with_opt else None,
                ratio_holding=_median([r["ratio"] for r in with_opt if r.get("delivered") and r["holds"]])
                if with_opt else None,
                contact_nerr_p50=float(np.percentile(nerr, 50)) if len(nerr) else None,
                contact_nerr_p95=float(np.percentile(nerr, 95)) if len(nerr) else None))
    return out


def error_summary(errors_by_size: dict) -> dict:
    """The error tables: per size, all sources pooled (``error_table``), and per source the
    overall quantiles of the normal and position errors (all points and graspable ones)."""
    out = {}
    for size, by_source in errors_by_size.items():
        pooled = concat_errors(list(by_source.values()))
        per_source = []
        for src, e in list(by_source.items()) + [("all", pooled)]:
            for what in ("normal_error_deg", "position_px"):
                for only in (False, True):
                    row = error_table(e, value=what, graspable_only=only)[0]
                    per_source.append(dict(source=src, value=what, subset="graspable" if only else "all",
                                           **{k: row[k] for k in ("points", "p50", "p95", "p99", "max")}))
        out[size] = dict(per_source=per_source, normal_by_bins=error_table(pooled),
                         normal_by_bins_graspable=error_table(pooled, graspable_only=True),
                         position_by_bins=error_table(pooled, value="position_px"))
    return out


# ================================================================================ the figure
def figure(failures: list, path: Path, *, limit: int = 8) -> Path | None:
    """The failures drawn: for each (up to ``limit``, spread over the sources and sizes) the
    frame with the truth's outline, the planned contacts and normals (red) and the true
    contacts and normals (green), and beside it a zoom on the contact whose normal is the
    most wrong."""
    if not failures:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict = {}
    for f in failures:
        groups.setdefault((f[0]["source"], f[0]["size"]), []).append(f)
    chosen = []
    while len(chosen) < limit and any(groups.values()):
        for k in list(groups):
            if groups[k] and len(chosen) < limit:
                chosen.append(groups[k].pop(0))
    cols = 4
    rows_n = -(-2 * len(chosen) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(3.2 * cols, 3.4 * rows_n), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for k, (row, case, fb) in enumerate(chosen):
        s = case.size
        pp = vision.mm_to_pixels(row["planned_points"], s)
        tp = vision.mm_to_pixels(row["true_points"], s)
        pn = np.c_[row["planned_normals"][:, 0], -row["planned_normals"][:, 1]]
        tn = np.c_[row["true_normals"][:, 0], -row["true_normals"][:, 1]]
        model = vision.mm_to_pixels(np.asarray(fb.boundary.points)[:int(fb.boundary.count)], s)
        worst = int(np.argmax(row["normal_error_deg"]))
        for z, ax in enumerate(axes.ravel()[2 * k:2 * k + 2]):
            ax.axis("on")
            ax.imshow(case.frame, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            t = case.points_px
            ax.plot(np.r_[t[:, 0], t[:1, 0]], np.r_[t[:, 1], t[:1, 1]], "-", color="deepskyblue", lw=0.8 if z else 0.5)
            if z:
                ax.plot(model[:, 0], model[:, 1], ".", color="gold", ms=2.5)
            length = 0.12 * s if not z else 2.0
            ax.quiver(pp[:, 0], pp[:, 1], pn[:, 0] * length, pn[:, 1] * length, color="red", angles="xy",
                      scale_units="xy", scale=1, width=0.012 if z else 0.008)
            ax.quiver(tp[:, 0], tp[:, 1], tn[:, 0] * length, tn[:, 1] * length, color="lime", angles="xy",
                      scale_units="xy", scale=1, width=0.012 if z else 0.008)
            ax.plot(pp[:, 0], pp[:, 1], "o", color="red", ms=3 if not z else 5, mfc="none")
            ax.plot(tp[:, 0], tp[:, 1], "x", color="lime", ms=3 if not z else 5)
            ax.set_xticks([])
            ax.set_yticks([])
            if z:
                c = pp[worst]
                ax.set_xlim(c[0] - 4, c[0] + 4)
                ax.set_ylim(c[1] + 4, c[1] - 4)
                ax.set_title(f"contact {worst + 1}: {row['normal_error_deg'][worst]:.0f} deg off, corner "
                             f"{row['corner_px'][worst]:.1f} px\nwidth {row['width_px'][worst]:.1f} px, "
                             f"gap {row['gap_px'][worst]:.2f} px", fontsize=7)
            else:
                ax.set_title(f"{row['source']} {row['name']} ({s}x{s})\nnormal errors "
                             + ", ".join(f"{v:.0f}" for v in row["normal_error_deg"]) + " deg", fontsize=7)
    fig.suptitle("Grasps feasible as planned that do not hold on the truth: planned contacts and normals (red), "
                 "true (green), truth (blue), model (gold, zoom)", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ================================================================================ main
def _jsonable_rows(rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        out.append({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()})
    return out


def code_state(root) -> dict:
    """Which code ran: the checkout's commit, its modified files under jaxgrasp/ and a hash
    of their diff (the work tree may change while another engineer works in it)."""
    import hashlib
    import subprocess

    def git(*a):
        try:
            return subprocess.run(["git", "-C", str(root), *a], capture_output=True, text=True, timeout=30).stdout
        except (OSError, subprocess.SubprocessError):
            return ""

    diff = git("diff", "HEAD", "--", "jaxgrasp")
    untracked = git("ls-files", "--others", "--exclude-standard", "jaxgrasp").split()
    extra = "".join(Path(root, f).read_text(errors="replace") for f in untracked if Path(root, f).is_file())
    return dict(root=str(root), commit=git("rev-parse", "HEAD").strip(),
                modified=git("diff", "HEAD", "--name-only", "--", "jaxgrasp").split(), untracked=untracked,
                diff_sha1=hashlib.sha1((diff + extra).encode()).hexdigest() if (diff or extra) else None)


SUMMARY_COLUMNS = ["source", "size", "frames", "boundaries", "delivered", "holding", "valid", "coverage",
                   "truth_optima", "ratio_median", "ratio_holding", "contact_nerr_p50", "contact_nerr_p95"]


def _f(v, digits=3) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if not np.isfinite(v):
            return "inf"
        return f"{v:.{digits}g}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def markdown(paths: list[str]) -> str:
    """The tables of docs/performance.md from saved runs (``--out`` files): the grasps of
    every run side by side (the first run's label first), then the first run's error model."""
    import json

    runs = [json.loads(Path(p).read_text()) for p in paths]
    labels = [Path(p).stem.replace("real_silhouettes_", "") for p in paths]
    out = []
    head = "| source | S | frames |" + "".join(f" valid ({k}) | coverage ({k}) | ratio median ({k}) |" for k in labels)
    out += [head, "|" + "---|" * (3 + 3 * len(runs))]
    keyed = [{(t["source"], t["size"]): t for t in r["summary"]} for r in runs]
    for key, t in keyed[0].items():
        cells = [t["source"], str(t["size"]), str(t["frames"])]
        for k in keyed:
            u = k.get(key, {})
            valid = f"{100 * u['valid']:.1f}% ({u['holding']}/{u['delivered']})" if u.get("valid") is not None else ""
            cells += [valid, f"{100 * u['coverage']:.1f}%" if "coverage" in u else "", _f(u.get("ratio_median"))]
        out.append("| " + " | ".join(cells) + " |")
    first = runs[0]
    out += ["", "| source | S | points | normal error p50 / p95 / p99 / max (deg) | graspable points | "
            "their normal error p50 / p95 / p99 / max | position error p50 / p95 / p99 / max (px) | "
            "graspable points' position error |",
            "|---|---|---|---|---|---|---|---|"]
    for size, e in first["errors"].items():
        rows = {(r["source"], r["value"], r["subset"]): r for r in e["per_source"]}
        for src in dict.fromkeys(r["source"] for r in e["per_source"]):
            a, g, pos, gpos = (rows[(src, "normal_error_deg", "all")], rows[(src, "normal_error_deg", "graspable")],
                               rows[(src, "position_px", "all")], rows[(src, "position_px", "graspable")])
            q = lambda r, d=3: " / ".join(_f(r[k], d) for k in ("p50", "p95", "p99", "max"))  # noqa: E731
            out.append(f"| {src} | {size} | {a['points']} | {q(a)} | {g['points']} | {q(g)} | {q(pos, 2)} | "
                       f"{q(gpos, 2)} |")
    for by in [f"spread r={r} px (deg)" for r in SPREAD_RADII] + ["corner distance (px)"]:
        sizes = list(first["errors"])
        out += ["", f"| {by} |" + "".join(f" points ({s}) | p50 | p95 | p99 | max |" for s in sizes),
                "|---|" + "---|---|---|---|---|" * len(sizes)]
        tables = [{b["bin"]: b for b in first["errors"][s]["normal_by_bins"] if b["by"] == by} for s in sizes]
        edges = SPREAD_BINS_DEG if by.startswith("spread") else CORNER_BINS_PX
        order = [_bin_label(lo, hi) for lo, hi in zip(edges[:-1], edges[1:])]
        bins = [b for b in order if any(b in t for t in tables)]
        for b in bins:
            cells = [b]
            for t in tables:
                r = t.get(b)
                cells += [str(r["points"]) if r else "0"]
                cells += [_f(r[k]) if r else "" for k in ("p50", "p95", "p99", "max")]
            out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_N} cases of each source, S=100 only")
    ap.add_argument("--sources", default=",".join(SOURCES), help="comma-separated, of " + ",".join(SOURCES))
    ap.add_argument("--sizes", default=None, help="comma-separated frame sides (default 100,200; --quick 100)")
    ap.add_argument("-n", type=int, default=None, help="at most this many cases a source")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-optima", action="store_true", help="leave out the truths' optima (ratios)")
    ap.add_argument("--optimum-points", type=int, default=OPTIMUM_MAX_POINTS,
                    help="the most points of a truth's optimum (a coarser spacing than 1 px beyond)")
    ap.add_argument("--errors-only", action="store_true", help="the error model only (no GA)")
    ap.add_argument("--figure", default=str(FIGURE), help="the failures' figure ('' for none)")
    ap.add_argument("--out", default=None, help="the JSON (default results/real_silhouettes.json)")
    ap.add_argument("--cores", type=int, default=0, help="CPU devices for solve_batch (jg.use_cpu_cores; 0: all)")
    ap.add_argument("--markdown", nargs="+", metavar="JSON", help="print the tables of saved runs (no run)")
    args = ap.parse_args(argv)
    if args.markdown:
        print(markdown(args.markdown))
        return 0
    sources = [s for s in args.sources.split(",") if s]
    for s in sources:
        if s not in SOURCES:
            ap.error(f"unknown source {s!r}; choose from {','.join(SOURCES)}")
    sizes = [int(v) for v in (args.sizes or ("100" if args.quick else "100,200")).split(",")]
    n = args.n if args.n is not None else (QUICK_N if args.quick else None)
    if hasattr(jg, "use_cpu_cores"):
        jg.use_cpu_cores(args.cores or None)
    config = jg.GAConfig()
    checkout = _common.use_checkout()
    code = code_state(checkout or REPO)
    print(f"jaxgrasp from {Path(jg.__file__).parent}: commit {code['commit'][:7]}, modified {code['modified']}, "
          f"untracked {code['untracked']}", file=sys.stderr, flush=True)
    t_all = time.perf_counter()
    rows, errors, failures, seconds = [], {}, [], {}

    def save(done: list, fig=None) -> Path:  # (after every size: a killed run keeps what it measured)
        errs = error_summary({k: errors[k] for k in done})
        payload = dict(checkout=checkout or str(REPO), code=code, sources=sources, sizes=sizes, done=done, n=n,
                       seed=args.seed, quick=args.quick, optima=not args.no_optima,
                       optimum=dict(spacing_px=OPTIMUM_SPACING_PX, max_points=args.optimum_points), config=repr(config),
                       smoothing=dict(sigma_native=SMOOTH_SIGMA_NATIVE, sigma_frame_px=SMOOTH_SIGMA_FRAME_PX,
                                      upsample=UPSAMPLE, fill=FILL),
                       seconds=dict(total=time.perf_counter() - t_all, **{str(k): v for k, v in seconds.items()}),
                       summary=summarize(rows) if not args.errors_only else [],
                       errors={str(k): v for k, v in errs.items()},
                       failures=[dict(source=r["source"], size=r["size"], name=r["name"]) for r, _, _ in failures],
                       figure=str(fig) if fig else None, rows=_jsonable_rows(rows))
        if not args.out:
            return _common.write_json("real_silhouettes.json", payload)
        out = Path(args.out)
        out = out if out.is_absolute() else REPO / out
        out.parent.mkdir(parents=True, exist_ok=True)
        import json

        out.write_text(json.dumps({"machine": _common.machine(), **payload}, indent=2, default=_common._jsonable))
        return out

    for k, size in enumerate(sizes):
        t0 = time.perf_counter()
        res = run_size(size, sources, n=n, seed=args.seed, config=config, optima=not args.no_optima,
                       errors_only=args.errors_only, optimum_points=args.optimum_points)
        seconds[size] = dict(res["seconds"], total=time.perf_counter() - t0)
        rows += res["rows"]
        errors[size] = res["errors"]
        for r in res["rows"]:
            if r.get("delivered") and not r["holds"]:
                case, fb = res["cases"][(r["source"], r["name"])]
                failures.append((r, case, fb))
        if k + 1 < len(sizes):
            save(sizes[:k + 1])
    errs = error_summary(errors)
    for size in sizes:
        print(f"\n== error model, S={size}: per source (degrees; px)")
        _common.print_table(errs[size]["per_source"])
        print(f"\n== normal error (deg) of the model's points by spread and corner distance, S={size}, all sources")
        _common.print_table(errs[size]["normal_by_bins"])
    if not args.errors_only:
        print("\n== grasps on the truth")
        _common.print_table(summarize(rows), SUMMARY_COLUMNS)
    fig = None
    if args.figure and not args.errors_only:
        fig = figure(failures, Path(args.figure))
        print(f"wrote {fig}" if fig else "no failures to draw")
    total = time.perf_counter() - t_all
    print(f"seconds: {total:.0f} (" + "; ".join(
        f"S={k}: " + ", ".join(f"{a} {b:.0f}" for a, b in v.items()) for k, v in seconds.items()) + ")")
    print(f"wrote {save(sizes, fig)}")
    return 0

if __name__ == "__main__":
    sys.exit(main())
