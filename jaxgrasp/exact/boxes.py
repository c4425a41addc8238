"""Box kernels: one box of tiles I <= J <= K <= L (T^4 quadruple slots) counted from its
four tile triples' codes, scanned for its best quadruples, or evaluated exactly.
"""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from ..closure import FORM_CLOSURE_TOL, epsilon_quality
from ..contacts import gather_contacts
from ..objective import fitness, terms_of_contacts
from .tiles import lex_less
from .triples import FLAT, NEG, POS, TripleCache, float_max, materialized


def count_box(cache: TripleCache, ranks):
    """(feasible count, any uncertain) of box (I, J, K, L) from its tile triples' ranks
    (t3, t2, t1, t0) = ranks of (I, J, K), (I, J, L), (I, K, L), (J, K, L).

    Over (k, i, j): c_3 = -F(i, j, k) from the code tensor; the words of F(i, j, l),
    F(i, k, l), F(j, k, l) hold, per bit l, whether c_2 = F(i,j,l), c_1 = -F(i,k,l),
    c_0 = F(j,k,l) pass the tolerance with each sign."""
    t3, t2, t1, t0 = ranks
    c3 = cache.codes[t3]  # (k, i, j)
    w2 = cache.words[t2][:, None, :, :]  # (3, 1, i, j)
    w1 = jnp.swapaxes(cache.words[t1], 1, 2)[:, :, :, None]  # (3, k, i, 1)
    w0 = jnp.swapaxes(cache.words[t0], 1, 2)[:, :, None, :]  # (3, k, 1, j)
    zero = jnp.uint32(0)
    has = lambda bit: (c3 & bit) != 0
    p, n, f = 0, 1, 2
    positive = jnp.where(has(NEG), w2[p] & w1[n] & w0[p], zero)  # all c_m > tol
    negative = jnp.where(has(POS), w2[n] & w1[p] & w0[n], zero)  # all c_m < -tol
    closed = positive | negative
    flat = jnp.where(has(FLAT), w2[f] & w1[f] & w0[f], zero)
    sure = jax.lax.population_count(closed & ~flat).astype(jnp.int32)
    unsure = ((closed & flat) != zero).astype(jnp.int32)
    tile = c3.shape[0]
    if tile**4 < 2**17:  # one reduction: the count below bit 17, the unsure above it
        both = jnp.sum(sure + (unsure << 17))
        return both & ((1 << 17) - 1), (both >> 17) > 0
    return jnp.sum(sure), jnp.any(unsure > 0)


def swap_signs(code):
    """The code of -F: pos and neg bits exchanged."""
    return (code & FLAT) | ((code & POS) << 1) | ((code & NEG) >> 1)


def dense_box(cache: TripleCache, ranks, box, key_parts):
    """(feasible, key) as (i, j, k, l) arrays of one box: the AND of its four triples'
    codes per quadruple, and the objective where the result is one sign without the
    collinearity bit."""
    t3, t2, t1, t0 = ranks
    tile = cache.codes.shape[-1]
    # box layout (l, i, j, k); code tensors are (c, a, b)
    r3 = swap_signs(jnp.transpose(cache.codes[t3], (1, 2, 0)))[None]  # (1, i, j, k)
    r2 = cache.codes[t2][:, :, :, None]  # (l, i, j, 1)
    r1 = swap_signs(cache.codes[t1])[:, :, None, :]  # (l, i, 1, k)
    r0 = cache.codes[t0][:, None, :, :]  # (l, 1, j, k)
    r = (r3 & r2) & (r1 & r0)
    feasible = (r == POS) | (r == NEG)
    key = key_parts(box, tile)
    to_ijkl = lambda x: jnp.transpose(x, (1, 2, 3, 0))
    return to_ijkl(feasible), to_ijkl(key)


def box_indices(box, tile):
    base = jnp.arange(tile, dtype=jnp.int32)
    return [t * tile + base for t in box]


def exact_box(boundary, box, tile, count, min_sep, objective, rank_all=False, robust=None):
    """(feasible, key) of one box as (i, j, k, l) arrays by objective.terms_of_contacts itself (with
    gathers: the slow path); ``robust``: a ``closure.Tolerance`` feasibility includes.

    With ``rank_all`` the key is fitness(terms) for every valid quadruple (the
    no-feasible fallback, "feasible" then means valid); otherwise the objective.
    """
    ti, tj, tk, tl = box_indices(box, tile)
    grid = jnp.stack(jnp.meshgrid(ti, tj, tk, tl, indexing="ij"), axis=-1)  # (T,T,T,T,4)
    valid = (grid[..., 0] < grid[..., 1]) & (grid[..., 1] < grid[..., 2]) & (
        grid[..., 2] < grid[..., 3]
    ) & (grid[..., 3] < count)
    safe = jnp.where(valid[..., None], grid, jnp.arange(4, dtype=jnp.int32))
    con = gather_contacts(boundary, safe, turn=robust is not None)
    terms = terms_of_contacts(con, boundary.rho, min_sep, FORM_CLOSURE_TOL, robust=robust)
    if rank_all:
        return valid, fitness(terms)
    feasible = valid & (terms.violations == 0)
    key = terms.value if objective == "paper" else epsilon_quality(boundary, safe)
    return feasible, key


