"""Contact wrenches, the exact form-closure test, the paper's accessibility angle, epsilon.

All kernels take ``(boundary, indices)`` with ``indices`` of shape ``(..., 4)`` (any
leading axes) and are jit- and vmap-safe: to evaluate many boundaries at once, ``vmap``
over a batched :class:`~jaxgrasp.boundary.Boundary`. Indices are taken modulo
``boundary.count``, so padded slots are never read.

Maths (docs/design.md). Contact i sits at p_i with inward unit normal a_i; with c the area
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

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .boundary import Boundary
from .checks import check_kernel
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
    check_kernel("contact_wrenches", boundary, indices)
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
    check_kernel("closure_cofactors", boundary, indices)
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
    check_kernel("form_closure", boundary, indices)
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
    check_kernel("epsilon_quality", boundary, indices)
    return epsilon_of_contacts(gather_contacts(boundary, indices), boundary.rho, tol)


def face_areas_sq(con: Contacts, rho) -> tuple[jax.Array, ...]:
    """|(w_k - w_j) x (w_l - w_j)|^2 of the wrench tetrahedron's four faces: face i is the
    one without contact i ({j, k, l} the other three), as four arrays (...)."""
    w = [(con.ax[i], con.ay[i], con.moment[i] / rho) for i in range(4)]
    out = []
    for i in range(4):  # componentwise: stacked wrenches and jnp.cross compile much slower
        j, k, l = [t for t in range(4) if t != i]
        u = [w[k][c] - w[j][c] for c in range(3)]
        v = [w[l][c] - w[j][c] for c in range(3)]
        out.append(jnp.square(u[1] * v[2] - u[2] * v[1]) + jnp.square(u[2] * v[0] - u[0] * v[2])
                   + jnp.square(u[0] * v[1] - u[1] * v[0]))
    return tuple(out)


def epsilon_of_contacts(con: Contacts, rho, tol: float = FORM_CLOSURE_TOL, cof=None) -> jax.Array:
    """``epsilon_quality`` of gathered contacts (``contacts.gather_contacts``), (...);
    ``cof``: their cofactors, when already computed."""
    cof = cofactors_of_contacts(con, rho) if cof is None else cof
    closed = closure_of_cofactors(cof, tol)
    eps = None
    for i, sq in enumerate(face_areas_sq(con, rho)):
        area2 = jnp.sqrt(sq)
        dist = jnp.abs(cof[i]) / jnp.where(area2 > 0, area2, jnp.inf)
        eps = dist if eps is None else jnp.minimum(eps, dist)
    return jnp.where(closed, eps, 0.0)


# --------------------------------------------------------------------- robust closure
class Tolerance(NamedTuple):
    """The perception error a robust grasp must stay in form closure under (traced values).

    Fields:
      angle: the largest error of a contact's normal direction, rad.
      slide: the largest error of a contact's position along the boundary, mm (the normal
        then also turns, by at most ``slide`` x the boundary's ``turn_rate``).
    """

    angle: jax.Array
    slide: jax.Array


def wrench_perturbation(turn_rate, rho, tolerance: Tolerance) -> jax.Array:
    """An upper bound on |w' - w|, how far a contact's unit-free wrench can move when its
    normal turns by at most alpha = angle + slide x turn_rate and its point moves by at
    most ``slide`` (mm).

    With A = 2 sin(min(alpha, pi) / 2) >= |a' - a| and |p - c| <= rho,
    |m' - m| = |(p - c) x (a' - a) + (p' - p) x a'| <= rho A + slide, so

        |w' - w| <= sqrt(A^2 + (A + slide / rho)^2).

    Args:
      turn_rate: the boundary's ``turn_rate`` at the contact (rad/mm), (...).
      rho: the boundary's torque arm.
      tolerance: a ``Tolerance``.

    Returns:
      (...) the bound.

    >>> float(wrench_perturbation(0.0, 40.0, Tolerance(0.0, 0.0)))
    0.0
    """
    alpha = jnp.minimum(tolerance.angle + tolerance.slide * turn_rate, jnp.pi)
    a = 2.0 * jnp.sin(0.5 * alpha)
    return jnp.sqrt(jnp.square(a) + jnp.square(a + tolerance.slide / rho))


class Robustness(NamedTuple):
    """The robust test of a grasp (``robust_of_contacts``).

    Fields:
      robust: bool, in form closure for every perturbation of the tolerance.
      eta: the largest distance a contact's wrench can move (``wrench_perturbation``).
      ratio: min over faces of c_i^2 / (eta^2 |face_i|^2) (inf without a tolerance); a
        grasp in form closure is robust where it exceeds 1.
    """

    robust: jax.Array
    eta: jax.Array
    ratio: jax.Array


def point_reach(boundary: Boundary, tolerance: Tolerance) -> jax.Array:
    """``wrench_perturbation`` at every point of a boundary (or a batch: (F, bucket), the
    tolerance's fields scalars or (F,)): what a contact there contributes to the robust test,
    computed once per frame for the GA's tables (``contacts.contact_columns``)."""
    turn = boundary.turn_rate
    lead = lambda x: jnp.reshape(x, jnp.shape(x) + (1,) * (turn.ndim - jnp.ndim(x)))  # noqa: E731
    tol = Tolerance(lead(jnp.asarray(tolerance.angle)), lead(jnp.asarray(tolerance.slide)))
    return wrench_perturbation(turn, lead(jnp.asarray(boundary.rho)), tol)


def contact_reach(con: Contacts, rho, tolerance: Tolerance) -> jax.Array:
    """The largest ``wrench_perturbation`` of a grasp's four contacts (eta): from a table's
    precomputed ``reach`` (the GA's) or from the contacts' ``turn_rate``."""
    if con.reach is None and con.turn_rate is None:
        raise ValueError("robust closure needs contacts with turn_rate (gather_contacts(..., turn=True)) "
                         "or reach (a ColumnTable with the point_reach column)")
    each = con.reach if con.reach is not None else [wrench_perturbation(r, rho, tolerance) for r in con.turn_rate]
    eta = each[0]
    for e in each[1:]:
        eta = jnp.maximum(eta, e)
    return eta


def robust_of_contacts(con: Contacts, rho, tolerance: Tolerance, cof=None,
                       tol: float = FORM_CLOSURE_TOL) -> Robustness:
    """Robust form closure of gathered contacts: in form closure for every perturbation of
    ``tolerance`` (provably: a sufficient condition). ``con`` must carry ``turn_rate``
    (``gather_contacts(..., turn=True)``) or the ``reach`` of a table built with
    ``point_reach`` of the same tolerance.

    Each contact's wrench moves by at most eta_i (``wrench_perturbation``). The origin is
    at distance epsilon (the Ferrari-Canny quality) from the boundary of the wrench
    tetrahedron; moving every vertex of a simplex by at most eta < epsilon leaves the
    origin inside the moved simplex (the map between the two simplices moves no boundary
    point across the origin, so its degree there stays 1), and four wrenches around the
    origin are in form closure. So the grasp is robust if epsilon > max_i eta_i: for every
    face, c_i^2 > max eta^2 |face|^2 (no square roots on the GA's path).

    Args:
      con: ``Contacts`` with ``turn_rate`` or ``reach``.
      rho: the boundary's torque arm.
      tolerance: a ``Tolerance``.
      cof: the cofactors, when already computed.
      tol: the form-closure threshold.

    Returns:
      a ``Robustness`` of arrays (...).
    """
    cof = cofactors_of_contacts(con, rho) if cof is None else cof
    eta = contact_reach(con, rho, tolerance)
    robust = closure_of_cofactors(cof, tol)
    ratio = None
    for i, sq in enumerate(face_areas_sq(con, rho)):
        reach = jnp.square(eta) * sq
        robust = robust & (jnp.square(cof[i]) > reach)
        r = jnp.where(reach > 0, jnp.square(cof[i]) / jnp.where(reach > 0, reach, 1.0), jnp.inf)
        ratio = r if ratio is None else jnp.minimum(ratio, r)
    return Robustness(robust, eta, ratio)


def tolerance(angle_deg, slide_mm) -> Tolerance:
    """A ``Tolerance`` from an angle in degrees and a slide in mm (jnp scalars)."""
    return Tolerance(jnp.deg2rad(jnp.asarray(angle_deg, jnp.float32)), jnp.asarray(slide_mm, jnp.float32))


def robust_margin(boundary: Boundary, indices, angle_deg, slide_mm) -> jax.Array:
    """How far a grasp is from losing its guaranteed form closure: epsilon - max_i eta_i in
    unit-free wrench units (``robust_of_contacts``); > 0 means it stays in form closure
    when every normal turns by up to ``angle_deg`` and every contact slides by up to
    ``slide_mm`` along the boundary (with the normal turning as the boundary does there).

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).
      angle_deg: the normal error tolerance (degrees).
      slide_mm: the position error tolerance along the boundary (mm).

    Returns:
      float array (...); -max eta when not in form closure at all.

    >>> from jaxgrasp.boundary import Boundary
    >>> pts = [[x, 0] for x in range(0, 40, 4)] + [[40, y] for y in range(0, 24, 4)] + \\
    ...       [[40 - x, 24] for x in range(0, 40, 4)] + [[0, 24 - y] for y in range(0, 24, 4)]
    >>> b = Boundary.from_points(pts, window=1)
    >>> q = jnp.array([1, 15, 17, 31])
    >>> bool(robust_margin(b, q, 0.0, 0.0) > 0), bool(robust_margin(b, q, 20.0, 0.0) > 0)
    (True, False)
    """
    check_kernel("robust_margin", boundary, indices)
    con = gather_contacts(boundary, indices, turn=True)
    return margin_of_contacts(con, boundary.rho, tolerance(angle_deg, slide_mm))


def margin_of_contacts(con: Contacts, rho, tolerance: Tolerance | None, epsilon=None) -> jax.Array:
    """``robust_margin`` of gathered contacts: epsilon - ``contact_reach``; epsilon itself
    without a tolerance. ``epsilon``: their Ferrari-Canny quality, when already computed."""
    epsilon = epsilon_of_contacts(con, rho) if epsilon is None else epsilon
    return epsilon if tolerance is None else epsilon - contact_reach(con, rho, tolerance)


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
    check_kernel("accessibility_closure", boundary, indices)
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
