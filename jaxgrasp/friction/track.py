"""Frame-to-frame planning of a frictional grasp of two, three or four fingers: each frame's grasp
by the frictional GA warm-started from the previous frame's (mapped onto the new boundary),
or by the proof (``friction_optimum``), with what a frame's record reads.

``plan_frame`` plans one frame; ``track_friction`` a recording's frames in order, each
warm-started from the one before (the paper's Case II with friction). With ``hold`` a
frame keeps the previous grasp, mapped onto it, while that grasp is still feasible and
within ``hold`` of the frame's best quality (``hold_or_move``): the fingers move only when
the object has deformed enough to make it worth it (with the proof, the kept grasp is
proven within that fraction of the optimum). The run of
``jaxgrasp track --fingers K --friction MU`` calls ``plan_frame`` frame by frame
(``pipeline.tracker``), one compiled program per (k, bucket) for warm and cold frames alike.

A frame's grasp is feasible when its k contacts are in force closure under mu (robust
force closure under a problem's tolerances), on graspable points and pairwise at least the
separation apart (``friction.problem``); its value is its Ferrari-Canny L1 quality.
``robust_margin`` is its ``friction_margin`` at the problem's tolerances, or, for a problem
of exact closure, at the default ones of four fingers (``problem.DEFAULT_NORMAL_TOLERANCE_DEG``
= 3 degrees, ``DEFAULT_SLIDE_TOLERANCE_MM`` = 0.5 mm, whatever the camera's scale): > 0
proves the grasp stays in force closure when every normal is off by up to that angle and
every contact by up to that distance along the boundary.
"""
from __future__ import annotations

import functools
import time
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import Boundary
from ..ga.config import STOP_MAX_GENERATIONS, STOP_PROVEN, STOP_STALL
from ..ga.fitness import matched_travel
from ..objective import PAPER_PENALTY
from ..problem import DEFAULT_NORMAL_TOLERANCE_DEG, DEFAULT_SLIDE_TOLERANCE_MM, GraspProblem
from ..regrasp import MAPPINGS, map_contacts
from .exhaustive import friction_optimum
from .ga import Feasibility, FrictionGAConfig, friction_ga, grasp_fitness
from .margin import friction_margin
from .problem import FINGERS as FRICTION_FINGERS
from .problem import point_table, traced_tolerances
from .quality import force_closure

#: The solvers of a frictional frame.
FRICTION_SOLVERS = ("ga", "exact")


class FrictionGrasp(NamedTuple):
    """One frame's frictional grasp, in the fields a record reads (``results.grasp_record``;
    host values).

    Fields:
      indices: (k,) int32 point indices, sorted; all -1 when the proof found nothing feasible.
      points: (k, 2) float32 mm (nan without a grasp); normals: (k, 2) inward unit normals.
      objective: its fitness: eps_1 when feasible (minus the travel cost of a GA with a
        ``travel_weight``), else PAPER_PENALTY x its violations.
      value, epsilon: its Ferrari-Canny L1 quality under mu (0 when not feasible).
      violations: the constraints it breaks (closure, separation, graspable points).
      form_closure: whether the k contacts are in force closure under mu (the records'
        closure field; "form" for the frictionless problem).
      accessibility_closure: None (the paper's second test is for frictionless contacts).
      generations: GA generations (0 for a proof).
      stop_reason: ``ga.STOP_STALL`` or ``STOP_MAX_GENERATIONS`` for the GA, ``STOP_PROVEN``.
      feasible: whether it is feasible.
      robust_margin: ``friction_margin`` at the problem's tolerances, or 3 degrees / 0.5 mm
        for a problem of exact closure (module docstring).
      boxes_evaluated, boxes: the proof's boxes opened and all of them (0 for the GA).
      held: the frame kept the previous grasp (``hold_or_move``) instead of the one planned.
      friction: the problem's mu (what the cones of a drawing open by: ``plot.plot_grasp``).
    """

    indices: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    objective: float
    value: float
    violations: int
    epsilon: float
    form_closure: bool
    accessibility_closure: None
    generations: int
    stop_reason: int
    feasible: bool
    robust_margin: float
    boxes_evaluated: int = 0
    boxes: int = 0
    held: bool = False
    friction: float = 0.0


