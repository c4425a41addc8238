"""Certified tracking: the proven global optimum of every frame (``exact.exhaustive``), in
the shape of ``regrasp.track``'s results, each frame's proof warm-started from the previous
frame's optimum mapped onto its boundary.

``track_exact`` is ``track`` with the exact solver: the same inputs and outputs
(``TrackResult``, ``TrackCarry``), so the pipeline and the records take either. A frame's
grasp is the optimum of the grasp problem (``GraspProblem``: objective, minimum separation,
robust closure tolerances; the graspable points are the boundary's), ``stop_reason`` is ``"proven"`` and
``generations`` 0; :class:`Certificate` says what proved it. ``solver_for`` is the
``auto`` rule: the exact solver where the bucket is small enough for a proof within the
frame budget, the GA beyond.
"""
from __future__ import annotations

import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .boundary import BUCKET_MULTIPLE, Boundary
from .choices import AUTO_MAX_POINTS, MAX_EXHAUSTIVE_BUCKET, SOLVERS  # (defined where the command line reads them without JAX)
from .closure import accessibility_closure
from .exact import DEFAULT_TILE, WARM_REACH, exhaustive, warm_incumbents
from .ga import SolveResult
from .problem import GraspProblem, problem_of
from .ga.config import STOP_PROVEN
from .ga.fitness import matched_travel
from .regrasp import MAPPINGS, TrackCarry, TrackResult, initial_carry

__all__ = ["AUTO_MAX_POINTS", "SOLVERS", "Certificate", "auto_note", "exact_frame", "exact_tile", "solver_for",
           "track_exact"]


class Certificate(NamedTuple):
    """What proved a frame's optimum (host values).

    Fields:
      optimum: the optimum's objective (the proven maximum of the config's fitness).
      n_feasible: the number of feasible quadruples, or -1 where it was not counted.
      n_quadruples: C(N, 4), every quadruple the proof covers.
      incumbent: the fitness of the warm start (the previous optimum mapped and its
        neighbours, ``exact.warm_incumbents``: the best value, or epsilon for the epsilon
        objective), the floor the proof prunes with from its first box; nan for a cold
        proof, -inf when no warm candidate is feasible.
      closing_bound: the largest upper bound of a box the proof never opened (below the
        optimum: no quadruple there can beat it); -inf when every box was opened.
      boxes_opened: the boxes of quadruples the proof looked into, of ``n_boxes``.
      n_boxes: every box of the enumeration.
      seconds: the proof's wall time.
    """

    optimum: float
    n_feasible: int
    n_quadruples: int
    incumbent: float
    closing_bound: float
    boxes_opened: int
    n_boxes: int
    seconds: float


def solver_for(solver: str, bucket: int, max_points: int = AUTO_MAX_POINTS) -> str:
    """The solver a frame of ``bucket`` points gets: ``ga`` or ``exact``.

    >>> solver_for("auto", 256), solver_for("auto", 512), solver_for("ga", 64)
    ('exact', 'ga', 'ga')
    """
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {SOLVERS}")
    if solver == "auto":
        return "exact" if bucket <= max_points else "ga"
    return solver


class ProofTooLarge(ValueError):
    """A frame for the proof on a bucket the four-finger proof does not take (over
    ``choices.MAX_EXHAUSTIVE_BUCKET`` points: a box would hold millions of quadruples)."""


