"""``BoxSearch``: the traced branch and bound over the boxes of one boundary, built once a
trace (its tiles, triple cache, box table and bounds), and the box visits of ``prove``'s
three passes: the best feasible quadruples and the counts, the count within 1% of the
optimum, and the ranking by violations when nothing is feasible."""
from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..boundary import Boundary
from ..closure import Tolerance, point_reach
from ..objective import COLLINEAR_RTOL, PAPER_EPS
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


class SearchState(NamedTuple):
    """The branch and bound between boxes (``prove``'s first pass)."""
    opened: jax.Array  # boxes visited
    floor: jax.Array  # the incumbent's bound (``search.incumbent_floor``)
    lo: jax.Array  # the feasible count, two uint32 words
    hi: jax.Array
    n_exact: jax.Array  # boxes taken by the exact path
    n_dense: jax.Array  # boxes scanned quadruple by quadruple
    best_keys: jax.Array  # (top_k,) the list, best first
    best_idx: jax.Array  # (top_k, 4)
    restarts: jax.Array
    near: jax.Array  # robust: (n_slots,) each visited box's bound on epsilon / eta; else (1,)
    unvisited: jax.Array  # (n_slots,) the bounds' sortable_keys, VISITED once opened


class BoxSearch:
    """One boundary's boxes, tables and bounds, traced once, and the visits of its boxes.

    The static options (``tile``, ``objective``, ``top_k``, ``exact_only``, ``robust``,
    ``count``) are ``prove``'s; ``tolerance`` is the robust one (used only with
    ``robust``). Building it traces the setup: the tiles' points, the collinearity
    tolerance, each point's reach (robust), the triple cache (unless ``lazy``: without
    counts the paper bound needs no triple), every box's bound and, with counts, the
    boxes' order, best bound first.
    """

    def __init__(self, boundary: Boundary, min_separation_mm, tile: int, objective: str, top_k: int,
                 exact_only: bool, robust: bool, tolerance: Tolerance | None, count: bool):
        self.boundary, self.tile, self.objective, self.top_k = boundary, tile, objective, top_k
        self.exact_only, self.robust, self.count = exact_only, robust, count
        bucket = boundary.points.shape[-2]
        n_tiles_max = -(-bucket // tile)
        padded = n_tiles_max * tile
        self.count_n = count_n = boundary.count
        self.rho = rho = boundary.rho
        f32 = jnp.float32
        take = jnp.arange(padded, dtype=jnp.int32) % count_n
        graspable = boundary.graspable[take]
        columns = [boundary.points[take, 0], boundary.points[take, 1], boundary.normals[take, 0],
                   boundary.normals[take, 1], boundary.moments[take], graspable.astype(f32)]
        pts = TilePoints(jnp.stack(columns, axis=-1).reshape(n_tiles_max, tile, len(columns)))
        self.min_sep = jnp.asarray(min_separation_mm, f32)
        min_sep2 = jnp.square(self.min_sep)
        valid_pt = jnp.arange(padded) < count_n
        # collinearity pre-test: |cross| <= RTOL * max_d2 (the quadruple's) <= RTOL * D2
        px, py = columns[0], columns[1]
        d2 = jnp.square(px[:, None] - px[None, :]) + jnp.square(py[:, None] - py[None, :])
        d2max = jnp.max(jnp.where(valid_pt[:, None] & valid_pt[None, :], d2, 0.0))
        flat_tol = 2.0 * COLLINEAR_RTOL * d2max
        self.am = jnp.abs(columns[4])
        self.sg = (columns[4] < 0).astype(jnp.int32) - (columns[4] > 0).astype(jnp.int32)
        self.robust_tol = tolerance if robust else None
        if robust:  # every point's bound on its wrench's perturbation
            self.eta = jnp.where(valid_pt, point_reach(boundary, tolerance)[take], jnp.inf)

        n_tiles = (count_n + tile - 1) // tile
        self.tables3 = tables3 = [jnp.asarray(binomials(n_tiles_max + 2, r)) for r in (3, 2, 1)]
        self.n_triples_max = math.comb(n_tiles_max + 2, 3)
        self.n_boxes = n_boxes = jnp.asarray(binomials(n_tiles_max + 3, 4))[n_tiles + 3]
        self.n_triples = tables3[0][n_tiles + 2]

        self.tensors = partial(triple_tensors, pts, tile=tile, rho=rho, count=count_n, min_sep2=min_sep2,
                               flat_tol=flat_tol, objective=objective)
        # without counts the paper bound needs no triple: each opened box computes its own four
        self.lazy = not count and objective == "paper"
        self.cache = None if self.lazy else build_cache(self.n_triples, self.n_triples_max, tables3, tile,
                                                        self.tensors, objective)

        # every box, its tile triples and its bound, best bound first
        boxes, ranks = (jnp.asarray(a) for a in padded_box_table(n_tiles_max))
        self.boxes, self.ranks = boxes, ranks
        self.n_slots = n_slots = boxes.shape[0]  # the boxes of the bucket and padding rows, never live
        self.n_boxes_max = n_boxes_max = math.comb(n_tiles_max + 3, 4)  # the sorts leave the padding out
        if objective == "paper":  # f <= the largest |m| sums of the sign patterns over (N_cw - N_ccw + 0.01)
            bound = live_bounds(lambda bx, rk: paper_bounds(columns[4], graspable, bx, tile, PAPER_EPS), boxes, ranks,
                                n_boxes)
        else:  # epsilon <= the smallest of the four triples' largest face epsilon
            bound = live_bounds(lambda bx, rk: jnp.min(self.cache.top[rk], axis=1), boxes, ranks, n_boxes)
        bound = bound + 1e-5 * jnp.abs(bound)
        self.live_box = live_box = jnp.arange(n_slots) < n_boxes
        self.bound = bound = jnp.where(live_box, bound, -jnp.inf)
        # with counts every box is visited: one chunk, the stable sort. Without, few are: the
        # order is made HEAD_BOXES at a time by top_k over the boxes not yet visited (ties:
        # the lower rank first, as the stable sort)
        self.chunk = chunk = n_boxes_max if count else min(HEAD_BOXES, n_boxes_max)
        self.full_order = (jnp.argsort(-bound[:n_boxes_max], stable=True).astype(jnp.int32)
                           if chunk == n_boxes_max else None)
        self.unvisited0 = jnp.where(live_box, sortable_keys(bound), VISITED)
        self.face_tensors = partial(triple_tensors, pts, tile=tile, rho=rho, count=count_n, min_sep2=min_sep2,
                                    flat_tol=flat_tol, objective="epsilon")
        # the robust count comes from the dense scans: with counts, every box with a closed quadruple is scanned
        self.scan_all = robust and count

    # ---------------- one box's quadruples
    def key_parts(self, box, tile):
        """The objective of every quadruple of a box, (l, i, j, k) layout."""
        if self.objective == "paper":
            sl = lambda a, t: jax.lax.dynamic_slice_in_dim(a, t * tile, tile)
            ai, aj, ak, al = (sl(self.am, t) for t in box)
            si, sj, sk, s_l = (sl(self.sg, t) for t in box)
            total = ((ai[None, :, None, None] + aj[None, None, :, None]) + ak[None, None, None, :]) \
                + al[:, None, None, None]
            diff = ((si[None, :, None, None] + sj[None, None, :, None]) + sk[None, None, None, :]) \
                + s_l[:, None, None, None]
            return total / (diff.astype(jnp.float32) + PAPER_EPS)
        # T^3 each, not per quadruple
        e3, e2, e1, e0 = materialized(lambda: four_tensors(self.tensors, box).part, box[0] >= 0)
        e3 = jnp.transpose(e3, (1, 2, 0))[None]  # (1, i, j, k): |c_3| / face (i, j, k)
        e2 = e2[:, :, :, None]  # (l, i, j, 1)
        e1 = e1[:, :, None, :]  # (l, i, 1, k)
        e0 = e0[:, None, :, :]  # (l, 1, j, k)
        return jnp.minimum(jnp.minimum(e0, e1), jnp.minimum(e2, e3))

    def box_faces(self, box, needed):
        """Robust: the four face-distance tensors of a box's triples (``triple_tensors``
        with the epsilon part: their codes are the same), computed only where ``needed``."""
        return materialized(lambda: four_tensors(self.face_tensors, box), needed)

    def extremes(self, box, faces):
        """(smallest face distance, largest eta of the contacts) of every quadruple of a
        box, (l, i, j, k): robust closure is the first beyond the second."""
        e3, e2, e1, e0 = faces.part
        smallest = jnp.minimum(jnp.minimum(e0[:, None, :, :], e1[:, :, None, :]),
                               jnp.minimum(e2[:, :, :, None], jnp.transpose(e3, (1, 2, 0))[None]))
        sl = lambda t: jax.lax.dynamic_slice_in_dim(self.eta, t * self.tile, self.tile)
        hi, hj, hk, h_l = (sl(t) for t in box)
        largest = jnp.maximum(jnp.maximum(hi[None, :, None, None], hj[None, None, :, None]),
                              jnp.maximum(hk[None, None, None, :], h_l[:, None, None, None]))
        return smallest, largest

    def robust_ok(self, box, faces):
        """Robust closure of every quadruple of a box, (l, i, j, k)."""
        smallest, largest = self.extremes(box, faces)
        return smallest > largest

    def closed_ratio(self, c, rk, box, faces):
        """The largest epsilon / eta of the closed quadruples of a box the dense path
        decides (no collinearity bit): what bounds their fitness when none is feasible."""
        closed, _ = dense_box(c, rk, box, self.key_parts)
        smallest, largest = self.extremes(box, faces)
        ratio = jnp.transpose(smallest / jnp.where(largest > 0, largest, 1.0), (1, 2, 3, 0))
        return float_max(jnp.where(closed, ratio, -jnp.inf))

    def faces_eta(self, box):
        """The largest eta of each face's own three points, for a box's four triples."""
        return jax.vmap(lambda t: face_eta(self.eta, t, self.tile))(box_triples(box))

    def robust_count(self, box, faces):
        """The count of a box's quadruples whose every face passes its own points' eta: 0
        only if none is robust."""
        codes = robust_codes(faces.code, faces.part, self.faces_eta(box))
        return count_box(four_codes(codes), jnp.arange(4, dtype=jnp.int32))[0]

    def triples_ratio(self, box, faces):
        """The triples' bound on epsilon / eta of every closed quadruple of a box."""
        return near_bound(jax.vmap(triple_ratio)(faces.code, faces.part, self.faces_eta(box)))

    def box_cache(self, box, rk, faces=None):
        """(cache, ranks) holding a box's four tile triples: the shared cache, or (lazy)
        the four computed now, the same ``triple_tensors`` as ``build_cache`` computes (or
        the codes of the robust ``faces``, the same codes)."""
        if not self.lazy:
            return self.cache, rk
        codes = lambda: faces.code if faces is not None else four_tensors(self.tensors, box).code
        return materialized(lambda: four_codes(codes()), box[0] >= 0), jnp.arange(4, dtype=jnp.int32)

    def dense(self, c, rk, box, faces=None):
        """(feasible, key) of every quadruple of a box from its triples' codes."""
        feasible, key = dense_box(c, rk, box, self.key_parts)
        if self.robust:
            feasible = feasible & jnp.transpose(self.robust_ok(box, faces), (1, 2, 3, 0))
        return feasible, key

    def exact(self, box, rank_all=False):
        """(feasible, key) of every quadruple of a box by the objective's own terms
        (``boxes.exact_box``)."""
        return exact_box(self.boundary, box, self.tile, self.count_n, self.min_sep, self.objective,
                         rank_all=rank_all, robust=self.robust_tol)

    def offer(self, feasible, key, box, best_keys, best_idx):
        """Merge a box's best quadruples into the running list if its maximum reaches the
        list's last key."""
        def merge(_):
            vals, idx = box_candidates(feasible, key, box, self.tile, self.top_k)
            return merge_candidates(best_keys, best_idx, vals, idx)

        kmax = float_max(jnp.where(feasible, key, -jnp.inf))
        return jax.lax.cond(kmax >= best_keys[-1], merge, lambda _: (best_keys, best_idx), None)

    # ---------------- pass 1: the best feasible quadruples (and the counts)
    def visit(self, state: SearchState, rank) -> SearchState:
        """Open box ``rank``: count it, scan it if it may hold a quadruple that can enter
        the list, and (robust) record its bound for a frame where nothing is feasible."""
        robust, lazy = self.robust, self.lazy
        box = self.boxes[rank]
        best_keys, best_idx, floor, near = state.best_keys, state.best_idx, state.floor, state.near
        faces = None
        if robust and lazy:  # the faces' codes are the lazy codes
            faces = self.box_faces(box, box[0] >= 0)
        c, rk = self.box_cache(box, self.ranks[rank], faces)
        n, unsure = count_box(c, rk)
        if robust:
            if not lazy:
                faces = self.box_faces(box, (n > 0) | unsure)
            # no closed quadruple, no robust one (a third of a robust box's time when computed anyway)
            n_robust = jax.lax.cond(n > 0, lambda _: self.robust_count(box, faces), lambda _: jnp.int32(0), None)
            # the box's bound for a frame where nothing is feasible, while nothing is (once
            # something is, or the incumbent is, it is never read): the triples' where a
            # closed quadruple may be collinear, else its dense scan's
            pending = ~jnp.isfinite(best_keys[0]) & ~jnp.isfinite(floor) & (unsure | (n > 0))
            near_box = jax.lax.cond(
                pending, lambda _: jax.lax.cond(unsure, lambda _: self.triples_ratio(box, faces),
                                                lambda _: self.closed_ratio(c, rk, box, faces), None),
                lambda _: jnp.float32(-jnp.inf), None)
            near = near.at[rank].set(near_box)
        if self.exact_only:
            unsure = jnp.bool_(True)
        thr = jnp.maximum(best_keys[-1], floor)

        def slow(_):
            f, k = self.exact(box)
            bk, bidx = self.offer(f, k, box, best_keys, best_idx)
            return jnp.sum(f, dtype=jnp.int32), bk, bidx, jnp.int32(0)

        def quick(_):
            def scan(_):
                f, k = self.dense(c, rk, box, faces)
                bk, bidx = self.offer(f, k, box, best_keys, best_idx)
                return jnp.sum(f, dtype=jnp.int32) if robust else n, bk, bidx, jnp.int32(1)

            # robust: the bits count closed quadruples, the dense pass the robust ones (of
            # the boxes where the faces allow one)
            hopeful = ((n_robust if robust else n) > 0) & ((self.bound[rank] >= thr) | self.scan_all)
            return jax.lax.cond(hopeful, scan, lambda _: (jnp.int32(0) if robust else n, best_keys, best_idx,
                                                          jnp.int32(0)), None)

        n, best_keys, best_idx, used = jax.lax.cond(unsure, slow, quick, None)
        lo, hi = add_count(state.lo, state.hi, n)
        return state._replace(opened=state.opened + 1, lo=lo, hi=hi, n_exact=state.n_exact + unsure.astype(jnp.int32),
                              n_dense=state.n_dense + used, best_keys=best_keys, best_idx=best_idx, near=near)

    def wanted(self, state: SearchState, rank):
        """Whether box ``rank`` (the next in order) must be opened: always with counts;
        without, while its bound reaches what the list and the incumbent hold."""
        live = state.opened < self.n_boxes
        return live if self.count else live & (self.bound[rank] >= jnp.maximum(state.best_keys[-1], state.floor))

    def visit_chunk(self, carry):
        """The next ``chunk`` boxes in order, opened until one is not wanted."""
        state, _ = carry
        chunk = self.chunk
        ranks_next = (self.full_order if self.full_order is not None
                      else best_unvisited(state.unvisited, chunk, self.n_boxes))

        def more(c):
            i, st = c
            return (i < chunk) & self.wanted(st, ranks_next[jnp.minimum(i, chunk - 1)])

        i, state = jax.lax.while_loop(more, lambda c: (c[0] + 1, self.visit(c[1], ranks_next[c[0]])),
                                      (jnp.int32(0), state))
        # the opened ones marked once a chunk (a scatter in the box loop copies the array every box)
        opened = jnp.where(jnp.arange(chunk) < i, ranks_next, self.n_slots)
        state = state._replace(unvisited=state.unvisited.at[opened].set(VISITED, mode="drop"))
        return state, i == chunk  # a chunk used up: the next may hold wanted boxes

    def first_pass(self, floor, restarts, best_init, near0) -> SearchState:
        """Pass 1 from the incumbent's ``floor``: the boxes in decreasing bound order
        until none is wanted."""
        state = SearchState(jnp.int32(0), floor, jnp.uint32(0), jnp.uint32(0), jnp.int32(0), jnp.int32(0),
                            *best_init, restarts, near0, self.unvisited0)
        return jax.lax.while_loop(lambda c: c[1] & (c[0].opened < self.n_boxes), self.visit_chunk,
                                  (state, jnp.bool_(True)))[0]

    # ---------------- pass 2: feasible quadruples within 1% of the optimum
    def within_pass(self, any_feasible, threshold):
        """(boxes opened, lo, hi): the count of feasible quadruples whose key reaches
        ``threshold``, over the boxes whose bound reaches it (they come first in
        ``full_order``; with counts only)."""
        full_order, n_boxes, n_boxes_max = self.full_order, self.n_boxes, self.n_boxes_max
        eps_bits = self.objective == "epsilon" and not self.robust  # epsilon >= t iff all four faces reach t

        def cond2(carry):
            b = carry[0]
            return any_feasible & (b < n_boxes) & (self.bound[full_order[jnp.minimum(b, n_boxes_max - 1)]] >= threshold)

        if eps_bits:
            count_cache = build_cache(self.n_triples, self.n_triples_max, self.tables3, self.tile,
                                      partial(self.tensors, threshold=threshold), self.objective, reuse=self.cache)
        else:
            count_cache = self.cache

        def body2(carry):
            b, lo2, hi2 = carry
            rank = full_order[b]
            box = self.boxes[rank]
            rk = self.ranks[rank]
            n, unsure = count_box(count_cache, rk)
            if self.exact_only:
                unsure = jnp.bool_(True)

            def within(fk):
                f, k = fk
                return jnp.sum(f & (k >= threshold), dtype=jnp.int32)

            def scan_within(_):
                return within(self.dense(self.cache, rk, box,
                                         self.box_faces(box, box[0] >= 0) if self.robust else None))

            if eps_bits:
                fast = lambda _: n
            else:
                fast = lambda _: jax.lax.cond(n > 0, scan_within, lambda _: jnp.int32(0), None)
            c = jax.lax.cond(unsure, lambda _: within(self.exact(box)), fast, None)
            lo2, hi2 = add_count(lo2, hi2, c)
            return b + 1, lo2, hi2

        return jax.lax.while_loop(cond2, body2, (jnp.int32(0), jnp.uint32(0), jnp.uint32(0)))

    # ---------------- nothing feasible: rank by violations
    def ranked_fallback(self, near, best_init):
        """(best_keys, best_idx) by the GA's fitness when nothing is feasible: every box
        (exact, slow), or (robust) the boxes in decreasing order of their bound on the
        fitness until it falls below the list (pass 1 visited every box, so each has its
        ``near`` bound)."""
        def ranked(box, carry):
            valid, key = self.exact(box, rank_all=True)
            return self.offer(valid, key, box, *carry)

        n_boxes, n_boxes_max = self.n_boxes, self.n_boxes_max
        if not self.robust:
            return jax.lax.fori_loop(0, n_boxes, lambda b, c: ranked(self.boxes[b], c), best_init)
        fit = jnp.where(self.live_box, fallback_bound(near), -jnp.inf)
        order3 = jnp.argsort(-fit[:n_boxes_max], stable=True).astype(jnp.int32)
        at = lambda b: order3[jnp.minimum(b, n_boxes_max - 1)]

        def cond3(carry):
            b, bk, _ = carry
            return (b < n_boxes) & (fit[at(b)] >= bk[-1])

        def body3(carry):
            b, bk, bidx = carry
            return (b + 1, *ranked(self.boxes[at(b)], (bk, bidx)))

        return jax.lax.while_loop(cond3, body3, (jnp.int32(0), *best_init))[1:]
