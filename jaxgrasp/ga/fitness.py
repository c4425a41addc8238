"""The population fitness: every genome of a generation scored by the paper's objective.

``evaluate`` decodes genomes into grasps, gathers their contacts and scores them with the
project's one objective kernel (``objective.terms_of_contacts``: the paper's value or
epsilon, with the exact or the robust closure test); the GA ranks by the float32
``objective.fitness`` of the terms, whose order is the exact lexicographic order (fewer
violated constraints, then the larger value). Beyond the paper, a tracked frame
may subtract the fingers' travel from the previous grasp (``travel_weight``).
"""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp

from ..closure import FORM_CLOSURE_TOL, Tolerance, point_reach
from ..contacts import FrameLike, gather_contacts
from ..objective import ObjectiveTerms, fitness, terms_of_contacts
from .config import GAParams, GAStructure
from .operators import decode

#: The finger assignments of k = 2, 3, 4 fingers (matched_travel tries every one).
_PERMUTATIONS = {k: tuple(itertools.permutations(range(k))) for k in (2, 3, 4)}


def evaluate(boundary: FrameLike, genomes, params: GAParams, structure: GAStructure, table=None, reference=None,
             *, in_range: bool = False) -> tuple[ObjectiveTerms, jax.Array]:
    """Objective terms and fitness of genomes on one boundary.

    Args:
      boundary: one ``Boundary``, or its ``BoundaryScalars`` with a shared ``table``.
      genomes: (..., 4) positions or (..., bucket) bits.
      params: ``GAParams`` (min separation, travel weight, robust tolerance).
      structure: the encoding, the objective, whether feasibility is robust and whether the
        frames may hold points that are not graspable (``masked``: u5 is gathered).
      table: optional contact table (``contacts.gather_contacts``; with ``structure.robust``
        a column table needs the reach column: ``reach_of``).
      reference: optional (4, 2) points of the previous frame's grasp: a feasible genome's
        fitness is then its value minus ``params.travel_weight`` times its matched finger
        travel (mm).
      in_range: every decoded index is in [0, count) (true of the GA's genomes: they are
        drawn, mutated and seeded in range), so no modulo is taken.

    Returns:
      (``ObjectiveTerms`` (...), fitness (...)).
    """
    idx, bad_bits = decode(genomes, structure)
    con = gather_contacts(boundary, idx, table, in_range=in_range, turn=structure.robust, graspable=structure.masked)
    terms = terms_of_contacts(con, boundary.rho, params.min_separation_mm, FORM_CLOSURE_TOL,
                              robust=tolerance_of(params) if structure.robust else None,
                              objective=structure.objective)
    terms = terms._replace(violations=terms.violations + bad_bits.astype(jnp.int32))
    values = fitness(terms)
    if reference is not None:
        _, total = matched_travel(con.points(), reference)
        values = jnp.where(terms.violations == 0, values - params.travel_weight * total, values)
    return terms, values


def tolerance_of(params: GAParams) -> Tolerance:
    """The robust closure tolerance of a config's traced params."""
    return Tolerance(params.normal_tolerance, params.slide_tolerance_mm)


def reach_of(boundaries, params: GAParams, structure: GAStructure):
    """Every point's reach (``closure.point_reach``) for a robust config's column table
    (``contacts.contact_columns``), else None."""
    return point_reach(boundaries, tolerance_of(params)) if structure.robust else None


def matched_travel(points, reference):
    """Finger travel from ``reference`` (k, 2) to ``points`` (..., k, 2), k = 2, 3 or 4,
    the fingers matched to minimise the total (the best of the k! assignments).

    Returns:
      (per-finger travel (..., k) in the order of ``points``, total (...)).

    >>> p = jnp.array([[0.0, 0], [1, 0], [2, 0], [3, 0]])
    >>> [float(x) for x in matched_travel(p[::-1] + jnp.array([0.0, 1.0]), p)[0]]
    [1.0, 1.0, 1.0, 1.0]
    """
    k = points.shape[-2]
    d = jnp.linalg.norm(points[..., :, None, :] - reference[..., None, :, :], axis=-1)  # (..., k, k)
    totals = jnp.stack([sum(d[..., i, p[i]] for i in range(k)) for p in _PERMUTATIONS[k]], -1)
    best = jnp.argmin(totals, axis=-1)
    perm = jnp.asarray(_PERMUTATIONS[k], jnp.int32)[best]  # (..., k)
    per_finger = jnp.take_along_axis(d, perm[..., :, None], axis=-1)[..., 0]
    return per_finger, jnp.min(totals, axis=-1)
