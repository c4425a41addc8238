"""``prove``: the whole enumeration of one boundary as one traceable branch and bound, and
its compiled programs (the host-side call: ``host.exhaustive``)."""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from ..boundary import Boundary
from ..closure import FORM_CLOSURE_TOL, Tolerance, epsilon_of_contacts, margin_of_contacts
from ..contacts import gather_contacts
from ..ga.arrays import sort4
from ..objective import penalized, terms_of_contacts
from .box_search import BoxSearch
from .order import VISITED
from .result import pack_outputs
from .triples import float_max

#: The incumbent's bound is lowered by this fraction of its magnitude before it prunes: the
#: incumbent is evaluated by ``objective.terms_of_contacts`` and the boxes by the triple
#: path, which agree to a few float32 ulps (far below 1e-5).
INCUMBENT_SLACK = 1e-5
#: Incumbent lists are padded (with rows of -1, ignored) to a multiple of this many rows,
#: so that a cold call and warm calls with a few candidates share one compiled program.
INCUMBENT_ROWS = 8


def incumbent_floor(boundary: Boundary, incumbent, min_sep, objective: str, top_k: int,
                    robust: Tolerance | None = None):
    """(floor, best): the bound below which a box cannot change the answer, from candidate
    quadruples evaluated exactly.

    Each row of ``incumbent`` (k, 4) is sorted; a row with an index outside [0, count) or two
    equal indices, or that violates a constraint (``objective.terms_of_contacts``, with the
    separation and the robust tolerance), is ignored, and repeated rows count once. The
    feasible rows' keys (the paper's value, or epsilon) are q_1 >= q_2 >= ...; with at least
    ``top_k`` of them, floor = q_topk - INCUMBENT_SLACK |q_topk|, else -inf. ``best`` is q_1
    (-inf without a feasible row).

    Why it is exact: the k-th best key K* of the cold search is >= q_topk up to float
    rounding of the two paths (which the slack absorbs), so every box holding a quadruple
    of key >= K* has bound >= K* >= floor and is opened (``prove`` re-runs the search
    without the floor in the case the slack did not absorb).
    """
    count = boundary.count
    idx = sort4(jnp.asarray(incumbent, jnp.int32).reshape(-1, 4))
    valid = (idx[:, 0] >= 0) & (idx[:, 3] < count) & (idx[:, 0] < idx[:, 1]) & (idx[:, 1] < idx[:, 2]) & (
        idx[:, 2] < idx[:, 3])
    safe = jnp.where(valid[:, None], idx, jnp.arange(4, dtype=jnp.int32))
    con = gather_contacts(boundary, safe, turn=robust is not None)
    terms = terms_of_contacts(con, boundary.rho, min_sep, FORM_CLOSURE_TOL, robust=robust)
    key = terms.value if objective == "paper" else epsilon_of_contacts(con, boundary.rho, FORM_CLOSURE_TOL)
    feasible = valid & (terms.violations == 0)
    # repeated rows count once: after a lexicographic sort a repeat equals its predecessor
    order = jnp.lexsort((safe[:, 3], safe[:, 2], safe[:, 1], safe[:, 0]))
    s_idx, s_ok = safe[order], feasible[order]
    repeat = jnp.concatenate([jnp.zeros((1,), bool), jnp.all(s_idx[1:] == s_idx[:-1], axis=-1) & s_ok[:-1]])
    keys = jnp.where(s_ok & ~repeat, key[order], -jnp.inf)
    keys = -jnp.sort(-keys)
    if keys.shape[0] < top_k:
        return jnp.float32(-jnp.inf), keys[0]
    q = keys[top_k - 1]
    return q - INCUMBENT_SLACK * jnp.abs(q), keys[0]


