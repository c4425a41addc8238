"""The Ray engine: a wrong address exits 2 at once, naming it and the reason; tasks are
sized from the nodes; on a local Ray instance it listens on 127.0.0.1 only, and ``track``
and ``sweep`` through it write the records and rows a local run writes. The runs are slow
(a Ray instance takes seconds to start and every worker compiles); the checks of the
address and of the sizing are not. Multi-node faults: ``test_ray_cluster.py``."""
from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import pytest
from helpers import TINY_SWEEP, TINY_TOML, image_folder, records

from jaxgrasp.configs import load_config
from jaxgrasp.pipeline import TrackOptions, run_tracking
from jaxgrasp.render import render_demo_frames
from jaxgrasp.vision import resolve_inputs

from jaxgrasp.ray_engine import RayUnavailable, parse_address, task_cpus, task_slots

ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'jaxgrasp[ray]')")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_wrong_address_exits_2_at_once_naming_it_and_touching_nothing(tmp_path, capsys):
    from jaxgrasp import cli

    port = _free_port()
    t0 = time.perf_counter()
    rc = cli.main(["sweep", "quick", "--out", str(tmp_path / "out"), "-q", "--ray", f"127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert rc == 2 and time.perf_counter() - t0 < 30
    assert f"127.0.0.1:{port}" in err and "nothing listens there" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
    a = image_folder(tmp_path / "a", render_demo_frames(2, size=64, seed=1))
    assert cli.main(["track", str(a), "--out", str(tmp_path / "t"), "--ray=nowhere"]) == 2
    assert "not the address of a Ray head" in capsys.readouterr().err
    assert not (tmp_path / "t").exists()


def test_a_head_that_accepts_and_never_answers_is_given_up_on(tmp_path):
    import subprocess
    import sys

    silent = socket.socket()  # the kernel accepts into the backlog; nothing ever answers
    silent.bind(("127.0.0.1", 0))
    silent.listen(4)
    address = f"127.0.0.1:{silent.getsockname()[1]}"
    # a process of its own: Ray's connecting thread is left behind, and the process must still end
    code = ("import sys; from jaxgrasp import ray_engine as e\n"
            "try:\n    e.ray_session(sys.argv[1], connect_seconds=3).__enter__()\n"
            "except e.RayUnavailable as err:\n    print(err); sys.exit(2)\n")
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-c", code, address], capture_output=True, text=True, timeout=60)
    finally:
        silent.close()
    assert p.returncode == 2, p.stderr[-2000:]
    assert f"{address}: no answer from Ray within 3 s" in p.stdout
    assert time.perf_counter() - t0 < 30


@pytest.mark.parametrize("bad", ["6379", "host:", ":6379", "host:port", "host:70000"])
def test_an_address_that_is_not_host_port_is_refused(bad):
    with pytest.raises(RayUnavailable, match="give HOST:PORT"):
        parse_address(bad)


class _Nodes:
    """What ``task_cpus`` reads of ``ray``: the nodes."""

    def __init__(self, *cpus, dead=()):
        self._nodes = [{"Alive": True, "Resources": {"CPU": float(c)}} for c in cpus]
        self._nodes += [{"Alive": False, "Resources": {"CPU": float(c)}} for c in dead]

    def nodes(self):
        return self._nodes


def test_tasks_are_sized_from_the_nodes_that_exist(monkeypatch):
    from jaxgrasp import ray_engine

    monkeypatch.setattr(ray_engine, "cpus_per_task_default", lambda: 16)
    assert task_cpus(_Nodes(1, 1, 1)) == 1  # the driver's 16 cores would wait for ever on 1-CPU nodes
    assert task_cpus(_Nodes(4, 32, dead=[64])) == 16
    assert task_cpus(_Nodes(2, 4), 4) == 4
    assert task_slots(_Nodes(1, 1, 1), 1) == 3 and task_slots(_Nodes(4, 2), 2) == 3
    with pytest.raises(RayUnavailable, match=r"--ray-cpus 3: no node .* have 1, 2\): give --ray-cpus 2 or less"):
        task_cpus(_Nodes(1, 2), 3)
    with pytest.raises(RayUnavailable, match="no node with a CPU"):
        task_cpus(_Nodes(0, dead=[8]))


def test_a_chunk_is_cut_into_pieces_for_the_cluster_and_put_together_again():
    from jaxgrasp.sweep.backend import MIN_PIECE_ROWS, merge_pieces, split_for
    from jaxgrasp.sweep.execute import ChunkResult
    from jaxgrasp.sweep.plan import ChunkTask

    rows = tuple((0, f"s:{i}", 0) for i in range(300))
    tasks = [ChunkTask(0, 0, 64, 256, {}, rows[:256], 0, 1), ChunkTask(1, 0, 64, 256, {}, rows[256:], 0, 1),
             ChunkTask(2, 1, 64, 4, {}, rows[:4], 0, 1, "exact")]
    split = split_for(tasks, 4)
    frames = {p.frames for _, pieces in split[:2] for p in pieces}
    assert len(frames) == 1 and frames.pop() >= MIN_PIECE_ROWS  # one compiled shape for the group
    assert [len(pieces) for _, pieces in split] == [4, 1, 1]  # the exact chunk stays whole
    assert [r for p in split[0][1] for r in p.rows] == list(rows[:256])
    assert split_for(tasks, 1)[0][1] == [tasks[0]]  # few slots: no cut
    stats = lambda n: {"chunk": 0, "group": 0, "bucket": 64, "frames": 64, "rows": n, "compile_seconds": 1.0,  # noqa: E731
                       "solve_seconds": 0.5, "generations": 10, "evaluations": 100, "solver": "ga", "nodes": ["a"]}
    parts = [ChunkResult([{"row": (k, j)} for j in range(64)], stats(64)) for k in range(4)]
    merged = merge_pieces(tasks[0], parts)
    assert merged.rows == [r for p in parts for r in p.rows]
    assert merged.stats["rows"] == 256 and merged.stats["compile_seconds"] == 4.0 and merged.stats["pieces"] == 4
    assert merged.stats["nodes"] == ["a"] * 4


class _Points:
    """What ``OptimumCache.compute`` reads of a ``ShapeSet`` itself: the points of a shape."""

    def points(self, sid):
        return 10


def test_optima_are_written_as_a_backend_gives_them_back_and_a_stop_keeps_them(tmp_path):
    from jaxgrasp.pipeline import Interrupted
    from jaxgrasp.sweep.optimum import OptimumCache
    from jaxgrasp.sweep.table import iter_lines

    key = ("paper", 0.0, 0.0, 0.0)
    rec = lambda s: {"shape": s, "key": list(key), "optimum": float(len(s)), "feasible": True}  # noqa: E731
    asked, closed = [], []

    def map_optima(todo, shapes):  # a backend's: a task of two (in any order), then one each
        asked.extend(todo)
        try:
            yield [rec(s) for s, _ in reversed(todo[:2])]
            for s, _ in todo[2:]:
                yield [rec(s)]
        finally:
            closed.append(True)

    checks = iter([None, None, Interrupted()])

    def check():
        err = next(checks)
        if err is not None:
            raise err

    cache = OptimumCache(tmp_path / "optima.jsonl")
    with pytest.raises(Interrupted):
        cache.compute(_Points(), [(s, key) for s in ("a", "b", "ccc", "dddd")], 100, check=check, quiet=True,
                      map_optima=map_optima)
    assert asked == [(s, key) for s in ("a", "b", "ccc", "dddd")] and closed == [True]  # cancelled when stopped
    again = OptimumCache(tmp_path / "optima.jsonl")  # a resumed sweep
    assert {s: again.optimum(s, key) for s in ("a", "b", "ccc", "dddd")} == {"a": 1.0, "b": 1.0, "ccc": 3.0,
                                                                              "dddd": None}
    asked.clear()
    checks = iter([None] * 3)
    assert again.compute(_Points(), [(s, key) for s in ("a", "dddd")], 100, check=check, quiet=True,
                         map_optima=map_optima) == 1
    assert asked == [("dddd", key)] and again.optimum("dddd", key) == 4.0  # only the missing one
    assert [r["shape"] for r in iter_lines(tmp_path / "optima.jsonl")] == ["b", "a", "ccc", "dddd"]


def _listening() -> set[tuple[str, int]]:
    """(address, port) of every listening TCP socket of the machine (/proc/net/tcp{,6})."""
    found = set()
    for name in ("tcp", "tcp6"):
        path = Path("/proc/net") / name
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A":  # LISTEN
                addr, port = local.split(":")
                found.add((addr, int(port, 16)))
    return found


_LOOPBACK = {"0100007F", "0000000000000000FFFF00000100007F", "00000000000000000000000001000000"}


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux's /proc/net/tcp")
def test_a_local_instance_listens_on_loopback_only():
    from jaxgrasp.ray_engine import ray_session

    before = _listening()
    with ray_session(None) as r:
        assert r.get(r.remote(lambda: 1).remote()) == 1
        new = _listening() - before
    assert new, "no listening socket seen: the check would pass on anything"
    assert {addr for addr, _ in new} <= _LOOPBACK, f"Ray listens beyond 127.0.0.1: {sorted(new)}"


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance for the runs below: each run joins it (``ray_session`` keeps a
    caller's session) instead of starting its own, and its workers keep what they compiled.
    The test above starts and stops its own, which is what it checks."""
    from jaxgrasp.ray_engine import ray_session

    with ray_session(None) as r:
        yield r


def _options(cfg, **kw) -> TrackOptions:
    return TrackOptions(config=cfg.ga, tracking=cfg.track, config_source=cfg.source, chunk=4, bucket=128,
                        quiet=True, progress=False, **kw)


def _without_timings(recs: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in recs]


@pytest.mark.slow
def test_track_on_ray_writes_what_a_local_run_writes(ray_instance, tmp_path):
    from jaxgrasp.pipeline.distributed import run_tracking_on_ray

    a = image_folder(tmp_path / "a", render_demo_frames(5, size=64, seed=1))
    b = image_folder(tmp_path / "b", render_demo_frames(4, size=64, seed=2))
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    cfg = load_config(str(tmp_path / "tiny.toml"))
    out = tmp_path / "ray"
    summary = run_tracking_on_ray(resolve_inputs([str(a), str(b)]), out, _options(cfg))
    assert (summary["frames"], summary["recordings_count"]) == (9, 2)
    assert summary["engine"]["name"] == "ray"
    assert json.loads((out / "summary.json").read_text())["frames"] == 9
    for name, folder in (("a", a), ("b", b)):
        run_tracking(resolve_inputs([str(folder)]), tmp_path / f"local_{name}", _options(cfg))
        assert _without_timings(records(out / name)) == _without_timings(records(tmp_path / f"local_{name}"))
        assert json.loads((out / name / "summary.json").read_text())["frames"] == len(records(out / name))
    # a rerun is refused by the driver, before any task starts
    from jaxgrasp.pipeline import ResumeError
    with pytest.raises(ResumeError, match="--resume"):
        run_tracking_on_ray(resolve_inputs([str(a), str(b)]), out, _options(cfg))
    summary = run_tracking_on_ray(resolve_inputs([str(a), str(b)]), out, _options(cfg, resume=True))
    assert summary["frames_this_run"] == 0 and summary["frames"] == 9


#: Two configurations of two structures (two groups, two compiles) x 6 shapes x 2 seeds.
SWEEP = TINY_SWEEP.replace("crossover_rate = [0.8, 1.0]\n", 'crossover_rate = [0.8, 1.0]\nelitism = ["paper", "gordy"]\n')
assert SWEEP != TINY_SWEEP


@pytest.mark.slow
def test_sweep_on_ray_writes_the_rows_of_a_local_sweep(ray_instance, tmp_path):
    from jaxgrasp import cli
    from jaxgrasp.sweep.table import iter_lines

    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)

    def rows(out):
        return {(r["config"], r["shape"], r["seed"]): {k: v for k, v in r.items() if k != "seconds"}
                for r in iter_lines(out / "rows.jsonl")}

    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "local"), "-q", "--chunk", "8"]) == 0
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "ray"), "-q", "--ray"]) == 0
    local, on_ray = rows(tmp_path / "local"), rows(tmp_path / "ray")
    assert len(local) == 4 * 6 * 2 and on_ray == local
    backends = {json.loads(line)["backend"] for line in (tmp_path / "ray" / "chunks.jsonl").read_text().splitlines()}
    assert backends == {"ray"}


#: The tiny sweep with the gap, one configuration and seed: 6 shapes' exhaustive optima (one
#: feasibility setting: two Ray tasks on the 2-CPU instance), 6 rows.
GAP_SWEEP = (TINY_SWEEP.replace("gap = false", "gap = true").replace("seeds = 2", "seeds = 1")
             .replace("[grid]\ncrossover_rate = [0.8, 1.0]\n", ""))
assert GAP_SWEEP.count("gap = true") == 1 and "[grid]" not in GAP_SWEEP


@pytest.mark.slow
def test_sweep_on_ray_computes_the_optima_as_tasks_identical_to_the_drivers(ray_instance, tmp_path, monkeypatch):
    import jaxgrasp.exact
    from jaxgrasp import cli
    from jaxgrasp.sweep.table import iter_lines

    path = tmp_path / "sweep.toml"
    path.write_text(GAP_SWEEP)
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "local"), "-q"]) == 0

    def on_the_driver(*args, **kwargs):
        raise AssertionError("an exhaustive optimum was computed on the driver")

    # the workers import their own jaxgrasp: only an optimum computed here would meet this
    monkeypatch.setattr(jaxgrasp.exact, "exhaustive", on_the_driver)
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "ray"), "-q", "--ray"]) == 0

    def optima(out):
        return {(r["shape"], tuple(r["key"])): r for r in iter_lines(out / "optima.jsonl")}

    local, on_ray = optima(tmp_path / "local"), optima(tmp_path / "ray")
    assert len(local) == 6 and set(on_ray) == set(local)
    same = lambda r: {k: v for k, v in r.items() if k not in ("seconds", "node")}  # noqa: E731
    assert {k: same(r) for k, r in on_ray.items()} == {k: same(r) for k, r in local.items()}
    assert all(r["optimum"] is not None for r in local.values())
    assert [float(on_ray[k]["optimum"]).hex() for k in sorted(local)] == [  # bit for bit
        float(local[k]["optimum"]).hex() for k in sorted(local)]
    assert "node" not in next(iter(local.values()))
    assert {r["node"] for r in on_ray.values()} == {ray_instance.get_runtime_context().get_node_id()[:12]}

    def rows(out):
        return {(r["config"], r["shape"], r["seed"]): {k: v for k, v in r.items() if k != "seconds"}
                for r in iter_lines(out / "rows.jsonl")}

    local_rows = rows(tmp_path / "local")
    assert len(local_rows) == 6 and rows(tmp_path / "ray") == local_rows  # their optimum and gap included
    assert all(r["optimum"] is not None and r["gap"] is not None for r in local_rows.values())


@pytest.mark.slow
def test_track_through_the_command_with_ray(ray_instance, tmp_path, capsys):
    from jaxgrasp import cli

    a = image_folder(tmp_path / "a", render_demo_frames(3, size=64, seed=3))
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    out = tmp_path / "out"
    rc = cli.main(["track", str(a), "--config", str(tmp_path / "tiny.toml"), "--out", str(out), "--bucket", "128",
                   "--ray", "-q"])
    assert rc == 0, capsys.readouterr().err
    assert [r["frame"] for r in records(out / "a")] == [0, 1, 2]
    assert json.loads((out / "summary.json").read_text())["engine"]["name"] == "ray"


@pytest.mark.slow
def test_track_on_ray_resolves_relative_paths_as_the_driver_does(ray_instance, tmp_path, monkeypatch, capsys):
    from jaxgrasp import cli

    image_folder(tmp_path / "in" / "a", render_demo_frames(2, size=64, seed=4))
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["track", "in/a", "--config", "tiny.toml", "--out", "runs/x", "--bucket", "128", "--ray", "-q",
                   "--no-annotated"])
    assert rc in (0, 3), capsys.readouterr().err
    assert [r["frame"] for r in records(tmp_path / "runs" / "x" / "a")] == [0, 1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "runs", "tiny.toml"]  # nothing made outside DIR


#: A task that takes 30 s (a lambda: Ray ships it by value, the workers need not import this module).
_sleep = lambda item, common: __import__("time").sleep(30) or item  # noqa: E731


@pytest.mark.slow
def test_a_stop_request_while_waiting_on_tasks_acts_at_once(ray_instance):
    from jaxgrasp.pipeline import Interrupted
    from jaxgrasp.ray_engine import ray_map

    asked = time.perf_counter() + 1.0

    def poll():
        if time.perf_counter() > asked:
            raise Interrupted()

    with pytest.raises(Interrupted):
        for _ in ray_map(ray_instance, _sleep, range(4), cpus_per_task=1, poll=poll):
            pass
    assert time.perf_counter() - asked < 2.0  # every task still sleeping: cancelled, not waited for
