"""The paper's sweep: its GA and a grid around it over the 200 synthetic shapes.

Runs ``jaxgrasp sweep paper`` (the shipped ``jaxgrasp/configs/sweeps/paper.toml``: the
crossover rate x the mutation rate x the stall limit around the paper's 0.80, 0.12 and
1000, 100 configurations x 200 shapes x 3 seeds = 60,000 rows, generation size 60) in a
subprocess, with JAX's compilation cache off so that every run compiles, and with
``--ray`` also the same sweep through a local Ray instance (one task a chunk): its time,
the ratio to the local run (target at most 1.3x) and whether the rows are the same. Then
it writes the headline table (``docs/sweep_paper.md``), the figures
(``docs/figures/sweep_paper_tradeoff.png``, ``..._gaps.png``) and
``results/sweep_paper.json``, and prints the table.

    python experiments/sweep_paper.py [--ray] [--repeats N] [--sweep FILE] [--report-only]

The evaluation throughput (genome evaluations per second of the GA's solve time) is
printed beside ``bench_kernels``'s objective throughput (``results/bench_kernels.json``).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common

from jaxgrasp.sweep.figures import write_figures
from jaxgrasp.sweep.table import iter_lines

ROOT = Path(__file__).resolve().parents[1]


def run_sweep(sweep: str, out: Path, *extra: str) -> dict:
    """One ``jaxgrasp sweep`` process (no compilation cache): its summary and wall time."""
    env = dict(os.environ, JAXGRASP_COMPILE_CACHE="off")
    cmd = [sys.executable, "-m", "jaxgrasp.cli", "sweep", sweep, "--out", str(out), "--overwrite", "-q", *extra]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env)
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    return {"command": " ".join(["jaxgrasp", *cmd[3:]]), "process_seconds": wall, "load": os.getloadavg()[0],
            **{k: summary[k] for k in ("rows", "wall_seconds", "compile_seconds", "optimum_seconds", "solve_seconds",
                                       "evaluations", "evaluations_per_second", "chunks")}}


def rows_by_key(out: Path) -> dict:
    return {(r["config"], r["shape"], r["seed"]): {k: v for k, v in r.items() if k != "seconds"}
            for r in iter_lines(out / "rows.jsonl")}


def _changes(e: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in e["changes"].items()) or "(base)"


def headline(summary: dict) -> list[str]:
    """The markdown table: the paper's configuration, the best by quality, by time, and the
    Pareto front."""
    by = {e["config"]: e for e in summary["configs"]}
    paper = [e for e in summary["configs"]
             if e["changes"].get("crossover_rate") == 0.8 and e["changes"].get("mutation_rate") == 0.12
             and e["changes"].get("stall_generations") == 1000]
    picks = [("the paper's", e) for e in paper]
    picks += [("best by quality", by[c]) for c in summary["best_by_quality"][:3]]
    picks += [("best by time", by[c]) for c in summary["best_by_time"][:3]]
    picks += [("Pareto front", by[c]) for c in summary["pareto"]]
    lines = [("| | config | changes | mean gap | rows within 0.1% of the optimum | feasible | mean generations "
              "| ms a row |"), "|---|---|---|---|---|---|---|---|"]
    for label, e in picks:
        gap = "-" if e["mean_gap"] is None else f"{e['mean_gap']:.3%}"
        within = "-" if e["within_0.1pct"] is None else f"{e['within_0.1pct']:.1%}"
        lines.append(f"| {label} | {e['config']} | {_changes(e)} | {gap} | {within} | {e['feasible_rate']:.1%} | "
                     f"{e['mean_generations']:.0f} | {e['mean_seconds'] * 1e3:.2f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default="paper", help="the sweep file (default: the shipped paper sweep)")
    ap.add_argument("--ray", action="store_true", help="also run it through --ray (a local Ray instance)")
    ap.add_argument("--repeats", type=int, default=1, help="interleaved local/ray pairs (default 1)")
    ap.add_argument("--report-only", action="store_true", help="only the table and figures of the last run")
    args = ap.parse_args()
    work = ROOT / "results" / "sweep_paper"
    runs = []
    if not args.report_only:
        for i in range(args.repeats):
            runs.append({"backend": "local", "repeat": i, **run_sweep(args.sweep, work / "local")})
            print(f"local: {runs[-1]['wall_seconds']:.1f} s", flush=True)
            if args.ray:
                runs.append({"backend": "ray", "repeat": i, **run_sweep(args.sweep, work / "ray", "--ray")})
                print(f"ray: {runs[-1]['wall_seconds']:.1f} s", flush=True)
    summary = json.loads((work / "local" / "summary.json").read_text())
    rows = list(iter_lines(work / "local" / "rows.jsonl"))
    figures = write_figures(rows, ROOT / "docs" / "figures")
    named = []
    for f in figures:  # the docs' names say which sweep drew them
        target = f.with_name(f"sweep_paper_{f.name}")
        os.replace(f, target)
        named.append(target)
    same_rows = None
    if args.ray and (work / "ray" / "rows.jsonl").exists():
        same_rows = rows_by_key(work / "ray") == rows_by_key(work / "local")
    kernels = ROOT / "results" / "bench_kernels.json"
    kernel_eps = None
    if kernels.exists():
        kernel_eps = {t["kernel"] + f" x{t['quadruples']}": t["evals_per_s"]
                      for t in json.loads(kernels.read_text())["throughput"]}
    lines = headline(summary)
    print("\n".join(lines))
    for r in runs:
        print(f"{r['backend']:>5} #{r['repeat']}: {r['wall_seconds']:.1f} s end to end (process {r['process_seconds']:.1f}"
              f" s), compile {r['compile_seconds']:.1f} s, optima {r['optimum_seconds']:.1f} s, GA "
              f"{r['solve_seconds']:.1f} s, {r['evaluations_per_second']:.3g} genome evaluations/s, load {r['load']:.1f}")
    local = [r["wall_seconds"] for r in runs if r["backend"] == "local"]
    ray = [r["wall_seconds"] for r in runs if r["backend"] == "ray"]
    ratio = None
    if local and ray:
        ratio = sorted(ray)[len(ray) // 2] / sorted(local)[len(local) // 2]
        print(f"ray / local (medians): {ratio:.2f} (target <= 1.3); the same rows: {same_rows}")
    if kernel_eps:
        print("bench_kernels: " + ", ".join(f"{k} {v:.3g}/s" for k, v in kernel_eps.items()))
    doc = ROOT / "docs" / "sweep_paper.md"
    doc.write_text(
        "# The paper's sweep\n\n"
        f"`python experiments/sweep_paper.py{' --ray' if args.ray else ''}` (`jaxgrasp sweep paper`: "
        f"{summary['configs_count']} configurations x {summary['shapes_count']} synthetic shapes x "
        f"{len(summary['seeds'])} seeds = {summary['rows']} rows, generation size 60, the paper's GA with the "
        "crossover rate, the mutation rate and the stall limit varied around 0.80, 0.12 and 1000; gaps to each "
        "shape's exhaustive optimum). The quality is the mean gap (optimum - value) / optimum, 1 for a row "
        "without a feasible grasp; the time is the GA's seconds per row in the sweep's batches (many rows per "
        "compiled call), not the seconds of one frame solved alone.\n\n"
        + "\n".join(lines) + "\n\n"
        + "![objective against time](figures/sweep_paper_tradeoff.png)\n\n"
        + "![gap against each parameter](figures/sweep_paper_gaps.png)\n\n"
        + "Runs (the 2-core CPU):\n\n"
        + "\n".join(f"- {r['backend']}: {r['wall_seconds']:.1f} s end to end, compile {r['compile_seconds']:.1f} s, "
                    f"optima {r['optimum_seconds']:.1f} s, GA {r['solve_seconds']:.1f} s, "
                    f"{r['evaluations_per_second']:.3g} genome evaluations/s, load {r['load']:.1f}" for r in runs)
        + ("" if ratio is None else f"\n\nRay over local (medians): {ratio:.2f}; the same rows: {same_rows}.")
        + "\n")
    _common.write_json("sweep_paper.json", {"runs": runs, "ray_over_local": ratio, "same_rows": same_rows,
                                            "kernel_evals_per_s": kernel_eps, "headline": lines,
                                            "figures": [str(f) for f in named]})
    print(f"wrote {doc} and {', '.join(str(f) for f in named)}")


if __name__ == "__main__":
    main()
