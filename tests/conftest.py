"""The test session shows JAX two CPU devices (``jaxgrasp.use_cpu_cores(2)``, before any
JAX operation), so that every ``solve_batch`` of several frames runs its frames split over
two devices, the path ``use_cpu_cores`` users get; the tests that need one device say so
(``devices=1``).

One persistent compilation cache serves every process of the session: the two pytest
workers and the processes the tests start (commands, fresh interpreters, Ray workers). A
program one of them compiled, the others load instead of compiling it again. The cache is
kept for the next session in the checkout's ``.cache/jax-tests``, every program in it, the
small ones too: a clean clone starts empty and compiles everything, as CI does; a later
session loads the programs of every kernel that did not change. The session's first
process removes what it holds past 30 days or 4 GB. ``JAXGRASP_TESTS_JAX_CACHE``: another
folder to keep it in, or ``fresh`` for a new one each session (removed at its end; programs
under a second are then not kept). ``compiles`` counts every
compilation through JAX's public monitoring events, a program loaded from the cache
included (JAX's backend-compile event wraps the cache lookup): a test that a second call
does not recompile asserts that the count stays at zero. ``uncached`` keeps a block off
the cache, for a test that needs a real compile (a notice that a compile is under way, a
signal that must land in one).
"""
import atexit
import contextlib
import ctypes
import gc
import os
import shutil
import tempfile
import time
from pathlib import Path

import jax
import pytest
from jax.experimental.compilation_cache import compilation_cache as _jax_cache  # public API

import jaxgrasp as jg
from jaxgrasp.compile_cache import OFF_VALUES
import suite_profile  # tests/suite_profile.py: --suite-profile FOLDER

jg.use_cpu_cores(2)
# the command's own cache (JAXGRASP_COMPILE_CACHE) stays off in tests and in the commands
# they start: a test must not write into the user's cache folder, nor depend on what is there
os.environ["JAXGRASP_COMPILE_CACHE"] = "off"
#: The session's cache folder: unset, the checkout's KEPT_CACHE; a folder, that one (kept
#: too); one of FRESH_CACHE, a new folder, removed at the session's end. The session's first
#: process (xdist's controller, or pytest itself with -n 0) sets it to the folder for its
#: workers (and the processes they start).
SESSION_CACHE_ENV = "JAXGRASP_TESTS_JAX_CACHE"
KEPT_CACHE = Path(__file__).resolve().parents[1] / ".cache" / "jax-tests"
FRESH_CACHE = {"fresh"} | OFF_VALUES  # (the command's words for no cache, too)
#: A kept cache drops entries older than this, then the oldest while it holds more than
#: KEPT_CACHE_BYTES (each kernel change leaves programs no later session asks for).
KEPT_CACHE_DAYS = 30
KEPT_CACHE_BYTES = 4 * 2**30


def prune_kept_cache(folder: Path, max_age_s: float = KEPT_CACHE_DAYS * 86400.0,
                     max_bytes: int = KEPT_CACHE_BYTES) -> int:
    """Remove the entries of a kept cache ``folder`` older than ``max_age_s`` (by the time
    they were written), then the oldest until the rest holds at most ``max_bytes``. Returns
    how many were removed."""
    entries = []
    for path in folder.iterdir():
        with contextlib.suppress(OSError):  # (gone meanwhile)
            if path.is_file():
                st = path.stat()
                entries.append((st.st_mtime, st.st_size, path))
    entries.sort()
    now, total, removed = time.time(), sum(size for _, size, _ in entries), 0
    for mtime, size, path in entries:
        if now - mtime <= max_age_s and total <= max_bytes:
            break
        with contextlib.suppress(OSError):
            path.unlink()
            removed += 1
        total -= size
    return removed


_asked = os.environ.get(SESSION_CACHE_ENV, "").strip()
if "PYTEST_XDIST_WORKER" in os.environ:
    pass  # the session's first process chose the folder (and its settings) for this worker
elif _asked.lower() in FRESH_CACHE:
    os.environ[SESSION_CACHE_ENV] = tempfile.mkdtemp(prefix="jaxgrasp-tests-jax-cache-")
    atexit.register(shutil.rmtree, os.environ[SESSION_CACHE_ENV], ignore_errors=True)
