"""The order a branch and bound visits its boxes in: the bounds of the live boxes, and the
best boxes not yet visited (``best_unvisited``, by ``lax.top_k`` over sortable keys)."""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .tiles import box_table

#: A search without counts orders its boxes this many at a time (``best_unvisited``): most stop
#: within the first few hundred, and the full sort takes 11.7 ms at 52,360 boxes.
HEAD_BOXES = 256

#: The ``sortable_keys`` value of a visited (or absent) box: below every live box's.
VISITED = -float("inf")

#: Box bounds are computed, and the best boxes looked up, this many boxes at a time, up to
#: the live ones.
BOUND_CHUNK = 4096


def sortable_keys(bound):
    """The bounds as ``lax.top_k`` keys above ``VISITED``: -inf as the lowest finite
    float32 (no live box ties with a visited one), -0.0 as 0.0. (A float32 key: top_k of
    int32 keys is a full sort on the CPU, 11 ms at 52,360 boxes against 0.17.)"""
    lowest = jnp.float32(jnp.finfo(jnp.float32).min)
    return jnp.where(bound == 0, jnp.float32(0), jnp.where(bound == -jnp.inf, lowest, bound))


def _chunk_size(n_slots: int) -> int:
    return min(BOUND_CHUNK, n_slots)


@functools.cache
def padded_box_table(n_tiles: int) -> tuple[np.ndarray, np.ndarray]:
    """``tiles.box_table`` with rows of zeros after the last box, to a multiple of
    min(``BOUND_CHUNK``, n_boxes) rows: the chunks are slices, not copies."""
    boxes, ranks = box_table(n_tiles)
    n = boxes.shape[0]
    size = _chunk_size(n)
    pad = -(-n // size) * size - n
    out = tuple(np.concatenate([a, np.zeros((pad, 4), a.dtype)]) for a in (boxes, ranks))
    for a in out:
        a.flags.writeable = False
    return out


def live_bounds(fn, boxes, ranks, n_live):
    """``fn(boxes, ranks)`` of the first ``n_live`` rows of a ``padded_box_table`` (the live
    boxes: colex order puts the boxes of fewer tiles first), ``BOUND_CHUNK`` at a time; -inf
    beyond (a bucket's boxes are ~5x its outline's at 160 of 256 points)."""
    n_slots = boxes.shape[0]
    size = _chunk_size(n_slots)

    def chunk(c, out):
        part = lambda a: jax.lax.dynamic_slice_in_dim(a, c * size, size)
        return jax.lax.dynamic_update_slice_in_dim(out, fn(part(boxes), part(ranks)).astype(out.dtype), c * size, 0)

    return jax.lax.fori_loop(0, (n_live + size - 1) // size, chunk, jnp.full((n_slots,), -jnp.inf, jnp.float32))


def best_unvisited(keys, k: int, n_live):
    """The ranks of the ``k`` largest ``keys`` as ``lax.top_k(keys, k)`` gives them (ties:
    the lower rank first), looked for in the chunks holding the first ``n_live`` only
    (the rest are ``VISITED``): each chunk's best k, then the best k of those (0.2 -> 0.07
    ms at 52,360 boxes of which 10,626 live). After the keys that are not ``VISITED`` come
    arbitrary ``VISITED`` ranks (0, repeated, for the chunks not looked at): callers stop
    before them. ``keys`` spans whole chunks (``padded_box_table``'s rows)."""
    n_slots = keys.shape[0]
    size = _chunk_size(n_slots)
    n_chunks = n_slots // size
    assert n_chunks * size == n_slots, "keys must span whole chunks (padded_box_table's rows)"
    if n_chunks == 1:
        return jax.lax.top_k(keys, k)[1].astype(jnp.int32)

    def chunk(c, best):
        vals, idx = jax.lax.top_k(jax.lax.dynamic_slice_in_dim(keys, c * size, size), k)
        put = lambda a, x: jax.lax.dynamic_update_slice(a, x[None], (c, 0))
        return put(best[0], vals), put(best[1], idx.astype(jnp.int32) + c * size)

    # in chunk order, each best first: equal keys keep their ranks' order
    vals, idx = jax.lax.fori_loop(0, (n_live + size - 1) // size, chunk,
                                  (jnp.full((n_chunks, k), VISITED, jnp.float32), jnp.zeros((n_chunks, k), jnp.int32)))
    return idx.reshape(-1)[jax.lax.top_k(vals.reshape(-1), k)[1]]
