"""The GA's operators as pure functions of uniforms and genomes (GA.M, steps 1 and 3-5).

Each operator takes the uniforms it needs (``rng.generation_uniforms``) and returns new
genomes; nothing hides random state. Genomes are four point indices (``positions``) or one
bit per boundary point (``bitstring``, the paper's string); both encode the same grasps.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import Boundary
from ..contacts import take_rows
from ..objective import is_feasible_fitness
from .arrays import reduce_leading, sort4
from .config import GAStructure
from .rng import uniform_stream

#: Entries of the inverse-CDF table of ``gene_sampling="moment"``, and the share of
#: draws that stay uniform (so every point keeps a chance of at least 0.1 / N).
GENE_TABLE_SIZE = 1024
GENE_UNIFORM_SHARE = 0.1


def gene_distribution(boundary: Boundary, structure: GAStructure):
    """The table genes are redrawn from: None (uniform over the N points, GA.M) or, for
    ``gene_sampling="moment"``, an inverse-CDF table of the distribution proportional to
    m_i^2 (GENE_TABLE_SIZE quantiles; computed once per frame, one gather per draw)."""
    if structure.gene_sampling == "uniform":
        return None
    valid = jnp.arange(boundary.moments.shape[-1]) < boundary.count
    cdf = jnp.cumsum(jnp.where(valid, jnp.square(boundary.moments), 0.0))
    cdf = cdf / jnp.maximum(cdf[-1], 1e-30)
    q = (jnp.arange(GENE_TABLE_SIZE, dtype=cdf.dtype) + 0.5) / GENE_TABLE_SIZE
    return jnp.minimum(jnp.searchsorted(cdf, q, side="right"), boundary.count - 1).astype(jnp.int32)


def draw_positions(u, count, gene_table=None):
    """Uniforms in [0, 1) to point indices in [0, count): uniformly, or (with a
    ``gene_distribution`` table) from the table with probability 1 - GENE_UNIFORM_SHARE
    and uniformly otherwise."""
    uniform = jnp.minimum(jnp.floor(u * count).astype(jnp.int32), count - 1)
    if gene_table is None:
        return uniform
    share = GENE_UNIFORM_SHARE
    rescaled = jnp.where(u < share, u / share, (u - share) / (1 - share))
    uniform = jnp.minimum(jnp.floor(rescaled * count).astype(jnp.int32), count - 1)
    slot = jnp.minimum(jnp.floor(rescaled * GENE_TABLE_SIZE).astype(jnp.int32), GENE_TABLE_SIZE - 1)
    return jnp.where(u < share, uniform, take_rows(gene_table, slot))


def draw_genomes(seed, n: int, count, structure: GAStructure, bucket: int) -> jax.Array:
    """n genomes with every gene uniform in its range, from word stream 0 of ``seed``
    (``uniform_stream``; the generations use streams 1, 2, ...).

    ``positions``: four indices uniform in [0, count). ``bitstring``: four distinct bits
    set uniformly (a uniform draw of all N bits would almost never hold exactly four ones).
    """
    if structure.encoding == "positions":
        u = uniform_stream(seed, 0, n * 4).reshape(n, 4)
        return sort4(jnp.minimum(jnp.floor(u * count).astype(jnp.int32), count - 1))
    u = uniform_stream(seed, 0, n * bucket).reshape(n, bucket)
    u = jnp.where(jnp.arange(bucket) < count, u, 2.0)  # padded bits are never set
    fourth = jnp.sort(u, axis=-1)[:, 3:4]
    return u <= fourth


def decode(genomes, structure: GAStructure) -> tuple[jax.Array, jax.Array]:
    """Genomes to (indices (..., 4), extra u1 violation (...)).

    A bit string with other than four ones is infeasible (u1); its first set bits (or 0)
    stand in as indices.
    """
    if structure.encoding == "positions":
        return genomes, jnp.zeros(genomes.shape[:-1], bool)
    lanes = jnp.arange(genomes.shape[-1], dtype=jnp.int32)
    rest = genomes
    found = []
    for _ in range(4):  # the first set bit, four times (a cumsum is quadratic on the CPU)
        first = jnp.argmax(rest, axis=-1).astype(jnp.int32)
        found.append(first)
        rest = rest & (lanes != first[..., None])
    n_ones = jnp.sum(genomes, axis=-1, dtype=jnp.int32)
    return jnp.stack(found, axis=-1), n_ones != 4


def encode(indices, structure: GAStructure, bucket: int) -> jax.Array:
    """Indices (..., 4) to genomes of the encoding."""
    indices = jnp.asarray(indices, jnp.int32)
    if structure.encoding == "positions":
        return sort4(indices)
    lanes = jnp.arange(bucket)
    bits = jnp.zeros(indices.shape[:-1] + (bucket,), bool)
    for j in range(4):  # unrolled: an any() over a middle axis is slow on the CPU
        bits = bits | (indices[..., j : j + 1] == lanes)
    return bits


def selection_weights(fitness, generation, structure: GAStructure) -> jax.Array:
    """Roulette weights of a generation from the genomes' fitness.

    ``paper``: (f - min f) ** (1 + ln(t) / 100), f the paper's penalized objective (its
    value is lost under -1e20 in float32, as in GA.M's float64). ``feasible``: the same
    over feasible genomes, shifted by the smallest feasible value; infeasible genomes
    weigh 0 unless none is feasible, when fewer violations weigh more.
    """
    power = 1.0 + jnp.log(generation.astype(jnp.float32)) / 100.0
    if structure.selection == "paper":
        shifted = fitness - reduce_leading(jnp.min, fitness)
    elif structure.selection == "zero":
        f = jnp.where(is_feasible_fitness(fitness), fitness, 0.0)
        shifted = f - reduce_leading(jnp.min, f)
    else:
        feasible = is_feasible_fitness(fitness)
        any_feasible = reduce_leading(jnp.any, feasible)
        low = reduce_leading(jnp.min, jnp.where(feasible, fitness, jnp.inf))
        shifted = jnp.where(
            any_feasible,
            jnp.where(feasible, fitness - low, 0.0),
            fitness - reduce_leading(jnp.min, fitness),
        )
    # x ** p as exp(p log x) (0 ** p = 0): vectorised, where XLA's pow is not on the CPU
    return jnp.exp(power * jnp.log(jnp.maximum(shifted, 0.0)))


def roulette(u, weights) -> jax.Array:
    """Draw len(weights) indices with probability proportional to the weights (uniform
    when they are all zero or not finite).

    Args:
      u: (m,) uniforms in [0, 1), one per draw.
      weights: (m,) non-negative weights.
    """
    m = weights.shape[-1]
    # the cumulative sum as a product with a triangular matrix and the search as a count
    # of compares: one dot and one fused reduction (cumsum and searchsorted lower to slow
    # reduce-windows on the CPU); numpy constants, as a jnp.arange is one more kernel
    upper = np.triu(np.ones((m, m), np.float32))
    cum = jnp.dot(weights, upper.astype(weights.dtype), precision=jax.lax.Precision.HIGHEST)
    total = cum[-1]
    ok = (total > 0) & jnp.isfinite(total)
    cum = jnp.where(ok, cum, np.arange(1, m + 1).astype(cum.dtype))
    target = u * cum[-1]
    below = sum((cum[j] <= target).astype(jnp.int32) for j in range(m))  # unrolled: fuses into one loop
    return jnp.minimum(below, m - 1)


def crossover(u, genomes, rate, count, structure: GAStructure) -> jax.Array:
    """Single-point crossover of genome i with genome i + m/2, each pair with ``rate``:
    the genes after a uniform cut point in [1, genes) are swapped.

    Args:
      u: (2, m/2) uniforms: whether each pair crosses, and where it is cut.
      genomes: (m, G) genomes.
      rate: the crossover rate (traced).
      count: the boundary's point count (genes of a bit string).
    """
    m, length = genomes.shape
    half = m // 2
    a, b = genomes[:half], genomes[half:]
    do = u[0] < rate
    genes = 4 if structure.encoding == "positions" else count
    cut = 1 + jnp.floor(u[1] * (genes - 1)).astype(jnp.int32)
    swap = do[:, None] & (jnp.arange(length)[None, :] >= cut[:, None])
    return jnp.concatenate([jnp.where(swap, b, a), jnp.where(swap, a, b)])


def mutate(u, genomes, rate, count, structure: GAStructure, gene_table=None) -> jax.Array:
    """Mutation: every gene, with probability ``rate``, is redrawn uniformly in its range.

    ``positions``: each of the four indices is redrawn in [0, count) with ``rate``.
    ``bitstring``: four mutation slots per genome; each, with ``rate``, redraws one
    uniformly chosen bit in {0, 1}: the same expected number of changes as GA.M's
    per-bit rate scaled by 4 / N (GA.M's literal 0.12 per bit would redraw ~27 bits of
    a 226-point string every generation and never keep four fingers), drawn with 4
    rather than N random numbers.

    Args:
      u: (3, m, 4) uniforms: whether each gene/slot mutates, its new value, the bit value.
      genomes: (m, G) genomes.
      rate: the mutation rate (traced).
      count: the boundary's point count.
    """
    do = u[0] < rate
    new = draw_positions(u[1], count, gene_table)
    if structure.encoding == "positions":
        return jnp.where(do, new, genomes)
    lanes = jnp.arange(genomes.shape[-1])
    value = u[2] < 0.5
    for slot in range(4):
        hit = do[:, slot : slot + 1] & (new[:, slot : slot + 1] == lanes)
        genomes = jnp.where(hit, value[:, slot : slot + 1], genomes)
    return genomes