def check_friction_problem(where: str, problem: GraspProblem) -> GraspProblem:
    """The problem, refused unless frictional fingers (what ``plan_frame`` solves)."""
    if not isinstance(problem, GraspProblem):
        raise TypeError(f"{where}: problem must be a GraspProblem, got {type(problem).__name__}")
    problem.require(where, FRICTION_FINGERS, frictional=True)
    return problem


def plan_frame(boundary: Boundary, problem: GraspProblem, key, *, solver: str = "ga",
               config: FrictionGAConfig = FrictionGAConfig(), warm_start=None, reference=None
               ) -> tuple[FrictionGrasp, float]:
    """One frame's frictional grasp.

    Args:
      boundary: one ``Boundary``.
      problem: two, three or four frictional fingers (``GraspProblem``).
      key: a ``jax.random.key`` (the GA's; the proof takes none).
      solver: ``"ga"`` (``friction_ga``) or ``"exact"`` (``friction_optimum``, the proven optimum).
      config: the GA's parameters.
      warm_start: (k,) point indices to start the GA from (the previous grasp, mapped), or None.
      reference: (k, 2) contact points (mm) of the previous grasp, from which the GA counts
        the fingers' travel (``FrictionGAConfig.travel_weight``), or None.

    Returns:
      (``FrictionGrasp``, the frame's wall seconds: the solver's and its grasp's closure
      and margin). A boundary with fewer than k
      graspable points gets an infeasible grasp without contacts (indices -1), not an error.

    Raises:
      ValueError: an unknown solver, a problem the frictional solvers do not solve, or
        what ``friction_ga`` / ``friction_optimum`` refuse.
    """
    check_friction_problem("plan_frame", problem)
    if solver not in FRICTION_SOLVERS:
        raise ValueError(f"plan_frame: unknown solver {solver!r}; choose one of {FRICTION_SOLVERS}")
    count = int(np.asarray(boundary.count))
    if int(np.sum(np.asarray(boundary.graspable)[:count])) < problem.fingers:  # proven: no k distinct contacts
        return grasp_of(boundary, problem, np.full(problem.fingers, -1, np.int32), False, PAPER_PENALTY, 0.0, 0,
                        STOP_PROVEN), 0.0
    t0 = time.perf_counter()
    if solver == "exact":
        proof = jax.block_until_ready(friction_optimum(boundary, problem))
        indices = np.asarray(proof.indices, np.int32)
        feasible = bool(proof.feasible)
        fitness = float(proof.epsilon) if feasible else PAPER_PENALTY
        eps = float(proof.epsilon)
        generations, stop = 0, STOP_PROVEN
        boxes = (int(proof.boxes_evaluated), int(proof.boxes))
    else:
        res = jax.block_until_ready(friction_ga(boundary, problem, key, config, warm_start=warm_start,
                                                reference=reference))
        indices = np.asarray(res.indices, np.int32)
        feasible, fitness, eps = bool(res.feasible), float(res.fitness), float(res.epsilon)
        generations = int(res.generations)
        stop = STOP_MAX_GENERATIONS if generations >= config.max_generations else STOP_STALL
        boxes = (0, 0)
    grasp = grasp_of(boundary, problem, indices, feasible, fitness, eps, generations, stop, *boxes)
    return grasp, time.perf_counter() - t0


