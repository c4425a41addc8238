"""The warm-frame policy: how much patience and which polish a warm-started frame gets.

A frame after the first starts from the previous frame's grasp (the paper's Case II), so
its GA needs less patience than a cold one. ``TrackConfig`` is the project's one policy
(``track`` and ``jaxgrasp track`` both use it); this experiment measures the candidates:
the warm stall limit as a fraction of the cold one (a tenth or a quarter) and the warm
polish (the single-finger or the pair polish), against the proven optimum of every frame
(``exhaustive``), on

* the 200 synthetic shapes tracked as 20 sequences of 10 frames (``track``), and
* the demo's 90 rendered 100x100 camera frames, through the vision front end, as one
  sequence (what ``jaxgrasp track`` runs), timed per frame after compile.

For each cold config (``GAConfig()``, ``GAConfig.paper()``) and policy it prints the warm
frames' generations, their objective as a fraction of the optimum (median, 5th percentile,
share within 0.1%), form closure, and milliseconds a frame, and writes
results/warm_policy.json.

    python experiments/warm_policy.py [--quick]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import render, vision  # noqa: E402


def policies(config: jg.GAConfig) -> dict:
    """The candidate policies for cold config ``config``."""
    polishes = ("single", "pairs") if config.polish != "none" else ("none",)
    out = {}
    for divisor in (10, 4):
        for polish in polishes:
            stall = max(1, config.stall_generations // divisor)
            out[f"stall/{divisor}, {polish}"] = jg.TrackConfig(warm_stall_generations=stall, warm_polish=polish)
    return out


def optima(frames: jg.Boundary) -> np.ndarray:
    """The proven optimum's objective of every frame of (S, T) frames."""
    s, t = frames.points.shape[:2]
    flat = jax.tree_util.tree_map(lambda x: x.reshape((s * t,) + x.shape[2:]), frames)
    return np.array([jg.exhaustive(flat.select(i)).objective for i in range(s * t)]).reshape(s, t)


def demo_frames(n: int) -> jg.Boundary:
    """The demo's rendered camera frames through the vision front end, as one sequence."""
    fbs = vision.boundaries_from_frames(render.render_demo_frames(n))
    assert all(fb.ok for fb in fbs), [fb.reason for fb in fbs if not fb.ok]
    return jg.pad_boundaries([fb.boundary for fb in fbs], shape=(1, n))


def measure(frames, best, config, tracking, key, repeats: int) -> dict:
    jax.block_until_ready(jg.track(frames, config, key, tracking=tracking))  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(jg.track(frames, config, key, tracking=tracking))
        times.append(time.perf_counter() - t0)
    g = out.grasp
    obj = np.asarray(g.objective)[:, 1:]
    ratio = obj / best[:, 1:]
    n_frames = frames.points.shape[0] * frames.points.shape[1]
    return dict(
        warm_generations_median=float(np.median(np.asarray(g.generations)[:, 1:])),
        ratio_median=float(np.median(ratio)), ratio_p5=float(np.percentile(ratio, 5)),
        within_0p1pct=float(np.mean(ratio >= 1 - 1e-3)),
        form_closure=float(np.mean(np.asarray(g.form_closure)[:, 1:])),
        ms_per_frame=1e3 * float(np.median(times)) / n_frames,
        ms_per_step=1e3 * float(np.median(times)) / frames.points.shape[1],
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="6 sequences, 30 demo frames, one repeat")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    suite = jg.synthetic_suite(args.seed, n_sequences=6 if args.quick else 20)
    inputs = {"synthetic suite": suite.sequence_boundaries(), "demo video": demo_frames(30 if args.quick else 90)}
    best = {name: optima(frames) for name, frames in inputs.items()}
    rows = []
    key = jax.random.key(args.seed)
    for cold_name, config in (("default", jg.GAConfig()), ("paper", jg.GAConfig.paper())):
        for policy, tracking in policies(config).items():
            for name, frames in inputs.items():
                r = measure(frames, best[name], config, tracking, key, 1 if args.quick else 3)
                rows.append(dict(config=cold_name, policy=policy, input=name, **r))
                print(f"{cold_name:8} {policy:18} {name:16} gens {r['warm_generations_median']:6.0f}  "
                      f"ratio median {r['ratio_median']:.4f} p5 {r['ratio_p5']:.4f}  "
                      f"within 0.1% {100 * r['within_0p1pct']:5.1f}%  {r['ms_per_frame']:6.2f} ms/frame",
                      flush=True)
    print()
    _common.print_table(rows)
    path = _common.write_json("warm_policy.json", dict(seed=args.seed, quick=args.quick, rows=rows))
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
