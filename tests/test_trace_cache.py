"""Traced programs kept on disk (jaxgrasp.trace_cache): kept, loaded without tracing, told
apart by what their trace depends on, and never in the way of a plain call."""
from __future__ import annotations

import os
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import count_compiles, count_traces  # tests/conftest.py

from jaxgrasp import trace_cache
from jaxgrasp.atomic import partial_path, remove_partials, write_bytes


@partial(jax.jit, static_argnames=("power",))
def _scaled(x, key, offset=None, *, power):
    y = x ** power + jax.random.uniform(key, x.shape)
    return {"y": y if offset is None else y + offset, "total": y.sum()}


@pytest.fixture
def kept(tmp_path):
    """Traced programs kept in tmp_path for the test, off again after it."""
    yield trace_cache.enable(tmp_path)
    trace_cache.enable(None)


def _call(x, power=2, offset=None):
    return trace_cache.call(_scaled, "test._scaled", dict(power=power), (x, jax.random.key(3)),
                            dict(offset=offset))


def test_a_kept_program_is_loaded_without_tracing(kept):
    x = jnp.arange(5.0)
    plain = _scaled(x, jax.random.key(3), power=2)
    with count_traces("_scaled") as first:
        got = _call(x)
    assert len(first) == 1 and len(list(kept.iterdir())) == 1
    trace_cache.enable(kept.parent)  # as a new process: nothing loaded yet
    with count_traces("_scaled") as again:
        loaded = _call(x)
        _call(x)
    assert again == []  # loaded from the file, not traced
    for out in (got, loaded):
        assert jax.tree_util.tree_all(jax.tree_util.tree_map(lambda a, b: bool((a == b).all()), out, plain))


@pytest.mark.slow  # (nine programs compile, one a case: ~2.1 s of CPU in the dev loop)
def test_static_arguments_shapes_and_trees_are_programs_apart(kept):
    x = jnp.arange(5.0)
    _call(x)
    _call(x, power=3)
    _call(jnp.arange(6.0))
    _call(x.astype(jnp.int32))
    out = _call(x, offset=jnp.float32(1.0))
    assert len(list(kept.iterdir())) == 5
    np.testing.assert_array_equal(out["y"], _scaled(x, jax.random.key(3), jnp.float32(1.0), power=2)["y"])
    assert _call(x, power=3)["total"] == _scaled(x, jax.random.key(3), power=3)["total"]


def test_an_unreadable_file_is_traced_again(kept):
    x = jnp.arange(4.0)
    _call(x)
    (path,) = kept.iterdir()
    path.write_bytes(b"not a program")
    trace_cache.enable(kept.parent)
    out = _call(x)
    assert path.read_bytes() != b"not a program"  # exported and kept again
    np.testing.assert_array_equal(out["y"], _scaled(x, jax.random.key(3), power=2)["y"])


def test_off_by_default_and_after_enable_none(tmp_path):
    assert trace_cache.enabled_folder() is None  # the library keeps no file unless asked
    trace_cache.enable(tmp_path)
    trace_cache.enable(None)
    assert trace_cache.enabled_folder() is None
    with count_traces("_scaled") as seen:
        _call(jnp.arange(7.0))
    assert len(seen) == 1 and list((tmp_path / "traces").iterdir()) == []


def test_a_folder_that_cannot_be_made_leaves_it_off(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert trace_cache.enable(blocker) is None and trace_cache.enabled_folder() is None


def test_a_kept_program_that_cannot_run_is_dropped(kept):
    _call(jnp.arange(5.0))
    (five,) = kept.iterdir()
    _call(jnp.arange(6.0))
    (six,) = set(kept.iterdir()) - {five}
    six.write_bytes(five.read_bytes())  # a program for other shapes under this call's name
    trace_cache.enable(kept.parent)
    out = _call(jnp.arange(6.0))  # the plain call answers, and the file is gone
    np.testing.assert_array_equal(out["y"], _scaled(jnp.arange(6.0), jax.random.key(3), power=2)["y"])
    assert not six.exists() and five.exists()


def test_a_package_changed_since_the_start_keeps_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(trace_cache, "_STARTED", 0.0)  # as if every module changed after the start
    assert trace_cache.enable(tmp_path) is None and trace_cache.enabled_folder() is None
    _call(jnp.arange(3.0))
    assert list((tmp_path / "traces").iterdir()) == []


def test_writers_of_one_file_have_their_own_partials(tmp_path):
    target = tmp_path / "p.pickle"
    assert partial_path(target, unique=True) != partial_path(target) and \
        partial_path(target, unique=True).name.endswith(".part")
    write_bytes(target, b"one", unique=True)
    assert target.read_bytes() == b"one" and sorted(p.name for p in tmp_path.iterdir()) == ["p.pickle"]
    young = partial_path(target, unique=True)
    young.write_bytes(b"being written")
    assert remove_partials(tmp_path, older_than_s=3600) == 0 and young.exists()  # another writer's
    assert remove_partials(tmp_path) == 1 and not young.exists()


@pytest.mark.parametrize("keep", [True, False])
def test_precompile_compiles_what_the_call_runs(tmp_path, keep):
    trace_cache.enable(tmp_path if keep else None)
    try:
        x = jnp.arange(9.0)
        with count_compiles() as before:
            trace_cache.precompile(_scaled, "test._scaled", dict(power=5), (x, jax.random.key(3)), dict(offset=None))
        with count_compiles() as during:
            out = trace_cache.call(_scaled, "test._scaled", dict(power=5), (x, jax.random.key(3)), dict(offset=None))
        assert len(before) >= 1 and during == []  # compiled once, ahead of the call
        assert len(list((tmp_path / "traces").glob("*.pickle"))) == (1 if keep else 0)
        np.testing.assert_array_equal(out["y"], _scaled(x, jax.random.key(3), power=5)["y"])
    finally:
        trace_cache.enable(None)


def test_programs_unused_for_stale_days_are_removed_when_a_folder_is_enabled(kept):
    _call(jnp.arange(5.0))
    (old,) = kept.glob("*.pickle")
    _call(jnp.arange(6.0))
    (fresh,) = set(kept.glob("*.pickle")) - {old}
    long_ago = time.time() - (trace_cache.STALE_DAYS + 1) * 86400
    os.utime(old, (long_ago, long_ago))
    trace_cache.enable(kept.parent)  # (a later run's start)
    assert not old.exists() and fresh.exists()


def test_loading_a_program_marks_it_used(kept):
    x = jnp.arange(5.0)
    _call(x)
    (path,) = kept.glob("*.pickle")
    days_ago = time.time() - 10 * 86400
    os.utime(path, (days_ago, days_ago))
    trace_cache.enable(kept.parent)  # a later run: not stale yet, loaded without tracing
    with count_traces("_scaled") as traces:
        _call(x)
    assert len(traces) == 0 and path.stat().st_mtime > days_ago + 9 * 86400
