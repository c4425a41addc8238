"""What the resolution test (``vision.resolution``) costs and buys, on the real silhouettes.

The same camera frames (``real_silhouettes.cases``) planned twice by the default GA
(``jg.GAConfig()``, one ``solve_batch`` a source): with the sub-pixel model's resolution
test (``vision.DEFAULT_RESOLUTION``) and without it (``resolution=None``: every point off
the frame's edge graspable, the model before issue 24). Per source and frame size:

* ``valid``: the share of delivered grasps that hold on the truth
  (``real_silhouettes.score_on_truth``); ``coverage``: delivered among all frames;
* ``at_corner``: the share of delivered grasps with a contact within 1 px of a true tip or
  corner (the objective's pull to places the camera does not resolve);
* ``planned_vs_off``, ``true_vs_off``: per frame, the planned objective (on the model) and
  the objective on the truth (0 where the grasp does not hold) with the test over those
  without it, medians over the frames both deliver.

    python experiments/resolution_cost.py [--sizes 100,200] [-n 60]
    -> a table, results/resolution_cost.json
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
import real_silhouettes as rs  # noqa: E402
from jaxgrasp import vision  # noqa: E402

#: Cases a source by default (MPEG-7: one shape a class; Kimia: all).
DEFAULT_N = {"mpeg7": 70, "kimia": 99, "davis": 60, "ctc": 60}


def plan(cases, resolution) -> dict:
    """Frame index -> the delivered grasp's scores, for one resolution setting."""
    fbs = [vision.frame_boundary(c.frame, resolution=resolution) for c in cases]
    keep = [i for i, fb in enumerate(fbs) if fb.ok]
    r = jg.solve_batch(jg.pad_boundaries([fbs[i].boundary for i in keep]), jg.GAConfig(), jax.random.key(0))
    viol, pts, nrm, val = (np.asarray(x) for x in (r.violations, r.points, r.normals, r.value))
    out = {}
    for k, i in enumerate(keep):
        if viol[k] == 0:
            s = rs.score_on_truth(cases[i].truth, pts[k], nrm[k])
            out[i] = dict(holds=bool(s["holds"]), at_corner=bool(np.min(s["corner_px"]) < 1.0),
                          planned=float(val[k]), true=s["value"] if s["holds"] else 0.0)
    return out


def compare(source: str, size: int, n: int | None) -> list[dict]:
    cases = rs.cases(source, size, n=n)
    per, rows = {}, []
    for name, resolution in (("off", None), ("on", vision.DEFAULT_RESOLUTION)):
        t0 = time.perf_counter()
        per[name] = got = plan(cases, resolution)
        rows.append(dict(size=size, source=source, resolution=name, frames=len(cases), delivered=len(got),
                         valid=float(np.mean([g["holds"] for g in got.values()])) if got else None,
                         coverage=len(got) / len(cases),
                         at_corner=float(np.mean([g["at_corner"] for g in got.values()])) if got else None,
                         seconds=time.perf_counter() - t0))
    both = [i for i in per["on"] if i in per["off"]]
    rows[-1]["planned_vs_off"] = float(np.median([per["on"][i]["planned"] / per["off"][i]["planned"] for i in both]))
    true = [per["on"][i]["true"] / per["off"][i]["true"] for i in both if per["off"][i]["true"] > 0]
    rows[-1]["true_vs_off"] = float(np.median(true)) if true else None
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,200")
    ap.add_argument("--sources", default=",".join(DEFAULT_N))
    ap.add_argument("-n", type=int, default=None, help="at most this many cases a source (default DEFAULT_N)")
    args = ap.parse_args(argv)
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        for source in args.sources.split(","):
            rows += compare(source, size, args.n or DEFAULT_N[source])
            _common.print_table(rows[-2:])
    _common.print_table(rows)
    print(f"wrote {_common.write_json('resolution_cost.json', dict(rows=rows))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
