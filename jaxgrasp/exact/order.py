"""The order a branch and bound visits its boxes in: the bounds of the live boxes, and keys
on which ``lax.top_k`` gives the best boxes not yet visited."""
from __future__ import annotations

import jax
import jax.numpy as jnp

#: A search without counts orders its boxes this many at a time (``lax.top_k``): most stop
#: within the first few hundred, and the full sort takes 11.7 ms at 52,360 boxes.
HEAD_BOXES = 256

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