else:  # kept for the next session, tidied first
    _kept = Path(_asked).expanduser().resolve() if _asked else KEPT_CACHE
    _kept.mkdir(parents=True, exist_ok=True)
    prune_kept_cache(_kept)
    os.environ[SESSION_CACHE_ENV] = str(_kept)
    # every program kept, the small ones too (the workers read the variable at JAX's import)
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
os.environ["JAX_COMPILATION_CACHE_DIR"] = os.environ[SESSION_CACHE_ENV]
# the workers too (JAX read the variable at import): without a size limit, JAX keeps no LRU
# files and takes no locks (with one, the two workers' evictions raced: FileNotFoundError);
# an entry read while the other worker still writes it fails to decompress, and JAX then
# warns and compiles (docs/performance.md, "The test suite's time")
jax.config.update("jax_compilation_cache_dir", os.environ[SESSION_CACHE_ENV])

_BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"
_TRACE = "/jax/core/compile/jaxpr_trace_duration"


def count_compiles():
    """A list that grows by one entry, its duration in seconds, for every XLA compilation
    inside the block."""
    return count_events(_BACKEND_COMPILE)


def count_traces(fun_name: str):
    """A list that grows by one entry, its duration in seconds, for every trace of a
    function named ``fun_name`` inside the block."""
    return count_events(_TRACE, fun_name)


@contextlib.contextmanager
def count_events(event: str, fun_name: str | None = None):
    """A list that grows by one entry, its duration in seconds, for every JAX duration
    ``event`` inside the block (of a function named ``fun_name``, when given)."""
    events = []

    def listener(name, duration, **kwargs):
        if name == event and (fun_name is None or kwargs.get("fun_name") == fun_name):
            events.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield events
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


@contextlib.contextmanager
def uncached():
    """Inside the block this process neither reads nor writes the persistent compilation
    cache: after ``jax.clear_caches()`` a program is compiled for real."""
    was = jax.config.jax_enable_compilation_cache  # (a block inside another stays uncached)
    jax.config.update("jax_enable_compilation_cache", False)
    _jax_cache.reset_cache()
    try:
        yield
    finally:
        jax.config.update("jax_enable_compilation_cache", was)
        _jax_cache.reset_cache()  # the next compile opens the session's cache again


@pytest.fixture
def compiles():
    """``with compiles() as c: ...`` then ``len(c)`` is the number of compilations."""
    return count_compiles


@pytest.fixture(scope="session")
def config(tmp_path_factory):
    """The path of a TOML file of the tiny GA of the end-to-end tests (tests/helpers.py)."""
    from helpers import TINY_TOML

    p = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    p.write_text(TINY_TOML)
    return str(p)


@pytest.fixture
def run(config, tmp_path, capsys):
    """``run(*inputs, out=, extra=, chunk=)``: ``jaxgrasp track`` with the tiny GA, ``--chunk 4``
    and ``--bucket 128`` (so that the runs share one compiled program) -> (exit status, the
    output folder, stdout, stderr)."""
    from jaxgrasp import cli

    def go(*inputs, out="out", extra=(), chunk="4"):
        out_dir = tmp_path / out
        argv = ["track", *map(str, inputs), "--config", config, "--out", str(out_dir), "--chunk", chunk,
                "--bucket", "128", *extra]
        rc = cli.main(argv)
        cap = capsys.readouterr()
        return rc, out_dir, cap.out, cap.err

    return go


#: What a slow-marked test and any other cost on average (CPU seconds), to put long files first.
SLOW_TEST_SECONDS, OTHER_TEST_SECONDS = 20.0, 0.5
#: The work unit of the files whose tests use ``run`` (the tiny GA's ``jaxgrasp track``, one
#: compiled program): ``--dist loadgroup`` hands them to one worker, which compiles it once for
#: all of them instead of once a file. (test_fault_injection.py clears JAX's caches: not in it.)
RUN_GROUP = "run-fixture"
NOT_IN_RUN_GROUP = ("tests/test_fault_injection.py",)
ALSO_IN_RUN_GROUP = ("tests/test_resume_settings.py",)  # (its own fixture runs the same command)


