"""Start-up of the ``jaxgrasp`` command (issue 26, item 6): ``--help``, ``--version``,
``track --help`` and an argument error, each in a fresh process, without JAX or OpenCV.

Every case runs ``console_main`` of a checkout's ``jaxgrasp.cli`` in a fresh interpreter
(the same launcher for every checkout, so the figures compare), ``--runs`` times,
interleaved with the other checkouts' runs; the table gives the median and the spread of
the wall times, and which of NumPy, JAX and OpenCV the process imported. With
``--against DIR`` (another commit's work tree, e.g. ``git worktree add /tmp/base HEAD~1``)
its figures are measured beside this checkout's. ``python -X importtime`` shows what an
``import jaxgrasp.cli`` costs, its ten most expensive imports.

    python experiments/bench_startup.py [--runs 10] [--against DIR]

Writes results/bench_startup.json.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import print_table, write_json

HERE = Path(__file__).resolve().parents[1]
CASES = {"--help": ["--help"], "--version": ["--version"], "track --help": ["track", "--help"],
         "argument error": ["track"]}
#: The target (seconds, the 2-core CPU).
TARGET_S = 0.3

# the checkout's package, not the installed one (an editable install's finder answers first)
_LAUNCH = ("import sys\n"
           "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]\n"
           "sys.path.insert(0, sys.argv.pop(1))\n"
           "import atexit, json, os\n"
           "_fd = int(sys.argv.pop(1))\n"
           "def _seen():\n"
           "    os.write(_fd, json.dumps([m for m in ('numpy', 'jax', 'cv2') if m in sys.modules]).encode())\n"
           "atexit.register(_seen)\n"
           "sys.argv[0] = 'jaxgrasp'\n"
           "from jaxgrasp.cli import console_main\n"
           "console_main()\n")


def one_run(root: Path, argv: list[str]) -> tuple[float, int, list[str]]:
    """(wall seconds, exit status, heavy modules imported) of one fresh process."""
    import os

    r, w = os.pipe()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _LAUNCH, str(root), str(w), *argv], stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL, pass_fds=(w,))
    wall = time.perf_counter() - t0
    os.close(w)
    seen = os.read(r, 4096).decode() or "[]"
    os.close(r)
    return wall, proc.returncode, json.loads(seen)


def import_times(root: Path, top: int = 10) -> list[dict]:
    """The ``top`` most expensive imports of ``import jaxgrasp.cli`` (``-X importtime``)."""
    code = ("import sys\nsys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]\n"
            f"sys.path.insert(0, {str(root)!r})\nimport jaxgrasp.cli\n")
    err = subprocess.run([sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True).stderr
    rows = []
    for line in err.splitlines():
        if not line.startswith("import time:") or "|" not in line or "self [us]" in line:
            continue
        _, cumulative, name = (p.strip() for p in line[len("import time:"):].split("|"))
        rows.append({"module": name.strip(), "cumulative_ms": int(cumulative) / 1000})
    count = len(rows)
    rows.sort(key=lambda r: -r["cumulative_ms"])
    return [{"modules_imported": count}] + rows[:top]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10, help="fresh processes per case and checkout (default 10)")
    ap.add_argument("--against", type=Path, default=None, help="another checkout to measure beside this one")
    args = ap.parse_args()
    roots = {"this": HERE} if args.against is None else {"this": HERE, "against": args.against.resolve()}
    walls = {(k, c): [] for k in roots for c in CASES}
    info = {}
    for _ in range(args.runs):  # interleaved: the machine's load falls on every checkout alike
        for key, root in roots.items():
            for case, argv in CASES.items():
                wall, rc, seen = one_run(root, argv)
                walls[key, case].append(wall)
                info[key, case] = (rc, seen)
    rows = []
    for (key, case), times in walls.items():
        rc, seen = info[key, case]
        rows.append({"checkout": key, "case": case, "median_s": statistics.median(times), "min_s": min(times),
                     "max_s": max(times), "exit": rc, "imports": ",".join(seen) or "-"})
    print_table(rows)
    imports = {key: import_times(root) for key, root in roots.items()}
    for key, table in imports.items():
        print(f"\n{key}: import jaxgrasp.cli imports {table[0]['modules_imported']} modules; the costliest:")
        print_table(table[1:])
    path = write_json("bench_startup.json", {
        "command": "python experiments/bench_startup.py " + " ".join(sys.argv[1:]),
        "checkouts": {k: str(v) for k, v in roots.items()}, "runs": args.runs, "target_s": TARGET_S,
        "rows": rows, "walls": {f"{k} {c}": v for (k, c), v in walls.items()}, "import_times": imports})
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
