"""The paper's objective (eq. 2) with its constraints, and other objectives.

    f = (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01) + sum_i u_i v_i,   v_i = -1e20

with M_cw, M_ccw the summed clockwise / counter-clockwise contact moments
m_i = (p_i - c) x a_i (mm), N_cw = #(m_i < 0), N_ccw = #(m_i > 0), and

    u1 = 1 unless there are exactly four distinct contacts (indices distinct modulo N
         and, beyond the paper, at least ``min_separation_mm`` apart),
    u2 = 1 if the contacts' polygon has zero area (all four collinear; the convex hull
         is used so that the order of the indices does not matter),
    u3 = 1 unless both clockwise and counter-clockwise moments exist,
    u4 = 1 unless the grasp is in form closure (the exact test of closure.py),

and, beyond the paper, u5 = 1 if a contact lies on a point that may not be a contact
(``Boundary.graspable`` False: e.g. the frame's edge cutting the object off).

Float32 cannot hold f + k * -1e20 apart from -1e20 * k, so the objective is kept as two
exact parts: the number of violated constraints and the feasible value. Feasible grasps
carry no penalty, so their order is exact; :func:`paper_objective` returns the paper's
single number, and :func:`paper_terms` both parts for ranking (fewer violations first,
then the larger value).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .boundary import Boundary
from .checks import check_kernel
from .closure import (FORM_CLOSURE_TOL, Tolerance, closure_of_cofactors, cofactors_of_contacts, epsilon_of_contacts,
                      robust_of_contacts)
from .contacts import Contacts, gather_contacts
from .ga.config import OBJECTIVES  # the one list (config files read it without JAX)

PAPER_EPS = 0.01
PAPER_PENALTY = -1e20
#: How much of a violation a grasp's ``near_robust`` (at most 0.5) takes off its penalty:
#: at most 0.45, so every infeasible fitness stays below ``is_feasible_fitness``'s line.
NEAR_ROBUST_WEIGHT = 0.9
#: Relative tolerance of the zero-area (collinear contacts) test.
COLLINEAR_RTOL = 1e-6


class ObjectiveTerms(NamedTuple):
    """Both exact parts of the paper's objective, each of shape (...)."""

    value: jax.Array  # (|M_cw| + |M_ccw|) / (N_cw - N_ccw + eps)
    violations: jax.Array  # int32, u1 + u2 + u3 + u4 + u5
    form_closure: jax.Array  # bool, u4 == 0
    # with a robust tolerance: r / (1 + r) in [0, 0.5] for a grasp in exact form closure
    # that fails the robust test (r: ``robust_of_contacts``' margin ratio), else 0; the
    # GA's fitness ranks such grasps by it. None without a tolerance.
    near_robust: jax.Array | None = None


#: The six pairs and the four triples of a grasp's contacts.
CONTACT_PAIRS = tuple((i, j) for i in range(4) for j in range(i + 1, 4))
CONTACT_TRIPLES = ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))


def moment_counts(con: Contacts):
    """(N_cw, N_ccw): how many contact moments are clockwise (m_i < 0) and counter-clockwise
    (m_i > 0), in the moments' dtype."""
    m = con.moment
    dtype = m[0].dtype
    return sum((mi < 0).astype(dtype) for mi in m), sum((mi > 0).astype(dtype) for mi in m)


def paper_value(con: Contacts, rho, tol: float = FORM_CLOSURE_TOL, cof=None) -> jax.Array:
    """Eq. 2's feasible value (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01) of gathered
    contacts, mm (``rho``, ``tol`` and ``cof`` unused: the signature of ``OBJECTIVE_VALUES``)."""
    n_cw, n_ccw = moment_counts(con)
    total = sum(jnp.abs(mi) for mi in con.moment)  # |M_cw| + |M_ccw| (zero moments add nothing)
    return total / (n_cw - n_ccw + PAPER_EPS)


