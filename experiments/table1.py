"""The paper's Table 1 over the 200 synthetic shapes: Case I (every frame from scratch)
against Case II (each frame warm-started from the previous frame's grasp).

Runs, on ``synthetic_suite(seed)`` (20 sequences x 10 frames):
  1. both cases as one batched program each (lax.scan over frames, vmap over the 20
     sequences): wall time with and without compile, generations, objectives;
  2. every frame on its own (the streaming use: one call per frame with the carried
     grasp), for per-frame wall times;
  3. the two contact mappings (position, arclength), and the travel term's trade-off.
Writes results/table1.csv, results/table1.json, results/table1_bars.png and
results/table1_panel.png (a Figure 4-style panel).

Both cases run the same GA: ``GAConfig(polish=...)``, default the two-finger polish
(``--polish pairs``): the default GAConfig's three-finger search (``triples``) costs ~20 ms
a warm frame; ``--polish triples`` runs the experiment with it. Warm frames use a tenth of
the stall limit (``track``'s default).

    python experiments/table1.py [--quick] [--seed 0] [--polish pairs]
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402

PAPER_TABLE1 = {"case1_s": [53, 75, 61, 67, 74, 73], "case2_s": [53, 37, 23, 31, 21, 24]}


def tracking(config, **changes):
    """Warm frames: ``config`` with the default tenth of its stall limit and the same polish
    (both cases run the same GA)."""
    return jg.TrackConfig(warm_polish=config.polish, **changes)


def run_batched(frames, config, warm, key, **changes):
    t0 = time.perf_counter()
    out = jg.track(frames, config, key, warm=warm, tracking=tracking(config, **changes))
    jax.block_until_ready(out)
    return out, time.perf_counter() - t0


def per_frame_times(frames, config, warm, key, n_sequences):
    """Wall time of each frame solved on its own call, carrying the previous grasp."""
    times = np.zeros((n_sequences, frames.points.shape[1]))
    for s in range(n_sequences):
        seq = jax.tree_util.tree_map(lambda x: x[s : s + 1], frames)
        carry = None
        for t in range(seq.points.shape[1]):
            chunk = jax.tree_util.tree_map(lambda x: x[:, t : t + 1], seq)
            t0 = time.perf_counter()
            out = jg.track(chunk, config, key, warm=warm, carry=carry, frame_offset=t, tracking=tracking(config))
            jax.block_until_ready(out)
            times[s, t] = time.perf_counter() - t0
            carry = out.carry
    return times


def summarize(cold, warm):
    g1 = np.asarray(cold.grasp.generations)
    g2 = np.asarray(warm.grasp.generations)
    f1 = np.asarray(cold.grasp.objective, np.float64)
    f2 = np.asarray(warm.grasp.objective, np.float64)
    later = np.s_[:, 1:]
    same_or_better = f2[later] >= f1[later] * (1 - 1e-6)
    same_contacts = np.all(np.asarray(cold.grasp.indices) == np.asarray(warm.grasp.indices), axis=-1)
    return {
        "median_generations_case1": float(np.median(g1[later])),
        "median_generations_case2": float(np.median(g2[later])),
        "generation_ratio": float(np.median(g2[later]) / np.median(g1[later])),
        "case2_same_or_better_fraction": float(same_or_better.mean()),
        "case2_strictly_worse_frames": int((~same_or_better).sum()),
        "case2_worse_median_gap": float(np.median(1 - f2[later][~same_or_better] / f1[later][~same_or_better]))
        if (~same_or_better).any() else 0.0,
        "same_contacts_fraction": float(same_contacts[later].mean()),
        "form_closure_case1": float(np.mean(np.asarray(cold.grasp.form_closure))),
        "form_closure_case2": float(np.mean(np.asarray(warm.grasp.form_closure))),
        "median_travel_mm_case1": float(np.median(np.asarray(cold.total_travel)[later])),
        "median_travel_mm_case2": float(np.median(np.asarray(warm.total_travel)[later])),
    }


def figures(suite, frames, cold, warm, times1, times2, out_dir: Path):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no figures")
        return []
    paths = []
    # bars: per-frame time and generations, Case I vs Case II (medians over sequences)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    t = np.arange(frames.points.shape[1])
    w = 0.4
    axes[0].bar(t - w / 2, np.median(times1, 0) * 1e3, w, label="Case I (cold)")
    axes[0].bar(t + w / 2, np.median(times2, 0) * 1e3, w, label="Case II (warm)")
    axes[0].set_xlabel("frame of the sequence")
    axes[0].set_ylabel("median wall time per frame (ms)")
    axes[0].legend()
    g1 = np.asarray(cold.grasp.generations)
    g2 = np.asarray(warm.grasp.generations)
    axes[1].bar(t - w / 2, np.median(g1, 0), w, label="Case I")
    axes[1].bar(t + w / 2, np.median(g2, 0), w, label="Case II")
    axes[1].set_xlabel("frame of the sequence")
    axes[1].set_ylabel("median generations")
    axes[1].legend()
    fig.suptitle("Table 1 over 200 synthetic shapes (20 sequences x 10 frames)")
    paths.append(_save(plt, fig, out_dir / "table1_bars.png"))
    # Figure 4: one sequence, frames a-f, contacts as filled circles with normals
    s = 0
    picks = np.linspace(0, frames.points.shape[1] - 1, 6).round().astype(int)
    fig, axes = plt.subplots(2, 3, figsize=(10, 7))
    for ax, t_i, letter in zip(axes.ravel(), picks, "abcdef"):
        pts = np.asarray(suite.sequences[s][t_i])
        closed = np.vstack([pts, pts[:1]])
        ax.plot(closed[:, 0], closed[:, 1], "k-", lw=1)
        cp = np.asarray(warm.grasp.points[s, t_i])
        nm = np.asarray(warm.grasp.normals[s, t_i])
        ax.plot(cp[:, 0], cp[:, 1], "o", ms=9, color="tab:red")
        ax.quiver(cp[:, 0], cp[:, 1], nm[:, 0], nm[:, 1], angles="xy", scale_units="xy", scale=0.12,
                  color="tab:blue", width=0.006)
        ax.set_aspect("equal")
        ax.set_title(f"({letter}) frame {t_i}: f = {float(warm.grasp.objective[s, t_i]):.0f}")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    paths.append(_save(plt, fig, out_dir / "table1_panel.png"))
    return paths


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="per-frame timing on 4 sequences only")
    ap.add_argument("--polish", default="pairs", choices=jg.ga.POLISHES,
                    help="the GA's polish in both cases (default pairs: the default GAConfig's "
                         "three-finger search costs ~20 ms a warm frame)")
    args = ap.parse_args(argv)

    suite = jg.synthetic_suite(args.seed)
    frames = suite.sequence_boundaries()
    config = jg.GAConfig(polish=args.polish)  # both cases: the same GA, warm frames per track's default
    key = jax.random.key(args.seed)
    n_seq = frames.points.shape[0]

    t_all = time.perf_counter()
    cold, t_cold_first = run_batched(frames, config, False, key)
    warm, t_warm_first = run_batched(frames, config, True, key)
    t_experiment = time.perf_counter() - t_all  # both cases, compile included
    _, t_cold = run_batched(frames, config, False, key)
    _, t_warm = run_batched(frames, config, True, key)

    timed = 4 if args.quick else n_seq
    times1 = per_frame_times(frames, config, False, key, timed)
    times2 = per_frame_times(frames, config, True, key, timed)
    # the first call of each case compiled: drop it from the medians
    t1, t2 = times1.copy(), times2.copy()
    t1[0, 0] = t2[0, 0] = np.nan

    summary = summarize(cold, warm)
    summary.update({
        "table1_experiment_s_compile_included": t_experiment,
        "batched_case1_s": t_cold,
        "batched_case2_s": t_warm,
        "batched_case1_first_call_s": t_cold_first,
        "batched_case2_first_call_s": t_warm_first,
        "per_frame_ms_case1_median": float(np.nanmedian(t1) * 1e3),
        "per_frame_ms_case2_median_warm_frames": float(np.nanmedian(t2[:, 1:]) * 1e3),
        "per_frame_sequences_timed": timed,
    })

    # mappings and the travel term
    arc, _ = run_batched(frames, config, True, key, mapping="arclength")
    s_arc = summarize(cold, arc)
    mapping_rows = [
        {"mapping": "position", **{k: summary[k] for k in ("median_generations_case2", "case2_same_or_better_fraction")},
         "mean_objective": float(np.mean(np.asarray(warm.grasp.objective)[:, 1:]))},
        {"mapping": "arclength", **{k: s_arc[k] for k in ("median_generations_case2", "case2_same_or_better_fraction")},
         "mean_objective": float(np.mean(np.asarray(arc.grasp.objective)[:, 1:]))},
    ]
    travel_rows = []
    base_obj = np.asarray(warm.grasp.objective, np.float64)[:, 1:]
    for weight in (0.0, 10.0, 50.0, 200.0, 1000.0):
        out, _ = run_batched(frames, config.replace(travel_weight=weight), True, key)
        obj = np.asarray(out.grasp.objective, np.float64)[:, 1:]
        travel_rows.append({
            "travel_weight": weight,
            "mean_travel_mm": float(np.mean(np.asarray(out.total_travel)[:, 1:])),
            "median_travel_mm": float(np.median(np.asarray(out.total_travel)[:, 1:])),
            "mean_objective_loss_pct": float(np.mean(1 - obj / base_obj) * 100),
            "form_closure": float(np.mean(np.asarray(out.grasp.form_closure))),
        })

    out_dir = _common.RESULTS
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "table1.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["sequence", "frame", "kind", "case1_ms", "case2_ms", "case1_generations", "case2_generations",
                    "case1_objective", "case2_objective", "same_contacts", "case2_travel_mm"])
        for s in range(n_seq):
            for t in range(frames.points.shape[1]):
                w.writerow([
                    s, t, suite.kinds[s],
                    f"{times1[s, t] * 1e3:.2f}" if s < timed else "",
                    f"{times2[s, t] * 1e3:.2f}" if s < timed else "",
                    int(cold.grasp.generations[s, t]), int(warm.grasp.generations[s, t]),
                    f"{float(cold.grasp.objective[s, t]):.3f}", f"{float(warm.grasp.objective[s, t]):.3f}",
                    bool(np.all(np.asarray(cold.grasp.indices[s, t]) == np.asarray(warm.grasp.indices[s, t]))),
                    f"{float(warm.total_travel[s, t]):.3f}",
                ])
    figs = figures(suite, frames, cold, warm, times1[:timed], times2[:timed], out_dir)

    print("Table 1 (synthetic suite, 200 shapes), beside the paper's (1.86 GHz laptop, Matlab):")
    _common.print_table([
        {"": "paper Case I (s/frame)", "value": f"{np.median(PAPER_TABLE1['case1_s'])} (53..75)"},
        {"": "paper Case II (s/frame)", "value": f"{np.median(PAPER_TABLE1['case2_s'])} (21..53)"},
        {"": "ours Case I (ms/frame, median)", "value": summary["per_frame_ms_case1_median"]},
        {"": "ours Case II (ms/frame, warm frames)", "value": summary["per_frame_ms_case2_median_warm_frames"]},
        {"": "generations Case I / Case II (median)",
         "value": f"{summary['median_generations_case1']:.0f} / {summary['median_generations_case2']:.0f}"},
        {"": "Case II same or better objective", "value": summary["case2_same_or_better_fraction"]},
        {"": "same contacts in both cases", "value": summary["same_contacts_fraction"]},
        {"": "whole experiment, compile included (s)", "value": summary["table1_experiment_s_compile_included"]},
        {"": "batched Case I / Case II after compile (s)", "value": f"{t_cold:.2f} / {t_warm:.2f}"},
    ], ["", "value"])
    print("\nMapping of the previous grasp onto the new boundary:")
    _common.print_table(mapping_rows)
    print("\nTravel term (Case II):")
    _common.print_table(travel_rows)
    print("\ntargets: Case II generations <= 0.5 x Case I:", "PASS" if summary["generation_ratio"] <= 0.5 else "FAIL",
          f"({summary['generation_ratio']:.2f});",
          "same or better on >= 95%:", "PASS" if summary["case2_same_or_better_fraction"] >= 0.95 else "FAIL", ";",
          "experiment <= 20 s:", "PASS" if t_experiment <= 20 else "FAIL", ";",
          "warm frame <= 10 ms:", "PASS" if summary["per_frame_ms_case2_median_warm_frames"] <= 10 else "FAIL")
    path = _common.write_json("table1.json", {
        "config": config.__dict__, "seed": args.seed, "summary": summary, "mappings": mapping_rows,
        "travel": travel_rows, "paper": PAPER_TABLE1, "figures": [str(p) for p in figs],
    })
    print(f"\nwrote {path}, {out_dir / 'table1.csv'}", *(str(p) for p in figs))


if __name__ == "__main__":
    main()
