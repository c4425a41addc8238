"""Frictional grasps tracked through recorded sequences: the warm-started GA against every
frame's proven optimum, for two and three fingers.

Sources (../shared/data): the CTC cell (115 frames, 128x128 masks) and three DAVIS 2016
sequences (blackswan, dance-twirl, breakdance: 50-90 masks, scaled to 100 px high), each
frame's boundary by the vision front end (``vision.frame_boundary``, the sub-pixel model).
Per sequence and (k, mu): ``friction.track.track_friction`` with the proof (``exact``), the
GA warm-started from the previous frame's grasp (``warm``, the run of ``jaxgrasp track
--fingers K --friction MU``) and the GA from scratch every frame (``cold``). Reported:
the share of frames where the GA's eps_1 is the optimum's (within 1e-5 relative), the
median and smallest ratio to it, the share with a feasible grasp, the share whose grasp
keeps a positive robust margin at the camera's 3 degrees / 0.5 mm (``robust_margin``), the
median fingers' travel a frame (mm) and the median and p90 solve time a frame, the first
frame of each bucket (its compile) left out. With ``--hold F`` (default 0.1) the proof runs a
fourth time with the hold policy (``hold_or_move``: keep the previous grasp while it stays
feasible and within F of the optimum): the share of frames held, the median travel and the
smallest quality over the optimum's.

    python experiments/friction_track.py            # 4 sequences, k = 2, 3, mu = 0.3, 0.5, 1
    python experiments/friction_track.py --quick    # 20 frames of the CTC cell, mu = 0.5
    python experiments/friction_track.py --sizes    # proof and GA time by boundary size (synthetic)

``--sizes`` times ``friction_optimum`` and ``friction_ga`` (mu = 0.5, the median of 6 shapes
after one compiling call) on the synthetic shapes at 1, 0.5 and 0.25 mm a point (about 256,
510 and 1018 points): where the proof stops being the faster solver (``--solver auto``).

Writes results/friction_track.json (or friction_track_quick.json) and prints the table.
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

import jax  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import datasets as D  # noqa: E402
from jaxgrasp import vision  # noqa: E402
from jaxgrasp.friction.track import track_friction  # noqa: E402

FINGERS = (2, 3)
MUS = (0.3, 0.5, 1.0)
DAVIS = ("blackswan", "dance-twirl", "breakdance")
HEIGHT = 100  # DAVIS masks scaled to this many rows (the paper's camera size)
SAME = 1e-5


def sequences(quick: bool) -> dict[str, list[jg.Boundary]]:
    """name -> the boundaries of its frames (those the vision front end gives one for)."""
    out = {}
    try:
        folder = D.ctc_masks_dir()
        grays = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(folder.glob("*.png"))]
        out["ctc cell3"] = grays[:20] if quick else grays
    except (OSError, ValueError) as err:
        print(f"ctc: skipped ({err})", file=sys.stderr)
    for name in () if quick else DAVIS:
        try:
            masks = D.read_mask_folder(D.davis_annotations_dir(name))
        except (OSError, ValueError) as err:
            print(f"davis {name}: skipped ({err})", file=sys.stderr)
            continue
        frames = D.masks_to_frames(masks)
        h, w = frames.shape[1:]
        size = (round(w * HEIGHT / h), HEIGHT)
        out[f"davis {name}"] = [cv2.resize(f, size, interpolation=cv2.INTER_AREA) for f in frames]
    boundaries = {}
    for name, grays in out.items():
        fbs = [vision.frame_boundary(g, index=i) for i, g in enumerate(grays)]
        boundaries[name] = [fb.boundary for fb in fbs if fb.ok]
    return boundaries


def row_of(name: str, k: int, mu: float, boundaries, runs: dict, hold: float) -> dict:
    exact, warm, cold = (runs[s] for s in ("exact", "warm", "cold"))
    opt = np.array([g.epsilon for g in exact.grasps])
    row = {"sequence": name, "k": k, "mu": mu, "frames": len(boundaries),
           "points_median": int(np.median([int(b.count) for b in boundaries]))}
    firsts = first_of_bucket(boundaries)
    for label, run in (("warm", warm), ("cold", cold)):
        eps = np.array([g.epsilon for g in run.grasps])
        ok = opt > 0
        ratio = np.where(ok, eps / np.where(ok, opt, 1.0), 1.0)
        row[f"{label}_at_optimum"] = float(np.mean(ratio >= 1 - SAME))
        row[f"{label}_ratio_median"] = float(np.median(ratio))
        row[f"{label}_ratio_min"] = float(np.min(ratio))
    for label, run in (("exact", exact), ("warm", warm), ("cold", cold)):
        times = [s for t, s in enumerate(run.seconds) if t not in firsts]
        row[f"{label}_ms_median"] = 1e3 * float(np.median(times)) if times else None
        row[f"{label}_ms_p90"] = 1e3 * float(np.percentile(times, 90)) if times else None
        travel = [x for x in run.travel_mm if x is not None]
        row[f"{label}_travel_median_mm"] = float(np.median(travel)) if travel else None
    held = runs["hold"]
    row[f"hold{hold:g}_held_share"] = float(np.mean([g.held for g in held.grasps]))
    moved = [x for x in held.travel_mm if x is not None]
    row[f"hold{hold:g}_travel_median_mm"] = float(np.median(moved)) if moved else None
    row[f"hold{hold:g}_ratio_min"] = float(min(np.where(opt > 0, np.array([g.epsilon for g in held.grasps]) /
                                                         np.where(opt > 0, opt, 1.0), 1.0)))
    row["feasible_share"] = float(np.mean([g.feasible for g in exact.grasps]))
    row["warm_feasible_share"] = float(np.mean([g.feasible for g in warm.grasps]))
    row["warm_survives_share"] = float(np.mean([g.feasible and g.robust_margin > 0 for g in warm.grasps]))
    row["exact_survives_share"] = float(np.mean([g.feasible and g.robust_margin > 0 for g in exact.grasps]))
    return row


def first_of_bucket(boundaries) -> set[int]:
    """The frames that compile (the first of each bucket)."""
    seen, firsts = set(), set()
    for t, b in enumerate(boundaries):
        bucket = b.points.shape[-2]
        if bucket not in seen:
            seen.add(bucket)
            firsts.add(t)
    return firsts


def sizes() -> list[dict]:
    """The proof's and the GA's median time a frame by boundary size (``--sizes``)."""
    rows = []
    for spacing in (1.0, 0.5, 0.25):
        bs = [jg.Boundary.from_points(p) for p in
              jg.synthetic_suite(0, n_sequences=2, frames=3, spacing_mm=spacing).shapes()]
        for k in FINGERS:
            problem = jg.GraspProblem(fingers=k, friction=0.5)
            row = {"spacing_mm": spacing, "points_median": int(np.median([int(b.count) for b in bs])), "k": k}
            for name, solve in (("proof", lambda b: jg.friction_optimum(b, problem)),
                                ("ga", lambda b: jg.friction_ga(b, problem, jax.random.key(0)))):
                jax.block_until_ready(solve(bs[0]))  # the compile
                times = []
                for b in bs:
                    t0 = time.perf_counter()
                    jax.block_until_ready(solve(b))
                    times.append(time.perf_counter() - t0)
                row[f"{name}_ms_median"] = 1e3 * float(np.median(times))
            rows.append(row)
            print(row, file=sys.stderr, flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 frames of the CTC cell, mu = 0.5")
    ap.add_argument("--sizes", action="store_true", help="only the proof's and the GA's time by boundary size")
    ap.add_argument("--hold", type=float, default=0.1, help="the hold policy's fraction (default 0.1)")
    args = ap.parse_args(argv)
    if args.sizes:
        rows = sizes()
        _common.print_table([{c: (round(v, 2) if isinstance(v, float) else v) for c, v in r.items()} for r in rows])
        print(f"wrote {_common.write_json('friction_track_sizes.json', {'rows': rows, 'machine': _common.machine()})}",
              file=sys.stderr)
        return 0
    seqs = sequences(args.quick)
    if not seqs:
        print("no sequence found (../shared/data is absent): nothing measured", file=sys.stderr)
        return 1
    rows, t0 = [], time.perf_counter()
    key = jax.random.key(0)
    for name, boundaries in seqs.items():
        for k in FINGERS:
            for mu in (0.5,) if args.quick else MUS:
                problem = jg.GraspProblem(fingers=k, friction=mu)
                runs = {"exact": track_friction(boundaries, problem, key, solver="exact"),
                        "warm": track_friction(boundaries, problem, key),
                        "cold": track_friction(boundaries, problem, key, warm=False),
                        "hold": track_friction(boundaries, problem, key, solver="exact", hold=args.hold)}
                rows.append(row_of(name, k, mu, boundaries, runs, args.hold))
                print(f"{name} k={k} mu={mu}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    _common.print_table([{c: (round(v, 3) if isinstance(v, float) else v) for c, v in r.items()
                          if not c.endswith(("_p90", "ratio_median", "_travel_median_mm"))
                          or c.startswith(("warm", "hold"))}
                         for r in rows])
    out = _common.write_json("friction_track_quick.json" if args.quick else "friction_track.json",
                             {"rows": rows, "seconds": time.perf_counter() - t0, "machine": _common.machine(),
                              "same_tolerance": SAME})
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
