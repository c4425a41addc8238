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

``--subpixel`` times only the sub-pixel model's front end (issue 26: at most 1 ms a 100x100
frame end to end: segment + extract + the model + the graspable mask, ``Boundary.from_points``
not included), step by step, in wall and CPU milliseconds (CPU time is what a loaded machine
distorts least), on the demo's frames and on real silhouettes when ../shared/data is present;
``JAXGRASP_CHECKOUT=<another checkout>`` times that checkout's package with this script:

    .venv/bin/python experiments/bench_vision.py --subpixel [--rounds 3]
    -> prints a table, writes results/bench_vision_subpixel.json (or --out)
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
sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # noqa: E402

checkout = _common.use_checkout()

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


def subpixel_steps(frame) -> dict:
    """The sub-pixel front end of one frame as ``frame_boundary`` runs it, step by step
    (without ``Boundary.from_points``): {step: (function, its argument)} for the timer, in order."""
    from jaxgrasp.vision import contours as C, curve as CV, resolution as R, subpixel as S, segmentation as SG

    params = SG.SegmentParams()

    def segment(f):
        _, info, contour, gray = SG.segment_with_contour(f, params, where="frame 0")
        return info, gray, C.ccw_on_screen(C.largest_loop(C.ccw_on_screen(contour[:, 0, :].astype(np.int32))))

    info, gray, px = segment(frame)
    dark = info.object == "dark"
    edge = S.subpixel_edge(gray, px, info.edge_level, dark=dark, window=3)
    width = gray.shape[1] if C.touches_border(px, gray.shape) else None
    flipped = np.c_[edge[:, 0], -edge[:, 1]]
    curve = CV.fit_closed_curve(flipped)
    points, normals, _ = CV.sample_curve(curve, len(edge))

    def whole(f):
        info, gray, px = segment(f)
        e = S.subpixel_edge(gray, px, info.edge_level, dark=info.object == "dark", window=3)
        w = gray.shape[1] if C.touches_border(px, gray.shape) else None
        return S.curve_samples(e, gray.shape[0], 1.0, image_width=w)

    def pixel_model(f):  # the paper's pixel centres, for scale: what the sub-pixel model adds to it
        info, gray, px = segment(f)
        return V.pixels_to_mm(px, gray.shape[0]), ~C.on_border(px, gray.shape)

    spacing = float(np.sum(np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1))) / len(points)
    return {
        "segment + extract (segment_with_contour, ccw, largest_loop)": (segment, frame),
        "pixel model, end to end (for scale)": (pixel_model, frame),
        "subpixel_edge": (lambda a: S.subpixel_edge(*a, dark=dark, window=3), (gray, px, info.edge_level)),
        "fit_closed_curve": (CV.fit_closed_curve, flipped),
        "sample_curve": (lambda c: CV.sample_curve(c, len(edge)), curve),
        "resolved_points": (lambda a: R.resolved_points(*a, reference=a), (points, normals)),
        "sharpen_corners": (lambda a: S.sharpen_corners(*a, spacing, flags=np.arange(len(a[0]))), (points, normals)),
        "curve_samples (the model + the graspable mask)": (lambda a: S.curve_samples(*a, image_width=width),
                                                           (edge, gray.shape[0])),
        "end to end (the target)": (whole, frame),
    }


def subpixel_rows(name: str, frames, rounds: int) -> list[dict]:
    """Per step, wall and CPU ms a frame over ``rounds`` passes (every step of a frame, then the next)."""
    cases = [subpixel_steps(f) for f in frames]
    for steps in cases[:5]:  # warm-up
        for fn, arg in steps.values():
            fn(arg)
    wall = {k: [] for k in cases[0]}
    cpu = {k: [] for k in cases[0]}
    for _ in range(rounds):
        for steps in cases:
            for k, (fn, arg) in steps.items():
                c0, t0 = time.process_time(), time.perf_counter()
                fn(arg)
                wall[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
    return [dict(frames_set=name, shape=list(np.shape(frames[0])), step=k, **stats(np.asarray(wall[k]) * 1e3),
                 cpu_median_ms=float(np.median(cpu[k]) * 1e3)) for k in wall]


def subpixel_main(args) -> int:
    from jaxgrasp import render

    sets = [("demo video (render_demo_frames)", render.render_demo_frames(120))]
    try:
        import real_silhouettes as RS

        for src in ("davis", "mpeg7"):
            sets.append((f"{src} (real_silhouettes)", [c.frame for c in RS.cases(src, 100, n=42)]))
    except D.DataNotFoundError as err:
        print(f"(skipping the real silhouettes: {err})")
    rows = []
    for name, frames in sets:
        rows += subpixel_rows(name, frames, args.rounds)
    w = max(len(r["frames_set"]) for r in rows)
    s = max(len(r["step"]) for r in rows)
    print(f"{'frames':<{w}}  {'step':<{s}}  {'wall':>7}  {'p90':>7}  {'cpu':>7}  (median ms/frame)")
    for r in rows:
        print(f"{r['frames_set']:<{w}}  {r['step']:<{s}}  {r['median_ms']:7.3f}  {r['p90_ms']:7.3f}"
              f"  {r['cpu_median_ms']:7.3f}")
    load = os.getloadavg()[0]
    print(f"\nload average {load:.2f} on {os.cpu_count()} cores; package {checkout or 'this checkout'}")
    out = dict(benchmark="sub-pixel vision front end, ms per frame", target_ms=TARGET_MS, rows=rows,
               load_average=load, checkout=checkout,
               env=dict(python=sys.version.split()[0], numpy=np.__version__, opencv=cv2.__version__,
                        cpu_count=os.cpu_count()), args=dict(rounds=args.rounds))
    path = args.out if args.out != DEFAULT_OUT else ROOT / "results" / "bench_vision_subpixel.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")
    return 0


DEFAULT_OUT = ROOT / "results" / "bench_vision.json"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--subpixel", action="store_true", help="time the sub-pixel model's front end step by step")
    ap.add_argument("--rounds", type=int, default=3, help="--subpixel: passes over the frames")
    ap.add_argument("--threads", type=int, default=None,
                    help="cv2.setNumThreads (default: OpenCV's own choice)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    if args.subpixel:
        return subpixel_main(args)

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