def check_provable(solver: str, bucket: int, fingers: int, points: int | None = None) -> None:
    """ProofTooLarge when ``solver`` (as ``solver_for`` resolved it) is the proof of four
    fingers and ``bucket`` is over the limit; a bucket the data chose (``--bucket`` is
    refused up front). ``points``: the largest boundary's, for the message.

    >>> check_provable("exact", 1024, 4); check_provable("ga", 1088, 4); check_provable("exact", 1088, 2)
    >>> check_provable("exact", 1088, 4, 1030)
    Traceback (most recent call last):
    ...
    jaxgrasp.certified.ProofTooLarge: a boundary of 1030 points needs a 1088-point bucket, and the proof of four fingers takes buckets of up to 1024 points; the frames before it are recorded. Plan with solver "auto" (--solver auto: the GA plans the frames the proof cannot take), or with fewer boundary points (a larger --resample-mm)
    """
    if solver == "exact" and fingers == 4 and bucket > MAX_EXHAUSTIVE_BUCKET:
        of = "" if points is None else f" of {points} points"
        raise ProofTooLarge(f"a boundary{of} needs a {bucket}-point bucket, and the proof of four fingers takes buckets "
                            f"of up to {MAX_EXHAUSTIVE_BUCKET} points; the frames before it are recorded. Plan with "
                            'solver "auto" (--solver auto: the GA plans the frames the proof cannot take), or with '
                            "fewer boundary points (a larger --resample-mm)")


def auto_note(bucket: int, longest: int, spacing_mm: float) -> str:
    """What ``--solver auto`` says, once, when a bucket is too large to prove: that the GA
    plans those frames, and what would have them proved.

    Args:
      bucket: the bucket the frames are padded to.
      longest: the most points a boundary has.
      spacing_mm: about the distance between its points (the resampling, else a pixel).

    >>> print(auto_note(384, 300, 1.0).split("To prove them, ")[1])
    pass --bucket 320 (the longest boundary has 300 points); --solver ga says the GA is meant
    >>> print(auto_note(448, 350, 1.0).split("To prove them, ")[1].split(" (")[0])
    pass --resample-mm 1.2 or more
    """
    largest = AUTO_MAX_POINTS // BUCKET_MULTIPLE * BUCKET_MULTIPLE  # the largest bucket auto proves
    if longest <= largest:
        how = f"--bucket {largest}"
    else:  # a spacing that leaves about 95% of the largest (room for the resampler's rounding)
        need = spacing_mm * longest / (0.95 * largest)
        digit = 10.0 ** (math.floor(math.log10(need)) - 1)
        how = f"--resample-mm {math.ceil(need / digit) * digit:g} or more"
    return (f"--solver auto: the boundaries are padded to {bucket} points, more than the {AUTO_MAX_POINTS} the exact "
            f"solver proves; these frames are planned by the GA. To prove them, pass {how} (the longest boundary has "
            f"{longest} points); --solver ga says the GA is meant")


#: Robust proofs of buckets up to this many points run on tiles of ``ROBUST_SMALL_TILE``:
#: a robust box costs more than a plain one (its faces), so smaller boxes pay while there
#: are few of them (docs/performance.md, "Certified tracking": 1.5-3.5x on the demo's and
#: the CTC cell's outlines on buckets of 192 to 384 points).
ROBUST_SMALL_BUCKET = 384
ROBUST_SMALL_TILE = 8


def exact_tile(bucket: int, problem) -> int:
    """The tile ``exact_frame`` proves a frame of ``bucket`` points of ``problem`` (a
    ``GraspProblem``, or a ``GAConfig``'s) with (any tile gives the same answer; only the
    time differs).

    >>> exact_tile(384, GraspProblem()), exact_tile(448, GraspProblem()), exact_tile(192, GraspProblem.paper())
    (8, 16, 16)
    """
    robust = problem_of("exact_tile", problem).robust
    return ROBUST_SMALL_TILE if robust and bucket <= ROBUST_SMALL_BUCKET else DEFAULT_TILE


_warm_incumbents = jax.jit(warm_incumbents, static_argnames=("reach", "mapping"))
#: The rows of ``warm_incumbents`` (the grasp mapped and each finger moved alone by up to WARM_REACH).
COLD_ROWS = 1 + 8 * WARM_REACH
_accessibility = jax.jit(accessibility_closure)
_travel = jax.jit(lambda points, reference: matched_travel(points, reference)[0])


