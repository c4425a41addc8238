"""Force closure and the Ferrari-Canny qualities (L1 and L-infinity) of frictional planar
grasps, without a hull algorithm: minima of support functions over candidate directions.

Let W = {w_1 .. w_n} be the edge wrenches (``wrenches``: n = 2k, or k frictionless) in R^3.

* **Force closure**: W positively spans R^3, i.e. the origin lies strictly inside conv(W).
* **L1 quality** (Ferrari-Canny with the sum of the contacts' normal forces at most 1):
  eps_1 = the radius of the largest ball about the origin inside K_1 = conv(W); 0 when not
  in force closure.
* **L-infinity quality** (each contact's normal force at most 1): eps_inf = the same for the
  Minkowski sum K_inf = sum_i conv{0, w_i^+, w_i^-}; 0 when not in force closure.

The support function of a convex set K is h(u) = max_{x in K} u . x:

    h_1(u) = max_j u . w_j,        h_inf(u) = sum_i max(0, u . w_i^+, u . w_i^-).

A ball of radius r about the origin lies in K iff h(u) >= r for every unit u, so
eps = max(0, min_{|u| = 1} h(u)). When the origin is inside K the minimum is attained at an
outward facet normal, so it is enough to minimise over *candidate* directions that include
every facet normal, and any extra candidate is harmless (every unit u has h(u) >= eps):

* K_1's facets are triangles of three generators (or polygons, which contain such
  triangles), so the candidates are +-(w_k - w_j) x (w_l - w_j) / |..| over all triples;
* a facet of a Minkowski sum of planar triangles T_i is either a T_i (normal: the triangle's
  normal, w_i^+ x w_i^-) or the sum of two non-parallel edges of two different T_j, T_l
  (normal: the cross product of the edges; T_i's edges are w_i^+, w_i^- and w_i^+ - w_i^-).

When the origin is not inside K, some facet (or, for a flat K, the normal of its plane)
has h <= 0, so the minimum is <= 0 and eps = 0. A triple (pair) whose cross product has
norm <= :data:`DEGENERATE_TOL` (collinear or repeated generators: with mu = 0 the two edges
of a contact coincide exactly) gives no direction and is skipped; a set without any
direction (all generators on one line) is not in closure. Closure is decided as
min h_1 > :data:`FRICTION_CLOSURE_TOL` (the threshold of ``closure.FORM_CLOSURE_TOL``'s
reasoning: float32 noise of h is ~1e-7; a grasp rejected by it has eps_1 <= 1e-5, useless).

Precision: float32 throughout; h is a max of dot products of magnitude <= |w| (<= 2.3 for
mu <= 1), so its absolute rounding error is a few 1e-7 for well-shaped facets (a facet
whose triangle is a sliver, with |cross| near DEGENERATE_TOL, has a less accurate normal).
Cost: C(n, 3) candidates for L1 (56 for four contacts with friction, 4 frictionless), each
with n dot products; everything is elementwise over the batch axes and fuses into one loop.
"""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import Boundary
from ..checks import check_boundary
from .wrenches import (EdgeSet, check_contact_indices, check_mu, check_wrench_array, edges_of_array, edges_of_fields,
                       gather_fields)

#: Force closure iff min over candidate directions of h_1 exceeds this (unit-free wrench
#: units; float32 noise of h is ~1e-7). Checked against an LP oracle (tests/test_friction.py).
FRICTION_CLOSURE_TOL = 1e-5
#: A triple's (pair's) cross product with norm at most this gives no candidate direction:
#: above the float32 noise of a cross product of differences of wrenches (~1e-6 at worst).
DEGENERATE_TOL = 1e-6


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _norm2(n):
    return n[0] * n[0] + n[1] * n[1] + n[2] * n[2]


class _MinRatio:
    """min_t x_t / |n_t| over candidates t with x_t > 0 and closure as all x_t > tol |n_t|,
    without a square root or a division per candidate: the running minimum is kept as
    x^2 / |n|^2 = num / den and compared cross-multiplied (one sqrt at the end)."""

    def __init__(self, shape, tol):
        self.num, self.den = jnp.ones(shape, jnp.float32), jnp.zeros(shape, jnp.float32)  # +inf
        self.closed, self.some = jnp.ones(shape, bool), jnp.zeros(shape, bool)
        self.tol2 = tol * tol

    def add(self, x, n2):
        ok = n2 > DEGENERATE_TOL * DEGENERATE_TOL  # else a degenerate triple: no direction
        x2 = x * x
        self.closed = self.closed & (~ok | ((x > 0) & (x2 > self.tol2 * n2)))
        self.some = self.some | ok
        better = ok & (x2 * self.den < self.num * n2)
        self.num, self.den = jnp.where(better, x2, self.num), jnp.where(better, n2, self.den)

    def result(self) -> tuple[jax.Array, jax.Array]:
        closed = self.closed & self.some
        return closed, jnp.where(closed, jnp.sqrt(self.num / jnp.where(closed, self.den, 1.0)), 0.0)


