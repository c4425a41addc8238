"""Benchmark of jaxgrasp.exhaustive (jaxgrasp.exact): the global optimum over all C(N, 4) quadruples.

For N = 64, 128, 192, 256, 512 points (three synthetic suite shapes, resampled by arc
length to exactly N points), both objectives: compile time, the median and best wall time
of a few runs after compilation, quadruples per second, the feasible count and how many
feasible quadruples lie within 1% of the optimum ("the optimum is a needle").

Baselines, on the same machine in the same run: the per-quadruple objective kernel
(``jax.jit(paper_objective)`` on 600,000 random quadruples) and a plain chunked numpy float64
evaluation of the same constraints on precomputed quadruples (index generation not timed),
both extrapolated to C(256, 4).

Warm-started and batched proofs (section ``warm``, issue 15): on every frame after the
first of the synthetic suite's 20 sequences (200 shapes, 1 mm spacing, one 320-point
bucket) and of the recorded CTC U373 tracks (``../shared/data``; skipped when absent), the
cold proof (``exhaustive``, counts included), the proof without counts, and the warm proof
(incumbent: the previous frame's optimum carried over by ``warm_incumbents``, counts
skipped); per sequence the ratio of summed warm to summed cold times, and its median over
the sequences; every warm answer is checked against the cold one. Then (section
``batch``) the 200 synthetic shapes proved in one ``exhaustive_batch`` call, cold and warm,
after compilation.

    python experiments/bench_exhaustive.py [--sizes 64 128 256] [--repeats 5] [--quick]
    python experiments/bench_exhaustive.py --sections warm batch [--recorded-frames 10]

Writes results/bench_exhaustive.json (section ``sizes``) and
results/bench_exhaustive_warm.json (sections ``warm`` and ``batch``).
"""
from __future__ import annotations

import argparse
import itertools
import math
import os
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from _common import machine, print_table, time_call, use_checkout, write_json

use_checkout()  # JAXGRASP_CHECKOUT=DIR: another checkout's package
from jaxgrasp.boundary import Boundary  # noqa: E402
from jaxgrasp.closure import FORM_CLOSURE_TOL  # noqa: E402
from jaxgrasp.exact import DEFAULT_TILE, exhaustive, exhaustive_batch, exhaustive_program, warm_incumbents  # noqa: E402
from jaxgrasp.objective import COLLINEAR_RTOL, PAPER_EPS, paper_objective  # noqa: E402
from jaxgrasp.shapes import synthetic_suite  # noqa: E402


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


ANSWER = ("indices", "objective", "value", "violations", "epsilon", "robust_margin", "top_indices", "top_fitness")


def same_answer(a, b) -> bool:
    """Bit for bit, every answer field (counts excluded)."""
    return all(np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f))) for f in ANSWER)


def median_time(fn, repeats: int) -> float:
    return float(np.median(time_call(fn, repeats=repeats, warmup=0)))


