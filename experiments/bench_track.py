"""Benchmark ``jaxgrasp track`` end to end: frames per second, batching, memory.

Three measurements, all on 100x100 grey videos of the demo's slowly deforming dark blob
(``render.render_demo_frames``: the paper's camera size, noise and blur), every output
written (grasps.jsonl, grasps.csv, annotated/NNNNN.png, annotated.mp4, summary.json):

1. Frames per second of ``jaxgrasp track`` per GA config (realtime, paper, default):
   ``cli.main([...])`` run twice in one process and the second run timed (compilation
   excluded: it is cached by then), wall clock of the whole command, reading and files
   included. Target: realtime >= 30 fps.
2. Several recordings tracked together (one command, one batched program: vmap over
   recordings) against the same recordings one command each, after a warm-up of both.
3. Peak resident memory (``VmHWM`` of /proc/self/status in a fresh subprocess per run; the
   child's ``ru_maxrss`` is reported too, but on Linux it also counts the parent's pages
   at the fork, so it overstates) of a 1,000-frame and
   a 10,000-frame video with the realtime config: memory must stay bounded (< 1.5 GiB, no
   growth with length).

The machine is shared; its load average is recorded beside each figure.

    .venv/bin/python experiments/bench_track.py [--frames 300] [--long 10000] [--quick]
    -> prints tables, writes results/bench_track.json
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import print_table, write_json  # noqa: E402

from jaxgrasp import cli  # noqa: E402
from jaxgrasp.annotate import write_video  # noqa: E402
from jaxgrasp.render import iter_demo_frames  # noqa: E402

TARGET_FPS = 30.0
MEMORY_LIMIT_GIB = 1.5


def _track(inputs, out, config, extra=()):
    argv = ["track", *map(str, inputs), "--config", config, "--out", str(out), "-q", "--overwrite", *extra]  # reruns
    t0 = time.perf_counter()
    rc = cli.main(argv)
    wall = time.perf_counter() - t0
    if rc not in (0, 3):
        raise SystemExit(f"jaxgrasp track failed ({rc}): {argv}")
    return wall, json.loads((Path(out) / "summary.json").read_text())


def fps_per_config(tmp: Path, frames: int, configs) -> list[dict]:
    video = write_video(tmp / "blob.mp4", iter_demo_frames(frames), fps=30)
    rows = []
    for name in configs:
        out = tmp / f"out_{name}"
        first, _ = _track([video], out, name)  # compiles
        wall, s = _track([video], out, name)
        rec = s["recordings"][0]
        rows.append({
            "config": name, "frames": frames, "fps": frames / wall, "wall_s": wall,
            "first_run_s": first,
            "ga_ms_per_frame": 1e3 * s["ga_seconds"] / frames,
            # frames without a feasible grasp (a robust margin no grasp of the frame meets) apart
            "feasible": (rec["objective_feasible"] or {}).get("count", 0) / max(rec["ok"] + rec.get("infeasible", 0), 1),
            "objective_mean": rec["objective_feasible"]["mean"] if rec["objective_feasible"] else None,
            "form_closure": rec["form_closure"] / max(rec["ok"] + rec.get("infeasible", 0), 1),
            "generations_mean": rec["generations"]["mean"] if rec["generations"] else None,
            "meets_30fps": frames / wall >= TARGET_FPS, "load": os.getloadavg()[0],
        })
        print(f"  {name}: {frames / wall:.1f} fps", flush=True)
    return rows


def batch_vs_single(tmp: Path, n_rec: int, frames: int, config: str) -> dict:
    videos = [write_video(tmp / f"rec{i}.mp4", iter_demo_frames(frames, seed=10 + i), fps=30)
              for i in range(n_rec)]
    # warm-ups (compile both shapes)
    _track(videos, tmp / "batch", config)
    _track(videos[:1], tmp / "single0", config)
    t_batch, s = _track(videos, tmp / "batch", config)
    t_single = 0.0
    for i, v in enumerate(videos):
        t, _ = _track([v], tmp / f"single{i}", config)
        t_single += t
    total = n_rec * frames
    return {"config": config, "recordings": n_rec, "frames_each": frames,
            "together_fps": total / t_batch, "one_by_one_fps": total / t_single,
            "together_s": t_batch, "one_by_one_s": t_single, "speedup": t_single / t_batch,
            "load": os.getloadavg()[0]}


_CHILD = r"""
import json, resource, sys, time
from jaxgrasp import cli
video, out, config = sys.argv[1:4]
t0 = time.perf_counter()
rc = cli.main(["track", video, "--config", config, "--out", out, "-q"])
wall = time.perf_counter() - t0
s = json.load(open(out + "/summary.json"))
with open("/proc/self/status") as fh:
    hwm = [l for l in fh if l.startswith("VmHWM")][0].split()[1]
