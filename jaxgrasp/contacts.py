"""Gathered contacts: the four contacts' fields in structure-of-arrays form, and the tables
they are gathered from.

Every kernel on a grasp first gathers, for its four point indices, the positions p_i, the
inward normals a_i and the moments m_i of a :class:`~jaxgrasp.boundary.Boundary`; the
maths then runs on :class:`Contacts`. Three sources give the same contacts bit for bit:

* the boundary itself (``gather_contacts(boundary, indices)``);
* a :func:`contact_table` of rows (x, y, a_x, a_y, m, freedom start, freedom width, turn
  rate, graspable): one 36-byte row per contact holds everything a grasp's report needs;
* a :class:`RowTable` or :class:`ColumnTable` of many frames in one array, frame f's point i
  at ``offset + i``: a vmapped computation indexes the shared array with per-frame offsets,
  and a frame can change (its offset) without copying its rows (the GA's work pool).

Kernels that read contacts from a shared table need only two scalars of the frame's
boundary: :class:`BoundaryScalars` (count and rho) stands in for it.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Union

import jax
import jax.numpy as jnp

from .boundary import Boundary
from .checks import check_boundary, check_indices

#: Columns of a ``contact_table`` row.
(TABLE_X, TABLE_Y, TABLE_AX, TABLE_AY, TABLE_MOMENT, TABLE_FREEDOM_START, TABLE_FREEDOM_WIDTH, TABLE_TURN_RATE,
 TABLE_GRASPABLE) = range(9)
#: Rows of a ``ColumnTable``: x, y, a_x, a_y, m, graspable (1 or 0), then optionally reach.
COLUMN_GRASPABLE, COLUMN_REACH = 5, 6


class Contacts(NamedTuple):
    """The four contacts in structure-of-arrays form.

    Each field is a tuple of four arrays of shape (...), one per contact: kernels are
    written contact by contact, which XLA fuses into one loop without the strided (..., 4)
    slices of a stacked layout.
    """

    px: tuple
    py: tuple
    ax: tuple
    ay: tuple
    moment: tuple  # m_i in mm
    index: tuple  # index modulo count
    turn_rate: tuple | None = None  # the boundary's turn_rate at each contact, when gathered
    reach: tuple | None = None  # how far each contact's wrench can move (closure.point_reach)
    # bool, whether each contact's point may be a contact (Boundary.graspable); None: all may
    graspable: tuple | None = None

    def points(self) -> jax.Array:
        """The contact points as one (..., 4, 2) array (mm)."""
        return jnp.stack([jnp.stack(self.px, -1), jnp.stack(self.py, -1)], -1)

    def normals(self) -> jax.Array:
        """The inward unit normals as one (..., 4, 2) array."""
        return jnp.stack([jnp.stack(self.ax, -1), jnp.stack(self.ay, -1)], -1)


class BoundaryScalars(NamedTuple):
    """The two scalars of a ``Boundary`` that kernels on gathered contacts read when the
    contact fields come from a shared table: ``count`` (to wrap indices) and ``rho`` (to
    make moments unit-free). The GA's work pool carries only these per slot."""

    count: jax.Array
    rho: jax.Array


#: What kernels on gathered contacts accept as a frame.
FrameLike = Union[Boundary, BoundaryScalars]


class RowTable(NamedTuple):
    """Rows (``contact_table``) of many frames in one array: frame f's point i is row
    ``offset`` + i (``offset`` = f x bucket)."""

    rows: jax.Array
    offset: jax.Array


class ColumnTable(NamedTuple):
    """Many frames' contact fields as columns: ``columns`` (6, R) holds x, y, a_x, a_y, m and
    graspable (1.0 or 0.0) of every point of every frame (``contact_columns``), frame f's
    point i at ``offset`` + i (``offset`` = f x bucket, as in ``RowTable``); (7, R) with every
    point's reach under a robust tolerance (``closure.point_reach``) as well.

    :func:`gather_contacts` gathers each field into its own contiguous array and keeps the
    maths out of the gather's loop (an optimization barrier), so that the maths vectorises
    (docs/performance.md, "Kernels")."""

    columns: jax.Array
    offset: jax.Array


def contact_table(boundary: Boundary) -> jax.Array:
    """Per-point rows (x, y, a_x, a_y, m, freedom start, freedom width, turn rate,
    graspable as 1.0 or 0.0), (..., bucket, 9).

    Compute it once per boundary (it is loop-invariant in a GA) and pass it to
    :func:`gather_contacts`.
    """
    return jnp.concatenate([boundary.points, boundary.normals, boundary.moments[..., None],
                            boundary.freedom_start[..., None], boundary.freedom_width[..., None],
                            boundary.turn_rate[..., None], boundary.graspable[..., None].astype(jnp.float32)],
                           axis=-1)


