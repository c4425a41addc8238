"""Continuous refinement of a grasp with optax: the four contacts slide along the boundary.

The GA picks four of the boundary's points; the object's outline runs between them. With
the sub-pixel boundary model the points are about a pixel apart on a smooth curve, so the
polyline through them, its normals (and turn rates) interpolated linearly, is a continuous
model of the outline. :func:`refine` moves the four contacts as continuous positions along
it (in units of points, about arc length / spacing) to maximise a smooth surrogate of the
config's objective, and keeps the grasp feasible with log barriers:

* the paper's objective with the grasp's sign pattern held: value = sum_i s_i m_i /
  (N_cw - N_ccw + 0.01), s_i the sign of m_i at the start (the exact value while no moment
  changes sign); the epsilon objective: a soft minimum of the four face distances;
* barriers on every moment's sign (s_i m_i > 0), on robust closure (every face's distance
  from the origin beyond the largest wrench perturbation of the tolerance,
  ``closure.robust_of_contacts``) and on the separation of every pair of contacts.

An optax optimizer (Adam by default) runs ``steps`` steps in one ``lax.scan``; every step's
grasp is checked with the exact robust test (the feasibility every solver shares: a contact
on a segment next to a point that may not be a contact, ``Boundary.graspable``, fails it),
and the best feasible one is kept. The result
replaces the start only where it is feasible and better (``improved``); otherwise the start
is returned unchanged. Everything is jit- and vmap-safe over frames.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from .boundary import Boundary
from .checks import check_boundary, check_config, check_indices, check_type
from .closure import (FORM_CLOSURE_TOL, accessibility_of_arcs, cofactors_of_contacts, contact_reach,
                      epsilon_of_contacts, face_areas_sq, margin_of_contacts)
from .contacts import Contacts
from .ga.batch import SolveResult
from .ga.config import GAConfig, GAParams, GAStructure
from .ga.fitness import tolerance_of
from .objective import CONTACT_PAIRS, PAPER_EPS, penalized, terms_of_contacts
from .problem import GraspProblem

__all__ = ["RefineConfig", "RefineResult", "contacts_at", "refine", "refine_results", "refine_frames"]


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """How :func:`refine` moves the contacts.

    Attributes:
      steps: optimizer steps (one ``lax.scan``).
      learning_rate: Adam's step size, in points along the boundary (about mm a step).
      barrier: the weight of the log barriers against the objective (relative to the
        starting value).
      softmin: the temperature of the epsilon objective's soft minimum (unit-free wrenches).
    """

    steps: int = 100
    learning_rate: float = 0.05
    barrier: float = 1e-3
    softmin: float = 100.0

    def __post_init__(self):
        if not isinstance(self.steps, int) or isinstance(self.steps, bool) or self.steps < 1:
            raise ValueError(f"steps must be a positive integer, got {self.steps!r}")
        for name in ("learning_rate", "barrier", "softmin"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not v > 0:
                raise ValueError(f"{name} must be > 0, got {v!r}")


class RefineResult(NamedTuple):
    """The refined grasp (a batch carries a leading axis).

    Fields:
      position: (4,) continuous positions along the boundary (point units).
      indices: (4,) the nearest boundary points.
      points: (4, 2) mm.
      normals: (4, 2) inward unit normals.
      value: the objective's value (the paper's or epsilon, as the config maximises).
      robust_margin: epsilon minus the largest wrench perturbation of the tolerance.
      improved: whether the refined grasp is feasible and better than the start (else the
        fields are the start's).
    """

    position: jax.Array
    indices: jax.Array
    points: jax.Array
    normals: jax.Array
    value: jax.Array
    robust_margin: jax.Array
    improved: jax.Array


def contacts_at(boundary: Boundary, position) -> Contacts:
    """Contacts at continuous positions (..., 4) along the boundary's polyline: points,
    normals (renormalised) interpolated between the two neighbouring points, the turn rate
    the larger of theirs (a point's own on it); moments from the interpolated point and
    normal. A position between two points may be a contact only if both may
    (``Boundary.graspable``; a point's own on it), so that no refined contact leaves the
    graspable part of the boundary."""
    n = boundary.count
    u = jnp.mod(position, n.astype(position.dtype))
    i = jnp.floor(u).astype(jnp.int32)
    j = jnp.where(i + 1 >= n, 0, i + 1)
    t = (u - i)[..., None]
    p = (1 - t) * boundary.points[i] + t * boundary.points[j]
    a = (1 - t) * boundary.normals[i] + t * boundary.normals[j]
    a = a / jnp.linalg.norm(a, axis=-1, keepdims=True)
    d = p - boundary.centroid
    m = d[..., 0] * a[..., 1] - d[..., 1] * a[..., 0]
    between = t[..., 0] > 0
    turn = jnp.where(between, jnp.maximum(boundary.turn_rate[i], boundary.turn_rate[j]), boundary.turn_rate[i])
    graspable = boundary.graspable[i] & (boundary.graspable[j] | ~between)
    field = lambda x: tuple(x[..., k] for k in range(4))  # noqa: E731
    # index: the nearest point, so that u1's "distinct" compares contacts, not indices
    near = jnp.where(t[..., 0] < 0.5, i, j)
    return Contacts(field(p[..., 0]), field(p[..., 1]), field(a[..., 0]), field(a[..., 1]), field(m), field(near),
                    field(turn), graspable=field(graspable))


def _surrogate(con: Contacts, rho, signs, denom, params: GAParams, structure: GAStructure, config: RefineConfig,
               scale):
    """The smooth objective to maximise (scaled by the start's value) with its barriers."""
    cof = cofactors_of_contacts(con, rho)
    faces = face_areas_sq(con, rho)
    if structure.objective == "paper":
        value = sum(s * m for s, m in zip(signs, con.moment)) / denom
    else:
        dists = [jnp.abs(c) / jnp.sqrt(sq) for c, sq in zip(cof, faces)]
        value = -jax.nn.logsumexp(-config.softmin * jnp.stack(dists)) / config.softmin
    barriers = [s * m / rho for s, m in zip(signs, con.moment)]
    side = jnp.sign(cof[0])
    eta = contact_reach(con, rho, tolerance_of(params)) if structure.robust else 0.0
    barriers += [side * c / jnp.sqrt(sq) - eta for c, sq in zip(cof, faces)]
    sep2 = jnp.square(params.min_separation_mm)
    for i, j in CONTACT_PAIRS:
        d2 = jnp.square(con.px[i] - con.px[j]) + jnp.square(con.py[i] - con.py[j])
        barriers.append((d2 - sep2) / jnp.square(rho))
    barrier = sum(jnp.log(jnp.maximum(b, 1e-30)) for b in barriers)
    return value / scale + config.barrier * barrier


def _exact(con: Contacts, rho, params: GAParams, structure: GAStructure):
    """(feasible, value, robust margin) by the GA's own kernels."""
    robust = tolerance_of(params) if structure.robust else None
    terms = terms_of_contacts(con, rho, params.min_separation_mm, FORM_CLOSURE_TOL, robust=robust,
                              objective=structure.objective)
    return terms.violations == 0, terms.value, margin_of_contacts(con, rho, robust)


def refine(boundary: Boundary, indices, params: GAParams, structure: GAStructure,
           config: RefineConfig = RefineConfig()) -> RefineResult:
    """Refine one grasp by moving its contacts continuously along the boundary (optax).

    Args:
      boundary: one ``Boundary`` (its points close enough for a polyline model: the
        ``subpixel`` model's are about a pixel apart).
      indices: (4,) the grasp to start from (the GA's).
      params: the GA config's traced part (separation and robust tolerance apply).
      structure: its static part (the objective; whether feasibility is robust).
      config: the optimizer's settings.

    Returns:
      A :class:`RefineResult`: the best feasible grasp met, where it beats the start.

    >>> import jaxgrasp as jg
    >>> t = jnp.linspace(0, 2 * jnp.pi, 160, endpoint=False)
    >>> b = jg.Boundary.from_points(jnp.stack([30 * jnp.cos(t), 18 * jnp.sin(t)], 1))  # an ellipse
    >>> cfg = jg.GAConfig(normal_tolerance_deg=0.0, slide_tolerance_mm=0.0, polish="none", stall_generations=100)
    >>> r = jg.solve(b, cfg, jax.random.key(0))
    >>> out = jax.jit(refine, static_argnums=3)(b, r.indices, cfg.params(), cfg.structure())  # one program
    >>> bool(out.value >= r.value)
    True
    """
    check_boundary("refine", boundary, (2,), hint="refine_frames refines a batch")
    check_indices("refine", indices)
    check_type("refine", "params", params, GAParams, hint="GAConfig.params() gives them")
    check_type("refine", "structure", structure, GAStructure, hint="GAConfig.structure() gives it")
    check_config("refine", "config", config, RefineConfig)
    start = jnp.asarray(indices, jnp.float32)
    con0 = contacts_at(boundary, start)
    rho = boundary.rho
    feasible0, value0, margin0 = _exact(con0, rho, params, structure)
    signs = [jnp.sign(m) for m in con0.moment]
    n_cw = sum((s < 0).astype(jnp.float32) for s in signs)
    n_ccw = sum((s > 0).astype(jnp.float32) for s in signs)
    denom = n_cw - n_ccw + PAPER_EPS
    scale = jnp.maximum(jnp.abs(value0), 1e-12)
    objective = lambda u: -_surrogate(contacts_at(boundary, u), rho, signs, denom, params, structure,  # noqa: E731
                                      config, scale)
    optimizer = optax.adam(config.learning_rate)

    def step(carry, _):
        u, state, best_u, best_value = carry
        grad = jax.grad(objective)(u)
        grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
        updates, state = optimizer.update(grad, state, u)
        u = optax.apply_updates(u, updates)
        feasible, value, _ = _exact(contacts_at(boundary, u), rho, params, structure)
        better = feasible & (value > best_value)
        return (u, state, jnp.where(better, u, best_u), jnp.where(better, value, best_value)), None

    init = (start, optimizer.init(start), start, jnp.where(feasible0, value0, -jnp.inf))
    (_, _, best_u, best_value), _ = jax.lax.scan(step, init, None, length=config.steps)
    improved = feasible0 & (best_value > value0)
    u = jnp.where(improved, best_u, start)
    con = contacts_at(boundary, u)
    _, value, margin = _exact(con, rho, params, structure)
    return RefineResult(
        position=jnp.mod(u, boundary.count.astype(u.dtype)),
        indices=jnp.where(improved, jnp.stack(con.index), jnp.asarray(indices, jnp.int32)),
        points=con.points(), normals=con.normals(), value=value, robust_margin=margin, improved=improved)


def refine_results(boundaries: Boundary, results, params: GAParams, structure: GAStructure,
                   config: RefineConfig = RefineConfig()):
    """``refine`` of every frame's grasp (leading axis F), as ``SolveResult`` fields: where
    the refined grasp is better its fields replace the GA's (``refined`` True), every field
    then computed by the GA's kernels on the refined contacts; elsewhere the GA's result
    is kept bit for bit.

    Args:
      boundaries: a batched ``Boundary`` (F frames).
      results: their ``SolveResult``.
      params: ``GAParams`` with per-frame or scalar fields.
      structure: the GA's static part.
      config: the optimizer's settings.

    Returns:
      The ``SolveResult``, refined where that helps.
    """
    n = boundaries.points.shape[0]
    per_frame = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (n,)), params)

    def one(b, idx, p):
        out = refine(b, idx, p, structure, config)
        con = contacts_at(b, out.position)
        robust = tolerance_of(p) if structure.robust else None
        terms = terms_of_contacts(con, b.rho, p.min_separation_mm, FORM_CLOSURE_TOL, robust=robust,
                                  objective=structure.objective)
        near = out.indices
        arcs = b.freedom_start[near], b.freedom_width[near]
        return out, terms, epsilon_of_contacts(con, b.rho), accessibility_of_arcs(*arcs)

    out, terms, eps, access = jax.vmap(one)(boundaries, results.indices, per_frame)
    better = out.improved

    def pick(new, old):
        return jnp.where(better.reshape(better.shape + (1,) * (jnp.ndim(old) - 1)), new, old)

    return results._replace(
        indices=pick(out.indices, results.indices), points=pick(out.points, results.points),
        normals=pick(out.normals, results.normals), objective=pick(penalized(terms), results.objective),
        value=pick(terms.value, results.value), violations=pick(terms.violations, results.violations),
        feasible=pick(terms.violations == 0, results.feasible),
        epsilon=pick(eps, results.epsilon), robust_margin=pick(out.robust_margin, results.robust_margin),
        form_closure=pick(terms.form_closure, results.form_closure),
        accessibility_closure=pick(access, results.accessibility_closure), refined=better)


_refine_jit = jax.jit(refine_results, static_argnames=("structure", "config"))


def refine_frames(boundaries: Boundary, results, ga: GAConfig, config: RefineConfig = RefineConfig(), *,
                  params: GAParams | None = None, problem: GraspProblem | None = None):
    """Refine a batch's results (``solve_batch``'s) in one compiled program.

    Args:
      boundaries: the batch's ``Boundary`` (leading axis F).
      results: its ``SolveResult``.
      ga: the config the batch was solved with (its objective, separation and tolerance).
      config: the optimizer's settings.
      params: per-frame ``GAParams`` when the batch had them.
      problem: the ``GraspProblem`` the batch was solved for, when it was given to the
        solver (it replaces ``ga``'s objective, separation and tolerances).

    Returns:
      The ``SolveResult``, refined where that helps (``refined``).
    """
    check_boundary("refine_frames", boundaries, (3,), name="boundaries", hint="refine refines one grasp")
    check_type("refine_frames", "results", results, SolveResult, hint="solve_batch's answer for these boundaries")
    check_config("refine_frames", "ga", ga, GAConfig)
    if problem is not None:
        if params is not None:
            raise ValueError("refine_frames: give problem= or params=, not both: params holds the separation and "
                             "tolerances; build it from ga.with_problem(problem).params()")
        ga = ga.with_problem(problem, "refine_frames")
    check_config("refine_frames", "config", config, RefineConfig)
    if params is not None:
        check_type("refine_frames", "params", params, GAParams)
    return _refine_jit(boundaries, results, ga.params() if params is None else params, ga.structure(), config)
