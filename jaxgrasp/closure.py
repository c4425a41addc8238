"""Contact wrenches, the exact form-closure test, the paper's accessibility angle, epsilon.

All kernels take ``(boundary, indices)`` with ``indices`` of shape ``(..., 4)`` (any
leading axes) and are jit- and vmap-safe: to evaluate many boundaries at once, ``vmap``
over a batched :class:`~jaxgrasp.boundary.Boundary`. Indices are taken modulo
``boundary.count``, so padded slots are never read.

Maths (DESIGN.md). Contact i sits at p_i with inward unit normal a_i; with c the area
centroid and rho the largest distance from c to the boundary, its wrench is

    w_i = (a_x, a_y, m_i / rho),   m_i = (p_i - c) x a_i.

For W = [w_1 .. w_4] (3x4) the cofactors c_i = (-1)^(i+1) det(W without column i)
satisfy W c = 0. Four frictionless contacts are in form closure (Yoshikawa's eq. 1 in
2D: rank W = 3 and W alpha = 0 has a solution alpha > 0) iff all four c_i are non-zero
and share a sign; then alpha = c (or -c). Wrenches are unit-free and bounded (|a| = 1,
|m| <= rho), so "non-zero" is a fixed threshold :data:`FORM_CLOSURE_TOL` on |c_i|,
relative to the Hadamard bound prod |w_j| <= 2^(3/2) of each 3x3 minor.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .boundary import Boundary

#: |c_i| <= FORM_CLOSURE_TOL counts as zero. float32 rounding of a cofactor of unit
#: wrenches is about 1e-7 (a few ulp of the 2x2 minors); 1e-5 sits two orders of
#: magnitude above that noise, and grasps rejected by it have epsilon < 1e-5 (useless).
#: Measured against an LP oracle in tests/test_closure.py and experiments/bench_kernels.py.
FORM_CLOSURE_TOL = 1e-5
#: Angular tolerance (rad) of the accessibility-arc membership test.
ACCESSIBILITY_TOL = 1e-6


class Contacts(NamedTuple):
    """The four contacts in structure-of-arrays form.

    Each field is a tuple of four arrays of shape (...), one per contact: the kernels
    are written contact by contact, which XLA fuses into one loop without the strided
    (..., 4) slices that a stacked layout costs.
    """

    px: tuple
    py: tuple
    ax: tuple
    ay: tuple
    moment: tuple  # m_i in mm
    index: tuple  # index modulo count


#: Columns of a ``contact_table`` row.
TABLE_X, TABLE_Y, TABLE_AX, TABLE_AY, TABLE_MOMENT, TABLE_FREEDOM_START, TABLE_FREEDOM_WIDTH = range(7)


def contact_table(boundary: Boundary) -> jax.Array:
    """Per-point rows (x, y, a_x, a_y, m, freedom start, freedom width, 0): one 32-byte
    row gather per contact gives everything a grasp's report needs.

    Compute it once per boundary (it is loop-invariant in a GA) and pass it to
    :func:`gather_contacts`.
    """
    pad = jnp.zeros(boundary.moments.shape + (1,), boundary.points.dtype)
    return jnp.concatenate([boundary.points, boundary.normals, boundary.moments[..., None],
                            boundary.freedom_start[..., None], boundary.freedom_width[..., None], pad], axis=-1)


def wrap_indices(indices, count) -> jax.Array:
    """``indices mod count`` for |indices| < 2^22, computed in float32 (x86 has no
    vector integer division; this is exact in that range)."""
    idx = jnp.asarray(indices, jnp.int32)
    q = jnp.floor((idx.astype(jnp.float32) + 0.5) / count.astype(jnp.float32))
    return idx - q.astype(jnp.int32) * count


class RowTable(NamedTuple):
    """Rows of many frames' tables in one array: frame f's point i is row ``offset`` + i
    (``offset`` = f x bucket). A vmapped computation that indexes one shared table with
    per-frame offsets gathers as cheaply as from one frame's table, and frames can change
    (``offset``) without copying their rows (the GA's work pool, ga.solve_batch)."""

    rows: jax.Array
    offset: jax.Array


class ColumnTable(NamedTuple):
    """Many frames' contact fields as columns: ``columns`` (5, R) holds x, y, a_x, a_y, m
    of every point of every frame (``contact_table(...)[..., :5]`` transposed), frame f's
    point i at ``offset`` + i (``offset`` = f x bucket, as in ``RowTable``).

    :func:`gather_contacts` gathers each field into its own contiguous array and keeps
    the maths out of the gather's loop (an optimization barrier), so that the maths
    vectorises: in a while loop (one GA generation of 64 x 60 genomes) this is 2.5x
    faster than a row gather per contact fused with the maths (experiments/bench_kernels.py,
    section 3)."""

    columns: jax.Array
    offset: jax.Array


def contact_columns(boundaries: Boundary) -> jax.Array:
    """The (5, F x bucket) columns of a ``ColumnTable`` of a batch of F boundaries (or
    (5, bucket) of one)."""
    rows = contact_table(boundaries)[..., : TABLE_MOMENT + 1]
    return rows.reshape(-1, TABLE_MOMENT + 1).T


def take_rows(table, idx):
    """``table[idx]`` for a per-frame table or a ``RowTable``."""
    if isinstance(table, RowTable):
        return table.rows[idx + table.offset]
    return table[idx]


#: Batches of at least this many quadruples gather into separate contiguous arrays
#: before the maths (two loops, each vectorised: ~1.7x faster at 600,000 quadruples on
#: a 2-core CPU); smaller ones gather rows of :func:`contact_table` inside one fused
#: loop (fewer kernel launches: ~1.6x faster at 6,000). See experiments/bench_kernels.py.
SPLIT_GATHER_MIN = 1 << 16


def gather_contacts(boundary: Boundary, indices, table=None, *, in_range: bool = False) -> Contacts:
    """Gather the positions, normals and moments of contacts ``indices`` (mod count).

    Args:
      boundary: one (unbatched) ``Boundary``.
      indices: integer array (..., 4).
      table: ``contact_table(boundary)``, if already computed, or a ``RowTable`` or
        ``ColumnTable`` of many frames' contact fields (then only ``boundary.count`` and
        ``boundary.rho`` are read).
      in_range: the caller guarantees 0 <= indices < count (the GA's genomes): the
        modulo is skipped (in a GA generation it cost as much as a fifth of the gather).

    Returns:
      ``Contacts``: per field, four arrays of shape (...).
    """
    idx = jnp.asarray(indices, jnp.int32) if in_range else wrap_indices(indices, boundary.count)
    cols = tuple(idx[..., j] for j in range(4))
    if math.prod(idx.shape[:-1]) >= SPLIT_GATHER_MIN and not isinstance(table, (RowTable, ColumnTable)):
        table = ColumnTable(contact_columns(boundary), 0)  # a large batch of one frame: split
    if isinstance(table, ColumnTable):
        fields = [tuple(table.columns[f].at[c + table.offset].get(mode="promise_in_bounds") for c in cols)
                  for f in range(5)]
        return Contacts(*jax.lax.optimization_barrier(fields), cols)
    if table is None:
        table = contact_table(boundary)
    return contacts_of_rows([take_rows(table, c) for c in cols], cols)


def contacts_of_rows(rows, cols) -> Contacts:
    """``Contacts`` of the four contacts' ``contact_table`` rows (..., 8)."""
    field = lambda f: tuple(r[..., f] for r in rows)  # noqa: E731
    return Contacts(field(TABLE_X), field(TABLE_Y), field(TABLE_AX), field(TABLE_AY), field(TABLE_MOMENT),
                    tuple(cols))


def contact_wrenches(boundary: Boundary, indices) -> jax.Array:
    """Unit-free contact wrenches w_i = (a_x, a_y, m_i / rho).

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).

    Returns:
      (..., 4, 3) array.

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> contact_wrenches(sq, jnp.array([1, 3, 5, 7]))[0].tolist()  # bottom midpoint: pushes up
    [0.0, 1.0, 0.0]
    """
    con = gather_contacts(boundary, indices)
    return jnp.stack([jnp.stack(con.ax, -1), jnp.stack(con.ay, -1), jnp.stack(con.moment, -1) / boundary.rho], -1)


def _cofactors(con: Contacts, rho) -> tuple[jax.Array, ...]:
    """c_1..c_4 from 2x2 minors of the force rows (expanded along the moment row)."""
    ax, ay = con.ax, con.ay
    inv_rho = 1.0 / rho
    r = [m * inv_rho for m in con.moment]

    def minor(j, k):
        return ax[j] * ay[k] - ay[j] * ax[k]

    d01, d02, d03 = minor(0, 1), minor(0, 2), minor(0, 3)
    d12, d13, d23 = minor(1, 2), minor(1, 3), minor(2, 3)
    c0 = r[1] * d23 - r[2] * d13 + r[3] * d12
    c1 = -(r[0] * d23 - r[2] * d03 + r[3] * d02)
    c2 = r[0] * d13 - r[1] * d03 + r[3] * d01
    c3 = -(r[0] * d12 - r[1] * d02 + r[2] * d01)
    return c0, c1, c2, c3


def closure_cofactors(boundary: Boundary, indices) -> jax.Array:
    """The cofactors c_i = (-1)^(i+1) det(W without column i), with W c = 0.

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).

    Returns:
      (..., 4) array.
    """
    return jnp.stack(_cofactors(gather_contacts(boundary, indices), boundary.rho), axis=-1)


def _closure_from_cofactors(c, tol):
    c0, c1, c2, c3 = c
    pos = (c0 > tol) & (c1 > tol) & (c2 > tol) & (c3 > tol)
    neg = (c0 < -tol) & (c1 < -tol) & (c2 < -tol) & (c3 < -tol)
    return pos | neg


def form_closure(boundary: Boundary, indices, tol: float = FORM_CLOSURE_TOL) -> jax.Array:
    """Exact form closure of four frictionless point contacts (Yoshikawa, 2D).

    True iff all four cofactors c_i of W = [w_1..w_4] exceed ``tol`` in magnitude and
    share a sign: then rank W = 3 and W alpha = 0 with alpha = +-c > 0.

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).
      tol: the threshold below which |c_i| counts as zero (see FORM_CLOSURE_TOL).

    Returns:
      bool array (...).

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> bool(form_closure(sq, jnp.array([1, 3, 5, 7])))  # edge midpoints: the square can rotate
    False
    """
    con = gather_contacts(boundary, indices)
    return _closure_from_cofactors(_cofactors(con, boundary.rho), tol)


def epsilon_quality(boundary: Boundary, indices, tol: float = FORM_CLOSURE_TOL) -> jax.Array:
    """Ferrari-Canny L2 quality of the unit-free wrenches: the radius of the largest ball
    about the origin inside the tetrahedron conv(w_1..w_4); 0 when not in form closure.

    eps = min_i |c_i| / |(w_k - w_j) x (w_l - w_j)|, {j, k, l} the columns other than i
    (|c_i| = |det(w_j, w_k, w_l)| is six times the volume of the cone over face i).

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).
      tol: the form-closure threshold.

    Returns:
      float array (...).
    """
    return epsilon_of_contacts(gather_contacts(boundary, indices), boundary.rho, tol)


def epsilon_of_contacts(con: Contacts, rho, tol: float = FORM_CLOSURE_TOL) -> jax.Array:
    """``epsilon_quality`` of already gathered contacts."""
    cof = _cofactors(con, rho)
    closed = _closure_from_cofactors(cof, tol)
    w = [(con.ax[i], con.ay[i], con.moment[i] / rho) for i in range(4)]  # componentwise:
    eps = None  # (stacked (..., 4, 3) wrenches and jnp.cross compiled 5x slower)
    for i in range(4):
        j, k, l = [t for t in range(4) if t != i]
        u = [w[k][c] - w[j][c] for c in range(3)]
        v = [w[l][c] - w[j][c] for c in range(3)]
        area2 = jnp.sqrt(jnp.square(u[1] * v[2] - u[2] * v[1]) + jnp.square(u[2] * v[0] - u[0] * v[2])
                         + jnp.square(u[0] * v[1] - u[1] * v[0]))
        dist = jnp.abs(cof[i]) / jnp.where(area2 > 0, area2, jnp.inf)
        eps = dist if eps is None else jnp.minimum(eps, dist)
    return jnp.where(closed, eps, 0.0)


def _in_arc(direction, start, width, tol):
    """Is angle ``direction`` on the closed CCW arc [start, start + width]?"""
    offset = jnp.mod(direction - start, 2 * jnp.pi)
    return (offset <= width + tol) | (offset >= 2 * jnp.pi - tol)


def accessibility_closure(boundary: Boundary, indices, tol: float = ACCESSIBILITY_TOL) -> jax.Array:
    """The paper's form-closure test by accessibility angle (a test of translation only).

    Contact i frees the object along the closed CCW freedom arc from the direction of
    x_i - x_{i-k} to that of x_i - x_{i+k} (a closed half-plane on a straight edge).
    The accessibility angle psi is the intersection of the four arcs; the paper calls
    the grasp form closure iff psi is empty. A non-empty intersection of closed arcs
    contains the start of one of them, so psi is empty iff no arc's start lies on all
    four arcs. Rotations are not considered: a disc gripped anywhere passes this test.

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).
      tol: angular tolerance in radians.

    Returns:
      bool array (...): True when the accessibility angle is empty.

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> bool(accessibility_closure(sq, jnp.array([1, 3, 5, 7])))  # no translation escapes
    True
    """
    idx = wrap_indices(indices, boundary.count)
    return accessibility_of_arcs(boundary.freedom_start[idx], boundary.freedom_width[idx], tol)


def accessibility_of_arcs(start, width, tol: float = ACCESSIBILITY_TOL) -> jax.Array:
    """``accessibility_closure`` of already gathered freedom arcs (start, width (..., 4))."""
    escapes = jnp.zeros(start.shape[:-1], bool)
    for j in range(4):
        on_all = jnp.ones(start.shape[:-1], bool)
        for i in range(4):
            on_all &= _in_arc(start[..., j], start[..., i], width[..., i], tol)
        escapes |= on_all
    return ~escapes
