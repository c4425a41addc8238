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
from ..closure import (
    FORM_CLOSURE_TOL,
    Tolerance,
    epsilon_of_contacts,
    margin_of_contacts,
    point_reach,
    tolerance,
)
from ..contacts import gather_contacts
from ..ga.arrays import sort4
from ..objective import COLLINEAR_RTOL, PAPER_EPS, penalized, terms_of_contacts
from .boxes import (
    box_candidates,
    count_box,
    dense_box,
    exact_box,
    merge_candidates,
    paper_bounds,
)
from .result import ExhaustiveResult, pack_outputs, result_fields, unpack_outputs
from .robust import face_eta, fallback_bound, near_bound, robust_codes, triple_ratio
from .tiles import add_count, binomials, box_table
from .triples import (
    CACHE_CHUNK,
    TilePoints,
    TripleCache,
    build_cache,
    float_max,
    materialized,
    pack_codes,
    triple_tensors,
)

OBJECTIVES = ("paper", "epsilon")
#: Default tile (box edge) T: boxes of T^4 = 65,536 quadruple slots.
DEFAULT_TILE = 16
#: The largest tile: the bits of a tile are packed into a uint32 word.
MAX_TILE = 32
#: The largest bucket :func:`exhaustive` accepts (its triple cache is ~330 MB at T = 16).
MAX_EXHAUSTIVE_BUCKET = 1024
#: The most memory the tables may take (a smaller tile means more boxes).
MAX_TABLE_BYTES = 768 * 2**20


