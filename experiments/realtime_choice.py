"""The realtime config before and after the sweep that chose it, on video.

``jaxgrasp sweep realtime`` chose ``configs/realtime.toml`` on the 200 synthetic shapes
(docs/performance.md, "Sweeps"). This measures both on what the config is for, tracking:

1. ``track`` of the demo's rendered camera frames (through the vision front end, one
   sequence) and of the synthetic suite's 20 sequences: every frame's objective as a
   fraction of its proven optimum (``exhaustive`` with the config's robust tolerances;
   median, 5th percentile, share within 0.1%) and the milliseconds a frame, after compile;
2. ``jaxgrasp track --config FILE --no-annotated`` of a rendered 300-frame 100x100 video end
   to end, run twice in one process and the second timed (compiled by then): frames per
   second (target: at least 30).

Before and after are interleaved (``--repeats`` rounds). Prints a table, writes
results/realtime_choice.json.

    python experiments/realtime_choice.py [--repeats 2] [--frames 300]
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
from warm_policy import demo_frames, measure  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import cli  # noqa: E402
from jaxgrasp.annotate import write_video  # noqa: E402
from jaxgrasp.render import render_demo_frames  # noqa: E402

#: The realtime config's [ga] before the sweep (the [track] table is unchanged).
BEFORE = {"mutation_rate": 0.12, "stall_generations": 200, "max_generations": 1000}


def robust_optima(frames: jg.Boundary, config: jg.GAConfig) -> np.ndarray:
    """The proven optimum of every frame of (S, T) frames under the config's feasibility."""
    s, t = frames.points.shape[:2]
    flat = jax.tree_util.tree_map(lambda x: x.reshape((s * t,) + x.shape[2:]), frames)
    return np.array([jg.exhaustive(flat.select(i), normal_tolerance_deg=config.normal_tolerance_deg,
                                   slide_tolerance_mm=config.slide_tolerance_mm,
                                   min_separation_mm=config.min_separation_mm).objective
                     for i in range(s * t)]).reshape(s, t)


def toml_of(config: jg.GAConfig, track: jg.TrackConfig) -> str:
    ga = "\n".join(f"{k} = {json.dumps(v)}" for k, v in config.__dict__.items() if v is not None)
    return (f"[ga]\n{ga}\n[track]\nwarm_stall_generations = {track.warm_stall_generations}\n"
            f"warm_max_generations = {track.warm_max_generations}\n")


def track_fps(video: Path, config_file: Path, out: Path) -> float:
    """Frames per second of the second of two ``jaxgrasp track`` runs in this process."""
    argv = ["track", str(video), "--config", str(config_file), "--out", str(out), "-q", "--overwrite",
            "--no-annotated"]
    cli.main(argv)
    t0 = time.perf_counter()
    cli.main(argv)
    wall = time.perf_counter() - t0
    frames = json.loads((out / "summary.json").read_text())["frames"]
    return frames / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    after, track, _ = jg.load_config("realtime")
    before = after.replace(**BEFORE)
    configs = {"before": before, "after": after}
    inputs = {"demo video (90 frames)": demo_frames(90), "synthetic suite": jg.synthetic_suite(0).sequence_boundaries()}
    best = {name: robust_optima(frames, after) for name, frames in inputs.items()}
    rows = []
    key = jax.random.key(0)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        video = write_video(d / "blob.mp4", render_demo_frames(args.frames), fps=30)
        files = {}
        for name, cfg in configs.items():
            files[name] = d / f"{name}.toml"
            files[name].write_text(toml_of(cfg, track))
        for r in range(args.repeats):
            for name, cfg in configs.items():
                for what, frames in inputs.items():
                    m = measure(frames, best[what], cfg, track, key, 3)
                    rows.append({"config": name, "round": r, "input": what, **m})
                fps = track_fps(video, files[name], d / f"out_{name}")
                rows.append({"config": name, "round": r, "input": f"jaxgrasp track, {args.frames} frames",
                             "fps": fps, "load": os.getloadavg()[0]})
                print(f"round {r} {name}: {fps:.1f} fps", flush=True)
    _common.print_table(rows)
    summary = {}
    for name in configs:
        mine = [x for x in rows if x["config"] == name]
        summary[name] = {"fps_median": float(np.median([x["fps"] for x in mine if "fps" in x]))}
        for what in inputs:
            sel = [x for x in mine if x["input"] == what]
            summary[name][what] = {k: float(np.median([x[k] for x in sel]))
                                   for k in ("ratio_median", "ratio_p5", "within_0p1pct", "ms_per_frame")}
    print(json.dumps(summary, indent=2))
    path = _common.write_json("realtime_choice.json", {"before": BEFORE, "rows": rows, "summary": summary})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
