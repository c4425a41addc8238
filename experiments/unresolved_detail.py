"""Can the planner see the detail the camera does not resolve? Four probes (issue 24).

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

* ``single``: each contact's own tolerance, the largest angle its normal can turn either
  way with the other three fixed and the grasp still in form closure (the model's
  centroid and rho): do the failing grasps have a weaker contact than the holding ones?
* ``fingertip``: the truth touched by round fingertips of radius 0.5, 1 and 2 px instead
  of points (``real_silhouettes.score_fingertip``): a disc cannot follow detail finer than
  itself, so do the grasps that fail for point fingers hold for a small round one?

    python experiments/unresolved_detail.py [--sources mpeg7,davis] [--size 100]
    python experiments/unresolved_detail.py --probes single,fingertip --sources mpeg7,davis,kimia,ctc
    -> the tables, results/unresolved_detail.json (or --out)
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
PROBES = ("tolerance", "sharpness", "single", "fingertip")
#: Each contact's own tolerance: searched in steps of SINGLE_STEP_DEG up to SINGLE_MAX_DEG.
SINGLE_STEP_DEG, SINGLE_MAX_DEG = 0.5, 90.0
SINGLE_THRESHOLDS_DEG = (10.0, 15.0, 20.0, 25.0, 30.0)
FINGERTIP_RADII_PX = (0.0, 0.5, 1.0, 2.0)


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
    """(case index, indices, score on its truth with the planned points and normals) of every
    delivered grasp."""
    keep = [i for i, fb in enumerate(boundaries) if fb.ok]
    r = jg.solve_batch(jg.pad_boundaries([boundaries[i].boundary for i in keep]), config, jax.random.key(0))
    viol, idx, pts, nrm = (np.asarray(x) for x in (r.violations, r.indices, r.points, r.normals))
    return [(i, idx[k], dict(rs.score_on_truth(cases[i].truth, pts[k], nrm[k]), planned_points=pts[k],
                             planned_normals=nrm[k])) for k, i in enumerate(keep) if viol[k] == 0]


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


def sharpness_rows(source, size, cases, boundaries, got) -> dict[str, list[dict]]:
    """The graspable points' normal error by the edge's sharpness ("sharpness"), the
    weakest contact's sharpness of the holding and the failing grasps ("sharpness_weakest")
    and the failing grasps' contacts ("sharpness_failures")."""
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
            failures.append(dict(probe="sharpness", source=source, size=size, case=str(cases[i].name),
                                 contact_sharpness=at.round(3).tolist(),
                                 normal_error_deg=np.round(s["normal_error_deg"], 1).tolist(),
                                 corner_px=np.round(s["corner_px"], 2).tolist()))
    hold = np.asarray(weakest[True])
    summary = dict(probe="sharpness", source=source, size=size, sharpness="weakest contact",
                   holding_p5=float(np.percentile(hold, 5)), holding_p50=float(np.median(hold)),
                   failing=[round(v, 3) for v in weakest[False]],
                   failing_below_holding_p5=int(sum(v < np.percentile(hold, 5) for v in weakest[False])))
    return dict(sharpness=rows, sharpness_weakest=[summary], sharpness_failures=failures)


def single_contact_tolerance(points, normals, centroid, rho) -> np.ndarray:
    """(4,) degrees: for each contact, the largest angle (in SINGLE_STEP_DEG steps, at most
    SINGLE_MAX_DEG) by which its normal can turn either way, the other three fixed, with
    the four wrenches (n, (p - c) x n / rho) still in form closure; 0 when not closed."""
    n = np.asarray(normals, np.float64)

    def closed(nrm) -> bool:
        return rs.form_closed(rs.wrenches(points, nrm, centroid, rho)[0])

    if not closed(n):
        return np.zeros(4)
    out = np.full(4, SINGLE_MAX_DEG)
    for i in range(4):
        for deg in np.arange(SINGLE_STEP_DEG, SINGLE_MAX_DEG + SINGLE_STEP_DEG / 2, SINGLE_STEP_DEG):
            turned = []
            for sign in (1.0, -1.0):
                t = np.radians(sign * deg)
                m = n.copy()
                m[i] = [np.cos(t) * n[i, 0] - np.sin(t) * n[i, 1], np.sin(t) * n[i, 0] + np.cos(t) * n[i, 1]]
                turned.append(closed(m))
            if not all(turned):
                out[i] = deg - SINGLE_STEP_DEG
                break
    return out


