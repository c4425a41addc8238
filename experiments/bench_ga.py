"""Benchmark the GA: jaxgrasp against PyGAD, DEAP and evosax on the same shapes and objective.

Side by side, in one run, on shapes of ``synthetic_suite(0)`` (the paper's 200 synthetic
shapes, ~150-300 points each, all on one bucket):

* jaxgrasp's GA, ``GAConfig()`` (the default: four integer positions, roulette over the
  feasible genomes) and ``GAConfig.paper()`` (the paper's GA literally: bit string,
  GA.M's roulette with the -1e20 penalties):
  - one frame: ``solve`` on one boundary, cold start (a random first generation, no warm
    start from a previous frame), wall time per call after compilation (the first call,
    compilation included, is reported on its own), over several shapes and seeds;
  - 200 frames: ``solve_batch`` on ``synthetic_suite(0).boundaries()``: the first call
    (compilation included), the time JAX itself reports compiling (tracing, lowering and
    XLA compilation, through ``jax.monitoring``), and calls after compilation (with new
    keys). The frames run in ``solve_batch``'s work pool (``POOL_SLOTS`` slots per device:
    a stopped frame's slot takes the next frame). By default the after-compile time of the
    ``GAConfig.paper()`` batch is the first call minus the measured compile time
    (``--paper-batch-repeats 1`` times a real second call). The first call of the
    ``GAConfig.paper()`` batch is also timed in fresh Python processes (``--fresh``, 3 by
    default): in this process it runs after the default batch, whose compile has warmed
    XLA up;
  - devices: JAX's CPU backend is one device unless told otherwise; ``--cpu-devices N``
    makes it N (``jaxgrasp.use_cpu_cores``), and ``solve_batch`` then splits the frames
    over them (one work pool per device), here and in the fresh processes;
* PyGAD and DEAP (experiments/_baselines.py: the paper's GA as close as each library
  allows, the objective in vectorised float64 numpy for the whole population each
  generation), per frame on a subset of the shapes, each run up to 5000 generations,
  with the paper's -1e20 penalties and with infeasible fitness 0;
* evosax's ``SimpleGA`` (experiments/_baselines.py, ``run_evosax``: the JAX-native peer),
  on the same frames and seeds as PyGAD / DEAP, its fitness the project's own objective
  kernel (the fitness ``GAConfig.paper()`` maximises, negated), generation size 60, the
  whole run of a frame one jitted ``lax.fori_loop``; each (shape, seed) runs exactly the
  generations jaxgrasp's ``GAConfig.paper()`` GA evaluated on it (SimpleGA has no stall
  rule: equal generations mean equal evaluations, so time per frame and gap to the optimum
  compare at the same budget); its time is the median of ``--evosax-repeats`` calls after
  the compiling one. Reported beside PyGAD / DEAP, with its time over jaxgrasp's
  (``GAConfig.paper()``, same shapes and seeds) and both gaps to the optimum;
* the exhaustive optimum (``jaxgrasp.exhaustive``)
  of every benchmarked shape, so that each method's value can be read as a fraction of
  the best possible one.

Reported: median wall time per frame, generations, the objective reached (the paper's
value of the best grasp, feasibility, value / optimum), and the speedups (jaxgrasp per
frame and per frame of the 200-frame batch, against the fastest of PyGAD / DEAP with the
paper's penalties, on the same shapes; and evosax's time over jaxgrasp's). The targets
below are printed with PASS / FAIL;
they are the issue's, not tuned to this machine.

    .venv/bin/python experiments/bench_ga.py [--quick] [--paper-batch-repeats 1] [--cpu-devices 2]
    -> prints tables, writes results/bench_ga.json

Other processes may share the CPU (the load average is recorded before and after):
small differences between runs mean nothing.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

import jax  # noqa: E402
import jax.monitoring  # noqa: E402

import jaxgrasp as jg  # noqa: E402
import _baselines as BL  # noqa: E402
from _common import print_table, write_json  # noqa: E402


#: The issue's targets (do not tune them to a machine).
TARGETS = {
    "paper_frame_ms": 50.0,  # one frame, GAConfig.paper(), cold start, median <= 50 ms
    "batch_compile_included_s": 3.0,  # 200-frame batch, compilation included, <= 3 s
    "frame_speedup": 20.0,  # >= 20x the fastest of PyGAD / DEAP per frame
    "batch_speedup": 150.0,  # >= 150x per frame for the 200-frame batch
    "evosax_ratio": 4.0,  # evosax SimpleGA time / GAConfig.paper() time per frame >= 4, equal generations
}
CONFIGS = {"default": jg.GAConfig(), "paper": jg.GAConfig.paper()}
_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)


class CompileClock:
    """Sums the durations JAX reports for tracing, lowering and XLA compilation."""

    def __init__(self):
        self.seconds = 0.0
        jax.monitoring.register_event_duration_secs_listener(self)

    def __call__(self, event, duration, **kwargs):
        if event in _COMPILE_EVENTS:
            self.seconds += float(duration)

    def reset(self):
        self.seconds = 0.0


CLOCK = CompileClock()


def _block(x):
    return jax.block_until_ready(x)


def _median(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.median(xs)) if xs else float("nan")


def _git() -> dict:
    """The commit and the modified files (others edit the tree while benchmarks run)."""
    import subprocess

    def run(*cmd):
        try:
            return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=10).stdout.rstrip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return dict(head=run("git", "rev-parse", "HEAD").strip(),
                modified=[l[3:] for l in run("git", "status", "--porcelain").splitlines() if l])


def _version(dist: str):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def _loadavg():
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


# ---------------------------------------------------------------------- jaxgrasp
def _record(r, **extra) -> dict:
    return dict(
        **extra,
        generations=int(r.generations),
        objective=float(r.objective),
        value=float(r.value),
        violations=int(r.violations),
        stop_reason=jg.STOP_REASONS.get(int(r.stop_reason), str(int(r.stop_reason))),
        indices=[int(i) for i in np.asarray(r.indices)],
    )


def bench_frames(boundaries, shape_ids, seeds, config) -> dict:
    """``solve`` per frame: first call (compilation included), then every (shape, seed)."""
    frames = {i: _block(boundaries.select(i)) for i in shape_ids}
    CLOCK.reset()
    t0 = time.perf_counter()
    _block(jg.solve(frames[shape_ids[0]], config, jax.random.key(10_000)))
    first = time.perf_counter() - t0
    compile_s = CLOCK.seconds
    runs = []
    for i in shape_ids:
        for s in seeds:
            t0 = time.perf_counter()
            r = _block(jg.solve(frames[i], config, jax.random.key(s)))
            runs.append(_record(r, shape=int(i), seed=int(s), seconds=time.perf_counter() - t0))
    return dict(first_call_s=first, compile_s=compile_s, runs=runs)


def bench_batch(boundaries, config, repeats: int) -> dict:
    """``solve_batch`` on all frames: the first call, JAX's compile time, repeats."""
    n = int(boundaries.points.shape[0])
    CLOCK.reset()
    t0 = time.perf_counter()
    r = _block(jg.solve_batch(boundaries, config, jax.random.key(0)))
    first = time.perf_counter() - t0
    compile_s = CLOCK.seconds
    after = []
    last = r
    for k in range(repeats):
        t0 = time.perf_counter()
        last = _block(jg.solve_batch(boundaries, config, jax.random.key(k + 1)))
        after.append(time.perf_counter() - t0)
    gens = np.asarray(r.generations)
    return dict(
        frames=n,
        first_call_s=first,
        compile_s=compile_s,
        first_minus_compile_s=first - compile_s,
        after_compile_s=after,
        after_compile_measured=bool(after),
        run_s=_median(after) if after else first - compile_s,
        generations_median=float(np.median(gens)),
        generations_max=int(gens.max()),
        feasible_fraction=float(np.mean(np.asarray(r.violations) == 0)),
        value=np.asarray(r.value, np.float64).tolist(),
        violations=np.asarray(r.violations).tolist(),
        generations=gens.tolist(),
        repeat_feasible_fraction=float(np.mean(np.asarray(last.violations) == 0)),
    )