def grasp_of(boundary: Boundary, problem: GraspProblem, indices: np.ndarray, feasible: bool, fitness: float,
             epsilon: float, generations: int, stop_reason: int, boxes_evaluated: int = 0,
             boxes: int = 0) -> FrictionGrasp:
    """The ``FrictionGrasp`` of ``indices`` on ``boundary`` with the solver's verdict
    (``feasible``, ``fitness``, ``epsilon``; its closure and margin evaluated here)."""
    k = problem.fingers
    if indices.min() < 0:  # the proof: nothing feasible on this boundary
        nan = np.full((k, 2), np.nan, np.float32)
        return FrictionGrasp(indices, nan, nan, float(fitness), 0.0, 1, 0.0, False, None, generations, stop_reason,
                             False, float("nan"), boxes_evaluated, boxes, False, float(problem.friction))
    idx = np.asarray(indices, np.int32)
    angle, slide = ((problem.normal_tolerance_deg, problem.slide_tolerance_mm) if problem.robust
                    else (DEFAULT_NORMAL_TOLERANCE_DEG, DEFAULT_SLIDE_TOLERANCE_MM))
    closed, margin = _closure_and_margin(boundary, idx, np.float32(problem.friction), np.float32(angle),
                                         np.float32(slide))
    closed, margin = bool(closed), float(margin)
    eps = float(epsilon) if feasible else 0.0
    violations = 0 if feasible else max(1, int(round(fitness / PAPER_PENALTY)))
    return FrictionGrasp(idx, np.asarray(boundary.points)[idx].astype(np.float32),
                         np.asarray(boundary.normals)[idx].astype(np.float32), float(fitness), eps, violations, eps,
                         closed, None, generations, stop_reason, feasible, margin, boxes_evaluated, boxes, False,
                         float(problem.friction))


@jax.jit
def _closure_and_margin(boundary: Boundary, indices, mu, angle_deg, slide_mm):
    """Force closure under mu and the margin at the tolerances, one program (two eager
    kernels cost a frame more than its GA)."""
    return force_closure(boundary, indices, mu), friction_margin(boundary, indices, mu, angle_deg, slide_mm)


@jax.jit
def _fitness_of(boundary: Boundary, indices, mu, min_separation_mm, tolerances):
    """(eps_1, fitness) of one grasp under the problem's feasibility (``ga.grasp_fitness``)."""
    reach = None if tolerances is None else point_table(boundary, mu, tolerances).reach
    feas = Feasibility(jnp.square(jnp.asarray(min_separation_mm, jnp.float32)), reach)
    eps, fit = grasp_fitness(boundary, indices[None], mu, feas)
    return eps[0], fit[0]


def check_hold(where: str, hold) -> float | None:
    """``hold``: None, or a fraction in [0, 1)."""
    if hold is None:
        return None
    if isinstance(hold, bool) or not isinstance(hold, (int, float)) or not 0.0 <= float(hold) < 1.0:
        raise ValueError(f"{where}: hold must be a fraction in [0, 1) of the frame's best quality, got {hold!r}")
    return float(hold)


def hold_or_move(boundary: Boundary, problem: GraspProblem, planned: FrictionGrasp, mapped, hold: float
                 ) -> FrictionGrasp:
    """The frame's grasp under the hold policy: the previous grasp mapped onto this frame
    (``mapped``, (k,) indices) when it is feasible here and its eps_1 is at least
    (1 - ``hold``) x the planned grasp's (with a travel weight, the plan of quality minus
    travel: not the frame's best quality), else the planned grasp.

    Args:
      boundary: the frame's boundary.
      problem: the frame's problem (its feasibility: closure, robust or not, separation,
        graspable points).
      planned: the frame's planned grasp (``plan_frame``).
      mapped: the previous grasp's indices on this boundary.
      hold: the fraction of the best quality the fingers may give up to stay where they are.

    Returns:
      ``planned``, or the kept grasp (``held`` True, its own quality and margin; the
      planned grasp's generations, stop reason and boxes).
    """
    idx = np.sort(np.asarray(mapped, np.int32))
    if len(set(idx.tolist())) < len(idx):
        return planned  # two fingers mapped onto one point: not a grasp
    eps, fit = _fitness_of(boundary, idx, np.float32(problem.friction), np.float32(problem.min_separation_mm),
                           traced_tolerances(problem))
    eps, fit = float(eps), float(fit)
    if not (fit > 0 and (not planned.feasible or eps >= (1.0 - hold) * planned.epsilon)):
        return planned
    kept = grasp_of(boundary, problem, idx, True, fit, eps, planned.generations, planned.stop_reason,
                    planned.boxes_evaluated, planned.boxes)
    return kept._replace(held=True)


