"""The triple cache: every test of a quadruple as a function of its triples.

For every tile triple A <= B <= C, one pass computes the T^3 tensor of
F(a, b, c) = r_a d_bc - r_b d_ac + r_c d_ab (a cofactor of any quadruple holding the three
contacts) and keeps one code byte per index triple (``POS``: F > tol, ``NEG``: F < -tol,
``FLAT``: maybe collinear; 0 unless a < b < c < N, all three pairs are separated and all
three points may be contacts: ``Boundary.graspable``, u5 of ``objective.terms_of_contacts``), the
same bits packed along c into uint32 words, and for the epsilon objective the largest
face epsilon of the triple.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..closure import FORM_CLOSURE_TOL, cofactors_of_contacts
from ..contacts import Contacts
from .tiles import colex_decode

#: Bits of a triple's code byte.
POS, NEG, FLAT = 1, 2, 4
LIVE = POS | NEG


class TilePoints(NamedTuple):
    """Per-point data padded to a multiple of the tile (slots >= count are masked)."""

    table: jax.Array  # (n_tiles, T, 6): x, y, a_x, a_y, m, graspable (1.0 or 0.0) of each tile


def tile_fields(pts: TilePoints, tiles, axes, tile: int):
    """Contacts (x, y, a_x, a_y, m, graspable, index) of tiles[q] varying along axes[q] of a
    3-D tensor (one gather of the tile rows)."""
    rows = pts.table[jnp.stack(tiles)]
    base = jnp.arange(tile, dtype=jnp.int32)
    fields = [[] for _ in range(7)]
    for q, axis in enumerate(axes):
        shape = [1, 1, 1]
        shape[axis] = tile
        for f in range(6):
            fields[f].append(rows[q, :, f].reshape(shape))
        fields[6].append((tiles[q] * tile + base).reshape(shape))
    return fields


class TripleTensors(NamedTuple):
    """One tile triple (A, B, C), tensors in the (c, a, b) layout (T, T, T); or a box's
    four triples (``four_tensors``), (4, T, T, T)."""

    code: jax.Array  # uint8: POS (F > tol), NEG (F < -tol), FLAT; 0 where masked
    part: jax.Array  # paper: (|m_a| + |m_b|) + |m_c|; epsilon: the face's epsilon


def triple_tensors(pts: TilePoints, tiles, tile, rho, count, min_sep2, flat_tol, objective,
                    threshold=None):
    """F(a, b, c), the masks and the objective part for all index triples of tiles
    (A, B, C): a along axis 1, b along axis 2, c along axis 0 (the pack axis). With a
    ``threshold`` (epsilon), the sign bits are cleared where the face's epsilon is below
    it: the count of such codes is the count of quadruples whose epsilon reaches it."""
    px, py, ax, ay, m, grasp, idx = tile_fields(pts, tiles, (1, 2, 0), tile)
    # closure.cofactors_of_contacts on contacts (a, a, b, c): its c_0 is F(a, b, c)
    con = Contacts(*(tuple(f[q] for q in (0, 0, 1, 2)) for f in (px, py, ax, ay, m, idx)))
    f = cofactors_of_contacts(con, rho)[0]

    def sep(p, q):  # as objective.terms_of_contacts
        return jnp.square(px[p] - px[q]) + jnp.square(py[p] - py[q]) >= min_sep2

    mask = (idx[0] < idx[1]) & (idx[1] < idx[2]) & (idx[2] < count) & sep(0, 1) & sep(0, 2) & sep(1, 2)
    # u5: a quadruple is closed only if its four triples' codes are, so it never holds a
    # point that may not be a contact
    mask = mask & (grasp[0] > 0) & (grasp[1] > 0) & (grasp[2] > 0)
    cross = (px[1] - px[0]) * (py[2] - py[0]) - (py[1] - py[0]) * (px[2] - px[0])
    tol = FORM_CLOSURE_TOL
    code = (
        jnp.where(f > tol, POS, 0) + jnp.where(f < -tol, NEG, 0)
        + jnp.where(jnp.abs(cross) <= flat_tol, FLAT, 0)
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
            code = jnp.where(part >= threshold, code, code & jnp.uint8(FLAT))
    shape = (tile, tile, tile)
    return TripleTensors(jnp.broadcast_to(code, shape), jnp.broadcast_to(part, shape))


def box_triples(box):
    """(4, 3): a box's tile triples (I, J, K), (I, J, L), (I, K, L), (J, K, L)."""
    i, j, k, l = box
    return jnp.stack([jnp.stack(t) for t in ((i, j, k), (i, j, l), (i, k, l), (j, k, l))])


