"""Tests for jaxgrasp.exact (``exhaustive``): the global optimum over all quadruples.

The reference is brute force: every combination i < j < k < l from itertools (which are in
lexicographic order, so the first maximum is the lexicographically smallest), evaluated by
``objective.paper_terms`` (the GA's own objective) and ranked by ``objective.fitness``;
epsilon by ``closure.epsilon_quality``.
"""
from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgrasp.boundary import Boundary, pad_boundaries
from jaxgrasp.closure import epsilon_quality
from jaxgrasp.exact import ExhaustiveResult, exhaustive, exhaustive_program
from jaxgrasp.exact.tiles import add_count, u64
from jaxgrasp.objective import fitness, paper_terms, penalized
from jaxgrasp.shapes import synthetic_suite

_terms = jax.jit(lambda b, q, ms: paper_terms(b, q, min_separation_mm=ms))
_eps = jax.jit(epsilon_quality)


def all_quadruples(n: int) -> np.ndarray:
    """(C(n, 4), 4) int32, in itertools' (lexicographic) order."""
    flat = itertools.chain.from_iterable(itertools.combinations(range(n), 4))
    return np.fromiter(flat, np.int32, count=4 * math.comb(n, 4)).reshape(-1, 4)


def _padded(f, b, quads, *args):
    """f(b, quads, *args) with quads padded to a multiple of 2^20 (fewer compilations)."""
    size = -(-len(quads) // 2**20) * 2**20
    pad = np.concatenate([quads, np.tile(np.arange(4, dtype=np.int32), (size - len(quads), 1))])
    out = f(b, pad, *args)
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[: len(quads)], out)


def brute_force(b: Boundary, min_sep: float = 0.0, objective: str = "paper") -> dict:
    quads = all_quadruples(int(b.count))
    terms = _padded(_terms, b, quads, jnp.float32(min_sep))
    feasible = terms.violations == 0
    rank = np.asarray(fitness(terms))
    key = rank if objective == "paper" else np.where(feasible, _padded(_eps, b, quads), rank)
    best = int(np.argmax(key))  # the first maximum: the lexicographically smallest
    opt = key[best]
    within = int(np.sum(feasible & (key >= opt - np.float32(0.01) * abs(opt)))) if feasible.any() else 0
    order = np.lexsort((quads[:, 3], quads[:, 2], quads[:, 1], quads[:, 0], -key))
    return dict(quads=quads, key=key, feasible=feasible, best=quads[best], opt=opt,
                n_feasible=int(feasible.sum()), within=within, order=order,
                objective=float(np.asarray(penalized(terms))[best]))


@pytest.fixture(scope="module")
def shapes():
    suite = synthetic_suite(0, n_sequences=3, frames=2, spacing_mm=4.0)
    picked = [suite.sequences[0][0], suite.sequences[1][1], suite.sequences[2][0]]
    return [Boundary.from_points(p) for p in picked]


def rectangle(w=40, h=24, step=4):
    """A rectangle with evenly spaced points: symmetric, so optima tie."""
    pts = [[x, 0] for x in range(0, w, step)] + [[w, y] for y in range(0, h, step)] + \
          [[w - x, h] for x in range(0, w, step)] + [[0, h - y] for y in range(0, h, step)]
    return Boundary.from_points(pts, window=1)


def two_prongs(p=-0.2043219402010894, q=0.3461144441140852, r=-0.23616620485002598,
               w=-0.055802532623218215, scale=10.0, per_edge=6):
    """A U-shaped polygon (two prongs joined at the top) whose boundary crosses y = 0 at
    x = 0, 10, 20, 30 mm on four slanted sides: those four contacts are collinear and in
    form closure (the slopes were found by a random search)."""
    v = np.array([(-3 * p, 3), (p, -1), (1 - q, -1), (1 + 1.5 * q, 1.5), (2 - 1.5 * r, 1.5),
                  (2 + r, -1), (3 - w, -1), (3 + 3 * w, 3)])
    pts, marks = [], []
    for e in range(8):
        a, b = v[e], v[(e + 1) % 8]
        ts = set(np.linspace(0, 1, per_edge, endpoint=False))
        if e % 2 == 0:
            ts |= {(0 - a[1]) / (b[1] - a[1])}
        for t in sorted(ts):
            pt = a + t * (b - a)
            if e % 2 == 0 and abs(pt[1]) < 1e-12:
                pt = np.array([round(pt[0] * 1e6) / 1e6, 0.0])
                marks.append(len(pts))
            pts.append(pt)
    return Boundary.from_points(np.array(pts) * scale, window=1), marks


def check(result: ExhaustiveResult, ref: dict, n: int):
    assert result.n_quadruples == math.comb(n, 4) == len(ref["quads"])
    assert result.n_feasible == ref["n_feasible"]
    assert result.indices.tolist() == ref["best"].tolist()
    assert result.n_within_1pct == ref["within"]
    assert result.objective == pytest.approx(ref["objective"], rel=1e-6)