def epsilon_value(con: Contacts, rho, tol: float = FORM_CLOSURE_TOL, cof=None) -> jax.Array:
    """The Ferrari-Canny quality of gathered contacts as an objective's value (unit-free;
    ``closure.epsilon_of_contacts``, which also gives a result's ``epsilon``)."""
    return epsilon_of_contacts(con, rho, tol, cof)


#: The feasible value of each objective (``GAConfig.objective``): f(contacts, rho, tol,
#: cofactors). Every result's ``value`` and ``objective`` are the configured one's.
OBJECTIVE_VALUES = {"paper": paper_value, "epsilon": epsilon_value}


def objective_value(objective: str):
    """The value function of an objective name (``OBJECTIVE_VALUES``), chosen once.

    Raises:
      ValueError: an unknown objective (the message lists the known ones).
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
    return OBJECTIVE_VALUES[objective]


def terms_of_contacts(con: Contacts, rho, min_separation_mm=0.0, tol: float = FORM_CLOSURE_TOL, *,
                      robust: Tolerance | None = None, objective: str = "paper") -> ObjectiveTerms:
    """An objective as exact terms, on gathered contacts: the kernel every objective of the
    project evaluates (``paper_terms``, the GA, the polish, ``exhaustive``).

    Args:
      con: ``Contacts`` (``contacts.gather_contacts``); their ``index`` fields must be
        modulo count (u1 compares them), and with ``robust`` they carry ``turn_rate``;
        their ``graspable`` (None: every contact may be one) gives u5.
      rho: the boundary's torque arm (``Boundary.rho``).
      min_separation_mm: the smallest allowed distance between two contacts (u1).
      tol: the form-closure threshold (u4).
      robust: a ``closure.Tolerance``: u4 = 1 unless the grasp is in form closure under
        every perturbation of the tolerance (``closure.robust_of_contacts``). None: the
        exact test alone (the paper).
      objective: the feasible value: ``"paper"`` (eq. 2's value) or ``"epsilon"`` (the
        Ferrari-Canny quality, what grasp libraries rank by); the constraints are the same.

    Returns:
      ``ObjectiveTerms`` of arrays (...): ``form_closure`` is the exact test, the
      violations count u4 by ``robust``.

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> t = terms_of_contacts(gather_contacts(sq, jnp.array([0, 2, 4, 6])), sq.rho)  # the corners
    >>> float(t.value), int(t.violations), bool(t.form_closure)
    (0.0, 2, False)
    """
    value_of = objective_value(objective)  # chosen once, at trace time
    dtype = con.moment[0].dtype
    n_cw, n_ccw = moment_counts(con)
    cof = cofactors_of_contacts(con, rho)
    value = value_of(con, rho, tol, cof)

    min_sep2 = jnp.square(jnp.asarray(min_separation_mm, dtype))
    distinct = None
    max_d2 = None
    for i, j in CONTACT_PAIRS:
        d2 = jnp.square(con.px[i] - con.px[j]) + jnp.square(con.py[i] - con.py[j])
        ok = (con.index[i] != con.index[j]) & (d2 >= min_sep2)
        distinct = ok if distinct is None else distinct & ok
        max_d2 = d2 if max_d2 is None else jnp.maximum(max_d2, d2)
    u1 = ~distinct

    collinear = None
    for i, j, k in CONTACT_TRIPLES:
        cross = (con.px[j] - con.px[i]) * (con.py[k] - con.py[i]) - (con.py[j] - con.py[i]) * (
            con.px[k] - con.px[i]
        )
        flat = jnp.abs(cross) <= COLLINEAR_RTOL * max_d2
        collinear = flat if collinear is None else collinear & flat
    u2 = collinear
    u3 = (n_cw == 0) | (n_ccw == 0)
    closed = closure_of_cofactors(cof, tol)
    near = None
    if robust is None:
        u4 = ~closed
    else:
        test = robust_of_contacts(con, rho, robust, cof, tol)
        u4 = ~test.robust
        near = jnp.where(closed & ~test.robust, test.ratio / (1.0 + test.ratio), 0.0)
    violations = u1.astype(jnp.int32) + u2.astype(jnp.int32) + u3.astype(jnp.int32) + u4.astype(jnp.int32)
    if con.graspable is not None:  # u5: a contact on a point that is not the object's boundary
        g = con.graspable
        violations = violations + (~((g[0] & g[1]) & (g[2] & g[3]))).astype(jnp.int32)
    return ObjectiveTerms(value, violations, closed, near)


def paper_terms(
    boundary: Boundary, indices, *, min_separation_mm=0.0, tol: float = FORM_CLOSURE_TOL,
    robust: Tolerance | None = None, objective: str = "paper",
) -> ObjectiveTerms:
    """The paper's objective as (value, number of violated constraints, form closure).

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).
      min_separation_mm: the smallest allowed distance between two contacts (0 in the
        paper); may be a traced value.
      tol: the form-closure threshold.
      robust: a ``closure.Tolerance`` the grasp must stay in form closure under (u4), or
        None (the paper's exact test).
      objective: ``"paper"`` or ``"epsilon"`` (the feasible value, ``terms_of_contacts``).

    Returns:
      ``ObjectiveTerms`` of arrays (...).
    """
    check_kernel("paper_terms", boundary, indices)
    con = gather_contacts(boundary, indices, turn=robust is not None)
    return terms_of_contacts(con, boundary.rho, min_separation_mm, tol, robust=robust, objective=objective)


def paper_objective(
    boundary: Boundary, indices, *, min_separation_mm=0.0, tol: float = FORM_CLOSURE_TOL
) -> jax.Array:
    """The paper's eq. 2, maximized: value + (u1 + u2 + u3 + u4 + u5) * -1e20.

    Feasible grasps (all u_i = 0) return the value exactly; the order of infeasible
    grasps among themselves is lost in float32, as it is in the paper's float64.

    Args:
      boundary: one ``Boundary``.
      indices: integer array (..., 4).
      min_separation_mm: the smallest distance between two contacts (0 in the paper).
      tol: the form-closure threshold.

    Returns:
      float32 array (...).

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> float(paper_objective(sq, jnp.array([1, 3, 5, 7])))  # no moments, no closure: 2 x -1e20
    -2.0000000400817547e+20
    """
    check_kernel("paper_objective", boundary, indices)
    t = paper_terms(boundary, indices, min_separation_mm=min_separation_mm, tol=tol)
    return penalized(t)


def penalized(terms: ObjectiveTerms) -> jax.Array:
    """The paper's single number from exact terms: value + violations * -1e20."""
    return jnp.where(terms.violations == 0, terms.value, terms.value + terms.violations * PAPER_PENALTY)


def fitness(terms: ObjectiveTerms) -> jax.Array:
    """The GA's fitness: a float32 whose order is the exact lexicographic order (fewer
    violations, then the larger value): a feasible grasp's value, else -1e20 times its
    number of violations (below every feasible grasp). With a robust tolerance, a grasp in
    exact form closure short of the margin counts ``NEAR_ROBUST_WEIGHT * near_robust`` of a
    violation less, so the GA climbs towards robust closure instead of searching a flat
    penalty (the order by the number of violations is kept: that part stays below 0.45).

    >>> t = ObjectiveTerms(jnp.array([6500.0, 6500.0, 10.0]), jnp.array([0, 2, 1]), jnp.array([True, False, False]))
    >>> fitness(t).tolist()
    [6500.0, -2.0000000400817547e+20, -1.0000000200408773e+20]
    """
    if terms.near_robust is None:
        return jnp.where(terms.violations == 0, terms.value, PAPER_PENALTY * terms.violations)
    short = terms.violations - NEAR_ROBUST_WEIGHT * terms.near_robust
    return jnp.where(terms.violations == 0, terms.value, PAPER_PENALTY * short)


def is_feasible_fitness(values) -> jax.Array:
    """Which fitness values (``fitness``) belong to feasible grasps: infeasible ones are at
    most one penalty, -1e20; feasible ones are values far above it."""
    return values > 0.5 * PAPER_PENALTY
