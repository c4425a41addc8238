"""``exhaustive``: the host-side entry point of a proof (the options checked, the
incumbents padded, one compiled program called, its answer unpacked)."""
from __future__ import annotations

import math
import time

import numpy as np

from ..boundary import TURN_REACH_MM, Boundary
from ..checks import check_boundary
from ..choices import MAX_EXHAUSTIVE_BUCKET  # the largest bucket exhaustive accepts (re-exported by exact)
from ..closure import tolerance
from .. import trace_cache
from ..problem import FRICTIONLESS_FINGERS, GraspProblem, problem_of
from .result import ExhaustiveResult, result_fields, unpack_outputs
from .search import INCUMBENT_ROWS, exhaustive_packed_program
from .triples import CACHE_CHUNK

OBJECTIVES = ("paper", "epsilon")
#: Default tile (box edge) T: boxes of T^4 = 65,536 quadruple slots.
DEFAULT_TILE = 16
#: The largest tile: the bits of a tile are packed into a uint32 word.
MAX_TILE = 32
#: The most memory the tables may take (a smaller tile means more boxes).
MAX_TABLE_BYTES = 768 * 2**20


def check_incumbent(incumbent, lead: tuple = ()) -> np.ndarray | None:
    """Incumbent quadruples as int32 (*lead, k, 4) with k padded (rows of -1, ignored) to a
    multiple of ``INCUMBENT_ROWS``; (*lead, 4) is one row. None gives all -1 rows (a cold
    search: the same compiled program as a warm one)."""
    if incumbent is None:
        return np.full(lead + (INCUMBENT_ROWS, 4), -1, np.int32)
    arr = np.asarray(incumbent)
    if arr.dtype.kind not in "iu" and not (arr.dtype.kind == "f" and arr.size == 0):
        raise ValueError(f"incumbent must hold integer indices, got dtype {arr.dtype}")
    if arr.shape == lead + (4,):
        arr = arr[..., None, :]
    if arr.ndim != len(lead) + 2 or arr.shape[:len(lead)] != lead or arr.shape[-1] != 4:
        want = "(4,) or (k, 4)" if not lead else f"({', '.join(map(str, lead))}, k, 4)"
        raise ValueError(f"incumbent must have shape {want}, got {arr.shape}")
    arr = np.clip(arr.astype(np.int64), -1, 2**31 - 1).astype(np.int32)
    k = arr.shape[-2]
    rows = max(INCUMBENT_ROWS, -(-k // INCUMBENT_ROWS) * INCUMBENT_ROWS)
    if rows > k:
        pad = np.full(lead + (rows - k, 4), -1, np.int32)
        arr = np.concatenate([arr, pad], axis=-2)
    return arr


def table_bytes(bucket: int, tile: int) -> int:
    """The memory of the triple cache and the box tables of a bucket."""
    n_tiles = -(-bucket // tile)
    triples = -(-math.comb(n_tiles + 2, 3) // CACHE_CHUNK) * CACHE_CHUNK
    return triples * (tile**3 + 12 * tile**2 + 4) + 40 * math.comb(n_tiles + 3, 4)


def problem_arguments(name: str, objective, min_separation_mm, normal_tolerance_deg,
                      slide_tolerance_mm) -> tuple[str, float, float, float]:
    """(objective, separation, normal and slide tolerances) of a proof: a ``GraspProblem``
    (or a ``GAConfig``, its problem) given as ``objective`` (four frictionless fingers; the
    three keywords then unset), or the objective's name and the keywords (unset: 0, the
    exact test).

    Raises:
      TypeError: a problem and a keyword both given (the problem says it once).
      ValueError: a problem the four-finger proof does not solve (the message names what does).
    """
    given = {"min_separation_mm": min_separation_mm, "normal_tolerance_deg": normal_tolerance_deg,
             "slide_tolerance_mm": slide_tolerance_mm}
    if not isinstance(objective, str):  # a problem, or a GAConfig's
        objective = problem_of(name, objective)
        both = sorted(k for k, v in given.items() if v is not None)
        if both:
            raise TypeError(f"{name}: {', '.join(both)} given beside a GraspProblem: set it in the problem "
                            f"(problem.replace({both[0]}=...))")
        objective.require(name, (FRICTIONLESS_FINGERS,), False)
        return (objective.objective, objective.min_separation_mm, objective.normal_tolerance_deg,
                objective.slide_tolerance_mm)
    return (objective,) + tuple(0.0 if v is None else v for v in given.values())


def check_options(name: str, objective: str, bucket: int, tile, top_k, min_separation_mm, normal_tolerance_deg,
                  slide_tolerance_mm) -> tuple[float, bool]:
    """Validate the options ``exhaustive`` and ``exhaustive_batch`` share: (the separation
    as a float, whether a robust tolerance is asked)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
    if bucket > MAX_EXHAUSTIVE_BUCKET:
        raise ValueError(
            f"{name} accepts buckets up to {MAX_EXHAUSTIVE_BUCKET} points, got {bucket}; "
            "resample the boundary to fewer points"
        )
    if not isinstance(tile, (int, np.integer)) or isinstance(tile, bool) or not 1 <= tile <= MAX_TILE:
        raise ValueError(f"tile must be an integer in [1, {MAX_TILE}], got {tile!r}")
    if not isinstance(top_k, (int, np.integer)) or isinstance(top_k, bool) or top_k < 1:
        raise ValueError(f"top_k must be a positive integer, got {top_k!r}")
    ms = float(min_separation_mm)
    if not math.isfinite(ms) or ms < 0:
        raise ValueError(f"min_separation_mm must be a finite number >= 0, got {min_separation_mm!r}")
    need = table_bytes(bucket, int(tile))
    if need > MAX_TABLE_BYTES:
        raise ValueError(
            f"tile {tile} on a {bucket}-point bucket needs {need / 2**20:.0f} MB of "
            f"tables (limit {MAX_TABLE_BYTES / 2**20:.0f} MB): use a larger tile"
        )
    if not 0 <= float(normal_tolerance_deg) < 90 or not 0 <= float(slide_tolerance_mm) <= TURN_REACH_MM:
        raise ValueError(f"normal_tolerance_deg must be in [0, 90) and slide_tolerance_mm in [0, {TURN_REACH_MM}], "
                         f"got {normal_tolerance_deg!r}, {slide_tolerance_mm!r}")
    return ms, normal_tolerance_deg > 0 or slide_tolerance_mm > 0


def exhaustive(
    boundary: Boundary,
    objective: str | GraspProblem = "paper",
    *,
    min_separation_mm: float | None = None,
    normal_tolerance_deg: float | None = None,
    slide_tolerance_mm: float | None = None,
    tile: int = DEFAULT_TILE,
    top_k: int = 1,
    incumbent=None,
    count: bool = True,
) -> ExhaustiveResult:
    """The global optimum over all C(N, 4) quadruples i < j < k < l of one boundary.

    The ranking is the GA's (objective.fitness): feasible grasps (u1..u5 all 0,
    ``min_separation_mm`` included) by the paper's value (eq. 2) or, with
    ``objective="epsilon"``, by the Ferrari-Canny epsilon quality; every feasible grasp
    ranks above every infeasible one, and those rank by their number of violations. Ties
    go to the lexicographically smallest quadruple. One compiled program per (bucket,
    tile, objective, top_k, count, robust, incumbent rows rounded up to 8); N, the
    separation, the tolerance and the incumbent are traced, so another boundary of the same
    bucket, cold or warm, reuses it. Memory stays below ~50 MB for a 512-point bucket.

    Warm start: the ``incumbent`` rows are evaluated exactly first; the top_k-th best key
    q among the feasible ones (less a 1e-5 relative slack) prunes every box whose bound is
    below it (``prove``). A box whose bound equals it is still scanned, so a tie of smaller
    indices is found: the answer is the cold one, bit for bit, whatever the incumbent
    (infeasible, repeated, far from the optimum: it then only prunes less). The pruning
    that skips whole boxes needs ``count=False``: with ``count=True`` every box is still
    counted, and the incumbent only spares the scans of hopeless boxes.

    Args:
      boundary: one (unbatched) ``Boundary`` (bucket <= 1024 points).
      objective: ``"paper"`` (maximize the paper's f) or ``"epsilon"`` (maximize epsilon
        among feasible grasps); or a ``GraspProblem`` of four frictionless fingers (or a
        ``GAConfig``, its ``problem``), which then also gives the separation and the
        tolerances (the keywords below unset). A name alone is the exact test:
        ``exhaustive(b)`` is ``exhaustive(b, GraspProblem.paper())``, not the robust
        ``GraspProblem()``.
      min_separation_mm: the smallest distance between two contacts (as in GAConfig; 0
        when unset).
      normal_tolerance_deg, slide_tolerance_mm: robust closure, as in GAConfig (0 when
        unset): a feasible
        grasp stays in form closure under these perception errors (0, 0: the exact test;
        otherwise every box with a closed quadruple is scanned quadruple by quadruple, with
        ``count=False`` only those whose bound passes).
      tile: the tile T: the quadruples are enumerated in boxes of T^4 slots (tiles
        I <= J <= K <= L); 1 <= T <= 32, default 16 (65,536 slots a box, the fastest
        measured on a CPU: docs/performance.md, "Exhaustive"). Any T gives the same
        answer (T need not divide N).
      top_k: also return the ``top_k`` best quadruples (``top_indices``, ``top_fitness``).
      incumbent: candidate quadruples, (4,) or (k, 4) integers in any order (e.g. the
        previous frame's grasp mapped onto this boundary and its neighbours:
        ``warm_incumbents``); rows with an index outside [0, count) or a repeated index
        are ignored. None: a cold search.
      count: count the feasible quadruples and those within 1% of the optimum
        (``n_feasible``, ``n_within_1pct``). False: only the optimum is wanted; the counts
        are -1 and the search stops at the first box whose bound cannot reach the top list
        (the paper objective then also skips the triple cache: each opened box computes its
        four triples).

    Returns:
      An :class:`ExhaustiveResult` of host values.

    Raises:
      TypeError: if ``boundary`` is not a ``Boundary``.
      ValueError: for an unknown objective, a batched boundary, a bucket above 1024, a
        tile or top_k out of range, or an incumbent of the wrong shape or type.

    >>> import jaxgrasp as jg
    >>> pts = [[x, 0] for x in range(0, 40, 4)] + [[40, y] for y in range(0, 24, 4)] + \\
    ...       [[40 - x, 24] for x in range(0, 40, 4)] + [[0, 24 - y] for y in range(0, 24, 4)]
    >>> r = exhaustive(jg.Boundary.from_points(pts, window=1))  # a 40 x 24 mm rectangle
    >>> r.n_quadruples, r.n_feasible, r.violations, r.value
    (35960, 1849, 0, 4800.0)
    >>> r.indices.tolist(), r.n_within_1pct  # two mirror-image optima: the smaller is kept
    ([1, 15, 17, 31], 2)
    >>> w = exhaustive(jg.Boundary.from_points(pts, window=1), incumbent=[31, 17, 15, 1], count=False)
    >>> w.indices.tolist(), w.value, w.n_feasible  # the tie's smaller quadruple again
    ([1, 15, 17, 31], 4800.0, -1)
    """
    check_boundary("exhaustive", boundary, (2,), hint="index a batch with .select(i)")
    objective, min_separation_mm, normal_tolerance_deg, slide_tolerance_mm = problem_arguments(
        "exhaustive", objective, min_separation_mm, normal_tolerance_deg, slide_tolerance_mm)
    ms, robust = check_options("exhaustive", objective, boundary.bucket, tile, top_k, min_separation_mm,
                               normal_tolerance_deg, slide_tolerance_mm)
    inc = check_incumbent(incumbent)
    t0 = time.perf_counter()
    tol = tolerance(normal_tolerance_deg, slide_tolerance_mm)  # (the GA's conversion, bit for bit)
    static = dict(tile=int(tile), objective=objective, top_k=int(top_k), robust=robust, count=bool(count))
    packed = trace_cache.call(exhaustive_packed_program, "exact.exhaustive", static, (boundary, np.float32(ms)),
                              dict(tolerance=tol, incumbent=inc))
    out = unpack_outputs(*(np.asarray(v) for v in packed), int(top_k))
    seconds = time.perf_counter() - t0
    fields = result_fields(out, math.comb(int(boundary.count), 4), seconds, bool(count))
    batch = ExhaustiveResult(**{k: v if k == "seconds" else np.asarray(v)[None] for k, v in fields.items()})
    return batch.frame(0)
