"""Shared helpers for the benchmark and experiment scripts (timing, JSON, machine)."""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parents[1] / "results"


def use_checkout() -> str | None:
    """Import ``jaxgrasp`` from the checkout ``$JAXGRASP_CHECKOUT`` names (another commit's
    work tree, to time it against this one with this script), not from the installed one:
    call before the first ``import jaxgrasp``. Returns the checkout, or None."""
    import sys

    root = os.environ.get("JAXGRASP_CHECKOUT")
    if root:
        # first, even when PYTHONPATH named it too: a `python -c` child run from this
        # checkout's root has '' (this checkout) ahead of PYTHONPATH on sys.path
        checkout = str(Path(root).resolve())
        sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
        sys.path[:] = [checkout] + [p for p in sys.path if p != checkout]
    return root


def machine() -> dict:
    import jax

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
    }


def time_call(fn, *, repeats: int = 20, warmup: int = 2, min_seconds: float = 0.0) -> list[float]:
    """Wall times (s) of ``fn()`` (which must block until its result is ready)."""
    for _ in range(warmup):
        fn()
    times = []
    start = time.perf_counter()
    while len(times) < repeats or time.perf_counter() - start < min_seconds:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def write_json(name, payload: dict) -> Path:
    """Write ``payload`` (with the machine) as JSON: a bare file name goes under results/, a
    path with a folder (``results/x.json``, ``/tmp/x.json``) is used as given."""
    path = Path(name)
    if path.parent == Path("."):
        path = RESULTS / path
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"machine": machine(), **payload}
    path.write_text(json.dumps(payload, indent=2, default=_jsonable))
    return path


def _jsonable(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def print_table(rows: list[dict], columns: list[str] | None = None) -> None:
    if not rows:
        return
    columns = columns or list(rows[0])
    cells = [[_fmt(r.get(c, "")) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    print("  ".join(c.ljust(w) for c, w in zip(columns, widths)))
    print("  ".join("-" * w for w in widths))
    for row in cells:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths)))


def _fmt(v) -> str:
    if isinstance(v, float):
        if v != 0 and (abs(v) >= 1e6 or abs(v) < 1e-3):
            return f"{v:.3e}"
        return f"{v:.4g}"
    return str(v)
