"""Robust-closure proofs: time and answers of ``exhaustive`` on frames with and without a
feasible grasp, with and without counts.

Frames: the demo render (120 frames of 100x100 through the vision front end; frames 100 on
have no grasp in robust closure at the default tolerance), the first shape of four synthetic
sequences and two CTC U373 cell masks (when ../shared/data is there). Settings: the
default robust closure (3 degrees, 0.5 mm), a wide one (20 degrees, 1 mm: nothing is
feasible; on the demo frames) and the paper's exact closure; ``count=False`` (what
certified tracking runs) with top_k 1 and 3, and ``count=True`` on the demo frames. Each case is timed as the
median of ``--repeats`` calls after a compiling one.

Answers (indices, objective bits, top lists, counts) go to the JSON, so that two checkouts
can be compared: run it in each and ``--compare A.json B.json`` prints the cases whose
answers differ and the time ratios per setting (docs/performance.md, "Certified tracking").

    python experiments/bench_robust_proofs.py [--repeats 3] [--out results/bench_robust_proofs.json]
    python experiments/bench_robust_proofs.py --compare OLD.json NEW.json
    python experiments/bench_robust_proofs.py --tiles   # certified.exact_tile's choice
    python experiments/bench_robust_proofs.py --tracking [--out F]  # proofs a second, per bucket and tile

``--tracking``: ``certified.track_exact`` (default robust config, warm) of the demo's 300
frames and of 60 CTC cell masks (180-256 points) on buckets of 192-384 points and tiles 8
and 16: frames over the sum of each frame's fastest proof of three rounds, the median
proof, the answers' digest. With ``JAXGRASP_CHECKOUT=DIR`` the package is imported from
another checkout (``_common.use_checkout``): run both, interleaved, to compare commits.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

_common.use_checkout()

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import datasets, render, vision  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SETTINGS = {"robust": {"normal_tolerance_deg": 3.0, "slide_tolerance_mm": 0.5},
            "robust_wide": {"normal_tolerance_deg": 20.0, "slide_tolerance_mm": 1.0},
            "paper": {}}


def frames() -> dict[str, jg.Boundary]:
    fbs = vision.boundaries_from_frames(render.render_demo_frames(120))
    out = {f"demo{i}": fbs[i].boundary for i in (0, 30, 60, 100, 104, 110, 119)}
    suite = jg.synthetic_suite(0, n_sequences=20).sequence_boundaries()
    out.update({f"synthetic{i}": suite.select((i, 0)) for i in range(0, 20, 5)})
    cell = DATA / "ctc-u373" / "masks_02_ST_cell3_crop128"
    if cell.exists():
        res = [r for r in datasets.mask_boundaries(cell, object="dark") if r.ok]
        out.update({f"ctc{i}": res[i].boundary for i in (0, 50)})
    return out


def cases(name: str):
    """(setting, count, top_k) of a frame: the wide tolerance (seconds a proof before the
    bounds of exact.robust) on the demo frames only."""
    demo = name.startswith("demo")
    for setting in SETTINGS:
        if setting == "robust_wide" and not demo:
            continue
        for top_k in (1, 3) if setting != "robust_wide" else (1,):
            yield setting, False, top_k
        if demo and setting != "robust_wide":
            yield setting, True, 1


def run(repeats: int) -> dict:
    rows = []
    for name, b in frames().items():
        for setting, count, top_k in cases(name):
            def call(b=b, count=count, top_k=top_k, setting=setting):
                return jg.exhaustive(b, count=count, top_k=top_k, **SETTINGS[setting])

            r = call()  # compiles (once per bucket and setting)
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                call()
                times.append(time.perf_counter() - t0)
            rows.append({"frame": name, "setting": setting, "count": count, "top_k": top_k,
                         "ms": 1e3 * statistics.median(times), "feasible": bool(r.feasible),
                         "answer": {"indices": r.indices.tolist(), "objective": float(r.objective).hex(),
                                    "top": r.top_indices.tolist(), "top_fitness": [float(x).hex() for x in r.top_fitness],
                                    "n_feasible": -1 if r.n_feasible is None else int(r.n_feasible)}})
            print(f"{name:12s} {setting:12s} count={count!s:5s} top_k={top_k}  {rows[-1]['ms']:9.1f} ms  "
                  f"{'feasible' if r.feasible else 'no feasible grasp'}", flush=True)
    return {"rows": rows, "repeats": repeats, "machine": _common.machine()}


def tiles(rounds: int = 2) -> dict:
    """``certified.track_exact`` of the demo's 90 frames (default robust config, warm) on
    buckets of 192 and 256 points with each tile: the median proof of the best round."""
    from jaxgrasp import certified

    fbs = vision.boundaries_from_frames(render.render_demo_frames(90))
    out = {}
    for bucket in (192, 256):
        seq = jg.pad_boundaries([fb.boundary for fb in fbs], shape=(1, len(fbs)), bucket=bucket)
        for tile in (8, 10, 12, 16):
            best = np.inf
            for _ in range(rounds + 1):  # the first compiles
                certs = [c for row in certified.track_exact(seq, jg.GAConfig(), tile=tile)[1] for c in row]
                best = min(best, 1e3 * float(np.median([c.seconds for c in certs])))
            out[f"{bucket}/{tile}"] = best
            print(f"bucket {bucket} tile {tile:2d}: median proof {best:.1f} ms", flush=True)
    return out


def tracking(rounds: int = 3) -> list[dict]:
    """``certified.track_exact`` of the demo's and a CTC cell's frames per bucket and tile
    (``--tracking`` in the module docstring)."""
    import hashlib

    from jaxgrasp import certified

    seqs = {"demo": [fb.boundary for fb in vision.boundaries_from_frames(render.render_demo_frames(300)) if fb.ok]}
    cell = DATA / "ctc-u373" / "masks_02_ST_cell3_crop128"
    if cell.exists():
        res = [r for r in datasets.mask_boundaries(cell, object="dark") if r.ok]
        seqs["ctc"] = [r.boundary for r in res if int(r.boundary.count) <= 256][:60]
    rows = []
    for name, bs in seqs.items():
        for bucket in (192, 256, 320, 384):
            if max(int(b.count) for b in bs) > bucket:
                continue
            seq = jg.pad_boundaries(bs, shape=(1, len(bs)), bucket=bucket)
            for tile in (8, 16):
                certified.track_exact(seq, jg.GAConfig(), tile=tile)  # compiles
                times = []
                for _ in range(rounds):
                    out, certs = certified.track_exact(seq, jg.GAConfig(), tile=tile)
                    times.append([c.seconds for c in certs[0]])
                best = np.min(np.array(times), axis=0)
                digest = hashlib.sha256(np.asarray(out.grasp.indices).tobytes()
                                        + np.asarray(out.grasp.objective, np.float32).tobytes()).hexdigest()[:16]
                rows.append({"sequence": name, "bucket": bucket, "tile": tile, "frames": len(bs),
                             "proofs_per_second": len(bs) / float(best.sum()),
                             "median_ms": 1e3 * float(np.median(best)), "answers": digest})
                print(f"{name:5s} bucket {bucket} tile {tile:2d}: {rows[-1]['proofs_per_second']:6.1f} proofs/s, "
                      f"median {rows[-1]['median_ms']:5.2f} ms, answers {digest}", flush=True)
    return rows


def compare(old_path: Path, new_path: Path) -> None:
    old, new = (json.loads(Path(p).read_text())["rows"] for p in (old_path, new_path))
    def key(r):
        return r["frame"], r["setting"], r["count"], r["top_k"]

    old_by = {key(r): r for r in old}
    pairs = [(old_by[key(r)], r) for r in new if key(r) in old_by]
    differ = [key(n) for o, n in pairs if o["answer"] != n["answer"]]
    print(f"{len(pairs)} cases, answers differ in {len(differ)}: {differ}")
    print("| setting | count | feasible | cases | old ms (median) | new ms (median) | new / old (median) |")
    print("|---|---|---|---|---|---|---|")
    groups: dict = {}
    for o, n in pairs:
        groups.setdefault((n["setting"], n["count"], n["feasible"]), []).append((o["ms"], n["ms"]))
    for (setting, count, feasible), ts in sorted(groups.items()):
        o, n = np.array(ts).T
        print(f"| {setting} | {count} | {feasible} | {len(ts)} | {np.median(o):.1f} | {np.median(n):.1f} | "
              f"{np.median(n / o):.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="default results/bench_robust_proofs.json")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("OLD", "NEW"))
    ap.add_argument("--tiles", action="store_true", help="only the tile comparison of certified tracking")
    ap.add_argument("--tracking", action="store_true", help="proofs a second of certified tracking per bucket and tile")
    args = ap.parse_args()

    def save(result: dict, name: str) -> None:
        """To ``--out`` if given, else results/``name``."""
        if args.out is None:
            path = _common.write_json(name, result)
        else:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(result, indent=1))
            path = args.out
        print(f"wrote {path}")

    if args.tracking:
        save({"rows": tracking(), "checkout": _common.use_checkout(), "machine": _common.machine()},
             "bench_robust_tracking.json")
        return
    if args.compare:
        compare(*args.compare)
        return
    if args.tiles:
        print(f"wrote {_common.write_json('bench_robust_tiles.json', {'median_proof_ms': tiles()})}")
        return
    save(run(args.repeats), "bench_robust_proofs.json")


if __name__ == "__main__":
    main()
