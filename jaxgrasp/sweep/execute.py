"""One chunk of a sweep: its rows' boundaries, per-frame parameters and keys, one
``solve_batch`` call, and the rows (an exact chunk is proved instead: ``prove``).

:func:`execute_chunk` is a pure function of its task and the shapes (a row's key comes
from the sweep's seed, the row's seed and its shape id alone), so a row is the same
whatever chunk it ran in, on whatever backend; only its ``seconds`` differ. The first
chunk of a compiled shape is preceded by a one-generation call that compiles it, timed
apart (``compile_seconds``).
"""
from __future__ import annotations

import hashlib
import math
import time
from typing import NamedTuple

import jax
import numpy as np

from ..ga import GAConfig, GAParams, solve_batch
from ..ga.config import STOP_REASONS
from .plan import ChunkTask
from .shapes import ShapeSet
from .spec import GA_FIELDS

__all__ = ["ChunkResult", "answer_row", "execute_chunk", "json_number", "row_keys", "shape_word"]

# compiled shapes of this process: (structure, bucket, frames, slots, masked, devices)
_COMPILED: set = set()


class ChunkResult(NamedTuple):
    """What a chunk gives back.

    Fields:
      rows: one dict per row of the task, in its order (the table's columns, without the
        optimum and the gap: the runner adds those).
      stats: the chunk's ``chunk``, ``group``, ``bucket``, ``frames``, ``rows``,
        ``compile_seconds``, ``solve_seconds``, ``generations``, ``evaluations`` and
        ``solver`` (an exact chunk's also ``proofs``).
    """

    rows: list
    stats: dict


def shape_word(shape_id: str) -> int:
    """A 32-bit word of a shape id (the first bytes of its SHA-256): what a row's key is
    folded with, so that it does not depend on where the shape sits in a chunk.

    >>> shape_word("synthetic:0") == shape_word("synthetic:0") != shape_word("synthetic:1")
    True
    """
    return int.from_bytes(hashlib.sha256(shape_id.encode()).digest()[:4], "little")


@jax.jit
def _fold(base, seeds, words):
    return jax.vmap(lambda s, w: jax.random.fold_in(jax.random.fold_in(base, s), w))(seeds, words)


def row_keys(sweep_seed: int, seeds, shape_ids) -> jax.Array:
    """One jax.random key per row: ``fold_in(fold_in(key(sweep_seed), seed), shape_word(id))``.

    Args:
      sweep_seed: the sweep's seed.
      seeds: the rows' GA seeds.
      shape_ids: the rows' shape ids.

    Returns:
      (F,) typed keys.
    """
    words = np.asarray([shape_word(s) for s in shape_ids], np.uint32)
    return _fold(jax.random.key(int(sweep_seed)), np.asarray(seeds, np.uint32), words)


