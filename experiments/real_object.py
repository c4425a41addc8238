"""Grasps that hold on the real object: planned on a 100x100 camera frame, tested on the truth.

Shapes with known outlines are rendered into camera frames as the paper's camera sees them
(``render.render_outline``: anti-aliased, lit, blurred, with sensor noise; 1 px = 1 mm):

* ``polygon``: the synthetic suite's polygons (the first and last frame of each sequence),
  scaled to fit the frame;
* ``star``: star polygons of 5 to 8 points;
* ``smooth``: smooth blobs (a few harmonics of the radius), ellipses and discs.

Each frame goes through the whole pipeline (segmentation, the boundary model, the GA), and
each planned grasp is scored on the true outline: every contact is put where the finger
meets the real object (the nearest point of the true outline), with the true normal there
(a contact on a polygon's vertex is scored with both edges' normals, the worse counts), the
true centroid and rho; then the exact form-closure test (float64 cofactors), the paper's
objective and epsilon. The reference is the optimum of the true outline itself:
``exhaustive`` on a dense sampling of it (true normals, the vertices left out) with the same
robust margin. Reported per shape kind and pipeline:

* the share of planned grasps in form closure on the true object;
* the true objective as a fraction of the true optimum (median, 5th percentile);
* the normal error of the boundary model against the true normals (mean, p95; polygons:
  points more than 2 mm from a vertex).

Pipelines: ``before`` (the pixel boundary with window-k normals, the GA without margin:
the project's default until 2026-12) and ``after`` (the sub-pixel boundary model and the
default GA, whose feasibility includes the robust margin); ``after+refine`` adds the optax
refinement (``jaxgrasp.refine``) to ``after``'s grasp.

    python experiments/real_object.py [--quick] [--seed 0] [--pipelines after] [--no-optima]
    -> a table, results/real_object.json

``--no-optima`` leaves out the truths' optima (validity only, in a minute or two; the ratio
columns then read 0 and ``delivered`` is empty).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import render, vision  # noqa: E402
from jaxgrasp.closure import FORM_CLOSURE_TOL  # noqa: E402

SIZE = 100
#: The truth's sampling for its optimum (mm), and how far from a vertex its samples stay.
TRUTH_SPACING_MM, VERTEX_GAP_MM = 0.5, 0.25


# ------------------------------------------------------------------------------ shapes
class Truth:
    """A known outline in mm (CCW, y up): a polygon (``vertices``) or a dense smooth curve."""

    def __init__(self, kind: str, points: np.ndarray, normals: np.ndarray | None = None, polygon: bool = True):
        self.kind, self.points, self.polygon = kind, np.asarray(points, np.float64), polygon
        p = self.points
        x, y = p[:, 0], p[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        area = 0.5 * cross.sum()
        self.centroid = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)
        self.rho = float(np.max(np.linalg.norm(p - self.centroid, axis=1)))
        edge = np.roll(p, -1, axis=0) - p
        self.edge_normals = np.stack([-edge[:, 1], edge[:, 0]], 1) / np.linalg.norm(edge, axis=1, keepdims=True)
        self.point_normals = normals  # smooth curves: the analytic normals at the points

    def project(self, q: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """The nearest point of the outline to q, and the candidate normals there."""
        a = self.points
        b = np.roll(a, -1, axis=0)
        d = b - a
        t = np.clip(np.einsum("ij,ij->i", q - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
        foot = a + t[:, None] * d
        dist = np.linalg.norm(foot - q, axis=1)
        e = int(np.argmin(dist))
        point = foot[e]
        if not self.polygon:  # a smooth curve: interpolate its normals
            n0, n1 = self.point_normals[e], self.point_normals[(e + 1) % len(a)]
            n = (1 - t[e]) * n0 + t[e] * n1
            return point, [n / np.linalg.norm(n)]
        normals = [self.edge_normals[e]]
        if t[e] <= 1e-9:  # on vertex e: the previous edge too
            normals.append(self.edge_normals[e - 1])
        elif t[e] >= 1 - 1e-9:  # on vertex e + 1
            normals.append(self.edge_normals[(e + 1) % len(a)])
        return point, normals

    def normal_at(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """The true normal nearest to q and q's distance (mm) to the nearest vertex
        (infinite for a smooth curve)."""
        point, normals = self.project(q)
        gap = np.inf if not self.polygon else float(np.min(np.linalg.norm(self.points - point, axis=1)))
        return normals[0], gap

    def sampled(self, spacing: float = TRUTH_SPACING_MM) -> tuple[np.ndarray, np.ndarray]:
        """Points of the outline every ~``spacing`` mm with their true normals (vertices left
        out by VERTEX_GAP_MM on polygons): the truth's own boundary for ``exhaustive``."""
        if not self.polygon:
            p, n = self.points, self.point_normals
            seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
            s = np.concatenate([[0.0], np.cumsum(seg)])
            keep = np.searchsorted(s, np.arange(0, s[-1], spacing))
            keep = np.unique(np.minimum(keep, len(p) - 1))
            return p[keep], n[keep]
        pts, nrm = [], []
        a, b = self.points, np.roll(self.points, -1, axis=0)
        for i in range(len(a)):
            length = float(np.linalg.norm(b[i] - a[i]))
            inner = length - 2 * VERTEX_GAP_MM
            k = max(1, int(round(inner / spacing)) + 1)
            t = (VERTEX_GAP_MM + np.linspace(0, inner, k)) / length
            pts.append(a[i] + t[:, None] * (b[i] - a[i]))
            nrm.append(np.repeat(self.edge_normals[i][None], k, axis=0))
        return np.concatenate(pts), np.concatenate(nrm)


