"""The compiled programs, compared across commits: the same optimized HLO runs at the same speed.

A restructuring that moves code between modules should leave the programs XLA compiles
unchanged. ``--dump DIR`` runs the project's main programs (``solve_batch`` and ``track``
with the default and the paper config, ``exhaustive``, and the kernels ``paper_objective``,
``form_closure`` and ``epsilon_quality`` on 6,000 and 600,000 quadruples) with XLA's dump
of the optimized HLO into DIR; ``--compare OLD NEW`` compares two dumps program by program,
ignoring what carries no computation: source locations, the names of parameters and the
order of a program's outputs.

    python experiments/programs.py --dump /tmp/hlo_new
    JAXGRASP_CHECKOUT=<old checkout> python experiments/programs.py --dump /tmp/hlo_old
    python experiments/programs.py --compare /tmp/hlo_old /tmp/hlo_new

``--proof-variants OUT.json`` hashes the proof's lowered programs (StableHLO without source
locations, before XLA) over 43 of its static variants (bucket, objective, robust, count,
top_k, incumbent rows, exact_only, tile): identical hashes before and after a restructuring
of ``exact/`` mean the same programs, so the same answers to the bit.

    python experiments/programs.py --proof-variants /tmp/proofs_new.json
    python experiments/programs.py --compare-variants /tmp/proofs_old.json /tmp/proofs_new.json

``--dump`` uses only public names, so it runs unchanged on older commits
(``JAXGRASP_CHECKOUT=<checkout>``: that checkout's package, in the child process too; with
``PYTHONPATH`` alone, a child started from this checkout's root imported this checkout:
its ``sys.path`` starts with the current folder). ``--proof-variants`` needs
``exact.search.exhaustive_packed_program`` (25245a8 on).
"""
from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
from pathlib import Path

_CHILD = """
import sys
sys.path.insert(0, EXPERIMENTS)
import _common
_common.use_checkout()
import jax, jax.numpy as jnp, numpy as np
import jaxgrasp as jg
suite = jg.synthetic_suite(0, n_sequences=4, frames=3)
b = suite.boundaries()
for cfg in (jg.GAConfig(stall_generations=50), jg.GAConfig.paper().replace(stall_generations=50)):
    jax.block_until_ready(jg.solve_batch(b, cfg, jax.random.key(0)))
    jax.block_until_ready(jg.track(suite.sequence_boundaries(), cfg, jax.random.key(0)))
jg.exhaustive(b.select(0))
one = b.select(0)
for n in (6000, 600000):
    q = jnp.asarray(np.random.default_rng(0).integers(0, 200, (n, 4)), jnp.int32)
    for fn in (jg.paper_objective, jg.form_closure, jg.epsilon_quality):
        jax.block_until_ready(jax.jit(fn)(one, q))
"""
#: Programs renamed by a restructuring: old name -> new name.
RENAMED = {"jit__exhaustive_jit": "jit_exhaustive_program"}


def dump(folder: Path) -> None:
    env = dict(os.environ, XLA_FLAGS=f"--xla_dump_to={folder} --xla_dump_hlo_as_text")
    child = _CHILD.replace("EXPERIMENTS", repr(str(Path(__file__).resolve().parent)))
    subprocess.run([sys.executable, "-c", child], check=True, env=env)


def normalize(text: str) -> str:
    """The computation of an optimized HLO module, without names and source locations."""
    lines = [line for line in text.splitlines()
             if not re.match(r"^(FileNames|FunctionNames|FileLocations|StackFrames)$|^\d+ ", line)]
    text = "\n".join(lines)
    for old, new in RENAMED.items():
        text = text.replace(old, new)
    text = re.sub(r",?\s*stack_frame_id=\d+|metadata=\{[^}]*\}", "", text)
    text = re.sub(r"^HloModule \S+", "HloModule", text)
    entry = text[text.index("ENTRY"):]
    for name, index in re.findall(r"%([\w.]+) = [^\n]*? parameter\((\d+)\)", entry):
        text = re.sub(r"%" + re.escape(name) + r"\b", f"%param{index}", text)
    text = re.sub(r"ENTRY %main\.\d+ \([^)]*\)[^{]*", "ENTRY ", text)
    text = re.sub(r"entry_computation_layout=\{[^\n]*?\}, allow", "allow", text)
    # the output tuple's order (a dict of results is flattened by key)
    return "\n".join(sorted(_sorted_tuple(line) for line in text.splitlines()))


