"""The frictional kernels (jaxgrasp.friction) against an independent scipy oracle, and their
throughput against an LP-per-grasp peer measured in the same run.

1. Agreement on held-out random grasps of synthetic-suite boundaries (shapes and seed the
   tests do not use): k in {2, 3, 4} x mu in {0, 0.1, 0.3, 0.5, 1.0}, ``--per-cell`` uniform
   grasps each (700: 10,500 in all), plus grasps with a repeated contact (reported apart).
   The oracle works on the kernel's own float32 edge wrenches, in float64:
   force closure by a linear programme (scipy HiGHS: max t s.t. W alpha = 0, sum alpha = 1,
   alpha >= t, with rank W = 3), epsilon (L1) and the volume by scipy.spatial.ConvexHull of
   the wrenches (eps = min of -offset over the facets when every offset < 0), L-infinity by
   ConvexHull of the 3^k sums of {0, w_i^+, w_i^-}. Closure is compared except where the
   oracle's eps is in (0, 1e-4] (near-degenerate: within 10x of the kernel's threshold
   FRICTION_CLOSURE_TOL = 1e-5); those are counted. The k = 4, mu = 0 cell is also compared
   with closure.form_closure and closure.epsilon_quality.
2. Throughput of closure + epsilon (``ferrari_canny_l1``: closure is eps > 0) on one
   226-point polygon, batches of 2^16 and 2^20 grasps, k = 2, 3, 4, mu = 0 (frictionless
   variant) and mu = 0.5 (traced), medians of interleaved rounds; the peer (one HiGHS LP
   per grasp, and LP + ConvexHull) timed on the same machine in the same run.

Prints tables and writes results/bench_friction.json.

    python experiments/bench_friction.py [--per-cell 700] [--rounds 7]
"""
from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import friction as F  # noqa: E402

KS = (2, 3, 4)
MUS = (0.0, 0.1, 0.3, 0.5, 1.0)
BAND = 1e-4  # oracle eps in (0, BAND]: near-degenerate, closure not compared
RTOL = 1e-5
SHAPES = [7 + 20 * i for i in range(10)]  # held out: tests/test_friction.py uses other shapes


# ---------------------------------------------------------------- the oracle (float64)
def lp_closure(w: np.ndarray) -> bool:
    """Force closure of wrenches (n, 3): rank 3 and a strictly positive null combination."""
    n = len(w)
    if n < 4 or np.linalg.svd(w, compute_uv=False)[-1] <= 1e-7:
        return False
    c = np.zeros(n + 1)
    c[-1] = -1.0
    a_eq = np.zeros((4, n + 1))
    a_eq[:3, :n], a_eq[3, :n] = w.T, 1.0
    a_ub = np.hstack([-np.eye(n), np.ones((n, 1))])
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(n), A_eq=a_eq, b_eq=[0, 0, 0, 1],
                  bounds=[(0, None)] * n + [(None, 1)], method="highs")
    return bool(res.status == 0 and -res.fun > 1e-9)


def hull(points: np.ndarray):
    try:
        return ConvexHull(points)
    except QhullError:  # flat or fewer than four points
        return None


def hull_eps(points: np.ndarray) -> float:
    h = hull(points)
    if h is None:
        return 0.0
    off = h.equations[:, 3]
    return float(-off.max()) if np.all(off < 0) else 0.0


def hull_volume(points: np.ndarray) -> float:
    h = hull(points)
    return 0.0 if h is None else float(h.volume)


def minkowski_points(w: np.ndarray) -> np.ndarray:
    """The 3^k sums of one of {0, w_i^+, w_i^-} per contact, w (k, 2, 3)."""
    choices = [[np.zeros(3), wi[0], wi[1]] for wi in w]
    return np.array([sum(c) for c in itertools.product(*choices)])


# ---------------------------------------------------------------- section 1
def kernels():
    def all_of(b, q, mu):
        return (F.force_closure(b, q, mu), F.ferrari_canny_l1(b, q, mu), F.ferrari_canny_linf(b, q, mu),
                F.gws_volume(b, q, mu), F.friction_wrenches(b, q, mu))
    return jax.jit(all_of)


