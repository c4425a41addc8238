"""The frictional grasp problem of ``exhaustive`` and ``ga``: k in {2, 3, 4} contacts with
Coulomb friction mu > 0 on one padded ``Boundary``.

A grasp is k point indices i_1 < .. < i_k below ``boundary.count``; it is *feasible* when
every contact is graspable (``Boundary.graspable``), every two contacts are at least
``min_separation_mm`` apart (squared distance >= min_separation_mm^2, as
``objective.terms_of_contacts``' u1 tests it for the GA) and the grasp is in force closure
(``quality.force_closure``); with robust tolerances (a problem's ``normal_tolerance_deg``
and ``slide_tolerance_mm``) in *robust* force closure: ``margin.friction_margin`` > 0, i.e.
eps_1 above the largest wrench reach of its contacts (``PointTable.reach``), so that it
stays closed when every normal turns and every contact slides within them. Its value is
the Ferrari-Canny L1 quality eps_1 (``quality.ferrari_canny_l1``); a feasible grasp has
eps_1 > FRICTION_CLOSURE_TOL.

This module holds the argument checks both solvers share and the per-point tables they
read (the points' contact fields, which points may be contacts, the separation table).
"""
from __future__ import annotations

import itertools

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import Boundary
from ..checks import check_boundary
from ..problem import GraspProblem
from .margin import friction_reach
from .wrenches import gather_fields

#: The numbers of fingers the frictional solvers take (four frictionless fingers are the
#: paper's GA's and ``exhaustive``'s).
FINGERS = (2, 3, 4)


class FrictionArguments(NamedTuple):
    """A frictional problem's checked values (host floats)."""

    k: int
    mu: float
    min_separation_mm: float
    normal_tolerance_deg: float = 0.0
    slide_tolerance_mm: float = 0.0

    @property
    def robust(self) -> bool:
        """Whether feasibility asks robust force closure (a tolerance is set)."""
        return self.normal_tolerance_deg > 0 or self.slide_tolerance_mm > 0


def traced_tolerances(problem) -> tuple | None:
    """A problem's (or ``FrictionArguments``') tolerances as the solvers' programs take them:
    (normal_tolerance_deg, slide_tolerance_mm) float32 for a robust problem, else None
    (exact closure: a program of its own)."""
    if not problem.robust:
        return None
    return np.float32(problem.normal_tolerance_deg), np.float32(problem.slide_tolerance_mm)


def check_problem(where: str, boundary: Boundary, k, mu, min_separation_mm) -> tuple[int, float, float]:
    """Validate a frictional problem on the host; return (k, mu, min_separation_mm).

    Raises:
      TypeError: ``boundary`` is not one ``Boundary``.
      ValueError: k not in {2, 3, 4}; mu not a finite number > 0; a negative or non-finite
        separation; fewer than k graspable points (the message says how many there are).
    """
    check_boundary(where, boundary, (2,), hint="call it once per frame")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or int(k) not in FINGERS:
        raise ValueError(f"{where}: k must be 2, 3 or 4 fingers (the frictionless four-finger problem is "
                         f"jaxgrasp.exhaustive / jaxgrasp.solve), got {k!r}")
    try:
        mu_f = float(mu)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: mu must be a finite number > 0, got {mu!r}") from None
    if not math.isfinite(mu_f) or mu_f <= 0:
        raise ValueError(f"{where}: mu must be a finite number > 0 (with mu = 0 two or three point contacts "
                         f"never reach force closure in the plane, and four are the frictionless problem of "
                         f"jaxgrasp.exhaustive / jaxgrasp.solve), got {mu!r}")
    try:
        sep = float(min_separation_mm)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: min_separation_mm must be a finite number >= 0, "
                         f"got {min_separation_mm!r}") from None
    if not math.isfinite(sep) or sep < 0:
        raise ValueError(f"{where}: min_separation_mm must be a finite number >= 0, got {min_separation_mm!r}")
    count = int(np.asarray(boundary.count))
    graspable = int(np.sum(np.asarray(boundary.graspable)[:count]))
    if graspable < int(k):
        raise ValueError(f"{where}: the boundary has {graspable} graspable point(s) of {count}, fewer than the "
                         f"k = {int(k)} contacts of a grasp")
    return int(k), mu_f, sep


