"""The test session shows JAX two CPU devices (``jaxgrasp.use_cpu_cores(2)``, before any
JAX operation), so that every ``solve_batch`` of several frames runs its frames split over
two devices, the path ``use_cpu_cores`` users get; the tests that need one device say so
(``devices=1``).

``compiles`` counts XLA compilations through JAX's public monitoring events: a test that a
second call does not recompile asserts that the count stays at zero.
"""
import atexit
import contextlib
import os
import shutil
import tempfile

import jax
import pytest

import jaxgrasp as jg

jg.use_cpu_cores(2)
# the command's persistent compilation cache stays off in tests (and in the commands they
# start): a test must not write into the user's cache folder, nor depend on what is there
os.environ["JAXGRASP_COMPILE_CACHE"] = "off"
# this process compiles every program itself (no persistent cache, whatever the
# environment says), so that the counts of `compiles` see every compilation
jax.config.update("jax_compilation_cache_dir", None)
# the processes the tests start (commands, fresh interpreters, Ray workers) share one
# persistent compilation cache, new for each session (a clean clone compiles as CI does)
os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxgrasp-tests-jax-cache-")
atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)

_BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"


@contextlib.contextmanager
def count_compiles():
    """A list that grows by one entry, its duration in seconds, for every XLA compilation
    inside the block (none when a program comes from a persistent compilation cache)."""
    events = []

    def listener(name, duration, **kwargs):
        if name == _BACKEND_COMPILE:
            events.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield events
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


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
