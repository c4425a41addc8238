"""Where the test suite's time goes: a pytest plugin and its summary (docs/performance.md,
"The test suite's time").

    python -m pytest --suite-profile /tmp/prof      # any pytest arguments (tests/conftest.py)
    python tests/suite_profile.py /tmp/prof         # the tables

Each process (pytest, or each xdist worker) appends one JSON line a test to
``<folder>/<worker>.jsonl``: its wall and CPU seconds (this process's and its finished
children's: the commands a test starts), the process's peak resident memory after it
(``rss_mb``; ``children_rss_mb`` for its largest finished child), and from JAX's public monitoring events the
seconds it spent tracing, lowering and compiling, its compile count and how many of
those programs came from the session's persistent compilation cache (with the compile
seconds that saved). The summary sums them by file and lists the longest tests.
"""
from __future__ import annotations

import json
import os
import resource
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest

_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace",
           "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
           "/jax/core/compile/backend_compile_duration": "compile",
           "/jax/compilation_cache/compile_time_saved_sec": "saved"}
_FIELDS = ("trace", "lower", "compile", "saved", "compiles", "hits")


def add_option(parser):
    """``--suite-profile FOLDER`` (tests/conftest.py's ``pytest_addoption``)."""
    parser.addoption("--suite-profile", metavar="FOLDER", default=None,
                     help="write each test's wall, CPU and compile seconds into FOLDER (tests/suite_profile.py)")


def _peak_mb(who: int) -> float:
    """The peak resident memory of this process (RUSAGE_SELF) or its largest finished child, MB."""
    return resource.getrusage(who).ru_maxrss / 1024.0  # (Linux: KiB)


def _cpu() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class _Recorder:
    """Sums the monitoring events of the running test; writes one line a test."""

    def __init__(self, folder: Path):
        import jax

        self.path = folder / f"{os.environ.get('PYTEST_XDIST_WORKER', 'main')}.jsonl"
        folder.mkdir(parents=True, exist_ok=True)
        self.now = dict.fromkeys(_FIELDS, 0.0)
        jax.monitoring.register_event_duration_secs_listener(self._duration)
        jax.monitoring.register_event_listener(self._event)

    def _duration(self, name, duration, **kwargs):
        key = _EVENTS.get(name)
        if key:
            self.now[key] += duration
            self.now["compiles"] += key == "compile"

    def _event(self, name, **kwargs):
        self.now["hits"] += name == "/jax/compilation_cache/cache_hits"

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        self.now = dict.fromkeys(_FIELDS, 0.0)
        wall, cpu = time.perf_counter(), _cpu()
        yield
        row = dict(id=item.nodeid, slow=item.get_closest_marker("slow") is not None,
                   wall=time.perf_counter() - wall, cpu=_cpu() - cpu, rss_mb=_peak_mb(resource.RUSAGE_SELF),
                   children_rss_mb=_peak_mb(resource.RUSAGE_CHILDREN), **self.now)
        with open(self.path, "a") as f:
            f.write(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}) + "\n")


def configure(config):
    """Record into the folder ``--suite-profile`` names, if any (tests/conftest.py's ``pytest_configure``)."""
    folder = config.getoption("--suite-profile")
    if folder:  # (xdist's controller runs no test: it writes nothing)
        config.pluginmanager.register(_Recorder(Path(folder)), "suite_profile_recorder")


def summary(folder: Path, longest: int = 25) -> str:
    """Markdown tables of a profile folder: per file, then the ``longest`` tests by CPU, then
    the tests after which a process's peak memory rose the most."""
    per_worker = [[json.loads(line) for line in p.read_text().splitlines()] for p in sorted(folder.glob("*.jsonl"))]
    rows = [r for worker in per_worker for r in worker]
    rises = [(r["rss_mb"] - before, r) for worker in per_worker if "rss_mb" in worker[0]
             for before, r in zip([0.0] + [w["rss_mb"] for w in worker[:-1]], worker)]
    files = defaultdict(lambda: defaultdict(float))
    for r in rows:
        f = files[r["id"].split("::")[0]]
        for k in ("wall", "cpu", *_FIELDS):
            f[k] += r[k]
        f["tests"] += 1
        f["slow cpu"] += r["cpu"] if r["slow"] else 0.0
    keys = ("tests", "cpu", "slow cpu", "wall", "compile", "compiles", "hits", "saved", "trace", "lower")
    out = ["| file | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    total = defaultdict(float)
    for name, f in sorted(files.items(), key=lambda kv: -kv[1]["cpu"]):
        out.append(f"| {name} | " + " | ".join(f"{f[k]:.0f}" if k in ("tests", "compiles", "hits") else f"{f[k]:.1f}"
                                               for k in keys) + " |")
        for k in keys:
            total[k] += f[k]
    out.append("| all | " + " | ".join(f"{total[k]:.1f}" for k in keys) + " |")
    out += ["", "| test | slow | cpu | wall | compile | compiles | hits |", "|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: -r["cpu"])[:longest]:
        out.append(f"| {r['id']} | {'yes' if r['slow'] else ''} | {r['cpu']:.1f} | {r['wall']:.1f} | "
                   f"{r['compile']:.1f} | {r['compiles']:.0f} | {r['hits']:.0f} |")
    if rises:
        out += ["", "| test | peak memory rose by (MB) | to (MB) | its children's peak (MB) |", "|---|---|---|---|"]
        for rise, r in sorted(rises, key=lambda x: -x[0])[:longest]:
            out.append(f"| {r['id']} | {rise:.0f} | {r['rss_mb']:.0f} | {r['children_rss_mb']:.0f} |")
    return "\n".join(out)


if __name__ == "__main__":
    print(summary(Path(sys.argv[1])))
