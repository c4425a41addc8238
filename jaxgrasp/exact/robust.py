"""Robust closure box by box: which quadruples of a box can be robust, from its triples.

A quadruple is robustly closed when its smallest face distance (its epsilon) exceeds the
largest eta (``closure.point_reach``) of its four contacts. Each face belongs to one of the
box's four tile triples, so two facts follow from the triples alone (``face_eta``: the
largest eta of a face's own three points):

- a robust quadruple has every face farther than its three points' eta: clearing the sign
  bits of the faces that are not (``robust_codes``) leaves codes whose count
  (``boxes.count_box``) is 0 only for boxes with no robust quadruple, which are not scanned;
- the ratio epsilon / eta of a closed quadruple is at most, for each face, that face's
  distance over its three points' eta, so the smallest over the four triples of their largest
  such ratio (``near_bound``) bounds it; ``fallback_bound`` turns that into a bound on the
  GA's fitness of an infeasible grasp (``objective.fitness``: closed short of the margin is
  one violation less ``NEAR_ROBUST_WEIGHT`` ratio^2 / (1 + ratio^2)), so a frame without any
  feasible grasp ranks its infeasible ones box by box, best bound first, not every box.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..objective import NEAR_ROBUST_WEIGHT, PAPER_PENALTY
from .triples import FLAT, LIVE, float_max

#: Face distances are kept over their eta when within this fraction (the dense scan and the
#: exact path evaluate a face in two float32 ways).
FACE_SLACK = 1e-4
#: The ratio bound is raised by this fraction before it bounds the fitness (the same reason).
RATIO_SLACK = 1e-3
#: A fitness bound is raised by this fraction of its magnitude (float32 rounding of the GA's
#: fitness, ~1e-7).
FITNESS_SLACK = 1e-5


def face_eta(eta, tiles, tile: int):
    """The largest eta of each face's three points, (T, T, T) in the triples' (c, a, b)
    layout, for the tile triple ``tiles`` = (A, B, C)."""
    sl = lambda t: jax.lax.dynamic_slice_in_dim(eta, t * tile, tile)
    ea, eb, ec = (sl(t) for t in tiles)
    return jnp.maximum(jnp.maximum(ea[None, :, None], eb[None, None, :]), ec[:, None, None])


def robust_codes(code, distance, eta3):
    """A triple's codes with the sign bits cleared where the face is not farther than its
    own points' eta (the collinearity bit is kept: it still routes a box to the exact path)."""
    keep = distance * (1.0 + FACE_SLACK) > eta3
    return jnp.where(keep, code, code & jnp.uint8(FLAT))


def triple_ratio(code, distance, eta3):
    """The largest distance / eta over a triple's faces that can close a quadruple (its
    sign bits set); -inf for none."""
    ratio = jnp.where(eta3 > 0, distance / jnp.where(eta3 > 0, eta3, 1.0), jnp.inf)
    return float_max(jnp.where((code & LIVE) != 0, ratio, -jnp.inf))


def near_bound(ratios):
    """A bound on epsilon / eta of every closed quadruple of a box from its four triples'
    ``triple_ratio``: -inf when the box holds no closed quadruple."""
    return jnp.min(jnp.asarray(ratios))


def fallback_bound(ratio_bound):
    """A bound on ``objective.fitness`` of every infeasible grasp of a box from its
    ``near_bound`` (robust closure): a closed grasp short of the margin has one violation
    less the weight of ratio^2 / (1 + ratio^2); any other at least one violation (-1e20)."""
    r = jnp.square(ratio_bound * (1.0 + RATIO_SLACK))
    near = jnp.where(jnp.isfinite(r), r / (1.0 + r), 1.0)
    near = jnp.where(ratio_bound > 0, near, 0.0)
    fit = PAPER_PENALTY * (1.0 - NEAR_ROBUST_WEIGHT * near)
    return (fit + FITNESS_SLACK * jnp.abs(fit)).astype(jnp.float32)
