"""Can the planner see the detail the camera does not resolve? Two probes (issue 24).

The grasps that still fail on real silhouettes (docs/performance.md, "Only what the camera
resolves") have a contact within a fraction of a pixel of a true tip whose normal is tens of
degrees off the model's, on outlines the frame shows as straight. Two ways a planner could
still avoid them, measured on the frames of ``real_silhouettes.cases`` (the default GA, one
``solve_batch`` a source, every delivered grasp scored on the truth):

* ``tolerance``: a larger robust normal tolerance everywhere (``normal_tolerance_deg``
  3, 6, 10, 15): does a grasp that survives larger normal errors hold on the truth?
* ``sharpness``: the edge's sharpness in the image at each model point (the grey gradient's
  magnitude there, Sobel, over the frame's median on the boundary): detail finer than a
  pixel blurs the edge, so a soft edge might mark it. Reported: the graspable points'
  normal error by sharpness, and the sharpness of the failing grasps' contacts against the
  holding grasps' weakest contact.

    python experiments/unresolved_detail.py [--sources mpeg7,davis] [--size 100]
    -> two tables, results/unresolved_detail.json
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

_common.use_checkout()
import jax  # noqa: E402

import jaxgrasp as jg  # noqa: E402
import real_silhouettes as rs  # noqa: E402
from jaxgrasp import vision  # noqa: E402
from jaxgrasp.vision.units import mm_to_pixels  # noqa: E402

#: Cases a source (as resolution_cost.py).
DEFAULT_N = {"mpeg7": 70, "kimia": 99, "davis": 60, "ctc": 60}
TOLERANCES_DEG = (3.0, 6.0, 10.0, 15.0)
SHARPNESS_BINS = (0.0, 0.6, 0.75, 0.9, 1.1, np.inf)


def bilinear(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """``image`` sampled at (column, row) points ``xy``, bilinearly."""
    x, y = xy[:, 0], xy[:, 1]
    x0 = np.clip(np.floor(x).astype(int), 0, image.shape[1] - 2)
    y0 = np.clip(np.floor(y).astype(int), 0, image.shape[0] - 2)
    fx, fy = x - x0, y - y0
    return (image[y0, x0] * (1 - fx) * (1 - fy) + image[y0, x0 + 1] * fx * (1 - fy)
            + image[y0 + 1, x0] * (1 - fx) * fy + image[y0 + 1, x0 + 1] * fx * fy)


def sharpness(frame: np.ndarray, fb) -> np.ndarray:
    """Per model point, the grey gradient's magnitude there over its median on the boundary."""
    grey = frame.astype(np.float64)
    if grey.ndim == 3:
        grey = grey.mean(axis=2)
    magnitude = np.hypot(cv2.Sobel(grey, cv2.CV_64F, 1, 0, ksize=3), cv2.Sobel(grey, cv2.CV_64F, 0, 1, ksize=3))
    n = int(fb.boundary.count)
    at = bilinear(magnitude, mm_to_pixels(np.asarray(fb.boundary.points)[:n], frame.shape[0], fb.mm_per_px))
    return at / np.median(at)


def plan(cases, boundaries, config):
    """(case index, SolveResult row) of every delivered grasp, and the score on its truth."""
    keep = [i for i, fb in enumerate(boundaries) if fb.ok]
    r = jg.solve_batch(jg.pad_boundaries([boundaries[i].boundary for i in keep]), config, jax.random.key(0))
    viol, idx, pts, nrm, val = (np.asarray(x) for x in (r.violations, r.indices, r.points, r.normals, r.value))
    return [(i, idx[k], rs.score_on_truth(cases[i].truth, pts[k], nrm[k])) for k, i in enumerate(keep) if viol[k] == 0]


def tolerance_rows(source, size, cases, boundaries) -> list[dict]:
    rows = []
    for tol in TOLERANCES_DEG:
        t0 = time.perf_counter()
        got = plan(cases, boundaries, jg.GAConfig(normal_tolerance_deg=tol))
        holds = [s["holds"] for _, _, s in got]
        rows.append(dict(probe="tolerance", source=source, size=size, normal_tolerance_deg=tol, frames=len(cases),
                         delivered=len(got), valid=float(np.mean(holds)) if got else None,
                         coverage=len(got) / len(cases), failures=int(len(holds) - sum(holds)),
                         seconds=round(time.perf_counter() - t0, 1)))
    return rows


def sharpness_rows(source, size, cases, boundaries) -> tuple[list[dict], list[dict]]:
    got = plan(cases, boundaries, jg.GAConfig())
    errors, sharp = [], []
    for fb, case in zip(boundaries, cases):
        if fb.ok:
            e = rs.point_errors(case.truth, fb)
            errors.append(e["normal_error_deg"][e["graspable"]])
            sharp.append(sharpness(case.frame, fb)[e["graspable"]])
    err, shp = np.concatenate(errors), np.concatenate(sharp)
    rows = []
    for lo, hi in zip(SHARPNESS_BINS[:-1], SHARPNESS_BINS[1:]):
        sel = (shp >= lo) & (shp < hi)
        if sel.any():
            rows.append(dict(probe="sharpness", source=source, size=size, sharpness=f"[{lo:g}, {hi:g})",
                             points=int(sel.sum()), **{f"normal_error_{q}": float(np.percentile(err[sel], q))
                                                       for q in (50, 95, 99)}))
    weakest = {True: [], False: []}
    failures = []
    for i, idx, s in got:
        at = sharpness(cases[i].frame, boundaries[i])[idx]
        weakest[bool(s["holds"])].append(float(at.min()))
        if not s["holds"]:
            failures.append(dict(source=source, size=size, case=str(cases[i].name), contact_sharpness=at.round(3).tolist(),
                                 normal_error_deg=np.round(s["normal_error_deg"], 1).tolist(),
                                 corner_px=np.round(s["corner_px"], 2).tolist()))
    hold = np.asarray(weakest[True])
    summary = dict(probe="sharpness", source=source, size=size, sharpness="weakest contact",
                   holding_p5=float(np.percentile(hold, 5)), holding_p50=float(np.median(hold)),
                   failing=[round(v, 3) for v in weakest[False]],
                   failing_below_holding_p5=int(sum(v < np.percentile(hold, 5) for v in weakest[False])))
    return rows + [summary], failures


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sources", default="mpeg7,davis")
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("-n", type=int, default=None, help="at most this many cases a source (default DEFAULT_N)")
    args = ap.parse_args(argv)
    tol, sharp, failures = [], [], []
    for source in args.sources.split(","):
        cases = rs.cases(source, args.size, n=args.n or DEFAULT_N[source])
        boundaries = [vision.frame_boundary(c.frame) for c in cases]
        tol += tolerance_rows(source, args.size, cases, boundaries)
        rows, fails = sharpness_rows(source, args.size, cases, boundaries)
        sharp += rows
        failures += fails
    _common.print_table(tol)
    _common.print_table([r for r in sharp if r["sharpness"] != "weakest contact"])
    _common.print_table([r for r in sharp if r["sharpness"] == "weakest contact"])
    _common.print_table(failures)
    print(f"wrote {_common.write_json('unresolved_detail.json', dict(tolerance=tol, sharpness=sharp, failures=failures))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