def agreement(per_cell: int) -> dict:
    suite = jg.synthetic_suite(0)
    shapes = suite.shapes()
    bs = [jg.Boundary.from_points(shapes[s]) for s in SHAPES]
    rng = np.random.default_rng(20271)
    fn = kernels()
    fc4, eps4 = jax.jit(jg.form_closure), jax.jit(jg.epsilon_quality)
    rows, peer_lp, peer_all, identity = [], {}, {}, None
    for k in KS:
        for mu in MUS:
            cell = dict(k=k, mu=mu, grasps=0, repeated=0, closed=0, compared=0, near_degenerate=0,
                        closure_disagree=0, eps_max_rel=0.0, eps_over_rtol=0, eps_max_abs=0.0,
                        linf_max_rel=0.0, linf_over_rtol=0, vol_max_rel=0.0, vol_over_rtol=0,
                        zero_eps_when_open=True, repeated_disagree=0)
            t_lp = t_all = 0.0
            n_lp = 0
            for s, b in enumerate(bs):
                n = int(b.count)
                m = per_cell // len(bs) + (s < per_cell % len(bs))
                q = rng.integers(0, n, (m + max(1, m // 10), k))
                rep = np.zeros(len(q), bool)
                rep[m:] = True
                if k >= 2:
                    q[m:, 1] = q[m:, 0]  # a repeated contact
                closed, e1, einf, vol, w = (np.asarray(x) for x in fn(b, jnp.asarray(q, jnp.int32), jnp.float32(mu)))
                w64 = w.astype(np.float64)
                if k == 4 and mu == 0.0:
                    identity = identity or dict(grasps=0, closure_equal=0, eps_max_rel=0.0)
                    jq = jnp.asarray(q, jnp.int32)
                    f0, e0 = np.asarray(fc4(b, jq)), np.asarray(eps4(b, jq))
                    c0, e0s = (np.asarray(x) for x in jax.jit(lambda b, q: (F.force_closure(b, q, 0.0),
                                                                            F.ferrari_canny_l1(b, q, 0.0)))(b, jq))
                    identity["grasps"] += len(q)
                    identity["closure_equal"] += int(np.sum(f0 == c0))
                    both = f0 & c0
                    if both.any():
                        identity["eps_max_rel"] = max(identity["eps_max_rel"],
                                                      float(np.max(np.abs(e0s[both] - e0[both]) / e0[both])))
                for i in range(len(q)):
                    pts = w64[i].reshape(-1, 3)
                    t0 = time.perf_counter()
                    lp = lp_closure(pts)
                    t1 = time.perf_counter()
                    ref = hull_eps(pts)
                    t2 = time.perf_counter()
                    if not rep[i] and n_lp < 300:
                        t_lp, t_all, n_lp = t_lp + (t1 - t0), t_all + (t2 - t0), n_lp + 1
                    if rep[i]:
                        cell["repeated"] += 1
                        cell["repeated_disagree"] += int((0 < ref <= BAND) is False and bool(closed[i]) != lp)
                        continue
                    cell["grasps"] += 1
                    if 0 < ref <= BAND:
                        cell["near_degenerate"] += 1
                        continue
                    cell["compared"] += 1
                    cell["closed"] += int(lp)
                    cell["closure_disagree"] += int(bool(closed[i]) != lp)
                    if not closed[i]:
                        cell["zero_eps_when_open"] &= bool(e1[i] == 0 and einf[i] == 0)
                    if closed[i] and lp:
                        rel = abs(float(e1[i]) - ref) / ref
                        cell["eps_max_rel"] = max(cell["eps_max_rel"], rel)
                        cell["eps_max_abs"] = max(cell["eps_max_abs"], abs(float(e1[i]) - ref))
                        cell["eps_over_rtol"] += int(rel > RTOL)
                        ref_inf = hull_eps(minkowski_points(w64[i]))
                        rel = abs(float(einf[i]) - ref_inf) / ref_inf
                        cell["linf_max_rel"] = max(cell["linf_max_rel"], rel)
                        cell["linf_over_rtol"] += int(rel > RTOL)
                    ref_vol = hull_volume(pts)
                    if ref_vol > 1e-3:
                        rel = abs(float(vol[i]) - ref_vol) / ref_vol
                        cell["vol_max_rel"] = max(cell["vol_max_rel"], rel)
                        cell["vol_over_rtol"] += int(rel > RTOL)
            peer_lp[(k, mu)], peer_all[(k, mu)] = t_lp / n_lp, t_all / n_lp
            cell["lp_ms"] = 1e3 * t_lp / n_lp
            cell["lp_hull_ms"] = 1e3 * t_all / n_lp
            rows.append(cell)
            print(f"k={k} mu={mu}: {cell['grasps']} grasps, closure disagreements {cell['closure_disagree']}, "
                  f"eps max rel {cell['eps_max_rel']:.2e}", flush=True)
    return dict(rows=rows, identity_k4_mu0=identity, peer_lp=peer_lp, peer_all=peer_all)


# ---------------------------------------------------------------- section 2
def polygon_226() -> np.ndarray:
    from jaxgrasp.shapes import sample_polygon, starting_polygon

    pts = sample_polygon(starting_polygon(np.random.default_rng(3), "polygon"), 0.5)
    return pts[np.linspace(0, len(pts), 226, endpoint=False).astype(int)]


def throughput(rounds: int, peer_lp: dict, peer_all: dict) -> list[dict]:
    b = jg.Boundary.from_points(polygon_226())
    rng = np.random.default_rng(0)
    frictionless = jax.jit(lambda b, q: F.ferrari_canny_l1(b, q, 0.0))
    frictional = jax.jit(F.ferrari_canny_l1)
    configs = []
    for size in (1 << 16, 1 << 20):
        for k in KS:
            q = jnp.asarray(rng.integers(0, 226, (size, k)), jnp.int32)
            for mu in (0.0, 0.5):
                call = (lambda q=q: frictionless(b, q)) if mu == 0.0 else (lambda q=q, mu=mu: frictional(b, q, mu))
                call().block_until_ready()  # compile
                configs.append(dict(k=k, mu=mu, batch=size, call=call, times=[]))
    for _ in range(rounds):  # interleaved: every configuration once a round
        for c in configs:
            t0 = time.perf_counter()
            c["call"]().block_until_ready()
            c["times"].append(time.perf_counter() - t0)
    rows = []
    for c in configs:
        rate = c["batch"] / float(np.median(c["times"]))
        lp = peer_lp[(c["k"], c["mu"])]
        rows.append(dict(k=c["k"], mu=c["mu"], batch=c["batch"], grasps_per_s=rate,
                         best_grasps_per_s=c["batch"] / min(c["times"]), peer_lp_per_s=1 / lp,
                         x_peer_lp=rate * lp, x_peer_lp_hull=rate * peer_all[(c["k"], c["mu"])],
                         target_10M=bool(rate >= 1e7), target_1000x=bool(rate * lp >= 1000)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-cell", type=int, default=700)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    t0 = time.perf_counter()
    agree = agreement(args.per_cell)
    print("\n1. Agreement with the scipy oracle (held-out random grasps)")
    _common.print_table(agree["rows"], ["k", "mu", "grasps", "closed", "compared", "near_degenerate",
                                        "closure_disagree", "eps_max_rel", "eps_over_rtol", "eps_max_abs",
                                        "linf_max_rel", "linf_over_rtol", "vol_max_rel", "vol_over_rtol",
                                        "repeated", "repeated_disagree", "lp_ms", "lp_hull_ms"])
    print("k = 4, mu = 0 against closure.form_closure / epsilon_quality:", agree["identity_k4_mu0"])
    rows = throughput(args.rounds, agree["peer_lp"], agree["peer_all"])
    print("\n2. Throughput of closure + epsilon (ferrari_canny_l1), medians of interleaved rounds")
    _common.print_table(rows, ["k", "mu", "batch", "grasps_per_s", "best_grasps_per_s", "peer_lp_per_s",
                               "x_peer_lp", "x_peer_lp_hull", "target_10M", "target_1000x"])
    total = sum(r["grasps"] for r in agree["rows"])
    print(f"\n{total} grasps compared in all; {time.perf_counter() - t0:.0f} s")
    path = _common.write_json("bench_friction.json", {
        "command": "python experiments/bench_friction.py " + " ".join(sys.argv[1:]),
        "agreement": agree["rows"], "identity_k4_mu0": agree["identity_k4_mu0"], "throughput": rows,
        "load_average": list(__import__("os").getloadavg())})
    print("wrote", path)


if __name__ == "__main__":
    main()