def fresh_child(devices: int) -> int:
    """In a fresh process: the first call of the paper-config 200-frame batch (one JSON line)."""
    if devices:
        jg.use_cpu_cores(devices)
    boundaries = _block(jg.synthetic_suite(0).boundaries())  # (starts JAX: not timed)
    bt = bench_batch(boundaries, CONFIGS["paper"], repeats=1)
    print(json.dumps(dict(first_call_s=bt["first_call_s"], compile_s=bt["compile_s"],
                          second_call_s=bt["after_compile_s"][0], devices=jax.local_device_count(),
                          generations_max=bt["generations_max"])))
    return 0


def bench_fresh(count: int, devices: int) -> dict:
    """The paper-config batch's first call in ``count`` fresh processes (``fresh_child``)."""
    runs = []
    for _ in range(count):
        cmd = [sys.executable, str(Path(__file__).resolve()), "--fresh-child", "--cpu-devices", str(devices)]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if out.returncode != 0:
            raise RuntimeError(f"fresh process failed ({out.returncode}): {out.stderr[-2000:]}")
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(f"  fresh process: first call {runs[-1]['first_call_s']:.2f} s "
              f"(compile {runs[-1]['compile_s']:.2f} s), second {runs[-1]['second_call_s']:.2f} s", flush=True)
    return dict(runs=runs, first_call_s=_median([r["first_call_s"] for r in runs]),
                second_call_s=_median([r["second_call_s"] for r in runs]),
                devices=runs[0]["devices"] if runs else None)