def check_incumbent(incumbent, lead: tuple = ()) -> np.ndarray | None:
    """Incumbent quadruples as int32 (*lead, k, 4) with k padded (rows of -1, ignored) to a
    multiple of ``INCUMBENT_ROWS``; (*lead, 4) is one row. None gives all -1 rows (a cold
    search: the same compiled program as a warm one)."""
    if incumbent is None:
        return np.full(lead + (INCUMBENT_ROWS, 4), -1, np.int32)
    arr = np.asarray(incumbent)
    if arr.dtype.kind not in "iu" and not (arr.dtype.kind == "f" and arr.size == 0):
        raise ValueError(f"incumbent must hold integer indices, got dtype {arr.dtype}")
    if arr.shape == lead + (4,):
        arr = arr[..., None, :]
    if arr.ndim != len(lead) + 2 or arr.shape[:len(lead)] != lead or arr.shape[-1] != 4:
        want = "(4,) or (k, 4)" if not lead else f"({', '.join(map(str, lead))}, k, 4)"
        raise ValueError(f"incumbent must have shape {want}, got {arr.shape}")
    arr = np.clip(arr.astype(np.int64), -1, 2**31 - 1).astype(np.int32)
    k = arr.shape[-2]
    rows = max(INCUMBENT_ROWS, -(-k // INCUMBENT_ROWS) * INCUMBENT_ROWS)
    if rows > k:
        pad = np.full(lead + (rows - k, 4), -1, np.int32)
        arr = np.concatenate([arr, pad], axis=-2)
    return arr


def table_bytes(bucket: int, tile: int) -> int:
    """The memory of the triple cache and the box tables of a bucket."""
    n_tiles = -(-bucket // tile)
    triples = -(-math.comb(n_tiles + 2, 3) // CACHE_CHUNK) * CACHE_CHUNK
    return triples * (tile**3 + 12 * tile**2 + 4) + 40 * math.comb(n_tiles + 3, 4)


#: The incumbent's bound is lowered by this fraction of its magnitude before it prunes: the
#: incumbent is evaluated by ``objective.terms_of_contacts`` and the boxes by the triple
#: path, which agree to a few float32 ulps (far below 1e-5).
INCUMBENT_SLACK = 1e-5
#: A search without counts orders its boxes this many at a time (``lax.top_k``): most stop
#: within the first few hundred, and the full sort takes 11.7 ms at 52,360 boxes.
HEAD_BOXES = 256
#: Incumbent lists are padded (with rows of -1, ignored) to a multiple of this many rows,
#: so that a cold call and warm calls with a few candidates share one compiled program.
INCUMBENT_ROWS = 8


#: The ``sortable_keys`` value of a visited (or absent) box: below every live box's.
VISITED = -float("inf")


def sortable_keys(bound):
    """The bounds as ``lax.top_k`` keys above ``VISITED``: -inf as the lowest finite
    float32 (no live box ties with a visited one), -0.0 as 0.0. (A float32 key: top_k of
    int32 keys is a full sort on the CPU, 11 ms at 52,360 boxes against 0.17.)"""
    lowest = jnp.float32(jnp.finfo(jnp.float32).min)
    return jnp.where(bound == 0, jnp.float32(0), jnp.where(bound == -jnp.inf, lowest, bound))


#: Box bounds are computed this many boxes at a time, up to the live ones.
BOUND_CHUNK = 4096


def live_bounds(fn, boxes, ranks, n_live):
    """``fn(boxes, ranks)`` of the first ``n_live`` boxes (the live ones: colex order puts
    the boxes of fewer tiles first), ``BOUND_CHUNK`` at a time; -inf beyond (a bucket's
    boxes are ~5x its outline's at 160 of 256 points)."""
    n_max = boxes.shape[0]
    size = min(BOUND_CHUNK, n_max)
    n_chunks = -(-n_max // size)
    pad = n_chunks * size - n_max
    boxes_p, ranks_p = (jnp.concatenate([a, jnp.zeros((pad, 4), a.dtype)]) for a in (boxes, ranks))

    def chunk(c, out):
        part = lambda a: jax.lax.dynamic_slice_in_dim(a, c * size, size)
        return jax.lax.dynamic_update_slice_in_dim(out, fn(part(boxes_p), part(ranks_p)).astype(out.dtype), c * size, 0)

    out = jax.lax.fori_loop(0, (n_live + size - 1) // size, chunk, jnp.full((n_chunks * size,), -jnp.inf, jnp.float32))
    return out[:n_max]


class SearchState(NamedTuple):
    """The branch and bound between boxes (``prove``'s first pass)."""
    opened: jax.Array  # boxes visited
    floor: jax.Array  # the incumbent's bound (``incumbent_floor``)
    lo: jax.Array  # the feasible count, two uint32 words
    hi: jax.Array
    n_exact: jax.Array  # boxes taken by the exact path
    n_dense: jax.Array  # boxes scanned quadruple by quadruple
    best_keys: jax.Array  # (top_k,) the list, best first
    best_idx: jax.Array  # (top_k, 4)
    restarts: jax.Array
    near: jax.Array  # robust: each visited box's bound on epsilon / eta
    unvisited: jax.Array  # (n_boxes,) the bounds' sortable_keys, VISITED once opened


def incumbent_floor(boundary: Boundary, incumbent, min_sep, objective: str, top_k: int,
                    robust: Tolerance | None = None):
    """(floor, best): the bound below which a box cannot change the answer, from candidate
    quadruples evaluated exactly.

    Each row of ``incumbent`` (k, 4) is sorted; a row with an index outside [0, count) or two
    equal indices, or that violates a constraint (``objective.terms_of_contacts``, with the
    separation and the robust tolerance), is ignored, and repeated rows count once. The
    feasible rows' keys (the paper's value, or epsilon) are q_1 >= q_2 >= ...; with at least
    ``top_k`` of them, floor = q_topk - INCUMBENT_SLACK |q_topk|, else -inf. ``best`` is q_1
    (-inf without a feasible row).

    Why it is exact: the k-th best key K* of the cold search is >= q_topk up to float
    rounding of the two paths (which the slack absorbs), so every box holding a quadruple
    of key >= K* has bound >= K* >= floor and is opened (``prove`` re-runs the search
    without the floor in the case the slack did not absorb).
    """
    count = boundary.count
    idx = sort4(jnp.asarray(incumbent, jnp.int32).reshape(-1, 4))
    valid = (idx[:, 0] >= 0) & (idx[:, 3] < count) & (idx[:, 0] < idx[:, 1]) & (idx[:, 1] < idx[:, 2]) & (
        idx[:, 2] < idx[:, 3])
    safe = jnp.where(valid[:, None], idx, jnp.arange(4, dtype=jnp.int32))
    con = gather_contacts(boundary, safe, turn=robust is not None)
    terms = terms_of_contacts(con, boundary.rho, min_sep, FORM_CLOSURE_TOL, robust=robust)
    key = terms.value if objective == "paper" else epsilon_of_contacts(con, boundary.rho, FORM_CLOSURE_TOL)
    feasible = valid & (terms.violations == 0)
    # repeated rows count once: after a lexicographic sort a repeat equals its predecessor
    order = jnp.lexsort((safe[:, 3], safe[:, 2], safe[:, 1], safe[:, 0]))
    s_idx, s_ok = safe[order], feasible[order]
    repeat = jnp.concatenate([jnp.zeros((1,), bool), jnp.all(s_idx[1:] == s_idx[:-1], axis=-1) & s_ok[:-1]])
    keys = jnp.where(s_ok & ~repeat, key[order], -jnp.inf)
    keys = -jnp.sort(-keys)
    if keys.shape[0] < top_k:
        return jnp.float32(-jnp.inf), keys[0]
    q = keys[top_k - 1]
    return q - INCUMBENT_SLACK * jnp.abs(q), keys[0]


def prove(boundary: Boundary, min_separation_mm, tile: int, objective: str, top_k: int = 1,
          exact_only: bool = False, robust: bool = False, tolerance: Tolerance | None = None,
          incumbent=None, count: bool = True) -> dict:
    """The whole enumeration of one boundary (see the package docstring), traceable: the
    body of ``exhaustive_program`` and of every frame of ``exhaustive_batch``.

    Branch and bound: the boxes are visited in decreasing order of their bound U (an upper
    bound on the key of every feasible quadruple in the box, padded by 1e-5 |U|). Let q be
    the running top_k-th best key and phi the incumbent's floor (``incumbent_floor``). A box
    is scanned only if U >= max(q, phi): a box with U < max(q, phi) holds no quadruple that
    could enter the top list, and a box with U equal to it is scanned, since it may hold a
    tie of smaller indices. With ``count`` every box is still visited (its feasible
    quadruples counted from its triples' bits) and the within-1% pass runs; without, the
    loop stops at the first box with U < max(q, phi) (all later boxes have smaller U) and
    the counts are not computed. The search is certified when it ends with q >= phi: the
    optimum of the full search is >= q >= phi, so no pruned box held it. Should the
    incumbent's exact evaluation and the box path disagree by more than the slack (q < phi
    at the end), the search runs again with phi = -inf (``restarts``).

    Args:
      boundary, min_separation_mm, tile, objective, top_k, exact_only, robust, tolerance: as
        ``exhaustive_program``.
      incumbent: (k, 4) int32 candidate quadruples (rows outside [0, count) ignored) or None.
      count: count the feasible and within-1% quadruples (False: prune, counts -1).

    Returns:
      A dict of device values (``exhaustive_program``).
    """
    bucket = boundary.points.shape[-2]
    n_tiles_max = -(-bucket // tile)
    padded = n_tiles_max * tile
    count_n = boundary.count
    rho = boundary.rho
    f32 = jnp.float32
    take = jnp.arange(padded, dtype=jnp.int32) % count_n
    graspable = boundary.graspable[take]
    columns = [boundary.points[take, 0], boundary.points[take, 1], boundary.normals[take, 0],
               boundary.normals[take, 1], boundary.moments[take], graspable.astype(f32)]
    pts = TilePoints(jnp.stack(columns, axis=-1).reshape(n_tiles_max, tile, len(columns)))
    min_sep = jnp.asarray(min_separation_mm, f32)
    min_sep2 = jnp.square(min_sep)
    valid_pt = jnp.arange(padded) < count_n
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

    n_tiles = (count_n + tile - 1) // tile
    tables3 = [jnp.asarray(binomials(n_tiles_max + 2, r)) for r in (3, 2, 1)]
    n_boxes_max = math.comb(n_tiles_max + 3, 4)
    n_triples_max = math.comb(n_tiles_max + 2, 3)
    n_boxes = jnp.asarray(binomials(n_tiles_max + 3, 4))[n_tiles + 3]
    n_triples = tables3[0][n_tiles + 2]

    tensors = partial(triple_tensors, pts, tile=tile, rho=rho, count=count_n, min_sep2=min_sep2,
                      flat_tol=flat_tol, objective=objective)
    # without counts the paper bound needs no triple: each opened box computes its own four
    lazy = not count and objective == "paper"
    cache = None if lazy else build_cache(n_triples, n_triples_max, tables3, tile, tensors, objective)

    # every box, its tile triples and its bound, best bound first
    boxes, ranks = (jnp.asarray(a) for a in box_table(n_tiles_max))
    if objective == "paper":  # f <= the largest |m| sums of the sign patterns over (N_cw - N_ccw + 0.01)
        bound = live_bounds(lambda bx, rk: paper_bounds(columns[4], graspable, bx, tile, PAPER_EPS), boxes, ranks,
                            n_boxes)
    else:  # epsilon <= the smallest of the four triples' largest face epsilon
        bound = live_bounds(lambda bx, rk: jnp.min(cache.top[rk], axis=1), boxes, ranks, n_boxes)
    bound = bound + 1e-5 * jnp.abs(bound)
    live_box = jnp.arange(n_boxes_max) < n_boxes
    bound = jnp.where(live_box, bound, -jnp.inf)
    # with counts every box is visited: one chunk, the stable sort. Without, few are: the
    # order is made HEAD_BOXES at a time by top_k over the boxes not yet visited (ties:
    # the lower rank first, as the stable sort)
    chunk = n_boxes_max if count else min(HEAD_BOXES, n_boxes_max)
    full_order = jnp.argsort(-bound, stable=True).astype(jnp.int32) if chunk == n_boxes_max else None
    unvisited0 = jnp.where(live_box, sortable_keys(bound), VISITED)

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

    face_tensors = partial(triple_tensors, pts, tile=tile, rho=rho, count=count_n, min_sep2=min_sep2,
                           flat_tol=flat_tol, objective="epsilon")

    def box_faces(box, needed):
        """Robust: the four face-distance tensors of a box's triples (``triple_tensors``
        with the epsilon part: their codes are the same), computed only where ``needed``."""
        i, j, k, l = box
        return materialized(lambda: [face_tensors(t) for t in ((i, j, k), (i, j, l), (i, k, l), (j, k, l))],
                            needed)

    def extremes(box, faces):
        """(smallest face distance, largest eta of the contacts) of every quadruple of a
        box, (l, i, j, k): robust closure is the first beyond the second."""
        e3, e2, e1, e0 = (f.part for f in faces)
        smallest = jnp.minimum(jnp.minimum(e0[:, None, :, :], e1[:, :, None, :]),
                               jnp.minimum(e2[:, :, :, None], jnp.transpose(e3, (1, 2, 0))[None]))
        sl = lambda t: jax.lax.dynamic_slice_in_dim(eta, t * tile, tile)
        hi, hj, hk, h_l = (sl(t) for t in box)
        largest = jnp.maximum(jnp.maximum(hi[None, :, None, None], hj[None, None, :, None]),
                              jnp.maximum(hk[None, None, None, :], h_l[:, None, None, None]))
        return smallest, largest

    def robust_ok(box, faces):
        """Robust closure of every quadruple of a box, (l, i, j, k)."""
        smallest, largest = extremes(box, faces)
        return smallest > largest

    def closed_ratio(c, rk, box, faces):
        """The largest epsilon / eta of the closed quadruples of a box the dense path
        decides (no collinearity bit): what bounds their fitness when none is feasible."""
        closed, _ = dense_box(c, rk, box, key_parts)
        smallest, largest = extremes(box, faces)
        ratio = jnp.transpose(smallest / jnp.where(largest > 0, largest, 1.0), (1, 2, 3, 0))
        return float_max(jnp.where(closed, ratio, -jnp.inf))

    def faces_eta(box):
        """The largest eta of each face's own three points, for a box's four triples."""
        i, j, k, l = box
        return [face_eta(eta, t, tile) for t in ((i, j, k), (i, j, l), (i, k, l), (j, k, l))]

    def robust_count(box, faces):
        """The count of a box's quadruples whose every face passes its own points' eta: 0
        only if none is robust."""
        codes = jnp.stack([robust_codes(f.code, f.part, e) for f, e in zip(faces, faces_eta(box))])
        return count_box(TripleCache(codes, jax.vmap(pack_codes)(codes), jnp.zeros((4,), f32)),
                         jnp.arange(4, dtype=jnp.int32))[0]

    def triples_ratio(box, faces):
        """The triples' bound on epsilon / eta of every closed quadruple of a box."""
        return near_bound([triple_ratio(f.code, f.part, e) for f, e in zip(faces, faces_eta(box))])

    def box_cache(box, rk, faces=None):
        """(cache, ranks) holding a box's four tile triples: the shared cache, or (lazy)
        the four computed now, the same ``triple_tensors`` as ``build_cache`` computes (or
        the codes of the robust ``faces``, the same codes)."""
        if not lazy:
            return cache, rk
        i, j, k, l = box

        def four():
            if faces is not None:
                codes = jnp.stack([f.code for f in faces])
            else:
                codes = jnp.stack([tensors(t).code for t in ((i, j, k), (i, j, l), (i, k, l), (j, k, l))])
            return TripleCache(codes, jax.vmap(pack_codes)(codes), jnp.zeros((4,), f32))

        return materialized(four, i >= 0), jnp.arange(4, dtype=jnp.int32)

    def dense(c, rk, box, faces=None):
        feasible, key = dense_box(c, rk, box, key_parts)
        if robust:
            feasible = feasible & jnp.transpose(robust_ok(box, faces), (1, 2, 3, 0))
        return feasible, key

    def exact(box):
        return exact_box(boundary, box, tile, count_n, min_sep, objective, robust=robust_tol)

    def offer(feasible, key, box, best_keys, best_idx):
        """Merge a box's best quadruples into the running list if its maximum reaches the
        list's last key."""
        def merge(_):
            vals, idx = box_candidates(feasible, key, box, tile, top_k)
            return merge_candidates(best_keys, best_idx, vals, idx)

        kmax = float_max(jnp.where(feasible, key, -jnp.inf))
        return jax.lax.cond(kmax >= best_keys[-1], merge, lambda _: (best_keys, best_idx), None)

    big = jnp.iinfo(jnp.int32).max
    if incumbent is None:
        floor0, incumbent_best = jnp.float32(-jnp.inf), jnp.float32(-jnp.inf)
    else:
        floor0, incumbent_best = incumbent_floor(boundary, incumbent, min_sep, objective, top_k, robust_tol)
    # the robust count comes from the dense scans: with counts, every box with a closed quadruple is scanned
    scan_all = robust and count

    # ---------------- pass 1: the best feasible quadruples (and the counts)
    def visit(state, rank):
        """Open box ``rank``: count it, scan it if it may hold a quadruple that can enter
        the list, and (robust) record its bound for a frame where nothing is feasible."""
        box = boxes[rank]
        best_keys, best_idx, floor, near = state.best_keys, state.best_idx, state.floor, state.near
        faces = None
        if robust and lazy:  # the faces' codes are the lazy codes
            faces = box_faces(box, box[0] >= 0)
        c, rk = box_cache(box, ranks[rank], faces)
        n, unsure = count_box(c, rk)
        if robust:
            if not lazy:
                faces = box_faces(box, (n > 0) | unsure)
            n_robust = robust_count(box, faces)
            # the box's bound for a frame where nothing is feasible: the triples' where a
            # closed quadruple may be collinear, else its dense scan's while nothing is
            # feasible yet (once something is, or the incumbent is, the bound is never read)
            pending = ~jnp.isfinite(best_keys[0]) & ~jnp.isfinite(floor) & (n > 0)
            near_box = jax.lax.cond(
                unsure, lambda _: triples_ratio(box, faces),
                lambda _: jax.lax.cond(pending, lambda _: closed_ratio(c, rk, box, faces),
                                       lambda _: jnp.float32(-jnp.inf), None), None)
            near = near.at[rank].set(near_box)
        if exact_only:
            unsure = jnp.bool_(True)
        thr = jnp.maximum(best_keys[-1], floor)

        def slow(_):
            f, k = exact(box)
            bk, bidx = offer(f, k, box, best_keys, best_idx)
            return jnp.sum(f, dtype=jnp.int32), bk, bidx, jnp.int32(0)

        def quick(_):
            def scan(_):
                f, k = dense(c, rk, box, faces)
                bk, bidx = offer(f, k, box, best_keys, best_idx)
                return jnp.sum(f, dtype=jnp.int32) if robust else n, bk, bidx, jnp.int32(1)

            # robust: the bits count closed quadruples, the dense pass the robust ones (of
            # the boxes where the faces allow one)
            hopeful = ((n_robust if robust else n) > 0) & ((bound[rank] >= thr) | scan_all)
            return jax.lax.cond(hopeful, scan, lambda _: (jnp.int32(0) if robust else n, best_keys, best_idx,
                                                          jnp.int32(0)), None)

        n, best_keys, best_idx, used = jax.lax.cond(unsure, slow, quick, None)
        lo, hi = add_count(state.lo, state.hi, n)
        return state._replace(opened=state.opened + 1, lo=lo, hi=hi, n_exact=state.n_exact + unsure.astype(jnp.int32),
                              n_dense=state.n_dense + used, best_keys=best_keys, best_idx=best_idx, near=near)

    def wanted(state, rank):
        """Whether box ``rank`` (the next in order) must be opened: always with counts;
        without, while its bound reaches what the list and the incumbent hold."""
        live = state.opened < n_boxes
        return live if count else live & (bound[rank] >= jnp.maximum(state.best_keys[-1], state.floor))

    def visit_chunk(carry):
        """The next ``chunk`` boxes in order, opened until one is not wanted."""
        state, _ = carry
        ranks_next = full_order if full_order is not None else jax.lax.top_k(state.unvisited, chunk)[1].astype(jnp.int32)

        def more(c):
            i, st = c
            return (i < chunk) & wanted(st, ranks_next[jnp.minimum(i, chunk - 1)])

        i, state = jax.lax.while_loop(more, lambda c: (c[0] + 1, visit(c[1], ranks_next[c[0]])), (jnp.int32(0), state))
        # the opened ones marked once a chunk (a scatter in the box loop copies the array every box)
        opened = jnp.where(jnp.arange(chunk) < i, ranks_next, n_boxes_max)
        state = state._replace(unvisited=state.unvisited.at[opened].set(VISITED, mode="drop"))
        return state, i == chunk  # a chunk used up: the next may hold wanted boxes

    def search(floor, restarts):
        state = SearchState(jnp.int32(0), floor, jnp.uint32(0), jnp.uint32(0), jnp.int32(0), jnp.int32(0),
                            *best_init, restarts, near0, unvisited0)
        return jax.lax.while_loop(lambda c: c[1] & (c[0].opened < n_boxes), visit_chunk, (state, jnp.bool_(True)))[0]

    best_init = (jnp.full((top_k,), -jnp.inf, f32), jnp.full((top_k, 4), big, jnp.int32))
    # robust: each visited box's bound on epsilon / eta (robust.near_bound), for a frame
    # where nothing is feasible
    near0 = jnp.full((n_boxes_max if robust else 1,), -jnp.inf, f32)
    state = search(floor0, jnp.int32(0))
    # the floor not confirmed (q < phi): the search again from scratch without it
    state = jax.lax.cond(state.best_keys[-1] >= state.floor, lambda s: s,
                         lambda s: search(jnp.float32(-jnp.inf), jnp.int32(1)), state)
    n_opened, floor, lo, hi, n_exact, n_dense = state[:6]
    best_keys, best_idx, restarts, near = state.best_keys, state.best_idx, state.restarts, state.near
    # the certificate: the best bound of the boxes not opened
    next_box = jnp.argmax(state.unvisited)
    closing = jnp.where(n_opened < n_boxes, bound[next_box], -jnp.inf)
    any_feasible = ((lo > 0) | (hi > 0)) if count else jnp.isfinite(best_keys[0])

    # ---------------- pass 2: feasible quadruples within 1% of the optimum, over the
    # boxes whose bound reaches the threshold (they come first in ``full_order``)
    best = best_keys[0]
    threshold = best - 0.01 * jnp.abs(best)
    if count:
        def cond2(carry):
            b = carry[0]
            return any_feasible & (b < n_boxes) & (bound[full_order[jnp.minimum(b, n_boxes_max - 1)]] >= threshold)

        if objective == "epsilon" and not robust:  # epsilon >= t iff all four faces reach t: count bits
            count_cache = build_cache(n_triples, n_triples_max, tables3, tile,
                                      partial(tensors, threshold=threshold), objective, reuse=cache)
        else:
            count_cache = cache

        def body2(carry):
            b, lo2, hi2 = carry
            rank = full_order[b]
            box = boxes[rank]
            rk = ranks[rank]
            n, unsure = count_box(count_cache, rk)
            if exact_only:
                unsure = jnp.bool_(True)

            def within(fk):
                f, k = fk
                return jnp.sum(f & (k >= threshold), dtype=jnp.int32)

            def scan_within(_):
                return within(dense(cache, rk, box, box_faces(box, box[0] >= 0) if robust else None))

            if objective == "epsilon" and not robust:
                fast = lambda _: n
            else:
                fast = lambda _: jax.lax.cond(n > 0, scan_within, lambda _: jnp.int32(0), None)
            c = jax.lax.cond(unsure, lambda _: within(exact(box)), fast, None)
            lo2, hi2 = add_count(lo2, hi2, c)
            return b + 1, lo2, hi2

        n_pass2, lo2, hi2 = jax.lax.while_loop(cond2, body2, (jnp.int32(0), jnp.uint32(0), jnp.uint32(0)))
        n_feasible, n_within = (lo, hi), (lo2, hi2)
    else:
        n_pass2 = jnp.int32(0)
        n_feasible = n_within = (jnp.uint32(0xFFFFFFFF), jnp.uint32(0xFFFFFFFF))  # -1: not counted

    # ---------------- nothing feasible: rank by violations (exact, slow), every box, or
    # (robust) the boxes in decreasing order of their bound on the fitness until it falls
    # below the list (every box was visited in pass 1, so each has its ``near`` bound)
    def ranked(box, carry):
        valid, key = exact_box(boundary, box, tile, count_n, min_sep, objective, rank_all=True, robust=robust_tol)
        return offer(valid, key, box, *carry)

    def rank_all(_):
        if not robust:
            return jax.lax.fori_loop(0, n_boxes, lambda b, c: ranked(boxes[b], c), best_init)
        fit = jnp.where(live_box, fallback_bound(near), -jnp.inf)
        order3 = jnp.argsort(-fit, stable=True).astype(jnp.int32)
        at = lambda b: order3[jnp.minimum(b, n_boxes_max - 1)]

        def cond3(carry):
            b, bk, _ = carry
            return (b < n_boxes) & (fit[at(b)] >= bk[-1])

        def body3(carry):
            b, bk, bidx = carry
            return (b + 1, *ranked(boxes[at(b)], (bk, bidx)))

        return jax.lax.while_loop(cond3, body3, (jnp.int32(0), *best_init))[1:]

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
        n_feasible=n_feasible,
        n_within=n_within,
        n_boxes=n_boxes,
        n_triples=n_triples,
        n_exact_boxes=n_exact,
        n_dense_boxes=n_dense,
        n_pass2_boxes=n_pass2,
        n_opened_boxes=n_opened,
        closing_bound=closing,
        floor=floor,
        incumbent_best=incumbent_best,
        restarts=restarts,
    )


@partial(jax.jit, static_argnames=("tile", "objective", "top_k", "exact_only", "robust", "count"))
def exhaustive_program(boundary: Boundary, min_separation_mm, tile: int, objective: str,
                       top_k: int = 1, exact_only: bool = False, robust: bool = False,
                       tolerance: Tolerance | None = None, incumbent=None, count: bool = True) -> dict:
    """The whole enumeration (``prove``), as device values: the optimum, the top list,
    counts as (lo, hi) uint32 words (both 0xFFFFFFFF, i.e. -1, without ``count``), the
    numbers of boxes each path took, and the certificate (below).
    ``exact_only`` (testing) sends every box through objective.terms_of_contacts. With
    ``robust``, feasibility includes robust closure under ``tolerance``: every box whose
    bits allow a closed quadruple is then evaluated quadruple by quadruple (the dense
    path), since the margin depends on all four contacts (without ``count``, only those
    whose bound passes). ``incumbent``: (k, 4) candidate quadruples (``incumbent_floor``).

    The certificate: ``n_opened_boxes`` boxes were visited in decreasing bound order;
    every other box has bound <= ``closing_bound`` (-inf when all were visited), which is
    below ``top_fitness[-1]`` (the search stops only there), so none holds a quadruple
    that could enter the top list. ``floor``: the incumbent's bound the search kept (-inf
    without one, or after a restart), ``incumbent_best`` its best key, ``restarts`` how
    often the floor was dropped (0 unless the two evaluations disagree beyond the slack).
    """
    return prove(boundary, min_separation_mm, tile, objective, top_k, exact_only, robust, tolerance, incumbent,
                 count)


@partial(jax.jit, static_argnames=("tile", "objective", "top_k", "robust", "count"))
def exhaustive_packed_program(boundary: Boundary, min_separation_mm, tile: int, objective: str, top_k: int,
                              robust: bool, tolerance: Tolerance, incumbent, count: bool):
    """``exhaustive_program``'s answer as ``pack_outputs``' two vectors (``exhaustive``'s program)."""
    return pack_outputs(prove(boundary, min_separation_mm, tile, objective, top_k, False, robust, tolerance,
                              incumbent, count))


def check_options(name: str, objective: str, bucket: int, tile, top_k, min_separation_mm, normal_tolerance_deg,
                  slide_tolerance_mm) -> tuple[float, bool]:
    """Validate the options ``exhaustive`` and ``exhaustive_batch`` share: (the separation
    as a float, whether a robust tolerance is asked)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
    if bucket > MAX_EXHAUSTIVE_BUCKET:
        raise ValueError(
            f"{name} accepts buckets up to {MAX_EXHAUSTIVE_BUCKET} points, got {bucket}; "
            "resample the boundary to fewer points"
        )
    if not isinstance(tile, (int, np.integer)) or isinstance(tile, bool) or not 1 <= tile <= MAX_TILE:
        raise ValueError(f"tile must be an integer in [1, {MAX_TILE}], got {tile!r}")
    if not isinstance(top_k, (int, np.integer)) or isinstance(top_k, bool) or top_k < 1:
        raise ValueError(f"top_k must be a positive integer, got {top_k!r}")
    ms = float(min_separation_mm)
    if not math.isfinite(ms) or ms < 0:
        raise ValueError(f"min_separation_mm must be a finite number >= 0, got {min_separation_mm!r}")
    need = table_bytes(bucket, int(tile))
    if need > MAX_TABLE_BYTES:
        raise ValueError(
            f"tile {tile} on a {bucket}-point bucket needs {need / 2**20:.0f} MB of "
            f"tables (limit {MAX_TABLE_BYTES / 2**20:.0f} MB): use a larger tile"
        )
    if not 0 <= float(normal_tolerance_deg) < 90 or not 0 <= float(slide_tolerance_mm) <= TURN_REACH_MM:
        raise ValueError(f"normal_tolerance_deg must be in [0, 90) and slide_tolerance_mm in [0, {TURN_REACH_MM}], "
                         f"got {normal_tolerance_deg!r}, {slide_tolerance_mm!r}")
    return ms, normal_tolerance_deg > 0 or slide_tolerance_mm > 0


def exhaustive(
    boundary: Boundary,
    objective: str = "paper",
    *,
    min_separation_mm: float = 0.0,
    normal_tolerance_deg: float = 0.0,
    slide_tolerance_mm: float = 0.0,
    tile: int = DEFAULT_TILE,
    top_k: int = 1,
    incumbent=None,
    count: bool = True,
) -> ExhaustiveResult:
    """The global optimum over all C(N, 4) quadruples i < j < k < l of one boundary.

    The ranking is the GA's (objective.fitness): feasible grasps (u1..u5 all 0,
    ``min_separation_mm`` included) by the paper's value (eq. 2) or, with
    ``objective="epsilon"``, by the Ferrari-Canny epsilon quality; every feasible grasp
    ranks above every infeasible one, and those rank by their number of violations. Ties
    go to the lexicographically smallest quadruple. One compiled program per (bucket,
    tile, objective, top_k, count, robust, incumbent rows rounded up to 8); N, the
    separation, the tolerance and the incumbent are traced, so another boundary of the same
    bucket, cold or warm, reuses it. Memory stays below ~50 MB for a 512-point bucket.

    Warm start: the ``incumbent`` rows are evaluated exactly first; the top_k-th best key
    q among the feasible ones (less a 1e-5 relative slack) prunes every box whose bound is
    below it (``prove``). A box whose bound equals it is still scanned, so a tie of smaller
    indices is found: the answer is the cold one, bit for bit, whatever the incumbent
    (infeasible, repeated, far from the optimum: it then only prunes less). The pruning
    that skips whole boxes needs ``count=False``: with ``count=True`` every box is still
    counted, and the incumbent only spares the scans of hopeless boxes.

    Args:
      boundary: one (unbatched) ``Boundary`` (bucket <= 1024 points).
      objective: ``"paper"`` (maximize the paper's f) or ``"epsilon"`` (maximize epsilon
        among feasible grasps).
      min_separation_mm: the smallest distance between two contacts (as in GAConfig).
      normal_tolerance_deg, slide_tolerance_mm: robust closure, as in GAConfig: a feasible
        grasp stays in form closure under these perception errors (0, 0: the exact test;
        otherwise every box with a closed quadruple is scanned quadruple by quadruple, with
        ``count=False`` only those whose bound passes).
      tile: the tile T: the quadruples are enumerated in boxes of T^4 slots (tiles
        I <= J <= K <= L); 1 <= T <= 32, default 16 (65,536 slots a box, the fastest
        measured on a CPU: docs/performance.md, "Exhaustive"). Any T gives the same
        answer (T need not divide N).
      top_k: also return the ``top_k`` best quadruples (``top_indices``, ``top_fitness``).
      incumbent: candidate quadruples, (4,) or (k, 4) integers in any order (e.g. the
        previous frame's grasp mapped onto this boundary and its neighbours:
        ``warm_incumbents``); rows with an index outside [0, count) or a repeated index
        are ignored. None: a cold search.
      count: count the feasible quadruples and those within 1% of the optimum
        (``n_feasible``, ``n_within_1pct``). False: only the optimum is wanted; the counts
        are -1 and the search stops at the first box whose bound cannot reach the top list
        (the paper objective then also skips the triple cache: each opened box computes its
        four triples).

    Returns:
      An :class:`ExhaustiveResult` of host values.

    Raises:
      TypeError: if ``boundary`` is not a ``Boundary``.
      ValueError: for an unknown objective, a batched boundary, a bucket above 1024, a
        tile or top_k out of range, or an incumbent of the wrong shape or type.

    >>> import jaxgrasp as jg
    >>> pts = [[x, 0] for x in range(0, 40, 4)] + [[40, y] for y in range(0, 24, 4)] + \\
    ...       [[40 - x, 24] for x in range(0, 40, 4)] + [[0, 24 - y] for y in range(0, 24, 4)]
    >>> r = exhaustive(jg.Boundary.from_points(pts, window=1))  # a 40 x 24 mm rectangle
    >>> r.n_quadruples, r.n_feasible, r.violations, r.value
    (35960, 1849, 0, 4800.0)
    >>> r.indices.tolist(), r.n_within_1pct  # two mirror-image optima: the smaller is kept
    ([1, 15, 17, 31], 2)
    >>> w = exhaustive(jg.Boundary.from_points(pts, window=1), incumbent=[31, 17, 15, 1], count=False)
    >>> w.indices.tolist(), w.value, w.n_feasible  # the tie's smaller quadruple again
    ([1, 15, 17, 31], 4800.0, -1)
    """
    check_boundary("exhaustive", boundary, (2,), hint="index a batch with .select(i)")
    ms, robust = check_options("exhaustive", objective, boundary.bucket, tile, top_k, min_separation_mm,
                               normal_tolerance_deg, slide_tolerance_mm)
    inc = check_incumbent(incumbent)
    t0 = time.perf_counter()
    tol = tolerance(normal_tolerance_deg, slide_tolerance_mm)  # (the GA's conversion, bit for bit)
    packed = exhaustive_packed_program(boundary, np.float32(ms), int(tile), objective, int(top_k), robust, tol, inc,
                                       bool(count))
    out = unpack_outputs(*(np.asarray(v) for v in packed), int(top_k))
    seconds = time.perf_counter() - t0
    fields = result_fields(out, math.comb(int(boundary.count), 4), seconds, bool(count))
    batch = ExhaustiveResult(**{k: v if k == "seconds" else np.asarray(v)[None] for k, v in fields.items()})
    return batch.frame(0)
