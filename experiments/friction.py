"""What friction buys: the share of frames with a feasible grasp and the best grasp quality for
k = 2, 3 and 4 fingers and mu in {0, 0.1, 0.2, 0.3, 0.5, 1.0} (issue 27, item 4).

Each frame's best grasp is a proven optimum (``jg.GraspProblem`` of the k and mu, the
Ferrari-Canny L1 quality eps_1, graspable points, no separation, the exact closure test):

* k = 2, 3, 4, mu > 0: ``jg.friction_optimum`` (branch and bound over every pair, triple or
  quadruple);
* k = 4, mu = 0: ``jg.exhaustive`` with ``objective="epsilon"`` (every quadruple);
* k = 2, 3, mu = 0: no planar grasp exists (form closure needs four frictionless contacts).

(``--four-bound``: the k = 4, mu > 0 cells as the lower bound they were before the
four-finger proof: the better of the frictionless optimum's grasp with its eps_1 under
friction and the three-finger optimum at the same mu.)

Beside feasibility, whether each frame's best grasp survives the camera's error: its
``jg.friction_margin`` at the default tolerances of four frictionless fingers (normals off
by 3 degrees, contacts slid by 0.5 mm; mu exact) is > 0. That is the eps_1-optimal grasp's
margin, not the best robust grasp's: a lower bound on the share of frames with a robust one.

Sources: ``synthetic`` (the paper's 200 shapes, 1 mm a point) and ``real`` (real silhouettes
of ``../shared/data`` as 100x100 camera frames, ``experiments/real_silhouettes.py``'s
frames: MPEG-7, Kimia, DAVIS and CTC masks; boundaries by the default vision model, so the
points at the frame's border are not graspable). Prints a table, writes
``results/friction.json`` and the figure ``docs/figures/friction.png``.

    python experiments/friction.py            # 200 shapes, 12 frames of each real source
    python experiments/friction.py --quick    # 20 shapes, 3 frames a source
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402

FINGERS = (2, 3, 4)
MUS = (0.0, 0.1, 0.2, 0.3, 0.5, 1.0)
REAL_SOURCES = ("mpeg7", "kimia", "davis", "ctc")
REPO = Path(__file__).resolve().parents[1]
FIGURE = REPO / "docs" / "figures" / "friction.png"


def synthetic_boundaries(quick: bool) -> list[tuple[str, jg.Boundary]]:
    shapes = jg.synthetic_suite(0).shapes()
    ids = range(0, len(shapes), 10) if quick else range(len(shapes))
    return [(f"shape {i}", jg.Boundary.from_points(shapes[i])) for i in ids]


def real_boundaries(per_source: int) -> tuple[list[tuple[str, jg.Boundary]], dict]:
    """The boundaries of the real silhouettes' 100x100 frames (those the vision front end
    gives one for), and how many frames each source had."""
    import real_silhouettes as RS

    from jaxgrasp import vision

    out, counts = [], {}
    for source in REAL_SOURCES:
        try:
            cs = RS.cases(source, 100, per_source)
        except (OSError, ValueError) as err:  # the shared data not here
            print(f"{source}: skipped ({err})", file=sys.stderr)
            continue
        fbs = [vision.frame_boundary(c.frame) for c in cs]
        counts[source] = {"frames": len(cs), "boundaries": sum(fb.ok for fb in fbs)}
        out += [(f"{source} {c.name}", fb.boundary) for c, fb in zip(cs, fbs) if fb.ok]
    return out, counts


ANGLE_DEG, SLIDE_MM = jg.GraspProblem().normal_tolerance_deg, jg.GraspProblem().slide_tolerance_mm


def best_grasps(b: jg.Boundary, four_bound: bool = False) -> dict:
    """(k, mu) -> (feasible, eps_1, exact, survives): each frame's proven best (exact False:
    the k = 4, mu > 0 lower bound of ``four_bound``) and whether its robust margin is positive."""
    out = {}

    def survives(feasible, indices, mu) -> bool:
        return feasible and float(jg.friction_margin(b, np.asarray(indices, np.int32), mu, ANGLE_DEG, SLIDE_MM)) > 0

    frictionless = jg.exhaustive(b, jg.GraspProblem.paper().replace(objective="epsilon"), count=False)
    idx = np.asarray(frictionless.indices, np.int32)
    for mu in MUS:
        if mu == 0:
            out[(4, mu)] = (bool(frictionless.feasible), float(frictionless.epsilon) if frictionless.feasible else 0.0,
                            True, survives(bool(frictionless.feasible), idx, 0.0))
            for k in (2, 3):
                out[(k, mu)] = (False, 0.0, True, False)  # no planar grasp: form closure needs four
            continue
        for k in (2, 3) if four_bound else (2, 3, 4):
            r = jg.friction_optimum(b, jg.GraspProblem(fingers=k, friction=mu))
            out[(k, mu)] = (bool(r.feasible), float(r.epsilon), True, survives(bool(r.feasible), r.indices, mu))
        if not four_bound:
            continue
        three = out[(3, mu)]
        four = ((True, float(jg.ferrari_canny_l1(b, idx, mu)), False, survives(True, idx, mu))
                if frictionless.feasible else (False, 0.0, False, False))
        out[(4, mu)] = (four[0] or three[0], max(four[1], three[1]), False, four[3] or three[3])
    return out


def rows_of(per_frame: list[dict], source: str) -> list[dict]:
    rows = []
    for k in FINGERS:
        for mu in MUS:
            cells = [f[(k, mu)] for f in per_frame]
            feasible = [c for c in cells if c[0]]
            rows.append({"source": source, "k": k, "mu": mu, "frames": len(cells),
                         "feasible_share": len(feasible) / len(cells) if cells else None,
                         "survives_share": sum(c[3] for c in cells) / len(cells) if cells else None,
                         "eps_median_feasible": float(np.median([c[1] for c in feasible])) if feasible else None,
                         "eps_median_all": float(np.median([c[1] for c in cells])) if cells else None,
                         "proven": all(c[2] for c in cells)})
    return rows


def figure(rows: list[dict], path: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed (pip install 'jaxgrasp[plot]'): no figure", file=sys.stderr)
        return None
    sources = list(dict.fromkeys(r["source"] for r in rows))
    fig, axes = plt.subplots(3, len(sources), figsize=(5.2 * len(sources), 10.2), squeeze=False)
    for j, source in enumerate(sources):
        for k, color in zip(FINGERS, ("tab:blue", "tab:orange", "tab:green")):
            rs = [r for r in rows if r["source"] == source and r["k"] == k]
            mus = [r["mu"] for r in rs]
            style = dict(color=color, marker="o")
            exact = [r["proven"] for r in rs]
            label = f"k = {k}" + ("" if all(exact) else " (mu > 0, dashed: lower bound)")
            for row, field, scale in ((0, "feasible_share", 100), (1, "survives_share", 100), (2, "eps_median_all", 1)):
                ys = [scale * r[field] for r in rs]
                axes[row, j].plot(mus, ys, label=label, linestyle="-" if all(exact) else "--", **style)
                if not all(exact):  # the proven points (mu = 0) drawn filled on the dashed line
                    axes[row, j].plot([m for m, e in zip(mus, exact) if e], [y for y, e in zip(ys, exact) if e],
                                      linestyle="none", markersize=9, **style)
        frames = rs[0]["frames"] if rs else 0
        axes[0, j].set_title(f"{source}: {frames} frames")
        axes[0, j].set_ylabel("frames with a feasible grasp (%)")
        axes[1, j].set_ylabel(f"best grasp survives {ANGLE_DEG:g} deg / {SLIDE_MM:g} mm (%)")
        axes[2, j].set_ylabel("median best eps_1 (0: none)")
        for ax in axes[:, j]:
            ax.set_xlabel("friction coefficient mu")
            ax.grid(alpha=0.3)
        axes[0, j].set_ylim(-3, 103)
        axes[1, j].set_ylim(-3, 103)
        axes[0, j].legend(fontsize=8, loc="lower right")
    fig.suptitle("What friction buys: the proven best grasp of k fingers (Ferrari-Canny L1), exact closure")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return "unknown"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 synthetic shapes, 3 frames of each real source")
    ap.add_argument("--real", type=int, default=12, help="frames of each real source (default 12)")
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--four-bound", action="store_true",
                    help="k = 4, mu > 0 as the lower bound of before the four-finger proof (faster)")
    args = ap.parse_args(argv)
    load_before = uptime()
    sets = {"synthetic": synthetic_boundaries(args.quick)}
    real, counts = real_boundaries(3 if args.quick else args.real)
    if real:
        sets["real, 100x100"] = real
    rows, seconds, per_frame_out = [], {}, {}
    for source, items in sets.items():
        t0 = time.perf_counter()
        per_frame = []
        for name, b in items:
            per_frame.append(best_grasps(b, args.four_bound))
        seconds[source] = time.perf_counter() - t0
        rows += rows_of(per_frame, source)
        per_frame_out[source] = [{"name": name, "points": int(b.count),
                                  "best": {f"k{k}/mu{mu}": list(v) for (k, mu), v in f.items()}}
                                 for (name, b), f in zip(items, per_frame)]
        print(f"{source}: {len(items)} frames in {seconds[source]:.1f} s (compiles included)", file=sys.stderr,
              flush=True)
    _common.print_table([{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()} for r in rows])
    path = None if args.no_figure else figure(rows, FIGURE)
    out = _common.write_json("friction_quick.json" if args.quick else "friction.json",
                             {"command": " ".join(["python experiments/friction.py",
                                                   *(sys.argv[1:] if argv is None else argv)]),
                              "load_before": load_before, "load_after": uptime(), "real_counts": counts,
                              "seconds": seconds, "rows": rows, "per_frame": per_frame_out,
                              "figure": None if path is None else str(path.relative_to(REPO))})
    print(f"wrote {out}" + ("" if path is None else f" and {path}"))


if __name__ == "__main__":
    jax.config.update("jax_platforms", "cpu")
    main()
