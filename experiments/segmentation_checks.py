"""The segmentation's object checks on real sequences: false alarms where there is an object,
detections on the DAVIS swan JPEGs where ``--object auto`` finds none.

Every frame is segmented as ``jaxgrasp track`` segments it (``segment_with_contour`` with
``object="auto"`` and the object checks, which all live in the segmentation) and each
sequence goes through a ``PolarityWatch`` (a polarity change between frames is reported).
The sequences that DO show a proper object:

* ``davis``: the DAVIS 2016 annotations (blackswan, dance-twirl, breakdance) rendered as
  frames, a black object on white and as published (white on black);
* ``ctc``: the CTC U373 recordings: the derived 128x128 mask folder, and every silver-truth
  track (01_ST, 02_ST; every 4th frame) rendered as camera frames (``render.render_outline``,
  anti-aliased 2x2) in the full 696x520 frame, where cells are cut off by the frame's edge;
* ``demo``: the demo's video (``render_demo_frames``, written as the demo writes it and
  read back, compression included);
* ``real_object``: the rendered shapes of ``experiments/real_object.py`` (20 polygons,
  20 stars, 20 smooth shapes);
* ``silhouettes``: MPEG-7's 1400 and Kimia-99's 99 silhouette images as published (white
  on black, many cropped tightly: a disc inscribed in its frame fills 79% of it).

On them every "not an object" is a false alarm. The swan JPEGs (854x480, real video) with
``object="auto"`` take the bright stone wall: every frame should be reported. A synthetic
scene of two objects cut off at opposite edges (``tests/test_cli.py``'s) must not be. Also measured:
each check's statistic over the proper sets (its margin to the threshold), and the swan
through the whole front end (``frame_boundary``: the sub-pixel boundary and the repair of an
outline that crosses itself) with the checks turned off: which frames the repair saves from
the library's "not a simple polygon".

    python experiments/segmentation_checks.py [--data DIR]   (4 to 8 minutes on a loaded 2-core machine)
    -> a table, results/segmentation_checks.json
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

from jaxgrasp import datasets as D  # noqa: E402
from jaxgrasp import render, vision  # noqa: E402
from jaxgrasp.annotate import write_video  # noqa: E402
from jaxgrasp.summary import failure_kind  # noqa: E402
from jaxgrasp.vision.objectness import (MAX_BORDER_SHARE, MAX_EDGE_RUNS, MAX_FILL, MIN_EDGE_SHARE,  # noqa: E402
                                        NOT_AN_OBJECT, PolarityWatch)

CTC_SHAPE = (520, 696)
#: Sequences of frames up to this many pixels go through the whole front end (the others
#: are segmented only: the checks are the segmentation's, the boundary of an 854x480 frame
#: costs seconds).
SMALL = 128 * 128


def davis_sequences(data) -> dict:
    out = {}
    for seq in ("blackswan", "dance-twirl", "breakdance"):
        masks = D.read_mask_folder(D.davis_annotations_dir(seq, data_dir=data))
        out[f"davis {seq} dark-on-white"] = list(D.masks_to_frames(masks))
        out[f"davis {seq} white-on-black"] = list(D.masks_to_frames(masks, object_value=255, background_value=0))
    return out


def ctc_sequences(data) -> dict:
    out = {"ctc masks_02_ST_cell3_crop128": list(vision.load_frames(D.ctc_masks_dir(data_dir=data)))}
    root = D.data_path("ctc-u373", "wkt", data_dir=data)
    background = render.lit_background(CTC_SHAPE)
    for path in sorted(root.glob("0?_ST/SEG/cell*.wkt"), key=vision.natural_key):
        rng = np.random.default_rng(0)
        frames = [render.render_outline(f.contour_px.astype(np.float64), background, rng=rng, supersample=2)
                  for f in D.read_ctc_track(path)[::4]]
        out[f"ctc {path.parts[-3]} {path.stem} rendered"] = frames
    return out


def demo_sequence(tmp: Path) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        video = write_video(tmp / "demo.mp4", render.render_demo_frames(90), fps=30.0)
    return {"demo video (90 frames, mp4)": [f for f, _ in vision.video_frames(video)]}


def real_object_sequence() -> dict:
    import real_object as RO

    rng = np.random.default_rng(0)
    return {"real_object shapes": [RO.frame_of(t, rng) for t in RO.shapes(0, 20, 20, 20)]}


def two_cut_off() -> list:
    """The demo's object pushed 30 px over the right edge of a 64x64 frame, wrapped round to
    the left (two objects cut off by the frame, tests/test_cli.py's), 4 noise seeds."""
    out = []
    for seed in range(4):
        f = np.roll(render.render_demo_frames(2, size=64, seed=seed)[1], 30, axis=1)
        f[:, -1] = f[:, -2]
        f[20:40, 55:] = 45
        out.append(f)
    return out


def silhouette_sequences(data) -> dict:
    return {f"{name} silhouettes": [vision.read_image(p) for p in
                                    sorted(D.data_path(name, data_dir=data).glob(pattern), key=vision.natural_key)]
            for name, pattern in (("mpeg7", "*.gif"), ("kimia99", "*.png"))}


def swan_frames(data) -> list:
    return list(vision.load_frames(D.data_path("davis2016", "blackswan", "JPEGImages", data_dir=data)))


def run_sequence(name: str, frames: list, params: vision.SegmentParams, *, boundaries: bool = False) -> dict:
    """Every frame of one sequence segmented (with ``boundaries``: through the whole front
    end, ``frame_boundary``) and through a PolarityWatch."""
    watch = PolarityWatch(name, params.object)
    kinds: dict = {}
    stats, repaired, notes = [], 0, 0
    t0 = time.perf_counter()
    for i, frame in enumerate(frames):
        if boundaries:
            fb = vision.frame_boundary(frame, index=i, params=params)
            info, ok, failed, notes_i = fb.segment_info, fb.ok, fb.reason, fb.notes
        else:
            _, info, _, _ = vision.segment_with_contour(frame, params, where=f"frame {i}")
            ok, failed, notes_i = info.found, info.reason, info.notes
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            changed = watch.check(info, i)
        reason = changed or ("" if ok else failed)
        kind = failure_kind(reason) if reason else "ok"
        kinds[kind] = kinds.get(kind, 0) + 1
        if info.region is not None:
            stats.append(info.region)
        repaired += any(n.startswith("the outline crossed itself") for n in notes_i)
        notes += bool(notes_i)
    seconds = time.perf_counter() - t0
    row = {"sequence": name, "front_end": "whole" if boundaries else "segmentation", "frames": len(frames), "ok": kinds.get("ok", 0),
           "not_an_object": kinds.get(NOT_AN_OBJECT, 0),
           "other_failed": len(frames) - kinds.get("ok", 0) - kinds.get(NOT_AN_OBJECT, 0),
           "kinds": kinds, "repaired": repaired, "with_notes": notes, "seconds": round(seconds, 2)}
    if stats:
        row.update(border_share_max=max(s.border_share for s in stats), fill_max=max(s.fill for s in stats),
                   edge_share_min=min(s.edge_share for s in stats),
                   edge_share_max=max(s.edge_share for s in stats),
                   edge_runs_min=min(s.edge_runs for s in stats), edge_runs_max=max(s.edge_runs for s in stats))
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="the shared data folder (default: ../shared/data)")
    args = ap.parse_args(argv)
    try:
        D.data_path(data_dir=args.data)
    except D.DataNotFoundError as err:
        print(f"segmentation_checks: {err}", file=sys.stderr)
        return 2
    auto = vision.SegmentParams()
    proper: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        proper.update(davis_sequences(args.data))
        proper.update(ctc_sequences(args.data))
        proper.update(demo_sequence(Path(tmp)))
        proper.update(real_object_sequence())
        proper.update(silhouette_sequences(args.data))
    # the camera-sized sequences (128x128 and under) through the whole front end too
    rows = [run_sequence(name, frames, auto, boundaries=frames[0].size <= SMALL and "silhouettes" not in name)
            for name, frames in proper.items()]
    ctc_rows = [r for r in rows if r["sequence"].startswith("ctc ") and r["sequence"].endswith(" rendered")]
    shown = [r for r in rows if r not in ctc_rows]
    if ctc_rows:  # the 15 rendered tracks as one line in the table (each in the JSON)
        shown.append({"sequence": f"ctc 01_ST+02_ST, {len(ctc_rows)} tracks rendered",
                      **{k: sum(r[k] for r in ctc_rows) for k in ("frames", "ok", "not_an_object", "other_failed",
                                                                  "repaired", "with_notes")},
                      "border_share_max": max(r.get("border_share_max", 0) for r in ctc_rows),
                      "fill_max": max(r.get("fill_max", 0) for r in ctc_rows),
                      "edge_share_min": min(r.get("edge_share_min", 1) for r in ctc_rows),
                      "edge_runs_max": max(r.get("edge_runs_max", 0) for r in ctc_rows)})
    total = {k: sum(r[k] for r in rows) for k in ("frames", "ok", "not_an_object", "other_failed")}

    swan = swan_frames(args.data)
    off = vision.SegmentParams(max_fill=1.0, max_border_share=1.0, min_edge_share=0.0)
    two = two_cut_off()
    swan_rows = [run_sequence("swan JPEGs --object auto", swan, auto),
                 run_sequence("swan JPEGs --object dark", swan, vision.SegmentParams(object="dark")),
                 run_sequence("swan JPEGs --object light", swan, vision.SegmentParams(object="light")),
                 run_sequence("swan JPEGs auto, checks off, whole front end", swan, off, boundaries=True)]
    synthetic = [run_sequence("two objects cut off at opposite edges (synthetic, 64x64)", two, auto, boundaries=True)]
    columns = ["sequence", "front_end", "frames", "ok", "not_an_object", "other_failed", "repaired", "border_share_max",
               "fill_max", "edge_share_min", "edge_runs_max"]
    print(f"thresholds: max_border_share {MAX_BORDER_SHARE}, max_fill {MAX_FILL}, min_edge_share {MIN_EDGE_SHARE} "
          f"with max_edge_runs {MAX_EDGE_RUNS}")
    print("\nsequences with a proper object (every 'not an object' is a false alarm):")
    _common.print_table(shown, columns)
    print(f"\nall: {total['frames']} frames, {total['not_an_object']} false alarms "
          f"({total['not_an_object'] / max(total['frames'], 1):.2%}), {total['other_failed']} other failures")
    print("\nthe DAVIS swan JPEGs (no object a threshold can isolate):")
    _common.print_table(swan_rows, columns + ["edge_share_max", "edge_runs_min"])
    for r in swan_rows:
        print(f"  {r['sequence']}: {r['kinds']}")
    print("\na synthetic scene with two objects (tests/test_cli.py's cut-off frame): objects, not alarms")
    _common.print_table(synthetic, columns + ["edge_runs_min"])
    path = _common.write_json("segmentation_checks.json", {
        "thresholds": {"max_border_share": MAX_BORDER_SHARE, "max_fill": MAX_FILL, "min_edge_share": MIN_EDGE_SHARE,
                       "max_edge_runs": MAX_EDGE_RUNS},
        "proper": rows, "proper_total": total, "swan": swan_rows, "synthetic": synthetic})
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
