"""Fingerprints of the answers: what a restructuring or a speed change must not alter.

For the 200 synthetic shapes (seed 0) under ``GAConfig()``, ``GAConfig.paper()``, the
default without polish and with Gordy's elitism, and 40 of them with the bit string
(``solve_batch``), ``track`` of the suite's 20 sequences with both configs, the certified
optimum of every shape (``exhaustive``), ``jaxgrasp demo`` and ``jaxgrasp track`` of the
demo's video with the default and the paper config (the CLI end to end), it records per
frame the indices, the bits of the objective and of epsilon, the generations and the stop
reason, and a SHA-256 of each section. The frictional solvers (``friction/ga-kK``,
``friction/proof-kK``; ``--skip-friction`` leaves them out): ``friction_ga`` at mu = 0.5 and
``friction_optimum`` at mu = 0.1 and 0.5 of k = 2, 3, 4 fingers on 12 of the shapes (every
17th, repadded to one bucket of 320: one program a k), their indices, eps_1 bits,
generations and polish sweeps, or boxes evaluated; a k an older commit's solvers refuse
is left out (printed). ``--cpu-devices 2`` runs the batches split over two
CPU devices (the answers must not change).

    python experiments/fingerprints.py --out results/fingerprints.json
    python experiments/fingerprints.py --compare OLD.json NEW.json

Only public names are used, so the script runs unchanged on older commits:
``JAXGRASP_CHECKOUT=<checkout> python experiments/fingerprints.py ...`` fingerprints that
checkout's package, its CLI runs included (with ``PYTHONPATH`` alone, the CLI runs, ``python
-c`` children started from this checkout's root, imported this checkout: their
``sys.path`` starts with the current folder).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _bits(x) -> list[int]:
    return np.asarray(x, np.float32).reshape(-1).view(np.uint32).tolist()


def _frames(res) -> list:
    n = int(np.asarray(res.indices).shape[0])
    idx = np.asarray(res.indices).reshape(n, 4).tolist()
    obj, eps = _bits(res.objective), _bits(res.epsilon)
    gens = np.asarray(res.generations).reshape(-1).tolist()
    stop = np.asarray(res.stop_reason).reshape(-1).tolist()
    return [[idx[i], obj[i], eps[i], gens[i], stop[i]] for i in range(n)]


def _flat(tree):
    import jax

    return jax.tree_util.tree_map(lambda x: np.asarray(x).reshape((-1,) + np.shape(x)[2:]), tree)


def compute(skip_cli: bool = False, skip_friction: bool = False) -> dict:
    import jax

    import jaxgrasp as jg

    suite = jg.synthetic_suite(0)
    batch = suite.boundaries()
    sections = {}
    configs = {"default": jg.GAConfig(), "paper": jg.GAConfig.paper()}
    variants = {**configs, "no-polish": jg.GAConfig(polish="none"), "gordy": jg.GAConfig(elitism="gordy"),
                "bitstring": jg.GAConfig(encoding="bitstring", polish="pairs")}
    for name, cfg in variants.items():
        t0 = time.perf_counter()
        frames = batch if name != "bitstring" else batch.select(slice(0, 40))  # (20x slower a generation)
        sections[f"solve_batch/{name}"] = _frames(jg.solve_batch(frames, cfg, jax.random.key(0)))
        print(f"solve_batch {name}: {time.perf_counter() - t0:.1f} s", flush=True)
    seqs = suite.sequence_boundaries()
    for name, cfg in configs.items():
        t0 = time.perf_counter()
        tr = jg.track(seqs, cfg, jax.random.key(1))
        rows = _frames(_flat(tr.grasp))
        travel = _bits(np.asarray(tr.total_travel))
        sections[f"track/{name}"] = [r + [t] for r, t in zip(rows, travel)]
        print(f"track {name}: {time.perf_counter() - t0:.1f} s", flush=True)
    t0 = time.perf_counter()
    ex = []
    for i in range(batch.points.shape[0]):
        r = jg.exhaustive(batch.select(i))
        ex.append([np.asarray(r.indices).tolist(), _bits(r.objective)[0], _bits(r.epsilon)[0], int(r.n_feasible),
                   int(r.n_within_1pct)])
    sections["exhaustive"] = ex
    print(f"exhaustive: {time.perf_counter() - t0:.1f} s", flush=True)
    if not skip_friction:
        sections.update(friction_runs(suite))
    if not skip_cli:
        sections.update(cli_runs())
    return {"sections": sections, "sha256": {k: _digest(v) for k, v in sections.items()}}


def friction_runs(suite) -> dict:
    """The frictional GA's and proof's answers (module docstring), by section."""
    import jax

    import jaxgrasp as jg

    shapes = [jg.Boundary.from_points(s).repad(320) for s in suite.shapes()[:200:17]]
    sections = {}
    for k in (2, 3, 4):
        t0 = time.perf_counter()
        try:
            ga, proof = [], []
            for i, b in enumerate(shapes):
                r = jg.friction_ga(b, k, 0.5, jax.random.key(i))
                ga.append([np.asarray(r.indices).tolist(), _bits(r.epsilon)[0], int(r.generations),
                           int(r.polish_sweeps)])
                for mu in (0.1, 0.5):
                    p = jg.friction_optimum(b, k, mu)
                    proof.append([np.asarray(p.indices).tolist(), _bits(p.epsilon)[0], int(p.boxes_evaluated)])
        except ValueError as err:  # (an older commit's solvers: not this k)
            print(f"friction k = {k}: left out ({err})", flush=True)
            continue
        sections[f"friction/ga-k{k}"], sections[f"friction/proof-k{k}"] = ga, proof
        print(f"friction k = {k}: {time.perf_counter() - t0:.1f} s", flush=True)
    return sections


def cli_runs() -> dict:
    """``jaxgrasp demo``, then ``jaxgrasp track`` of its video with the default and the paper
    config, each in a subprocess: the records without their timings."""
    sections = {}
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(Path(__file__).resolve().parent)!r}); "
               "import _common; _common.use_checkout(); from jaxgrasp.cli import main; sys.exit(main(sys.argv[1:]))"]
        runs = {"cli/demo": ["demo", "--out", f"{d}/demo"]}
        for config in ("default", "paper"):
            runs[f"cli/track-{config}"] = ["track", None, "--out", f"{d}/{config}", "--config", config, "-q"]
        for name, args in runs.items():
            if args[1] is None:  # the demo's video (its name differs between versions)
                args[1] = _recording(Path(d, "demo"))["input"]
            t0 = time.perf_counter()
            subprocess.run(cmd + args, check=True, stdout=subprocess.DEVNULL)
            print(f"{name}: {time.perf_counter() - t0:.1f} s", flush=True)
            jsonl = Path(_recording(Path(args[args.index("--out") + 1]))["out"], "grasps.jsonl")
            sections[name] = [_record_row(json.loads(line)) for line in jsonl.read_text().splitlines()]
    return sections


def _recording(out: Path) -> dict:
    """The one recording's entry of a run's summary: its input and its output folder (DIR
    itself before 0.2, DIR/<name>/ since)."""
    return json.loads((out / "summary.json").read_text())["recordings"][0]


def _record_row(r: dict) -> list:
    return [r["frame"], r["status"], r.get("indices"), r["contacts_px"], r["objective"], r["epsilon"],
            r["form_closure"], r["accessibility_closure"], r["generations"], r.get("stop_reason"),
            r.get("travel_mm"), r.get("warm")]


def _digest(rows) -> str:
    return hashlib.sha256(json.dumps(rows, separators=(",", ":")).encode()).hexdigest()


def _package_commit() -> dict:
    """The package these fingerprints are of: its folder, and the commit of its checkout
    (``+`` when the checkout's ``jaxgrasp/`` differs from it, untracked files included)."""
    import jaxgrasp

    root = Path(jaxgrasp.__file__).resolve().parents[1]
    git = lambda *a: subprocess.run(["git", "-C", str(root), *a], capture_output=True, text=True).stdout.strip()
    commit = git("rev-parse", "--short", "HEAD")
    return {"package": str(root), "commit": commit + ("+" if commit and git("status", "--porcelain", "jaxgrasp") else "")}


def compare(old_path: str, new_path: str) -> int:
    old, new = (json.loads(Path(p).read_text()) for p in (old_path, new_path))
    for label, fp in (("old", old), ("new", new)):  # what each file fingerprinted (older files do not say)
        print(f"{label}: {fp.get('package', '(package not recorded)')} {fp.get('commit', '')}")
    bad = 0
    for name in sorted(set(old["sha256"]) | set(new["sha256"])):
        a, b = old["sha256"].get(name), new["sha256"].get(name)
        if a is None or b is None:
            print(f"{name:<22} only in {'new' if a is None else 'old'}")
            continue
        same = a == b
        n = len(old["sections"][name])
        diff = "" if same else \
            f" ({sum(x != y for x, y in zip(old['sections'][name], new['sections'][name]))} of {n} rows differ)"
        print(f"{name:<22} {n:>4} rows  {'identical' if same else 'DIFFERENT'}{diff}")
        bad += not same
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="write the fingerprints here (JSON)")
    ap.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"), help="compare two fingerprint files")
    ap.add_argument("--skip-cli", action="store_true", help="leave out the CLI runs")
    ap.add_argument("--skip-friction", action="store_true", help="leave out the frictional solvers")
    ap.add_argument("--cpu-devices", type=int, default=0, help="show JAX this many CPU devices (0: its default)")
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _common

    _common.use_checkout()  # JAXGRASP_CHECKOUT=DIR: that checkout's package, before the first import of it
    if args.cpu_devices:
        import jaxgrasp as jg

        jg.use_cpu_cores(args.cpu_devices)
    if args.compare:
        return compare(*args.compare)
    fp = compute(args.skip_cli, args.skip_friction)
    fp.update(_package_commit())
    for name, digest in fp["sha256"].items():
        print(f"{name:<22} {len(fp['sections'][name]):>4} rows  {digest[:16]}")
    out = Path(args.out or Path(__file__).resolve().parents[1] / "results" / "fingerprints.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(fp))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
