"""Many proofs at once: ``exhaustive_batch`` (the frames of one bucket in one compiled
program, split over devices as ``ga.solve_batch`` splits its frames) and ``warm_incumbents``
(the previous frame's grasp carried onto the next boundary, the warm start of a proof).
"""
from __future__ import annotations

import math
import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

from ..boundary import Boundary
from ..checks import check_boundary
from ..closure import Tolerance, tolerance
from ..ga.devices import FRAME_AXIS, frame_devices, frame_mesh, frame_specs, pad_frames
from ..regrasp import MAPPINGS, map_contacts
from .result import ExhaustiveResult, result_fields
from ..problem import GraspProblem
from .host import DEFAULT_TILE, check_incumbent, check_options, problem_arguments
from .search import prove

#: Each finger of the mapped grasp is moved by up to this many points, one finger at a time,
#: for the incumbents of a warm proof (``warm_incumbents``).
WARM_REACH = 2


def neighbour_offsets(reach: int) -> np.ndarray:
    """(1 + 8 reach, 4) int32: no move, then each finger alone by -reach .. reach (not 0)."""
    rows = [np.zeros(4, np.int32)]
    for finger in range(4):
        for o in range(-reach, reach + 1):
            if o:
                row = np.zeros(4, np.int32)
                row[finger] = o
                rows.append(row)
    return np.stack(rows)


def warm_incumbents(prev: Boundary, indices, new: Boundary, *, reach: int = WARM_REACH,
                    mapping: str = "position") -> jax.Array:
    """Incumbents for the proof of ``new`` from the grasp ``indices`` of ``prev``: the grasp
    carried over by ``regrasp.map_contacts`` (the GA's warm start) and its neighbours, each
    finger moved alone by up to ``reach`` points (mod the new count).

    Args:
      prev: the previous frame's boundary (or a batch, leading axis F).
      indices: (4,) its grasp (or (F, 4)); (k, 4) rows (e.g. a top list) are mapped each.
      new: the new frame's boundary (a batch of F with a batched ``prev``).
      reach: the largest finger move (0: the mapped grasp alone).
      mapping: ``"position"`` or ``"arclength"`` (``regrasp.map_contacts``).

    Returns:
      int32 (r (1 + 8 reach), 4) quadruples on ``new`` (r rows of ``indices``), or
      (F, r (1 + 8 reach), 4) for a batch: ``exhaustive``'s ``incumbent``.
    """
    if not isinstance(reach, (int, np.integer)) or isinstance(reach, bool) or reach < 0:
        raise ValueError(f"reach must be a non-negative integer, got {reach!r}")
    if mapping not in MAPPINGS:
        raise ValueError(f"unknown mapping {mapping!r}; choose one of {MAPPINGS}")
    offsets = jnp.asarray(neighbour_offsets(int(reach)))

    def one(p, idx, n):
        mapped = map_contacts(p, jnp.asarray(idx, jnp.int32).reshape(-1, 4), n, mapping)  # (r, 4)
        return jnp.mod(mapped[:, None, :] + offsets[None], n.count).reshape(-1, 4)

    if new.points.ndim == 3:
        return jax.vmap(one)(prev, jnp.asarray(indices), new)
    return one(prev, indices, new)


@partial(jax.jit, static_argnames=("tile", "objective", "top_k", "robust", "count", "mesh"))
def exhaustive_batch_program(boundaries: Boundary, min_separation_mm, tol: Tolerance, incumbents, tile: int,
                             objective: str, top_k: int = 1, robust: bool = False, count: bool = False,
                             mesh=None) -> dict:
    """``prove`` of every frame (leading axis F) in one program: ``lax.map`` over the
    frames, so each keeps its own branch and bound (a vmapped search would run every
    branch of every box for all frames). With a mesh, each device maps over its share
    (``shard_map``; the devices never communicate).

    Returns:
      ``exhaustive_program``'s dict with a leading axis F on every value.
    """
    def frames(b, inc, ms, tl):
        def one(args):
            return prove(args[0], ms, tile, objective, top_k, False, robust, tl, args[1], count)

        return jax.lax.map(one, (b, inc))

    if mesh is None:
        return frames(boundaries, incumbents, min_separation_mm, tol)
    specs = (frame_specs(boundaries), frame_specs(incumbents), P(), P())
    return jax.shard_map(frames, mesh=mesh, in_specs=specs, out_specs=P(FRAME_AXIS), check_vma=False)(
        boundaries, incumbents, min_separation_mm, tol)