#: Doctests over 5 s (CPU, each compiles a whole solver): slow, as a test of that cost is
#: (make test runs them; `pytest -m "not slow"` leaves them out).
SLOW_DOCTESTS = ("jaxgrasp.exact.host.exhaustive", "jaxgrasp.refine.refine", "jaxgrasp.ga.batch.solve")


def pytest_addoption(parser):
    suite_profile.add_option(parser)


def pytest_configure(config):
    suite_profile.configure(config)
    _release["limit_mb"] = _release_limit(os.environ.get(RELEASE_ENV, ""))
    # xdist hands out whole files (--dist loadfile) in collection order: keep ours (below),
    # not xdist's default of the files with the most tests first
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


@pytest.hookimpl(tryfirst=True)  # before -m deselects: the doctests of SLOW_DOCTESTS are marked slow here
def pytest_collection_modifyitems(session, config, items):
    """The doctests of SLOW_DOCTESTS marked slow. Each file one work unit (``xdist_group``: its compiled programs stay in one worker), the
    files that use ``run`` one unit together (RUN_GROUP); the longest units first (estimated
    from their slow-marked tests), so that the two workers finish together instead of one
    waiting on a long unit handed out last."""
    def path(item):
        return item.nodeid.split("::")[0]

    for item in items:
        if isinstance(item, pytest.DoctestItem) and item.name in SLOW_DOCTESTS:
            item.add_marker(pytest.mark.slow)
    shared = {path(item) for item in items if "run" in getattr(item, "fixturenames", ())} | set(ALSO_IN_RUN_GROUP)
    group = {path(item): RUN_GROUP if path(item) in shared and path(item) not in NOT_IN_RUN_GROUP else path(item)
             for item in items}
    cost = {}
    for item in items:
        item.add_marker(pytest.mark.xdist_group(group[path(item)]))
        cost[group[path(item)]] = cost.get(group[path(item)], 0.0) + (
            SLOW_TEST_SECONDS if item.get_closest_marker("slow") else OTHER_TEST_SECONDS)
    rank = {g: i for i, g in enumerate(sorted(cost, key=lambda g: (-cost[g], g)))}
    items.sort(key=lambda item: (rank[group[path(item)]], path(item)))  # stable: a file's own order kept


#: ``JAXGRASP_TESTS_RELEASE_MB=N``: a worker whose memory passes N MB after a test drops its
#: compiled programs; 0 keeps them all (docs/performance.md, "The suite at stop 39").
RELEASE_ENV = "JAXGRASP_TESTS_RELEASE_MB"
RELEASE_DEFAULT_MB = 2048
#: After a release, the next one waits until the worker holds this much more than it kept
#: (fixtures, the heap glibc cannot trim): no release after every test of a worker that stays high.
RELEASE_MARGIN_MB = 512
_release = {"limit_mb": float(RELEASE_DEFAULT_MB), "kept_mb": 0.0}


def _release_limit(text: str) -> float:
    """The limit ``JAXGRASP_TESTS_RELEASE_MB`` sets (empty: RELEASE_DEFAULT_MB)."""
    if not text.strip():
        return float(RELEASE_DEFAULT_MB)
    try:
        limit = float(text)
    except ValueError:
        limit = -1.0
    if not limit >= 0:
        raise pytest.UsageError(f"{RELEASE_ENV} must be a number of MB >= 0 (0: keep every program), got {text!r}")
    return limit


def _resident_mb() -> float | None:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return None  # (not Linux: nothing is released)


@pytest.hookimpl(trylast=True)  # after pytest's own teardown: the test's fixtures are gone
def pytest_runtest_teardown(item, nextitem):
    """After a test, a worker past ``JAXGRASP_TESTS_RELEASE_MB`` (RELEASE_DEFAULT_MB) drops
    the programs it compiled and hands the memory back: a worker keeps every program it
    compiles (5-5.6 GB by the suite's end, most of it executables). The programs later tests
    need again come back from the session's persistent compilation cache (those that took
    over a second to compile) or compile again (the small ones)."""
    limit, resident = _release["limit_mb"], _resident_mb()
    if limit <= 0 or resident is None or resident <= max(limit, _release["kept_mb"] + RELEASE_MARGIN_MB):
        return
    jax.clear_caches()
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):  # glibc keeps freed memory until trimmed
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    _release["kept_mb"] = _resident_mb() or 0.0
