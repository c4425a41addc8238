"""Benchmark the vision front end: ms per frame for segmentation and boundary extraction.

Target (issue): segmentation + boundary extraction <= 1 ms per 100x100 frame (the paper's
camera resolution). Frames are a slowly deforming dark blob on a light background with
blur and noise, like the paper's black cloth; real mask sequences from ../shared/data are
timed too when present.

Every step is timed frame by frame with ``time.perf_counter`` after a warm-up; the table
gives the median, the 90th percentile and the mean in ms per frame. ``Boundary`` building
(``Boundary.from_points``: numpy geometry plus jax device arrays) is reported on its own
row: it is not part of the vision target.

    .venv/bin/python experiments/bench_vision.py [--frames 1000] [--threads N]
    -> prints a table, writes results/bench_vision.json
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from jaxgrasp import vision as V  # noqa: E402
from jaxgrasp import datasets as D  # noqa: E402

TARGET_MS = 1.0


def blob_frames(n: int, shape=(100, 100), seed: int = 0) -> np.ndarray:
    """A dark blob whose radius profile changes slowly, on a light noisy background."""
    rng = np.random.default_rng(seed)
    h, w = shape
    theta = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    out = np.empty((n, h, w), np.uint8)
    base = 0.3 * min(h, w)
    for i in range(n):
        t = 2 * np.pi * i / max(n, 1)
        r = base * (1 + 0.15 * np.sin(3 * theta + t) + 0.08 * np.cos(5 * theta - 2 * t))
        pts = np.stack([w / 2 + r * np.cos(theta), h / 2 + r * np.sin(theta)], 1)
        img = np.full(shape, 205.0, np.float32)
        cv2.fillPoly(img, [np.rint(pts).astype(np.int32)], 45.0)
        img = cv2.GaussianBlur(img, (5, 5), 1.0) + rng.normal(0, 6.0, shape)
        out[i] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out


def time_per_frame(fn, frames, warmup: int = 20) -> np.ndarray:
    for f in frames[:warmup]:
        fn(f)
    ts = np.empty(len(frames))
    for i, f in enumerate(frames):
        t0 = time.perf_counter()
        fn(f)
        ts[i] = time.perf_counter() - t0
    return ts * 1e3


def stats(ms: np.ndarray) -> dict:
    return dict(median_ms=float(np.median(ms)), p90_ms=float(np.percentile(ms, 90)),
                mean_ms=float(ms.mean()), frames=int(len(ms)))


def seg_and_extract(**kw):
    def fn(f):
        m = V.segment(f, **kw)
        return V.extract_boundary(m)
    return fn


def rows_for(name: str, frames: np.ndarray, seg_kw: dict, full: bool) -> list[dict]:
    rows = []
    masks = [V.segment(f, **seg_kw) for f in frames[:50]]
    add = lambda step, ms: rows.append(dict(frames_set=name, shape=list(frames.shape[1:]),
                                            step=step, **stats(ms)))
    add("segment", time_per_frame(lambda f: V.segment(f, **seg_kw), frames))
    add("extract_boundary", time_per_frame(V.extract_boundary, np.stack(masks)))
    add("segment+extract (target)", time_per_frame(seg_and_extract(**seg_kw), frames))
    if full:
        h = frames.shape[1]

        def to_mm(f):
            c = V.extract_boundary(V.segment(f, **seg_kw))
            return V.pixels_to_mm(c.pixels, h)

        add("segment+extract+to_mm", time_per_frame(to_mm, frames))
        sub = frames[: min(len(frames), 200)]
        for model in V.BOUNDARY_MODELS:  # the sub-pixel curve fit against the pixel centres
            add(f"full FrameBoundary, {model} model (incl. Boundary.from_points)",
                time_per_frame(lambda f, model=model: V.frame_boundary(f, model=model, **seg_kw), sub))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=None,
                    help="cv2.setNumThreads (default: OpenCV's own choice)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench_vision.json")
    args = ap.parse_args(argv)
    if args.threads is not None:
        cv2.setNumThreads(args.threads)

    rows = []
    frames = blob_frames(args.frames)
    rows += rows_for("synthetic blob, otsu", frames, {}, full=True)
    rows += rows_for("synthetic blob, fixed 128", frames, dict(method="fixed", threshold=128), False)
    rows += rows_for("synthetic blob, adaptive", frames, dict(method="adaptive"), False)
    rows += rows_for("synthetic blob, otsu, no clean-up", frames,
                     dict(open_px=0, close_px=0, fill_holes=False), False)
    big = blob_frames(min(args.frames, 200), shape=(480, 640), seed=1)
    rows += rows_for("synthetic blob 640x480, otsu", big, {}, False)

    # decoding a video (MJPG avi written here) frame by frame
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "blob.avi"
        vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (100, 100), isColor=False)
        if vw.isOpened():
            for f in frames:
                vw.write(f)
            vw.release()
            it = V.iter_frames(path)
            ts = []
            while True:
                t0 = time.perf_counter()
                f = next(it, None)
                if f is None:
                    break
                ts.append(time.perf_counter() - t0)
            rows.append(dict(frames_set="MJPG avi 100x100", shape=[100, 100],
                             step="decode (iter_frames)", **stats(np.asarray(ts[1:]) * 1e3)))

    # real recorded sequences, when the shared data are present
    try:
        ctc = V.load_frames(D.ctc_masks_dir())
        rows += rows_for("CTC cell3 masks (real)", ctc, dict(open_px=0, close_px=0), False)
    except (D.DataNotFoundError, V.VisionError) as err:
        print(f"(skipping CTC masks: {err})")
    try:
        dav = 255 - V.load_frames(D.davis_annotations_dir())
        rows += rows_for("DAVIS blackswan masks (real)", dav, dict(open_px=0, close_px=0), False)
    except (D.DataNotFoundError, V.VisionError) as err:
        print(f"(skipping DAVIS masks: {err})")

    target = [r for r in rows if r["frames_set"] == "synthetic blob, otsu"
              and r["step"] == "segment+extract (target)"][0]
    meets = target["median_ms"] <= TARGET_MS

    w = max(len(r["frames_set"]) for r in rows)
    s = max(len(r["step"]) for r in rows)
    print(f"{'frames':<{w}}  {'HxW':>8}  {'step':<{s}}  {'median':>7}  {'p90':>7}  {'mean':>7}  (ms/frame)")
    for r in rows:
        hw = "x".join(map(str, r["shape"]))
        print(f"{r['frames_set']:<{w}}  {hw:>8}  {r['step']:<{s}}  {r['median_ms']:7.3f}"
              f"  {r['p90_ms']:7.3f}  {r['mean_ms']:7.3f}")
    print(f"\ntarget: segment+extract <= {TARGET_MS} ms per 100x100 frame: median "
          f"{target['median_ms']:.3f} ms -> {'MET' if meets else 'NOT MET'}")

    out = dict(
        benchmark="vision front end, ms per frame",
        target_ms=TARGET_MS,
        target_met=bool(meets),
        target_median_ms=target["median_ms"],
        rows=rows,
        env=dict(python=sys.version.split()[0], opencv=cv2.__version__, numpy=np.__version__,
                 platform=platform.platform(), processor=platform.processor() or platform.machine(),
                 cpu_count=os.cpu_count(), cv2_threads=cv2.getNumThreads()),
        args=dict(frames=args.frames, threads=args.threads),
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
