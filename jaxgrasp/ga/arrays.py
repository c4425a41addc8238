"""Array primitives the GA's programs are built from, each written for XLA's CPU backend.

XLA lowers some plain jnp operations to slow or many kernels on a CPU: a reduction over
more than 32 elements becomes a reduce-window and a reduce, an arg-reduction does not
vectorise, a one-row gather or a sort of four is dearer than a few elementwise ops. These
replacements give the same values with fused elementwise work (docs/performance.md, "GA").
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

#: XLA's CPU backend splits a reduction over more than this many elements into a
#: reduce-window and a reduce.
REDUCE_BLOCK = 32

_COMBINE = {jnp.min: jnp.minimum, jnp.max: jnp.maximum, jnp.sum: jnp.add, jnp.any: jnp.logical_or}


def reduce_leading(reduce, x):
    """``reduce(x, axis=0)`` (jnp.min, max, sum or any: over the genomes, or the pool's
    slots) as blocks of at most REDUCE_BLOCK reduced at once, then combined elementwise.

    >>> int(reduce_leading(jnp.sum, jnp.arange(60)))
    1770
    """
    m = x.shape[0]
    block = max(d for d in range(1, REDUCE_BLOCK + 1) if m % d == 0)
    parts = reduce(x.reshape((m // block, block) + x.shape[1:]), axis=1)
    return functools.reduce(_COMBINE[reduce], [parts[i] for i in range(m // block)])


def first_index(mask):
    """The first True of a 1-d mask (its length when none), as two plain reductions.

    >>> int(first_index(jnp.array([False, True, True]))), int(first_index(jnp.zeros(3, bool)))
    (1, 3)
    """
    n = mask.shape[-1]
    return reduce_leading(jnp.min, jnp.where(mask, np.arange(n, dtype=np.int32), n))


def masked_row(rows, i):
    """``rows[i]`` as a masked sum (a one-row gather is dearer, batched, on the CPU)."""
    pick = np.arange(rows.shape[0], dtype=np.int32) == i
    if rows.dtype == jnp.bool_:
        return reduce_leading(jnp.any, pick[:, None] & rows)
    return reduce_leading(jnp.sum, jnp.where(pick[:, None], rows, 0)).astype(rows.dtype)


def sort4(x):
    """Sort the last axis of length 4 with a 5-comparator network.

    >>> sort4(jnp.array([3, 1, 2, 0])).tolist()
    [0, 1, 2, 3]
    """
    a, b, c, d = (x[..., i] for i in range(4))
    a, b = jnp.minimum(a, b), jnp.maximum(a, b)
    c, d = jnp.minimum(c, d), jnp.maximum(c, d)
    a, c = jnp.minimum(a, c), jnp.maximum(a, c)
    b, d = jnp.minimum(b, d), jnp.maximum(b, d)
    b, c = jnp.minimum(b, c), jnp.maximum(b, c)
    return jnp.stack([a, b, c, d], axis=-1)


def expand(mask, like):
    """A (k,) mask broadcastable against ``like`` (k, ...)."""
    return mask.reshape(mask.shape + (1,) * (jnp.ndim(like) - 1))


def select_rows(mask, new, old):
    """Per leading row, ``new`` where ``mask`` else ``old``, over matching pytrees."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(expand(mask, a), a, b), new, old)
