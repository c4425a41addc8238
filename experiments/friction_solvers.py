"""The frictional two-, three- and four-finger solvers on the paper's 200 synthetic shapes:
the proven optimum (``friction.friction_optimum``) against the GA (``friction.friction_ga``).

For k in {2, 3} (``--fingers``: any of 2, 3, 4) and mu in {0.1, 0.3, 0.5, 1.0} (``--mu``),
at the shapes' own sampling (1 mm: 144-298
points, buckets 192-320) and resampled to exactly 256 points (uniform in arc length): the
share of shapes with a feasible grasp, the GA's share at the proven optimum (eps_1 within
1e-6 relative, or the same indices; both infeasible counts as at it) and within 0.1%, its
relative gap (p95, max), the GA above the proof (must be 0), and the median and p95
wall time per frame of each solver, one frame a call, after compilation: every (solver,
k, bucket) program is compiled by a first call before the timed calls, and those first
calls are reported apart as compile seconds (first call minus a second one). Prints a
table and writes results/friction_solvers.json (--quick: 20 shapes,
results/friction_solvers_quick.json; other fingers or mu: their values in the name).

    python experiments/friction_solvers.py [--quick] [--seed 0]
    python experiments/friction_solvers.py --fingers 4 --mu 0.5      # results/friction_solvers_k4_mu0.5.json
"""
from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp.boundary import Boundary  # noqa: E402
from jaxgrasp.friction import FrictionGAConfig, friction_ga, friction_optimum  # noqa: E402

KS = (2, 3)
MUS = (0.1, 0.3, 0.5, 1.0)
POINTS = 256
ATOL = 2.5e-7  # the kernels' absolute float32 error on eps_1 (docs/performance.md, "Friction kernels")


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """n points of a closed polygon, uniform in arc length from its first point."""
    closed = np.vstack([points, points[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(n) * (s[-1] / n)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], -1)


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return "unknown"


def timed(fn):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    return out, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 shapes (every tenth)")
    ap.add_argument("--seed", type=int, default=0, help="the GA's key (shape i uses fold_in(key(seed), i))")
    ap.add_argument("--fingers", type=int, nargs="+", choices=(2, 3, 4), default=list(KS), metavar="K")
    ap.add_argument("--mu", type=float, nargs="+", default=list(MUS), metavar="MU")
    args = ap.parse_args(argv)
    ks, mus = tuple(args.fingers), tuple(args.mu)

    shapes = jg.synthetic_suite(0).shapes()
    ids = list(range(0, len(shapes), 10)) if args.quick else list(range(len(shapes)))
    config = FrictionGAConfig()
    sets = {"own": [Boundary.from_points(shapes[i]) for i in ids],
            str(POINTS): [Boundary.from_points(resample(shapes[i], POINTS)) for i in ids]}
    load_before = uptime()
    print(f"{len(ids)} shapes; load: {load_before}", flush=True)
    key = jax.random.key(args.seed)
    ga_keys = [jax.random.fold_in(key, i) for i in ids]

    # compile every (solver, k, bucket) program first: reported apart, excluded from the times
    compile_rows = []
    for name, bs in sets.items():
        seen = {}
        for j, b in enumerate(bs):
            seen.setdefault(b.bucket, j)
        for bucket, j in sorted(seen.items()):
            for k in ks:
                b = bs[j]
                _, first = timed(lambda: friction_optimum(b, k, 0.5))
                _, second = timed(lambda: friction_optimum(b, k, 0.5))
                _, gfirst = timed(lambda: friction_ga(b, k, 0.5, ga_keys[j], config))
                _, gsecond = timed(lambda: friction_ga(b, k, 0.5, ga_keys[j], config))
                compile_rows.append({"points": name, "bucket": bucket, "k": k, "proof_compile_s": first - second,
                                     "ga_compile_s": gfirst - gsecond})
    _common.print_table(compile_rows)

    rows, per_shape = [], {}
    for name, bs in sets.items():
        counts = [int(b.count) for b in bs]
        for k in ks:
            for mu in mus:
                proof_ms, ga_ms, feas, hit, above, boxes, near, gap = [], [], [], [], [], [], [], []
                cell = []
                for j, b in enumerate(bs):
                    r, tp = timed(lambda: friction_optimum(b, k, mu))
                    g, tg = timed(lambda: friction_ga(b, k, mu, ga_keys[j], config))
                    re, ge = float(r.epsilon), float(g.epsilon)
                    f = bool(r.feasible)
                    same = np.array_equal(np.asarray(r.indices), np.asarray(g.indices))
                    at = (not f and not bool(g.feasible)) or same or abs(ge - re) <= 1e-6 * abs(re)
                    proof_ms.append(tp * 1e3)
                    ga_ms.append(tg * 1e3)
                    feas.append(f)
                    hit.append(at)
                    # (the two programs round one grasp's eps_1 differently, by up to ~1e-7 absolute:
                    # 2.6e-8 measured on eps_1 = 0.024, 1.1e-6 relative)
                    above.append(bool(g.feasible) and not same and ge > re * (1 + 1e-6) + ATOL)
                    if f:
                        near.append(at or ge >= re * (1 - 1e-3))
                        gap.append(max(0.0, 1.0 - ge / re))
                    boxes.append(int(r.boxes_evaluated) / int(r.boxes))
                    cell.append({"shape": ids[j], "count": counts[j], "proof_indices": np.asarray(r.indices),
                                 "proof_epsilon": re, "ga_indices": np.asarray(g.indices), "ga_epsilon": ge,
                                 "proof_ms": tp * 1e3, "ga_ms": tg * 1e3, "boxes_evaluated": int(r.boxes_evaluated),
                                 "boxes": int(r.boxes), "ga_generations": int(g.generations)})
                row = {"points": name if name != "own" else f"own ({min(counts)}-{max(counts)})", "k": k, "mu": mu,
                       "feasible": float(np.mean(feas)), "ga_at_optimum": float(np.mean(hit)),
                       "ga_misses": int(len(hit) - np.sum(hit)),
                       "ga_within_0.1%": float(np.mean(near)) if near else 1.0,
                       "ga_gap_p95": float(np.percentile(gap, 95)) if gap else 0.0,
                       "ga_gap_max": float(np.max(gap)) if gap else 0.0, "ga_above_proof": int(np.sum(above)),
                       "ga_ms_median": float(np.median(ga_ms)), "ga_ms_p95": float(np.percentile(ga_ms, 95)),
                       "proof_ms_median": float(np.median(proof_ms)),
                       "proof_ms_p95": float(np.percentile(proof_ms, 95)),
                       "proof_boxes_share_median": float(np.median(boxes))}
                rows.append(row)
                per_shape[f"{name}/k{k}/mu{mu}"] = cell
                print(row, flush=True)
    load_after = uptime()
    print(f"\nload after: {load_after}\n(times: wall ms per frame, one frame a call, after compilation; "
          "compile seconds reported apart above)")
    _common.print_table(rows)
    chosen = "" if (ks, mus) == (KS, MUS) else f"_k{''.join(map(str, ks))}_mu{'_'.join(f'{m:g}' for m in mus)}"
    argv_text = " ".join(sys.argv[1:] if argv is None else argv)
    out = _common.write_json(f"friction_solvers{chosen}{'_quick' if args.quick else ''}.json",
                             {"command": f"python experiments/friction_solvers.py {argv_text}".strip(),
                              "shapes": ids, "load_before": load_before, "load_after": load_after,
                              "ga_config": {k: dataclasses.asdict(config.for_fingers(k)) for k in ks},
                              "compile": compile_rows, "rows": rows, "per_shape": per_shape})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
