"""The GA against the exhaustive optimum on the 200 synthetic shapes.

For each variant (encoding x selection x polish, the paper's own configuration included)
and several seeds: the fraction of shapes whose GA objective is within 0.1% and within 1%
of the global optimum (``jaxgrasp.exhaustive``). Also what ``min_separation_mm`` changes in
the chosen grasps. Prints tables, writes results/optimality.json and figures
results/optimality_convergence.png, results/optimality_gaps.png,
results/optimality_min_separation.png.

    python experiments/optimality.py [--spacing 1.0] [--seeds 3] [--quick]
"""
from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402

EXACT = dict(normal_tolerance_deg=0.0, slide_tolerance_mm=0.0)
VARIANTS = {
    "default (positions, feasible, triples polish, robust margin)": jg.GAConfig(),
    "default without the robust margin": jg.GAConfig(**EXACT),
    "default, epsilon objective": jg.GAConfig(objective="epsilon"),
    "default with pairs polish": jg.GAConfig(polish="pairs"),
    "default without polish": jg.GAConfig(polish="none"),
    "default with single-finger polish": jg.GAConfig(polish="single"),
    "default without moment sampling (uniform genes)": jg.GAConfig(gene_sampling="uniform"),
    "paper: positions, GA.M roulette (-1e20), no polish": jg.GAConfig.paper(),
    "paper selection + pairs polish": jg.GAConfig.paper().replace(polish="pairs"),
    "bitstring, feasible, pairs polish": jg.GAConfig(encoding="bitstring", polish="pairs"),
    "bitstring, feasible, no polish": jg.GAConfig(encoding="bitstring", polish="none"),
    "paper literal: bitstring, GA.M roulette, no polish": jg.GAConfig.paper().replace(encoding="bitstring"),
}


