"""The best grasp with one finger near a given point: the frictional GA's large polish move.

Hold finger 0 in a window of WINDOW consecutive points and let the other k - 1 fingers go
anywhere: the best feasible grasp of that neighbourhood (WINDOW x C(N, k - 1) grasps) is
found by the proof's branch and bound (``exhaustive``): boxes (window, A (, B (, C))) of
the window and k - 1 tiles A <= B <= C, bounded by min_u max(H_window(u), H_A(u), ..), visited in
decreasing bound order, stopping below the incumbent. With the GA's grasp as incumbent,
almost every box is below it and few are evaluated; a grasp that is best against every
such move of each of its fingers is best against every move of k - 1 fingers and every
small move of the held one.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from .exhaustive import evaluate_box, tile_multisets, tile_size
from .quality import FRICTION_CLOSURE_TOL

#: The held finger's window (points); the other fingers' tiles are ``exhaustive.tile_size``'s.
WINDOW = 16


def best_completion(table, support, sep, mu, center, incumbent, k: int, window: int = WINDOW,
                    budget: int | None = None, travel=None):
    """The best feasible grasp with one finger within ``window`` points of ``center`` whose
    eps_1 may reach ``incumbent`` (module docstring).

    Args:
      table: ``problem.PointTable``; support: ``exhaustive.support_table`` (bucket, D);
        sep: ``problem.separated``; mu: the friction coefficient (traced).
      center: the held finger's point; incumbent: boxes whose padded bound is below it
        are not evaluated (the GA's best fitness: -inf searches everything).
      k: the fingers (static); window: the held finger's window (static, <= bucket).
      budget: at most this many boxes, the highest bounds first (static; None: every box
        the bound does not rule out, an exact search).
      travel: None, or the (bucket, k) travel costs (``exhaustive.evaluate_box``): the
        move's best is then of eps_1 minus the travel cost, the GA's fitness.

    Returns:
      (eps_1 (minus the travel cost with ``travel``) or -inf when nothing at or above the
      incumbent was found, (k,) sorted indices, boxes evaluated).
    """
    bucket = support.shape[0]
    tile = tile_size(k, bucket)
    start = jnp.clip(center - window // 2, 0, bucket - window).astype(jnp.int32)
    boxes = tile_multisets(bucket // tile, k - 1)
    h_tile = jnp.max(support.reshape(bucket // tile, tile, -1), axis=1)
    h = h_tile[boxes[:, 0]]
    for c in range(1, k - 1):
        h = jnp.maximum(h, h_tile[boxes[:, c]])
    # per held point (a tighter bound than the window's maximum), the best over the window
    held = jax.lax.dynamic_slice_in_dim(support, start, window)  # (window, D)
    per_point = jnp.min(jnp.maximum(h[None], held[:, None, :]), axis=-1)  # (window, boxes)
    bound = jnp.max(jnp.where(jnp.isneginf(held[:, :1]), -jnp.inf, per_point), axis=0)
    bound = bound + 1e-5 * (jnp.abs(bound) + 1.0)  # (exhaustive.BOUND_SLACK's padding)
    order = jnp.argsort(-bound)
    sorted_bound = bound[order]
    box_starts = jnp.concatenate([jnp.broadcast_to(start, (boxes.shape[0], 1)),
                                  jnp.asarray(boxes * tile, jnp.int32)[order]], axis=1)
    sizes = (window,) + (tile,) * (k - 1)
    n_boxes = boxes.shape[0]
    most = n_boxes if budget is None else min(budget, n_boxes)

    def cond(s):
        pos, best, _, _ = s
        b = sorted_bound[jnp.minimum(pos, n_boxes - 1)]
        return (pos < most) & (b > FRICTION_CLOSURE_TOL) & (b >= jnp.maximum(best, incumbent))

    def body(s):
        pos, best, best_idx, n = s
        v, idx = evaluate_box(table, sep, mu, box_starts[pos], sizes, held=True, travel=travel)
        take = v > best
        return pos + 1, jnp.where(take, v, best), jnp.where(take, idx, best_idx), n + 1

    init = (jnp.int32(0), jnp.float32(-jnp.inf), jnp.full((k,), -1, jnp.int32), jnp.int32(0))
    _, best, best_idx, n = jax.lax.while_loop(cond, body, init)
    return best, jnp.sort(best_idx), n


def completion_sweeps(table, support, sep, mu, grasp, fitness, k: int, sweeps: int, window: int = WINDOW,
                      budget: int | None = None, travel=None):
    """Polish by ``best_completion`` of each finger in turn (0, 1, .., k - 1, 0, ..) until k
    moves in a row find nothing better (the move that raised the fitness counts as one of
    them: its grasp is the best with a finger in that window) or ``sweeps`` x k moves ran.

    Args:
      budget, travel: each move's box budget and travel costs (``best_completion``).

    Returns:
      ((k,) sorted grasp, fitness, moves run).
    """
    def cond(s):
        return (s[3] < k) & (s[2] < sweeps * k)

    def body(s):
        g, f, n, fails = s
        v, idx, _ = best_completion(table, support, sep, mu, g[jnp.mod(n, k)], f, k, window, budget, travel)
        better = v > f
        return (jnp.where(better, idx, g), jnp.where(better, v, f), n + 1, jnp.where(better, 1, fails + 1))

    g, f, n, _ = jax.lax.while_loop(cond, body, (jnp.sort(grasp), fitness, jnp.int32(0), jnp.int32(0)))
    return g, f, n
