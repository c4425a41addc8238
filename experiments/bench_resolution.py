"""The cost of the resolution test (issue 24): one default frame and the vision front end.

On 25 frames of the demo's blob (``render.render_demo_frames``) and 25 of the DAVIS swan
(``real_silhouettes.cases("davis", 100)``), both 100x100: the median milliseconds of
``vision.frame_boundary`` per frame, and of ``jg.solve_batch`` of one frame (bucket 320,
``jg.GAConfig()``) after its compile. Run it alternately with ``JAXGRASP_CHECKOUT=<an
older checkout>`` to compare (the swan needs ../shared/data).

    python experiments/bench_resolution.py [--frames 25]
    -> a table, results/bench_resolution.json
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

checkout = _common.use_checkout()
import jax  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import render, vision  # noqa: E402


def frames_of(name: str, n: int) -> list[np.ndarray]:
    if name == "demo":
        return list(render.render_demo_frames(n))
    import real_silhouettes as rs

    return [c.frame for c in rs.cases("davis", 100) if c.sequence == "blackswan"][:n]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=25)
    args = ap.parse_args(argv)
    rows = []
    for name in ("demo", "swan"):
        frames = frames_of(name, args.frames)
        for f in frames[:3]:
            vision.frame_boundary(f)
        vis, fbs = [], []
        for f in frames:
            t0 = time.perf_counter()
            fbs.append(vision.frame_boundary(f))
            vis.append(time.perf_counter() - t0)
        batches = [jg.pad_boundaries([fb.boundary], bucket=320) for fb in fbs if fb.ok]
        jax.block_until_ready(jg.solve_batch(batches[0], jg.GAConfig(), jax.random.key(0)))
        ga = []
        for b in batches:
            t0 = time.perf_counter()
            jax.block_until_ready(jg.solve_batch(b, jg.GAConfig(), jax.random.key(0)))
            ga.append(time.perf_counter() - t0)
        rows.append(dict(frames=name, n=len(frames), vision_ms=1e3 * float(np.median(vis)),
                         frame_ms=1e3 * float(np.median(ga)), package=checkout or "this checkout"))
    _common.print_table(rows)
    print(f"wrote {_common.write_json('bench_resolution.json', dict(rows=rows, machine=_common.machine()))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
