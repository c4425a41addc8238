"""The grasp wrench space volume: the volume of K_1 = conv(W), W the edge wrenches
(``wrenches``), without a hull algorithm.

By the divergence theorem, vol(K) = sum over K's facets F of h(n_F) area(F) / 3 with n_F
the outward unit normal; for a triangle (w_i, w_j, w_l) with n = (w_j - w_i) x (w_l - w_i)
pointing outward, h area / 3 = n . w_i / 6. So the volume is the sum of s n . w_i / 6 over
the triples that are facet triangles, s = +-1 the outward sign:

* a triple is *supporting* on side s when no generator lies beyond its plane:
  s (n . w_m - n . w_i) <= :data:`COPLANAR_TOL` |n| for every m;
* a facet with more than three generators on its plane (several contacts on one straight
  side put four edge wrenches on one plane; with mu = 0 a contact's two edges coincide)
  holds many supporting triples that overlap; exactly one triangulation of it is kept, the
  *regular triangulation* for fixed generic heights g_m (sqrt of the m-th prime): triple
  (i, j, l) is kept iff every other generator m on its plane lies below the plane through
  the lifted points, g_m < sum of m's barycentric coordinates in (i, j, l) times their g
  (no ties: the heights are rationally independent). Its triangles tile the facet once.

A flat K (all generators on one plane) keeps each triangle on both sides, which cancel: 0.
Triples with |n| <= ``quality.DEGENERATE_TOL`` have no area and are skipped. float32: the
volume is a sum of |n| h / 6 terms, each rounded to ~1e-7 relative.

Known limitation (measured: docs/performance.md, "Friction kernels"): a generator within
COPLANAR_TOL of a triple's plane but not on it (two neighbouring contacts on one side give
identical forces and moments a few 1e-2 apart) can count as on the plane for one triple and
off it for a neighbouring one; the kept triangles then do not close the surface and the
volume is off (3 of 10,500 random four-finger grasps: relative errors 0.10, 4e-3, 1e-3; the
rest within 1.3e-5). A smaller tolerance is worse (float32 noise splits truly coplanar
generators). Rank grasps by it; do not rely on it to 1e-5.
"""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import Boundary
from ..checks import check_boundary
from .quality import DEGENERATE_TOL
from .wrenches import (EdgeSet, check_contact_indices, check_mu, check_wrench_array, edges_of_array, edges_of_fields,
                       gather_fields)

#: A generator within this distance (unit-free wrench units) of a triple's plane is on it:
#: above float32 noise of the dot products (~1e-7), below any facet's thickness that matters.
COPLANAR_TOL = 1e-5


def _heights(n: int) -> list[float]:
    """Generic lifting heights: sqrt of the first n primes (rationally independent)."""
    primes, p = [], 2
    while len(primes) < n:
        if all(p % q for q in primes if q * q <= p):
            primes.append(p)
        p += 1
    return [float(np.sqrt(q)) for q in primes]


def _cross(u, v):
    return jnp.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1], u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                      u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], -1)


def _dot(u, v):
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def volume_of_edges(e: EdgeSet) -> jax.Array:
    """vol(conv W) of an ``EdgeSet`` (module docstring), float32 (...).

    Vectorised over a trailing axis of the C(n, 3) triples (and their n - 3 other
    generators), not unrolled: a small program that compiles in about a second.
    """
    n = e.count
    if n < 4:  # fewer than four generators span no volume
        return jnp.zeros(jnp.broadcast_shapes(*(jnp.shape(v) for v in e.x)), jnp.float32)
    gens = jnp.stack([jnp.stack(e.x, -1), jnp.stack(e.y, -1), jnp.stack(e.z, -1)], -1)  # (..., n, 3)
    triples = np.array(list(itertools.combinations(range(n), 3)), np.int32).reshape(-1, 3)
    others = np.array([[m for m in range(n) if m not in t] for t in triples], np.int32).reshape(len(triples), n - 3)
    g = np.array(_heights(n), np.float32)
    wi, wj, wl = (gens[..., triples[:, c], :] for c in range(3))  # (..., T, 3)
    wm = gens[..., others, :]  # (..., T, n - 3, 3)
    nrm = _cross(wj - wi, wl - wi)
    n2 = _dot(nrm, nrm)
    valid = n2 > DEGENERATE_TOL * DEGENERATE_TOL
    slack = (COPLANAR_TOL * jnp.sqrt(n2))[..., None]
    offset = _dot(nrm, wi)
    nb = nrm[..., None, :]
    delta = _dot(nb, wm) - offset[..., None]
    # m's barycentric coordinates in (i, j, l), times n2: signed areas of the sub-triangles
    pi, pj, pl = wi[..., None, :] - wm, wj[..., None, :] - wm, wl[..., None, :] - wm
    area_i, area_j = _dot(nb, _cross(pj, pl)), _dot(nb, _cross(pl, pi))
    gi, gj, gl, gm = g[triples[:, 0], None], g[triples[:, 1], None], g[triples[:, 2], None], g[others]
    below = (gm - gl) * n2[..., None] < (gi - gl) * area_i + (gj - gl) * area_j
    kept = valid & jnp.all((jnp.abs(delta) > slack) | below, axis=-1)
    up = jnp.all(delta <= slack, axis=-1)
    down = jnp.all(delta >= -slack, axis=-1)
    total = jnp.sum(jnp.where(kept & up, offset, 0.0) - jnp.where(kept & down, offset, 0.0), axis=-1)
    return total / 6.0


def gws_volume(boundary: Boundary, indices, mu) -> jax.Array:
    """The grasp wrench space volume of k frictional contacts: vol(conv{w_i^+, w_i^-}) in
    unit-free wrench units (cubed), whether or not the grasp is in force closure (module
    docstring: a sum over the hull's facet triangles, found without a hull algorithm).

    Args:
      boundary: one ``Boundary`` (vmap over a batch).
      indices: integer array (..., k), k >= 1 (modulo ``boundary.count``).
      mu: friction coefficient >= 0 (scalar or broadcasting to (...)).

    Returns:
      float32 array (...) (0 for fewer than four affinely independent wrenches).

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> round(float(gws_volume(sq, jnp.array([1, 5]), 0.5)), 4)
    0.4714
    """
    check_boundary("gws_volume", boundary, (2,), hint="vmap the kernel over a batch")
    check_contact_indices("gws_volume", indices)
    check_mu("gws_volume", mu)
    return volume_of_edges(edges_of_fields(gather_fields(boundary, indices), mu))


def gws_volume_of_wrenches(wrenches) -> jax.Array:
    """``gws_volume`` of given edge wrenches (..., k, e, 3). Returns float32 (...).

    >>> w = jnp.array([[[1.0, 0, 0]], [[-1.0, 0, 0]], [[0, 1.0, 0]], [[0, -1.0, 0]], [[0, 0, 1.0]], [[0, 0, -1.0]]])
    >>> round(float(gws_volume_of_wrenches(w)), 5)  # the octahedron: 4 / 3
    1.33333
    """
    check_wrench_array("gws_volume_of_wrenches", wrenches)
    return volume_of_edges(edges_of_array(wrenches))