def single_rows(source, size, cases, boundaries, got) -> dict[str, list[dict]]:
    """The share of the holding and the failing grasps a threshold on the weakest contact's
    own tolerance would keep ("single"), that tolerance's spread ("single_weakest") and the
    failing grasps' tolerances and normal errors ("single_failures")."""
    weakest = {True: [], False: []}
    failures = []
    for i, idx, s in got:
        b = boundaries[i].boundary
        tol = single_contact_tolerance(np.asarray(b.points)[idx], np.asarray(b.normals)[idx], b.centroid, b.rho)
        weakest[bool(s["holds"])].append(float(tol.min()))
        if not s["holds"]:
            failures.append(dict(probe="single", source=source, size=size, case=str(cases[i].name),
                                 tolerance_deg=tol.tolist(), normal_error_deg=np.round(s["normal_error_deg"], 1).tolist()))
    hold, fail = np.asarray(weakest[True]), np.asarray(weakest[False])
    rows = [dict(probe="single", source=source, size=size, threshold_deg=t,
                 holding_kept=float(np.mean(hold >= t)) if len(hold) else None,
                 failing_kept=int(np.sum(fail >= t)), failing=len(fail)) for t in SINGLE_THRESHOLDS_DEG]
    spread = [dict(probe="single", source=source, size=size, holding=len(hold),
                   holding_weakest_p10=float(np.percentile(hold, 10)) if len(hold) else None,
                   holding_weakest_p50=float(np.median(hold)) if len(hold) else None,
                   failing_weakest=fail.tolist())]
    return dict(single=rows, single_weakest=spread, single_failures=failures)


def fingertip_rows(source, size, cases, got) -> dict[str, list[dict]]:
    """Validity of the delivered grasps for the scoring's point fingers (the nearest facing
    truth point), for a point finger moving along its planned normal (radius 0) and for
    round fingertips ("fingertip"), and the grasps whose verdict a contact model changes
    against the scoring's ("fingertip_changed")."""
    models = {"nearest facing point": None, **{f"disc r = {r:g} px": r for r in FINGERTIP_RADII_PX}}
    rows, changed = [], []
    for label, radius in models.items():
        holds, reached = [], []
        for i, idx, s in got:
            t = dict(holds=s["holds"], reached=True, normal_error_deg=s["normal_error_deg"]) if radius is None else \
                rs.score_fingertip(cases[i].truth, s["planned_points"], s["planned_normals"], radius)
            holds.append(bool(t["holds"]))
            reached.append(bool(t["reached"]))
            if bool(t["holds"]) != bool(s["holds"]):
                changed.append(dict(probe="fingertip", source=source, size=size, case=str(cases[i].name),
                                    contact=label, point_holds=bool(s["holds"]), holds=bool(t["holds"]),
                                    reached=bool(t["reached"]),
                                    normal_error_deg=None if t["normal_error_deg"] is None
                                    else np.round(t["normal_error_deg"], 1).tolist()))
        h, r = np.asarray(holds, bool), np.asarray(reached, bool)
        rows.append(dict(probe="fingertip", source=source, size=size, contact=label, delivered=len(h),
                         holding=int(h.sum()), valid=float(h.mean()) if len(h) else None,
                         unreached=int((~r).sum()), valid_of_reached=float(h[r].mean()) if r.any() else None))
    return dict(fingertip=rows, fingertip_changed=changed)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sources", default="mpeg7,davis")
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("-n", type=int, default=None, help="at most this many cases a source (default DEFAULT_N)")
    ap.add_argument("--probes", default=",".join(PROBES), help="comma-separated, of " + ",".join(PROBES))
    ap.add_argument("--out", default="unresolved_detail.json", help="the JSON: a name (under results/) or a path")
    args = ap.parse_args(argv)
    probes = args.probes.split(",")
    unknown = sorted(set(probes) - set(PROBES)) + sorted(set(args.sources.split(",")) - set(DEFAULT_N))
    if unknown:
        ap.error(f"unknown probe or source: {', '.join(unknown)}")
    tables: dict[str, list] = {}  # every probe's tables, in the order they come
    for source in args.sources.split(","):
        cases = rs.cases(source, args.size, n=args.n or DEFAULT_N[source])
        boundaries = [vision.frame_boundary(c.frame) for c in cases]
        got = plan(cases, boundaries, jg.GAConfig()) if set(probes) - {"tolerance"} else []
        for name, tables_of in (("tolerance", lambda: dict(tolerance=tolerance_rows(source, args.size, cases, boundaries))),
                                ("sharpness", lambda: sharpness_rows(source, args.size, cases, boundaries, got)),
                                ("single", lambda: single_rows(source, args.size, cases, boundaries, got)),
                                ("fingertip", lambda: fingertip_rows(source, args.size, cases, got))):
            if name in probes:
                for table, rows in tables_of().items():
                    tables.setdefault(table, []).extend(rows)
    for rows in tables.values():
        _common.print_table(rows)
    print(f"wrote {_common.write_json(args.out, tables)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
