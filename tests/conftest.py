"""The test session shows JAX two CPU devices (``jaxgrasp.use_cpu_cores(2)``, before any
JAX operation), so that every ``solve_batch`` of several frames runs its frames split over
two devices, the path ``use_cpu_cores`` users get; the tests that need one device say so
(``devices=1``).

``compiles`` counts XLA compilations through JAX's public monitoring events: a test that a
second call does not recompile asserts that the count stays at zero.
"""
import contextlib

import jax
import pytest

import jaxgrasp as jg

jg.use_cpu_cores(2)

_BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"


@contextlib.contextmanager
def count_compiles():
    """A list that grows by one name for every XLA compilation inside the block."""
    events = []

    def listener(name, duration, **kwargs):
        if name == _BACKEND_COMPILE:
            events.append(name)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield events
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


@pytest.fixture
def compiles():
    """``with compiles() as c: ...`` then ``len(c)`` is the number of compilations."""
    return count_compiles
