"""Tests for experiments/_baselines.py: the numpy objective against the JAX kernels, and
smoke tests of the PyGAD / DEAP / evosax baselines.

The numpy objective (float64, written from docs/design.md, 3x3 determinants by
numpy.linalg.det) is an independent cross-check of jaxgrasp.paper_terms / paper_objective
(float32, cofactors expanded from 2x2 minors). They must agree exactly on feasibility and
form closure and within 1e-4 on the value. The violation count can differ in one place
only: u2 (all four contacts collinear, |cross| <= 1e-6 * max d^2) of contacts a few mm
apart on one straight side, whose float32-stored points leave the line by ~1e-6 mm so that
the test sits at the rounding level of both implementations; quadruples whose numpy
ratio max|cross| / (1e-6 max d^2) lies within 5% of 1 are excluded from the count check
(such grasps violate u4 anyway).
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp.boundary import Boundary
from jaxgrasp.shapes import synthetic_suite

_PATH = Path(__file__).resolve().parents[1] / "experiments" / "_baselines.py"
_spec = importlib.util.spec_from_file_location("_baselines", _PATH)
B = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("_baselines", B)
_spec.loader.exec_module(B)

_terms = jax.jit(jg.paper_terms)
_obj = jax.jit(jg.paper_objective)
COLLINEAR_BAND = 0.05


@pytest.fixture(scope="module")
def shapes():
    suite = synthetic_suite(0, n_sequences=3, frames=3)  # rectangles, triangles, polygons
    batch = suite.boundaries()
    return [batch.select(i) for i in range(len(suite))]


def _quadruples(rng, n):
    """Random quadruples, clustered ones (near-collinear on a side, duplicates), and
    indices outside [0, N) (taken mod N)."""
    k = rng.integers(0, n, 1500)
    return np.concatenate([
        rng.integers(0, n, (4000, 4)),
        k[:, None] + np.array([0, 1, 2, 3]),
        k[:, None] + rng.integers(0, 12, (1500, 4)),
        rng.integers(-3 * n, 3 * n, (1000, 4)),
    ])


def _collinear_ratio(nb, q):
    p = nb.points[np.mod(q, nb.count)]
    i, j, k = B._TRIPLES
    e1, e2 = p[:, j] - p[:, i], p[:, k] - p[:, i]
    cross = np.abs(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]).max(axis=1)
    a, b = B._PAIRS
    d2 = ((p[:, a] - p[:, b]) ** 2).sum(-1).max(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return cross / (B.COLLINEAR_RTOL * d2)


@pytest.mark.parametrize("min_sep", [0.0, 3.0])
def test_numpy_objective_matches_jax(shapes, min_sep):
    rng = np.random.default_rng(42)
    feasible = excluded = total = 0
    for b in shapes:
        nb = B.NumpyBoundary.from_boundary(b)
        q = _quadruples(rng, nb.count)
        tj = _terms(b, jnp.asarray(q, jnp.int32), min_separation_mm=min_sep)
        tn = B.paper_terms_np(nb, q, min_separation_mm=min_sep)
        vj = np.asarray(tj.violations)
        np.testing.assert_array_equal(np.asarray(tj.form_closure), tn.form_closure)
        np.testing.assert_array_equal(vj == 0, tn.violations == 0)
        np.testing.assert_allclose(np.asarray(tj.value, np.float64), tn.value, rtol=1e-4, atol=1e-6)
        borderline = np.abs(_collinear_ratio(nb, q) - 1.0) < COLLINEAR_BAND
        differ = vj != tn.violations
        assert not np.any(differ & ~borderline), q[differ & ~borderline][:5]
        # where they differ, it is u2 alone, by one
        assert np.all(np.abs(vj[differ] - tn.violations[differ]) == 1)
        excluded += int(borderline.sum())
        total += len(q)
        ok = tn.violations == 0
        feasible += int(ok.sum())

        fj = np.asarray(_obj(b, jnp.asarray(q, jnp.int32), min_separation_mm=min_sep), np.float64)
        fn = B.paper_objective_np(nb, q, min_separation_mm=min_sep)
        np.testing.assert_allclose(fj[ok], fn[ok], rtol=1e-4)
        keep = ~borderline & ~ok
        np.testing.assert_allclose(fj[keep] / B.PAPER_PENALTY, tn.violations[keep], rtol=1e-6)
    assert feasible > 300  # the comparison covers feasible grasps
    assert excluded < 0.01 * total


def test_stored_geometry_matches_its_definition(shapes):
    for b in shapes:
        nb = B.NumpyBoundary.from_boundary(b)
        np.testing.assert_allclose(nb.recomputed_moments(), nb.moments, atol=1e-4)
        rho = np.max(np.linalg.norm(nb.points - nb.centroid, axis=1))
        np.testing.assert_allclose(rho, nb.rho, rtol=1e-5)


def test_numpy_objective_hand_cases():
    sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    nb = B.NumpyBoundary.from_boundary(sq)
    t = B.paper_terms_np(nb, np.array([[1, 3, 5, 7], [1, 1, 5, 7], [1, 9, 5, 7]]))
    # edge midpoints: no moments (u3), the square can rotate (u4)
    assert t.u[0].tolist() == [False, False, True, True]
    # a repeated contact (also modulo N: 9 = 1 mod 8)
    assert t.u[1, 0] and t.u[2, 0]
    assert B.paper_objective_np(nb, np.array([1, 3, 5, 7])) == pytest.approx(-2e20)
    assert float(_obj(sq, jnp.array([1, 3, 5, 7]))) == pytest.approx(-2e20)
    # four collinear contacts on one side (a bigger square, points every mm)
    big = Boundary.from_points([[x, 0] for x in range(10)] + [[10, y] for y in range(10)]
                               + [[10 - x, 10] for x in range(10)] + [[0, 10 - y] for y in range(10)])
    nbb = B.NumpyBoundary.from_boundary(big)
    assert B.paper_terms_np(nbb, np.array([1, 3, 6, 8])).u[1]
    assert not B.paper_terms_np(nbb, np.array([1, 3, 6, 12])).u[1]
    # the zero-penalty fitness keeps feasible values and zeroes the rest
    f = B.fitness_np(nb, np.array([[1, 3, 5, 7]]), "zero")
    assert f.tolist() == [0.0]
    with pytest.raises(ValueError):
        B.fitness_np(nb, np.array([[1, 3, 5, 7]]), "nope")


@pytest.mark.parametrize("library", ["pygad", "deap"])
@pytest.mark.parametrize("penalty", ["paper", "zero"])
def test_baseline_smoke(shapes, library, penalty):
    pytest.importorskip(library)
    nb = B.NumpyBoundary.from_boundary(shapes[0])
    r = B.BASELINES[library](nb, 0, penalty, max_generations=40, stall_generations=15)
    assert r.library == library and r.penalty == penalty
    assert 1 <= r.generations <= 40
    assert r.stop_reason in ("stall", "max_generations")
    assert all(0 <= i < nb.count for i in r.indices) and r.indices == sorted(r.indices)
    t = B.paper_terms_np(nb, np.array(r.indices))
    assert r.violations == int(t.violations) and r.value == pytest.approx(float(t.value))


def test_deap_elitism_keeps_the_best(shapes):
    pytest.importorskip("deap")
    nb = B.NumpyBoundary.from_boundary(shapes[1])
    short = B.run_deap(nb, 3, "zero", max_generations=30, stall_generations=1000)
    longer = B.run_deap(nb, 3, "zero", max_generations=200, stall_generations=1000)
    assert short.stop_reason == "max_generations" and short.generations == 30
    assert longer.generations == 200
    assert longer.objective >= short.objective  # same seed: the first 30 generations agree


@pytest.mark.slow  # SimpleGA's and exhaustive's compiles: ~5-15 s on 2 cores
def test_evosax_baseline(shapes):
    """evosax's SimpleGA on the project's fitness: a valid grasp, the generations asked for,
    a finite gap to the exhaustive optimum, and the same result from the same seed."""
    pytest.importorskip("evosax", reason="evosax is not installed (pip install -e '.[bench]')")
    gaps = []
    for b in shapes[:2]:
        nb = B.NumpyBoundary.from_boundary(b)
        r = B.run_evosax(nb, 0, boundary=b, generations=150, repeats=1)
        assert r.library == "evosax" and r.penalty == "paper" and r.stop_reason == "fixed_generations"
        assert r.generations == 150 and r.seconds > 0 and r.first_call_s > 0
        assert all(0 <= i < nb.count for i in r.indices) and r.indices == sorted(r.indices)
        t = B.paper_terms_np(nb, np.array(r.indices))
        assert r.violations == int(t.violations) == 0  # feasible on these small shapes
        assert r.value == pytest.approx(float(t.value))
        opt = jg.exhaustive(b)
        assert int(opt.violations) == 0
        gap = 1.0 - r.value / float(opt.value)
        assert np.isfinite(gap) and -1e-4 <= gap < 1.0
        gaps.append(gap)
        again = B.run_evosax(nb, 0, boundary=b, generations=150, repeats=0)
        assert again.indices == r.indices
    with pytest.raises(ValueError):
        B.run_evosax(nb, 0, "zero", boundary=shapes[0], generations=10)