def box_candidates(feasible, key, box, tile, k):
    """The k best (key, indices) of a box from (i, j, k, l) arrays; ties in row-major,
    i.e. lexicographic, order (lax.top_k keeps the lower index first)."""
    flat = jnp.where(feasible, key, -jnp.inf).reshape(-1)
    size = flat.shape[0]
    if k == 1:  # the first maximum, by integer reductions (vectorized)
        top = float_max(flat)
        pos = jnp.min(jnp.where(flat == top, jnp.arange(size, dtype=jnp.int32), size))
        pos = jnp.minimum(pos, size - 1)[None]
        vals = top[None]
    else:
        vals, pos = jax.lax.top_k(flat, min(k, size))
        pos = pos.astype(jnp.int32)
        if k > size:
            vals = jnp.concatenate([vals, jnp.full((k - size,), -jnp.inf, vals.dtype)])
            pos = jnp.concatenate([pos, jnp.zeros((k - size,), jnp.int32)])
    digits = []
    for _ in range(4):
        digits.append(pos % tile)
        pos = pos // tile
    ll, kk, jj, ii = digits
    idx = jnp.stack([box[0] * tile + ii, box[1] * tile + jj, box[2] * tile + kk, box[3] * tile + ll], -1)
    return vals, idx


def merge_candidates(best_keys, best_idx, keys, idx):
    """The len(best_keys) best of two candidate lists, by key (descending), then by
    indices (lexicographically ascending)."""
    k = best_keys.shape[0]
    all_keys = jnp.concatenate([best_keys, keys])
    all_idx = jnp.concatenate([best_idx, idx])
    if k == 1:
        better = (keys[0] > best_keys[0]) | ((keys[0] == best_keys[0]) & lex_less(idx[0], best_idx[0]))
        return jnp.where(better, keys, best_keys), jnp.where(better, idx, best_idx)
    order = jnp.lexsort((all_idx[:, 3], all_idx[:, 2], all_idx[:, 1], all_idx[:, 0], -all_keys))[:k]
    return all_keys[order], all_idx[order]


def sign_patterns():
    """The moment signs (0: cw, m < 0; 1: ccw, m > 0; 2: zero) a feasible quadruple's four
    slots can take with N_cw - N_ccw >= 0, and that difference: (patterns (P, 4), diffs (P,)).
    u3 asks for both senses; a difference < 0 makes the value <= 0."""
    pats, diffs = [], []
    for s in itertools.product(range(3), repeat=4):
        cw, ccw = s.count(0), s.count(1)
        if cw >= 1 and ccw >= 1 and cw >= ccw:
            pats.append(s)
            diffs.append(cw - ccw)
    return np.array(pats, np.int32), np.array(diffs, np.float32)


def paper_bounds(moments, graspable, boxes, tile: int, eps: float):
    """An upper bound on the paper value (|m_i| + |m_j| + |m_k| + |m_l|) / (N_cw - N_ccw + eps)
    of every feasible quadruple of each box (I, J, K, L), (n_boxes,).

    With M_s(t) the largest |m| of sign s (cw, ccw, zero) over tile t's points that may be
    contacts (-inf for none), a quadruple whose slots have signs (s_1..s_4) has a value
    <= ((M_s1(I) + M_s2(J)) + M_s3(K)) + M_s4(L) over (d + eps), d = N_cw - N_ccw: the
    float32 sums are monotone and taken in the order the keys are (``dense_box``'s
    key_parts), so the bound holds in float32 up to the rounding of the quotient (an ulp:
    the search pads every bound by 1e-5 of its magnitude). The bound is the
    largest over the sign patterns a feasible quadruple may have (``sign_patterns``), and
    0 for boxes where only d < 0 is possible (values <= 0).

    Args:
      moments: (padded,) float32 moments of the points, tile by tile.
      graspable: (padded,) bool: may the point be a contact.
      boxes: (n_boxes, 4) int32 tile numbers I <= J <= K <= L.
      tile: the tile size T.
      eps: the paper's 0.01.

    Returns:
      (n_boxes,) float32.
    """
    am = jnp.abs(moments)
    signs = [moments < 0, moments > 0, moments == 0]
    per_tile = jnp.stack([jnp.max(jnp.where(graspable & s, am, -jnp.inf).reshape(-1, tile), axis=1)
                          for s in signs])  # (3, n_tiles)
    # (n_boxes, 4, 3): one gather, materialized (fused, XLA gathers again for every pattern: 2.7x slower)
    rows = materialized(lambda: per_tile.T[boxes], boxes[0, 0] >= 0)
    best = jnp.zeros(boxes.shape[:1], jnp.float32)
    pats, diffs = sign_patterns()
    for d in sorted(set(diffs.tolist())):  # one division per difference: rounding is monotone
        top = None
        for pat in pats[diffs == d]:
            total = ((rows[:, 0, pat[0]] + rows[:, 1, pat[1]]) + rows[:, 2, pat[2]]) + rows[:, 3, pat[3]]
            top = total if top is None else jnp.maximum(top, total)
        best = jnp.maximum(best, top / (jnp.float32(d) + jnp.float32(eps)))
    return best
