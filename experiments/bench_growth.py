"""A video whose object grows through several buckets: does a chunk wait for a compile?
(issue 26, item 3)

``render.render_growing_frames`` (the demo's blob growing from 0.45 to 1.25 times its size
in a 160x160 frame: boundaries from ~120 to ~340 points, buckets 192 -> 256 -> 320 -> 448),
tracked by ``pipeline.run_tracking`` with the default config in a fresh process each (no
persistent compile cache: every program compiles in the run). Each record's write time is
taken (``on_record``); a chunk's *wait* is the time from the last record of the chunk before
to its first record (its segmentation, any compile it waits for, its track call). Reported:
the median wait and the largest after chunk 0 (whose wait is the first compile), their
ratio (target at most 3), the same for the wait besides the chunk's own GA seconds (its
records' ``seconds_ga``: a cold retry is the GA's work, a compile is not), the compile seconds the stream waited for by program, the
seconds compiled in the background, and the frame rate of the summary.

    python experiments/bench_growth.py [--frames 384] [--chunk 32] [--rounds 2]
    JAXGRASP_CHECKOUT=<an older checkout> python experiments/bench_growth.py
    -> a table, results/bench_growth.json
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

SIZE, SCALE = 160, (0.45, 1.25)


def write_frames(folder: Path, frames: int) -> None:
    """The growing video as PNGs (by this checkout's renderer: an older one may lack it)."""
    import cv2

    from jaxgrasp.render import render_growing_frames

    folder.mkdir()
    for i, f in enumerate(render_growing_frames(frames, size=SIZE, scale=SCALE)):
        cv2.imwrite(str(folder / f"{i:05d}.png"), f)


def child(folder: Path, chunk: int) -> dict:
    """One run in this process: the waits between chunks and the summary's timings."""
    _common.use_checkout()
    from jaxgrasp.configs import load_config
    from jaxgrasp.pipeline import TrackOptions, run_tracking
    from jaxgrasp.vision import resolve_inputs

    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_config("default")
        opts = TrackOptions(config=cfg.ga, tracking=cfg.track, config_source=cfg.source, chunk=chunk, quiet=True,
                            progress=False, annotate=False)
        stamps: list[tuple[int, float, int | None]] = []
        t0 = time.perf_counter()
        summary = run_tracking(resolve_inputs([str(folder)]), Path(tmp) / "out", opts,
                               on_record=lambda r, fb: stamps.append((r["frame"], time.perf_counter() - t0,
                                                                      r.get("points"), r.get("seconds_ga") or 0.0)))
    by_chunk: dict[int, list[float]] = {}
    points: dict[int, int] = {}
    ga: dict[int, float] = {}
    for frame, t, n, s in stamps:
        by_chunk.setdefault(frame // chunk, []).append(t)
        points[frame // chunk] = max(points.get(frame // chunk, 0), n or 0)
        ga[frame // chunk] = ga.get(frame // chunk, 0.0) + s
    chunks = sorted(by_chunk)
    waits = [by_chunk[c][0] - (by_chunk[c - 1][-1] if c > 0 else 0.0) for c in chunks]
    return dict(waits=waits, points=[points[c] for c in chunks], ga=[ga[c] for c in chunks], buckets=summary.get("buckets", [summary["bucket"]]),
                compile_by_program=summary.get("compile_seconds_by_program", {}),
                compiled_ahead=summary.get("compiled_ahead_seconds", {}),
                from_ahead=summary.get("programs_from_ahead", []), fps=summary["fps"],
                wall=summary["wall_seconds"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=384)
    ap.add_argument("--chunk", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(Path(args.child), args.chunk)))
        return 0
    rows = []
    tmp = tempfile.TemporaryDirectory()
    folder = Path(tmp.name) / "growing"
    write_frames(folder, args.frames)
    for rnd in range(args.rounds):
        out = subprocess.run([sys.executable, __file__, "--child", str(folder), "--chunk", str(args.chunk)],
                             capture_output=True, text=True, env=dict(os.environ), check=True)
        got = json.loads(out.stdout.strip().splitlines()[-1])
        later = got["waits"][1:]
        beside = np.subtract(got["waits"], got["ga"])[1:]  # what a chunk waits for besides its own GA
        rows.append(dict(round=rnd, checkout=os.environ.get("JAXGRASP_CHECKOUT", "this"),
                         chunks=len(got["waits"]), first_wait_s=got["waits"][0],
                         median_wait_s=float(np.median(later)), largest_wait_s=float(np.max(later)),
                         ratio=float(np.max(later) / np.median(later)),
                         largest_at_chunk=int(np.argmax(later)) + 1, buckets=str(got["buckets"]),
                         median_beside_ga_s=float(np.median(beside)), largest_beside_ga_s=float(np.max(beside)),
                         ratio_beside_ga=float(np.max(beside) / np.median(beside)),
                         waited_compile=json.dumps({k: round(v, 2) for k, v in got["compile_by_program"].items()}),
                         compiled_ahead=json.dumps({k: round(v, 2) for k, v in got["compiled_ahead"].items()}),
                         from_ahead=",".join(got["from_ahead"]), fps=got["fps"], wall_s=got["wall"],
                         waits=[round(w, 2) for w in got["waits"]], ga=[round(w, 2) for w in got["ga"]],
                         points=got["points"],
                         load=round(os.getloadavg()[0], 2)))
        _common.print_table(rows[-1:], ["round", "chunks", "first_wait_s", "median_wait_s", "largest_wait_s",
                                        "ratio", "largest_at_chunk", "median_beside_ga_s", "largest_beside_ga_s",
                                        "ratio_beside_ga", "fps", "load"])
        print("  waits", rows[-1]["waits"], "\n  GA", rows[-1]["ga"], "\n  points", rows[-1]["points"], "\n  waited for", rows[-1]["waited_compile"],
              "\n  ahead", rows[-1]["compiled_ahead"], rows[-1]["from_ahead"])
    print(f"wrote {_common.write_json('bench_growth.json', dict(frames=args.frames, chunk=args.chunk, rows=rows))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
