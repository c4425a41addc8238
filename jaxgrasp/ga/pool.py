"""The work pool: a batch of frames run through a few slots, a stopped frame's slot going
to the next frame.

A batch of F frames runs in ``slots`` slots (per device): one ``lax.while_loop`` over
generations, each iteration first handing the free slots to the next frames in order, then
running one generation of every busy slot (vmapped). The GA's generations vary a lot
between frames, so a batch costs about sum(generations) / slots generations of ``slots``
frames, not max(generations) generations of all F. Every frame runs exactly the
generations it runs alone (same seed words, same stop rule), so the answer does not depend
on the number of slots, only the time.

Every frame's contact fields (and gene tables) sit in one shared array; a slot reads its
frame's rows at the frame's offset, so handing a slot to another frame copies nothing.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import Boundary
from ..contacts import BoundaryScalars, ColumnTable, RowTable, contact_columns
from .arrays import reduce_leading, select_rows
from .config import STOP_RUNNING, GAParams, GAStructure
from .fitness import reach_of
from .loop import GAState, init_state, step
from .operators import GENE_TABLE_SIZE, gene_distribution

#: Frames a batch runs at once on a device (``solve_batch``'s ``slots``): enough to keep a
#: generation vectorised, few enough that little sits idle while the last frames finish
#: (measured: docs/performance.md, "Work pool").
POOL_SLOTS = 16


class FrameRecord(NamedTuple):
    """What ``solve.finalize_frames`` reads of a finished frame's ``GAState``."""

    best_genome: jax.Array
    generation: jax.Array
    stop_reason: jax.Array


class PoolCarry(NamedTuple):
    """The work pool's loop state (leading axis: slots, or frames for ``records`` and
    ``history``)."""

    frame: jax.Array  # (k,) int32 the frame each slot runs
    busy: jax.Array  # (k,) bool
    state: GAState  # the slots' GA states (without ``fitness``: nothing reads it)
    next_frame: jax.Array  # () int32 the next frame to hand out
    records: FrameRecord  # (F, ...) per frame, filled as frames stop
    history: jax.Array  # (F, H) best fitness per generation (H = 1 and unused without history)


def free_slots(k: int, structure: GAStructure, bucket: int) -> GAState:
    """k free slots' states: numpy zeros of the shapes and types ``init_state`` gives."""
    m = structure.generation_size
    genome = (4, np.int32) if structure.encoding == "positions" else (bucket, np.bool_)
    i32 = lambda *shape: np.zeros((k,) + shape, np.int32)  # noqa: E731
    return GAState(genomes=np.zeros((k, m, genome[0]), genome[1]), fitness=None,
                   best_genome=np.zeros((k, genome[0]), genome[1]), best_fitness=np.zeros((k,), np.float32),
                   generation=i32(), stall=i32(), stop_reason=i32(), seed=np.zeros((k, 2), np.uint32))


def initial_carry(n: int, k: int, structure: GAStructure, bucket: int, history_length: int) -> PoolCarry:
    """The pool's first carry for n frames in k slots, in numpy: it is an argument of the
    compiled program, because zeros made inside it would each be one more compiled kernel."""
    state0 = free_slots(k, structure, bucket)  # every slot free: filled in the loop
    records = FrameRecord(np.zeros((n,) + state0.best_genome.shape[1:], state0.best_genome.dtype),
                          np.zeros((n,), np.int32), np.zeros((n,), np.int32))
    history = np.full((n, max(history_length, 1)), -np.inf, np.float32)
    return PoolCarry(np.zeros((k,), np.int32), np.zeros((k,), bool), state0, np.int32(0), records, history)


def solve_pool(boundaries: Boundary, params: GAParams, seeds, init, structure: GAStructure, history_length: int,
               slots: int, carry0: PoolCarry) -> tuple[FrameRecord, jax.Array | None]:
    """The GA of F frames in a pool of ``slots`` (<= F) slots.

    Args:
      boundaries: a batched ``Boundary`` (leading axis F).
      params: ``GAParams``, each field a scalar or an (F,) array.
      seeds: (F, 2) seed words (``rng.frame_seeds``).
      init: None or (F, k, 4) indices seeding each frame's first genomes.
      structure: the static ``GAStructure``.
      history_length: record the best fitness of that many generations per frame (0: none).
      slots: slots run at once.
      carry0: ``initial_carry(F, slots, ...)``.

    Returns:
      (per-frame ``FrameRecord``, (F, history_length) histories or None).
    """
    n, bucket = boundaries.points.shape[:2]
    k = min(slots, n)
    batched = GAParams(*(jnp.ndim(v) > 0 for v in params))
    columns = contact_columns(boundaries, reach_of(boundaries, params, structure))  # params: scalars or (F,)
    genes = jax.vmap(lambda b: gene_distribution(b, structure))(boundaries)
    genes = None if genes is None else genes.reshape(-1)

    def params_of(fid):  # frame fid's rates and limits (scalars stay shared)
        return GAParams(*(v[fid] if b else v for v, b in zip(params, batched)))

    def one_step(st, fid):
        frame = BoundaryScalars(boundaries.count[fid], boundaries.rho[fid])
        gene_table = None if genes is None else RowTable(genes, fid * GENE_TABLE_SIZE)
        table = ColumnTable(columns, fid * bucket)
        return step(st, frame, params_of(fid), structure, table, None, gene_table)._replace(fitness=None)

    def start(fid):
        i = None if init is None else init[fid]
        return init_state(seeds[fid], boundaries.count[fid], bucket, structure, i)._replace(fitness=None)

    def body(c: PoolCarry) -> PoolCarry:
        # free slots take the next frames (a frame's first generation is drawn here)
        free = ~c.busy
        slot = np.arange(k)
        # want[s] = next_frame + (free slots up to s) - 1: a cumsum as a masked sum (XLA's
        # CPU cumsum is several small kernels)
        up_to = (free[:, None] & (slot[:, None] <= slot[None, :])).astype(jnp.int32)
        want = c.next_frame + reduce_leading(jnp.sum, up_to) - 1
        refill = free & (want < n)

        def give(args):
            fid, state = args
            fid = jnp.where(refill, want, fid)
            return fid, select_rows(refill, jax.vmap(start)(fid), state)

        fid, state = jax.lax.cond(reduce_leading(jnp.any, refill), give, lambda a: a, (c.frame, c.state))
        busy = c.busy | refill
        next_frame = c.next_frame + reduce_leading(jnp.sum, refill.astype(jnp.int32))
        # one generation of every busy slot
        new = select_rows(busy, jax.vmap(one_step)(state, fid), state)
        history = c.history
        if history_length:
            at = jnp.where(busy, fid, n)  # free slots write nowhere
            history = history.at[at, jnp.minimum(new.generation - 1, history_length - 1)].set(
                new.best_fitness, mode="drop")
        stopped = busy & (new.stop_reason != STOP_RUNNING)
        at = jnp.where(stopped, fid, n)
        record = FrameRecord(new.best_genome, new.generation, new.stop_reason)
        records = jax.tree_util.tree_map(lambda o, v: o.at[at].set(v, mode="drop"), c.records, record)
        return PoolCarry(fid, busy & ~stopped, new, next_frame, records, history)

    def running(c: PoolCarry):
        return reduce_leading(jnp.any, c.busy) | (c.next_frame < n)

    carry = jax.lax.while_loop(running, body, carry0)
    return carry.records, (carry.history if history_length else None)
