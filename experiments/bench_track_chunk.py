"""One tracking chunk after its compile: milliseconds a frame of ``jg.track``.

The demo's frames (``render.render_demo_frames``: 100x100, the slowly deforming blob) as
one (1, T) chunk on one bucket, the default config; the program compiled by a first call,
then ``--repeats`` calls timed (each call's host-side checks and its transfer included).
Each chunk starts without a carried grasp, so its frame 0 is solved cold; in frames 0-63
no warm frame is left infeasible, while frames 64-127 come to the near-disc frames, where
warm frames are left infeasible and solved again cold (the table counts the retries and
the generations: compare checkouts at equal counts). Run it for two checkouts alternately
(``JAXGRASP_CHECKOUT``) to compare a change of the tracking program at the same work.

    python experiments/bench_track_chunk.py                        # frames 0-63 and 64-127
    python experiments/bench_track_chunk.py --frames 64:128 --repeats 15
    JAXGRASP_CHECKOUT=DIR python experiments/bench_track_chunk.py  # another checkout's package
    -> a table, results/bench_track_chunk.json (or --out)
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

_common.use_checkout()
import jax  # noqa: E402

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import render, vision  # noqa: E402

BUCKET = 256


def chunk_row(frames: list, lo: int, hi: int, repeats: int) -> dict:
    """Time ``jg.track`` of frames[lo:hi] as one chunk after its compile."""
    boundaries = [vision.frame_boundary(f).boundary for f in frames[lo:hi]]
    batch = jg.pad_boundaries(boundaries, bucket=BUCKET, shape=(1, len(boundaries)))
    key, config = jax.random.key(0), jg.GAConfig()
    t0 = time.perf_counter()
    result = jax.block_until_ready(jg.track(batch, config, key))
    first = time.perf_counter() - t0
    times = _common.time_call(lambda: jax.block_until_ready(jg.track(batch, config, key)), repeats=repeats, warmup=0)
    per_frame = 1000 * np.asarray(times) / len(boundaries)
    return dict(frames=f"{lo}-{hi - 1}", bucket=BUCKET, first_call_s=round(first, 2),
                median_ms_a_frame=float(np.median(per_frame)), min_ms_a_frame=float(per_frame.min()),
                retried=int(np.asarray(result.retried).sum()),
                generations=int(np.asarray(result.grasp.generations).sum()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", nargs="+", default=["0:64", "64:128"], help="ranges LO:HI of the demo's frames")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default="bench_track_chunk.json", help="the JSON: a name (under results/) or a path")
    args = ap.parse_args(argv)
    ranges = []
    for text in args.frames:
        lo, sep, hi = text.partition(":")
        if not (sep and lo.isdigit() and hi.isdigit() and int(lo) < int(hi)):
            ap.error(f"--frames takes LO:HI with LO < HI, got {text!r}")
        ranges.append((int(lo), int(hi)))
    frames = render.render_demo_frames(max(hi for _, hi in ranges))
    rows = [chunk_row(frames, lo, hi, args.repeats) for lo, hi in ranges]
    _common.print_table(rows)
    print(f"wrote {_common.write_json(args.out, dict(package=str(Path(jg.__file__).parent), rows=rows))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
