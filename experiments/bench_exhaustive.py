"""Benchmark of jaxgrasp.exhaustive (jaxgrasp.exact): the global optimum over all C(N, 4) quadruples.

For N = 64, 128, 192, 256, 512 points (three synthetic suite shapes, resampled by arc
length to exactly N points), both objectives: compile time, the median and best wall time
of a few runs after compilation, quadruples per second, the feasible count and how many
feasible quadruples lie within 1% of the optimum ("the optimum is a needle").

Baselines, on the same machine in the same run: the per-quadruple objective kernel
(``jax.jit(paper_objective)`` on 600,000 random quadruples) and a plain chunked numpy float64
evaluation of the same constraints on precomputed quadruples (index generation not timed),
both extrapolated to C(256, 4).

    python experiments/bench_exhaustive.py [--sizes 64 128 256] [--repeats 5] [--quick]

Writes results/bench_exhaustive.json.
"""
from __future__ import annotations

import argparse
import itertools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from _common import print_table, time_call, write_json
from jaxgrasp.boundary import Boundary
from jaxgrasp.closure import FORM_CLOSURE_TOL
from jaxgrasp.exact import DEFAULT_TILE, exhaustive, exhaustive_program
from jaxgrasp.objective import COLLINEAR_RTOL, PAPER_EPS, paper_objective
from jaxgrasp.shapes import synthetic_suite