def four_tensors(tensors, box) -> TripleTensors:
    """``tensors`` (``triple_tensors`` partially applied to a boundary's tiles) of a box's four
    triples in one vectorized pass: a quarter of the small kernels of four calls."""
    return jax.vmap(lambda t: tensors(tuple(t)))(box_triples(box))


def four_codes(codes) -> TripleCache:
    """A cache of a box's own four triple codes (4, T, T, T), ranks 0..3, for
    ``boxes.count_box`` and ``boxes.dense_box`` (``top`` unused: 0)."""
    return TripleCache(codes, jax.vmap(pack_codes)(codes), jnp.zeros((4,), jnp.float32))


def pack_codes(code):
    """(3, T, T) uint32: the pos, neg and flat bits of a (c, a, b) code tensor packed
    along c (bit q of word [a, b] stands for c = C * T + q)."""
    tile = code.shape[0]
    weight = (jnp.uint32(1) << jnp.arange(tile, dtype=jnp.uint32)).reshape(tile, 1, 1)
    words = [jnp.sum(jnp.where((code & bit) != 0, weight, jnp.uint32(0)), axis=0, dtype=jnp.uint32)
             for bit in (POS, NEG, FLAT)]
    return jnp.stack(words)


class TripleCache(NamedTuple):
    codes: jax.Array  # (n_triples, T, T, T) uint8, (c, a, b) layout
    words: jax.Array  # (n_triples, 3, T, T) uint32 over (a, b): pos, neg, flat bits along c
    top: jax.Array  # (n_triples,) epsilon: the largest face epsilon of a live triple (or 0)


#: Tile triples computed per step of the cache loop (vectorized).
CACHE_CHUNK = 32


def materialized(fn, pred):
    """fn() computed inside a conditional on ``pred`` (a traced predicate XLA cannot fold;
    zeros of fn's shapes where it is false): its outputs are materialized, so XLA cannot
    fuse the computation into (and recompute it in) each of several consumers. (On the CPU
    jax.lax.optimization_barrier does not prevent that fusion.) Callers that only want the
    materialization pass a predicate true at run time."""
    shapes = jax.eval_shape(fn)
    zeros = lambda: jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    return jax.lax.cond(pred, fn, zeros)


def float_max(x):
    """max of a float32 array (no NaN) through an order-preserving map of its bits to
    int32: an integer max reduction vectorizes on the CPU, the float one does not."""
    flip = lambda b: b ^ ((b >> 31) & jnp.int32(0x7FFFFFFF))  # an involution
    bits = flip(jax.lax.bitcast_convert_type(x, jnp.int32))
    return jax.lax.bitcast_convert_type(flip(jnp.max(bits)), jnp.float32)


def build_cache(n_triples, n_triples_max, tables3, tile, tensors, objective, reuse=None) -> TripleCache:
    """The code tensors and packed words of all tile triples of ranks < n_triples
    (written over ``reuse``, a cache no longer needed, when given: one buffer)."""
    chunk = CACHE_CHUNK
    n_pad = -(-n_triples_max // chunk) * chunk

    def one(t):
        tri = tensors(tuple(colex_decode(t, tables3)))
        if objective == "paper":
            return tri.code, jnp.float32(0)
        return tri.code, float_max(jnp.where((tri.code & LIVE) != 0, tri.part, 0.0))

    def body(q, cache):
        t = jnp.minimum(q * chunk + jnp.arange(chunk, dtype=jnp.int32), n_triples_max - 1)
        codes, top = materialized(lambda: jax.vmap(one)(t), q >= 0)
        words = jax.vmap(pack_codes)(codes)
        put = lambda full, part: jax.lax.dynamic_update_slice_in_dim(full, part, q * chunk, 0)
        return TripleCache(put(cache.codes, codes), put(cache.words, words), put(cache.top, top))

    init = reuse if reuse is not None else TripleCache(
        jnp.zeros((n_pad, tile, tile, tile), jnp.uint8),
        jnp.zeros((n_pad, 3, tile, tile), jnp.uint32),
        jnp.zeros((n_pad,), jnp.float32),
    )
    return jax.lax.fori_loop(0, (n_triples + chunk - 1) // chunk, body, init)
