"""How fast ``jaxgrasp track`` acts on SIGINT (issue 25, item 5): from the signal to the
process's exit, during the first compile and during tracking.

A small video (64 frames of 64x64 px, chunks of 4, the tests' short GA) is tracked by the
console script in a fresh process, ``--trials`` times a phase; each trial sends SIGINT at
a random instant of its phase and times the exit:

    compile   no persistent cache: a real first compile; the instant drawn uniformly
              from the compile notice (printed once a compile has run 1 s) to
              ``--compile-window`` s later (at most a reference run's compile time, less
              a margin)
    tracking  a warm cache (filled by a first run); the instant drawn uniformly from the
              first record to ``--tracking-window`` s later (at most the reference run's
              last record, less a chunk)

Each trial checks its outputs: exit 130, every line of grasps.jsonl a whole record, and
summary.json present, interrupted, counting those records. The table gives the median
and the largest latency of each phase (target: at most 2 s).

    python experiments/interrupt_latency.py [--trials 20] [--seed 0]

Writes results/interrupt_latency.json.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import print_table, write_json

JAXGRASP = [sys.executable, "-m", "jaxgrasp.cli"]
TARGET_S = 2.0
N_FRAMES, SIZE, CHUNK, BUCKET = 64, 64, 4, 128
#: The tests' short GA (tests/helpers.py TINY_TOML): a compile like the default's, short runs.
TINY_TOML = ('[ga]\nstall_generations = 50\nmax_generations = 200\npolish = "none"\n'
             "normal_tolerance_deg = 0.0\nslide_tolerance_mm = 0.0\n"
             "[track]\nwarm_stall_generations = 20\n")


def _env(cache: Path | None) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}
    env["JAXGRASP_COMPILE_CACHE"] = "off" if cache is None else str(cache)
    return env


def _records(folder: Path) -> list[dict]:
    path = folder / "grasps.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _count_lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def track(video: Path, cfg: Path, out: Path, cache: Path | None) -> tuple[subprocess.Popen, Path]:
    err = out.with_suffix(".stderr")
    with open(err, "w") as fh:
        proc = subprocess.Popen(JAXGRASP + ["track", str(video), "--config", str(cfg), "--out", str(out), "--chunk",
                                            str(CHUNK), "--bucket", str(BUCKET), "--overwrite"],
                                stdout=subprocess.DEVNULL, stderr=fh, env=_env(cache))
    return proc, err


def reference(video: Path, cfg: Path, work: Path, cache: Path) -> dict:
    """An uninterrupted run that fills ``cache``: its compile time and when its first and
    last records came."""
    out = work / "reference"
    proc, _ = track(video, cfg, out, cache)
    jsonl = out / video.stem / "grasps.jsonl"
    t0, first = time.perf_counter(), None
    while proc.poll() is None:
        if first is None and _count_lines(jsonl) > 0:
            first = time.perf_counter() - t0
        time.sleep(0.01)
    if proc.returncode != 0:
        raise SystemExit(f"the reference run failed ({proc.returncode})")
    summary = json.loads((out / "summary.json").read_text())
    return {"compile_seconds": summary["compile_seconds"], "first_record_s": first,
            "end_s": time.perf_counter() - t0}


def trial(phase: str, video: Path, cfg: Path, out: Path, cache: Path | None, delay: float) -> dict:
    """One interrupted run: SIGINT ``delay`` s after the phase's start; the latency and checks."""
    proc, err = track(video, cfg, out, cache)
    jsonl = out / video.stem / "grasps.jsonl"
    started = (lambda: "compiling the GA" in err.read_text()) if phase == "compile" else \
        (lambda: _count_lines(jsonl) > 0)
    while not started():
        if proc.poll() is not None:
            return {"phase": phase, "error": f"ended (exit {proc.returncode}) before the phase"}
        time.sleep(0.005)
    time.sleep(delay)
    records_at_signal = _count_lines(jsonl)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(120)
    latency = time.perf_counter() - t0
    row = {"phase": phase, "delay_s": round(delay, 3), "latency_s": latency, "exit": rc,
           "records_at_signal": records_at_signal}
    try:
        records = _records(out / video.stem)
        summary = json.loads((out / "summary.json").read_text())
        row.update(records=len(records), whole=True, summary_interrupted=summary["interrupted"],
                   summary_agrees=summary["frames"] == len(records) == len({r["frame"] for r in records}),
                   in_compile=summary["chunks"] == 0 if phase == "compile" else None)
    except (OSError, ValueError, KeyError) as e:
        row.update(whole=False, error=repr(e))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=20, help="interrupted runs a phase (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--compile-window", type=float, default=None,
                    help="seconds after the notice to draw the compile instants from (default: the reference's "
                         "compile time less 3 s; less keeps a loaded machine's trials short)")
    ap.add_argument("--tracking-window", type=float, default=None,
                    help="seconds after the first record to draw the tracking instants from (default: the "
                         "reference's tracking time less 1 s)")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    from jaxgrasp import annotate as A
    from jaxgrasp.render import render_demo_frames

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cfg = work / "tiny.toml"
        cfg.write_text(TINY_TOML)
        video = A.write_video(work / "rec.mp4", render_demo_frames(N_FRAMES, size=SIZE, seed=1))
        cache = work / "cache"
        ref = reference(video, cfg, work, cache)
        print(f"reference: compile {ref['compile_seconds']:.1f} s, first record at {ref['first_record_s']:.1f} s, "
              f"end at {ref['end_s']:.1f} s", flush=True)
        window = min(args.compile_window or np.inf, max(1.0, ref["compile_seconds"] - 3.0))
        tracking = min(args.tracking_window or np.inf, max(0.2, ref["end_s"] - ref["first_record_s"] - 1.0))
        rows = []
        for i in range(args.trials):  # interleaved phases: the machine's load falls on both alike
            for phase, span, c in (("compile", window, None), ("tracking", tracking, cache)):
                row = trial(phase, video, cfg, work / f"{phase}{i}", c, float(rng.uniform(0.0, span)))
                rows.append(row)
                print(json.dumps(row), flush=True)
    table = []
    for phase in ("compile", "tracking"):
        lat = [r["latency_s"] for r in rows if r["phase"] == phase and "latency_s" in r]
        ok = [r for r in rows if r["phase"] == phase and r.get("exit") == 130 and r.get("whole")
              and r.get("summary_interrupted") and r.get("summary_agrees")]
        table.append({"phase": phase, "trials": len(lat), "median_s": statistics.median(lat) if lat else None,
                      "max_s": max(lat) if lat else None, "exit_130_outputs_whole": len(ok),
                      "landed_in_compile": sum(bool(r.get("in_compile")) for r in rows if r["phase"] == phase)
                      if phase == "compile" else None, "target_max_s": TARGET_S})
    print_table(table)
    path = write_json("interrupt_latency.json", {
        "command": "python experiments/interrupt_latency.py " + " ".join(sys.argv[1:]), "reference": ref,
        "compile_window_s": window, "tracking_window_s": tracking, "table": table, "trials": rows})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