def exact_frame(boundary: Boundary, problem=None, incumbent=None, *, count: bool = True,
                tile: int | None = None, config=None) -> tuple[SolveResult, Certificate]:
    """The proven optimum of one frame of ``problem``.

    Args:
      boundary: one (unbatched) boundary.
      problem: the ``GraspProblem`` (four frictionless fingers), or a ``GAConfig`` whose
        ``problem`` it is: the objective, the minimum separation and the robust tolerances.
      incumbent: (k, 4) candidate quadruples (``exact.warm_incumbents`` of the previous
        grasp) tried first, so the proof prunes from its first box; the answer does not
        depend on them.
      count: also count the feasible quadruples (a proof that only wants the optimum
        skips it where the kernel can).
      tile: the proof's tile (None: ``exact_tile``'s choice; the answer does not depend on it).
      config: the former name of ``problem`` (a ``GAConfig``), still taken.

    Returns:
      (the frame's ``SolveResult``, unbatched host values, and its :class:`Certificate`).
    """
    problem = problem_of("exact_frame", _renamed("exact_frame", problem, config))
    # a cold proof gets as many rows of -1 (ignored) as a warm one gets candidates: one
    # compiled program a bucket for both, the answer the same
    rows = (np.full((COLD_ROWS, 4), -1, np.int32) if incumbent is None
            else np.asarray(incumbent, np.int32).reshape(-1, 4))
    t0 = time.perf_counter()
    tile = exact_tile(boundary.bucket, problem) if tile is None else tile
    r = exhaustive(boundary, problem, count=count, tile=tile, incumbent=rows)
    seconds = time.perf_counter() - t0
    idx = np.asarray(r.indices, np.int32)
    pts = np.asarray(boundary.points)[idx]
    nrm = np.asarray(boundary.normals)[idx]
    access = bool(_accessibility(boundary, jnp.asarray(idx)))
    grasp = SolveResult(
        indices=idx, points=pts, normals=nrm, objective=np.float64(r.objective), value=np.float64(r.value),
        violations=np.int32(r.violations), feasible=np.bool_(r.feasible), epsilon=np.float64(r.epsilon),
        robust_margin=np.float64(r.robust_margin), form_closure=np.bool_(r.form_closure),
        accessibility_closure=np.bool_(access), generations=np.int32(0), stop_reason=np.int32(STOP_PROVEN),
        refined=np.bool_(False), history=None)
    n_feasible = r.n_feasible if r.n_feasible is not None else -1
    incumbent_value = float(r.incumbent_fitness) if incumbent is not None else np.nan
    return grasp, Certificate(float(r.objective), int(n_feasible), int(r.n_quadruples), incumbent_value,
                              float(r.closing_bound), int(r.boxes_opened), int(r.n_boxes), seconds)


