"""The global optimum over all C(N, 4) quadruples of one boundary: a certificate for the GA.

:func:`exhaustive` enumerates every grasp i < j < k < l of a boundary with N points inside
one jit-compiled program and returns the best one under the GA's own ranking
(``objective.ranking_key``): feasible grasps (four distinct contacts at least
``min_separation_mm`` apart, not all collinear, both moment senses, exact form closure)
by the paper's value, or by the epsilon quality with ``objective="epsilon"``; infeasible
grasps below all feasible ones.

Method: every test is a function of a triple
--------------------------------------------
Each of the four cofactors c_m = (-1)^(m+1) det(W without column m) of a quadruple
depends on three contacts only. With F(a, b, c) = r_a d_bc - r_b d_ac + r_c d_ab
(r = m / rho, d_xy the 2x2 minor of the force directions; the float32 expression of
``closure._cofactors``, which is called to evaluate it) the cofactors of i < j < k < l are

    c_0 = F(j, k, l),  c_1 = -F(i, k, l),  c_2 = F(i, j, l),  c_3 = -F(i, j, k),

and form closure is "all four beyond the tolerance, one sign". The collinearity test
(u2) is a test of the four triples, the separation test (u1) one of the six pairs, each
inside some triple, and form closure implies both moment senses (u3: W c = 0 with c > 0
makes sum_m c_m m_m / rho = 0, which needs both signs). So the feasibility of a
quadruple is the AND of four facts about its triples.

The index range is cut into tiles of T points (``chunk_size``, default 16). For every
tile triple A <= B <= C one pass computes the T^3 tensor of F once and keeps one byte per
index triple (a, b, c) (bit 0: F > tol, bit 1: F < -tol, bit 2: maybe collinear; the byte
is 0 unless a < b < c < N and all three pairs are separated), and the same bits packed
along c into uint32 words. The quadruples are then enumerated in boxes of tiles
I <= J <= K <= L (T^4 slots; the multisets are ranked in colex order, so the boxes of a
smaller N are a prefix): for each (i, j, k) of a box, the AND of three words (those of
(i, j, l), (i, k, l), (j, k, l)), chosen by the sign of c_3, has one bit per l of the tile
at which the quadruple is in form closure; popcount counts them. A box thus costs O(T^3)
word operations for T^4 quadruples, and for most boxes nothing but the count is needed:
the objective is evaluated quadruple by quadruple (exactly as ``objective._terms`` does:
(|m_i| + |m_j| + |m_k| + |m_l|) / (N_cw - N_ccw + 0.01), or the smallest face epsilon)
only in boxes whose upper bound reaches the running best (paper: the sum of the tiles'
largest |m| over 0.01; epsilon: the smallest of the four tile triples' largest face
epsilon); the boxes are visited in decreasing order of that bound, so few are. The boxes
form one ``lax.fori_loop`` whose carry holds the running best and the counts: nothing
returns to the host between boxes; N (``boundary.count``) and the separation are traced,
so every boundary of a bucket shares one compiled program.

The collinearity bit is a superset of the exact test (|cross| <= 2e-6 times the largest
squared distance on the boundary, the exact one uses the largest of the quadruple): the
rare box holding a closed grasp whose four triples all carry the bit is re-evaluated with
``objective._terms`` itself. Counts and the optimum agree with ``paper_terms`` evaluated
on every quadruple.

Ties: among quadruples of equal key the lexicographically smallest (i, j, k, l) wins (a
box's maxima are taken in row-major, i.e. lexicographic, order, and candidates from
different boxes are merged by (key, then indices)). When no quadruple is feasible, an
exact pass ranks all by their number of violated constraints (ranking_key), ties again to
the smallest quadruple. The within-1% count is a second pass over the boxes whose bound
reaches 99% of the optimum (paper: quadruple by quadruple; epsilon: epsilon >= t iff all
four faces reach t, so it is the popcount of codes rebuilt with the faces below t
cleared).

Memory: the triple cache holds about C(N/T + 2, 3) (T^3 + 12 T^2) bytes, the box tables
about 40 bytes a box (43 MB in all for a 512-point bucket, 342 MB for 1024, the largest
bucket accepted); a box's work arrays are a few hundred kB.
"""
from __future__ import annotations

