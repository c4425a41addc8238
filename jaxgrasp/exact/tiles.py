"""Enumerating tile multisets: colex ranks of tile triples and boxes, and 64-bit counts.

The boxes I <= J <= K <= L of ``exhaustive`` and the tile triples A <= B <= C of its cache
are multisets of tile numbers, ranked in colex order (so the boxes of a smaller N are a
prefix of those of a larger one): a rank is decoded through tables of binomials.
"""
from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np


def binomials(n_max: int, r: int) -> np.ndarray:
    """C(x, r) for x = 0 .. n_max as int32 (raises if it does not fit)."""
    table = np.array([math.comb(x, r) for x in range(n_max + 1)], dtype=np.int64)
    if table[-1] >= 2**31:
        raise ValueError("too many tiles for int32 ranks: use a larger tile")
    return table.astype(np.int32)


def colex_decode(rank, tables, xp=jnp):
    """Colex rank -> the multiset t_1 <= .. <= t_r (via the strictly increasing
    t_1 < t_2 + 1 < .. < t_r + r - 1), ``tables`` = [C(x, r), C(x, r - 1), .., C(x, 1)];
    ``xp``: the array module (numpy for host constants)."""
    out = []
    t = rank
    for table in tables:
        x = xp.searchsorted(table, t, side="right").astype(xp.int32) - 1
        t = t - table[x]
        out.append(x)
    r = len(tables)
    return [out[r - 1 - q] - q for q in range(r)]


def rank3(a, b, c, tables3):
    """Colex rank of the tile triple a <= b <= c."""
    t3, t2, t1 = tables3
    return t1[a] + t2[b + 1] + t3[c + 2]


def box_table(n_tiles: int) -> tuple[np.ndarray, np.ndarray]:
    """(boxes, ranks) of ``n_tiles`` tiles, host constants (not traced into every program;
    ``order.padded_box_table`` keeps them once a process): every box I <= J <= K <= L in
    colex order, (n_boxes, 4) int32, and the colex ranks of its tile triples (I, J, K), (I, J, L), (I, K, L), (J, K, L).

    >>> boxes, ranks = box_table(2)
    >>> boxes.tolist()
    [[0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 1], [0, 1, 1, 1], [1, 1, 1, 1]]
    >>> ranks[1].tolist()  # (0,0,0) (0,0,1) (0,0,1) (0,0,1)
    [0, 1, 1, 1]
    """
    tables4 = [binomials(n_tiles + 3, r) for r in (4, 3, 2, 1)]
    tables3 = [binomials(n_tiles + 2, r) for r in (3, 2, 1)]
    boxes = np.stack(colex_decode(np.arange(math.comb(n_tiles + 3, 4), dtype=np.int32), tables4, np), axis=-1)
    bi, bj, bk, bl = (boxes[:, q] for q in range(4))
    ranks = np.stack([rank3(bi, bj, bk, tables3), rank3(bi, bj, bl, tables3), rank3(bi, bk, bl, tables3),
                      rank3(bj, bk, bl, tables3)], axis=-1).astype(np.int32)
    boxes = boxes.astype(np.int32)
    boxes.flags.writeable = ranks.flags.writeable = False
    return boxes, ranks


def lex_less(a, b):
    """a < b lexicographically, for (..., 4) int arrays."""
    less = jnp.zeros(a.shape[:-1], bool)
    equal = jnp.ones(a.shape[:-1], bool)
    for m in range(4):
        less = less | (equal & (a[..., m] < b[..., m]))
        equal = equal & (a[..., m] == b[..., m])
    return less


def add_count(lo, hi, c):
    """Add c to a 64-bit count held as two uint32 words."""
    new = lo + c.astype(jnp.uint32)
    return new, hi + (new < lo).astype(jnp.uint32)


def u64(words) -> int:
    """A 64-bit count held as two uint32 words (``add_count``), as a Python int."""
    lo, hi = (int(np.asarray(w)) for w in words)
    return (hi << 32) | lo
