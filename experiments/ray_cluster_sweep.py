"""A sweep on a simulated three-machine Ray cluster against the same sweep run locally
(issue 25, item 7): throughput per core, tasks per node, and the compiled programs the
nodes pass each other instead of compiling them again.

The cluster is Ray's own multi-node setup on this machine (``ray.cluster_utils.Cluster``):
a head and two more nodes, one CPU each, all on 127.0.0.1, no dashboard. Each node has its
own empty compilation cache folder (``JAXGRASP_NODE_COMPILE_CACHE`` in its environment), as
three machines without a shared disk would. Every run is a fresh process (the driver is
``jaxgrasp sweep SPEC --ray ADDRESS``, started after the cluster) with a fresh cache, and
every cluster run a fresh cluster, so each pays its compiles as a first run does:

- ``local``: ``jaxgrasp sweep SPEC`` on this machine (all its cores);
- ``cluster``: the same on the cluster, programs passed between the nodes (``ray_compiled``);
- ``cluster-uncached`` (``--uncached``): the cluster with ``--no-compile-cache``, which turns
  the cache and the passing off: every node compiles every program it needs.

Rounds interleave the kinds. Rows per second per core divides by the cores the run had:
the machine's for ``local``, the cluster's CPUs (3) and, apart, the machine's physical
cores (the three nodes share them) for the cluster runs.

    python experiments/ray_cluster_sweep.py --spec paper --rounds 2
    python experiments/ray_cluster_sweep.py --spec solvers --rounds 2 --uncached
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JAXGRASP = [str(Path(sys.executable).parent / "jaxgrasp")]


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []


def _rows(out: Path) -> dict:
    return {(r["config"], r["shape"], r["seed"]): {k: v for k, v in r.items() if k != "seconds"}
            for r in _lines(out / "rows.jsonl")}


def _measure(kind: str, out: Path, wall: float, rc: int, err: str, cores: int) -> dict:
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    chunks = _lines(out / "chunks.jsonl")
    optima = _lines(out / "optima.jsonl")
    per_node: dict = {}
    for c in chunks:
        for node in c.get("nodes", []):
            per_node[node] = per_node.get(node, 0) + 1
    optima_per_node: dict = {}
    for o in optima:
        if "node" in o:
            optima_per_node[o["node"]] = optima_per_node.get(o["node"], 0) + 1
    rows = summary.get("rows", 0)
    return {"kind": kind, "rc": rc, "error": err[-600:] if rc else None, "wall_s": round(wall, 1), "rows": rows,
            "rows_per_s": round(rows / wall, 2), "cores": cores, "rows_per_s_per_core": round(rows / wall / cores, 3),
            "rows_per_s_per_physical_core": round(rows / wall / os.cpu_count(), 3),
            "compile_seconds_in_chunks": round(sum(float(c.get("compile_seconds", 0)) for c in chunks), 1),
            "solve_seconds_in_chunks": round(sum(float(c.get("solve_seconds", 0)) for c in chunks), 1),
            "optimum_seconds": summary.get("optimum_seconds"), "chunks": len(chunks),
            "tasks_per_node": per_node or None, "optima_per_node": optima_per_node or None,
            "engine": summary.get("engine")}


def run_local(spec: str, tmp: Path, tag: str) -> dict:
    out = tmp / f"local_{tag}"
    env = dict(os.environ, JAXGRASP_COMPILE_CACHE=str(tmp / f"cache_local_{tag}"))
    t0 = time.perf_counter()
    p = subprocess.run(JAXGRASP + ["sweep", spec, "--out", str(out), "-q"], capture_output=True, text=True, env=env)
    return _measure("local", out, time.perf_counter() - t0, p.returncode, p.stderr, os.cpu_count())


def run_cluster(spec: str, tmp: Path, tag: str, uncached: bool, xla_flags: str | None = None, nodes: int = 3) -> dict:
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # the nodes on 127.0.0.1
    from ray.cluster_utils import Cluster

    def node(name, **kw):
        return dict(num_cpus=1, node_ip_address="127.0.0.1",
                    env_vars={"JAXGRASP_NODE_COMPILE_CACHE": str(tmp / f"cache_{tag}_{name}"),
                              "JAX_COMPILATION_CACHE_DIR": "", **({"XLA_FLAGS": xla_flags} if xla_flags else {})},
                    **kw)

    cluster = Cluster(initialize_head=True, enable_token_auth=False, head_node_args=node("head", include_dashboard=False))
    try:
        for name in [f"node{i}" for i in range(1, nodes)]:
            cluster.add_node(**node(name))
        cluster.wait_for_nodes()
        kind = "cluster-uncached" if uncached else "cluster"
        out = tmp / f"{kind}_{tag}"
        env = dict(os.environ, JAXGRASP_COMPILE_CACHE=str(tmp / f"cache_driver_{tag}"))
        cmd = JAXGRASP + ["sweep", spec, "--out", str(out), "-q", "--ray", cluster.address, "--ray-cpus", "1"]
        t0 = time.perf_counter()
        p = subprocess.run(cmd + (["--no-compile-cache"] if uncached else []), capture_output=True, text=True, env=env)
        return _measure(kind, out, time.perf_counter() - t0, p.returncode, p.stderr, nodes)
    finally:
        cluster.shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="paper", help="a shipped sweep's name or a sweep file")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--uncached", action="store_true", help="also the cluster without the cache and the passing")
    ap.add_argument("--no-local", action="store_true")
    ap.add_argument("--nodes", type=int, default=3, help="the cluster's nodes, the head included (1 CPU each)")
    ap.add_argument("--reference", default=None, help="a local run's folder to compare rows with (with --no-local)")
    ap.add_argument("--node-xla-flags", default=None, help="XLA_FLAGS in the nodes' environment (a diagnostic)")
    ap.add_argument("--out", default=None, help="the JSON (default results/ray_cluster_sweep_SPEC.json)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="ray_cluster_sweep_"))
    out_path = Path(args.out or ROOT / "results" / f"ray_cluster_sweep_{Path(args.spec).stem}.json")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    result = {"command": " ".join(["python", "experiments/ray_cluster_sweep.py"] + (argv or sys.argv[1:])),
              "cluster": f"head + {args.nodes - 1} nodes, 1 CPU each, 127.0.0.1, a cache folder each "
                         "(ray.cluster_utils.Cluster)",
              "machine_cpus": os.cpu_count(), "runs": []}
    kinds = ([] if args.no_local else ["local"]) + ["cluster"] + (["cluster-uncached"] if args.uncached else [])
    for r in range(args.rounds):
        for kind in kinds:
            res = (run_local(args.spec, tmp, str(r)) if kind == "local"
                   else run_cluster(args.spec, tmp, str(r), kind == "cluster-uncached", args.node_xla_flags,
                                                 args.nodes))
            res["round"] = r
            result["runs"].append(res)
            print(json.dumps(res), flush=True)
            out_path.write_text(json.dumps(result, indent=1) + "\n")
    reference = _rows(Path(args.reference) if args.reference else tmp / "local_0") \
        if args.reference or not args.no_local else None
    for res in result["runs"]:
        folder = tmp / f"{res['kind']}_{res['round']}"
        res["rows_identical_to_local_0"] = None if reference is None else _rows(folder) == reference
    table = {}
    for kind in kinds:
        runs = [x for x in result["runs"] if x["kind"] == kind and x["rc"] == 0]
        if runs:
            table[kind] = {key: statistics.median(x[key] for x in runs)
                           for key in ("wall_s", "rows_per_s", "rows_per_s_per_core", "rows_per_s_per_physical_core",
                                       "compile_seconds_in_chunks")}
    result["medians"] = table
    if "local" in table and "cluster" in table:
        result["ratio_per_core"] = round(table["cluster"]["rows_per_s_per_core"] / table["local"]["rows_per_s_per_core"], 3)
        result["ratio_per_physical_core"] = round(table["cluster"]["rows_per_s_per_physical_core"]
                                                  / table["local"]["rows_per_s_per_physical_core"], 3)
    out_path.write_text(json.dumps(result, indent=1) + "\n")
    print("| run | wall (s) | rows/s | per core | per physical core | compile s in chunks |")
    print("|---|---|---|---|---|---|")
    for kind, m in table.items():
        print(f"| {kind} | {m['wall_s']} | {m['rows_per_s']} | {m['rows_per_s_per_core']} | "
              f"{m['rows_per_s_per_physical_core']} | {m['compile_seconds_in_chunks']} |")
    print({k: result.get(k) for k in ("ratio_per_core", "ratio_per_physical_core")}, "->", out_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
