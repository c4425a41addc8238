"""The wrenches of Coulomb friction cones' edges: k planar point contacts with friction mu.

Contact i sits at p_i with inward unit normal a_i and tangent t_i = a_i rotated by +90 deg,
t_i = (-a_y, a_x). Its friction cone (coefficient mu >= 0) is spanned by the two edges

    f_i^+ = a_i + mu t_i,   f_i^- = a_i - mu t_i

whose normal component is 1 (the Ferrari-Canny convention: unit normal force). With c the
area centroid and rho the torque scale (``Boundary.rho``), the wrench of a force f at p_i is
(f, (p_i - c) x f / rho), as in ``jaxgrasp.closure``; since (p - c) x t = (p - c) . a,

    w_i^+- = (a_i +- mu t_i,  (m_i +- mu d_i) / rho),   m_i = (p_i - c) x a_i,  d_i = (p_i - c) . a_i.

With mu = 0 the two edges coincide with ``closure.contact_wrenches``' w_i (bit for bit).

Kernels work on :class:`EdgeSet`, the wrenches in structure-of-arrays form (one (...) array
per generator and component, which XLA fuses and vectorises over the batch); public
arrays are (..., k, e, 3) with e = 2 edges a contact (1 in the frictionless variant).
Everything is float32.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import Boundary
from ..checks import check_boundary
from ..contacts import wrap_indices


class EdgeSet(NamedTuple):
    """Edge wrenches in structure-of-arrays form (built inside a traced function, never
    passed through ``jit`` as an argument: ``per_contact`` is a Python int).

    Fields:
      x, y, z: tuples of n arrays (...), the generators' components; contact i's edges are
        generators ``i * per_contact`` .. ``(i + 1) * per_contact - 1`` (+ edge first).
      per_contact: 2 (friction-cone edges) or 1 (one frictionless wrench a contact).
    """

    x: tuple
    y: tuple
    z: tuple
    per_contact: int

    @property
    def count(self) -> int:
        """The number of generators n (k x per_contact)."""
        return len(self.x)

    def array(self) -> jax.Array:
        """The generators as one (..., k, per_contact, 3) array."""
        w = jnp.stack([jnp.stack(self.x, -1), jnp.stack(self.y, -1), jnp.stack(self.z, -1)], -1)
        return jnp.reshape(w, w.shape[:-2] + (self.count // self.per_contact, self.per_contact, 3))


def is_frictionless(mu) -> bool:
    """Whether ``mu`` is a concrete zero (Python or numpy scalar, or a concrete 0-d array):
    then the kernels use one wrench a contact (k generators, the exact frictionless
    variant), chosen once at tracing; a traced mu always takes the two-edge variant."""
    if isinstance(mu, jax.core.Tracer):
        return False
    try:
        return np.ndim(mu) == 0 and float(mu) == 0.0
    except TypeError:
        return False


def check_mu(where: str, mu, name: str = "the friction coefficient mu") -> None:
    """Raise a ``ValueError`` for a concrete negative or non-finite friction coefficient (a
    traced one is not checked: under ``jit`` the caller vouches for it)."""
    if isinstance(mu, jax.core.Tracer):
        return
    value = np.asarray(mu)
    if value.size and (not np.all(np.isfinite(value)) or np.any(value < 0)):
        raise ValueError(f"{where}: {name} must be >= 0 and finite, got {mu!r}")


def check_contact_indices(where: str, indices, name: str = "indices") -> int:
    """Raise a ``ValueError`` unless ``indices`` has shape (..., k) with k >= 1; return k."""
    shape = tuple(np.shape(indices))
    if not shape or shape[-1] < 1:
        raise ValueError(f"{where}: {name} must have shape (..., k) with k >= 1 contacts' point indices, got {shape}")
    return shape[-1]


def check_points(where: str, points, normals) -> int:
    """Raise a ``ValueError`` unless points and normals are both (..., k, 2), k >= 1; return k."""
    ps, ns = tuple(np.shape(points)), tuple(np.shape(normals))
    for name, s in (("points", ps), ("normals", ns)):
        if len(s) < 2 or s[-1] != 2 or s[-2] < 1:
            raise ValueError(f"{where}: {name} must have shape (..., k, 2) (k >= 1 contacts, x and y), got {s}")
    if ps[-2] != ns[-2]:
        raise ValueError(f"{where}: points and normals must hold the same number of contacts, got {ps} and {ns}")
    return ps[-2]


def check_wrench_array(where: str, wrenches, per_contact=(1, 2)) -> None:
    """Raise a ``ValueError`` unless ``wrenches`` is (..., k, e, 3), k >= 1, e in ``per_contact``."""
    s = tuple(np.shape(wrenches))
    if len(s) < 3 or s[-1] != 3 or s[-2] not in per_contact or s[-3] < 1:
        raise ValueError(f"{where}: wrenches must have shape (..., k, e, 3) (k >= 1 contacts, e in {per_contact} "
                         f"edge wrenches each: edge_wrenches or friction_wrenches builds them), got {s}")


def edges_of_contacts(ax, ay, m_over_rho, d_over_rho, mu, frictionless: bool) -> EdgeSet:
    """An ``EdgeSet`` from per-contact tuples of (...) arrays: normal (ax, ay), m / rho and
    d / rho (module docstring); ``frictionless``: one wrench a contact (mu ignored)."""
    if frictionless:
        return EdgeSet(tuple(ax), tuple(ay), tuple(m_over_rho), 1)
    mu = jnp.asarray(mu, jnp.float32)
    x, y, z = [], [], []
    for a_x, a_y, m, d in zip(ax, ay, m_over_rho, d_over_rho):
        for s in (mu, -mu):  # f = a + s t, t = (-a_y, a_x)
            x.append(a_x - s * a_y)
            y.append(a_y + s * a_x)
            z.append(m + s * d)
    return EdgeSet(tuple(x), tuple(y), tuple(z), 2)


def edges_of_array(wrenches) -> EdgeSet:
    """An ``EdgeSet`` of a (..., k, e, 3) wrench array (e = 1 or 2)."""
    w = jnp.asarray(wrenches, jnp.float32)
    k, e = w.shape[-3], w.shape[-2]
    gens = [(i, s) for i in range(k) for s in range(e)]
    return EdgeSet(tuple(w[..., i, s, 0] for i, s in gens), tuple(w[..., i, s, 1] for i, s in gens),
                   tuple(w[..., i, s, 2] for i, s in gens), e)


class ContactFields(NamedTuple):
    """Per-contact fields gathered from a boundary or given as arrays: tuples of k (...)
    arrays. r = (p - c) / rho; m = r x a; d = r . a (unit-free); turn: the boundary's
    ``turn_rate`` (rad/mm) at each contact, or None."""

    ax: tuple
    ay: tuple
    m: tuple
    d: tuple
    r: tuple  # |p - c| / rho
    turn: tuple | None


def gather_fields(boundary: Boundary, indices, turn: bool = False) -> ContactFields:
    """``ContactFields`` of contacts ``indices`` (..., k) of one boundary (mod count): m from
    ``Boundary.moments`` (so that mu = 0 gives ``closure.contact_wrenches`` bit for bit)."""
    idx = wrap_indices(indices, boundary.count)
    fields = [boundary.points, boundary.normals, boundary.moments[:, None]] + ([boundary.turn_rate[:, None]] if turn else [])
    table = jnp.concatenate(fields, axis=-1)
    # The rows (..., k, 5 or 6) are gathered in one program and the maths reads them in another:
    # fused into the maths' loop (which XLA's CPU backend does for k <= 3, optimization_barrier
    # notwithstanding) the gathers make it 5-10x slower (docs/performance.md, "Friction
    # kernels"). A conditional is never fused; under vmap over boundaries it becomes a select.
    rows = jax.lax.cond(boundary.count > 0, lambda: table.at[idx].get(mode="promise_in_bounds"),
                        lambda: jnp.zeros(idx.shape + table.shape[-1:], table.dtype))
    g = [[rows[..., j, f] for j in range(idx.shape[-1])] for f in range(rows.shape[-1])]
    inv_rho = 1.0 / boundary.rho
    cx, cy = boundary.centroid[0], boundary.centroid[1]
    rx = [(x - cx) * inv_rho for x in g[0]]
    ry = [(y - cy) * inv_rho for y in g[1]]
    d = tuple(u * a + v * b for u, v, a, b in zip(rx, ry, g[2], g[3]))
    r = tuple(jnp.sqrt(u * u + v * v) for u, v in zip(rx, ry))
    return ContactFields(tuple(g[2]), tuple(g[3]), tuple(m * inv_rho for m in g[4]), d, r,
                         tuple(g[5]) if turn else None)


def array_fields(points, normals, centroid, rho) -> ContactFields:
    """``ContactFields`` of raw arrays: points and normals (..., k, 2) in mm (normals: inward,
    unit), centroid (2,) or (..., 2), rho () or (...) (mm)."""
    p = jnp.asarray(points, jnp.float32)
    a = jnp.asarray(normals, jnp.float32)
    c = jnp.asarray(centroid, jnp.float32)
    inv_rho = 1.0 / jnp.asarray(rho, jnp.float32)
    k = p.shape[-2]
    rx = [(p[..., i, 0] - c[..., 0]) * inv_rho for i in range(k)]
    ry = [(p[..., i, 1] - c[..., 1]) * inv_rho for i in range(k)]
    ax = tuple(a[..., i, 0] for i in range(k))
    ay = tuple(a[..., i, 1] for i in range(k))
    m = tuple(u * b - v * e for u, v, e, b in zip(rx, ry, ax, ay))
    d = tuple(u * e + v * b for u, v, e, b in zip(rx, ry, ax, ay))
    r = tuple(jnp.sqrt(u * u + v * v) for u, v in zip(rx, ry))
    return ContactFields(ax, ay, m, d, r, None)


def edges_of_fields(f: ContactFields, mu) -> EdgeSet:
    """The ``EdgeSet`` of gathered fields under friction ``mu`` (frictionless when mu is a
    concrete 0: ``is_frictionless``)."""
    return edges_of_contacts(f.ax, f.ay, f.m, f.d, mu, is_frictionless(mu))


def friction_wrenches(boundary: Boundary, indices, mu) -> jax.Array:
    """The friction-cone edge wrenches of contacts ``indices`` (..., k) of a boundary.

    w_i^+- = (a_i +- mu t_i, ((p_i - c) x (a_i +- mu t_i)) / rho), t_i = a_i rotated +90 deg
    (module docstring). Indices are taken modulo ``boundary.count``.

    Args:
      boundary: one ``Boundary`` (vmap over a batch).
      indices: integer array (..., k), k >= 1.
      mu: the friction coefficient (>= 0; a scalar or an array broadcasting to (...)).

    Returns:
      (..., k, 2, 3) float32: contact i's + edge at [..., i, 0], - edge at [..., i, 1].

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> w = friction_wrenches(sq, jnp.array([1]), 0.5)[0]  # bottom midpoint: pushes up, +- 0.5 sideways
    >>> [[round(float(x), 4) for x in e] for e in w]  # moment / rho: -+ 0.5 x 2 mm / (2 sqrt 2) mm
    [[-0.5, 1.0, -0.3536], [0.5, 1.0, 0.3536]]
    """
    check_boundary("friction_wrenches", boundary, (2,), hint="vmap the kernel over a batch")
    check_contact_indices("friction_wrenches", indices)
    check_mu("friction_wrenches", mu)
    f = gather_fields(boundary, indices)
    return edges_of_contacts(f.ax, f.ay, f.m, f.d, mu, False).array()


def edge_wrenches(points, normals, mu, centroid, rho) -> jax.Array:
    """``friction_wrenches`` of raw contacts: points and inward unit normals (..., k, 2) in
    mm, the object's centroid c (2,) and torque scale rho (mm, at least max |p_i - c| for
    the robust margin's bound).

    Returns:
      (..., k, 2, 3) float32.

    >>> edge_wrenches([[[0.0, -1.0]]], [[[0.0, 1.0]]], 1.0, [0.0, 0.0], 2.0)[0].tolist()
    [[[-1.0, 1.0, -0.5], [1.0, 1.0, 0.5]]]
    """
    check_points("edge_wrenches", points, normals)
    check_mu("edge_wrenches", mu)
    f = array_fields(points, normals, centroid, rho)
    return edges_of_contacts(f.ax, f.ay, f.m, f.d, mu, False).array()