def bench_exhaustive(boundaries, shape_ids) -> dict:
    """The proven optimum of every benchmarked shape: ``per_shape`` without a margin (the
    paper's, as the baselines), ``per_shape_robust`` with the default config's margin."""
    out = dict(available=True, per_shape={}, per_shape_robust={})
    robust = jg.GAConfig()
    for i in shape_ids:
        r = jg.exhaustive(_block(boundaries.select(i)), normal_tolerance_deg=robust.normal_tolerance_deg,
                          slide_tolerance_mm=robust.slide_tolerance_mm)
        out["per_shape_robust"][int(i)] = dict(value=float(r.value), violations=int(r.violations),
                                               seconds=float(r.seconds))
    first = None
    for i in shape_ids:
        b = _block(boundaries.select(i))
        r = jg.exhaustive(b)
        if first is None:
            first = r.seconds  # compilation included
            r = jg.exhaustive(b)
        nb = BL.NumpyBoundary.from_boundary(b)
        check = BL.paper_terms_np(nb, np.asarray(r.indices)[None])
        out["per_shape"][int(i)] = dict(
            value=float(r.value), violations=int(r.violations), seconds=float(r.seconds),
            indices=[int(v) for v in r.indices], n_quadruples=int(r.n_quadruples),
            n_feasible=int(r.n_feasible), numpy_value=float(check.value[0]),
            numpy_violations=int(check.violations[0]),
        )
    out["first_call_s"] = first
    return out


# ---------------------------------------------------------------------- baselines
def generations_of(frame_runs) -> dict:
    """(shape, seed) -> generations of jaxgrasp's runs, and shape -> their median (for a
    seed jaxgrasp did not run): the generations evosax gets on that frame."""
    gens = {(r["shape"], r["seed"]): int(r["generations"]) for r in frame_runs}
    for i in {r["shape"] for r in frame_runs}:
        gens[i] = round(_median([r["generations"] for r in frame_runs if r["shape"] == i]))
    return gens


def bench_baselines(boundaries, shape_ids, seeds, libraries, penalties, max_generations,
                    gens=None, evosax_options=None) -> list[dict]:
    """Every library on every (shape, seed); the JAX baselines (``BL.JAX_BASELINES``) run
    with the project's fitness alone and ``gens[(shape, seed)]`` generations."""
    runs = []
    gens = gens or {}
    for i in shape_ids:
        frame = boundaries.select(i)
        nb = BL.NumpyBoundary.from_boundary(frame)
        for lib in libraries:
            jax_lib = lib in BL.JAX_BASELINES
            for pen in penalties:
                if jax_lib and pen != "paper":
                    continue
                for s in seeds:
                    extra = {}
                    if jax_lib:
                        extra = dict(boundary=frame, generations=gens.get((i, s), gens.get(i, max_generations)),
                                     **(evosax_options or {}))
                    r = BL.BASELINES[lib](nb, int(s), pen, max_generations=max_generations, **extra)
                    runs.append(dict(shape=int(i), seed=int(s), **r.as_dict()))
                    print(f"  {lib:5s} {pen:5s} shape {i:3d} seed {s}: {r.seconds:6.2f} s, "
                          f"{r.generations} gen, value {r.value:.1f}, violations {r.violations}",
                          flush=True)
    return runs


# ---------------------------------------------------------------------- summary
def _vs_opt(runs, opt):
    """Per run: value / optimum when both are feasible (0 for an infeasible run)."""
    out = []
    for r in runs:
        o = opt.get(r["shape"])
        if o is None or o["violations"] != 0:
            continue
        out.append(r["value"] / o["value"] if r["violations"] == 0 else 0.0)
    return out


