"""Where compile time goes: per program, the seconds of tracing, lowering and XLA compile of
a fresh process, for ``jaxgrasp track`` (default, realtime, paper, ``--solver exact`` and
``auto``, two fingers with friction) and the library calls (``solve``, ``solve_batch``,
``track``, ``exhaustive``, a sweep), each without the persistent cache and then with a
cache the first run filled.

Every scenario runs in a new interpreter (``python bench_compile.py --child NAME``) that
records JAX's public monitoring events by program (``fun_name``): trace, lower, backend
compile and persistent-cache hits. A track scenario also reports the seconds from the
process's start to its first record in grasps.jsonl (the first frame a user sees).

    python experiments/bench_compile.py                       # every scenario
    python experiments/bench_compile.py --only track-default track-exact
    python experiments/bench_compile.py --frames 90 --chunk 64
    JAXGRASP_CHECKOUT=DIR python experiments/bench_compile.py   # another checkout's package

Writes results/bench_compile.json.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

START = time.perf_counter()

TRACK = {  # the command line after `jaxgrasp track VIDEO --out DIR`
    "track-default": [],
    "track-realtime": ["--config", "realtime"],
    "track-paper": ["--config", "paper"],
    "track-exact": ["--solver", "exact"],
    "track-auto": ["--solver", "auto"],
    "track-friction": ["--fingers", "2", "--friction", "0.5"],
}
LIBRARY = ("solve", "solve_batch", "track", "exhaustive", "sweep")
EVENTS = {"jaxpr_trace_duration": "trace", "jaxpr_to_mlir_module_duration": "lower",
          "backend_compile_duration": "compile"}


def _record_events(table: dict) -> None:
    """Sum every program's trace, lower and compile seconds (and count them) into ``table``."""
    import jax

    def duration(event, seconds, **kw):
        kind = EVENTS.get(event.rsplit("/", 1)[-1])
        if kind is not None:
            name = str(kw.get("fun_name", "?")).removeprefix("jit(").removesuffix(")")
            row = table[name]
            row[kind] += seconds
            row[kind + "s"] += 1

    def event(name, **kw):
        if name.endswith("cache_hits"):
            table["(persistent cache)"]["hits"] += 1

    jax.monitoring.register_event_duration_secs_listener(duration)
    jax.monitoring.register_event_listener(event)


def _first_record_watch(jsonl: Path, found: dict) -> None:
    """Note the seconds from the process's start to the first line of ``jsonl``."""
    def watch():
        while "first_frame_s" not in found:
            if jsonl.exists() and jsonl.stat().st_size > 0:
                found["first_frame_s"] = time.perf_counter() - START
                return
            time.sleep(0.01)

    threading.Thread(target=watch, daemon=True).start()


def _library(name: str) -> None:
    import jax
    import jaxgrasp as jg

    suite = jg.synthetic_suite(0, n_sequences=2, frames=4)
    key = jax.random.key(0)
    if name == "solve":
        jax.block_until_ready(jg.solve(suite.boundaries().select(0), jg.GAConfig(), key))
    elif name == "solve_batch":
        jax.block_until_ready(jg.solve_batch(suite.boundaries(), jg.GAConfig(), key))
    elif name == "track":
        jax.block_until_ready(jg.track(suite.sequence_boundaries(), jg.GAConfig(), key))
    elif name == "exhaustive":
        jax.block_until_ready(jg.exhaustive(suite.boundaries().select(0)))
    elif name == "sweep":
        from jaxgrasp.cli import main

        out = Path(tempfile.mkdtemp(prefix="bench_compile_sweep_", dir=os.environ.get("BENCH_COMPILE_WORK")))
        if main(["sweep", "quick", "--out", str(out / "s"), "-q"]) not in (0, 3):
            raise SystemExit("the quick sweep failed")
    else:  # a scenario that ran nothing would report a process's start-up as its cost
        raise SystemExit(f"unknown scenario {name!r}")


