"""Robust form closure: grasps that stay in form closure under perception error.

The margin (``closure.robust_of_contacts``) is a sufficient condition, so the test that
matters is soundness: a grasp it calls robust must survive every perturbation of the
tolerance. Perturbations are drawn at random (normals turned, contacts slid along the
boundary with the boundary's own normal there, then turned) and checked with float64
cofactors.
"""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp.closure import Tolerance, robust_margin, tolerance, wrench_perturbation
from jaxgrasp.objective import paper_terms

EXACT = dict(normal_tolerance_deg=0.0, slide_tolerance_mm=0.0)
#: The bucket of ``polygon()`` (160 points): the GA and proof tests pad their smaller
#: boundaries to it (``repad``: the same points), so that a config's solves and an
#: objective's proofs run one compiled program.
BUCKET = 192


def ellipse(n=160, a=30.0, b=18.0):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.c_[a * np.cos(t), b * np.sin(t)]
    tangent = np.c_[-a * np.sin(t), b * np.cos(t)]
    normals = np.c_[-tangent[:, 1], tangent[:, 0]]
    return jg.Boundary.from_points(pts, normals=normals)


def polygon():
    v = jg.synthetic_suite(3, n_sequences=3, frames=1).vertices[2][0]
    return jg.Boundary.from_points(jg.shapes.sample_polygon(v, 1.0))


def _closed64(points, normals, centroid, rho):
    d = points - centroid
    m = d[:, 0] * normals[:, 1] - d[:, 1] * normals[:, 0]
    w = np.c_[normals, m / rho]
    c = np.array([(-1) ** i * np.linalg.det(np.delete(w, i, axis=0)) for i in range(4)])
    return bool(np.all(c > 0) or np.all(c < 0))


def _perturbed(b: jg.Boundary, idx, rng, angle, slide):
    """The grasp with every contact slid by up to ``slide`` mm along the boundary's polyline
    (its normal interpolated there) and then turned by up to ``angle`` rad."""
    n = int(b.count)
    pts, nrm = np.asarray(b.points, np.float64)[:n], np.asarray(b.normals, np.float64)[:n]
    seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    out_p, out_a = [], []
    for i in idx:
        s = rng.uniform(-slide, slide)
        j, left = int(i), abs(s)
        step = 1 if s >= 0 else -1
        while True:  # walk along the polyline
            k = (j + step) % n
            length = seg[j] if step > 0 else seg[k]
            if left <= length:
                t = left / length
                p = (1 - t) * pts[j] + t * pts[k]
                a = (1 - t) * nrm[j] + t * nrm[k]
                break
            left -= length
            j = k
        a = a / np.linalg.norm(a)
        th = rng.uniform(-angle, angle)
        a = np.array([a[0] * np.cos(th) - a[1] * np.sin(th), a[0] * np.sin(th) + a[1] * np.cos(th)])
        out_p.append(p)
        out_a.append(a)
    return np.array(out_p), np.array(out_a)


@pytest.mark.slow  # 40 perturbations of 60 grasps a shape, the robust programs compiled: ~4 s
@pytest.mark.parametrize("make", [ellipse, polygon])
def test_a_robust_grasp_survives_every_perturbation_drawn(make):
    b = make()
    n = int(b.count)
    rng = np.random.default_rng(7)
    angle_deg, slide = 4.0, 0.5
    quads = rng.integers(0, n, size=(40000, 4)).astype(np.int32)
    margin = np.asarray(robust_margin(b, jnp.asarray(quads), angle_deg, slide))
    robust = quads[margin > 0]
    assert len(robust) >= 20, len(robust)  # enough grasps to test, and
    assert (margin <= 0).sum() > 0  # the tolerance is not vacuous
    centroid, rho = np.asarray(b.centroid, np.float64), float(b.rho)
    for q in robust[:60]:
        for _ in range(40):
            p, a = _perturbed(b, q, rng, np.radians(angle_deg), slide)
            assert _closed64(p, a, centroid, rho), q.tolist()


def test_the_margin_shrinks_with_the_tolerance_and_is_epsilon_without_one():
    b = ellipse()
    q = jnp.asarray(np.random.default_rng(1).integers(0, 160, size=(500, 4)), jnp.int32)
    eps = np.asarray(jg.epsilon_quality(b, q))
    m0 = np.asarray(robust_margin(b, q, 0.0, 0.0))
    np.testing.assert_allclose(m0[eps > 0], eps[eps > 0], rtol=1e-6)
    previous = m0
    for angle, slide in ((1.0, 0.0), (2.0, 0.25), (5.0, 0.5), (10.0, 1.0)):
        m = np.asarray(robust_margin(b, q, angle, slide))
        assert np.all(m <= previous + 1e-7)
        previous = m
    assert float(wrench_perturbation(0.0, 30.0, Tolerance(0.0, 0.0))) == 0.0


