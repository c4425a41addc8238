"""``exhaustive``: the whole enumeration as one compiled program, and its host-side API."""
from __future__ import annotations

import math
import time
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import TURN_REACH_MM, Boundary
from ..checks import check_boundary
from ..closure import FORM_CLOSURE_TOL, Tolerance, epsilon_of_contacts, margin_of_contacts, point_reach, tolerance
from ..contacts import gather_contacts
from ..objective import COLLINEAR_RTOL, PAPER_EPS, penalized, terms_of_contacts
from .boxes import box_candidates, count_box, dense_box, exact_box, merge_candidates
from .tiles import add_count, binomials, colex_decode, rank3, u64
from .triples import CACHE_CHUNK, TilePoints, build_cache, float_max, materialized, triple_tensors

OBJECTIVES = ("paper", "epsilon")
#: Default tile (box edge) T: boxes of T^4 = 65,536 quadruple slots.
DEFAULT_TILE = 16
#: The largest tile: the bits of a tile are packed into a uint32 word.
MAX_TILE = 32
#: The largest bucket :func:`exhaustive` accepts (its triple cache is ~330 MB at T = 16).
MAX_EXHAUSTIVE_BUCKET = 1024
#: The most memory the tables may take (a smaller tile means more boxes).
MAX_TABLE_BYTES = 768 * 2**20


class ExhaustiveResult(NamedTuple):
    """The global optimum of one boundary, and counts over all quadruples (host values).

    Fields:
      indices: (4,) int32, the optimal quadruple, sorted (i < j < k < l).
      objective: the paper's f of it (value + violations * -1e20).
      value: the feasible part of f, (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01).
      violations: u1 + u2 + u3 + u4 + u5 (0 = feasible).
      feasible: violations == 0: the optimum meets every constraint (separation, robust
        closure with a tolerance, ...); False when no quadruple does.
      form_closure: the exact test.
      epsilon: its Ferrari-Canny quality.
      robust_margin: epsilon - the largest wrench perturbation of the tolerance (> 0: it
        stays in form closure under it; epsilon itself without a tolerance).
      n_quadruples: C(N, 4).
      n_feasible: the number of feasible quadruples.
      n_within_1pct: feasible quadruples whose maximized quantity (the value, or epsilon for
        ``objective="epsilon"``) is >= opt - 0.01 |opt| (float32), the optimum included; 0
        when nothing is feasible.
      seconds: wall time of the call (compilation included on a first call).
      top_indices: (top_k, 4) the best ``top_k`` quadruples, best first (row 0 is
        ``indices``); rows of -1 where fewer quadruples exist.
      top_fitness: (top_k,) their fitness (``objective.fitness``): the value (or epsilon)
        when feasible, else -1e20 * violations; -inf for missing rows.
    """

    indices: np.ndarray
    objective: float
    value: float
    violations: int
    feasible: bool
    form_closure: bool
    epsilon: float
    robust_margin: float
    n_quadruples: int
    n_feasible: int
    n_within_1pct: int
    seconds: float
    top_indices: np.ndarray
    top_fitness: np.ndarray


