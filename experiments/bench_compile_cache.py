"""The persistent compilation cache of the ``jaxgrasp`` command: time to the first frame of a
first and a second run of ``jaxgrasp track`` on the demo video, and the run's total.

Every repeat starts with an empty cache folder; the first run compiles and fills it, the
second loads from it. "First frame" is the first record in grasps.jsonl, from the start of
the process. Also a run with the cache off, as the reference.

    python experiments/bench_compile_cache.py [--repeats 3] [--frames 90]

Writes results/bench_compile_cache.json.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import print_table, write_json

JAXGRASP = [sys.executable, "-m", "jaxgrasp.cli"]


def first_frame_seconds(video: Path, out: Path, env: dict) -> tuple[float, float]:
    """(seconds to the first record, seconds to the end) of one ``jaxgrasp track`` process."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(JAXGRASP + ["track", str(video), "--out", str(out), "-q"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    jsonl, first = out / video.stem / "grasps.jsonl", None
    while proc.poll() is None:
        if first is None and jsonl.exists() and jsonl.stat().st_size > 0:
            first = time.perf_counter() - t0
        time.sleep(0.02)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"jaxgrasp track failed ({proc.returncode}): {proc.stderr.read()}")
    return (first if first is not None else total), total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--frames", type=int, default=90)
    args = ap.parse_args()
    from jaxgrasp.annotate import write_video
    from jaxgrasp.render import render_demo_frames

    work = Path(tempfile.mkdtemp(prefix="bench_cache_"))
    video = write_video(work / "demo.mp4", render_demo_frames(args.frames), fps=30.0)
    runs = {"off": [], "first": [], "second": []}
    for k in range(args.repeats):
        cache = work / f"cache{k}"
        env = dict(os.environ, JAXGRASP_COMPILE_CACHE=str(cache))
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        runs["off"].append(first_frame_seconds(video, work / f"off{k}", dict(env, JAXGRASP_COMPILE_CACHE="off")))
        runs["first"].append(first_frame_seconds(video, work / f"first{k}", env))
        runs["second"].append(first_frame_seconds(video, work / f"second{k}", env))
        print(f"repeat {k}: " + ", ".join(f"{name} {v[-1][0]:.1f} s" for name, v in runs.items()), flush=True)
    rows = [{"run": name, "first_frame_s_median": float(np.median([r[0] for r in v])),
             "total_s_median": float(np.median([r[1] for r in v])), "runs": len(v)} for name, v in runs.items()]
    ratio = rows[1]["first_frame_s_median"] / rows[2]["first_frame_s_median"]
    print_table(rows)
    print(f"first / second run, time to the first frame: {ratio:.2f}x (target >= 2x)")
    path = write_json("bench_compile_cache.json", {"frames": args.frames, "rows": rows, "ratio_first_frame": ratio,
                                                   "raw": runs})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