print(json.dumps({"rc": rc, "wall_s": wall, "frames": s["frames"], "ok": s["ok"],
                  "ru_maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "vmhwm_mib": int(hwm) / 1024, "compile_s": s["compile_seconds"], "fps": s["fps"]}))
"""


def memory(tmp: Path, lengths, config: str) -> list[dict]:
    rows = []
    for n in lengths:
        video = write_video(tmp / f"long{n}.mp4", iter_demo_frames(n, seed=3), fps=30)
        out = tmp / f"mem{n}"
        p = subprocess.run([sys.executable, "-c", _CHILD, str(video), str(out), config],
                           capture_output=True, text=True, cwd=str(ROOT))
        if p.returncode != 0:
            raise SystemExit(f"memory run failed: {p.stderr[-2000:]}")
        r = json.loads(p.stdout.strip().splitlines()[-1])
        disk = sum(f.stat().st_size for f in out.rglob("*") if f.is_file()) / 2**20
        rows.append({"frames": n, "peak_rss_mib": r["ru_maxrss_mib"], "vmhwm_mib": r["vmhwm_mib"],
                     "wall_s": r["wall_s"], "fps": n / r["wall_s"], "fps_excl_compile": r["fps"],
                     "ok": r["ok"], "output_mib": disk, "under_limit": r["vmhwm_mib"] < 1024 * MEMORY_LIMIT_GIB,
                     "load": os.getloadavg()[0]})
        print(f"  {n} frames: peak RSS (VmHWM) {r['vmhwm_mib']:.0f} MiB, {n / r['wall_s']:.1f} fps", flush=True)
        for f in sorted(out.rglob("*.png")):
            f.unlink()
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=300, help="frames of the fps video (default 300)")
    ap.add_argument("--long", type=int, default=10000, help="frames of the long memory run (default 10000)")
    ap.add_argument("--recordings", type=int, default=4, help="recordings of the batch run (default 4)")
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke test)")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.long, args.recordings = 100, 1000, 2
    with tempfile.TemporaryDirectory(prefix="bench_track_") as d:
        tmp = Path(d)
        print(f"1. frames per second, {args.frames}-frame 100x100 video, all outputs written", flush=True)
        fps_rows = fps_per_config(tmp, args.frames, ["realtime", "paper", "default"])
        print(f"2. {args.recordings} recordings together vs one by one (realtime)", flush=True)
        batch = batch_vs_single(tmp, args.recordings, 100, "realtime")
        print("3. peak memory", flush=True)
        short = min(1000, args.long)
        mem_rows = memory(tmp, sorted({short, args.long}), "realtime")
    print()
    print_table(fps_rows, ["config", "frames", "fps", "ga_ms_per_frame", "feasible", "objective_mean", "form_closure",
                           "generations_mean", "meets_30fps", "load"])
    print()
    print_table([batch], ["recordings", "frames_each", "together_fps", "one_by_one_fps", "speedup", "load"])
    print()
    print_table(mem_rows, ["frames", "peak_rss_mib", "vmhwm_mib", "fps", "output_mib", "under_limit", "load"])
    growth = mem_rows[-1]["vmhwm_mib"] - mem_rows[0]["vmhwm_mib"] if len(mem_rows) > 1 else 0.0
    path = write_json("bench_track.json", {
        "target_fps": TARGET_FPS, "fps": fps_rows, "batch": batch, "memory": mem_rows,
        "memory_growth_mib": growth, "memory_limit_gib": MEMORY_LIMIT_GIB,
        "notes": ("fps: second run of `jaxgrasp track` in one process (compile cached), wall clock "
                  "of the whole command with every output written; memory: VmHWM (peak RSS) of one "
                  "subprocess per run; the machine is shared (load = 1-min load average)."),
    })
    print(f"\nmemory growth {mem_rows[0]['frames']} -> {mem_rows[-1]['frames']} frames: {growth:+.0f} MiB")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