def warm_sequence(name: str, frames: list, repeats: int) -> dict:
    """Cold (counts), cold without counts, warm without counts and warm with counts, on
    every frame after the first of one sequence (boundaries of one bucket)."""
    kinds = ("cold", "cold_nocount", "warm", "warm_count")
    times = {k: [] for k in kinds}
    opened = {k: [] for k in kinds}
    scanned = {k: [] for k in kinds}
    mismatches = 0
    prev = (frames[0], exhaustive(frames[0]))
    for b in frames[1:]:
        inc = np.asarray(warm_incumbents(prev[0], jnp.asarray(prev[1].indices), b))
        calls = {"cold": partial(exhaustive, b), "cold_nocount": partial(exhaustive, b, count=False),
                 "warm": partial(exhaustive, b, incumbent=inc, count=False),
                 "warm_count": partial(exhaustive, b, incumbent=inc)}
        results = {k: f() for k, f in calls.items()}  # (the first call of a bucket compiles)
        for k, f in calls.items():
            times[k].append(median_time(f, repeats))
            opened[k].append(results[k].boxes_opened)
            scanned[k].append(results[k].boxes_scanned)
            mismatches += not same_answer(results[k], results["cold"])
        prev = (b, results["cold"])
    total = {k: float(np.sum(v)) for k, v in times.items()}
    return dict(
        sequence=name, frames=len(frames) - 1, bucket=frames[0].bucket,
        points=int(np.median([int(b.count) for b in frames])), boxes=int(results["cold"].n_boxes),
        cold_ms=1e3 * float(np.median(times["cold"])), cold_nocount_ms=1e3 * float(np.median(times["cold_nocount"])),
        warm_ms=1e3 * float(np.median(times["warm"])), warm_count_ms=1e3 * float(np.median(times["warm_count"])),
        warm_over_cold=total["warm"] / total["cold"], nocount_over_cold=total["cold_nocount"] / total["cold"],
        warm_over_nocount=total["warm"] / total["cold_nocount"], warm_count_over_cold=total["warm_count"] / total["cold"],
        opened_cold_nocount=float(np.median(opened["cold_nocount"])), opened_warm=float(np.median(opened["warm"])),
        scanned_cold=float(np.median(scanned["cold"])), scanned_warm=float(np.median(scanned["warm"])),
        mismatches=mismatches,
    )


def recorded_sequences(max_frames: int) -> list:
    """The CTC U373 ST tracks of at least 20 frames (their first ``max_frames``, native
    resolution, 1 px = 1 mm), each repadded to its largest bucket; [] without the data."""
    from jaxgrasp import datasets

    try:
        root = datasets.data_path("ctc-u373", "wkt")
    except datasets.DataNotFoundError as err:
        print(f"recorded sequences skipped: {err}")
        return []
    out = []
    for seq in ("01_ST", "02_ST"):
        for path in sorted((root / seq / "SEG").glob("cell*.wkt")):
            track = datasets.read_ctc_track(path)
            if len(track) < 20:
                continue
            fbs = [f.boundary for f in datasets.ctc_boundaries(track[:max_frames]) if f.boundary is not None]
            if len(fbs) < 2:
                continue
            bucket = max(b.bucket for b in fbs)
            if bucket > 1024:
                continue
            out.append((f"ctc {seq} {path.stem}", [b.repad(bucket) for b in fbs]))
    return out


def bench_warm(args) -> list[dict]:
    from jaxgrasp.shapes import synthetic_suite

    suite = synthetic_suite(0)
    batch = suite.boundaries()
    rows = []
    seqs = [(f"synthetic {s} {suite.kinds[s % len(suite.kinds)]}", [batch.select(s * 10 + t) for t in range(10)])
            for s in range(20)]
    seqs += recorded_sequences(args.recorded_frames)
    for name, frames in seqs:
        rows.append(warm_sequence(name, frames, args.warm_repeats))
        r = rows[-1]
        print(f"{name:22s} N~{r['points']:4d} cold {r['cold_ms']:7.2f} ms  no count {r['cold_nocount_ms']:6.2f}  "
              f"warm {r['warm_ms']:6.2f}  warm/cold {r['warm_over_cold']:.3f}  opened {r['opened_warm']:.0f}/"
              f"{r['boxes']}  mismatches {r['mismatches']}", flush=True)
    return rows


