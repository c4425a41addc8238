"""Several recordings of different sizes tracked together, against each alone (issue 26, item 4).

Two real recordings of ``../shared/data``: the CTC cell (``ctc-u373/masks_02_ST_cell3_crop128``,
115 frames of 128x128, boundaries of ~190-300 points) and the DAVIS swan's annotations
(``davis2016/blackswan/Annotations``, 50 masks of 854x480, boundaries of ~700-900 points).
``jaxgrasp track`` of each alone and of both in one command (``--no-annotated``, the given
``--config``), each command run twice in one process and the second timed (its programs
compiled by then). Reported per recording: the median GA milliseconds a frame
(``seconds_ga`` of its records, the frame's share of its track calls) and the sum over its
frames; the target is that together, the GA seconds of all frames are at most 1.1x the sum
of the two alone.

    python experiments/bench_mixed_buckets.py [--config default] [--rounds 2]
    JAXGRASP_CHECKOUT=<an older checkout> python experiments/bench_mixed_buckets.py
    -> a table, results/bench_mixed_buckets.json
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

_common.use_checkout()
from jaxgrasp import cli  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
RECORDINGS = {"cell": DATA / "ctc-u373" / "masks_02_ST_cell3_crop128",
              "swan": DATA / "davis2016" / "blackswan" / "Annotations"}


def run(inputs: list[str], out: Path, config: str) -> tuple[dict, float]:
    """``jaxgrasp track`` once: (the summary, its wall seconds)."""
    t0 = time.perf_counter()
    rc = cli.main(["track", *inputs, "--out", str(out), "--overwrite", "--config", config, "--no-annotated", "-q"])
    wall = time.perf_counter() - t0
    if rc not in (0, 3):
        raise SystemExit(f"jaxgrasp track exited {rc}")
    return json.loads((out / "summary.json").read_text()), wall


def frame_ms(out: Path, name: str) -> np.ndarray:
    with open(out / name / "grasps.jsonl") as f:
        return np.array([1e3 * r["seconds_ga"] for r in map(json.loads, f) if r.get("seconds_ga") is not None])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="default")
    ap.add_argument("--rounds", type=int, default=2, help="timed runs of each command (after one untimed)")
    args = ap.parse_args(argv)
    missing = [str(p) for p in RECORDINGS.values() if not p.is_dir()]
    if missing:
        raise SystemExit(f"the data is absent: {', '.join(missing)} (see ../shared/data/README.md)")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # the recordings as folders named for them (a run names its outputs after its inputs)
        for name, src in RECORDINGS.items():
            os.symlink(src, tmp / name)
        scenarios = {"cell alone": ["cell"], "swan alone": ["swan"], "together": ["cell", "swan"]}
        for rnd in range(args.rounds + 1):
            for label, names in scenarios.items():
                summary, wall = run([str(tmp / n) for n in names], tmp / "out", args.config)
                if rnd == 0:
                    continue  # compiles
                for n in names:
                    ms = frame_ms(tmp / "out", n)
                    rows.append(dict(round=rnd, scenario=label, recording=n, frames=len(ms),
                                     median_ms=float(np.median(ms)), ga_seconds=float(ms.sum() / 1e3),
                                     buckets=str(summary.get("buckets", summary.get("bucket"))),
                                     wall_s=round(wall, 2), load=round(os.getloadavg()[0], 2)))
    _common.print_table(rows)
    ratios = []
    for rnd in range(1, args.rounds + 1):
        got = {(r["scenario"], r["recording"]): r["ga_seconds"] for r in rows if r["round"] == rnd}
        alone = got[("cell alone", "cell")] + got[("swan alone", "swan")]
        together = got[("together", "cell")] + got[("together", "swan")]
        ratios.append(dict(round=rnd, alone_sum_s=alone, together_s=together, ratio=together / alone,
                           cell_ms_alone=float(np.median([r["median_ms"] for r in rows if r["round"] == rnd
                                                          and r["scenario"] == "cell alone"])),
                           cell_ms_together=float(np.median([r["median_ms"] for r in rows if r["round"] == rnd
                                                             and r["scenario"] == "together"
                                                             and r["recording"] == "cell"]))))
    _common.print_table(ratios)
    print(f"wrote {_common.write_json('bench_mixed_buckets.json', dict(config=args.config, rows=rows, ratios=ratios))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