def contact_columns(boundaries: Boundary, reach=None) -> jax.Array:
    """The (6, F x bucket) columns x, y, a_x, a_y, m, graspable (1.0 or 0.0) of a
    ``ColumnTable`` of a batch of F boundaries (or (6, bucket) of one); (7, ...) with
    ``reach`` (F, bucket), every point's ``closure.point_reach``, as well: computed once per
    frame, not per genome."""
    fields = [boundaries.points[..., 0], boundaries.points[..., 1], boundaries.normals[..., 0],
              boundaries.normals[..., 1], boundaries.moments, boundaries.graspable.astype(jnp.float32)]
    fields += [] if reach is None else [reach]
    return jnp.stack([jnp.reshape(f, -1) for f in fields])


def wrap_indices(indices, count) -> jax.Array:
    """``indices mod count`` for |indices| < 2^22, computed in float32 (x86 has no vector
    integer division; this is exact in that range)."""
    idx = jnp.asarray(indices, jnp.int32)
    q = jnp.floor((idx.astype(jnp.float32) + 0.5) / count.astype(jnp.float32))
    return idx - q.astype(jnp.int32) * count


def take_rows(table, idx):
    """``table[idx]`` for a per-frame table or a ``RowTable``."""
    if isinstance(table, RowTable):
        return table.rows[idx + table.offset]
    return table[idx]


#: Batches of at least this many quadruples gather into separate contiguous arrays before
#: the maths (two loops, each vectorised); smaller ones gather rows of
#: :func:`contact_table` inside one fused loop (fewer kernel launches). The crossover is
#: measured in docs/performance.md, "Kernels".
SPLIT_GATHER_MIN = 1 << 16


def gather_contacts(boundary: FrameLike, indices, table=None, *, in_range: bool = False,
                    turn: bool = False, graspable: bool = True) -> Contacts:
    """Gather the positions, normals and moments of contacts ``indices`` (mod count).

    Args:
      boundary: one (unbatched) ``Boundary``, or its ``BoundaryScalars`` when ``table`` is a
        ``RowTable`` or ``ColumnTable``.
      indices: integer array (..., 4).
      table: ``contact_table(boundary)``, if already computed, or a ``RowTable`` or
        ``ColumnTable`` of many frames' contact fields (a seven-column table gives ``reach``).
      in_range: the caller guarantees 0 <= indices < count (the GA's genomes): the modulo
        is skipped (it costs a good part of a GA generation's gather).
      turn: also gather the boundary's ``turn_rate`` (robust closure) from a row table.
      graspable: also gather ``Boundary.graspable`` (u5 of ``objective.terms_of_contacts``).
        False only where every point is known to be graspable (u5 is then 0): a caller that
        checked the mask saves the gather (the GA's generations, ``GAStructure.masked``).

    Returns:
      ``Contacts``: per field, four arrays of shape (...) (``graspable`` None unless
      gathered).

    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> con = gather_contacts(sq, jnp.array([1, 3, 5, 9]))  # 9 is point 1 again (mod 8)
    >>> [float(x) for x in con.px], [int(i) for i in con.index]
    ([2.0, 4.0, 2.0, 2.0], [1, 3, 5, 1])
    """
    check_boundary("gather_contacts", boundary, (2,), scalars=True, hint="vmap the kernel over a batch")
    check_indices("gather_contacts", indices)  # (checks of types and shapes: at tracing under jit)
    idx = jnp.asarray(indices, jnp.int32) if in_range else wrap_indices(indices, boundary.count)
    cols = tuple(idx[..., j] for j in range(4))
    large = math.prod(idx.shape[:-1]) >= SPLIT_GATHER_MIN
    if large and not turn and not isinstance(table, (RowTable, ColumnTable)):
        table = ColumnTable(contact_columns(boundary), 0)  # a large batch of one frame: split
    if isinstance(table, ColumnTable):
        reach = table.columns.shape[0] > COLUMN_REACH
        wanted = list(range(5)) + ([COLUMN_GRASPABLE] if graspable else []) + ([COLUMN_REACH] if reach else [])
        fields = [tuple(table.columns[f].at[c + table.offset].get(mode="promise_in_bounds") for c in cols)
                  for f in wanted]
        fields = dict(zip(wanted, jax.lax.optimization_barrier(fields)))
        grasp = tuple(g > 0 for g in fields[COLUMN_GRASPABLE]) if graspable else None
        return Contacts(*(fields[f] for f in range(5)), cols, None, fields.get(COLUMN_REACH), grasp)
    if table is None:
        table = contact_table(boundary)
    return contacts_of_rows([take_rows(table, c) for c in cols], cols, turn, graspable)


def contacts_of_rows(rows, cols, turn: bool = False, graspable: bool = True) -> Contacts:
    """``Contacts`` of the four contacts' ``contact_table`` rows (..., 9) and indices
    (``turn_rate`` with ``turn``, ``graspable`` with ``graspable``)."""
    field = lambda f: tuple(r[..., f] for r in rows)  # noqa: E731
    return Contacts(field(TABLE_X), field(TABLE_Y), field(TABLE_AX), field(TABLE_AY), field(TABLE_MOMENT),
                    tuple(cols), field(TABLE_TURN_RATE) if turn else None,
                    graspable=tuple(g > 0 for g in field(TABLE_GRASPABLE)) if graspable else None)