def bench_batch(args) -> dict:
    """The 200 synthetic shapes (one 320-point bucket) in one exhaustive_batch call."""
    from jaxgrasp.shapes import synthetic_suite

    suite = synthetic_suite(0)
    batch = suite.boundaries()
    n = batch.points.shape[0]
    out = {}
    t0 = time.perf_counter()
    cold = exhaustive_batch(batch)
    out["compile_s"] = time.perf_counter() - t0
    out["cold_s"] = median_time(lambda: exhaustive_batch(batch), args.repeats)
    prev_idx = np.concatenate([cold.indices[:1], cold.indices[:-1]])
    prev = jax.tree_util.tree_map(lambda x: np.concatenate([x[:1], x[:-1]]), batch)
    inc = np.array(warm_incumbents(prev, prev_idx, batch))
    inc[np.arange(n) % 10 == 0] = -1  # the first frame of each sequence: no previous grasp
    warm = exhaustive_batch(batch, incumbents=inc)
    out["warm_s"] = median_time(lambda: exhaustive_batch(batch, incumbents=inc), args.repeats)
    counted = exhaustive_batch(batch, count=True)
    out["count_s"] = median_time(lambda: exhaustive_batch(batch, count=True), 1)
    singles = [exhaustive(batch.select(i), count=False) for i in range(0, n, 20)]
    out["mismatches"] = int(sum(not same_answer(warm.frame(i), cold.frame(i)) for i in range(n))
                            + sum(not same_answer(counted.frame(i), cold.frame(i)) for i in range(n))
                            + sum(not same_answer(s, cold.frame(20 * q)) for q, s in enumerate(singles)))
    out.update(frames=n, bucket=int(batch.points.shape[1]), opened_cold=float(np.median(cold.boxes_opened)),
               opened_warm=float(np.median(warm.boxes_opened)), devices=len(jax.devices()))
    print(f"batch of {n}: compile {out['compile_s']:.1f} s, cold {out['cold_s']:.3f} s, warm {out['warm_s']:.3f} s, "
          f"with counts {out['count_s']:.2f} s, mismatches {out['mismatches']}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sections", nargs="+", choices=("sizes", "warm", "batch"), default=["sizes", "warm", "batch"])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 192, 256, 512])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warm-repeats", type=int, default=3, help="timed calls per frame in section warm")
    parser.add_argument("--recorded-frames", type=int, default=10, help="frames per recorded track in section warm")
    parser.add_argument("--objectives", nargs="+", default=["paper", "epsilon"])
    parser.add_argument("--quick", action="store_true", help="one shape per size, no baselines")
    args = parser.parse_args()
    if "sizes" in args.sections:
        bench_sizes(args)
    if "warm" in args.sections or "batch" in args.sections:
        load = os.getloadavg()[0]
        warm = bench_warm(args) if "warm" in args.sections else []
        batch = bench_batch(args) if "batch" in args.sections else {}
        summary = {}
        for group in ("synthetic", "ctc"):
            rs = [r for r in warm if r["sequence"].startswith(group)]
            if rs:
                summary[group] = {k: float(np.median([r[k] for r in rs])) for k in (
                    "warm_over_cold", "nocount_over_cold", "warm_over_nocount", "warm_count_over_cold",
                    "cold_ms", "cold_nocount_ms", "warm_ms", "warm_count_ms", "opened_warm")}
                summary[group]["sequences"] = len(rs)
                summary[group]["mismatches"] = int(sum(r["mismatches"] for r in rs))
        if warm:
            print()
            print_table(warm, ["sequence", "points", "cold_ms", "cold_nocount_ms", "warm_ms", "warm_count_ms",
                               "warm_over_cold", "opened_warm", "scanned_warm", "mismatches"])
            for group, v in summary.items():
                print(f"{group}: median over {v['sequences']} sequences: warm/cold {v['warm_over_cold']:.3f} "
                      f"(target <= 0.25), no count/cold {v['nocount_over_cold']:.3f}, warm/no count "
                      f"{v['warm_over_nocount']:.3f}, warm with counts/cold {v['warm_count_over_cold']:.3f}")
        if batch:
            print(f"200 shapes in one batch: {batch['warm_s']:.3f} s warm, {batch['cold_s']:.3f} s cold "
                  "(target <= 2 s after compile)")
        load_after = os.getloadavg()[0]
        path = write_json("bench_exhaustive_warm.json", dict(
            tile=DEFAULT_TILE, sequences=warm, summary=summary, batch=batch, machine=machine(),
            load_before=load, load_after=load_after,
            note="wall seconds after compilation (median of repeats per frame); ratios are summed warm over "
                 "summed cold times per sequence, medians over sequences; other processes may share the CPU",
        ))
        print(f"load average {load:.2f} -> {load_after:.2f}; wrote {path}")


def bench_sizes(args) -> None:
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