@pytest.mark.slow
def test_robust_feasibility_in_the_objective_and_the_ga():
    b = polygon()
    tol = tolerance(3.0, 0.5)
    q = jnp.asarray(np.random.default_rng(2).integers(0, int(b.count), size=(3000, 4)), jnp.int32)
    exact = paper_terms(b, q)
    robust = paper_terms(b, q, robust=tol)
    margin = np.asarray(robust_margin(b, q, 3.0, 0.5))
    ok_exact, ok_robust = np.asarray(exact.violations) == 0, np.asarray(robust.violations) == 0
    assert np.all(ok_exact[ok_robust])  # robust implies feasible
    np.testing.assert_array_equal(ok_robust, ok_exact & (margin > 0))
    np.testing.assert_array_equal(np.asarray(robust.form_closure), np.asarray(exact.form_closure))
    # the GA's answer under the default tolerance is robust, and reports its margin
    r = jg.solve(b, jg.GAConfig(stall_generations=200), jax.random.key(0))
    assert int(r.violations) == 0 and float(r.robust_margin) > 0
    assert float(r.robust_margin) == pytest.approx(float(robust_margin(b, r.indices, 3.0, 0.5)), abs=1e-6)
    # the paper's GA has no margin: it reports epsilon
    p = jg.solve(b, jg.GAConfig.paper().replace(stall_generations=200), jax.random.key(0))
    assert float(p.robust_margin) == float(p.epsilon)


@pytest.mark.slow
def test_a_disc_has_no_grasp_in_form_closure():
    """Every normal of a disc passes through its centre: no frictionless grasp of a true disc
    is in form closure. A disc with true normals has none, robust or not, and the GA reports
    none (tests/test_real_object.py: the pixel model of a rendered disc gets one)."""
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    disc = jg.Boundary.from_points(np.c_[25 * np.cos(t), 25 * np.sin(t)],
                                   normals=-np.c_[np.cos(t), np.sin(t)]).repad(BUCKET)
    r = jg.solve(disc, jg.GAConfig(stall_generations=100), jax.random.key(0))
    assert int(r.violations) > 0
    ex = jg.exhaustive(disc, normal_tolerance_deg=3.0, slide_tolerance_mm=0.5)
    assert ex.n_feasible == 0


@pytest.mark.slow
def test_exhaustive_with_a_margin_is_brute_force():
    b = jg.Boundary.from_points(jg.shapes.sample_polygon(jg.synthetic_suite(5, n_sequences=2, frames=1)
                                                         .vertices[1][0], 3.0)).repad(BUCKET)
    n = int(b.count)
    quads = np.array(list(itertools.combinations(range(n), 4)), np.int32)
    terms = jax.jit(lambda b, q: paper_terms(b, q, robust=tolerance(3.0, 0.5)))(b, jnp.asarray(quads))
    feasible = np.asarray(terms.violations) == 0
    value = np.where(feasible, np.asarray(terms.value), -np.inf)
    r = jg.exhaustive(b, normal_tolerance_deg=3.0, slide_tolerance_mm=0.5)
    assert r.n_feasible == int(feasible.sum()) > 0
    assert r.value == float(value.max()) and r.indices.tolist() == quads[int(np.argmax(value))].tolist()
    assert r.robust_margin > 0
    plain = jg.exhaustive(b)
    assert plain.n_feasible > r.n_feasible and plain.value >= r.value


@pytest.mark.slow
def test_the_ga_maximises_epsilon_when_asked():
    v = jg.synthetic_suite(1, n_sequences=3, frames=1).vertices[2][0]
    b = jg.Boundary.from_points(jg.shapes.sample_polygon(v, 2.0)).repad(BUCKET)
    cfg = jg.GAConfig(objective="epsilon", **EXACT)
    r = jg.solve(b, cfg, jax.random.key(0))
    best, paper = jg.exhaustive(b, objective="epsilon"), jg.exhaustive(b)
    assert best.epsilon > 1.5 * paper.epsilon  # the two objectives want different grasps here
    assert int(r.violations) == 0
    assert float(r.epsilon) >= best.epsilon * 0.99  # within 1% of the proven best epsilon
    with pytest.raises(ValueError, match="objective"):
        jg.GAConfig(objective="volume")


def test_tolerances_are_checked():
    with pytest.raises(ValueError, match="normal_tolerance_deg"):
        jg.GAConfig(normal_tolerance_deg=95.0)
    with pytest.raises(ValueError, match="slide_tolerance_mm"):
        jg.GAConfig(slide_tolerance_mm=jg.boundary.TURN_REACH_MM + 0.5)
    assert jg.ga.config.MAX_SLIDE_TOLERANCE_MM == jg.boundary.TURN_REACH_MM
    with pytest.raises(ValueError, match="slide_tolerance_mm"):
        jg.exhaustive(ellipse(64), slide_tolerance_mm=5.0)


def test_given_normals_follow_the_points_through_the_clean_up():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    pts = np.c_[10 * np.cos(t), 10 * np.sin(t)]
    inward = -pts / 10
    b = jg.Boundary.from_points(np.vstack([pts[:5], pts[4:5], pts[5:]])[::-1],  # a duplicate, clockwise
                                normals=np.vstack([inward[:5], inward[4:5], inward[5:]])[::-1])
    got = np.asarray(b.normals)[: int(b.count)]
    want = -np.asarray(b.points)[: int(b.count)] / 10
    np.testing.assert_allclose(got, want, atol=1e-5)
    rate = (2 * np.pi / 40) / (2 * 10 * np.sin(np.pi / 40))  # the turn between points over their chord
    np.testing.assert_allclose(np.asarray(b.turn_rate)[:40], rate, rtol=1e-5)
    with pytest.raises(ValueError, match="inward"):
        jg.Boundary.from_points(pts, normals=-inward)
    with pytest.raises(ValueError, match="shape"):
        jg.Boundary.from_points(pts, normals=inward[:10])
