"""The frictional GA's travel weight on recorded sequences: how far the fingers move a
frame, and what quality that costs, against the same GA without the weight and against
each frame's proven optimum.

The sequences of ``friction_track.py`` (the CTC cell and three DAVIS 2016 sequences, the
default vision model), k = 2 and 3 at mu = 0.5, exact force closure: ``track_friction``
warm-started, with ``FrictionGAConfig(travel_weight=W)`` for W in ``--weights`` (eps_1 minus
W x the fingers' matched travel in mm from the previous grasp; 0: eps_1 alone), and the
proof. Reported per (sequence, k, W): the fingers' median and p90 travel a frame (mm), the
median and smallest ratio of the frame's eps_1 to the proven optimum's, and the median GA
time a frame (the first frame, its compile, left out).

    python experiments/friction_travel.py                 # W = 0, 0.001, 0.003, 0.01
    python experiments/friction_travel.py --quick         # the CTC cell's first 20 frames

Writes results/friction_travel.json (or friction_travel_quick.json) and prints the table.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
from friction_track import sequences  # noqa: E402

import jax  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp.friction import FrictionGAConfig  # noqa: E402
from jaxgrasp.friction.track import track_friction  # noqa: E402

WEIGHTS = (0.0, 0.001, 0.003, 0.01)


def row_of(name: str, k: int, weight: float, run, proof) -> dict:
    travel = [t for t in run.travel_mm if t is not None]
    ratios = [g.epsilon / p.epsilon for g, p in zip(run.grasps, proof.grasps) if p.epsilon > 0]
    return {"sequence": name, "k": k, "travel_weight": weight, "frames": len(run.grasps),
            "travel_median_mm": float(np.median(travel)), "travel_p90_mm": float(np.percentile(travel, 90)),
            "ratio_median": float(np.median(ratios)), "ratio_min": float(np.min(ratios)),
            "feasible_share": float(np.mean([g.feasible for g in run.grasps])),
            "ga_ms_median": 1e3 * float(np.median(run.seconds[1:]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the CTC cell's first 20 frames")
    ap.add_argument("--weights", type=float, nargs="+", default=list(WEIGHTS), metavar="W")
    args = ap.parse_args(argv)
    seqs = sequences(args.quick)
    if not seqs:
        print("no sequence found (../shared/data is absent): nothing measured", file=sys.stderr)
        return 1
    rows, t0, key = [], time.perf_counter(), jax.random.key(0)
    for name, boundaries in seqs.items():
        for k in (2, 3):
            problem = jg.GraspProblem(fingers=k, friction=0.5)
            proof = track_friction(boundaries, problem, key, solver="exact")
            rows.append(row_of(name, k, float("nan"), proof, proof) | {"sequence": name + " (proof)"})
            for w in args.weights:
                run = track_friction(boundaries, problem, key, config=FrictionGAConfig(travel_weight=w))
                rows.append(row_of(name, k, w, run, proof))
            print(f"{name} k={k}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    _common.print_table([{c: (round(v, 3) if isinstance(v, float) else v) for c, v in r.items()} for r in rows])
    out = _common.write_json("friction_travel_quick.json" if args.quick else "friction_travel.json",
                             {"rows": rows, "weights": args.weights, "seconds": time.perf_counter() - t0,
                              "machine": _common.machine()})
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
