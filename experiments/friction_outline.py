"""Frictional grasps on real silhouettes: planned on 100x100 camera frames, tested on the truth.

The cases are ``real_silhouettes.py``'s (MPEG-7, Kimia-99, DAVIS 2016 and CTC masks made
camera frames, each with its true outline): the frame's boundary by the default vision
model, the grasp by the proof (``friction_optimum``) of ``GraspProblem(fingers=k,
friction=mu)``, planned twice: with exact force closure, and with robust force closure at
the camera's tolerances (3 degrees, 0.5 mm: what ``jaxgrasp track --fingers K --friction
MU`` plans by default). Each planned contact then touches the true outline where it faces
the finger (``Truth.facing``, as the frictionless experiment scores), and the grasp *holds*
when those true contacts, with their true normals, the true centroid and rho, are in force
closure under mu: the origin strictly inside the convex hull of their float64 friction-cone
edge wrenches (scipy's Qhull; eps_1 > 1e-9), on k distinct points.

Reported per source, k, mu and planning: ``coverage`` (frames with a feasible planned
grasp), ``valid`` (of those, the share that holds on the truth: issue 27's target is 99%),
the median true eps_1 over the planned one, and (in the JSON) each failure's largest angle
between a planned and its true normal.

    python experiments/friction_outline.py            # 25 cases a source: ~45 s (2 cores)
    python experiments/friction_outline.py --quick    # 6 cases a source, mu = 0.5
    python experiments/friction_outline.py --cases 0  # every case of every source
    python experiments/friction_outline.py --fingers 4   # four frictional fingers (~3.5 min)

Writes results/friction_outline.json (``_quick`` with --quick, ``_k4`` with --fingers 4)
and prints the table.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
import real_silhouettes as RS  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import vision  # noqa: E402

FINGERS = (2, 3)
MUS = (0.3, 0.5, 1.0)
PLANS = {"exact": (0.0, 0.0), "robust": (jg.problem.DEFAULT_NORMAL_TOLERANCE_DEG,
                                         jg.problem.DEFAULT_SLIDE_TOLERANCE_MM)}
HOLD_EPS = 1e-9


def true_eps(points: np.ndarray, normals: np.ndarray, mu: float, centroid: np.ndarray, rho: float) -> float:
    """eps_1 of contacts (k, 2) with inward unit normals under mu, float64, by Qhull: the
    distance from the origin to the hull of the edge wrenches (0 unless strictly inside)."""
    w = []
    for p, a in zip(points, normals):
        t = np.array([-a[1], a[0]])
        for s in (mu, -mu):
            f = a + s * t
            r = p - centroid
            w.append([f[0], f[1], (r[0] * f[1] - r[1] * f[0]) / rho])
    try:
        hull = ConvexHull(np.asarray(w, np.float64))
    except QhullError:  # flat: no closure
        return 0.0
    offsets = hull.equations[:, 3]
    return float(-offsets.max()) if np.all(offsets < 0) else 0.0


def score(case, b, indices, mu: float) -> dict:
    """The planned grasp on the truth: its true contacts' eps_1 and whether it holds."""
    idx = np.asarray(indices, np.int64)
    p = np.asarray(b.points, np.float64)[idx]
    a = np.asarray(b.normals, np.float64)[idx]
    feet, nrm, gap = case.truth.facing(p, a)
    distinct = len({tuple(np.round(f, 9)) for f in feet}) == len(feet)
    eps = true_eps(feet, nrm, mu, case.truth.centroid, case.truth.rho) if np.all(np.isfinite(gap)) else 0.0
    cos = np.clip(np.sum(a * nrm, axis=1) / np.linalg.norm(a, axis=1), -1.0, 1.0)
    return {"holds": bool(distinct and eps > HOLD_EPS), "true_eps": eps, "gap_px_max": float(np.max(gap)),
            "normal_error_deg_max": float(np.degrees(np.arccos(cos)).max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="6 cases a source, mu = 0.5")
    ap.add_argument("--cases", type=int, default=25, help="cases a source (0: all; default 25)")
    ap.add_argument("--fingers", type=int, nargs="+", choices=(2, 3, 4), default=list(FINGERS), metavar="K",
                    help="the fingers (default 2 3; 4 is slower: a proof of 0.1-2 s a frame)")
    args = ap.parse_args(argv)
    fingers = tuple(args.fingers)
    n = 6 if args.quick else (args.cases or None)
    mus = (0.5,) if args.quick else MUS
    t0 = time.perf_counter()
    per_case, rows = [], []
    for source in RS.SOURCES:
        try:
            cases = RS.cases(source, 100, n)
        except (OSError, ValueError) as err:  # the shared data not here
            print(f"{source}: skipped ({err})", file=sys.stderr)
            continue
        for case in cases:
            fb = vision.frame_boundary(case.frame)
            if not fb.ok:
                continue
            b = fb.boundary
            for k in fingers:
                for mu in mus:
                    for plan, (angle, slide) in PLANS.items():
                        problem = jg.GraspProblem(fingers=k, friction=mu, normal_tolerance_deg=angle,
                                                  slide_tolerance_mm=slide)
                        r = jg.friction_optimum(b, problem)
                        item = {"source": source, "name": case.name, "k": k, "mu": mu, "plan": plan,
                                "feasible": bool(r.feasible), "eps": float(r.epsilon)}
                        if item["feasible"]:
                            item.update(score(case, b, r.indices, mu))
                        per_case.append(item)
        print(f"{source}: {len(cases)} cases, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    for source in [*dict.fromkeys(i["source"] for i in per_case), "all"]:
        for k in fingers:
            for mu in mus:
                for plan in PLANS:
                    its = [i for i in per_case if (source == "all" or i["source"] == source) and i["k"] == k
                           and i["mu"] == mu and i["plan"] == plan]
                    got = [i for i in its if i["feasible"]]
                    rows.append({"source": source, "k": k, "mu": mu, "plan": plan, "frames": len(its),
                                 "coverage": len(got) / len(its) if its else None,
                                 "valid": sum(i["holds"] for i in got) / len(got) if got else None,
                                 "fails": sum(not i["holds"] for i in got),
                                 "fails_normal_error_deg": sorted(round(i["normal_error_deg_max"], 1)
                                                                  for i in got if not i["holds"]),
                                 "true_over_planned_eps": float(np.median([i["true_eps"] / i["eps"] for i in got]))
                                 if got else None})
    _common.print_table([{c: (round(v, 4) if isinstance(v, float) else v) for c, v in r.items()
                          if c != "fails_normal_error_deg"} for r in rows])
    chosen = "" if fingers == FINGERS else f"_k{''.join(map(str, fingers))}"
    out = _common.write_json(f"friction_outline{chosen}{'_quick' if args.quick else ''}.json",
                             {"rows": rows, "cases": per_case, "seconds": time.perf_counter() - t0,
                              "machine": _common.machine(), "cases_per_source": n})
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
