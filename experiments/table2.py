"""The paper's Table 2 (section 6) on recorded sequences of real deforming objects.

The paper tracked a piece of black cloth filmed by a 100x100 camera: frame (a) solved
from random genomes took 46 s, frames (b)-(d), each warm-started from the previous
frame's grasp, 22, 27 and 25 s (MATLAB on a 1.86 GHz laptop). Here, with the paper's GA
(``jaxgrasp/configs/paper.toml``: 60, 0.80, 0.12, 5000 iterations, stop after 1000 without a gain):

* ``ctc``: the Cell Tracking Challenge U373 cell (``ctc-u373/masks_02_ST_cell3_crop128``,
  a black cell on white, 128x128, 1 px = 1 mm): all 115 frames (``--frames`` to cut);
* ``blackswan``: the DAVIS 2016 blackswan masks (a white object: ``object="light"``),
  downscaled from 854x480 to 100 px wide (100x56, ``cv2.INTER_AREA``, threshold 127), the
  paper's camera width: all 50 frames.

For every frame: Case I (cold: random genomes, ``warm=False``) and Case II (warm: the
previous frame's grasp mapped onto the new boundary), each frame its own call of
``regrasp.track`` (carrying the grasp), timed with ``time.perf_counter`` after a warm-up
that compiles every program; wall time, objective, generations, form closure. The summary
puts four frames (a)-(d), evenly spaced over each sequence, beside the paper's Table 2,
twice: inside the full warm-started chain over every frame, and chained over (a)-(d)
alone (the paper's frames were 10 s apart: larger changes between warm starts).

Writes results/table2.csv (per frame), results/table2.json (summary) and
results/table2_panel.png (a Figure 8-style panel: the CTC frames (a)-(d), Case II).
Skips with a message when the data folder is absent.

    .venv/bin/python experiments/table2.py [--frames N] [--config paper|default|FILE]
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import cv2
import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import datasets, vision  # noqa: E402
from jaxgrasp.boundary import bucket_for, pad_boundaries  # noqa: E402
from jaxgrasp.configs import load_config  # noqa: E402

PAPER_TABLE2_S = {"a": 46, "b": 22, "c": 27, "d": 25}
DAVIS_WIDTH = 100


def load_sequences(n_frames: int | None):
    """{name: (frames (T, H, W) uint8, FrameBoundary list, description)}; raises
    DataNotFoundError when the data is absent."""
    out = {}
    ctc_dir = datasets.ctc_masks_dir()
    frames = vision.load_frames(ctc_dir)
    if n_frames:
        frames = frames[:n_frames]
    fbs = datasets.mask_boundaries(frames, object="dark")
    out["ctc"] = (frames, fbs, f"CTC U373 cell 3 (02_ST), {len(frames)} frames of 128x128, black on white, 1 px = 1 mm")
    swan = vision.load_frames(datasets.davis_annotations_dir("blackswan"))
    h = int(round(swan.shape[1] * DAVIS_WIDTH / swan.shape[2]))
    small = np.stack([cv2.resize(f, (DAVIS_WIDTH, h), interpolation=cv2.INTER_AREA) for f in swan])
    small = np.where(small > 127, np.uint8(255), np.uint8(0))
    if n_frames:
        small = small[:n_frames]
    fbs = datasets.mask_boundaries(small, object="light")
    out["blackswan"] = (small, fbs, f"DAVIS 2016 blackswan masks, {len(small)} frames downscaled 854x480 -> "
                                    f"{DAVIS_WIDTH}x{h} (INTER_AREA), white object, 1 px = 1 mm")
    return out


def per_frame(boundaries, cfg, tracking, key, bucket, warm: bool):
    """Every frame its own track call; returns the rows of per-frame results."""
    rows, carry = [], None
    for t, b in enumerate(boundaries):
        chunk = pad_boundaries([b], bucket=bucket, shape=(1, 1))
        t0 = time.perf_counter()
        out = jg.track(chunk, cfg, key, warm=warm, tracking=tracking, carry=carry if warm else None,
                       frame_offset=t)
        jax.block_until_ready(out)
        dt = time.perf_counter() - t0
        g = jax.tree_util.tree_map(lambda x: np.asarray(x)[0, 0], out.grasp)
        rows.append({"seconds": dt, "objective": float(g.objective), "form_closure": bool(g.form_closure),
                     "generations": int(g.generations), "epsilon": float(g.epsilon),
                     "indices": [int(i) for i in g.indices], "points": np.asarray(g.points),
                     "normals": np.asarray(g.normals), "warm": bool(warm and carry is not None),
                     "travel_mm": float(np.asarray(out.total_travel)[0, 0])})
        carry = out.carry
    return rows


def warm_up(boundaries, cfg, tracking, key, bucket):
    """Compile the three programs (cold; warm first frame; warm later frames) on one-generation runs."""
    c1 = cfg.replace(max_generations=1, stall_generations=1)
    t1 = tracking.replace(warm_max_generations=1, warm_stall_generations=1)
    t0 = time.perf_counter()
    per_frame(boundaries[:2], c1, t1, key, bucket, warm=False)
    per_frame(boundaries[:2], c1, t1, key, bucket, warm=True)
    return time.perf_counter() - t0


def run_sequence(name, frames, fbs, cfg, tracking, seed):
    ok = [fb for fb in fbs if fb.ok]
    failed = [(fb.index, fb.reason) for fb in fbs if not fb.ok]
    boundaries = [fb.boundary for fb in ok]
    bucket = bucket_for(max(int(b.count) for b in boundaries))
    key = jax.random.key(seed)
    compile_s = warm_up(boundaries, cfg, tracking, key, bucket)
    case1 = per_frame(boundaries, cfg, tracking, key, bucket, warm=False)
    case2 = per_frame(boundaries, cfg, tracking, key, bucket, warm=True)
    picks = np.linspace(0, len(boundaries) - 1, 4).round().astype(int)
    sparse = per_frame([boundaries[i] for i in picks], cfg, tracking, key, bucket, warm=True)
    return {"name": name, "ok": ok, "failed": failed, "bucket": bucket, "compile_s": compile_s,
            "case1": case1, "case2": case2, "picks": picks, "sparse": sparse}


def summarize(r):
    c1, c2 = r["case1"], r["case2"]
    t1 = np.array([x["seconds"] for x in c1])
    t2 = np.array([x["seconds"] for x in c2])
    f1 = np.array([x["objective"] for x in c1])
    f2 = np.array([x["objective"] for x in c2])
    g1 = np.array([x["generations"] for x in c1])
    g2 = np.array([x["generations"] for x in c2])
    later = slice(1, None)
    same = [a["indices"] == b["indices"] for a, b in zip(c1, c2)]
    letters = "abcd"
    table = {}
    for k, (i, sp) in enumerate(zip(r["picks"], r["sparse"])):
        table[letters[k]] = {
            "frame": int(r["ok"][i].index), "paper_s": PAPER_TABLE2_S[letters[k]],
            "case2_chain_ms": 1e3 * c2[i]["seconds"], "case2_sparse_ms": 1e3 * sp["seconds"],
            "case1_ms": 1e3 * c1[i]["seconds"], "case2_chain_generations": c2[i]["generations"],
            "case2_sparse_generations": sp["generations"], "case1_generations": c1[i]["generations"],
            "case2_chain_objective": c2[i]["objective"], "case2_sparse_objective": sp["objective"],
            "case1_objective": c1[i]["objective"],
        }
    return {
        "frames": len(c1), "failed_frames": r["failed"], "bucket": r["bucket"], "compile_s": r["compile_s"],
        "points_mean": float(np.mean([int(fb.boundary.count) for fb in r["ok"]])),
        "case1_ms_mean": 1e3 * float(t1.mean()), "case1_ms_median": 1e3 * float(np.median(t1)),
        "case2_ms_first": 1e3 * float(t2[0]),
        "case2_ms_mean_warm": 1e3 * float(t2[later].mean()) if len(t2) > 1 else None,
        "case2_ms_median_warm": 1e3 * float(np.median(t2[later])) if len(t2) > 1 else None,
        "speedup_warm_mean": float(t1[later].mean() / t2[later].mean()) if len(t2) > 1 else None,
        "case1_generations_median": float(np.median(g1)),
        "case2_generations_median_warm": float(np.median(g2[later])) if len(g2) > 1 else None,
        "case1_objective_mean": float(f1.mean()), "case2_objective_mean": float(f2.mean()),
        "case2_same_or_better_fraction": float(np.mean(f2[later] >= f1[later] * (1 - 1e-6))) if len(f2) > 1 else None,
        "same_contacts_fraction": float(np.mean(same)),
        "form_closure_case1": float(np.mean([x["form_closure"] for x in c1])),
        "form_closure_case2": float(np.mean([x["form_closure"] for x in c2])),
        "table2": table,
    }


def panel(r, path: Path) -> Path | None:
    try:
        from jaxgrasp import plot
    except ImportError:  # pragma: no cover
        return None
    try:
        plot.require_matplotlib()
    except ImportError as err:
        print(f"{err}: no panel")
        return None
    results = [{"contacts_mm": x["points"].tolist(), "normals": x["normals"].tolist(), "objective": x["objective"],
                "epsilon": x["epsilon"], "form_closure": x["form_closure"]}
               for x in (r["case2"][i] for i in r["picks"])]
    titles = [f"({l}) frame {int(r['ok'][i].index)}" for l, i in zip("abcd", r["picks"])]
    plot.plot_sequence([r["ok"][i] for i in r["picks"]], results, titles=titles, ncols=4,
                       suptitle="Figure 8 on a recorded deforming cell (CTC U373): grasps of Case II "
                                "(x, y in mm)", path=path)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=None, help="use only the first N frames of each sequence")
    ap.add_argument("--config", default="paper", help="GA config: paper (default), default, realtime or a TOML")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        seqs = load_sequences(args.frames)
    except datasets.DataNotFoundError as err:
        print(f"table2: skipped: {err}")
        return 0
    loaded = load_config(args.config)
    cfg, source = loaded.ga, loaded.source
    tracking = loaded.track  # the warm frames of `jaxgrasp track`
    warm_cfg = tracking.warm_config(cfg)
    print(f"GA: {source}; warm frames: stall {warm_cfg.stall_generations}, max {warm_cfg.max_generations}")
    runs, summaries, rows = {}, {}, []
    for name, (frames, fbs, desc) in seqs.items():
        print(f"{name}: {desc} ...", flush=True)
        r = run_sequence(name, frames, fbs, cfg, tracking, args.seed)
        runs[name] = r
        summaries[name] = {"description": desc, **summarize(r)}
        for fb, a, b in zip(r["ok"], r["case1"], r["case2"]):
            rows.append({"sequence": name, "frame": int(fb.index), "points": int(fb.boundary.count),
                         "case1_ms": 1e3 * a["seconds"], "case1_objective": a["objective"],
                         "case1_generations": a["generations"], "case1_form_closure": a["form_closure"],
                         "case2_ms": 1e3 * b["seconds"], "case2_objective": b["objective"],
                         "case2_generations": b["generations"], "case2_form_closure": b["form_closure"],
                         "case2_travel_mm": b["travel_mm"], "same_contacts": a["indices"] == b["indices"]})
    out = _common.RESULTS
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table2.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    panel_path = panel(runs["ctc"], out / "table2_panel.png")
    # ---- tables
    print()
    table_rows = []
    for name, s in summaries.items():
        for letter, t in s["table2"].items():
            table_rows.append({"sequence": name, "object": f"({letter})", "frame": t["frame"],
                               "paper_s": t["paper_s"], "case2_chain_ms": t["case2_chain_ms"],
                               "case2_sparse_ms": t["case2_sparse_ms"], "case1_ms": t["case1_ms"],
                               "gens_chain": t["case2_chain_generations"],
                               "gens_sparse": t["case2_sparse_generations"], "gens_case1": t["case1_generations"],
                               "f_case2": t["case2_chain_objective"], "f_case1": t["case1_objective"]})
    print("Table 2: time per frame, the paper (MATLAB, 1.86 GHz laptop) beside this machine")
    _common.print_table(table_rows)
    print()
    overall = [{"sequence": n, "frames": s["frames"], "case1_ms_mean": s["case1_ms_mean"],
                "case2_ms_first": s["case2_ms_first"], "case2_ms_mean_warm": s["case2_ms_mean_warm"],
                "speedup": s["speedup_warm_mean"], "gens_case1": s["case1_generations_median"],
                "gens_case2": s["case2_generations_median_warm"], "f_case1": s["case1_objective_mean"],
                "f_case2": s["case2_objective_mean"], "case2>=case1": s["case2_same_or_better_fraction"],
                "same_contacts": s["same_contacts_fraction"], "fc_case2": s["form_closure_case2"]}
               for n, s in summaries.items()]
    print("Every frame: Case I (cold) against Case II (warm), means over the sequence")
    _common.print_table(overall)
    path = _common.write_json("table2.json", {
        "config": {"source": source, "ga": cfg.__dict__, "warm_ga": warm_cfg.__dict__},
        "paper_table2_s": PAPER_TABLE2_S, "sequences": summaries,
        "panel": str(panel_path) if panel_path else None,
        "notes": ("each frame its own regrasp.track call (carry passed on), timed after compiling; "
                  "(a)-(d) evenly spaced frames; 'chain' = inside the warm chain over every frame, "
                  "'sparse' = warm-started over (a)-(d) only, like the paper's 10-s capture interval"),
    })
    print(f"\nwrote {out / 'table2.csv'}, {path}" + (f", {panel_path}" if panel_path else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
