"""The proven optimum of the frictional two-, three- and four-finger problem (``problem``):
every pair, triple or quadruple of graspable points, by branch and bound over tiles, in one
compiled program.

Method. The bucket is cut into tiles of T consecutive points (``tile_size``: 32 for k = 2,
8 for k = 3 and 4, bucket / 64 in buckets beyond 2048 or 512 points); a *box* is a multiset
of k tiles A <= B (<= C <= D) and holds the T^k index tuples drawn one from each tile. Boxes are
evaluated exactly (T^k grasps at once, broadcast from the per-point tables: no gathers)
in decreasing order of an upper bound on eps_1 of anything inside, and the search stops
at the first box whose bound is below the best feasible eps_1 found so far.

Bound. For any unit direction u, a ball of radius eps_1 about the origin inside
conv(W) gives eps_1 <= h(u) = max_j u . w_j (``quality``'s support function). With
h_p(u) = max(u . w_p^+, u . w_p^-) for point p and H_A(u) = max of h_p(u) over the
graspable points of tile A, every grasp of box (A, B, C) has

    eps_1 <= min over u in D of max(H_A(u), H_B(u), H_C(u))

for a fixed set D of DIRECTIONS unit vectors (a Fibonacci sphere). The bound is padded by
BOUND_SLACK (relative and absolute: the float32 rounding of both sides, a few 1e-7, is
far below it) and a box is skipped only when the padded bound is *below* the best (a box
that may hold an equal value is evaluated, for the ties) or at most FRICTION_CLOSURE_TOL
(nothing in it can be in force closure).

Robust problems (tolerances set: ``problem``): a slot is feasible only when its eps_1 also
exceeds its contacts' largest wrench reach (``PointTable.reach``: ``friction_margin`` > 0);
the bound is the same (it bounds eps_1 of every grasp in the box, feasible or not).

Ties: among grasps of equal eps_1 the lexicographically smallest index tuple wins (a box's
slots are in lexicographic order, so its first maximum is its smallest; boxes are merged
by (eps_1, then indices)).

Cost (docs/performance.md, "Frictional solvers for two and three fingers"): the bound
leaves a few per cent of the boxes at mu >= 0.3 and more at mu = 0.1, where many triples
come close to the optimum (measured); a box of 512 triples costs ~40 us on the 2-core CPU.
"""
from __future__ import annotations

import functools
import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import trace_cache
from ..boundary import Boundary
from ..choices import MAX_EXHAUSTIVE_BUCKET
from .problem import matched_cost, point_table, problem_arguments, separated, traced_tolerances
from .quality import FRICTION_CLOSURE_TOL, l1_of_edges
from .wrenches import edges_of_contacts

#: Points a tile holds, by k: a box is 32^2 = 1024 pairs, 8^3 = 512 triples or 8^4 = 4096
#: quadruples (measured: for k = 3, 8 evaluates half the triples of 16 and runs in 60% of its
#: time at 268 points; for k = 4, 8 runs 1.5-3x faster than 4 and 4-5x faster than 16 at
#: 241-281 points; docs/performance.md).
TILE = {2: 32, 3: 8, 4: 8}
#: The most tiles a bucket is cut into: larger buckets get larger tiles (bucket / 64 points), so
#: that the boxes (C(65, 2), C(66, 3) or C(67, 4) at most) and their bounds stay small.
MAX_TILES = 64
#: The directions of the bound (module docstring).
DIRECTIONS = 128
#: The bound's padding: bound + BOUND_SLACK * (|bound| + 1).
BOUND_SLACK = 1e-5


