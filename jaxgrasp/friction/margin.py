"""The robust margin of a frictional grasp: a provable lower bound on its L1 quality under
normal-direction, position and friction-coefficient error.

The planned grasp has contacts p_i, inward normals a_i and friction mu. The true grasp may
have any friction mu' >= mu - dmu, normals within ``angle`` of the planned ones, and
contacts slid by up to ``slide`` mm (along the boundary: the normal then also turns, by at
most slide x the boundary's ``turn_rate`` there, as in ``closure.wrench_perturbation``).

1. *Friction.* The wrench map f -> (f, (p - c) x f / rho) is linear and a + s t lies on the
   segment [a - mu' t, a + mu' t] for |s| <= mu', so each edge wrench under mu is a convex
   combination of the two under mu' >= mu: conv(W(mu)) is inside conv(W(mu')) and eps_1 grows
   with mu. The worst friction is mu_lo = max(mu - dmu, 0).
2. *Normals and positions.* Under mu_lo, an edge force f = a + s t turns with its normal:
   f' = R(delta) f, |delta| <= alpha_i = angle + slide x turn_rate_i, so
   |f' - f| <= A_i |f|, A_i = 2 sin(min(alpha_i, pi) / 2), |f| = sqrt(1 + mu_lo^2); its moment
   changes by |(p - c) x (f' - f) + (p' - p) x f'| <= (|p_i - c| A_i + slide) |f|. Each edge
   wrench moves by at most

       eta_i = |f| sqrt(A_i^2 + (A_i |p_i - c| / rho + slide / rho)^2).

3. *Bound.* The true wrenches' support function is h'(u) >= h_1(u) - max_i eta_i for every
   unit u, so the true grasp's L1 quality is at least

       margin = eps_1(mu_lo) - max_i eta_i,

   and margin > 0 proves force closure for every perturbation within the tolerances
   (eps_1 is 0 when the planned grasp at mu_lo is not in closure: margin = -max eta).

With mu = dmu = 0, k = 4 this is ``closure.robust_margin``'s test, slightly tighter: it uses
|p_i - c| where that uses its bound rho.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import TURN_REACH_MM, Boundary
from ..checks import check_boundary
from .quality import FRICTION_CLOSURE_TOL, l1_of_edges
from .wrenches import (ContactFields, array_fields, check_contact_indices, check_mu, check_points, edges_of_contacts,
                       gather_fields, is_frictionless)


def friction_reach(fields: ContactFields, mu_lo, angle_rad, slide_mm, rho) -> jax.Array:
    """max_i eta_i (module docstring, step 2): how far any edge wrench can move, (...).

    Args:
      fields: ``wrenches.ContactFields`` (``turn`` None: the normals turn by ``angle`` only).
      mu_lo: the lowest friction coefficient the grasp must survive.
      angle_rad: the normal error (rad); slide_mm: the position error (mm); rho: torque scale.
    """
    force = jnp.sqrt(1.0 + jnp.square(jnp.asarray(mu_lo, jnp.float32)))
    turns = fields.turn if fields.turn is not None else (0.0,) * len(fields.r)
    eta = None
    for r, turn in zip(fields.r, turns):
        a = 2.0 * jnp.sin(0.5 * jnp.minimum(angle_rad + slide_mm * turn, jnp.pi))
        e = jnp.sqrt(jnp.square(a) + jnp.square(a * r + slide_mm / rho))
        eta = e if eta is None else jnp.maximum(eta, e)
    return force * eta


def _check_tolerance(where: str, value, name: str, most: float | None = None) -> None:
    """A concrete tolerance must be finite, >= 0 and at most ``most`` (a traced one is the
    caller's to vouch for, as in ``check_mu``)."""
    if isinstance(value, jax.core.Tracer):
        return
    v = np.asarray(value, np.float64)
    if v.size and (not np.all(np.isfinite(v)) or np.any(v < 0) or (most is not None and np.any(v > most))):
        limit = "" if most is None else f" and at most {most:g} (the reach of Boundary.turn_rate)"
        raise ValueError(f"{where}: {name} must be >= 0{limit} and finite, got {value!r}")


def _margin(where: str, fields: ContactFields, mu, angle_deg, slide_mm, dmu, rho, tol, most_slide=None) -> jax.Array:
    check_mu(where, mu)
    check_mu(where, dmu, "the friction-coefficient error dmu")
    _check_tolerance(where, angle_deg, "the normal error angle_deg")
    # along a boundary the normal's turn is bounded only within turn_rate's reach: beyond, no bound
    _check_tolerance(where, slide_mm, "the position error slide_mm", most_slide)
    frictionless = is_frictionless(mu)  # mu = 0: mu_lo = 0 whatever dmu
    mu_lo = 0.0 if frictionless else jnp.maximum(jnp.asarray(mu, jnp.float32) - dmu, 0.0)
    edges = edges_of_contacts(fields.ax, fields.ay, fields.m, fields.d, mu_lo, frictionless)
    eps = l1_of_edges(edges, tol)[1]
    angle = jnp.deg2rad(jnp.asarray(angle_deg, jnp.float32))
    return eps - friction_reach(fields, mu_lo, angle, jnp.asarray(slide_mm, jnp.float32), rho)


def friction_margin(boundary: Boundary, indices, mu, angle_deg=0.0, slide_mm=0.0, dmu=0.0,
                    tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """The robust margin eps_1(max(mu - dmu, 0)) - max_i eta_i (module docstring): a lower
    bound on the L1 quality of every grasp within the tolerances; > 0 proves that the grasp
    stays in force closure when every normal turns by up to ``angle_deg``, every contact
    slides by up to ``slide_mm`` along the boundary (its normal turning as the boundary does)
    and the friction coefficient is any mu' >= mu - dmu.

    Args:
      boundary: one ``Boundary`` (vmap over a batch).
      indices: integer array (..., k), k >= 1 (modulo ``boundary.count``).
      mu: the planned friction coefficient (>= 0).
      angle_deg: normal-direction error (degrees, >= 0); slide_mm: position error (mm, in
        [0, 1]: ``Boundary.turn_rate`` bounds the normal's turn within 1 mm, as
        ``GAConfig``'s slide tolerance); dmu: friction-coefficient error (>= 0).
      tol: the closure threshold.

    Returns:
      float32 array (...), unit-free wrench units; -max eta when not in closure at mu_lo.

    Raises:
      ValueError: a concrete negative or non-finite mu, dmu or angle, or a slide outside [0, 1] mm.

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> q = jnp.array([1, 5])
    >>> [bool(friction_margin(sq, q, 0.5, a, 0.0, dm) > 0) for a, dm in ((5.0, 0.0), (20.0, 0.0), (0.0, 0.5))]
    [True, False, False]
    """
    check_boundary("friction_margin", boundary, (2,), hint="vmap the kernel over a batch")
    check_contact_indices("friction_margin", indices)
    return _margin("friction_margin", gather_fields(boundary, indices, turn=True), mu, angle_deg, slide_mm, dmu,
                   boundary.rho, tol, most_slide=TURN_REACH_MM)


def friction_margin_of_points(points, normals, mu, centroid, rho, angle_deg=0.0, slide_mm=0.0, dmu=0.0,
                              tol: float = FRICTION_CLOSURE_TOL) -> jax.Array:
    """``friction_margin`` of raw contacts: points and inward unit normals (..., k, 2) (mm),
    centroid (2,) and rho (mm). A contact may move by up to ``slide_mm`` in any direction
    and its normal turn by up to ``angle_deg`` (no boundary: no turning with the slide).

    Returns:
      float32 array (...).

    >>> p, a = [[0.0, -1.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, -1.0]]  # a pinch across a 2 mm part
    >>> bool(friction_margin_of_points(p, a, 0.5, [0.0, 0.0], 1.0, 5.0) > 0)
    True
    """
    check_points("friction_margin_of_points", points, normals)
    return _margin("friction_margin_of_points", array_fields(points, normals, centroid, rho), mu, angle_deg,
                   slide_mm, dmu, jnp.asarray(rho, jnp.float32), tol)
