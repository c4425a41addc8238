"""Compiled programs passed between Ray nodes (``jaxgrasp.ray_compiled``, issue 25 item 7):
a program one node compiled is loaded by a node that never compiled it, without a shared
disk. The bookkeeping without Ray, then a real two-node cluster on 127.0.0.1."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from helpers import ray_cluster_environment

from jaxgrasp import ray_compiled
from jaxgrasp.compile_cache import ENV_VAR
from jaxgrasp.ray_compiled import MAX_BYTES, CompiledExchange, Package, machine_kind, run_with_programs


class _FakeRay:
    def __init__(self):
        self.puts = []

    def put(self, value):
        self.puts.append({k: dict(v) for k, v in value.items()})
        return len(self.puts)


def test_entries_go_to_nodes_of_the_same_kind_only(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    (a / "jit_old-0-cache").write_bytes(b"before")  # in the folder before the task: not given back
    _, pkg = run_with_programs(a, None, lambda: (a / "jit_f-1-cache").write_bytes(b"program"))
    assert pkg.entries == {"jit_f-1-cache": b"program"} and pkg.kind == machine_kind()
    other = {"Plan9-mips-000000000000": {"jit_g-2-cache": b"foreign"}, pkg.kind: pkg.entries}
    _, got = run_with_programs(b, other, lambda: None)
    # (with the access-time file JAX's eviction reads, for a cache of limited size)
    assert got.taken == 1 and sorted(p.name for p in b.iterdir()) == ["jit_f-1-atime", "jit_f-1-cache"]
    # an entry the node has is not written again, and a name that is not an entry is refused
    (b / "jit_f-1-cache").write_bytes(b"mine")
    _, again = run_with_programs(b, {pkg.kind: {**pkg.entries, "../escape-cache": b"x", "notes.txt": b"y"}},
                                 lambda: None)
    assert again.taken == 0 and (b / "jit_f-1-cache").read_bytes() == b"mine"
    assert sorted(p.name for p in b.iterdir()) == ["jit_f-1-atime", "jit_f-1-cache"]


def test_the_exchange_offers_what_tasks_gave_and_puts_it_once_per_change():
    ray = _FakeRay()
    ex = CompiledExchange()
    assert ex.offer(ray) is None  # nothing yet: tasks get None
    ex.absorb(Package("k", {"jit_a-1-cache": b"12345"}))
    first = ex.offer(ray)
    assert ex.offer(ray) == first and len(ray.puts) == 1  # unchanged: the same object
    ex.absorb(Package("k", {"jit_a-1-cache": b"12345"}, taken=2))  # the same program from another node
    assert ex.offer(ray) == first and ex.stats == {"programs_given": 1, "bytes": 5, "programs_taken": 2}
    ex.absorb(Package("other", {"jit_a-1-cache": b"xyz"}))  # another machine kind keeps its own
    assert ex.offer(ray) != first and ray.puts[-1] == {"k": {"jit_a-1-cache": b"12345"},
                                                        "other": {"jit_a-1-cache": b"xyz"}}
    big = CompiledExchange()
    big.absorb(Package("k", {"jit_big-1-cache": b"0" * (MAX_BYTES - 10), "jit_more-2-cache": b"0" * 11}))
    assert big.stats["programs_given"] == 1 and big.stats["bytes"] == MAX_BYTES - 10  # bounded


def test_no_folder_and_no_passing_when_the_driver_turned_the_cache_off():
    assert ray_compiled.worker_cache_folder({ENV_VAR: "off"}) is None


ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'jaxgrasp[ray]')")


def _compile_something(item, common):
    """A Ray task: compile one small program (written to the cache however fast it compiles)
    and say which node ran it and whether its folder had the program before."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    folder = Path(os.environ[ray_compiled.NODE_ENV_VAR])
    had = sorted(p.name for p in folder.iterdir() if p.name.startswith("jit_shared_program") and p.name.endswith("-cache"))

    def shared_program(x):
        return jnp.cumsum(jnp.sin(x) * common)

    jax.jit(shared_program)(jnp.arange(item, item + 8.0))
    return ray.get_runtime_context().get_node_id()[:12], had


@pytest.mark.slow
def test_a_node_loads_the_program_another_node_compiled(tmp_path):
    from ray import cloudpickle
    from ray.cluster_utils import Cluster

    from jaxgrasp.ray_engine import ray_map, ray_session

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the task is this file's function
    node = lambda name: dict(num_cpus=1, node_ip_address="127.0.0.1",  # noqa: E731
                             env_vars={ray_compiled.NODE_ENV_VAR: str(tmp_path / name),
                                       "JAX_COMPILATION_CACHE_DIR": ""})  # not the test session's
    with ray_cluster_environment():
        cluster = Cluster(initialize_head=True, enable_token_auth=False,
                          head_node_args=dict(include_dashboard=False, num_cpus=0, node_ip_address="127.0.0.1"))
        session = None
        try:
            first = cluster.add_node(**node("a"))
            cluster.wait_for_nodes()
            session = ray_session(cluster.address, {ENV_VAR: str(tmp_path / "driver")})
            session.__enter__()
            exchange = CompiledExchange()
            done = list(ray_map(ray, _compile_something, [1.0, 2.0], common=2.0, exchange=exchange, max_in_flight=1))
            assert {n for _, (n, _) in done} == {first.node_id[:12]} and exchange.stats["programs_given"] >= 1
            assert not (tmp_path / "driver").exists()  # the node's own folder, not the driver's path
            cluster.add_node(**node("b"))  # a machine of its own: an empty folder
            cluster.remove_node(first, allow_graceful=False)
            cluster.wait_for_nodes()
            later = list(ray_map(ray, _compile_something, [3.0], common=2.0, exchange=exchange))
            (_, (where, had)), = later
            assert where != first.node_id[:12]
            assert had and set(had) <= {p.name for p in (tmp_path / "a").iterdir()}  # a's program, before b compiled
            assert exchange.stats["programs_taken"] >= 1
        finally:
            if session is not None:
                session.__exit__(None, None, None)
            cluster.shutdown()