def track_exact(frames: Boundary, problem=None, *, warm: bool = True, lengths=None,
                carry: TrackCarry | None = None, mapping: str = "position", count: bool = False,
                tile: int | None = None, config=None) -> tuple[TrackResult, list[list[Certificate | None]]]:
    """``regrasp.track`` with the exact solver: every frame's proven optimum.

    Args:
      frames: (S, T) boundaries on one bucket (``pad_boundaries(..., shape=(S, T))``).
      problem: the ``GraspProblem`` to prove (four frictionless fingers), or a
        ``GAConfig`` whose ``problem`` it is (default ``GraspProblem()``).
      warm: seed each frame's proof with the previous frame's optimum mapped onto it
        and its neighbours (``exact.warm_incumbents``); the answer is the same, only the
        time differs.
      lengths: (S,) frames of each sequence that are real (default all T).
      carry: the state after an earlier chunk (``TrackResult.carry``).
      mapping: how the previous optimum is carried onto a new boundary (``position``,
        ``arclength``).
      count: also count every frame's feasible quadruples (slower: no pruning).
      tile: every proof's tile (None: ``exact_tile``'s choice per bucket).
      config: the former name of ``problem`` (a ``GAConfig``), still taken.

    Returns:
      (a ``TrackResult`` of host arrays with leading axes (S, T): ``retried`` False,
      ``mapped_indices`` the warm start; the certificates, ``[s][t]``, None for padding).
    """
    problem = problem_of("track_exact", _renamed("track_exact", problem, config, GraspProblem()))
    if mapping not in MAPPINGS:
        raise ValueError(f"unknown mapping {mapping!r}; choose one of {MAPPINGS}")
    n_seq, n_frames = frames.points.shape[:2]
    lengths = np.full(n_seq, n_frames, np.int32) if lengths is None else np.asarray(lengths, np.int32)
    carry = initial_carry(frames) if carry is None else carry
    host = jax.tree_util.tree_map(np.asarray, frames)
    carried = jax.tree_util.tree_map(np.asarray, carry)
    grasps, mapped, travel, certs = [], [], [], []
    next_carry = [jax.tree_util.tree_map(lambda x, s=s: x[s], carried) for s in range(n_seq)]
    for s in range(n_seq):
        row_g, row_m, row_t, row_c = [], [], [], []
        state = next_carry[s]
        for t in range(n_frames):
            b = jax.tree_util.tree_map(lambda x, s=s, t=t: x[s, t], host)
            have_prev = bool(state.have_prev)
            seeds = np.asarray(_warm_incumbents(state.boundary, state.indices, b, mapping=mapping)) if have_prev else None
            m = seeds[0] if have_prev else np.zeros(4, np.int32)  # row 0: the previous grasp mapped
            if t < lengths[s]:
                grasp, cert = exact_frame(b, problem, seeds if warm else None, count=count, tile=tile)
                tr = np.asarray(_travel(grasp.points, state.points)) if have_prev else np.zeros(4)
                state = TrackCarry(b, grasp.indices, grasp.points, np.bool_(True))
            else:  # padding: the last real frame's answer, not a frame
                grasp, cert, tr = row_g[-1] if row_g else _empty(b), None, np.zeros(4)
            row_g.append(grasp)
            row_m.append(m)
            row_t.append(tr)
            row_c.append(cert)
        next_carry[s] = state
        grasps.append(row_g)
        mapped.append(row_m)
        travel.append(row_t)
        certs.append(row_c)
    stacked = SolveResult(*(None if f == "history" else np.stack([np.stack([getattr(g, f) for g in row])
                                                                  for row in grasps])
                            for f in SolveResult._fields))
    travel_arr = np.asarray(travel, np.float64)
    valid = np.arange(n_frames)[None, :] < lengths[:, None]
    new_carry = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *next_carry)
    result = TrackResult(grasp=stacked, travel=travel_arr, total_travel=travel_arr.sum(-1),
                         mapped_indices=np.asarray(mapped, np.int32), valid=valid, carry=new_carry,
                         retried=np.zeros((n_seq, n_frames), bool))
    return result, certs


def _renamed(where: str, problem, config, default=None):
    """The problem given as ``problem``, under its former name ``config``, or ``default``.

    Raises:
      TypeError: both names given, or neither and no default.
    """
    if problem is not None and config is not None:
        raise TypeError(f"{where}: problem and config given: config is problem's former name, give one")
    problem = config if problem is None else problem
    if problem is None and default is None:
        raise TypeError(f"{where}: give the problem to prove (a GraspProblem, or a GAConfig)")
    return default if problem is None else problem


def _empty(b: Boundary) -> SolveResult:
    """A placeholder answer for a padded slot before any real frame (never recorded)."""
    z4 = np.zeros(4, np.int32)
    return SolveResult(z4, np.zeros((4, 2)), np.zeros((4, 2)), np.float64(0), np.float64(0), np.int32(0),
                       np.bool_(False), np.float64(0), np.float64(0), np.bool_(False), np.bool_(False), np.int32(0),
                       np.int32(STOP_PROVEN), np.bool_(False), None)