class FrictionOptimum(NamedTuple):
    """The proven optimum of one frame.

    Fields:
      indices: (k,) int32, the optimal grasp's point indices, increasing; -1 when no grasp
        is feasible.
      epsilon: () float32, its Ferrari-Canny L1 quality (0 when none is feasible).
      feasible: () bool, whether any grasp is feasible.
      boxes_evaluated: () int32, boxes evaluated exactly (of ``boxes``).
      boxes: () int32, the boxes of the bucket (multisets of k tiles).
    """

    indices: jax.Array
    epsilon: jax.Array
    feasible: jax.Array
    boxes_evaluated: jax.Array
    boxes: jax.Array


def tile_size(k: int, bucket: int) -> int:
    """The points of a tile for k fingers in a bucket (TILE, or bucket / MAX_TILES)."""
    return max(TILE[k], bucket // MAX_TILES)


def sphere_directions(n: int = DIRECTIONS) -> np.ndarray:
    """n unit vectors spread over the sphere (Fibonacci lattice), (n, 3) float32."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1).astype(np.float32)


def tile_multisets(tiles: int, k: int) -> np.ndarray:
    """The boxes: every multiset a_1 <= .. <= a_k of tile numbers, (n, k) int32."""
    return np.array(list(itertools.combinations_with_replacement(range(tiles), k)), np.int32).reshape(-1, k)


def support_table(table, mu, directions) -> jax.Array:
    """h_p(u) of every point p and direction u, (bucket, D); -inf where p may not be a contact."""
    e = edges_of_contacts((table.ax,), (table.ay,), (table.m,), (table.d,), mu, False)
    u = jnp.asarray(directions)
    h = jnp.maximum(e.x[0][:, None] * u[:, 0] + e.y[0][:, None] * u[:, 1] + e.z[0][:, None] * u[:, 2],
                    e.x[1][:, None] * u[:, 0] + e.y[1][:, None] * u[:, 1] + e.z[1][:, None] * u[:, 2])
    return jnp.where(table.ok[:, None], h, -jnp.inf)


def box_bounds(support, boxes: np.ndarray, tile: int) -> jax.Array:
    """The padded upper bound on eps_1 of every box (module docstring), (n_boxes,)."""
    tiles = support.shape[0] // tile
    h_tile = jnp.max(support.reshape(tiles, tile, -1), axis=1)  # (tiles, D)
    h = h_tile[boxes[:, 0]]
    for c in range(1, boxes.shape[1]):
        h = jnp.maximum(h, h_tile[boxes[:, c]])
    bound = jnp.min(h, axis=-1)
    return bound + BOUND_SLACK * (jnp.abs(bound) + 1.0)


def evaluate_box(table, sep, mu, starts, tile, held: bool = False, travel=None):
    """The best feasible grasp of one box: (eps_1 or -inf, (k,) indices); with ``travel``,
    (eps_1 minus the grasp's matched travel cost, indices).

    Args:
      table: ``problem.PointTable``; sep: the (bucket, bucket) separation table.
      mu: the friction coefficient (traced); starts: (k,) first points of the box's tiles.
      tile: the points of a tile (an int), or one size per axis (a tuple).
      held: False (the proof): slots with indices increasing along the axes; True (the
        GA's completion, ``completion``): axis 0 is a window of one finger, the others
        increasing and every index distinct from axis 0's (the indices come back in axis
        order, not sorted).
      travel: None, or (bucket, k) per-contact travel costs (``problem.travel_table``):
        a grasp's value is then eps_1 - ``problem.matched_cost`` of its contacts (the GA's
        fitness with a travel weight; below eps_1, so every eps_1 bound still holds).
    """
    k = starts.shape[0]
    shape = tuple(tile) if isinstance(tile, tuple) else (tile,) * k
    size = int(np.prod(shape))

    def axis(c, v):  # axis c's slice of a per-point array, broadcast over the box
        s = jax.lax.dynamic_slice_in_dim(v, starts[c], shape[c])
        return jnp.broadcast_to(s.reshape((1,) * c + (shape[c],) + (1,) * (k - 1 - c)), shape)

    def build():  # the fields, the indices and the mask of every slot, flat
        fields = [axis(c, getattr(table, f)) for f in ("ax", "ay", "m", "d") for c in range(k)]
        idx = [axis(c, starts[c] + jnp.arange(shape[c], dtype=jnp.int32)) for c in range(k)]
        ok = axis(0, table.ok)
        for c in range(1, k):
            ok = ok & axis(c, table.ok)
        reach = None
        if table.reach is not None:  # robust: the largest reach of the slot's contacts
            reach = axis(0, table.reach)
            for c in range(1, k):
                reach = jnp.maximum(reach, axis(c, table.reach))
        for a, b in itertools.combinations(range(k), 2):
            block = jax.lax.dynamic_slice(sep, (starts[a], starts[b]), (shape[a], shape[b]))
            shape_ab = [1] * k
            shape_ab[a], shape_ab[b] = shape[a], shape[b]
            order = (idx[a] != idx[b]) if (held and a == 0) else (idx[a] < idx[b])
            ok = ok & order & block.reshape(shape_ab)
        cost = None
        if travel is not None:
            cost = matched_cost([[axis(c, travel[:, j]) for j in range(k)] for c in range(k)]).reshape(-1)
        flat = (jnp.stack(fields).reshape(4 * k, -1), jnp.stack(idx).reshape(k, -1), ok.reshape(-1))
        return flat + (None if reach is None else reach.reshape(-1), cost)

    # materialised before the maths reads them, on flat arrays: a conditional is never fused,
    # and fused into the maths' loop (or reduced over a box-shaped array) it is ~5x slower
    zeros = jnp.zeros((size,), jnp.float32)
    empty = (jnp.zeros((4 * k, size), jnp.float32), jnp.zeros((k, size), jnp.int32), jnp.zeros((size,), bool),
             None if table.reach is None else zeros, None if travel is None else zeros)
    rows, idx, ok, reach, cost = jax.lax.cond(starts[0] >= 0, build, lambda: empty)
    fields = [tuple(rows[f * k + c] for c in range(k)) for f in range(4)]
    closed, eps = l1_of_edges(edges_of_contacts(*fields, mu, False))
    if reach is not None:  # robust force closure: friction_margin = eps_1 - the largest reach > 0
        closed = closed & (eps > reach)
    value = jnp.where(ok & closed, eps if cost is None else eps - cost, -jnp.inf)
    best = jnp.argmax(value)  # the first maximum: the lexicographically smallest tuple
    return value[best], idx[:, best]


def lex_less(a, b) -> jax.Array:
    """Whether index tuple a precedes b lexicographically (k unrolled)."""
    less, equal = jnp.bool_(False), jnp.bool_(True)
    for c in range(a.shape[0]):
        less = less | (equal & (a[c] < b[c]))
        equal = equal & (a[c] == b[c])
    return less


@functools.partial(jax.jit, static_argnames=("k", "tile", "directions"))
def optimum_program(boundary: Boundary, mu, min_separation_mm, k: int, tile: int | None = None,
                    directions: int = DIRECTIONS, tolerances=None) -> FrictionOptimum:
    """``friction_optimum`` as one compiled program (no argument checks): one compile per
    (k, bucket, robust or not); mu, the separation, the count and ``tolerances`` (None:
    exact closure; else (normal_tolerance_deg, slide_tolerance_mm)) are traced."""
    bucket = boundary.points.shape[-2]
    tile = tile_size(k, bucket) if tile is None else tile
    table = point_table(boundary, mu, tolerances)
    sep = separated(boundary, min_separation_mm)
    boxes = tile_multisets(bucket // tile, k)
    bound = box_bounds(support_table(table, mu, sphere_directions(directions)), boxes, tile)
    order = jnp.argsort(-bound)  # (stable: equal bounds in box order)
    sorted_bound = bound[order]
    box_starts = jnp.asarray(boxes * tile, jnp.int32)[order]

    def cond(s):
        pos, best, _, _ = s
        b = sorted_bound[jnp.minimum(pos, boxes.shape[0] - 1)]
        return (pos < boxes.shape[0]) & (b > FRICTION_CLOSURE_TOL) & (b >= best)

    def body(s):
        pos, best, best_idx, n = s
        v, idx = evaluate_box(table, sep, mu, box_starts[pos], tile)
        take = (v > best) | ((v == best) & (v > -jnp.inf) & lex_less(idx, best_idx))
        return pos + 1, jnp.where(take, v, best), jnp.where(take, idx, best_idx), n + 1

    init = (jnp.int32(0), jnp.float32(-jnp.inf), jnp.full((k,), -1, jnp.int32), jnp.int32(0))
    _, best, best_idx, n = jax.lax.while_loop(cond, body, init)
    feasible = best > -jnp.inf
    return FrictionOptimum(jnp.where(feasible, best_idx, -1), jnp.where(feasible, best, 0.0).astype(jnp.float32),
                           feasible, n, jnp.int32(boxes.shape[0]))


def friction_optimum(boundary: Boundary, k, mu: float | None = None,
                     min_separation_mm: float | None = None) -> FrictionOptimum:
    """The proven optimum of k = 2, 3 or 4 contacts with Coulomb friction mu on one boundary:
    the feasible grasp (``problem``: graspable points, pairwise at least
    ``min_separation_mm`` apart, force closure, robust under a problem's tolerances) of the
    largest Ferrari-Canny L1 quality,
    ties to the lexicographically smallest indices, over every pair, triple or quadruple of
    points (branch and bound: module docstring).

    Args:
      boundary: one ``Boundary``.
      k: 2, 3 or 4 fingers (static: one compile per k and bucket), or a ``GraspProblem`` of
        two, three or four frictional fingers (mu and the separation then unset; its tolerances
        ask robust force closure: ``friction_margin`` > 0; a robust problem's bound is the
        same, its boxes test the margin too).
      mu: the friction coefficient, a finite number > 0 (traced).
      min_separation_mm: the smallest distance between two contacts (as ``GAConfig``'s;
        unset: 0).

    Returns:
      ``FrictionOptimum`` of device arrays (indices -1 and epsilon 0 when nothing is feasible).

    Raises:
      TypeError: ``boundary`` is not one ``Boundary``.
      ValueError: k not in {2, 3, 4}, mu not finite or <= 0, a bad separation, fewer than
        k graspable points, or four fingers on a bucket over ``choices.MAX_EXHAUSTIVE_BUCKET``.

    >>> from jaxgrasp.boundary import Boundary
    >>> sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    >>> r = friction_optimum(sq, 2, 0.5)  # opposite corners: (0, 4) and (2, 6) tie, the smaller wins
    >>> r.indices.tolist(), round(float(r.epsilon), 4), bool(r.feasible)
    ([0, 4], 0.3333, True)
    >>> from jaxgrasp.problem import GraspProblem
    >>> friction_optimum(sq, GraspProblem(fingers=2, friction=0.5)).indices.tolist()
    [0, 4]
    """
    args = problem_arguments("friction_optimum", boundary, k, mu, min_separation_mm)
    bucket = boundary.points.shape[-2]
    if args.k == 4 and bucket > MAX_EXHAUSTIVE_BUCKET:
        raise ValueError(f"friction_optimum: four fingers are proved on buckets of up to {MAX_EXHAUSTIVE_BUCKET} "
                         f"points (a box of tiles of {tile_size(4, bucket)} points would hold "
                         f"{tile_size(4, bucket) ** 4:,} quadruples), got {bucket}: plan it with friction_ga")
    return trace_cache.call(optimum_program, "friction.optimum", dict(k=args.k),
                            (boundary, np.float32(args.mu), np.float32(args.min_separation_mm)),
                            dict(tolerances=traced_tolerances(args)))
