"""The suite's compile accounting (tests/conftest.py): ``count_compiles`` sees a program the
session's persistent compilation cache supplies as a compilation too, so that the tests
that count compilations assert the same whichever worker compiled a program first; and
``uncached`` gives a real compile."""
from __future__ import annotations

import contextlib
import os
import time
import uuid

import jax
import jax.numpy as jnp
from conftest import KEPT_CACHE_DAYS, count_compiles, count_events, prune_kept_cache, uncached  # tests/conftest.py


def cache_hits():
    """A list that grows by one for every persistent-cache hit inside the block (JAX times
    each hit's retrieval)."""
    return count_events("/jax/compilation_cache/cache_retrieval_time_sec")


@contextlib.contextmanager
def cache_everything():
    """Programs however fast to compile are written to the persistent cache in the block."""
    old = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    try:
        yield
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", old)


#: A constant of this run in the programs below: a cache folder reused across sessions
#: (JAXGRASP_TESTS_JAX_CACHE) cannot hold them already.
RUN = float(uuid.uuid4().int % 4096) / 8192.0


def test_a_program_from_the_persistent_cache_counts_as_a_compile():
    x = jnp.arange(7.0)
    # two function objects with one body: separate in-memory caches, one program
    first = jax.jit(lambda v: jnp.cumsum(v * 3.0 + RUN))
    second = jax.jit(lambda v: jnp.cumsum(v * 3.0 + RUN))
    with cache_everything():
        with count_compiles() as compiled, cache_hits() as hits:
            a = first(x)
        assert len(compiled) == 1 and not hits
        with count_compiles() as again, cache_hits() as hits:
            b = second(x)
    assert len(again) == 1 and len(hits) == 1, (again, hits)  # loaded from the cache, and counted
    assert jnp.array_equal(a, b)


def test_uncached_compiles_for_real():
    x = jnp.arange(5.0)
    with cache_everything():
        jax.jit(lambda v: jnp.cumprod(v + 0.40625 + RUN))(x)  # now in the cache
        with uncached(), count_compiles() as compiled, cache_hits() as hits:
            jax.jit(lambda v: jnp.cumprod(v + 0.40625 + RUN))(x)
        assert len(compiled) == 1 and not hits
        with count_compiles() as compiled, cache_hits() as hits:  # and on again after the block
            jax.jit(lambda v: jnp.cumprod(v + 0.40625 + RUN))(x)
        assert len(compiled) == 1 and len(hits) == 1


def test_a_kept_cache_drops_old_entries_then_the_oldest_past_its_size(tmp_path):
    now = time.time()
    ages_days = {"ancient": KEPT_CACHE_DAYS + 5, "old": 20, "recent": 2, "new": 0}
    for name, days in ages_days.items():
        path = tmp_path / f"jit_{name}-cache"
        path.write_bytes(b"x" * 1000)
        os.utime(path, (now - days * 86400, now - days * 86400))
    assert prune_kept_cache(tmp_path) == 1  # past the age only
    assert sorted(p.name for p in tmp_path.iterdir()) == ["jit_new-cache", "jit_old-cache", "jit_recent-cache"]
    assert prune_kept_cache(tmp_path, max_bytes=2000) == 1  # then the oldest, down to the size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["jit_new-cache", "jit_recent-cache"]
    assert prune_kept_cache(tmp_path, max_bytes=2000) == 0