def l1_of_edges(e: EdgeSet, tol: float = FRICTION_CLOSURE_TOL) -> tuple[jax.Array, jax.Array]:
    """(force closure, eps_1) of an ``EdgeSet``: closure iff min_u h_1(u) > ``tol`` over the
    candidates (and some candidate exists); eps_1 that minimum in closure, else 0.

    For a triple's normal n the dot products n . w_j of its own three generators are all
    its offset; one stands for the three. Both signs of n from the same dot products:
    h_1(n) = max_j n . w_j, h_1(-n) = -min_j n . w_j.
    """
    w = list(zip(e.x, e.y, e.z))
    acc = _MinRatio(jnp.shape(e.x[0]), tol)
    for i, j, l in itertools.combinations(range(e.count), 3):
        u = [w[j][c] - w[i][c] for c in range(3)]
        v = [w[l][c] - w[i][c] for c in range(3)]
        n = _cross(u, v)
        dots = [n[0] * w[m][0] + n[1] * w[m][1] + n[2] * w[m][2] for m in range(e.count) if m not in (j, l)]
        hi, lo = dots[0], dots[0]
        for t in dots[1:]:
            hi, lo = jnp.maximum(hi, t), jnp.minimum(lo, t)
        acc.add(jnp.minimum(hi, -lo), _norm2(n))
    return acc.result()