def _fit(points: np.ndarray, extent: float = 84.0) -> np.ndarray:
    """Points scaled (down only) to fit ``extent`` mm and centred in the frame."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    scale = min(1.0, extent / float(np.max(hi - lo)))
    return (points - (lo + hi) / 2) * scale + (SIZE - 1) / 2


def _ccw(p):
    x, y = p[:, 0], p[:, 1]
    return p if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0 else p[::-1]


def shapes(seed: int, n_polygons: int, n_stars: int, n_smooth: int) -> list[Truth]:
    rng = np.random.default_rng(seed)
    out = []
    suite = jg.synthetic_suite(seed, n_sequences=max(1, (n_polygons + 1) // 2))
    for seq in suite.vertices:
        for v in (seq[0], seq[-1]):
            if len([t for t in out if t.kind == "polygon"]) < n_polygons:
                out.append(Truth("polygon", _ccw(_fit(np.asarray(v)))))
    for _ in range(n_stars):
        k = int(rng.integers(5, 9))
        ang = np.arange(2 * k) * np.pi / k + rng.uniform(0, np.pi)
        r = np.where(np.arange(2 * k) % 2 == 0, rng.uniform(36, 42), rng.uniform(18, 26))
        out.append(Truth("star", _ccw(_fit(np.c_[r * np.cos(ang), r * np.sin(ang)]))))
    theta = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    for i in range(n_smooth):
        kind = ("blob", "ellipse", "disc")[i % 3]
        if kind == "blob":
            harm = np.arange(2, 6)
            a, ph = rng.uniform(0.03, 0.12, 4), rng.uniform(0, 2 * np.pi, 4)
            r = 30 * (1 + np.sum(a[:, None] * np.cos(harm[:, None] * theta[None] + ph[:, None]), 0))
            dr = 30 * np.sum(-a[:, None] * harm[:, None] * np.sin(harm[:, None] * theta[None] + ph[:, None]), 0)
        elif kind == "ellipse":
            ax, by, rot = rng.uniform(28, 40), rng.uniform(16, 30), rng.uniform(0, np.pi)
            r = ax * by / np.sqrt((by * np.cos(theta - rot)) ** 2 + (ax * np.sin(theta - rot)) ** 2)
            dr = np.gradient(r, theta)
        else:
            r, dr = np.full_like(theta, rng.uniform(24, 38)), np.zeros_like(theta)
        pts = np.c_[r * np.cos(theta), r * np.sin(theta)]
        tangent = np.c_[dr * np.cos(theta) - r * np.sin(theta), dr * np.sin(theta) + r * np.cos(theta)]
        normals = np.c_[-tangent[:, 1], tangent[:, 0]] / np.linalg.norm(tangent, axis=1, keepdims=True)
        out.append(Truth("smooth", pts - pts.mean(axis=0) + (SIZE - 1) / 2, normals, polygon=False))
    return out


def frame_of(truth: Truth, rng) -> np.ndarray:
    """The camera frame of a truth (its outline in mm is its outline in pixels, y flipped)."""
    outline_px = vision.mm_to_pixels(truth.points, SIZE)
    return render.render_outline(outline_px, render.lit_background((SIZE, SIZE)), rng=rng)


# ------------------------------------------------------------------------------ scoring
def _cofactors(w: np.ndarray) -> np.ndarray:
    """c_i = (-1)^(i+1) det(W without column i) of (4, 3) wrenches, float64."""
    return np.array([(-1) ** i * np.linalg.det(np.delete(w, i, axis=0)) for i in range(4)])


def score_on_truth(truth: Truth, contacts_mm: np.ndarray) -> dict:
    """The planned contacts put on the true outline: closure (worst case over the normals of
    vertex contacts), the paper's value and epsilon (of the first normals)."""
    feet, cands = zip(*(truth.project(np.asarray(q, np.float64)) for q in contacts_mm))
    feet = np.asarray(feet)
    closed, first = True, None
    for combo in np.ndindex(*[len(c) for c in cands]):
        a = np.array([cands[i][j] for i, j in enumerate(combo)])
        d = feet - truth.centroid
        m = d[:, 0] * a[:, 1] - d[:, 1] * a[:, 0]
        w = np.c_[a, m / truth.rho]
        c = _cofactors(w)
        ok = bool(np.all(np.abs(c) > FORM_CLOSURE_TOL) and (np.all(c > 0) or np.all(c < 0)))
        closed &= ok
        if first is None:
            first = (m, w, c)
    m, w, c = first
    n_cw, n_ccw = int(np.sum(m < 0)), int(np.sum(m > 0))
    distinct = len({tuple(np.round(f, 9)) for f in feet}) == 4
    feasible = closed and distinct and n_cw > 0 and n_ccw > 0
    value = float(np.sum(np.abs(m)) / (n_cw - n_ccw + 0.01))
    eps = 0.0
    if closed:
        eps = min(abs(c[i]) / np.linalg.norm(np.cross(w[k] - w[j], w[l] - w[j])) for i in range(4)
                  for j, k, l in [[t for t in range(4) if t != i]])
    return dict(form_closure=closed, feasible=feasible, value=value if feasible else None, epsilon=eps)