def _sorted_tuple(line: str) -> str:
    """A ROOT tuple's element types and operands in sorted order."""
    m = re.match(r"(\s*ROOT %[\w.]+ = )\((.*)\) tuple\((.*)\)(.*)$", line)
    if not m:
        return line
    split = lambda s: sorted(x.strip() for x in re.sub(r"/\*index=\d+\*/", "", s).split(","))  # noqa: E731
    return f"{m[1]}({', '.join(split(m[2]))}) tuple({', '.join(split(m[3]))}){m[4]}"


def programs(folder: Path) -> dict[str, list[str]]:
    out = collections.defaultdict(list)
    files = sorted(folder.glob("*after_optimizations.txt"), key=lambda p: int(re.search(r"module_(\d+)", p.name)[1]))
    for f in files:
        name = re.sub(r"^module_\d+\.", "", f.name).replace(".cpu_after_optimizations.txt", "")
        out[RENAMED.get(name, name)].append(normalize(f.read_text()))
    return out


def compare(old: Path, new: Path) -> int:
    a, b = programs(old), programs(new)
    bad = 0
    for name in sorted(set(a) | set(b)):
        same = sum(x == y for x, y in zip(a.get(name, []), b.get(name, [])))
        total = max(len(a.get(name, [])), len(b.get(name, [])))
        print(f"{name:<40} {same}/{total} identical")
        bad += same != total
    return 1 if bad else 0


def proof_variants(path: Path) -> None:
    """The hashes of the proof's lowered programs over its static variants, into ``path``."""
    import hashlib
    import itertools
    import json

    import numpy as np

    import jaxgrasp as jg
    from jaxgrasp.closure import tolerance
    from jaxgrasp.exact import exhaustive_program
    from jaxgrasp.exact.search import exhaustive_packed_program

    def boundary(n, bucket):
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return jg.Boundary.from_points(np.stack([40 * np.cos(t) * (1 + 0.3 * np.cos(3 * t)), 25 * np.sin(t)], -1),
                                       window=1, bucket=bucket)

    def digest(lowered):
        text = re.sub(r"loc\([^)]*\)", "", lowered.as_text())
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    out = {}
    for bucket, objective, robust, count, top_k, rows in itertools.product(
            (64, 128), ("paper", "epsilon"), (False, True), (False, True), (1, 3), (8, 16)):
        if bucket == 128 and (top_k == 3 or rows == 16):
            continue
        tol = tolerance(3.0, 0.5) if robust else tolerance(0.0, 0.0)
        low = exhaustive_packed_program.lower(
            boundary(50 if bucket == 64 else 100, bucket), np.float32(0.0), tile=16, objective=objective,
            top_k=top_k, robust=robust, tolerance=tol, incumbent=np.full((rows, 4), -1, np.int32), count=count)
        out[f"packed {bucket} {objective} robust={robust} count={count} top_k={top_k} rows={rows}"] = digest(low)
    for robust in (False, True):
        tol = tolerance(3.0, 0.5) if robust else tolerance(0.0, 0.0)
        low = exhaustive_program.lower(boundary(50, 64), np.float32(0.0), tile=16, objective="paper", top_k=1,
                                       exact_only=True, robust=robust, tolerance=tol, incumbent=None, count=True)
        out[f"program exact_only robust={robust}"] = digest(low)
    low = exhaustive_program.lower(boundary(50, 64), np.float32(2.0), tile=8, objective="epsilon", top_k=2)
    out["program tile 8 epsilon top 2 no incumbent"] = digest(low)
    path.write_text(json.dumps(out, indent=1))
    print(f"{len(out)} programs -> {path}")


def compare_variants(old: Path, new: Path) -> int:
    import json
    a, b = json.loads(old.read_text()), json.loads(new.read_text())
    differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    print(f"{len(a) - len(differ)}/{len(a)} identical" + "".join(f"\n  differs: {k}" for k in differ))
    return 1 if differ else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dump", type=Path, help="run the programs and dump their optimized HLO here")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("OLD", "NEW"))
    ap.add_argument("--proof-variants", type=Path, metavar="OUT", help="hash the proof's lowered variants into OUT")
    ap.add_argument("--compare-variants", nargs=2, type=Path, metavar=("OLD", "NEW"))
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _common

    _common.use_checkout()  # JAXGRASP_CHECKOUT=DIR: that checkout's package (the proof variants)
    if args.proof_variants:
        proof_variants(args.proof_variants)
    if args.compare_variants:
        return compare_variants(*args.compare_variants)
    if args.dump:
        dump(args.dump)
    if args.compare:
        return compare(*args.compare)
    return 0


if __name__ == "__main__":
    sys.exit(main())