def _gap(runs, opt):
    """Mean gap to the optimum, 1 - value / optimum (an infeasible run: 1), of the runs."""
    ratios = _vs_opt(runs, opt)
    return 1.0 - float(np.mean(ratios)) if ratios else float("nan")


def _row(method, runs, opt, ms=None, note=""):
    ratios = _vs_opt(runs, opt)
    hits = [x >= 1 - 1e-4 for x in ratios]
    return dict(
        method=method,
        runs=len(runs),
        ms_per_frame=_median([r["seconds"] for r in runs]) * 1e3 if ms is None else ms,
        generations=_median([r["generations"] for r in runs]),
        value=_median([r["value"] if r["violations"] == 0 else float("nan") for r in runs]),
        feasible=f"{sum(r['violations'] == 0 for r in runs)}/{len(runs)}",
        value_over_opt=_median(ratios) if ratios else "",
        opt_hit=f"{sum(hits)}/{len(hits)}" if hits else "",
        note=note,
    )


def _pf(ok):
    return "PASS" if ok else "FAIL"


def summarize(res, shape_ids, base_ids) -> tuple[list, list, dict]:
    available = res["exhaustive"].get("available")
    opt = res["exhaustive"].get("per_shape", {}) if available else {}
    robust_opt = res["exhaustive"].get("per_shape_robust", {}) if available else {}
    # each config against the optimum under its own constraints (the default's robust margin)
    opt_of = {name: (robust_opt if cfg.robust else opt) for name, cfg in CONFIGS.items()}
    rows = []
    per_frame_ms = {}
    for name, fr in res["frames"].items():
        rows.append(_row(f"jaxgrasp {name}, 1 frame", fr["runs"], opt_of[name],
                         note=f"first call {fr['first_call_s']:.2f} s (compile {fr['compile_s']:.2f} s)"))
        same = [r for r in fr["runs"] if r["shape"] in base_ids]
        per_frame_ms[name] = _median([r["seconds"] for r in same]) * 1e3
    batch_ms = {}
    for name, bt in res["batch"].items():
        if bt is None:
            rows.append(dict(method=f"jaxgrasp {name}, 200-frame batch", note="skipped (--quick; see --paper-batch)"))
            continue
        runs = [dict(shape=i, seconds=float("nan"), generations=g, value=v, violations=u)
                for i, (g, v, u) in enumerate(zip(bt["generations"], bt["value"], bt["violations"]))]
        ms = bt["run_s"] / bt["frames"] * 1e3
        batch_ms[name] = ms
        how = "after compile" if bt["after_compile_measured"] else "first call - compile (est.)"
        rows.append(_row(f"jaxgrasp {name}, 200-frame batch", runs, opt_of[name], ms=ms,
                         note=f"{bt['run_s']:.2f} s / {bt['frames']} frames {how}; first call "
                              f"{bt['first_call_s']:.2f} s (compile {bt['compile_s']:.2f} s); "
                              f"max gen {bt['generations_max']}"))
    base_ms = {}
    for lib in res["libraries"]:
        for pen in res["penalties"]:
            runs = [r for r in res["baselines"] if r["library"] == lib and r["penalty"] == pen]
            if not runs:
                continue
            note = ""
            if lib in BL.JAX_BASELINES:
                note = (f"gens = jaxgrasp paper's per (shape, seed); std {res['evosax']['std']:g} points; "
                        f"first call {_median([r['first_call_s'] for r in runs]):.2f} s")
            rows.append(_row(f"{lib} ({pen} penalty)", runs, opt, note=note))
            base_ms[(lib, pen)] = _median([r["seconds"] for r in runs]) * 1e3
    if opt:
        rows.append(dict(method="exhaustive optimum", runs=len(opt),
                         ms_per_frame=_median([o["seconds"] for o in opt.values()]) * 1e3,
                         value=_median([o["value"] for o in opt.values() if o["violations"] == 0]),
                         feasible=f"{sum(o['violations'] == 0 for o in opt.values())}/{len(opt)}",
                         value_over_opt=1.0, note="jaxgrasp.exhaustive, after compile"))

    paper_base = {lib: ms for (lib, pen), ms in base_ms.items() if pen == "paper" and lib not in BL.JAX_BASELINES}
    fastest = min(paper_base, key=paper_base.get) if paper_base else None
    fastest_ms = paper_base[fastest] if fastest else float("nan")
    ratios = dict(fastest_baseline=fastest, fastest_baseline_ms=fastest_ms,
                  frame_ms_same_shapes=per_frame_ms, batch_ms_per_frame=batch_ms)
    targets = []
    fr = res["frames"].get("paper")
    if fr:
        med = _median([r["seconds"] for r in fr["runs"]]) * 1e3
        targets.append(dict(target="1 frame, GAConfig.paper(), cold start: median ms", measured=med,
                            limit=f"<= {TARGETS['paper_frame_ms']:g}", result=_pf(med <= TARGETS["paper_frame_ms"])))
    for name, bt in res["batch"].items():
        if bt is None:
            targets.append(dict(target=f"200-frame batch, {name}: s, compile included", measured="skipped",
                                limit=f"<= {TARGETS['batch_compile_included_s']:g}", result="n/a"))
            continue
        targets.append(dict(target=f"200-frame batch, {name}: s, compile included", measured=bt["first_call_s"],
                            limit=f"<= {TARGETS['batch_compile_included_s']:g}",
                            result=_pf(bt["first_call_s"] <= TARGETS["batch_compile_included_s"])))
    fresh = res.get("fresh")
    if fresh:
        t = fresh["first_call_s"]
        targets.append(dict(target=f"200-frame batch, paper: s, compile included, fresh processes "
                                   f"(median of {len(fresh['runs'])})", measured=t,
                            limit=f"<= {TARGETS['batch_compile_included_s']:g}",
                            result=_pf(t <= TARGETS["batch_compile_included_s"])))
    if fastest is None:  # no PyGAD / DEAP run (--libraries evosax, or not installed): no speedups
        per_frame_vs, batch_vs = {}, {}
    else:
        per_frame_vs, batch_vs = per_frame_ms, batch_ms
    for name, ms in per_frame_vs.items():
        sp = fastest_ms / ms
        ratios[f"frame_speedup_{name}"] = sp
        targets.append(dict(target=f"1 frame speedup, {name} vs {fastest}", measured=sp,
                            limit=f">= {TARGETS['frame_speedup']:g}", result=_pf(sp >= TARGETS["frame_speedup"])))
    for name, ms in batch_vs.items():
        sp = fastest_ms / ms
        ratios[f"batch_speedup_{name}"] = sp
        targets.append(dict(target=f"200-frame batch per-frame speedup, {name} vs {fastest}", measured=sp,
                            limit=f">= {TARGETS['batch_speedup']:g}", result=_pf(sp >= TARGETS["batch_speedup"])))
    evo = [r for r in res["baselines"] if r["library"] == "evosax"]
    if evo and fr:
        # paired with jaxgrasp's GAConfig.paper() runs on the same (shape, seed): equal generations
        ours = {(r["shape"], r["seed"]): r for r in fr["runs"]}
        pairs = [(r, ours[(r["shape"], r["seed"])]) for r in evo if (r["shape"], r["seed"]) in ours]
        if pairs:
            evo_ms = _median([e["seconds"] for e, _ in pairs]) * 1e3
            our_ms = _median([o["seconds"] for _, o in pairs]) * 1e3
            ratio = evo_ms / our_ms
            evo_gap, our_gap = _gap([e for e, _ in pairs], opt), _gap([o for _, o in pairs], opt)
            same_gens = all(e["generations"] == o["generations"] for e, o in pairs)
            ratios.update(evosax_ms=evo_ms, evosax_paired_jaxgrasp_paper_ms=our_ms, evosax_over_paper=ratio,
                          evosax_pairs=len(pairs), evosax_equal_generations=same_gens,
                          evosax_gap=evo_gap, jaxgrasp_paper_gap_same_runs=our_gap,
                          evosax_per_pair_ratio_median=_median([e["seconds"] / o["seconds"] for e, o in pairs]))
            if per_frame_ms.get("default"):
                ratios["evosax_over_default_not_equal_generations"] = evo_ms / per_frame_ms["default"]
            targets.append({"target": f"evosax SimpleGA / jaxgrasp paper, ms per frame, equal generations "
                                      f"({len(pairs)} runs: {evo_ms:.1f} / {our_ms:.1f} ms)", "measured": ratio,
                            "limit": f">= {TARGETS['evosax_ratio']:g}",
                            "result": _pf(ratio >= TARGETS["evosax_ratio"] and same_gens)})
            targets.append({"target": "mean gap to the optimum, jaxgrasp paper vs evosax (same runs)",
                            "measured": f"{our_gap:.4f} vs {evo_gap:.4f}", "limit": "jaxgrasp <= evosax",
                            "result": _pf(our_gap <= evo_gap + 1e-9)})
    return rows, targets, ratios