def exhaustive_batch(
    boundaries: Boundary,
    objective: str | GraspProblem = "paper",
    *,
    min_separation_mm: float | None = None,
    normal_tolerance_deg: float | None = None,
    slide_tolerance_mm: float | None = None,
    tile: int = DEFAULT_TILE,
    top_k: int = 1,
    incumbents=None,
    count: bool = False,
    devices=None,
) -> ExhaustiveResult:
    """``exhaustive`` of every frame of a batch (one bucket) in one compiled program.

    Each frame's answer is that of ``exhaustive`` on it, bit for bit (the same ``prove``).
    By default only the optima are proved (``count=False``: counts -1, boxes pruned).

    Args:
      boundaries: a batched ``Boundary`` (leading axis F, e.g. ``pad_boundaries``).
      objective, min_separation_mm, normal_tolerance_deg, slide_tolerance_mm, tile, top_k:
        as ``exhaustive`` (shared by all frames; a ``GraspProblem`` as ``objective``).
      incumbents: None (cold), or (F, 4) / (F, k, 4) integer candidate quadruples per frame
        (rows outside [0, count) ignored: pad with -1), e.g. ``warm_incumbents``.
      count: also count the feasible and within-1% quadruples of every frame.
      devices: the devices the frames are split over (``ga.devices.frame_devices``: None,
        a count, a device or a sequence); each maps over a contiguous share of ceil(F /
        devices) frames (the last frame repeated to fill the last share). The answer does
        not depend on it.

    Returns:
      An :class:`ExhaustiveResult` whose fields carry a leading axis F (numpy arrays;
      ``seconds`` is the batch's wall time); ``result.frame(i)`` is frame i's.

    Raises:
      TypeError: if ``boundaries`` is not a ``Boundary``.
      ValueError: for an unbatched boundary and as ``exhaustive``.
    """
    check_boundary("exhaustive_batch", boundaries, (3,), name="boundaries", hint="for one frame use exhaustive")
    n = boundaries.points.shape[0]
    objective, min_separation_mm, normal_tolerance_deg, slide_tolerance_mm = problem_arguments(
        "exhaustive_batch", objective, min_separation_mm, normal_tolerance_deg, slide_tolerance_mm)
    ms, robust = check_options("exhaustive_batch", objective, boundaries.points.shape[1], tile, top_k,
                               min_separation_mm, normal_tolerance_deg, slide_tolerance_mm)
    inc = check_incumbent(None if incumbents is None else np.asarray(incumbents), (n,))
    devices = frame_devices(devices, n)
    mesh = frame_mesh(devices)
    tol = tolerance(normal_tolerance_deg, slide_tolerance_mm)
    total = n
    if mesh is None:  # on the one device asked for
        boundaries, inc = jax.device_put((boundaries, inc), devices[0])
    else:  # every device takes ceil(n / devices) frames (the last one repeated)
        total = mesh.devices.size * -(-n // mesh.devices.size)
        boundaries = jax.tree_util.tree_map(lambda x: pad_frames(x, total), boundaries)
        inc = pad_frames(inc, total)
    counts = np.asarray(boundaries.count)[:n]
    t0 = time.perf_counter()
    out = exhaustive_batch_program(boundaries, jnp.float32(ms), tol, inc, int(tile), objective, int(top_k),
                                   robust, bool(count), mesh)
    out = jax.device_get(out)
    seconds = time.perf_counter() - t0
    out = jax.tree_util.tree_map(lambda v: np.asarray(v)[:n], out)  # (the repeated frames dropped)
    n_quadruples = np.array([math.comb(int(c), 4) for c in counts], np.int64)
    return ExhaustiveResult(**result_fields(out, n_quadruples, seconds, bool(count)))
