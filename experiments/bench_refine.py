"""The optax refinement (``jaxgrasp.refine``) of a whole batch: its gain and its time.

The GA's grasps of a batch (``solve_batch``) are refined with ``refine_frames``: the four
contacts slide along the boundary to a better feasible grasp. Batches: the paper's 200
synthetic shapes (``synthetic_suite(0)``), and the sub-pixel boundaries of 200 frames of the
demo's rendered video (the default boundary model, on which the refinement's polyline is a
fine model of the outline). Configs: ``GAConfig()`` and ``GAConfig.paper()``.

Reported per batch and config: how many grasps the refinement improved, the relative gain
of the objective (mean over all frames, mean and max over the improved ones), whether any
frame got worse (it must not: the GA's result is kept where the refined one is not better),
and the time of one refined batch after compile (median of ``--repeats`` calls, and the
first call's). Target (issue 12): a 200-frame batch refined in at most 1 s after compile.

    python experiments/bench_refine.py [--repeats 5]
    -> a table, results/bench_refine.json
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

TARGET_S = 1.0
FRAMES = 200


def demo_boundaries(n: int) -> jg.Boundary:
    """The sub-pixel boundaries of the first ``n`` frames of the demo's video."""
    frames = render.render_demo_frames(n)
    out = vision.boundaries_from_frames(frames)
    bad = [r.reason for r in out if not r.ok]
    if bad:
        raise RuntimeError(f"demo frames without a boundary: {bad[:3]}")
    return jg.pad_boundaries([r.boundary for r in out])


def bench(name: str, boundaries: jg.Boundary, label: str, config: jg.GAConfig, repeats: int) -> dict:
    results = jg.solve_batch(boundaries, config, jax.random.key(0))
    t0 = time.perf_counter()
    refined = jax.block_until_ready(jg.refine_frames(boundaries, results, config))
    first = time.perf_counter() - t0
    times = _common.time_call(lambda: jax.block_until_ready(jg.refine_frames(boundaries, results, config)),
                              repeats=repeats, warmup=0)
    before, after = np.asarray(results.value, np.float64), np.asarray(refined.value, np.float64)
    feasible = np.asarray(results.violations) == 0
    gain = np.where(feasible, after / np.where(before != 0, before, 1.0) - 1.0, 0.0)
    improved = np.asarray(refined.refined)
    return dict(batch=name, config=label,
                frames=int(len(before)), feasible=int(feasible.sum()), refined=int(improved.sum()),
                gain_mean_pct=100 * float(gain[feasible].mean()) if feasible.any() else 0.0,
                gain_refined_mean_pct=100 * float(gain[improved].mean()) if improved.any() else 0.0,
                gain_max_pct=100 * float(gain.max()),
                worse=int(np.sum(after < before)),
                first_call_s=first, median_s=float(np.median(times)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    batches = {"synthetic_suite(0)": jax.block_until_ready(jg.synthetic_suite(0).boundaries()),
               "demo video, subpixel": demo_boundaries(FRAMES)}
    rows = []
    for name, boundaries in batches.items():
        for label, config in (("default", jg.GAConfig()), ("paper", jg.GAConfig.paper())):
            rows.append(bench(name, boundaries, label, config, args.repeats))
            print(f"{name}, {rows[-1]['config']}: done", file=sys.stderr, flush=True)
    _common.print_table(rows)
    met = all(r["median_s"] <= TARGET_S for r in rows) and not any(r["worse"] for r in rows)
    print(f"\ntarget: {FRAMES} frames refined in <= {TARGET_S} s after compile, never worse: "
          f"{'MET' if met else 'NOT MET'}")
    path = _common.write_json("bench_refine.json", dict(rows=rows, target_s=TARGET_S, target_met=met,
                                                        repeats=args.repeats))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