# ---------------------------------------------------------------- the optimum
@pytest.mark.slow
@pytest.mark.parametrize("min_sep", [0.0, 8.0])
def test_matches_brute_force(shapes, min_sep):
    for b in shapes:
        ref = brute_force(b, min_sep)
        r = exhaustive(b, min_separation_mm=min_sep)
        check(r, ref, int(b.count))
        assert r.violations == 0 and r.form_closure
        assert r.value == ref["opt"]  # bit for bit: the same float32 expressions
        assert r.objective == r.value
        assert r.top_fitness[0] == r.value and r.top_indices[0].tolist() == r.indices.tolist()


@pytest.mark.slow
def test_min_separation_is_respected(shapes):
    b = shapes[0]
    loose, tight = exhaustive(b), exhaustive(b, min_separation_mm=20.0)
    assert tight.n_feasible < loose.n_feasible
    p = np.asarray(b.points)[tight.indices]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(4, 1)]
    assert d.min() >= 20.0


@pytest.mark.slow
def test_tiles_agree(shapes):
    b = shapes[1]  # 63 points: tiles of 5 do not divide it (T = 32: test_top_k)
    ref = brute_force(b, 4.0)
    r = exhaustive(b, min_separation_mm=4.0, tile=5)
    check(r, ref, int(b.count))
    assert r.value == ref["opt"]


@pytest.mark.slow
def test_ties_go_to_the_lexicographically_smallest():
    b = rectangle()
    ref = brute_force(b)
    assert np.sum(ref["key"] == ref["opt"]) >= 2  # mirror images tie exactly
    r = exhaustive(b)
    check(r, ref, int(b.count))
    assert r.indices.tolist() == [1, 15, 17, 31]


@pytest.mark.slow
def test_top_k_and_large_tiles():
    b = rectangle()
    ref = brute_force(b)
    r = exhaustive(b, top_k=5, tile=32)  # 32 points: one box, three words a triple
    check(r, ref, int(b.count))
    best5 = ref["order"][:5]
    assert r.top_indices.tolist() == ref["quads"][best5].tolist()
    np.testing.assert_array_equal(r.top_fitness, ref["key"][best5])
    assert r.indices.tolist() == r.top_indices[0].tolist()


# ---------------------------------------------------------------- constraints
@pytest.mark.slow
def test_collinear_closed_grasp_is_rejected():
    b, marks = two_prongs()
    b = b.repad(128)  # (52 points; the same points in the 128 bucket of the shapes: their programs)
    closed = paper_terms(b, jnp.array(marks))
    assert bool(closed.form_closure) and int(closed.violations) == 1  # only u2
    ref = brute_force(b)
    r = exhaustive(b)
    check(r, ref, int(b.count))
    out = exhaustive_program(b, jnp.float32(0.0), 16, "paper", 1)
    assert int(out["n_exact_boxes"]) >= 1  # decided by objective._terms itself


@pytest.mark.slow
def test_no_feasible_grasp_ranks_by_violations(shapes):
    b = shapes[2]
    ref = brute_force(b, 1e3)  # farther apart than the object is wide
    assert ref["n_feasible"] == 0
    r = exhaustive(b, min_separation_mm=1e3)
    check(r, ref, int(b.count))
    assert r.violations >= 1 and r.n_within_1pct == 0
    assert r.top_fitness[0] == ref["opt"]


@pytest.mark.slow
def test_exact_path_agrees_with_fast_path(shapes):
    b = shapes[0]
    fast = exhaustive_program(b, jnp.float32(4.0), 16, "paper", 1)
    slow = exhaustive_program(b, jnp.float32(4.0), 16, "paper", 1, True)
    assert int(slow["n_exact_boxes"]) == int(slow["n_boxes"])
    for name in ("indices", "top_fitness", "n_feasible", "n_within"):
        np.testing.assert_array_equal(np.asarray(fast[name]), np.asarray(slow[name]))


# ---------------------------------------------------------------- epsilon
@pytest.mark.slow
def test_epsilon_objective(shapes):
    for b in (shapes[0], shapes[2]):
        ref = brute_force(b, 0.0, "epsilon")
        r = exhaustive(b, "epsilon")
        assert r.n_feasible == ref["n_feasible"]
        assert r.epsilon == pytest.approx(float(ref["opt"]), rel=1e-6)
        # the optimum is unique here beyond float32 noise: the same quadruple
        second = np.sort(ref["key"])[-2]
        assert second < ref["opt"] * (1 - 1e-5)
        assert r.indices.tolist() == ref["best"].tolist()
        assert r.n_within_1pct == ref["within"]
        assert r.form_closure and r.violations == 0


# ---------------------------------------------------------------- compilation, counts
@pytest.mark.slow
def test_no_recompile_within_a_bucket(shapes, compiles):
    a, b = shapes[0], shapes[2]
    assert a.bucket == b.bucket and int(a.count) != int(b.count)
    exhaustive(a, min_separation_mm=1.0)
    with compiles() as compiled:
        r = exhaustive(b, min_separation_mm=3.0)
    assert len(compiled) == 0
    assert r.n_quadruples == math.comb(int(b.count), 4)