def problem_arguments(where: str, boundary: Boundary, k, mu, min_separation_mm) -> FrictionArguments:
    """``check_problem`` of a ``GraspProblem`` given as ``k`` (mu, the separation and the
    robust tolerances then the problem's) or of (k, mu, separation; unset: 0; no tolerance).

    Raises:
      TypeError: a problem beside mu or a separation.
      ValueError: as ``check_problem``; a problem of four fingers.
    """
    if isinstance(k, GraspProblem):
        both = [name for name, v in (("mu", mu), ("min_separation_mm", min_separation_mm)) if v is not None]
        if both:
            raise TypeError(f"{where}: {', '.join(both)} given beside a GraspProblem: set it in the problem "
                            f"(friction=, min_separation_mm=)")
        k.require(where, FINGERS, True)
        return FrictionArguments(*check_problem(where, boundary, k.fingers, k.friction, k.min_separation_mm),
                                 float(k.normal_tolerance_deg), float(k.slide_tolerance_mm))
    return FrictionArguments(*check_problem(where, boundary, k, mu,
                                            0.0 if min_separation_mm is None else min_separation_mm))


class PointTable(NamedTuple):
    """Per-point arrays (bucket,) of one boundary, the contact fields of
    ``wrenches.gather_fields`` (so every eps computed from them is the kernels' own), with
    ``ok``: the point is real (< count) and graspable, and ``reach``: for a robust problem,
    how far the point's edge wrenches may move under the tolerances (``margin.friction_reach``
    of the one contact; a grasp is robust when its eps_1 exceeds its contacts' largest), else
    None (exact closure: a static choice)."""

    ax: jax.Array
    ay: jax.Array
    m: jax.Array
    d: jax.Array
    ok: jax.Array
    reach: jax.Array | None = None


def point_table(boundary: Boundary, mu=None, tolerances=None) -> PointTable:
    """The ``PointTable`` of every slot of the bucket (padded slots: ``ok`` False); with
    ``tolerances`` (normal_tolerance_deg, slide_tolerance_mm), traced, the points' ``reach``
    under friction ``mu``."""
    bucket = boundary.points.shape[-2]
    f = gather_fields(boundary, jnp.arange(bucket, dtype=jnp.int32)[:, None], turn=tolerances is not None)
    ok = (jnp.arange(bucket) < boundary.count) & boundary.graspable
    reach = None
    if tolerances is not None:
        angle_deg, slide_mm = tolerances
        reach = friction_reach(f, mu, jnp.deg2rad(jnp.asarray(angle_deg, jnp.float32)),
                               jnp.asarray(slide_mm, jnp.float32), boundary.rho)
    return PointTable(f.ax[0], f.ay[0], f.m[0], f.d[0], ok, reach)


def separated(boundary: Boundary, min_separation_mm) -> jax.Array:
    """(bucket, bucket) bool: points i and j are at least ``min_separation_mm`` apart
    (squared distances against the squared separation, as the GA's u1)."""
    p = boundary.points
    d2 = jnp.square(p[:, None, 0] - p[None, :, 0]) + jnp.square(p[:, None, 1] - p[None, :, 1])
    return d2 >= jnp.square(jnp.asarray(min_separation_mm, p.dtype))


def travel_table(points, reference, weight) -> jax.Array:
    """(bucket, k): ``weight`` x the distance (mm) from each point (bucket, 2) to each
    finger of the reference grasp (k, 2): the per-contact terms of ``matched_cost``."""
    d = points[:, None, :] - reference[None, :, :]
    return weight * jnp.sqrt(jnp.square(d[..., 0]) + jnp.square(d[..., 1]))


def matched_cost(cols) -> jax.Array:
    """The smallest total over the k! assignments of contacts to reference fingers:
    min over permutations p of sum_c cols[c][p[c]], ``cols[c][j]`` the (weighted) travel of
    contact c to finger j (arrays of one shape), summed in the order the contacts come (the
    GA's sorted genome, or a completion box's held finger first: for three or four fingers
    the two may round one grasp's cost an ulp apart, as they do its eps_1)."""
    k = len(cols)
    best = None
    for perm in itertools.permutations(range(k)):
        total = cols[0][perm[0]]
        for c in range(1, k):
            total = total + cols[c][perm[c]]
        best = total if best is None else jnp.minimum(best, total)
    return best