def optimum(boundary: jg.Boundary, config: jg.GAConfig) -> jg.ExhaustiveResult:
    """The proven optimum of a boundary with the config's separation and margin."""
    return jg.exhaustive(boundary, min_separation_mm=config.min_separation_mm,
                         normal_tolerance_deg=config.normal_tolerance_deg, slide_tolerance_mm=config.slide_tolerance_mm)


def truth_boundary(truth: Truth) -> jg.Boundary:
    """The truth's own dense boundary: its sampled points with their true normals."""
    pts, nrm = truth.sampled()
    return jg.Boundary.from_points(pts, normals=nrm, window=1, max_bucket=1024)


def true_optimum(truth: Truth, config: jg.GAConfig) -> jg.ExhaustiveResult:
    """The optimum of the truth's own dense boundary, with the config's separation and margin."""
    return optimum(truth_boundary(truth), config)


def normal_errors(truth: Truth, boundary: jg.Boundary) -> np.ndarray:
    """Degrees between the boundary's normals and the true normals at its points (points
    within 2 mm of a polygon's vertex left out)."""
    n = int(boundary.count)
    errs = []
    for p, a in zip(np.asarray(boundary.points)[:n], np.asarray(boundary.normals)[:n]):
        t, gap = truth.normal_at(p)
        if gap > 2.0:
            errs.append(np.degrees(np.arccos(np.clip(np.dot(a, t), -1, 1))))
    return np.asarray(errs)


#: name -> (boundary model, GA config, refinement or None)
PIPELINES = {
    "before": ("pixels", jg.GAConfig(normal_tolerance_deg=0.0, slide_tolerance_mm=0.0), None),
    "after": ("subpixel", jg.GAConfig(), None),
    "after+refine": ("subpixel", jg.GAConfig(), jg.RefineConfig()),
}


def plan(boundary: jg.Boundary, config: jg.GAConfig, refine, key) -> jg.SolveResult:
    """The pipeline's grasp of one frame: the GA, then the refinement when asked for."""
    r = jg.solve(boundary, config, key)
    if refine is None:
        return r
    one = jax.tree_util.tree_map(lambda x: x[None], (boundary, r))
    return jax.tree_util.tree_map(lambda x: x[0], jg.refine_frames(*one, config, refine))