# ---------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer shapes and seeds (about a minute)")
    ap.add_argument("--shapes", type=int, help="shapes for jaxgrasp per frame (default 10, quick 4)")
    ap.add_argument("--seeds", type=int, help="seeds per shape for jaxgrasp per frame (default 3, quick 2)")
    ap.add_argument("--baseline-shapes", type=int, help="shapes for PyGAD/DEAP/evosax (default 5, quick 2)")
    ap.add_argument("--baseline-seeds", type=int, help="seeds per shape for PyGAD/DEAP/evosax (default 2, quick 1)")
    ap.add_argument("--penalties", default="paper,zero", help="baseline fitness variants (paper,zero)")
    ap.add_argument("--libraries", default="pygad,deap,evosax")
    ap.add_argument("--evosax-std", type=float, default=None,
                    help="SimpleGA's mutation std in boundary points (default _baselines.EVOSAX_STD)")
    ap.add_argument("--evosax-repeats", type=int, help="timed evosax calls after the compiling one (default 5, quick 3)")
    ap.add_argument("--batch-repeats", type=int, help="after-compile calls of the default batch (default 3, quick 1)")
    ap.add_argument("--paper-batch", action="store_true", help="time the paper-config batch also with --quick")
    ap.add_argument("--paper-batch-repeats", type=int, default=0,
                    help="after-compile calls of the paper-config batch (default 0: first call - compile)")
    ap.add_argument("--no-exhaustive", action="store_true")
    ap.add_argument("--cpu-devices", type=int, default=0,
                    help="make JAX's CPU backend this many devices (jaxgrasp.use_cpu_cores; 0: JAX's default)")
    ap.add_argument("--fresh", type=int, help="fresh processes timing the paper batch's first call (default 3, quick 2)")
    ap.add_argument("--fresh-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", default="bench_ga.json")
    args = ap.parse_args(argv)
    if args.fresh_child:
        return fresh_child(args.cpu_devices)
    if args.cpu_devices:
        jg.use_cpu_cores(args.cpu_devices)
    n_fresh = args.fresh if args.fresh is not None else (2 if args.quick else 3)
    q = args.quick
    n_shapes = args.shapes or (4 if q else 10)
    n_seeds = args.seeds or (2 if q else 3)
    n_base = args.baseline_shapes or (2 if q else 5)
    n_base_seeds = args.baseline_seeds or (1 if q else 2)
    batch_repeats = args.batch_repeats if args.batch_repeats is not None else (1 if q else 3)
    penalties = [p for p in args.penalties.split(",") if p]
    libraries = []
    for lib in [x for x in args.libraries.split(",") if x]:
        try:
            __import__(lib)
            libraries.append(lib)
        except ImportError:
            print(f"{lib} is not installed: skipped (pip install -e '.[bench]')")

    load0 = _loadavg()
    t_start = time.perf_counter()
    suite = jg.synthetic_suite(0)
    boundaries = _block(suite.boundaries())
    counts = np.asarray(boundaries.count)
    shape_ids = [int(i) for i in np.unique(np.linspace(0, len(suite) - 1, n_shapes).round().astype(int))]
    picks = np.linspace(0, len(shape_ids) - 1, min(n_base, len(shape_ids))).round().astype(int)
    base_ids = [shape_ids[int(k)] for k in np.unique(picks)]  # spread over the same shapes
    print(f"synthetic_suite(0): {len(suite)} shapes, bucket {boundaries.bucket}, "
          f"N {counts.min()}..{counts.max()}; jaxgrasp per frame on shapes {shape_ids} x {n_seeds} seeds; "
          f"baselines on {base_ids} x {n_base_seeds} seeds; {jax.local_device_count()} JAX device(s), "
          f"{jg.ga.POOL_SLOTS} slots each; load average {load0}", flush=True)

    evosax_options = {"std": BL.EVOSAX_STD if args.evosax_std is None else args.evosax_std,
                      "repeats": args.evosax_repeats if args.evosax_repeats is not None else (3 if q else 5)}
    res = dict(frames={}, batch={}, libraries=libraries, penalties=penalties,
               devices=jax.local_device_count(), slots=jg.ga.POOL_SLOTS, fresh=None,
               evosax=dict(evosax_options, version=_version("evosax")) if "evosax" in libraries else None)
    if n_fresh:
        print(f"jaxgrasp paper: 200-frame batch, first call in {n_fresh} fresh processes ...", flush=True)
        res["fresh"] = bench_fresh(n_fresh, args.cpu_devices)
    for name, cfg in CONFIGS.items():
        do_batch = name == "default" or not q or args.paper_batch
        if do_batch:  # first, so that its first call compiles from scratch
            reps = batch_repeats if name == "default" else args.paper_batch_repeats
            print(f"jaxgrasp {name}: 200-frame batch ...", flush=True)
            res["batch"][name] = bench_batch(boundaries, cfg, reps)
            bt = res["batch"][name]
            print(f"  first call {bt['first_call_s']:.2f} s (compile {bt['compile_s']:.2f} s), "
                  f"after compile {bt['after_compile_s']}, max gen {bt['generations_max']}", flush=True)
        else:
            res["batch"][name] = None
        print(f"jaxgrasp {name}: per frame ...", flush=True)
        res["frames"][name] = bench_frames(boundaries, shape_ids, list(range(n_seeds)), cfg)
        fr = res["frames"][name]
        print(f"  first call {fr['first_call_s']:.2f} s, median "
              f"{_median([r['seconds'] for r in fr['runs']]) * 1e3:.1f} ms", flush=True)

    print("baselines ...", flush=True)
    res["baselines"] = bench_baselines(boundaries, base_ids, list(range(n_base_seeds)), libraries,
                                       penalties, BL.PAPER_GA["max_generations"],
                                       gens=generations_of(res["frames"]["paper"]["runs"]),
                                       evosax_options=evosax_options)
    if args.no_exhaustive:
        res["exhaustive"] = dict(available=False, reason="--no-exhaustive")
    else:
        print("exhaustive optimum ...", flush=True)
        res["exhaustive"] = bench_exhaustive(boundaries, shape_ids)
        ex = res["exhaustive"]
        if ex.get("available"):
            bad = [i for i, o in ex["per_shape"].items()
                   if o["numpy_violations"] != o["violations"]
                   or abs(o["numpy_value"] - o["value"]) > 1e-4 * abs(o["value"])]
            ex["numpy_disagrees_on"] = bad
            if bad:
                print(f"  WARNING: the numpy objective disagrees with exhaustive's optimum on shapes {bad}")

    rows, targets, ratios = summarize(res, shape_ids, base_ids)
    load1 = _loadavg()
    print()
    print(f"GA benchmark ({jax.default_backend()}, {os.cpu_count()} CPUs, load average {load0} -> {load1}; "
          f"ms/frame: median wall time per frame; value: median paper value of feasible results; "
          f"value_over_opt: median value / exhaustive optimum)")
    print_table(rows, ["method", "runs", "ms_per_frame", "generations", "value", "feasible",
                       "value_over_opt", "opt_hit", "note"])
    print()
    print(f"Speedups use the fastest of PyGAD / DEAP with the paper's penalties "
          f"({ratios['fastest_baseline']}, median {ratios['fastest_baseline_ms']:.0f} ms per frame) and "
          f"jaxgrasp's per-frame median on the same shapes {base_ids}; evosax (not in the fastest) is "
          f"paired with jaxgrasp paper's runs on the same shapes and seeds, at their generations.")
    print_table(targets, ["target", "measured", "limit", "result"])
    payload = dict(
        description=__doc__.split("\n\n")[0],
        args=vars(args),
        targets=TARGETS,
        shapes=dict(frame_ids=shape_ids, baseline_ids=base_ids, counts={i: int(counts[i]) for i in shape_ids},
                    bucket=boundaries.bucket),
        configs={k: str(v) for k, v in CONFIGS.items()},
        baseline_config=dict(BL.PAPER_GA, libraries=libraries, penalties=penalties, evosax=res["evosax"]),
        loadavg=dict(start=load0, end=load1),
        git=_git(),
        total_seconds=time.perf_counter() - t_start,
        summary=rows,
        target_results=targets,
        ratios=ratios,
        results=res,
    )
    path = write_json(args.out, payload)
    print(f"\nwrote {path} ({time.perf_counter() - t_start:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