import math
import time
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .boundary import Boundary
from .closure import FORM_CLOSURE_TOL, Contacts, _cofactors, epsilon_quality, gather_contacts
from .objective import COLLINEAR_RTOL, PAPER_EPS, _terms, penalized, ranking_key

OBJECTIVES = ("paper", "epsilon")
#: Default tile (box edge) T: boxes of T^4 = 65,536 quadruple slots.
DEFAULT_TILE = 16
#: The largest tile: the bits of a tile are packed into a uint32 word.
MAX_TILE = 32
#: The largest bucket :func:`exhaustive` accepts (its triple cache is ~330 MB at T = 16).
MAX_EXHAUSTIVE_BUCKET = 1024
#: The most memory the tables may take (a smaller chunk_size means more boxes).
MAX_TABLE_BYTES = 768 * 2**20
#: Bits of a triple's code byte.
_POS, _NEG, _FLAT = 1, 2, 4
_LIVE = _POS | _NEG


class ExhaustiveResult(NamedTuple):
    """The global optimum of one boundary, and counts over all quadruples (host values).

    Fields:
      indices: (4,) int32, the optimal quadruple, sorted (i < j < k < l).
      objective: the paper's f of it (value + violations * -1e20).
      value: the feasible part of f, (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01).
      violations: u1 + u2 + u3 + u4 (0 = feasible).
      form_closure: the exact test.
      epsilon: its Ferrari-Canny quality.
      n_quadruples: C(N, 4).
      n_feasible: the number of feasible quadruples.
      n_within_1pct: feasible quadruples whose maximized quantity (the value, or epsilon for
        ``objective="epsilon"``) is >= opt - 0.01 |opt| (float32), the optimum included; 0
        when nothing is feasible.
      seconds: wall time of the call (compilation included on a first call).
      top_indices: (top_k, 4) the best ``top_k`` quadruples, best first (row 0 is
        ``indices``); rows of -1 where fewer quadruples exist.
      top_keys: (top_k,) their ranking keys: the value (or epsilon) when feasible, else
        -1e20 * violations (see objective.ranking_key); -inf for missing rows.
    """

    indices: np.ndarray
    objective: float
    value: float
    violations: int
    form_closure: bool
    epsilon: float
    n_quadruples: int
    n_feasible: int
    n_within_1pct: int
    seconds: float
    top_indices: np.ndarray
    top_keys: np.ndarray


# ------------------------------------------------------------------ enumeration helpers
def _binomials(n_max: int, r: int) -> np.ndarray:
    """C(x, r) for x = 0 .. n_max as int32 (raises if it does not fit)."""
    table = np.array([math.comb(x, r) for x in range(n_max + 1)], dtype=np.int64)
    if table[-1] >= 2**31:
        raise ValueError("too many tiles for int32 ranks: use a larger chunk_size")
    return table.astype(np.int32)


def _decode(rank, tables):
    """Colex rank -> the multiset t_1 <= .. <= t_r (via the strictly increasing
    t_1 < t_2 + 1 < .. < t_r + r - 1), ``tables`` = [C(x, r), C(x, r - 1), .., C(x, 1)]."""
    out = []
    t = rank
    for table in tables:
        x = jnp.searchsorted(table, t, side="right").astype(jnp.int32) - 1
        t = t - table[x]
        out.append(x)
    r = len(tables)
    return [out[r - 1 - q] - q for q in range(r)]


def _rank3(a, b, c, tables3):
    """Colex rank of the tile triple a <= b <= c."""
    t3, t2, t1 = tables3
    return t1[a] + t2[b + 1] + t3[c + 2]