def resample(vertices, n: int) -> np.ndarray:
    """n points equally spaced by arc length along a closed polygon, from vertex 0."""
    v = np.asarray(vertices, float)
    nxt = np.roll(v, -1, axis=0)
    seg = np.linalg.norm(nxt - v, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(n) * cum[-1] / n
    k = np.searchsorted(cum, s, side="right") - 1
    t = (s - cum[k]) / seg[k]
    return v[k] + t[:, None] * (nxt[k] - v[k])


def numpy_terms(b: Boundary, quads: np.ndarray, min_sep: float = 0.0):
    """(feasible, value) of quadruples in float64 numpy: the objective.py constraints
    (each per-point field gathered once per contact)."""
    table = np.c_[np.asarray(b.points, np.float64), np.asarray(b.normals, np.float64),
                  np.asarray(b.moments, np.float64)]
    g = table[quads]  # (M, 4, 5)
    x, y, ax, ay, m = (g[..., f] for f in range(5))
    r = m / float(b.rho)
    d = {(i, j): ax[:, i] * ay[:, j] - ay[:, i] * ax[:, j] for i, j in itertools.combinations(range(4), 2)}
    c = [r[:, 1] * d[2, 3] - r[:, 2] * d[1, 3] + r[:, 3] * d[1, 2],
         -(r[:, 0] * d[2, 3] - r[:, 2] * d[0, 3] + r[:, 3] * d[0, 2]),
         r[:, 0] * d[1, 3] - r[:, 1] * d[0, 3] + r[:, 3] * d[0, 1],
         -(r[:, 0] * d[1, 2] - r[:, 1] * d[0, 2] + r[:, 2] * d[0, 1])]
    tol = FORM_CLOSURE_TOL
    lo = np.minimum(np.minimum(c[0], c[1]), np.minimum(c[2], c[3]))
    hi = np.maximum(np.maximum(c[0], c[1]), np.maximum(c[2], c[3]))
    closed = (lo > tol) | (hi < -tol)
    d2 = [(x[:, i] - x[:, j]) ** 2 + (y[:, i] - y[:, j]) ** 2 for i, j in itertools.combinations(range(4), 2)]
    max_d2 = np.maximum.reduce(d2)
    separated = np.minimum.reduce(d2) >= min_sep**2
    flat = np.ones(len(quads), bool)
    for i, j, k in itertools.combinations(range(4), 3):
        cross = (x[:, j] - x[:, i]) * (y[:, k] - y[:, i]) - (y[:, j] - y[:, i]) * (x[:, k] - x[:, i])
        flat &= np.abs(cross) <= COLLINEAR_RTOL * max_d2
    n_cw, n_ccw = (m < 0).sum(axis=1), (m > 0).sum(axis=1)
    value = np.abs(m).sum(axis=1) / (n_cw - n_ccw + PAPER_EPS)
    return closed & separated & ~flat & (n_cw > 0) & (n_ccw > 0), value


def bench_numpy(b: Boundary, chunk: int = 1 << 18) -> dict:
    n = int(b.count)
    flat = itertools.chain.from_iterable(itertools.combinations(range(n), 4))
    quads = np.fromiter(flat, np.int32, count=4 * math.comb(n, 4)).reshape(-1, 4)

    def run():
        best, count = -np.inf, 0
        for s in range(0, len(quads), chunk):
            feas, value = numpy_terms(b, quads[s:s + chunk])
            count += int(feas.sum())
            if feas.any():
                best = max(best, float(value[feas].max()))
        return best, count

    times = time_call(run, repeats=3, warmup=1)
    best, count = run()
    return dict(n=n, seconds=float(np.median(times)), rate=len(quads) / float(np.median(times)),
                n_feasible=count, best_value=best)


def bench_kernel(b: Boundary, size: int = 600_000) -> dict:
    quads = jax.random.randint(jax.random.key(0), (size, 4), 0, int(b.count), jnp.int32)
    f = jax.jit(paper_objective)
    run = lambda: jax.block_until_ready(f(b, quads))
    times = time_call(run, repeats=10, warmup=2)
    return dict(quadruples=size, seconds=float(np.median(times)), rate=size / float(np.median(times)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 192, 256, 512])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--objectives", nargs="+", default=["paper", "epsilon"])
    parser.add_argument("--quick", action="store_true", help="one shape per size, no baselines")
    args = parser.parse_args()

    suite = synthetic_suite(0, n_sequences=3, frames=1)
    kinds = suite.kinds if not args.quick else suite.kinds[:1]
    rows = []
    for n in args.sizes:
        for s, kind in enumerate(kinds):
            b = Boundary.from_points(resample(suite.vertices[s][0], n))
            for objective in args.objectives:
                t0 = time.perf_counter()
                first = exhaustive(b, objective)
                compile_s = time.perf_counter() - t0
                run = lambda: jax.block_until_ready(
                    exhaustive_program(b, jnp.float32(0.0), DEFAULT_TILE, objective, 1))
                times = time_call(run, repeats=args.repeats, warmup=1)
                med = float(np.median(times))
                stats = jax.device_get(run())
                rows.append(dict(
                    n=n, shape=kind, objective=objective, bucket=b.bucket,
                    quadruples=first.n_quadruples, compile_s=max(compile_s - med, 0.0),
                    median_s=med, min_s=float(np.min(times)), rate=first.n_quadruples / med,
                    n_feasible=first.n_feasible, n_within_1pct=first.n_within_1pct,
                    value=first.value, epsilon=first.epsilon, indices=first.indices.tolist(),
                    boxes=int(stats["n_boxes"]), dense_boxes=int(stats["n_dense_boxes"]),
                    exact_boxes=int(stats["n_exact_boxes"]), pass2_boxes=int(stats["n_pass2_boxes"]),
                ))
                r = rows[-1]
                print(f"N={n:4d} {kind:9s} {objective:7s} {med:8.4f} s  {r['rate'] / 1e9:6.2f} G quadruples/s  "
                      f"feasible {r['n_feasible']:>11d}  within 1% {r['n_within_1pct']}", flush=True)

    print()
    print_table(rows, ["n", "shape", "objective", "quadruples", "compile_s", "median_s", "min_s", "rate",
                       "n_feasible", "n_within_1pct", "dense_boxes", "exact_boxes"])

    baselines = {}
    if not args.quick:
        b = Boundary.from_points(resample(suite.vertices[0][0], 64))
        target = math.comb(256, 4)
        kern = bench_kernel(Boundary.from_points(resample(suite.vertices[0][0], 256)))
        npy = bench_numpy(b)
        kern["extrapolated_256_s"] = target / kern["rate"]
        npy["extrapolated_256_s"] = target / npy["rate"]
        ours = [r for r in rows if r["n"] == 64 and r["shape"] == suite.kinds[0] and r["objective"] == "paper"]
        if ours:
            npy["exhaustive_n_feasible"] = ours[0]["n_feasible"]
        baselines = dict(objective_kernel=kern, numpy_float64=npy)
        print()
        print(f"objective kernel (jit paper_objective, {kern['quadruples']} random quadruples): "
              f"{kern['rate'] / 1e6:.1f} M/s -> C(256,4) in {kern['extrapolated_256_s']:.2f} s")
        print(f"numpy float64, chunked, N=64: {npy['rate'] / 1e6:.1f} M/s -> C(256,4) in "
              f"{npy['extrapolated_256_s']:.2f} s (feasible {npy['n_feasible']})")
    path = write_json("bench_exhaustive.json", dict(
        tile=DEFAULT_TILE, repeats=args.repeats, rows=rows, baselines=baselines,
        note="times are wall seconds after compilation (median of repeats); other processes "
             "may share the CPU",
    ))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
