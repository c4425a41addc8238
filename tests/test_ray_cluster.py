"""Ray on a real multi-node cluster on this machine (issue 25, item 8): a head and two more
nodes of one CPU each on 127.0.0.1 (Ray's ``cluster_utils.Cluster``), one cluster for the
module. A worker node killed mid-run (SIGKILL of its raylet and workers) loses nothing: the
sweep's rows and the recordings' records come out once each and identical to a local
run's. Slow: a cluster takes seconds to start and its workers compile.
``experiments/ray_faults.py`` runs the same as trials at random instants."""
from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import pytest
from helpers import TINY_SWEEP, TINY_TOML, image_folder, ray_cluster_environment, records

from jaxgrasp import cli
from jaxgrasp.render import render_demo_frames

ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'jaxgrasp[ray]')")

pytestmark = pytest.mark.slow

_NODE = dict(num_cpus=1, node_ip_address="127.0.0.1")


@pytest.fixture(scope="module")
def cluster():
    """A head and two worker nodes, 1 CPU each, all on 127.0.0.1, no dashboard, no token."""
    from ray.cluster_utils import Cluster

    with ray_cluster_environment():  # this process's nodes on 127.0.0.1
        c = Cluster(initialize_head=True, enable_token_auth=False,
                    head_node_args=dict(include_dashboard=False, **_NODE))
        c.workers = [c.add_node(**_NODE) for _ in range(2)]
        c.wait_for_nodes()
        try:
            yield c
        finally:
            c.shutdown()


def _kill_a_worker_when(cluster, ready) -> threading.Thread:
    """A thread that, once ``ready()`` holds, SIGKILLs a worker node (no grace): the run is
    then mid-way, with tasks on the lost node. (No node replaces it: a node's start sets
    signal handlers, which only the main thread may.)"""

    def watch():
        deadline = time.time() + 300
        while time.time() < deadline and not ready():
            time.sleep(0.05)
        node = cluster.workers.pop(0)
        cluster.remove_node(node, allow_graceful=False)
        watch.killed = True

    watch.killed = False
    thread = threading.Thread(target=watch, daemon=True)
    thread.watch = watch
    thread.start()
    return thread


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []


#: The tiny sweep with chunks of a few seconds: a kill after the first lands mid-run.
LONGER_SWEEP = TINY_SWEEP.replace("max_generations = 60\nstall_generations = 20",
                                  "max_generations = 1500\nstall_generations = 1500")
assert LONGER_SWEEP != TINY_SWEEP


def test_a_sweep_loses_a_worker_node_mid_run_and_writes_the_rows_of_a_local_run(cluster, tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(LONGER_SWEEP)
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    assert cli.main(["sweep", str(path), "--out", str(local), "-q", "--chunk", "4"]) == 0
    killer = _kill_a_worker_when(cluster, lambda: len(_lines(on_ray / "chunks.jsonl")) >= 1)
    assert cli.main(["sweep", str(path), "--out", str(on_ray), "-q", "--chunk", "4", "--ray", cluster.address]) == 0
    killer.join(10)
    assert killer.watch.killed

    def keyed(out):
        rows = _lines(out / "rows.jsonl")
        return [(r["config"], r["shape"], r["seed"]) for r in rows], {
            (r["config"], r["shape"], r["seed"]): {k: v for k, v in r.items() if k != "seconds"} for r in rows}

    keys, rows = keyed(on_ray)
    assert len(keys) == len(set(keys)) == 24  # every row once
    assert rows == keyed(local)[1]
    nodes = {n for c in _lines(on_ray / "chunks.jsonl") for n in c["nodes"]}
    assert len(nodes) >= 2, f"the chunks ran on {nodes} only"


def test_a_track_of_three_recordings_loses_a_worker_node_and_writes_the_local_records(cluster, tmp_path):
    recs = [image_folder(tmp_path / f"r{j}", render_demo_frames(6, size=64, seed=20 + j)) for j in range(3)]
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    common = [*map(str, recs), "--config", str(tmp_path / "tiny.toml"), "-q", "--no-annotated", "--chunk", "2",
              "--bucket", "128"]
    assert cli.main(["track", *common, "--out", str(tmp_path / "local")]) in (0, 3)
    out = tmp_path / "ray"
    killer = _kill_a_worker_when(cluster, lambda: any(_lines(out / r.name / "grasps.jsonl") for r in recs))
    rc = cli.main(["track", *common, "--out", str(out), "--ray", cluster.address])
    killer.join(10)
    assert rc in (0, 3) and killer.watch.killed
    strip = lambda rs: [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in rs]  # noqa: E731
    for r in recs:
        got = records(out / r.name)
        assert [g["frame"] for g in got] == list(range(6))  # every record once
        assert strip(got) == strip(records(tmp_path / "local" / r.name))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 18 and sum(summary["engine"]["tasks_per_node"].values()) == 3