def table_bytes(bucket: int, tile: int) -> int:
    """The memory of the triple cache and the box tables of a bucket."""
    n_tiles = -(-bucket // tile)
    triples = -(-math.comb(n_tiles + 2, 3) // CACHE_CHUNK) * CACHE_CHUNK
    return triples * (tile**3 + 12 * tile**2 + 4) + 40 * math.comb(n_tiles + 3, 4)


@partial(jax.jit, static_argnames=("tile", "objective", "top_k", "exact_only", "robust"))
def exhaustive_program(boundary: Boundary, min_separation_mm, tile: int, objective: str,
                       top_k: int = 1, exact_only: bool = False, robust: bool = False,
                       tolerance: Tolerance | None = None) -> dict:
    """The whole enumeration (see the package docstring), as device values: the optimum,
    the top list, counts as (lo, hi) uint32 words, and the numbers of boxes each path took.
    ``exact_only`` (testing) sends every box through objective.terms_of_contacts. With
    ``robust``, feasibility includes robust closure under ``tolerance``: every box whose
    bits allow a closed quadruple is then evaluated quadruple by quadruple (the dense
    path), since the margin depends on all four contacts."""
    bucket = boundary.points.shape[-2]
    n_tiles_max = -(-bucket // tile)
    padded = n_tiles_max * tile
    count = boundary.count
    rho = boundary.rho
    f32 = jnp.float32
    take = jnp.arange(padded, dtype=jnp.int32) % count
    graspable = boundary.graspable[take]
    columns = [boundary.points[take, 0], boundary.points[take, 1], boundary.normals[take, 0],
               boundary.normals[take, 1], boundary.moments[take], graspable.astype(f32)]
    pts = TilePoints(jnp.stack(columns, axis=-1).reshape(n_tiles_max, tile, len(columns)))
    min_sep = jnp.asarray(min_separation_mm, f32)
    min_sep2 = jnp.square(min_sep)
    valid_pt = jnp.arange(padded) < count
    # collinearity pre-test: |cross| <= RTOL * max_d2 (the quadruple's) <= RTOL * D2
    px, py = columns[0], columns[1]
    d2 = jnp.square(px[:, None] - px[None, :]) + jnp.square(py[:, None] - py[None, :])
    d2max = jnp.max(jnp.where(valid_pt[:, None] & valid_pt[None, :], d2, 0.0))
    flat_tol = 2.0 * COLLINEAR_RTOL * d2max
    am = jnp.abs(columns[4])
    sg = (columns[4] < 0).astype(jnp.int32) - (columns[4] > 0).astype(jnp.int32)
    robust_tol = tolerance if robust else None
    if robust:  # every point's bound on its wrench's perturbation
        eta = jnp.where(valid_pt, point_reach(boundary, tolerance)[take], jnp.inf)

    n_tiles = (count + tile - 1) // tile
    tables4 = [jnp.asarray(binomials(n_tiles_max + 3, r)) for r in (4, 3, 2, 1)]
    tables3 = [jnp.asarray(binomials(n_tiles_max + 2, r)) for r in (3, 2, 1)]
    n_boxes_max = math.comb(n_tiles_max + 3, 4)
    n_triples_max = math.comb(n_tiles_max + 2, 3)
    n_boxes = tables4[0][n_tiles + 3]
    n_triples = tables3[0][n_tiles + 2]

    tensors = partial(triple_tensors, pts, tile=tile, rho=rho, count=count, min_sep2=min_sep2,
                      flat_tol=flat_tol, objective=objective)
    cache = build_cache(n_triples, n_triples_max, tables3, tile, tensors, objective)

    # every box, its tile triples and its bound, best bound first
    boxes = jnp.stack(colex_decode(jnp.arange(n_boxes_max, dtype=jnp.int32), tables4), axis=-1)
    bi, bj, bk, bl = (boxes[:, q] for q in range(4))
    ranks = jnp.stack([rank3(bi, bj, bk, tables3), rank3(bi, bj, bl, tables3),
                       rank3(bi, bk, bl, tables3), rank3(bj, bk, bl, tables3)], axis=-1)
    if objective == "paper":  # f <= (|m_i| + |m_j| + |m_k| + |m_l|) / 0.01, over points that may be contacts
        tile_max = jnp.max(jnp.where(graspable, am, 0.0).reshape(n_tiles_max, tile), axis=1)
        bound = jnp.sum(tile_max[boxes], axis=1) / PAPER_EPS
    else:  # epsilon <= the smallest of the four triples' largest face epsilon
        bound = jnp.min(cache.top[ranks], axis=1)
    bound = bound + 1e-5 * jnp.abs(bound)
    live_box = jnp.arange(n_boxes_max) < n_boxes
    bound = jnp.where(live_box, bound, -jnp.inf)
    order = jnp.argsort(-bound, stable=True).astype(jnp.int32)

    def key_parts(box, tile):
        """The objective of every quadruple of a box, (l, i, j, k) layout."""
        if objective == "paper":
            sl = lambda a, t: jax.lax.dynamic_slice_in_dim(a, t * tile, tile)
            ai, aj, ak, al = (sl(am, t) for t in box)
            si, sj, sk, s_l = (sl(sg, t) for t in box)
            total = ((ai[None, :, None, None] + aj[None, None, :, None]) + ak[None, None, None, :]) \
                + al[:, None, None, None]
            diff = ((si[None, :, None, None] + sj[None, None, :, None]) + sk[None, None, None, :]) \
                + s_l[:, None, None, None]
            return total / (diff.astype(f32) + PAPER_EPS)
        i, j, k, l = box
        faces = lambda: [tensors(t).part for t in ((i, j, k), (i, j, l), (i, k, l), (j, k, l))]
        e3, e2, e1, e0 = materialized(faces, i >= 0)  # T^3 each, not per quadruple
        e3 = jnp.transpose(e3, (1, 2, 0))[None]  # (1, i, j, k): |c_3| / face (i, j, k)
        e2 = e2[:, :, :, None]  # (l, i, j, 1)
        e1 = e1[:, :, None, :]  # (l, i, 1, k)
        e0 = e0[:, None, :, :]  # (l, 1, j, k)
        return jnp.minimum(jnp.minimum(e0, e1), jnp.minimum(e2, e3))

    face_tensors = partial(triple_tensors, pts, tile=tile, rho=rho, count=count, min_sep2=min_sep2,
                           flat_tol=flat_tol, objective="epsilon")

    def robust_ok(box):
        """Robust closure of every quadruple of a box, (l, i, j, k): its smallest face
        distance (the epsilon of a closed one) beyond the largest eta of its contacts."""
        i, j, k, l = box
        faces = lambda: [face_tensors(t).part for t in ((i, j, k), (i, j, l), (i, k, l), (j, k, l))]
        e3, e2, e1, e0 = materialized(faces, i >= 0)
        smallest = jnp.minimum(jnp.minimum(e0[:, None, :, :], e1[:, :, None, :]),
                               jnp.minimum(e2[:, :, :, None], jnp.transpose(e3, (1, 2, 0))[None]))
        sl = lambda t: jax.lax.dynamic_slice_in_dim(eta, t * tile, tile)
        hi, hj, hk, h_l = (sl(t) for t in box)
        largest = jnp.maximum(jnp.maximum(hi[None, :, None, None], hj[None, None, :, None]),
                              jnp.maximum(hk[None, None, None, :], h_l[:, None, None, None]))
        return smallest > largest

    def dense(rk, box):
        feasible, key = dense_box(cache, rk, box, key_parts)
        if robust:
            feasible = feasible & jnp.transpose(robust_ok(box), (1, 2, 3, 0))
        return feasible, key

    def exact(box):
        return exact_box(boundary, box, tile, count, min_sep, objective, robust=robust_tol)

    def offer(feasible, key, box, best_keys, best_idx):
        """Merge a box's best quadruples into the running list if its maximum reaches the
        list's last key."""
        def merge(_):
            vals, idx = box_candidates(feasible, key, box, tile, top_k)
            return merge_candidates(best_keys, best_idx, vals, idx)

        kmax = float_max(jnp.where(feasible, key, -jnp.inf))
        return jax.lax.cond(kmax >= best_keys[-1], merge, lambda _: (best_keys, best_idx), None)

    big = jnp.iinfo(jnp.int32).max

    # ---------------- pass 1: counts and the best feasible quadruples
    def body1(b, carry):
        lo, hi, n_exact, n_dense, best_keys, best_idx = carry
        rank = order[b]
        box = boxes[rank]
        rk = ranks[rank]
        n, unsure = count_box(cache, rk)
        if exact_only:
            unsure = jnp.bool_(True)

        def slow(_):
            f, k = exact(box)
            bk, bidx = offer(f, k, box, best_keys, best_idx)
            return jnp.sum(f, dtype=jnp.int32), bk, bidx, jnp.int32(0)

        def quick(_):
            def scan(_):
                f, k = dense(rk, box)
                bk, bidx = offer(f, k, box, best_keys, best_idx)
                return jnp.sum(f, dtype=jnp.int32) if robust else n, bk, bidx, jnp.int32(1)

            # robust: the bits count closed quadruples, the dense pass the robust ones
            hopeful = (n > 0) & ((bound[rank] >= best_keys[-1]) | robust)
            return jax.lax.cond(hopeful, scan, lambda _: (jnp.int32(0) if robust else n, best_keys, best_idx,
                                                          jnp.int32(0)), None)

        n, best_keys, best_idx, used = jax.lax.cond(unsure, slow, quick, None)
        lo, hi = add_count(lo, hi, n)
        return lo, hi, n_exact + unsure.astype(jnp.int32), n_dense + used, best_keys, best_idx

    init = (jnp.uint32(0), jnp.uint32(0), jnp.int32(0), jnp.int32(0),
            jnp.full((top_k,), -jnp.inf, f32), jnp.full((top_k, 4), big, jnp.int32))
    lo, hi, n_exact, n_dense, best_keys, best_idx = jax.lax.fori_loop(0, n_boxes, body1, init)
    any_feasible = (lo > 0) | (hi > 0)

    # ---------------- pass 2: feasible quadruples within 1% of the optimum, over the
    # boxes whose bound reaches the threshold (they come first in ``order``)
    best = best_keys[0]
    threshold = best - 0.01 * jnp.abs(best)

    def cond2(carry):
        b = carry[0]
        return any_feasible & (b < n_boxes) & (bound[order[jnp.minimum(b, n_boxes_max - 1)]] >= threshold)

    if objective == "epsilon" and not robust:  # epsilon >= t iff all four faces reach t: count bits
        count_cache = build_cache(n_triples, n_triples_max, tables3, tile,
                                   partial(tensors, threshold=threshold), objective, reuse=cache)
    else:
        count_cache = cache

    def body2(carry):
        b, lo2, hi2 = carry
        rank = order[b]
        box = boxes[rank]
        rk = ranks[rank]
        n, unsure = count_box(count_cache, rk)
        if exact_only:
            unsure = jnp.bool_(True)

        def within(fk):
            f, k = fk
            return jnp.sum(f & (k >= threshold), dtype=jnp.int32)

        if objective == "epsilon" and not robust:
            fast = lambda _: n
        else:
            fast = lambda _: jax.lax.cond(n > 0, lambda _: within(dense(rk, box)), lambda _: jnp.int32(0), None)
        c = jax.lax.cond(unsure, lambda _: within(exact(box)), fast, None)
        lo2, hi2 = add_count(lo2, hi2, c)
        return b + 1, lo2, hi2

    n_pass2, lo2, hi2 = jax.lax.while_loop(cond2, body2, (jnp.int32(0), jnp.uint32(0), jnp.uint32(0)))

    # ---------------- nothing feasible: rank all by violations (exact, slow)
    def rank_all(_):
        def body3(b, carry):
            bk, bidx = carry
            box = boxes[b]
            valid, key = exact_box(boundary, box, tile, count, min_sep, objective, rank_all=True, robust=robust_tol)
            return offer(valid, key, box, bk, bidx)

        return jax.lax.fori_loop(0, n_boxes, body3, init[4:])

    best_keys, best_idx = jax.lax.cond(any_feasible, lambda _: (best_keys, best_idx), rank_all, None)
    best_idx = jnp.where(jnp.isfinite(best_keys)[:, None], best_idx, -1)

    top = jnp.maximum(best_idx[0], 0)
    con = gather_contacts(boundary, top, turn=True)
    terms = terms_of_contacts(con, rho, min_sep, FORM_CLOSURE_TOL, robust=robust_tol)
    epsilon = epsilon_of_contacts(con, rho)
    margin = margin_of_contacts(con, rho, robust_tol, epsilon)
    return dict(
        indices=best_idx[0],
        objective=penalized(terms),
        value=terms.value,
        violations=terms.violations,
        form_closure=terms.form_closure,
        epsilon=epsilon,
        robust_margin=margin,
        top_fitness=best_keys,
        top_indices=best_idx,
        n_feasible=(lo, hi),
        n_within=(lo2, hi2),
        n_boxes=n_boxes,
        n_triples=n_triples,
        n_exact_boxes=n_exact,
        n_dense_boxes=n_dense,
        n_pass2_boxes=n_pass2,
    )


def exhaustive(
    boundary: Boundary,
    objective: str = "paper",
    *,
    min_separation_mm: float = 0.0,
    normal_tolerance_deg: float = 0.0,
    slide_tolerance_mm: float = 0.0,
    tile: int = DEFAULT_TILE,
    top_k: int = 1,
) -> ExhaustiveResult:
    """The global optimum over all C(N, 4) quadruples i < j < k < l of one boundary.

    The ranking is the GA's (objective.fitness): feasible grasps (u1..u5 all 0,
    ``min_separation_mm`` included) by the paper's value (eq. 2) or, with
    ``objective="epsilon"``, by the Ferrari-Canny epsilon quality; every feasible grasp
    ranks above every infeasible one, and those rank by their number of violations. Ties
    go to the lexicographically smallest quadruple. One compiled program per (bucket,
    tile, objective, top_k); N and the separation are traced, so another boundary of
    the same bucket reuses it. Memory stays below ~50 MB for a 512-point bucket.

    Args:
      boundary: one (unbatched) ``Boundary`` (bucket <= 1024 points).
      objective: ``"paper"`` (maximize the paper's f) or ``"epsilon"`` (maximize epsilon
        among feasible grasps).
      min_separation_mm: the smallest distance between two contacts (as in GAConfig).
      normal_tolerance_deg, slide_tolerance_mm: robust closure, as in GAConfig: a feasible
        grasp stays in form closure under these perception errors (0, 0: the exact test;
        otherwise every box with a closed quadruple is scanned quadruple by quadruple).
      tile: the tile T: the quadruples are enumerated in boxes of T^4 slots (tiles
        I <= J <= K <= L); 1 <= T <= 32, default 16 (65,536 slots a box, the fastest
        measured on a CPU: docs/performance.md, "Exhaustive"). Any T gives the same
        answer (T need not divide N).
      top_k: also return the ``top_k`` best quadruples (``top_indices``, ``top_fitness``).

    Returns:
      An :class:`ExhaustiveResult` of host values.

    Raises:
      TypeError: if ``boundary`` is not a ``Boundary``.
      ValueError: for an unknown objective, a batched boundary, a bucket above 1024, or
        a tile or top_k out of range.

    >>> import jaxgrasp as jg
    >>> pts = [[x, 0] for x in range(0, 40, 4)] + [[40, y] for y in range(0, 24, 4)] + \\
    ...       [[40 - x, 24] for x in range(0, 40, 4)] + [[0, 24 - y] for y in range(0, 24, 4)]
    >>> r = exhaustive(jg.Boundary.from_points(pts, window=1))  # a 40 x 24 mm rectangle
    >>> r.n_quadruples, r.n_feasible, r.violations, r.value
    (35960, 1849, 0, 4800.0)
    >>> r.indices.tolist(), r.n_within_1pct  # two mirror-image optima: the smaller is kept
    ([1, 15, 17, 31], 2)
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
    check_boundary("exhaustive", boundary, (2,), hint="index a batch with .select(i)")
    if boundary.bucket > MAX_EXHAUSTIVE_BUCKET:
        raise ValueError(
            f"exhaustive accepts buckets up to {MAX_EXHAUSTIVE_BUCKET} points, got {boundary.bucket}; "
            "resample the boundary to fewer points"
        )
    if not isinstance(tile, (int, np.integer)) or isinstance(tile, bool) or not 1 <= tile <= MAX_TILE:
        raise ValueError(f"tile must be an integer in [1, {MAX_TILE}], got {tile!r}")
    if not isinstance(top_k, (int, np.integer)) or isinstance(top_k, bool) or top_k < 1:
        raise ValueError(f"top_k must be a positive integer, got {top_k!r}")
    ms = float(min_separation_mm)
    if not math.isfinite(ms) or ms < 0:
        raise ValueError(f"min_separation_mm must be a finite number >= 0, got {min_separation_mm!r}")
    need = table_bytes(boundary.bucket, int(tile))
    if need > MAX_TABLE_BYTES:
        raise ValueError(
            f"tile {tile} on a {boundary.bucket}-point bucket needs {need / 2**20:.0f} MB of "
            f"tables (limit {MAX_TABLE_BYTES / 2**20:.0f} MB): use a larger tile"
        )
    if not 0 <= float(normal_tolerance_deg) < 90 or not 0 <= float(slide_tolerance_mm) <= TURN_REACH_MM:
        raise ValueError(f"normal_tolerance_deg must be in [0, 90) and slide_tolerance_mm in [0, {TURN_REACH_MM}], "
                         f"got {normal_tolerance_deg!r}, {slide_tolerance_mm!r}")
    robust = normal_tolerance_deg > 0 or slide_tolerance_mm > 0
    t0 = time.perf_counter()
    out = exhaustive_program(boundary, jnp.float32(ms), int(tile), objective, int(top_k), robust=robust,
                             tolerance=tolerance(normal_tolerance_deg, slide_tolerance_mm))
    out = jax.device_get(out)
    seconds = time.perf_counter() - t0
    n_feasible = u64(out["n_feasible"])
    return ExhaustiveResult(
        indices=np.asarray(out["indices"], np.int32),
        objective=float(out["objective"]),
        value=float(out["value"]),
        violations=int(out["violations"]),
        feasible=int(out["violations"]) == 0,
        form_closure=bool(out["form_closure"]),
        epsilon=float(out["epsilon"]),
        robust_margin=float(out["robust_margin"]),
        n_quadruples=math.comb(int(boundary.count), 4),
        n_feasible=n_feasible,
        n_within_1pct=u64(out["n_within"]) if n_feasible else 0,
        seconds=seconds,
        top_indices=np.asarray(out["top_indices"], np.int32),
        top_fitness=np.asarray(out["top_fitness"], np.float32),
    )