def linf_of_edges(e: EdgeSet, tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """eps_inf of an ``EdgeSet``: min over the edge-pair candidates of h_inf where in force
    closure (decided by h_1, ``l1_of_edges``), else 0.

    Vectorised over a trailing axis of candidates (3k edges give up to 9 C(k, 2) + k), not
    unrolled: a small program that compiles fast (this quality has no throughput target).
    """
    p, k = e.per_contact, e.count // e.per_contact
    gens = jnp.stack([jnp.stack(e.x, -1), jnp.stack(e.y, -1), jnp.stack(e.z, -1)], -1)
    gens = jnp.reshape(gens, gens.shape[:-2] + (k, p, 3))  # (..., k, p, 3)
    edges, owner = [gens[..., :, s, :] for s in range(p)], [np.arange(k)] * p
    if p == 2:
        edges.append(gens[..., :, 0, :] - gens[..., :, 1, :])
        owner.append(np.arange(k))
    edges, owner = jnp.concatenate(edges, -2), np.concatenate(owner)  # (..., E, 3)
    pairs = np.array([(a, b) for a, b in itertools.combinations(range(len(owner)), 2) if owner[a] != owner[b]],
                     np.int32).reshape(-1, 2)
    u, v = edges[..., pairs[:, 0], :], edges[..., pairs[:, 1], :]
    normals = [jnp.stack(_cross([u[..., c] for c in range(3)], [v[..., c] for c in range(3)]), -1)]
    if p == 2:  # the triangles' own planes
        a, b = gens[..., :, 0, :], gens[..., :, 1, :]
        normals.append(jnp.stack(_cross([a[..., c] for c in range(3)], [b[..., c] for c in range(3)]), -1))
    nrm = jnp.concatenate(normals, -2)  # (..., P, 3)
    if nrm.shape[-2] == 0:
        return jnp.zeros(gens.shape[:-3], jnp.float32)
    dots = sum(nrm[..., :, None, None, c] * gens[..., None, :, :, c] for c in range(3))  # (..., P, k, p)
    hp = jnp.sum(jnp.maximum(jnp.max(dots, -1), 0.0), -1)
    hm = jnp.sum(jnp.maximum(-jnp.min(dots, -1), 0.0), -1)
    x, n2 = jnp.minimum(hp, hm), _norm2([nrm[..., c] for c in range(3)])
    valid = n2 > DEGENERATE_TOL * DEGENERATE_TOL
    ratio = jnp.where(valid, jnp.maximum(x, 0.0) ** 2 / jnp.where(valid, n2, 1.0), jnp.inf)
    closed = l1_of_edges(e, tol)[0]
    return jnp.where(closed, jnp.sqrt(jnp.min(ratio, -1)), 0.0)


# ------------------------------------------------------------------ public kernels
def _edges(where: str, boundary: Boundary, indices, mu) -> EdgeSet:
    check_boundary(where, boundary, (2,), hint="vmap the kernel over a batch")
    check_contact_indices(where, indices)
    check_mu(where, mu)
    return edges_of_fields(gather_fields(boundary, indices), mu)


def force_closure(boundary: Boundary, indices, mu, tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """Force closure of k point contacts with Coulomb friction mu: the 2k friction-cone
    edge wrenches positively span R^3 (the origin strictly inside their convex hull), decided
    as min_u h_1(u) > ``tol`` over candidate directions (module docstring).

    With k = 4 and mu = 0 this is ``closure.form_closure``'s exact test (the same answer
    except within float32 noise of the thresholds).

    Args:
      boundary: one ``Boundary`` (vmap over a batch).
      indices: integer array (..., k), k >= 1 (taken modulo ``boundary.count``).
      mu: friction coefficient >= 0 (a scalar or an array broadcasting to (...)); a concrete
        0 selects the frictionless variant (one wrench a contact).
      tol: the closure threshold (``FRICTION_CLOSURE_TOL``).

    Returns:
      bool array (...).

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> q = jnp.array([1, 5])  # two fingers at the bottom and top midpoints
    >>> bool(force_closure(sq, q, 0.0)), bool(force_closure(sq, q, 0.5))
    (False, True)
    """
    return l1_of_edges(_edges("force_closure", boundary, indices, mu), tol)[0]


def ferrari_canny_l1(boundary: Boundary, indices, mu, tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """Ferrari-Canny L1 quality of k frictional contacts: the radius of the largest ball
    about the origin inside conv{w_i^+, w_i^-}, eps_1 = min_u max_j u . w_j over the triples'
    facet-normal candidates u; 0 when not in force closure.

    With k = 4 and mu = 0 it equals ``closure.epsilon_quality`` (to float32 rounding).

    Args:
      boundary, indices, mu, tol: as for ``force_closure``.

    Returns:
      float32 array (...).

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> round(float(ferrari_canny_l1(sq, jnp.array([1, 5]), 0.5)), 4)
    0.2774
    """
    return l1_of_edges(_edges("ferrari_canny_l1", boundary, indices, mu), tol)[1]


def ferrari_canny_linf(boundary: Boundary, indices, mu, tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """Ferrari-Canny L-infinity quality of k frictional contacts (each normal force at most
    1): the radius of the largest ball about the origin inside the Minkowski sum of the
    contacts' triangles conv{0, w_i^+, w_i^-}, eps_inf = min_u sum_i max(0, u . w_i^+-)
    over the edge-pair candidates u; 0 when not in force closure. eps_inf >= eps_1.

    Args:
      boundary, indices, mu, tol: as for ``force_closure``.

    Returns:
      float32 array (...).

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> round(float(ferrari_canny_linf(sq, jnp.array([1, 5]), 0.5)), 4)
    0.5
    """
    return linf_of_edges(_edges("ferrari_canny_linf", boundary, indices, mu), tol)


def force_closure_of_wrenches(wrenches, tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """``force_closure`` of given edge wrenches (..., k, e, 3), e = 2 (``edge_wrenches``)
    or 1 (frictionless). Returns bool (...)."""
    check_wrench_array("force_closure_of_wrenches", wrenches)
    return l1_of_edges(edges_of_array(wrenches), tol)[0]


def ferrari_canny_l1_of_wrenches(wrenches, tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """``ferrari_canny_l1`` of given edge wrenches (..., k, e, 3). Returns float32 (...).

    >>> w = jnp.array([[[1.0, 0, 0]], [[-1.0, 0, 0]], [[0, 1.0, 0]], [[0, -1.0, 0]], [[0, 0, 1.0]], [[0, 0, -1.0]]])
    >>> round(float(ferrari_canny_l1_of_wrenches(w)), 5)  # the octahedron: 1 / sqrt(3)
    0.57735
    """
    check_wrench_array("ferrari_canny_l1_of_wrenches", wrenches)
    return l1_of_edges(edges_of_array(wrenches), tol)[1]


def ferrari_canny_linf_of_wrenches(wrenches, tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """``ferrari_canny_linf`` of given edge wrenches (..., k, e, 3). Returns float32 (...).

    >>> w = jnp.array([[[1.0, 0, 0]], [[-1.0, 0, 0]], [[0, 1.0, 0]], [[0, -1.0, 0]], [[0, 0, 1.0]], [[0, 0, -1.0]]])
    >>> round(float(ferrari_canny_linf_of_wrenches(w)), 5)  # the cube [-1, 1]^3
    1.0
    """
    check_wrench_array("ferrari_canny_linf_of_wrenches", wrenches)
    return linf_of_edges(edges_of_array(wrenches), tol)
