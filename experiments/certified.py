"""Certified tracking against the GA: every frame's proven optimum, and the GA's gap to it.

Sequences: the paper's synthetic suite (20 sequences x 10 frames), the demo's rendered
100x100 camera frames (90, through the vision front end), and the recorded sequences of
``../shared/data`` when present (the CTC U373 cell, 115 frames as masks; the DAVIS
blackswan masks, 50 frames, resampled to 2 px). For each, with ``GAConfig.paper()`` (the
paper's exact closure) and ``GAConfig()`` (robust closure):

- ``certified.track_exact`` warm (each proof seeded with the previous frame's optimum) and
  cold (no incumbent), both without the feasible count: milliseconds a frame (median), the
  warm/cold ratio per sequence (median over sequences; target at most 1/4); the answers
  must be identical (checked here, bit for bit, on the optimum's indices and objective);
- ``regrasp.track`` (the GA, warm-started as ``jaxgrasp track`` runs it): milliseconds a
  frame and its gap to the proven optimum, frame by frame.

Then ``jaxgrasp track --solver exact --no-annotated`` end to end on a 300-frame 100x100
render, the second of two runs in one process (compile excluded; target: at least 60
frames per second). Writes results/certified.json and docs/figures/certified.png.
``--end-to-end N``: only the end-to-end runs, the paper's closure and the default config
alternated N times (results/certified_end_to_end.json; ``JAXGRASP_CHECKOUT=DIR`` runs
another checkout's package, ``_common.use_checkout``).

    python experiments/certified.py [--quick]
    python experiments/certified.py --end-to-end 3
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

_common.use_checkout()
import jaxgrasp as jg  # noqa: E402
from jaxgrasp import cli, datasets, render, vision  # noqa: E402
from jaxgrasp.annotate import write_video  # noqa: E402
from jaxgrasp.certified import track_exact  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def sequences(quick: bool) -> dict[str, jg.Boundary]:
    """Each input as (S, T) boundaries on one bucket."""
    out = {"synthetic suite": jg.synthetic_suite(0, n_sequences=4 if quick else 20).sequence_boundaries()}
    n = 30 if quick else 90
    fbs = vision.boundaries_from_frames(render.render_demo_frames(n))
    out["demo video"] = jg.pad_boundaries([fb.boundary for fb in fbs], shape=(1, n))
    cell = DATA / "ctc-u373" / "masks_02_ST_cell3_crop128"
    if cell.exists():
        res = [r for r in datasets.mask_boundaries(cell, object="dark") if r.ok][: 30 if quick else None]
        out["CTC U373 cell"] = jg.pad_boundaries([r.boundary for r in res], shape=(1, len(res)))
    swan = DATA / "davis2016" / "blackswan" / "Annotations"
    if swan.exists():
        res = [r for r in datasets.mask_boundaries(swan, object="light", resample_mm=2.0) if r.ok][: 20 if quick else None]
        out["DAVIS blackswan"] = jg.pad_boundaries([r.boundary for r in res], shape=(1, len(res)))
    return out


def timed_exact(frames, config, warm: bool):
    track_exact(frames.select(slice(0, 1)), config, warm=warm)  # compile (the bucket's programs)
    t0 = time.perf_counter()
    out, certs = track_exact(frames, config, warm=warm)
    wall = time.perf_counter() - t0
    secs = np.array([[c.seconds for c in row] for row in certs])
    return out, secs, wall


def timed_ga(frames, config):
    key = jax.random.key(0)
    jax.block_until_ready(jg.track(frames, config, key))
    t0 = time.perf_counter()
    out = jax.block_until_ready(jg.track(frames, config, key))
    return out, time.perf_counter() - t0


def end_to_end_fps(frames: int, config: str) -> float:
    with tempfile.TemporaryDirectory() as d:
        video = write_video(Path(d) / "blob.mp4", render.render_demo_frames(frames), fps=30)
        argv = ["track", str(video), "--out", str(Path(d) / "out"), "--config", config, "--solver", "exact", "-q",
                "--overwrite", "--no-annotated"]
        cli.main(argv)
        t0 = time.perf_counter()
        cli.main(argv)
        wall = time.perf_counter() - t0
        return json.loads((Path(d) / "out" / "summary.json").read_text())["frames"] / wall


def figure(gaps: dict, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.2 * len(gaps)))
    FigureCanvasAgg(fig)
    for i, (name, gap) in enumerate(gaps.items()):
        ax = fig.add_subplot(len(gaps), 1, i + 1)
        flat = gap.reshape(-1)
        ax.plot(np.arange(flat.size), 100 * flat, ".", ms=3)
        ax.set_ylabel("GA gap to the proven optimum (%)")
        ax.set_title(f"{name}: median {100 * np.median(flat):.3f}%, {np.mean(flat <= 1e-3):.0%} of frames within 0.1%",
                     fontsize=9)
        ax.grid(alpha=0.3)
    ax.set_xlabel("frame (sequences one after another)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--end-to-end", type=int, default=0, metavar="N", help="only the end-to-end runs, N rounds")
    args = ap.parse_args()
    if args.end_to_end:
        runs = []
        for _ in range(args.end_to_end):
            for c in ("paper", "default"):
                runs.append({"config": c, "fps": end_to_end_fps(300, c), "load": os.getloadavg()[0]})
                print(runs[-1], flush=True)
        medians = {c: float(np.median([r["fps"] for r in runs if r["config"] == c])) for c in ("paper", "default")}
        print(f"jaxgrasp track --solver exact end to end (compile excluded), median fps: {medians}")
        path = _common.write_json("certified_end_to_end.json", {"runs": runs, "median_fps": medians,
                                                                  "checkout": _common.use_checkout()})
        print(f"wrote {path}")
        return
    inputs = sequences(args.quick)
    rows, gaps = [], {}
    for cname, config in (("paper", jg.GAConfig.paper()), ("default", jg.GAConfig())):
        for name, frames in inputs.items():
            warm, warm_secs, _ = timed_exact(frames, config, True)
            cold, cold_secs, _ = timed_exact(frames, config, False)
            same = (np.array_equal(np.asarray(warm.grasp.indices), np.asarray(cold.grasp.indices))
                    and np.array_equal(np.asarray(warm.grasp.objective), np.asarray(cold.grasp.objective)))
            ga, ga_wall = timed_ga(frames, config)
            best = np.asarray(warm.grasp.objective, np.float64)
            got = np.asarray(ga.grasp.objective, np.float64)
            feasible = np.asarray(warm.grasp.feasible)
            gap = np.where(feasible, (best - np.where(np.asarray(ga.grasp.feasible), got, 0.0)) / np.abs(best), 0.0)
            gaps[f"{name} ({cname})"] = gap
            per_seq = np.median(warm_secs[:, 1:], axis=1) / np.median(cold_secs[:, 1:], axis=1)
            n = frames.points.shape[0] * frames.points.shape[1]
            rows.append({"config": cname, "input": name, "frames": n, "points_median": float(np.median(frames.count)),
                         "exact_warm_ms": 1e3 * float(np.median(warm_secs)),
                         "exact_cold_ms": 1e3 * float(np.median(cold_secs)),
                         "warm_over_cold": float(np.median(per_seq)), "same_answers": bool(same),
                         "ga_ms": 1e3 * ga_wall / n, "ga_gap_median": float(np.median(gap)),
                         "ga_gap_p95": float(np.percentile(gap, 95)), "ga_within_0p1pct": float(np.mean(gap <= 1e-3)),
                         "load": os.getloadavg()[0]})
            print(rows[-1], flush=True)
    fps = {c: end_to_end_fps(90 if args.quick else 300, c) for c in ("paper", "default")}
    _common.print_table(rows)
    print(f"jaxgrasp track --solver exact end to end (compile excluded): {fps}")
    figure({k: v for k, v in gaps.items() if "(paper)" in k}, ROOT / "docs" / "figures" / "certified.png")
    path = _common.write_json("certified.json", {"rows": rows, "fps": fps, "quick": args.quick})
    print(f"wrote {path} and docs/figures/certified.png")


if __name__ == "__main__":
    main()
