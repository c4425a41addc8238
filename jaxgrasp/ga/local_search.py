"""The polish: after the GA stops, exhaustive improvement of its grasp by moves of one, two
or three fingers at a time.

The GA's answer is usually optimal against single-finger moves; moves of two fingers jump
between basins of form-closure grasps, and the three-finger moves reach the rest (a grasp
with two fingers in each of two corners against an optimum with two in one).
"""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp

from ..boundary import Boundary
from ..contacts import ColumnTable, contact_columns
from ..objective import CONTACT_PAIRS
from .arrays import sort4
from .config import GAParams, GAStructure
from .fitness import evaluate, reach_of

#: Fingers a polish move places, by ``GAConfig.polish``.
POLISH_MOVES = {"single": 1, "pairs": 2, "triples": 3}
#: ``triples``: two of the three moved fingers go to points among this many with the
#: largest |m|.
TRIPLE_TOP = 32
#: Trial grasps a pair-polish step evaluates at once.
POLISH_CHUNK = 1 << 14


def unordered_pair(k):
    """Pair number k of the y-major enumeration of {(x, y): 0 <= x <= y} as (k, 2)."""
    y = jnp.floor((jnp.sqrt(8.0 * k.astype(jnp.float32) + 1.0) - 1.0) * 0.5).astype(jnp.int32)
    y = jnp.where(y * (y + 1) // 2 > k, y - 1, y)  # float32 rounding, either way
    y = jnp.where((y + 1) * (y + 2) // 2 <= k, y + 1, y)
    return jnp.stack([k - y * (y + 1) // 2, y], -1)


def polish(boundary: Boundary, indices, params: GAParams, *, moves: int = 2, max_sweeps: int = 4,
           reference=None, structure: GAStructure = GAStructure()):
    """Exhaustive improvement of one grasp over all moves of one, two or three fingers.

    A sweep tries, for every finger (``moves=1``) or every pair of fingers (``moves=2``
    and 3), all placements on the boundary with the other fingers held (4 N or 3 N^2
    evaluations: unordered placements of the pair), and for ``moves=3`` also, for every
    finger held, the other three at {u, v, w} with u, v two of the TRIPLE_TOP points of
    largest |m| and w anywhere (4 x C(TRIPLE_TOP, 2) x N); it takes the best move
    whenever it raises the fitness, and sweeps repeat until nothing moves or
    ``max_sweeps`` is reached. The GA's answer is usually already optimal against single
    moves; two-finger moves jump between basins of form-closure grasps, and the
    three-finger moves the rest (a grasp with two fingers in each of two corners against
    an optimum with two in one; the objective sums |m_i|, so an optimum's larger fingers
    sit among the largest |m|: docs/performance.md, "Polish").

    Args:
      boundary: one ``Boundary``.
      indices: (4,) the grasp to improve.
      params: ``GAParams`` (min separation, travel weight and robust tolerance apply).
      moves: 1, 2 or 3 (pairs and three-finger moves) fingers moved at a time.
      max_sweeps: the most sweeps.
      reference: optional (4, 2) previous grasp points (travel term).
      structure: the config's static part: its objective and whether feasibility is robust
        apply (the moves are on positions whatever its encoding).

    Returns:
      ((4,) sorted indices, their fitness, sweeps run).
    """
    if moves not in (1, 2, 3):
        raise ValueError("moves must be 1, 2 or 3")
    positions = structure._replace(encoding="positions")
    bucket = boundary.points.shape[-2]
    lanes = jnp.arange(4)
    count = boundary.count
    if moves == 1:
        groups = [(f,) for f in range(4)]
        n_trials, chunk = count, bucket
    else:
        groups = list(CONTACT_PAIRS)
        # the unordered placements {x <= y} of the two fingers, enumerated y-major: those
        # on the count valid points are a prefix, so only that prefix is evaluated, in
        # chunks (a shape of count N in a bucket B costs N^2 / 2 trials, not B^2)
        n_trials, chunk = count * (count + 1) // 2, min(POLISH_CHUNK, bucket * (bucket + 1) // 2)
    n_chunks = (n_trials + chunk - 1) // chunk
    indices = sort4(jnp.asarray(indices, jnp.int32))
    # a robust config's table carries every point's reach, computed once, not per trial
    table = ColumnTable(contact_columns(boundary, reach_of(boundary, params, structure)), 0) if structure.robust else None
    _, fit0 = evaluate(boundary, indices[None], params, positions, table, reference)

    group_fingers = jnp.asarray(groups, jnp.int32)  # (groups, fingers a move places)

    def best_move(idx, group):
        """The best grasp with the fingers ``group`` (traced: one program for every group) moved."""
        def body(c, best):
            k = c * chunk + jnp.arange(chunk, dtype=jnp.int32)
            cand = k[:, None] if moves == 1 else unordered_pair(k)
            trial = jnp.broadcast_to(idx, (chunk, 4))
            for slot in range(group_fingers.shape[1]):
                trial = jnp.where(lanes == group[slot], cand[:, slot : slot + 1], trial)
            _, fit = evaluate(boundary, trial, params, positions, table, reference)
            fit = jnp.where(k < n_trials, fit, -jnp.inf)
            j = jnp.argmax(fit)
            better = fit[j] > best[0]
            return jnp.where(better, fit[j], best[0]), jnp.where(better, trial[j], best[1])

        return jax.lax.fori_loop(0, n_chunks, body, (jnp.float32(-jnp.inf), idx))

    if moves == 3:  # the K largest |m| of the valid points, and their unordered pairs
        strength = jnp.where(jnp.arange(bucket) < count, jnp.abs(boundary.moments), -1.0)
        top = jax.lax.top_k(strength, TRIPLE_TOP)[1].astype(jnp.int32)
        first, second = zip(*itertools.combinations(range(TRIPLE_TOP), 2))
        top_pairs = jnp.stack([top[jnp.asarray(first)], top[jnp.asarray(second)]], -1)  # (P, 2)

    def best_triple(idx, kept):
        """The best grasp (idx[kept], u, v, w): {u, v} among the top-|m| pairs, w anywhere
        (one evaluation of all bucket x pairs trials: the split-gather kernel's size)."""
        n_pairs = top_pairs.shape[0]
        anywhere = jnp.arange(bucket, dtype=jnp.int32)
        trial = jnp.concatenate([
            jnp.broadcast_to(idx[kept], (bucket, n_pairs, 1)),
            jnp.broadcast_to(top_pairs[None], (bucket, n_pairs, 2)),
            jnp.broadcast_to(anywhere[:, None, None], (bucket, n_pairs, 1)),
        ], -1).reshape(-1, 4)
        _, fit = evaluate(boundary, trial, params, positions, table, reference)
        fit = jnp.where(jnp.repeat(anywhere < count, n_pairs), fit, -jnp.inf)
        j = jnp.argmax(fit)
        return fit[j], trial[j]

    def tried(search):
        """A loop body: the best move of search(idx, i) taken if it raises the fitness."""
        def body(i, state):
            idx, fit, moved = state
            best_fit, move = search(idx, i)
            better = best_fit > fit
            return jnp.where(better, move, idx), jnp.where(better, best_fit, fit), moved | better

        return body

    def sweep(carry):
        # the searches one after the other as loops (each sees the moves before it), not
        # unrolled: one copy of the fitness for all groups, compiled once
        idx, fit, n, _ = carry
        state = jax.lax.fori_loop(0, len(groups), tried(lambda idx, i: best_move(idx, group_fingers[i])),
                                  (idx, fit, jnp.bool_(False)))
        if moves == 3:  # three-finger moves: what jumps between grasps with two fingers in
            state = jax.lax.fori_loop(0, 4, tried(best_triple), state)  # each of two corners
        idx, fit, moved = state
        return sort4(idx), fit, n + 1, moved

    def cond(carry):
        return carry[3] & (carry[2] < max_sweeps)

    idx, fit, n, _ = jax.lax.while_loop(cond, sweep, (indices, fit0[0], jnp.int32(0), jnp.bool_(True)))
    return idx, fit, n
