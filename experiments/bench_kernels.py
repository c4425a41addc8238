"""Kernel throughput and the accessibility test against the exact test.

1. Objective evaluations per second (jit(paper_objective) on one 226-point polygon) for
   batches of 60, 6,000 and 600,000 random quadruples, after compile; also the exact
   form-closure test alone and a vmapped batch of boundaries.
2. How often the paper's accessibility test and the exact form-closure test disagree on
   random quadruples of the synthetic suite, with an example where they differ.
3. The GA's evaluation of one pool generation (64 frames x 60 genomes of the synthetic
   suite) inside a compiled loop, as ``solve_batch`` runs it, with the contact fields
   gathered from a ``RowTable`` (one row gather per contact, fused with the maths) and
   from a ``ColumnTable`` (a contiguous gather per field, then the maths): microseconds
   per generation, median of repeated 200-generation loops.

Prints tables and writes results/bench_kernels.json.

    python experiments/bench_kernels.py [--repeats 50]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402

import jaxgrasp as jg  # noqa: E402

TARGETS = {600_000: 100e6, 6_000: 30e6}


def polygon_226() -> np.ndarray:
    """A 226-point irregular polygon (a synthetic-suite shape resampled to 226 points)."""
    from jaxgrasp.shapes import sample_polygon, starting_polygon

    verts = starting_polygon(np.random.default_rng(3), "polygon")
    pts = sample_polygon(verts, 0.5)
    keep = np.linspace(0, len(pts), 226, endpoint=False).astype(int)
    return pts[keep]


def throughput(repeats: int) -> list[dict]:
    b = jg.Boundary.from_points(polygon_226())
    assert int(b.count) == 226
    rng = np.random.default_rng(0)
    objective = jax.jit(jg.paper_objective)
    closure = jax.jit(jg.form_closure)
    rows = []
    for n in (60, 6_000, 600_000):
        idx = jnp.asarray(rng.integers(0, 226, (n, 4)), jnp.int32)
        for name, fn in (("paper_objective", objective), ("form_closure", closure)):
            times = _common.time_call(lambda: fn(b, idx).block_until_ready(), repeats=repeats, warmup=3,
                                      min_seconds=0.5)
            med = float(np.median(times))
            row = {"kernel": name, "quadruples": n, "median_ms": med * 1e3,
                   "evals_per_s": n / med, "p10_evals_per_s": n / float(np.percentile(times, 90))}
            if name == "paper_objective" and n in TARGETS:
                row["target"] = TARGETS[n]
                row["pass"] = bool(row["evals_per_s"] >= TARGETS[n])
            rows.append(row)
    # a generation of 200 frames: vmap over boundaries, 60 genomes each
    suite = jg.synthetic_suite(0)
    bs = suite.boundaries()
    idx = jnp.asarray(rng.integers(0, 140, (bs.points.shape[0], 60, 4)), jnp.int32)
    fn = jax.jit(jax.vmap(jg.paper_objective))
    times = _common.time_call(lambda: fn(bs, idx).block_until_ready(), repeats=repeats, warmup=3, min_seconds=0.5)
    n = idx.shape[0] * idx.shape[1]
    rows.append({"kernel": "vmap paper_objective (200 frames x 60)", "quadruples": n,
                 "median_ms": float(np.median(times)) * 1e3, "evals_per_s": n / float(np.median(times)),
                 "p10_evals_per_s": n / float(np.percentile(times, 90))})
    return rows


def pool_gather(repeats: int, slots: int = 64, generations: int = 200) -> list[dict]:
    """Section 3: ``ga.evaluate`` of slots x 60 genomes a generation, in a fori_loop."""
    from jaxgrasp import contacts, ga

    bs = jg.synthetic_suite(0).boundaries()
    n, bucket = bs.points.shape[:2]
    config = jg.GAConfig.paper()
    structure, params = config.structure(), config.params()
    frames = jnp.arange(slots, dtype=jnp.int32) * (n // slots)
    rng = np.random.default_rng(2)
    counts = np.asarray(bs.count)[np.asarray(frames)]
    genomes = jnp.asarray((rng.random((slots, 60, 4)) * counts[:, None, None]).astype(np.int32))
    tables = {"RowTable": contacts.RowTable(contacts.contact_table(bs).reshape(n * bucket, -1), None),
              "ColumnTable": contacts.ColumnTable(contacts.contact_columns(bs), None)}

    def loop(table):
        def fitness(g, f):  # one slot's genomes on frame f, as in the pool
            frame = contacts.BoundaryScalars(bs.count[f], bs.rho[f])
            return ga.evaluate(frame, g, params, structure, table._replace(offset=f * bucket), in_range=True)[1]

        def run(genomes):
            def body(i, carry):
                g, total = carry
                g = jnp.where(g + 1 < counts[:, None, None], g + 1, 0)  # new genomes each generation
                return g, total + jax.vmap(fitness)(g, frames)
            return jax.lax.fori_loop(0, generations, body, (genomes, jnp.zeros((slots, 60))))[1]
        return jax.jit(run)

    rows, out = [], {}
    for name, table in tables.items():
        fn = loop(table)
        out[name] = np.asarray(fn(genomes))
        times = _common.time_call(lambda: fn(genomes).block_until_ready(), repeats=max(3, repeats // 10),
                                  warmup=1, min_seconds=0.5)
        rows.append({"table": name, "genomes_per_generation": slots * 60,
                     "us_per_generation": float(np.median(times)) / generations * 1e6})
    assert np.array_equal(out["RowTable"], out["ColumnTable"]), "the two gathers disagree"
    rows[1]["speedup_vs_RowTable"] = rows[0]["us_per_generation"] / rows[1]["us_per_generation"]
    return rows


def disagreement(n_per_shape: int = 5000) -> dict:
    suite = jg.synthetic_suite(0)
    bs = suite.boundaries()
    rng = np.random.default_rng(1)
    counts = np.asarray(bs.count)
    idx = (rng.random((len(counts), n_per_shape, 4)) * counts[:, None, None]).astype(np.int32)
    exact = np.asarray(jax.jit(jax.vmap(jg.form_closure))(bs, jnp.asarray(idx)))
    access = np.asarray(jax.jit(jax.vmap(jg.accessibility_closure))(bs, jnp.asarray(idx)))
    distinct = np.array([[len(set(q)) == 4 for q in shape] for shape in idx])
    exact, access = exact[distinct], access[distinct]
    only_access = access & ~exact
    only_exact = exact & ~access
    # an example: on shape 0, the first quadruple the accessibility test accepts but the exact one rejects
    ex = None
    e0 = np.asarray(jg.form_closure(bs.select(0), jnp.asarray(idx[0])))
    a0 = np.asarray(jg.accessibility_closure(bs.select(0), jnp.asarray(idx[0])))
    hits = np.where(a0 & ~e0 & distinct[0])[0]
    if len(hits):
        q = idx[0, hits[0]]
        ex = {"shape": 0, "kind": suite.kinds[0], "indices": q.tolist(),
              "cofactors": np.asarray(jg.closure_cofactors(bs.select(0), jnp.asarray(q))).round(4).tolist(),
              "moments": np.asarray(bs.select(0).moments)[q].round(3).tolist()}
    return {
        "quadruples": int(exact.size),
        "exact_closure_rate": float(exact.mean()),
        "accessibility_closure_rate": float(access.mean()),
        "disagreement_rate": float((exact != access).mean()),
        "accessibility_only_rate": float(only_access.mean()),
        "exact_only_rate": float(only_exact.mean()),
        "accessibility_false_positive_given_access": float(only_access.sum() / max(access.sum(), 1)),
        "example_accessibility_yes_exact_no": ex,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args(argv)
    rows = throughput(args.repeats)
    _common.print_table(rows, ["kernel", "quadruples", "median_ms", "evals_per_s", "p10_evals_per_s", "target", "pass"])
    dis = disagreement()
    print("\naccessibility (paper) vs exact form closure on random quadruples of the 200 synthetic shapes:")
    _common.print_table([{k: v for k, v in dis.items() if k != "example_accessibility_yes_exact_no"}])
    print("example:", dis["example_accessibility_yes_exact_no"])
    pool = pool_gather(args.repeats)
    print("\nGA evaluation of one pool generation inside a compiled loop (solve_batch's gather):")
    _common.print_table(pool, ["table", "genomes_per_generation", "us_per_generation", "speedup_vs_RowTable"])
    path = _common.write_json("bench_kernels.json", {"throughput": rows, "accessibility_vs_exact": dis,
                                                     "pool_gather": pool})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