@pytest.mark.slow
def test_repadded_boundary_gives_the_same_answer(shapes):
    b = shapes[1]
    assert b.bucket == 64
    r64, r128 = exhaustive(b), exhaustive(b.repad(128))
    assert r64.indices.tolist() == r128.indices.tolist()
    assert (r64.n_feasible, r64.n_within_1pct, r64.value) == (r128.n_feasible, r128.n_within_1pct, r128.value)


def test_64_bit_counts():
    lo, hi = add_count(jnp.uint32(2**32 - 5), jnp.uint32(1), jnp.int32(7))
    assert (int(lo), int(hi)) == (2, 2)
    assert u64((lo, hi)) == 2 * 2**32 + 2


@pytest.mark.slow
def test_small_boundary():
    b = Boundary.from_points([[0, 0], [4, 0], [8, 0], [8, 4], [8, 8], [4, 8], [0, 8], [0, 4]], window=1)
    ref = brute_force(b)
    check(exhaustive(b, tile=5), ref, 8)
    check(exhaustive(b), ref, 8)


def test_rejects_bad_arguments(shapes):
    b = shapes[0]
    with pytest.raises(ValueError, match="objective"):
        exhaustive(b, "volume")
    with pytest.raises(ValueError, match="unbatched"):
        exhaustive(pad_boundaries([b, b]))
    for bad in (0, 33, 2.5):
        with pytest.raises(ValueError, match="tile"):
            exhaustive(b, tile=bad)
    with pytest.raises(ValueError, match="top_k"):
        exhaustive(b, top_k=0)
    with pytest.raises(ValueError, match="min_separation_mm"):
        exhaustive(b, min_separation_mm=-1.0)
    big = Boundary.from_points(np.c_[np.cos(np.linspace(0, 6.28, 1100, endpoint=False)),
                                     np.sin(np.linspace(0, 6.28, 1100, endpoint=False))] * 100)
    with pytest.raises(ValueError, match="bucket"):
        exhaustive(big)
    with pytest.raises(ValueError, match="larger tile"):  # too many boxes
        exhaustive(Boundary.from_points(np.asarray(big.points)[:600:2]), tile=2)


@pytest.mark.slow
def test_paper_bound_holds_on_every_feasible_quadruple(shapes):
    """boxes.paper_bounds (sign patterns), with the search's 1e-5 padding, >= the key of
    every feasible quadruple of its box (unpadded it can be an ulp short: XLA may turn the
    division by a constant into a product)."""
    from jaxgrasp.exact.boxes import paper_bounds

    b = shapes[1]
    tile, n = 8, int(b.count)
    ref = brute_force(b)
    n_tiles = -(-b.bucket // tile)
    take = np.arange(n_tiles * tile) % n
    boxes = np.array(list(itertools.combinations_with_replacement(range(n_tiles), 4)), np.int32)
    moments, graspable = np.asarray(b.moments)[take], np.asarray(b.graspable)[take]
    bounds = np.asarray(paper_bounds(jnp.asarray(moments), jnp.asarray(graspable), jnp.asarray(boxes), tile, 0.01))
    where = {tuple(box): q for q, box in enumerate(boxes.tolist())}
    feas = ref["feasible"]
    owner = np.array([where[tuple(t)] for t in (ref["quads"][feas] // tile).tolist()])
    assert np.all(ref["key"][feas] <= bounds[owner] + 1e-5 * np.abs(bounds[owner]))
    # tighter than the sign-blind bound (sum of the tiles' largest |m| over 0.01) somewhere
    am = np.abs(np.asarray(b.moments)[take]).reshape(n_tiles, tile).max(axis=1)
    blind = am[boxes].sum(axis=1) / np.float32(0.01)
    assert np.all(bounds <= blind * (1 + 1e-6)) and np.any(bounds < 0.5 * blind)


def test_best_unvisited_is_top_k_of_the_live_boxes():
    """The chunked lookup of the next boxes gives lax.top_k's ranks, ties and all, while
    enough live boxes are unvisited, and all the unvisited ones first otherwise."""
    from jaxgrasp.exact.order import BOUND_CHUNK, VISITED, best_unvisited

    rng = np.random.default_rng(0)
    fn = jax.jit(best_unvisited, static_argnums=1)
    cases = [(3 * BOUND_CHUNK, n_live, n_visited) for n_live, n_visited in (
        (3 * BOUND_CHUNK, 0), (2 * BOUND_CHUNK + 5, 300), (BOUND_CHUNK - 7, 0), (500, 400))]
    cases += [(BOUND_CHUNK // 2, BOUND_CHUNK // 2 - 3, 100)]  # one chunk: lax.top_k itself
    for n_slots, n_live, n_visited in cases:
        keys = rng.integers(0, 50, n_slots).astype(np.float32)  # many ties
        keys[n_live:] = VISITED
        keys[rng.choice(n_live, n_visited, replace=False)] = VISITED
        got = np.asarray(fn(jnp.asarray(keys), 256, jnp.int32(n_live)))
        want = np.asarray(jax.lax.top_k(jnp.asarray(keys), 256)[1])
        m = min(256, int(np.sum(keys != VISITED)))
        assert got[:m].tolist() == want[:m].tolist(), (n_live, n_visited)
