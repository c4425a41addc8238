"""Ray fault trials on a multi-node cluster on this machine (issue 25, item 8).

A head and two more nodes (Ray's ``cluster_utils.Cluster``, one CPU each, all on
127.0.0.1, no dashboard, authentication off). The sweep and track trials run the command
in this process (``cli.main([... "--ray", HEAD])``) joined to the cluster once, so that the
workers stay warm between trials (a trial's time is then its work and its fault, not
interpreters starting); the driver and address trials run it as a separate process. Trials:

- ``sweep``: a small sweep; a worker node killed (SIGKILL of its raylet and workers) at a
  random instant (after a random number of chunks, then a random 0-2 s); the rows must be complete, once each, identical to a local run's.
- ``track``: three recordings through ``track --ray``, a worker node killed at a random
  instant; every record once, identical to a local run's.
- ``driver``: the sweep's driver SIGKILLed mid-run, then ``--resume``: every row once.
- ``address``: ``--ray 127.0.0.1:1`` (nothing there) and a port that accepts and never
  answers: exit 2 within 30 s.
- ``throughput``: the sweep's rows per second per core on the 3 nodes vs a local run.

After each trial a fresh node replaces the lost one (a start that times out under load is
tried again, and recorded). The results file is rewritten after every trial. Everything Ray
started is shut down at the end (``ps`` is checked for a leftover raylet or gcs_server).

    python experiments/ray_faults.py --sweep-trials 10 --track-trials 3 --throughput-spec quick \
        --out results/ray_faults.json
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

#: Two configurations x 12 shapes x 2 seeds = 48 rows, in chunks of 4 (12 tasks of a few
#: seconds each: long enough for a kill to land mid-run).
SWEEP = """
[sweep]
base = "paper"
seeds = 2
gap = false
[ga]
max_generations = 3000
stall_generations = 3000
[grid]
crossover_rate = [0.8, 1.0]
[[shapes]]
source = "synthetic"
count = 12
spacing_mm = 4.0
"""
CHUNK = "4"
#: A small GA run long (fixed 1500 generations a frame): a recording's task lasts seconds.
TINY_TOML = ('[ga]\nstall_generations = 1500\nmax_generations = 1500\npolish = "none"\n'
             "normal_tolerance_deg = 0.0\nslide_tolerance_mm = 0.0\n[track]\nwarm_stall_generations = 1500\n"
             "warm_max_generations = 1500\n")
#: Frames per recording (three recordings).
TRACK_FRAMES = 20
JAXGRASP = [str(Path(sys.executable).parent / "jaxgrasp")]  # the installed command


def ray_processes() -> list[str]:
    """Leftover Ray daemons of this machine (raylet, gcs_server)."""
    out = subprocess.run(["ps", "-eo", "pid,stat,comm"], capture_output=True, text=True).stdout.splitlines()
    return [ln for ln in out if any(n in ln for n in ("raylet", "gcs_server")) and " Z" not in ln]


class LocalCluster:
    """A head and ``workers`` more nodes, 1 CPU each, on 127.0.0.1 (``ray.cluster_utils``)."""

    def __init__(self, workers: int = 2):
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # this process's nodes on 127.0.0.1
        from ray.cluster_utils import Cluster

        self.args = dict(num_cpus=1, node_ip_address="127.0.0.1")
        self.cluster = Cluster(initialize_head=True, enable_token_auth=False,
                               head_node_args=dict(include_dashboard=False, **self.args))
        self.workers = [self.cluster.add_node(**self.args) for _ in range(workers)]
        self.cluster.wait_for_nodes()
        self.address = self.cluster.address

    def kill_worker(self, rng: random.Random):
        """SIGKILL a random worker node (no grace); :meth:`replace` adds a fresh one later."""
        if not self.workers:
            return
        node = rng.choice(self.workers)
        self.workers.remove(node)
        self.cluster.remove_node(node, allow_graceful=False)

    def replace(self):
        """Back to two worker nodes (in the main thread: a node's start sets signal handlers)."""
        while len(self.workers) < 2 and getattr(self, "failed_starts", 0) < 6:
            self._add()

    def _add(self):
        for attempt in range(3):  # a node's start can time out on a loaded machine
            try:
                self.workers.append(self.cluster.add_node(**self.args))
                return
            except Exception as err:  # noqa: BLE001 (Ray raises a bare Exception)
                self.failed_starts = getattr(self, "failed_starts", 0) + 1
                print("a node did not start:", err, flush=True)

    def shutdown(self):
        self.cluster.shutdown()


def _rows(out: Path) -> list[dict]:
    lines = [json.loads(x) for x in (out / "rows.jsonl").read_text().splitlines() if x.strip()]
    return [{k: v for k, v in r.items() if k != "seconds"} for r in lines]


def _keyed(rows: list[dict]) -> dict:
    return {(r["config"], r["shape"], r["seed"]): r for r in rows}


def _records(folder: Path) -> list[dict]:
    lines = [json.loads(x) for x in (folder / "grasps.jsonl").read_text().splitlines() if x.strip()]
    return [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in lines]


def _run(cmd: list[str], env=None, timeout: float = 900) -> tuple[int, str, float]:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    return p.returncode, p.stderr[-2000:], time.perf_counter() - t0


def _in_process(args: list[str], ready, kill, delay: float) -> tuple[int, str, float, bool]:
    """``cli.main(args)`` in this process; a thread calls ``kill()`` once ``ready()`` holds
    and ``delay`` s more have passed, if the run has not ended."""
    from jaxgrasp import cli

    state = {"done": False, "killed": False}

    def watch():
        while not state["done"] and not ready():
            time.sleep(0.05)
        time.sleep(delay)
        if not state["done"]:
            kill()
            state["killed"] = True

    thread = threading.Thread(target=watch, daemon=True)
    t0 = time.perf_counter()
    thread.start()
    try:
        rc, err = cli.main(args), ""
    except BaseException as e:  # noqa: BLE001 (recorded as the trial's outcome)
        rc, err = -1, f"{type(e).__name__}: {e}"
    state["done"] = True
    wall = time.perf_counter() - t0
    thread.join(60)
    return rc, err, wall, state["killed"]


def _count(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def sweep_trials(cluster: LocalCluster, n: int, rng: random.Random, tmp: Path, reference: dict, trials: list,
                 save) -> list:
    for i in range(n):
        out = tmp / f"sweep_{i}"
        after, at = rng.randrange(0, 11), rng.uniform(0.0, 2.0)  # chunks done (of 12), then seconds
        rc, err, wall, killed = _in_process(["sweep", str(tmp / "sweep.toml"), "--out", str(out), "-q",
                                             "--chunk", CHUNK, "--ray", cluster.address],
                                         lambda: _count(out / "chunks.jsonl") >= after,
                                         lambda: cluster.kill_worker(rng), at)
        rows = _rows(out) if (out / "rows.jsonl").exists() else []
        keys = [(r["config"], r["shape"], r["seed"]) for r in rows]
        chunks = [json.loads(x) for x in (out / "chunks.jsonl").read_text().splitlines()] if rows else []
        per_node: dict = {}
        for c in chunks:
            for node in c.get("nodes", []):
                per_node[node] = per_node.get(node, 0) + 1
        t = {"trial": i, "kill_after_chunks": after, "then_s": round(at, 2), "killed_mid_run": killed, "rc": rc,
             "wall_s": round(wall, 1), "rows": len(rows), "unique": len(set(keys)), "identical": _keyed(rows) == reference,
             "tasks_per_node": per_node, "error": err or None}
        print("sweep", t, flush=True)
        trials.append(t)
        save()
        cluster.replace()
    return trials


def _recordings(tmp: Path) -> list[Path]:
    from helpers import image_folder

    from jaxgrasp.render import render_demo_frames

    return [image_folder(tmp / "recs" / f"r{j}", render_demo_frames(TRACK_FRAMES, size=64, seed=10 + j)) for j in range(3)]


def track_trials(cluster: LocalCluster, n: int, rng: random.Random, tmp: Path, recs: list[Path], trials: list,
                 save) -> list:
    local = tmp / "track_local"
    if not local.exists():
        rc, err, _ = _run(JAXGRASP + ["track", *map(str, recs), "--config", str(tmp / "tiny.toml"), "--out",
                                      str(local), "-q", "--no-annotated", "--chunk", "4"])
        assert rc == 0, err
    reference = {r.name: _records(local / r.name) for r in recs}
    for i in range(n):
        out = tmp / f"track_{i}"
        after, at = rng.randrange(0, 2 * TRACK_FRAMES), rng.uniform(0.0, 1.0)  # records written (of 3 x frames), then s
        written = lambda: sum(_count(out / r.name / "grasps.jsonl") for r in recs)  # noqa: E731
        rc, err, wall, killed = _in_process(["track", *map(str, recs), "--config", str(tmp / "tiny.toml"),
                                             "--out", str(out), "-q", "--no-annotated", "--chunk", "4",
                                             "--ray", cluster.address], lambda: written() >= after,
                                         lambda: cluster.kill_worker(rng), at)
        got = {r.name: _records(out / r.name) if (out / r.name / "grasps.jsonl").exists() else [] for r in recs}
        frames = {name: [rec["frame"] for rec in v] for name, v in got.items()}
        once = all(f == sorted(set(f)) and len(f) == len(reference[n_]) for n_, f in frames.items())
        summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
        t = {"trial": i, "kill_after_records": after, "then_s": round(at, 2), "killed_mid_run": killed, "rc": rc,
             "wall_s": round(wall, 1), "records": sum(map(len, got.values())), "every_record_once": once, "identical": got == reference,
             "tasks_per_node": summary.get("engine", {}).get("tasks_per_node"),
             "error": err or None}
        print("track", t, flush=True)
        trials.append(t)
        save()
        cluster.replace()
    return trials


def driver_trial(cluster: LocalCluster, tmp: Path, reference: dict) -> dict:
    out = tmp / "driver"
    cmd = JAXGRASP + ["sweep", str(tmp / "sweep.toml"), "--out", str(out), "-q", "--chunk", CHUNK,
                      "--ray", cluster.address]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 600
    while time.time() < deadline and p.poll() is None:  # SIGKILL once some rows are in
        if (out / "rows.jsonl").exists() and len(_rows(out)) >= 8:
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGKILL)
    p.communicate()
    before = len(_rows(out))
    rc, err, wall = _run(cmd + ["--resume"])
    rows = _rows(out)
    keys = [(r["config"], r["shape"], r["seed"]) for r in rows]
    t = {"rows_before_kill": before, "rc_resume": rc, "rows": len(rows), "unique": len(set(keys)),
         "identical": _keyed(rows) == reference, "error": err.strip().splitlines()[-1] if rc else None}
    print("driver", t, flush=True)
    return t


def address_trials() -> list:
    trials = []
    rc, err, wall = _run(JAXGRASP + ["sweep", "quick", "--out", tempfile.mkdtemp(), "-q", "--ray", "127.0.0.1:1"])
    trials.append({"address": "127.0.0.1:1 (nothing listens)", "rc": rc, "seconds": round(wall, 1),
                   "message": err.strip().splitlines()[-1]})
    silent = socket.socket()  # accepts connections (the kernel's backlog) and never answers
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    port = silent.getsockname()[1]
    try:
        rc, err, wall = _run(JAXGRASP + ["sweep", "quick", "--out", tempfile.mkdtemp(), "-q",
                                         "--ray", f"127.0.0.1:{port}"])
    finally:
        silent.close()
    trials.append({"address": f"127.0.0.1:{port} (accepts, never answers)", "rc": rc, "seconds": round(wall, 1),
                   "message": err.strip().splitlines()[-1]})
    print("address", trials, flush=True)
    return trials


def throughput(cluster: LocalCluster, tmp: Path, spec: str, chunk: str) -> dict:
    """Rows per second per core: the sweep on the cluster (3 nodes x 1 CPU) vs locally
    (all of this machine's cores), interleaved twice, in this process (the second of each
    finds its programs compiled)."""
    res: dict = {"local": [], "cluster": []}
    for k in range(2):
        for where in ("local", "cluster"):
            out = tmp / f"tp_{where}_{k}"
            extra = ["--ray", cluster.address] if where == "cluster" else []
            from jaxgrasp import cli

            t0 = time.perf_counter()
            rc = cli.main(["sweep", spec, "--out", str(out), "-q"] + (["--chunk", chunk] if chunk else []) + extra)
            wall = time.perf_counter() - t0
            assert rc == 0
            s = json.loads((out / "summary.json").read_text())
            cores = 3 if where == "cluster" else os.cpu_count()
            chunks = [json.loads(x) for x in (out / "chunks.jsonl").read_text().splitlines()]
            per_node: dict = {}
            for c in chunks:
                for node in c.get("nodes", []):
                    per_node[node] = per_node.get(node, 0) + 1
            res[where].append({"rows": s["rows"], "wall_s": round(wall, 1), "rows_per_s": round(s["rows"] / wall, 2),
                               "rows_per_s_per_core": round(s["rows"] / wall / cores, 3), "cores": cores,
                               "tasks_per_node": per_node or None})
            print("throughput", where, res[where][-1], flush=True)
    best = {w: max(r["rows_per_s_per_core"] for r in v) for w, v in res.items()}
    res["ratio_per_core"] = round(best["cluster"] / best["local"], 3)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep-trials", type=int, default=10)
    ap.add_argument("--track-trials", type=int, default=3)
    ap.add_argument("--no-throughput", action="store_true")
    ap.add_argument("--no-address", action="store_true", help="skip the wrong-address trials")
    ap.add_argument("--throughput-spec", default=None, help="the sweep timed (default: the trials' sweep)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "results" / "ray_faults.json"))
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="ray_faults_"))
    (tmp / "sweep.toml").write_text(SWEEP)
    (tmp / "tiny.toml").write_text(TINY_TOML)
    result: dict = {"command": " ".join(["python", "experiments/ray_faults.py"] + (argv or sys.argv[1:])),
                    "cluster": "head + 2 nodes, 1 CPU each, 127.0.0.1 (ray.cluster_utils.Cluster)",
                    "machine_cpus": os.cpu_count()}
    out_path = Path(args.out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    save = lambda: out_path.write_text(json.dumps(result, indent=1) + "\n")  # noqa: E731
    if not args.no_address:
        result["address"] = address_trials()
        save()
    sweeps = args.sweep_trials > 0
    if sweeps:
        rc, err, local_wall = _run(JAXGRASP + ["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "local"), "-q",
                                               "--chunk", CHUNK])
        assert rc == 0, err
        reference = _keyed(_rows(tmp / "local"))
    cluster = LocalCluster()
    try:
        import ray

        from jaxgrasp.compile_cache import ENV_VAR, cache_dir_from_env
        from jaxgrasp.ray_engine import ray_session

        cache = cache_dir_from_env()  # the command's compilation cache, as the command hands it to workers
        # this process joins once: the runs below keep its warm workers
        session = ray_session(cluster.address, {ENV_VAR: str(cache) if cache else "off"})
        session.__enter__()
        from jaxgrasp import cli

        if sweeps:
            t0 = time.perf_counter()
            assert cli.main(["sweep", str(tmp / "sweep.toml"), "--out", str(tmp / "warm"), "-q", "--chunk", CHUNK,
                             "--ray", cluster.address]) == 0
            result["sweep_without_faults"] = {"wall_s": round(time.perf_counter() - t0, 1),
                                              "identical": _keyed(_rows(tmp / "warm")) == reference}
            result["sweep"] = []
            sweep_trials(cluster, args.sweep_trials, rng, tmp, reference, result["sweep"], save)
        recs = _recordings(tmp)
        t0 = time.perf_counter()
        assert cli.main(["track", *map(str, recs), "--config", str(tmp / "tiny.toml"), "--out", str(tmp / "track_warm"),
                         "-q", "--no-annotated", "--chunk", "4", "--ray", cluster.address]) in (0, 3)
        result["track_without_faults"] = {"wall_s": round(time.perf_counter() - t0, 1)}
        result["track"] = []
        track_trials(cluster, args.track_trials, rng, tmp, recs, result["track"], save)
        result["failed_node_starts"] = getattr(cluster, "failed_starts", 0)
        save()
        if sweeps:
            result["driver_killed"] = driver_trial(cluster, tmp, reference)
            save()
        if not args.no_throughput:
            result["throughput"] = throughput(cluster, tmp, args.throughput_spec or str(tmp / "sweep.toml"),
                                              None if args.throughput_spec else CHUNK)
        ray.shutdown()
    finally:
        cluster.shutdown()
        time.sleep(2)
        result["leftover_ray_processes"] = ray_processes()
    ok = lambda ts: sum(t["rc"] == 0 and t["identical"] for t in ts)  # noqa: E731
    result["outcomes"] = {"sweep": f"{ok(result.get('sweep', []))}/{len(result.get('sweep', []))} complete and identical",
                          "track": f"{ok(result['track'])}/{len(result['track'])} complete and identical",
                          "address": [f"rc {t['rc']} in {t['seconds']} s" for t in result.get("address", [])]}
    save()
    print(json.dumps(result["outcomes"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