def child(name: str, video: str | None, chunk: int, out_json: str) -> None:
    """One scenario in this (fresh) process; writes its table to ``out_json``."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _common

    _common.use_checkout()  # JAXGRASP_CHECKOUT=DIR: another checkout's package, timed by this script
    table = collections.defaultdict(lambda: collections.defaultdict(float))
    _record_events(table)
    found: dict = {}
    t0 = time.perf_counter()
    if name in TRACK:
        from jaxgrasp.cli import main

        out = Path(tempfile.mkdtemp(prefix="track_", dir=os.environ.get("BENCH_COMPILE_WORK")))
        _first_record_watch(out / Path(video).stem / "grasps.jsonl", found)
        status = main(["track", video, "--out", str(out), "-q", "--no-annotated", "--chunk", str(chunk)]
                      + TRACK[name])
        if status not in (0, 3):
            raise SystemExit(f"jaxgrasp track exited {status}")
        summary = json.loads(next(out.glob("**/summary.json")).read_text())
        found["summary_compile_s"] = summary.get("compile_seconds")
        found["summary_fps"] = summary.get("fps")
    else:
        _library(name)
    found["call_s"] = time.perf_counter() - t0
    found["process_s"] = time.perf_counter() - START
    Path(out_json).write_text(json.dumps({"programs": {k: dict(v) for k, v in table.items()}, **found}))


def run_child(name: str, video: Path, chunk: int, cache: str, work: Path) -> dict:
    """Run one scenario in a fresh interpreter with the compile cache ``cache`` (or "off"),
    its outputs under ``work``."""
    fd, out_name = tempfile.mkstemp(suffix=".json", dir=work)
    os.close(fd)  # (the child writes it by name)
    out = Path(out_name)
    env = dict(os.environ, JAXGRASP_COMPILE_CACHE=cache, BENCH_COMPILE_WORK=str(work))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    subprocess.run([sys.executable, __file__, "--child", name, "--video", str(video), "--chunk", str(chunk),
                    "--child-out", str(out)], check=True, env=env)
    return json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=list(TRACK) + list(LIBRARY))
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--top", type=int, default=6, help="programs listed per scenario")
    ap.add_argument("--child")
    ap.add_argument("--video")
    ap.add_argument("--child-out")
    ap.add_argument("--out", default="bench_compile.json", help="the JSON: a name (under results/) or a path")
    args = ap.parse_args()
    if args.child:
        return child(args.child, args.video, args.chunk, args.child_out)
    from _common import machine, write_json

    work = Path(tempfile.mkdtemp(prefix="bench_compile_"))
    try:
        rows, raw = _scenarios(args, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)  # the video, the caches and every run's outputs
    path = write_json(args.out, {"machine": machine(), "checkout": os.environ.get("JAXGRASP_CHECKOUT"),
                                 "frames": args.frames, "chunk": args.chunk, "rows": rows, "raw": raw})
    print(f"wrote {path}")


def _scenarios(args, work: Path) -> tuple[list, dict]:
    """Each scenario fresh, then cached, in ``work``: (the table's rows, the raw results)."""
    from _common import print_table
    from jaxgrasp.annotate import write_video
    from jaxgrasp.render import render_demo_frames

    video = write_video(work / "demo.mp4", render_demo_frames(args.frames), fps=30.0)
    results, rows = {}, []
    for name in args.only or list(TRACK) + list(LIBRARY):
        cache = work / f"cache_{name}"
        fresh = run_child(name, video, args.chunk, str(cache), work)
        cached = run_child(name, video, args.chunk, str(cache), work)
        results[name] = {"fresh": fresh, "cached": cached}
        for when, res in (("fresh", fresh), ("cached", cached)):
            progs = {k: v for k, v in res["programs"].items() if k != "(persistent cache)"}
            rows.append({"scenario": name, "cache": when,
                         "first_frame_s": res.get("first_frame_s"), "process_s": res["process_s"],
                         "fps": res.get("summary_fps"),
                         "trace_s": sum(v.get("trace", 0) for v in progs.values()),
                         "lower_s": sum(v.get("lower", 0) for v in progs.values()),
                         "compile_s": sum(v.get("compile", 0) for v in progs.values()),
                         "programs": sum(int(v.get("compiles", 0)) for v in progs.values()),
                         "cache_hits": int(res["programs"].get("(persistent cache)", {}).get("hits", 0))})
        top = sorted(((k, v) for k, v in fresh["programs"].items() if k != "(persistent cache)"),
                     key=lambda kv: -(kv[1].get("compile", 0) + kv[1].get("trace", 0) + kv[1].get("lower", 0)))
        print(f"\n{name}, fresh: the longest programs")
        print_table([{"program": k, "compiles": int(v.get("compiles", 0)), "trace_s": v.get("trace", 0),
                      "lower_s": v.get("lower", 0), "compile_s": v.get("compile", 0)} for k, v in top[:args.top]])
    print()
    print_table(rows)
    return rows, results


if __name__ == "__main__":
    main()
