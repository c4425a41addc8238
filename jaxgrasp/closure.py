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

import jax
import jax.numpy as jnp

from .boundary import Boundary
from .contacts import Contacts, gather_contacts, wrap_indices

#: |c_i| <= FORM_CLOSURE_TOL counts as zero. float32 rounding of a cofactor of unit
#: wrenches is about 1e-7 (a few ulp of the 2x2 minors); 1e-5 sits two orders of
#: magnitude above that noise, and grasps rejected by it have epsilon < 1e-5 (useless).
#: Checked against an LP oracle in tests/test_closure.py (docs/performance.md, "Kernels").
FORM_CLOSURE_TOL = 1e-5
#: Angular tolerance (rad) of the accessibility-arc membership test.
ACCESSIBILITY_TOL = 1e-6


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


def cofactors_of_contacts(con: Contacts, rho) -> tuple[jax.Array, ...]:
    """The cofactors c_1..c_4 of gathered contacts, as four arrays (...).

    Expanded along the moment row: with r = m / rho and d_jk = a_x,j a_y,k - a_y,j a_x,k
    the 2x2 minors of the force rows, c_1 = r_2 d_34 - r_3 d_24 + r_4 d_23 and so on; each
    c_i depends on the three contacts other than i. This float32 expression is the one
    every closure test of the project evaluates (``exhaustive`` included).

    Args:
      con: ``Contacts`` (``contacts.gather_contacts``).
      rho: the boundary's torque arm (``Boundary.rho``).

    Returns:
      A tuple (c_1, c_2, c_3, c_4) of arrays (...).
    """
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
    return jnp.stack(cofactors_of_contacts(gather_contacts(boundary, indices), boundary.rho), axis=-1)


def closure_of_cofactors(c, tol: float = FORM_CLOSURE_TOL) -> jax.Array:
    """Form closure from the four cofactors: all beyond ``tol`` in magnitude, one sign.

    Args:
      c: (c_1, c_2, c_3, c_4), four arrays (...) (``cofactors_of_contacts``).
      tol: the threshold below which |c_i| counts as zero.

    Returns:
      bool array (...).
    """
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
    return closure_of_cofactors(cofactors_of_contacts(con, boundary.rho), tol)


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
    """``epsilon_quality`` of gathered contacts (``contacts.gather_contacts``), (...)."""
    cof = cofactors_of_contacts(con, rho)
    closed = closure_of_cofactors(cof, tol)
    w = [(con.ax[i], con.ay[i], con.moment[i] / rho) for i in range(4)]
    eps = None  # componentwise: stacked wrenches and jnp.cross compile much slower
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