def execute_chunk(task: ChunkTask, shapes: ShapeSet) -> ChunkResult:
    """Run one chunk: its rows as the frames of one ``solve_batch`` call, or, for
    ``task.solver == "exact"``, its shapes proved (``prove.prove_chunk``); a frictional
    task's rows frame by frame (``friction_rows.friction_chunk``).

    Args:
      task: the chunk (``plan.ChunkTask``).
      shapes: the sweep's shapes (holds every shape id of the task).

    Returns:
      A :class:`ChunkResult`.
    """
    if task.problems is not None:
        # friction_rows imports ChunkResult from here: imported on use
        from .friction_rows import friction_chunk

        return friction_chunk(task, shapes)
    if task.solver == "exact":
        # prove imports ChunkResult from here: imported on use
        from .prove import prove_chunk

        return prove_chunk(task, shapes)
    n = len(task.rows)
    fill = [task.rows[-1]] * (task.frames - n)  # copies of the last row, run one generation
    rows = list(task.rows) + fill
    configs = {c: GAConfig(**fields) for c, fields in task.configs.items()}
    structures = {cfg.structure() for cfg in configs.values()}
    if len(structures) != 1:
        raise ValueError(f"chunk {task.chunk} mixes {len(structures)} GA structures")
    first = next(iter(configs.values()))
    order = sorted(configs)
    per_config = [configs[c].params() for c in order]
    at = np.searchsorted(order, [c for c, _, _ in rows])
    params = GAParams(*(np.stack(vals)[at] for vals in zip(*per_config)))
    limit = params.max_generations.copy()
    limit[n:] = 1
    params = params._replace(max_generations=limit)
    sids = [s for _, s, _ in rows]
    boundaries = shapes.batch(sids)
    keys = row_keys(task.sweep_seed, [seed for _, _, seed in rows], sids)

    compile_seconds = 0.0
    signature = (first.structure(), task.bucket, task.frames, task.slots, bool(boundaries.all_graspable()),
                 jax.local_device_count())
    if signature not in _COMPILED:  # one generation compiles the programs; its time is not the GA's
        t0 = time.perf_counter()
        once = params._replace(max_generations=np.ones_like(limit))
        jax.block_until_ready(solve_batch(boundaries, first, keys, params=once, slots=task.slots))
        compile_seconds = time.perf_counter() - t0
        _COMPILED.add(signature)
    t0 = time.perf_counter()
    out = jax.block_until_ready(solve_batch(boundaries, first, keys, params=params, slots=task.slots))
    wall = time.perf_counter() - t0
    out = jax.tree_util.tree_map(lambda x: None if x is None else np.asarray(x)[:n], out)

    gens = out.generations.astype(np.float64)
    share = wall * gens / max(float(gens.sum()), 1.0)  # the call's time split by generations
    result = []
    for j, (c, sid, seed) in enumerate(task.rows):
        cfg = configs[c]
        row = answer_row(c, sid, seed, cfg, "ga", shapes, task.bucket, out, j)
        row.update(
            generations=int(out.generations[j]),
            stop_reason=STOP_REASONS.get(int(out.stop_reason[j]), str(int(out.stop_reason[j]))),
            evaluations=int(out.generations[j]) * cfg.generation_size,
            indices=[int(i) for i in out.indices[j]], seconds=round(float(share[j]), 6), n_feasible=None,
            closing_bound=None, boxes_opened=None)
        result.append(row)
    m = first.generation_size
    stats = {"chunk": task.chunk, "group": task.group, "bucket": task.bucket, "frames": task.frames, "rows": n,
             "compile_seconds": round(compile_seconds, 4), "solve_seconds": round(wall, 4),
             "generations": int(gens.sum()), "evaluations": int(gens.sum()) * m, "solver": "ga"}
    return ChunkResult(result, stats)


def answer_row(config: int, shape: str, seed: int, cfg: GAConfig, solver: str, shapes: ShapeSet, bucket: int,
               out, j: int, problem=None) -> dict:
    """The columns a row shares whatever planned it: its key, its configuration's fields,
    its shape, and the answer ``j`` of ``out`` (a batch ``SolveResult`` or
    ``ExhaustiveResult``, or a frictional frame's arrays): the score is its ``value``, the
    configured objective's (eq. 2's value, or epsilon for the epsilon objective), as the
    optimum's is (``OptimumCache``). ``problem``: a frictional row's ``GraspProblem`` (its
    fingers, friction, objective, tolerances and separation are the row's), else None (four
    frictionless fingers, the config's)."""
    score = out.value[j]
    row = {"config": config, "shape": shape, "seed": seed}
    row.update((name, getattr(cfg, name)) for name in GA_FIELDS)
    fingers, friction = (4, 0.0) if problem is None else (problem.fingers, problem.friction)
    if problem is not None:
        row.update(objective=problem.objective, normal_tolerance_deg=problem.normal_tolerance_deg,
                   slide_tolerance_mm=problem.slide_tolerance_mm, min_separation_mm=problem.min_separation_mm)
    row.update(
        solver=solver, fingers=fingers, friction=friction, points=shapes.points(shape), bucket=bucket,
        score=json_number(score),
        value=json_number(out.value[j]), penalized=json_number(out.objective[j]), feasible=bool(out.feasible[j]),
        violations=int(out.violations[j]), epsilon=json_number(out.epsilon[j]),
        robust_margin=json_number(out.robust_margin[j]), form_closure=bool(out.form_closure[j]))
    return row


def json_number(x) -> float | None:
    """A float for JSON (non-finite: None)."""
    v = float(x)
    return v if math.isfinite(v) else None