def _lex_less(a, b):
    """a < b lexicographically, for (..., 4) int arrays."""
    less = jnp.zeros(a.shape[:-1], bool)
    equal = jnp.ones(a.shape[:-1], bool)
    for m in range(4):
        less = less | (equal & (a[..., m] < b[..., m]))
        equal = equal & (a[..., m] == b[..., m])
    return less


def _add_count(lo, hi, c):
    """Add c to a 64-bit count held as two uint32 words."""
    new = lo + c.astype(jnp.uint32)
    return new, hi + (new < lo).astype(jnp.uint32)


def _table_bytes(bucket: int, tile: int) -> int:
    """The memory of the triple cache and the box tables of a bucket."""
    n_tiles = -(-bucket // tile)
    triples = -(-math.comb(n_tiles + 2, 3) // _CACHE_CHUNK) * _CACHE_CHUNK
    return triples * (tile**3 + 12 * tile**2 + 4) + 40 * math.comb(n_tiles + 3, 4)


def _u64(words) -> int:
    lo, hi = (int(np.asarray(w)) for w in words)
    return (hi << 32) | lo


# ------------------------------------------------------------------ the triple cache
class _Points(NamedTuple):
    """Per-point data padded to a multiple of the tile (slots >= count are masked)."""

    table: jax.Array  # (n_tiles, T, 5): x, y, a_x, a_y, m of each tile


def _tile_fields(pts: _Points, tiles, axes, tile: int):
    """Contacts (x, y, a_x, a_y, m, index) of tiles[q] varying along axes[q] of a 3-D
    tensor (one gather of the tile rows)."""
    rows = pts.table[jnp.stack(tiles)]
    base = jnp.arange(tile, dtype=jnp.int32)
    fields = [[] for _ in range(6)]
    for q, axis in enumerate(axes):
        shape = [1, 1, 1]
        shape[axis] = tile
        for f in range(5):
            fields[f].append(rows[q, :, f].reshape(shape))
        fields[5].append((tiles[q] * tile + base).reshape(shape))
    return fields


class _TripleTensors(NamedTuple):
    """One tile triple (A, B, C), tensors in the (c, a, b) layout (T, T, T)."""

    code: jax.Array  # uint8: _POS (F > tol), _NEG (F < -tol), _FLAT; 0 where masked
    part: jax.Array  # paper: (|m_a| + |m_b|) + |m_c|; epsilon: the face's epsilon


def _triple_tensors(pts: _Points, tiles, tile, rho, count, min_sep2, flat_tol, objective,
                    threshold=None):
    """F(a, b, c), the masks and the objective part for all index triples of tiles
    (A, B, C): a along axis 1, b along axis 2, c along axis 0 (the pack axis). With a
    ``threshold`` (epsilon), the sign bits are cleared where the face's epsilon is below
    it: the count of such codes is the count of quadruples whose epsilon reaches it."""
    px, py, ax, ay, m, idx = _tile_fields(pts, tiles, (1, 2, 0), tile)
    # closure._cofactors on contacts (a, a, b, c): its c_0 is F(a, b, c)
    con = Contacts(*(tuple(f[q] for q in (0, 0, 1, 2)) for f in (px, py, ax, ay, m, idx)))
    f = _cofactors(con, rho)[0]

    def sep(p, q):  # as objective._terms
        return jnp.square(px[p] - px[q]) + jnp.square(py[p] - py[q]) >= min_sep2

    mask = (idx[0] < idx[1]) & (idx[1] < idx[2]) & (idx[2] < count) & sep(0, 1) & sep(0, 2) & sep(1, 2)
    cross = (px[1] - px[0]) * (py[2] - py[0]) - (py[1] - py[0]) * (px[2] - px[0])
    tol = FORM_CLOSURE_TOL
    code = (
        jnp.where(f > tol, _POS, 0) + jnp.where(f < -tol, _NEG, 0)
        + jnp.where(jnp.abs(cross) <= flat_tol, _FLAT, 0)
    ).astype(jnp.uint8)
    code = jnp.where(mask, code, jnp.uint8(0))
    if objective == "paper":
        part = (jnp.abs(m[0]) + jnp.abs(m[1])) + jnp.abs(m[2])
    else:  # as closure.epsilon_quality: |c| / |(w_b - w_a) x (w_c - w_a)|
        w = [(ax[q], ay[q], m[q] / rho) for q in range(3)]
        u = [w[1][e] - w[0][e] for e in range(3)]
        v = [w[2][e] - w[0][e] for e in range(3)]
        n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
        area2 = jnp.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        part = jnp.abs(f) / jnp.where(area2 > 0, area2, jnp.inf)
        if threshold is not None:
            code = jnp.where(part >= threshold, code, code & jnp.uint8(_FLAT))
    shape = (tile, tile, tile)
    return _TripleTensors(jnp.broadcast_to(code, shape), jnp.broadcast_to(part, shape))


def _pack(code):
    """(3, T, T) uint32: the pos, neg and flat bits of a (c, a, b) code tensor packed
    along c (bit q of word [a, b] stands for c = C * T + q)."""
    tile = code.shape[0]
    weight = (jnp.uint32(1) << jnp.arange(tile, dtype=jnp.uint32)).reshape(tile, 1, 1)
    words = [jnp.sum(jnp.where((code & bit) != 0, weight, jnp.uint32(0)), axis=0, dtype=jnp.uint32)
             for bit in (_POS, _NEG, _FLAT)]
    return jnp.stack(words)


class _Cache(NamedTuple):
    codes: jax.Array  # (n_triples, T, T, T) uint8, (c, a, b) layout
    words: jax.Array  # (n_triples, 3, T, T) uint32 over (a, b): pos, neg, flat bits along c
    top: jax.Array  # (n_triples,) epsilon: the largest face epsilon of a live triple (or 0)


#: Tile triples computed per step of the cache loop (vectorized).
_CACHE_CHUNK = 32


def _materialized(fn, always_true):
    """fn() computed inside a conditional on ``always_true`` (a traced predicate, true at
    run time, that XLA cannot fold): its outputs are materialized, so XLA cannot fuse the
    computation into (and recompute it in) each of several consumers. (On the CPU
    jax.lax.optimization_barrier does not prevent that fusion.)"""
    shapes = jax.eval_shape(fn)
    zeros = lambda: jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    return jax.lax.cond(always_true, fn, zeros)


def _float_max(x):
    """max of a float32 array (no NaN) through an order-preserving map of its bits to
    int32: an integer max reduction vectorizes on the CPU, the float one does not."""
    flip = lambda b: b ^ ((b >> 31) & jnp.int32(0x7FFFFFFF))  # an involution
    bits = flip(jax.lax.bitcast_convert_type(x, jnp.int32))
    return jax.lax.bitcast_convert_type(flip(jnp.max(bits)), jnp.float32)


def _build_cache(n_triples, n_triples_max, tables3, tile, tensors, objective, reuse=None) -> _Cache:
    """The code tensors and packed words of all tile triples of ranks < n_triples
    (written over ``reuse``, a cache no longer needed, when given: one buffer)."""
    chunk = _CACHE_CHUNK
    n_pad = -(-n_triples_max // chunk) * chunk

    def one(t):
        tri = tensors(tuple(_decode(t, tables3)))
        if objective == "paper":
            return tri.code, jnp.float32(0)
        return tri.code, _float_max(jnp.where((tri.code & _LIVE) != 0, tri.part, 0.0))

    def body(q, cache):
        t = jnp.minimum(q * chunk + jnp.arange(chunk, dtype=jnp.int32), n_triples_max - 1)
        codes, top = _materialized(lambda: jax.vmap(one)(t), q >= 0)
        words = jax.vmap(_pack)(codes)
        put = lambda full, part: jax.lax.dynamic_update_slice_in_dim(full, part, q * chunk, 0)
        return _Cache(put(cache.codes, codes), put(cache.words, words), put(cache.top, top))

    init = reuse if reuse is not None else _Cache(
        jnp.zeros((n_pad, tile, tile, tile), jnp.uint8),
        jnp.zeros((n_pad, 3, tile, tile), jnp.uint32),
        jnp.zeros((n_pad,), jnp.float32),
    )
    return jax.lax.fori_loop(0, (n_triples + chunk - 1) // chunk, body, init)


# ------------------------------------------------------------------ box kernels
def _count_box(cache: _Cache, ranks):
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
    positive = jnp.where(has(_NEG), w2[p] & w1[n] & w0[p], zero)  # all c_m > tol
    negative = jnp.where(has(_POS), w2[n] & w1[p] & w0[n], zero)  # all c_m < -tol
    closed = positive | negative
    flat = jnp.where(has(_FLAT), w2[f] & w1[f] & w0[f], zero)
    sure = jax.lax.population_count(closed & ~flat).astype(jnp.int32)
    unsure = ((closed & flat) != zero).astype(jnp.int32)
    tile = c3.shape[0]
    if tile**4 < 2**17:  # one reduction: the count below bit 17, the unsure above it
        both = jnp.sum(sure + (unsure << 17))
        return both & ((1 << 17) - 1), (both >> 17) > 0
    return jnp.sum(sure), jnp.any(unsure > 0)


def _swap_signs(code):
    """The code of -F: pos and neg bits exchanged."""
    return (code & _FLAT) | ((code & _POS) << 1) | ((code & _NEG) >> 1)


def _dense_box(cache: _Cache, ranks, box, key_parts):
    """(feasible, key) as (i, j, k, l) arrays of one box: the AND of its four triples'
    codes per quadruple, and the objective where the result is one sign without the
    collinearity bit."""
    t3, t2, t1, t0 = ranks
    tile = cache.codes.shape[-1]
    # box layout (l, i, j, k); code tensors are (c, a, b)
    r3 = _swap_signs(jnp.transpose(cache.codes[t3], (1, 2, 0)))[None]  # (1, i, j, k)
    r2 = cache.codes[t2][:, :, :, None]  # (l, i, j, 1)
    r1 = _swap_signs(cache.codes[t1])[:, :, None, :]  # (l, i, 1, k)
    r0 = cache.codes[t0][:, None, :, :]  # (l, 1, j, k)
    r = (r3 & r2) & (r1 & r0)
    feasible = (r == _POS) | (r == _NEG)
    key = key_parts(box, tile)
    to_ijkl = lambda x: jnp.transpose(x, (1, 2, 3, 0))
    return to_ijkl(feasible), to_ijkl(key)


def _box_indices(box, tile):
    base = jnp.arange(tile, dtype=jnp.int32)
    return [t * tile + base for t in box]


def _exact_box(boundary, box, tile, count, min_sep, objective, rank_all=False):
    """(feasible, key) of one box as (i, j, k, l) arrays by objective._terms itself (with
    gathers: the slow path).

    With ``rank_all`` the key is ranking_key(terms) for every valid quadruple (the
    no-feasible fallback, "feasible" then means valid); otherwise the objective.
    """
    ti, tj, tk, tl = _box_indices(box, tile)
    grid = jnp.stack(jnp.meshgrid(ti, tj, tk, tl, indexing="ij"), axis=-1)  # (T,T,T,T,4)
    valid = (grid[..., 0] < grid[..., 1]) & (grid[..., 1] < grid[..., 2]) & (
        grid[..., 2] < grid[..., 3]
    ) & (grid[..., 3] < count)
    safe = jnp.where(valid[..., None], grid, jnp.arange(4, dtype=jnp.int32))
    con = gather_contacts(boundary, safe)
    terms = _terms(con, boundary.rho, min_sep, FORM_CLOSURE_TOL)
    if rank_all:
        return valid, ranking_key(terms)
    feasible = valid & (terms.violations == 0)
    key = terms.value if objective == "paper" else epsilon_quality(boundary, safe)
    return feasible, key


def _box_candidates(feasible, key, box, tile, k):
    """The k best (key, indices) of a box from (i, j, k, l) arrays; ties in row-major,
    i.e. lexicographic, order (lax.top_k keeps the lower index first)."""
    flat = jnp.where(feasible, key, -jnp.inf).reshape(-1)
    size = flat.shape[0]
    if k == 1:  # the first maximum, by integer reductions (vectorized)
        top = _float_max(flat)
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


def _merge(best_keys, best_idx, keys, idx):
    """The len(best_keys) best of two candidate lists, by key (descending), then by
    indices (lexicographically ascending)."""
    k = best_keys.shape[0]
    all_keys = jnp.concatenate([best_keys, keys])
    all_idx = jnp.concatenate([best_idx, idx])
    if k == 1:
        better = (keys[0] > best_keys[0]) | ((keys[0] == best_keys[0]) & _lex_less(idx[0], best_idx[0]))
        return jnp.where(better, keys, best_keys), jnp.where(better, idx, best_idx)
    order = jnp.lexsort((all_idx[:, 3], all_idx[:, 2], all_idx[:, 1], all_idx[:, 0], -all_keys))[:k]
    return all_keys[order], all_idx[order]


# ------------------------------------------------------------------ the program
@partial(jax.jit, static_argnames=("tile", "objective", "top_k", "exact_only"))
def _exhaustive_jit(boundary: Boundary, min_separation_mm, tile: int, objective: str,
                    top_k: int = 1, exact_only: bool = False):
    """The whole enumeration (see the module docstring); ``exact_only`` (testing) sends
    every box through objective._terms."""
    bucket = boundary.points.shape[-2]
    n_tiles_max = -(-bucket // tile)
    padded = n_tiles_max * tile
    count = boundary.count
    rho = boundary.rho
    f32 = jnp.float32
    take = jnp.arange(padded, dtype=jnp.int32) % count
    columns = [boundary.points[take, 0], boundary.points[take, 1], boundary.normals[take, 0],
               boundary.normals[take, 1], boundary.moments[take]]
    pts = _Points(jnp.stack(columns, axis=-1).reshape(n_tiles_max, tile, 5))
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

    n_tiles = (count + tile - 1) // tile
    tables4 = [jnp.asarray(_binomials(n_tiles_max + 3, r)) for r in (4, 3, 2, 1)]
    tables3 = [jnp.asarray(_binomials(n_tiles_max + 2, r)) for r in (3, 2, 1)]
    n_boxes_max = math.comb(n_tiles_max + 3, 4)
    n_triples_max = math.comb(n_tiles_max + 2, 3)
    n_boxes = tables4[0][n_tiles + 3]
    n_triples = tables3[0][n_tiles + 2]

    tensors = partial(_triple_tensors, pts, tile=tile, rho=rho, count=count, min_sep2=min_sep2,
                      flat_tol=flat_tol, objective=objective)
    cache = _build_cache(n_triples, n_triples_max, tables3, tile, tensors, objective)

    # every box, its tile triples and its bound, best bound first
    boxes = jnp.stack(_decode(jnp.arange(n_boxes_max, dtype=jnp.int32), tables4), axis=-1)
    bi, bj, bk, bl = (boxes[:, q] for q in range(4))
    ranks = jnp.stack([_rank3(bi, bj, bk, tables3), _rank3(bi, bj, bl, tables3),
                       _rank3(bi, bk, bl, tables3), _rank3(bj, bk, bl, tables3)], axis=-1)
    if objective == "paper":  # f <= (|m_i| + |m_j| + |m_k| + |m_l|) / 0.01
        tile_max = jnp.max(am.reshape(n_tiles_max, tile), axis=1)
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
        e3, e2, e1, e0 = _materialized(faces, i >= 0)  # T^3 each, not per quadruple
        e3 = jnp.transpose(e3, (1, 2, 0))[None]  # (1, i, j, k): |c_3| / face (i, j, k)
        e2 = e2[:, :, :, None]  # (l, i, j, 1)
        e1 = e1[:, :, None, :]  # (l, i, 1, k)
        e0 = e0[:, None, :, :]  # (l, 1, j, k)
        return jnp.minimum(jnp.minimum(e0, e1), jnp.minimum(e2, e3))

    def dense(rk, box):
        return _dense_box(cache, rk, box, key_parts)

    def exact(box):
        return _exact_box(boundary, box, tile, count, min_sep, objective)

    def offer(feasible, key, box, best_keys, best_idx):
        """Merge a box's best quadruples into the running list if its maximum reaches the
        list's last key."""
        def merge(_):
            vals, idx = _box_candidates(feasible, key, box, tile, top_k)
            return _merge(best_keys, best_idx, vals, idx)

        kmax = _float_max(jnp.where(feasible, key, -jnp.inf))
        return jax.lax.cond(kmax >= best_keys[-1], merge, lambda _: (best_keys, best_idx), None)

    big = jnp.iinfo(jnp.int32).max

    # ---------------- pass 1: counts and the best feasible quadruples
    def body1(b, carry):
        lo, hi, n_exact, n_dense, best_keys, best_idx = carry
        rank = order[b]
        box = boxes[rank]
        rk = ranks[rank]
        n, unsure = _count_box(cache, rk)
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
                return bk, bidx, jnp.int32(1)

            hopeful = (n > 0) & (bound[rank] >= best_keys[-1])
            bk, bidx, used = jax.lax.cond(hopeful, scan, lambda _: (best_keys, best_idx, jnp.int32(0)), None)
            return n, bk, bidx, used

        n, best_keys, best_idx, used = jax.lax.cond(unsure, slow, quick, None)
        lo, hi = _add_count(lo, hi, n)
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

    if objective == "epsilon":  # epsilon >= t iff all four faces reach t: count bits
        count_cache = _build_cache(n_triples, n_triples_max, tables3, tile,
                                   partial(tensors, threshold=threshold), objective, reuse=cache)
    else:
        count_cache = cache

    def body2(carry):
        b, lo2, hi2 = carry
        rank = order[b]
        box = boxes[rank]
        rk = ranks[rank]
        n, unsure = _count_box(count_cache, rk)
        if exact_only:
            unsure = jnp.bool_(True)

        def within(fk):
            f, k = fk
            return jnp.sum(f & (k >= threshold), dtype=jnp.int32)

        if objective == "epsilon":
            fast = lambda _: n
        else:
            fast = lambda _: jax.lax.cond(n > 0, lambda _: within(dense(rk, box)), lambda _: jnp.int32(0), None)
        c = jax.lax.cond(unsure, lambda _: within(exact(box)), fast, None)
        lo2, hi2 = _add_count(lo2, hi2, c)
        return b + 1, lo2, hi2

    n_pass2, lo2, hi2 = jax.lax.while_loop(cond2, body2, (jnp.int32(0), jnp.uint32(0), jnp.uint32(0)))

    # ---------------- nothing feasible: rank all by violations (exact, slow)
    def rank_all(_):
        def body3(b, carry):
            bk, bidx = carry
            box = boxes[b]
            valid, key = _exact_box(boundary, box, tile, count, min_sep, objective, rank_all=True)
            return offer(valid, key, box, bk, bidx)

        return jax.lax.fori_loop(0, n_boxes, body3, init[4:])

    best_keys, best_idx = jax.lax.cond(any_feasible, lambda _: (best_keys, best_idx), rank_all, None)
    best_idx = jnp.where(jnp.isfinite(best_keys)[:, None], best_idx, -1)

    top = jnp.maximum(best_idx[0], 0)
    con = gather_contacts(boundary, top)
    terms = _terms(con, rho, min_sep, FORM_CLOSURE_TOL)
    return dict(
        indices=best_idx[0],
        objective=penalized(terms),
        value=terms.value,
        violations=terms.violations,
        form_closure=terms.form_closure,
        epsilon=epsilon_quality(boundary, top),
        top_keys=best_keys,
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
    chunk_size: int | None = None,
    top_k: int = 1,
) -> ExhaustiveResult:
    """The global optimum over all C(N, 4) quadruples i < j < k < l of one boundary.

    The ranking is the GA's (objective.ranking_key): feasible grasps (u1..u4 all 0,
    ``min_separation_mm`` included) by the paper's value (eq. 2) or, with
    ``objective="epsilon"``, by the Ferrari-Canny epsilon quality; every feasible grasp
    ranks above every infeasible one, and those rank by their number of violations. Ties
    go to the lexicographically smallest quadruple. One compiled program per (bucket,
    chunk_size, objective, top_k); N and the separation are traced, so another boundary of
    the same bucket reuses it. Memory stays below ~50 MB for a 512-point bucket.

    Args:
      boundary: one (unbatched) ``Boundary`` (bucket <= 1024 points).
      objective: ``"paper"`` (maximize the paper's f) or ``"epsilon"`` (maximize epsilon
        among feasible grasps).
      min_separation_mm: the smallest distance between two contacts (as in GAConfig).
      chunk_size: the tile T: the quadruples are enumerated in boxes of T^4 slots (tile
        I <= J <= K <= L); 1 <= T <= 32, default 16 (fastest on a CPU: 65,536 slots a
        box). Any T gives the same answer (T need not divide N).
      top_k: also return the ``top_k`` best quadruples (``top_indices``, ``top_keys``).

    Returns:
      An :class:`ExhaustiveResult` of host values.

    Raises:
      ValueError: for an unknown objective, a batched boundary, a bucket above 1024, or
        a chunk_size or top_k out of range.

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
    if not isinstance(boundary, Boundary) or boundary.points.ndim != 2:
        raise ValueError("exhaustive takes one unbatched Boundary (index a batch with .select(i))")
    if boundary.bucket > MAX_EXHAUSTIVE_BUCKET:
        raise ValueError(
            f"exhaustive accepts buckets up to {MAX_EXHAUSTIVE_BUCKET} points, got {boundary.bucket}; "
            "resample the boundary to fewer points"
        )
    tile = DEFAULT_TILE if chunk_size is None else chunk_size
    if not isinstance(tile, (int, np.integer)) or isinstance(tile, bool) or not 1 <= tile <= MAX_TILE:
        raise ValueError(f"chunk_size (the tile) must be an integer in [1, {MAX_TILE}], got {chunk_size!r}")
    if not isinstance(top_k, (int, np.integer)) or isinstance(top_k, bool) or top_k < 1:
        raise ValueError(f"top_k must be a positive integer, got {top_k!r}")
    ms = float(min_separation_mm)
    if not math.isfinite(ms) or ms < 0:
        raise ValueError(f"min_separation_mm must be a finite number >= 0, got {min_separation_mm!r}")
    need = _table_bytes(boundary.bucket, int(tile))
    if need > MAX_TABLE_BYTES:
        raise ValueError(
            f"chunk_size {tile} on a {boundary.bucket}-point bucket needs {need / 2**20:.0f} MB of "
            f"tables (limit {MAX_TABLE_BYTES / 2**20:.0f} MB): use a larger chunk_size"
        )
    t0 = time.perf_counter()
    out = _exhaustive_jit(boundary, jnp.float32(ms), int(tile), objective, int(top_k))
    out = jax.device_get(out)
    seconds = time.perf_counter() - t0
    n_feasible = _u64(out["n_feasible"])
    return ExhaustiveResult(
        indices=np.asarray(out["indices"], np.int32),
        objective=float(out["objective"]),
        value=float(out["value"]),
        violations=int(out["violations"]),
        form_closure=bool(out["form_closure"]),
        epsilon=float(out["epsilon"]),
        n_quadruples=math.comb(int(boundary.count), 4),
        n_feasible=n_feasible,
        n_within_1pct=_u64(out["n_within"]) if n_feasible else 0,
        seconds=seconds,
        top_indices=np.asarray(out["top_indices"], np.int32),
        top_keys=np.asarray(out["top_keys"], np.float32),
    )