@functools.partial(jax.jit, static_argnames="mapping")
def mapped_grasp(prev: Boundary, indices, new: Boundary, mapping: str = "position") -> jax.Array:
    """``regrasp.map_contacts`` as one program (the warm start of a frame)."""
    return map_contacts(prev, indices, new, mapping)


class FrameStep(NamedTuple):
    """One frame of a frictional track (``frame_step``).

    Fields:
      grasp: the frame's grasp: the planned one, or the previous one kept (``held``).
      planned: the solver's grasp (a proof's optimum, whatever ``hold`` kept).
      seconds: the frame's wall seconds (the solve and the hold test); solve_seconds: the
        solve's alone (``plan_frame``).
      mapped: the previous grasp's indices on this frame (None when not mapped).
      warm: whether the GA started from ``mapped``.
    """

    grasp: FrictionGrasp
    planned: FrictionGrasp
    seconds: float
    solve_seconds: float
    mapped: np.ndarray | None
    warm: bool


def frame_step(boundary: Boundary, problem: GraspProblem, key, previous, *, solver: str = "ga",
               config: FrictionGAConfig = FrictionGAConfig(), warm: bool = True, hold: float | None = None,
               mapping: str = "position", map_always: bool = False) -> FrameStep:
    """One frame after the one before: the previous grasp mapped onto the frame (where a
    warm start, ``hold`` or ``map_always`` reads it), the frame planned (``plan_frame``,
    the GA warm-started with ``warm``), then ``hold_or_move`` with ``hold``.

    Args:
      boundary: the frame's boundary.
      problem, key, solver, config: as ``plan_frame``.
      previous: (the previous grasp's boundary, its (k,) indices), or None (none yet).
      warm, hold, mapping: as ``track_friction``.
      map_always: map the previous grasp also when nothing here reads it (the pipeline
        records it).

    Returns:
      ``FrameStep``.
    """
    mapped = None
    if previous is not None and (map_always or (warm and solver == "ga") or hold is not None):
        mapped = np.asarray(mapped_grasp(previous[0], previous[1], boundary, mapping))
    start = mapped if warm and solver == "ga" else None
    reference = None  # the fingers' travel is counted from where they are: the previous grasp's contacts
    if previous is not None and solver == "ga" and config.travel_weight > 0:
        reference = np.asarray(previous[0].points)[np.asarray(previous[1])]
    planned, solve_seconds = plan_frame(boundary, problem, key, solver=solver, config=config, warm_start=start,
                                        reference=reference)
    grasp, seconds = planned, solve_seconds
    if hold is not None and mapped is not None:
        t0 = time.perf_counter()
        grasp = hold_or_move(boundary, problem, planned, mapped, hold)
        seconds += time.perf_counter() - t0
    return FrameStep(grasp, planned, seconds, solve_seconds, mapped, start is not None)


class FrictionTrack(NamedTuple):
    """``track_friction``'s answer, one entry per frame.

    Fields:
      grasps: the frames' ``FrictionGrasp``.
      travel_mm: the fingers' total travel from the previous grasp (matched; None for the
        first frame and a frame without contacts). A frame without contacts (nothing
        feasible, proven) leaves the grasp before it: the next frame starts from that.
      warm: whether the frame's GA started from the previous grasp.
      seconds: the solver's wall seconds (the first frame's include the compile).
    """

    grasps: list
    travel_mm: list
    warm: list
    seconds: list


