"""``prove``: the whole enumeration of one boundary as one traceable branch and bound, and
its compiled programs (the host-side call: ``host.exhaustive``)."""
from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..boundary import Boundary
from ..closure import (
    FORM_CLOSURE_TOL,
    Tolerance,
    epsilon_of_contacts,
    margin_of_contacts,
    point_reach,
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
from .order import (
    HEAD_BOXES,
    VISITED,
    best_unvisited,
    live_bounds,
    padded_box_table,
    sortable_keys,
)
from .result import pack_outputs
from .robust import face_eta, fallback_bound, near_bound, robust_codes, triple_ratio
from .tiles import add_count, binomials
from .triples import (
    TilePoints,
    box_triples,
    build_cache,
    float_max,
    four_codes,
    four_tensors,
    materialized,
    triple_tensors,
)

#: The incumbent's bound is lowered by this fraction of its magnitude before it prunes: the
#: incumbent is evaluated by ``objective.terms_of_contacts`` and the boxes by the triple
#: path, which agree to a few float32 ulps (far below 1e-5).
INCUMBENT_SLACK = 1e-5
#: Incumbent lists are padded (with rows of -1, ignored) to a multiple of this many rows,
#: so that a cold call and warm calls with a few candidates share one compiled program.
INCUMBENT_ROWS = 8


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
    near: jax.Array  # robust: (n_slots,) each visited box's bound on epsilon / eta; else (1,)
    unvisited: jax.Array  # (n_slots,) the bounds' sortable_keys, VISITED once opened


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
    n_triples_max = math.comb(n_tiles_max + 2, 3)
    n_boxes = jnp.asarray(binomials(n_tiles_max + 3, 4))[n_tiles + 3]
    n_triples = tables3[0][n_tiles + 2]

    tensors = partial(triple_tensors, pts, tile=tile, rho=rho, count=count_n, min_sep2=min_sep2,
                      flat_tol=flat_tol, objective=objective)
    # without counts the paper bound needs no triple: each opened box computes its own four
    lazy = not count and objective == "paper"
    cache = None if lazy else build_cache(n_triples, n_triples_max, tables3, tile, tensors, objective)

    # every box, its tile triples and its bound, best bound first
    boxes, ranks = (jnp.asarray(a) for a in padded_box_table(n_tiles_max))
    n_slots = boxes.shape[0]  # the boxes of the bucket and padding rows, never live
    n_boxes_max = math.comb(n_tiles_max + 3, 4)  # the sorts leave the padding out
    if objective == "paper":  # f <= the largest |m| sums of the sign patterns over (N_cw - N_ccw + 0.01)
        bound = live_bounds(lambda bx, rk: paper_bounds(columns[4], graspable, bx, tile, PAPER_EPS), boxes, ranks,
                            n_boxes)
    else:  # epsilon <= the smallest of the four triples' largest face epsilon
        bound = live_bounds(lambda bx, rk: jnp.min(cache.top[rk], axis=1), boxes, ranks, n_boxes)
    bound = bound + 1e-5 * jnp.abs(bound)
    live_box = jnp.arange(n_slots) < n_boxes
    bound = jnp.where(live_box, bound, -jnp.inf)
    # with counts every box is visited: one chunk, the stable sort. Without, few are: the
    # order is made HEAD_BOXES at a time by top_k over the boxes not yet visited (ties:
    # the lower rank first, as the stable sort)
    chunk = n_boxes_max if count else min(HEAD_BOXES, n_boxes_max)
    full_order = jnp.argsort(-bound[:n_boxes_max], stable=True).astype(jnp.int32) if chunk == n_boxes_max else None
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
        e3, e2, e1, e0 = materialized(lambda: four_tensors(tensors, box).part, box[0] >= 0)  # T^3 each, not per quadruple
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
        return materialized(lambda: four_tensors(face_tensors, box), needed)

    def extremes(box, faces):
        """(smallest face distance, largest eta of the contacts) of every quadruple of a
        box, (l, i, j, k): robust closure is the first beyond the second."""
        e3, e2, e1, e0 = faces.part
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
        return jax.vmap(lambda t: face_eta(eta, t, tile))(box_triples(box))

    def robust_count(box, faces):
        """The count of a box's quadruples whose every face passes its own points' eta: 0
        only if none is robust."""
        codes = robust_codes(faces.code, faces.part, faces_eta(box))
        return count_box(four_codes(codes), jnp.arange(4, dtype=jnp.int32))[0]

    def triples_ratio(box, faces):
        """The triples' bound on epsilon / eta of every closed quadruple of a box."""
        return near_bound(jax.vmap(triple_ratio)(faces.code, faces.part, faces_eta(box)))

    def box_cache(box, rk, faces=None):
        """(cache, ranks) holding a box's four tile triples: the shared cache, or (lazy)
        the four computed now, the same ``triple_tensors`` as ``build_cache`` computes (or
        the codes of the robust ``faces``, the same codes)."""
        if not lazy:
            return cache, rk
        codes = lambda: faces.code if faces is not None else four_tensors(tensors, box).code
        return materialized(lambda: four_codes(codes()), box[0] >= 0), jnp.arange(4, dtype=jnp.int32)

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
            # no closed quadruple, no robust one (a third of a robust box's time when computed anyway)
            n_robust = jax.lax.cond(n > 0, lambda _: robust_count(box, faces), lambda _: jnp.int32(0), None)
            # the box's bound for a frame where nothing is feasible, while nothing is (once
            # something is, or the incumbent is, it is never read): the triples' where a
            # closed quadruple may be collinear, else its dense scan's
            pending = ~jnp.isfinite(best_keys[0]) & ~jnp.isfinite(floor) & (unsure | (n > 0))
            near_box = jax.lax.cond(
                pending, lambda _: jax.lax.cond(unsure, lambda _: triples_ratio(box, faces),
                                                lambda _: closed_ratio(c, rk, box, faces), None),
                lambda _: jnp.float32(-jnp.inf), None)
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
        ranks_next = full_order if full_order is not None else best_unvisited(state.unvisited, chunk, n_boxes)

        def more(c):
            i, st = c
            return (i < chunk) & wanted(st, ranks_next[jnp.minimum(i, chunk - 1)])

        i, state = jax.lax.while_loop(more, lambda c: (c[0] + 1, visit(c[1], ranks_next[c[0]])), (jnp.int32(0), state))
        # the opened ones marked once a chunk (a scatter in the box loop copies the array every box)
        opened = jnp.where(jnp.arange(chunk) < i, ranks_next, n_slots)
        state = state._replace(unvisited=state.unvisited.at[opened].set(VISITED, mode="drop"))
        return state, i == chunk  # a chunk used up: the next may hold wanted boxes

    def search(floor, restarts):
        state = SearchState(jnp.int32(0), floor, jnp.uint32(0), jnp.uint32(0), jnp.int32(0), jnp.int32(0),
                            *best_init, restarts, near0, unvisited0)
        return jax.lax.while_loop(lambda c: c[1] & (c[0].opened < n_boxes), visit_chunk, (state, jnp.bool_(True)))[0]

    best_init = (jnp.full((top_k,), -jnp.inf, f32), jnp.full((top_k, 4), big, jnp.int32))
    # robust: each visited box's bound on epsilon / eta (robust.near_bound), for a frame
    # where nothing is feasible
    near0 = jnp.full((n_slots if robust else 1,), -jnp.inf, f32)
    state = search(floor0, jnp.int32(0))
    # the floor not confirmed (q < phi): the search again from scratch without it
    state = jax.lax.cond(state.best_keys[-1] >= state.floor, lambda s: s,
                         lambda s: search(jnp.float32(-jnp.inf), jnp.int32(1)), state)
    n_opened, floor, lo, hi = state.opened, state.floor, state.lo, state.hi
    n_exact, n_dense = state.n_exact, state.n_dense
    best_keys, best_idx, restarts, near = state.best_keys, state.best_idx, state.restarts, state.near
    # the certificate: the best bound of the boxes not opened
    closing = float_max(jnp.where(state.unvisited != VISITED, bound, -jnp.inf))  # -inf once all are opened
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
        order3 = jnp.argsort(-fit[:n_boxes_max], stable=True).astype(jnp.int32)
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
    terms = terms_of_contacts(con, rho, min_sep, FORM_CLOSURE_TOL, robust=robust_tol, objective=objective)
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

