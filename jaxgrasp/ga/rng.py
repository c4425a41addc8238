"""Random numbers inside the compiled GA: a counter-based hash of two seed words per frame.

The GA draws its uniforms from the lowbias32 hash of (seed words, stream, counter) rather
than from ``jax.random``: threefry compiles and runs much slower for the few hundred words
a generation needs (docs/performance.md, "GA"). Every function is pure, so the same
``jax.random`` key gives the same answer bit for bit; keys are always passed in.

Streams of a frame's seed: 0 draws its first generation, t its generation t's reproduction;
``fold_seed`` derives sub-seeds (frame n of a batch or a sequence).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import type_name

_GOLDEN = 0x9E3779B9


def mix32(x):
    """lowbias32 (C. Wellons): a bijective 32-bit integer hash with low bias."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def seed_words(key) -> jax.Array:
    """Two uint32 seed words of a jax.random key (its raw data, hashed), for
    ``uniform_stream``. Different keys give different words."""
    data = jax.random.key_data(key).reshape(-1).astype(jnp.uint32)
    s0, s1 = jnp.uint32(0x243F6A88), jnp.uint32(0x85A308D3)
    for j in range(data.shape[0]):
        s0 = mix32(s0 ^ data[j])
        s1 = mix32(s1 + data[j] * jnp.uint32(_GOLDEN))
    return jnp.stack([s0, s1])


def fold_seed(seed, n) -> jax.Array:
    """Seed words for sub-stream ``n`` of ``seed`` (frame n of a sequence, say)."""
    n = jnp.asarray(n, jnp.uint32)
    return jnp.stack([mix32(seed[0] ^ mix32(n + jnp.uint32(_GOLDEN))), mix32(seed[1] ^ mix32(n ^ seed[0]))])


def uniform_stream(seed, counter, n: int) -> jax.Array:
    """n uniforms in [0, 1) (24 bits) of stream ``counter`` of ``seed``: word j is
    mix(mix(seed0 ^ mix(counter ^ seed1)) + j * golden), mix the lowbias32 hash.

    >>> u = uniform_stream(seed_words(jax.random.key(0)), 1, 4)
    >>> u.shape, bool((u >= 0).all() & (u < 1).all())
    ((4,), True)
    """
    c = jnp.asarray(counter, jnp.uint32)
    base = mix32(seed[0] ^ mix32(c ^ seed[1]))
    bits = mix32(base + np.arange(n, dtype=np.uint32) * np.uint32(_GOLDEN))  # (wraps mod 2^32)
    return (bits >> 8).astype(jnp.float32) * jnp.float32(2.0**-24)


def generation_uniforms(seed, generation, m: int):
    """All the uniforms generation t's reproduction needs (stream t of ``seed``):
    selection (m,), crossover (2, m/2), mutation (3, m, 4)."""
    u = uniform_stream(seed, generation, 14 * m)
    return u[:m], u[m : 2 * m].reshape(2, m // 2), u[2 * m :].reshape(3, m, 4)


def check_keys(keys, n: int, name: str = "solve_batch"):
    """``keys`` as one typed jax.random key or n of them, else a ValueError naming ``name``."""
    given = keys
    try:
        keys = jnp.asarray(keys)
    except (TypeError, ValueError):
        keys = None
    if keys is None or not jnp.issubdtype(keys.dtype, jax.dtypes.prng_key):
        legacy = keys is not None and keys.dtype == jnp.uint32 and keys.shape[-1:] == (2,)
        hint = ("a legacy uint32 key: jax.random.wrap_key_data(k) converts it" if legacy
                else "jax.random.key(seed) makes one")
        got = type_name(given) + (f" of dtype {given.dtype}" if hasattr(given, "dtype") else "")
        raise ValueError(f"{name}: keys must be jax.random.key values (new-style typed keys: jax.random.key(seed)), "
                         f"got {got} ({hint})")
    if keys.ndim not in (0, 1) or (keys.ndim == 1 and keys.shape[0] != n):
        raise ValueError(f"{name}: need one key or {n} keys, got shape {keys.shape}")
    return keys


def frame_seeds(keys, n: int, first=0) -> jax.Array:
    """(n, 2) seed words: of each of n keys, or of one key folded with first..first+n-1."""
    if keys.ndim == 0:
        return jax.vmap(lambda i: fold_seed(seed_words(keys), i))(first + np.arange(n, dtype=np.int32))
    return jax.vmap(seed_words)(keys)