def track_friction(boundaries: Sequence[Boundary], problem: GraspProblem, key, *, solver: str = "ga",
                   config: FrictionGAConfig = FrictionGAConfig(), warm: bool = True,
                   mapping: str = "position", hold: float | None = None) -> FrictionTrack:
    """A recording's frictional grasps, frame by frame, each GA warm-started from the
    previous frame's grasp mapped onto the new boundary (``regrasp.map_contacts``).

    Args:
      boundaries: the frames' boundaries, in order (any buckets).
      problem: two, three or four frictional fingers.
      key: a ``jax.random.key``; frame t uses ``jax.random.fold_in(key, t)``.
      solver: ``"ga"`` or ``"exact"`` (every frame's proven optimum: no warm start needed).
      config: the GA's parameters.
      warm: start each GA from the previous grasp (Case II) or not (Case I).
      mapping: ``"position"`` or ``"arclength"`` (``map_contacts``).
      hold: keep the previous grasp while it is feasible and within this fraction of the
        frame's best quality (``hold_or_move``); None: every frame takes its planned grasp.

    Returns:
      ``FrictionTrack``.

    >>> import jaxgrasp as jg
    >>> sq = [jg.Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)] * 2
    >>> out = track_friction(sq, jg.GraspProblem(fingers=2, friction=0.5), jax.random.key(0), solver="exact")
    >>> [g.indices.tolist() for g in out.grasps], out.travel_mm
    ([[0, 4], [0, 4]], [None, 0.0])
    """
    check_friction_problem("track_friction", problem)
    hold = check_hold("track_friction", hold)
    if mapping not in MAPPINGS:
        raise ValueError(f"track_friction: unknown mapping {mapping!r}; choose one of {MAPPINGS}")
    grasps, travel, warms, seconds = [], [], [], []
    prev: tuple[Boundary, FrictionGrasp] | None = None
    for t, b in enumerate(boundaries):
        step = frame_step(b, problem, jax.random.fold_in(key, t), None if prev is None else (prev[0], prev[1].indices),
                          solver=solver, config=config, warm=warm, hold=hold, mapping=mapping)
        g = step.grasp
        travel.append(None if prev is None or g.indices.min() < 0 else travel_of(g, prev[1]))
        grasps.append(g)
        warms.append(step.warm)
        seconds.append(step.seconds)
        if g.indices.min() >= 0:  # (as the run of jaxgrasp track: a frame without contacts keeps the grasp before)
            prev = (b, g)
    return FrictionTrack(grasps, travel, warms, seconds)


def travel_of(grasp: FrictionGrasp, previous: FrictionGrasp) -> float:
    """The fingers' total travel (mm) from ``previous`` to ``grasp``, matched
    (``ga.fitness.matched_travel``)."""
    return travel_between(grasp.points, previous.points)[1]


def travel_between(points, previous) -> tuple[np.ndarray, float]:
    """(each finger's travel (k,), the total) in mm from the contacts ``previous`` (k, 2)
    to ``points`` (k, 2), the fingers matched to minimise the total."""
    per, total = _matched_travel(np.asarray(points, np.float32), np.asarray(previous, np.float32))
    return np.asarray(per), float(total)


_matched_travel = jax.jit(matched_travel)


def grasp_stack(grid: Sequence[Sequence[FrictionGrasp | None]], fingers: int) -> FrictionGrasp:
    """The grasps of an (S, T) grid as one ``FrictionGrasp`` of numpy arrays with leading
    axes (S, T) (as ``regrasp.TrackResult.grasp``); an empty slot (a padded frame) holds
    zeros."""
    blank = FrictionGrasp(np.zeros(fingers, np.int32), np.zeros((fingers, 2), np.float32),
                          np.zeros((fingers, 2), np.float32), 0.0, 0.0, 0, 0.0, False, None, 0, 0, False, 0.0)
    rows = [[blank if g is None else g for g in row] for row in grid]
    fields = {}
    for name in FrictionGrasp._fields:
        if name == "accessibility_closure":
            fields[name] = None
            continue
        fields[name] = np.asarray([[np.asarray(getattr(g, name)) for g in row] for row in rows])
    return FrictionGrasp(**fields)