def optima(bs, min_sep=0.0, objective="paper", normal_tolerance_deg=0.0, slide_tolerance_mm=0.0):
    """The proven optimum of every shape (the objective, or epsilon), under the same
    constraints as the GA's."""
    vals, idx, secs, within = [], [], [], []
    for i in range(bs.points.shape[0]):
        r = jg.exhaustive(bs.select(i), objective, min_separation_mm=min_sep, normal_tolerance_deg=normal_tolerance_deg,
                          slide_tolerance_mm=slide_tolerance_mm)
        vals.append(float(r.epsilon if objective == "epsilon" else r.objective))
        idx.append(np.asarray(r.indices))
        secs.append(float(r.seconds))
        within.append(int(r.n_within_1pct))
    return np.array(vals), np.array(idx), np.array(secs), np.array(within)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=1.0, help="boundary sampling (mm)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer variants and one seed")
    ap.add_argument("--bitstring-shapes", type=int, default=20,
                    help="bit-string variants run on the first N shapes only (a generation of a "
                         "batch costs ~20x more than with positions)")
    args = ap.parse_args(argv)

    suite = jg.synthetic_suite(0, spacing_mm=args.spacing)
    bs = suite.boundaries()
    counts = np.asarray(bs.count)
    t0 = time.perf_counter()
    opt, opt_idx, opt_secs, within1 = optima(bs)
    t_exh = time.perf_counter() - t0
    references = {}

    def reference(cfg):
        """The optimum the GA of ``cfg`` is measured against: the same objective and margin."""
        key = (cfg.objective, cfg.min_separation_mm, cfg.normal_tolerance_deg, cfg.slide_tolerance_mm)
        if key not in references:
            references[key] = optima(bs, *key)[0]
        return references[key]
    print(f"exhaustive optimum of {len(opt)} shapes ({counts.min()}..{counts.max()} points): {t_exh:.1f} s, "
          f"median {np.median(opt_secs):.2f} s per shape; quadruples within 1% of the optimum: "
          f"median {np.median(within1):.0f} (min {within1.min()}, max {within1.max()})")

    variants = dict(list(VARIANTS.items())[:4]) if args.quick else VARIANTS
    seeds = 1 if args.quick else args.seeds
    rows, gaps, histories = [], {}, {}
    for name, cfg in variants.items():
        fr01, fr1, gens, secs = [], [], [], []
        n_shapes = args.bitstring_shapes if cfg.encoding == "bitstring" else len(opt)
        sub = bs if n_shapes >= len(opt) else jax.tree_util.tree_map(lambda x: x[:n_shapes], bs)
        for s in range(seeds):
            t = time.perf_counter()
            r = jg.solve_batch(sub, cfg, jax.random.key(s), history=(s == 0))
            jax.block_until_ready(r)
            secs.append(time.perf_counter() - t)
            f = np.asarray(r.epsilon if cfg.objective == "epsilon" else r.objective, np.float64)
            o = reference(cfg)[:n_shapes]
            ok = o > 0  # (shapes with a feasible grasp)
            ratio = np.where(ok, f / np.where(ok, o, 1), 0)
            fr01.append(np.mean(ratio[ok] >= 1 - 1e-3))  # over the shapes that have a feasible grasp
            fr1.append(np.mean(ratio[ok] >= 1 - 1e-2))
            gens.append(np.median(np.asarray(r.generations)))
            if s == 0 and n_shapes == len(opt):
                gaps[name] = (1 - ratio) * 100
                histories[name] = np.asarray(r.history)
            if np.any(f > o * (1 + 1e-6) + 1e-3):
                print(f"  !! {name}: GA above the exhaustive optimum on {int(np.sum(f > o * (1 + 1e-6)))} shapes")
        rows.append({"variant": name, "shapes": n_shapes, "feasible_optima": int(np.sum(reference(cfg)[:n_shapes] > 0)),
                     "within_0.1%": float(np.mean(fr01)), "min_within_0.1%": float(np.min(fr01)),
                     "within_1%": float(np.mean(fr1)), "median_generations": float(np.median(gens)),
                     "batch_s (first seed incl. compile)": secs[0], "batch_s (median)": float(np.median(secs))})
        print(rows[-1], flush=True)
    _common.print_table(rows)

    # min separation: what it changes in the chosen grasps
    sep_rows = []
    sep_examples = {}
    for sep in (0.0, 5.0, 10.0, 20.0):
        r = jg.solve_batch(bs, jg.GAConfig(min_separation_mm=sep), jax.random.key(0))
        p = np.asarray(r.points)
        d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
        iu = np.triu_indices(4, 1)
        min_d = d[:, iu[0], iu[1]].min(axis=1)
        f = np.asarray(r.objective, np.float64)
        sep_rows.append({"min_separation_mm": sep, "median_closest_pair_mm": float(np.median(min_d)),
                         "shapes_with_pair_closer_than_5mm": int(np.sum(min_d < 5)),
                         "median_objective": float(np.median(f)), "median_epsilon": float(np.median(r.epsilon)),
                         "feasible": float(np.mean(np.asarray(r.violations) == 0))})
        sep_examples[sep] = (r, min_d)
    print("\nmin_separation_mm:")
    _common.print_table(sep_rows)

    figs = []
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        for name, h in histories.items():
            ok = opt > 0
            h = np.where(np.isfinite(h) & (h > 0), h, np.nan) / opt[:, None]
            h = np.where(ok[:, None], h, np.nan)
            h = np.where(np.isnan(h), np.nan, h)
            with np.errstate(all="ignore"), warnings.catch_warnings():  # generations no frame reached
                warnings.simplefilter("ignore", RuntimeWarning)
                ax.plot(np.nanmedian(h, axis=0)[:3000], label=name, lw=1)
        ax.set_xlabel("generation")
        ax.set_ylabel("best so far / optimum (median over shapes)")
        ax.set_ylim(0.5, 1.01)
        ax.legend(fontsize=6)
        fig.tight_layout()
        figs.append(_common.RESULTS / "optimality_convergence.png")
        fig.savefig(figs[-1], dpi=110)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(7, 4))
        bins = np.concatenate([[-0.001, 0.1], np.logspace(0, 2, 12)])
        for name, g in gaps.items():
            ax.hist(np.clip(g, 0, 100), bins=bins, histtype="step", label=name)
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlabel("optimality gap (%)")
        ax.set_ylabel("shapes")
        ax.legend(fontsize=6)
        fig.tight_layout()
        figs.append(_common.RESULTS / "optimality_gaps.png")
        fig.savefig(figs[-1], dpi=110)
        plt.close(fig)

        # min separation figure: one shape, grasps at 0, 10, 20 mm
        shape = int(np.argmin(sep_examples[0.0][1]))  # the shape whose fingers were closest
        fig, axes = plt.subplots(1, 3, figsize=(11, 3.8))
        pts = suite.shapes()[shape]
        for ax, sep in zip(axes, (0.0, 10.0, 20.0)):
            r = sep_examples[sep][0]
            closed = np.vstack([pts, pts[:1]])
            ax.plot(closed[:, 0], closed[:, 1], "k-", lw=1)
            cp, nm = np.asarray(r.points[shape]), np.asarray(r.normals[shape])
            ax.plot(cp[:, 0], cp[:, 1], "o", ms=8, color="tab:red")
            ax.quiver(cp[:, 0], cp[:, 1], nm[:, 0], nm[:, 1], angles="xy", scale_units="xy", scale=0.12,
                      color="tab:blue", width=0.006)
            ax.set_aspect("equal")
            ax.set_title(f"min separation {sep:g} mm: f = {float(r.objective[shape]):.0f}", fontsize=9)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
        fig.tight_layout()
        figs.append(_common.RESULTS / "optimality_min_separation.png")
        fig.savefig(figs[-1], dpi=110)
        plt.close(fig)
    except ImportError:
        print("matplotlib missing: no figures")

    path = _common.write_json("optimality.json", {
        "spacing_mm": args.spacing, "points": [int(counts.min()), int(counts.max())],
        "exhaustive_seconds_total": t_exh, "exhaustive_seconds_median": float(np.median(opt_secs)),
        "within_1pct_quadruples": {"median": float(np.median(within1)), "min": int(within1.min()),
                                   "max": int(within1.max())},
        "variants": rows, "seeds": seeds, "min_separation": sep_rows, "figures": [str(f) for f in figs],
    })
    print(f"wrote {path}", *map(str, figs))


if __name__ == "__main__":
    main()