def prove(boundary: Boundary, min_separation_mm, tile: int, objective: str, top_k: int = 1,
          exact_only: bool = False, robust: bool = False, tolerance: Tolerance | None = None,
          incumbent=None, count: bool = True) -> dict:
    """The whole enumeration of one boundary (see the package docstring), traceable: the
    body of ``exhaustive_program`` and of every frame of ``exhaustive_batch``.

    Branch and bound: the boxes are visited in decreasing order of their bound U (an upper
    bound on the key of every feasible quadruple in the box, padded by 1e-5 |U|). Let q be
    the running top_k-th best key and phi the incumbent's floor (``incumbent_floor``). A box
    is scanned only if U >= max(q, phi): a box with U < max(q, phi) holds no quadruple that
    could enter the top list, and a box with U equal to it is scanned, since it may hold a
    tie of smaller indices. With ``count`` every box is still visited (its feasible
    quadruples counted from its triples' bits) and the within-1% pass runs; without, the
    loop stops at the first box with U < max(q, phi) (all later boxes have smaller U) and
    the counts are not computed. The search is certified when it ends with q >= phi: the
    optimum of the full search is >= q >= phi, so no pruned box held it. Should the
    incumbent's exact evaluation and the box path disagree by more than the slack (q < phi
    at the end), the search runs again with phi = -inf (``restarts``).

    Args:
      boundary, min_separation_mm, tile, objective, top_k, exact_only, robust, tolerance: as
        ``exhaustive_program``.
      incumbent: (k, 4) int32 candidate quadruples (rows outside [0, count) ignored) or None.
      count: count the feasible and within-1% quadruples (False: prune, counts -1).

    Returns:
      A dict of device values (``exhaustive_program``).
    """
    s = BoxSearch(boundary, min_separation_mm, tile, objective, top_k, exact_only, robust, tolerance, count)
    f32 = jnp.float32
    big = jnp.iinfo(jnp.int32).max
    if incumbent is None:
        floor0, incumbent_best = jnp.float32(-jnp.inf), jnp.float32(-jnp.inf)
    else:
        floor0, incumbent_best = incumbent_floor(boundary, incumbent, s.min_sep, objective, top_k, s.robust_tol)

    # ---------------- pass 1: the best feasible quadruples (and the counts)
    best_init = (jnp.full((top_k,), -jnp.inf, f32), jnp.full((top_k, 4), big, jnp.int32))
    # robust: each visited box's bound on epsilon / eta (robust.near_bound), for a frame
    # where nothing is feasible
    near0 = jnp.full((s.n_slots if robust else 1,), -jnp.inf, f32)
    state = s.first_pass(floor0, jnp.int32(0), best_init, near0)
    # the floor not confirmed (q < phi): the search again from scratch without it
    state = jax.lax.cond(state.best_keys[-1] >= state.floor, lambda st: st,
                         lambda st: s.first_pass(jnp.float32(-jnp.inf), jnp.int32(1), best_init, near0), state)
    n_opened, floor, lo, hi = state.opened, state.floor, state.lo, state.hi
    n_exact, n_dense = state.n_exact, state.n_dense
    best_keys, best_idx, restarts, near = state.best_keys, state.best_idx, state.restarts, state.near
    # the certificate: the best bound of the boxes not opened
    closing = float_max(jnp.where(state.unvisited != VISITED, s.bound, -jnp.inf))  # -inf once all are opened
    any_feasible = ((lo > 0) | (hi > 0)) if count else jnp.isfinite(best_keys[0])

    # ---------------- pass 2: feasible quadruples within 1% of the optimum
    best = best_keys[0]
    threshold = best - 0.01 * jnp.abs(best)
    if count:
        n_pass2, lo2, hi2 = s.within_pass(any_feasible, threshold)
        n_feasible, n_within = (lo, hi), (lo2, hi2)
    else:
        n_pass2 = jnp.int32(0)
        n_feasible = n_within = (jnp.uint32(0xFFFFFFFF), jnp.uint32(0xFFFFFFFF))  # -1: not counted

    # ---------------- nothing feasible: rank by violations
    best_keys, best_idx = jax.lax.cond(any_feasible, lambda _: (best_keys, best_idx),
                                       lambda _: s.ranked_fallback(near, best_init), None)
    best_idx = jnp.where(jnp.isfinite(best_keys)[:, None], best_idx, -1)

    top = jnp.maximum(best_idx[0], 0)
    con = gather_contacts(boundary, top, turn=True)
    terms = terms_of_contacts(con, s.rho, s.min_sep, FORM_CLOSURE_TOL, robust=s.robust_tol, objective=objective)
    epsilon = epsilon_of_contacts(con, s.rho)
    margin = margin_of_contacts(con, s.rho, s.robust_tol, epsilon)
    return dict(
        indices=best_idx[0],
        objective=penalized(terms),
        value=terms.value,
        violations=terms.violations,
        form_closure=terms.form_closure,
        epsilon=epsilon,
        robust_margin=margin,
        top_fitness=best_keys,
        top_indices=best_idx,
        n_feasible=n_feasible,
        n_within=n_within,
        n_boxes=s.n_boxes,
        n_triples=s.n_triples,
        n_exact_boxes=n_exact,
        n_dense_boxes=n_dense,
        n_pass2_boxes=n_pass2,
        n_opened_boxes=n_opened,
        closing_bound=closing,
        floor=floor,
        incumbent_best=incumbent_best,
        restarts=restarts,
    )


@partial(jax.jit, static_argnames=("tile", "objective", "top_k", "exact_only", "robust", "count"))
def exhaustive_program(boundary: Boundary, min_separation_mm, tile: int, objective: str,
                       top_k: int = 1, exact_only: bool = False, robust: bool = False,
                       tolerance: Tolerance | None = None, incumbent=None, count: bool = True) -> dict:
    """The whole enumeration (``prove``), as device values: the optimum, the top list,
    counts as (lo, hi) uint32 words (both 0xFFFFFFFF, i.e. -1, without ``count``), the
    numbers of boxes each path took, and the certificate (below).
    ``exact_only`` (testing) sends every box through objective.terms_of_contacts. With
    ``robust``, feasibility includes robust closure under ``tolerance``: every box whose
    bits allow a closed quadruple is then evaluated quadruple by quadruple (the dense
    path), since the margin depends on all four contacts (without ``count``, only those
    whose bound passes). ``incumbent``: (k, 4) candidate quadruples (``incumbent_floor``).

    The certificate: ``n_opened_boxes`` boxes were visited in decreasing bound order;
    every other box has bound <= ``closing_bound`` (-inf when all were visited), which is
    below ``top_fitness[-1]`` (the search stops only there), so none holds a quadruple
    that could enter the top list. ``floor``: the incumbent's bound the search kept (-inf
    without one, or after a restart), ``incumbent_best`` its best key, ``restarts`` how
    often the floor was dropped (0 unless the two evaluations disagree beyond the slack).
    """
    return prove(boundary, min_separation_mm, tile, objective, top_k, exact_only, robust, tolerance, incumbent,
                 count)


@partial(jax.jit, static_argnames=("tile", "objective", "top_k", "robust", "count"))
def exhaustive_packed_program(boundary: Boundary, min_separation_mm, tile: int, objective: str, top_k: int,
                              robust: bool, tolerance: Tolerance, incumbent, count: bool):
    """``exhaustive_program``'s answer as ``pack_outputs``' two vectors (``exhaustive``'s program)."""
    return pack_outputs(prove(boundary, min_separation_mm, tile, objective, top_k, False, robust, tolerance,
                              incumbent, count))