def run(truths: list[Truth], seed: int, pipelines=PIPELINES, verbose: bool = False, optima: bool = True) -> list[dict]:
    """Every pipeline on every truth's frame: one row each. ``optima=False`` leaves out the
    exhaustive references (every ratio then reads 0): validity only, in seconds."""
    rng = np.random.default_rng(seed + 1)
    frames = [frame_of(t, rng) for t in truths]
    cache = {}
    rows = []
    for name, (model, config, refine) in pipelines.items():
        t0 = time.perf_counter()
        key = (config.normal_tolerance_deg, config.slide_tolerance_mm, config.min_separation_mm)
        for i, (truth, frame) in enumerate(zip(truths, frames)):
            fb = vision.frame_boundary(frame, model=model)
            if not fb.ok:
                rows.append(dict(pipeline=name, kind=truth.kind, shape=i, ok=False, reason=fb.reason))
                continue
            r = plan(fb.boundary, config, refine, jax.random.key(seed + i))
            if optima and (i, key) not in cache:
                cache[(i, key)] = true_optimum(truth, config)
            opt, on_model = (cache[(i, key)], optimum(fb.boundary, config)) if optima else (None, None)
            delivered = int(r.violations) == 0
            s = score_on_truth(truth, np.asarray(r.points))
            errs = normal_errors(truth, fb.boundary)
            truth_has = opt is not None and opt.violations == 0
            rows.append(dict(
                pipeline=name, kind=truth.kind, shape=i, ok=True, delivered=delivered,
                true_form_closure=s["form_closure"], true_feasible=s["feasible"], true_value=s["value"],
                true_epsilon=s["epsilon"], true_optimum=opt.value if truth_has else None,
                ratio=(s["value"] / opt.value) if delivered and s["value"] is not None and truth_has else 0.0,
                planned_value=float(r.value), planned_margin=float(r.robust_margin),
                refined=bool(r.refined),
                model_optimum=on_model.value if optima and on_model.violations == 0 else None,
                ga_ratio=float(r.value) / on_model.value if optima and delivered and on_model.violations == 0
                else None,
                normal_error_mean=float(errs.mean()) if len(errs) else None,
                normal_error_p95=float(np.percentile(errs, 95)) if len(errs) else None))
        if verbose:
            print(f"{name}: {len(truths)} shapes in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return rows


def summarize(rows: list[dict]) -> list[dict]:
    """Per pipeline and shape kind: ``valid`` is the share of delivered grasps (feasible as
    planned) in form closure on the truth; ``delivered``, the share of frames with a grasp
    where the truth has one; ``ratio``, the true value over the true optimum (0 for a frame
    whose grasp fails on the truth or that has none while the truth has one); ``ga``, the
    planned value over the optimum of the planner's own boundary."""
    out = []
    for name in dict.fromkeys(r["pipeline"] for r in rows):
        for kind in ("polygon", "star", "smooth", "all"):
            sel = [r for r in rows if r["pipeline"] == name and (kind == "all" or r["kind"] == kind) and r["ok"]]
            if not sel:
                continue
            given = [r for r in sel if r["delivered"]]
            possible = [r for r in sel if r["true_optimum"] is not None]
            ratios = np.array([r["ratio"] for r in possible]) if possible else np.zeros(1)
            ga = [r["ga_ratio"] for r in sel if r["ga_ratio"] is not None]
            errs = [r["normal_error_mean"] for r in sel if r["normal_error_mean"] is not None]
            p95 = [r["normal_error_p95"] for r in sel if r["normal_error_p95"] is not None]
            out.append(dict(pipeline=name, kind=kind, frames=len(sel),
                            valid=float(np.mean([r["true_form_closure"] for r in given])) if given else None,
                            delivered=float(np.mean([r["delivered"] for r in possible])) if possible else None,
                            ratio_median=float(np.median(ratios)), ratio_p5=float(np.percentile(ratios, 5)),
                            ga_median=float(np.median(ga)) if ga else None,
                            refined=sum(r["refined"] for r in sel),
                            normal_error_mean=float(np.mean(errs)) if errs else None,
                            normal_error_p95=float(np.median(p95)) if p95 else None))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few shapes of each kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pipelines", default=",".join(PIPELINES), help=f"comma-separated, of {','.join(PIPELINES)}")
    ap.add_argument("--no-optima", action="store_true", help="validity only: no exhaustive references")
    args = ap.parse_args(argv)
    n = (4, 2, 3) if args.quick else (24, 12, 24)
    truths = shapes(args.seed, *n)
    chosen = {name: PIPELINES[name] for name in args.pipelines.split(",")}
    rows = run(truths, args.seed, pipelines=chosen, verbose=True, optima=not args.no_optima)
    table = summarize(rows)
    _common.print_table(table)
    path = _common.write_json("real_object.json", dict(seed=args.seed, quick=args.quick, summary=table, rows=rows))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
