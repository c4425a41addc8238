"""Tests for jaxgrasp.objective: the paper's eq. 2 and its constraints u1..u4.

Hand-made grasps on a 40 mm square sampled at 1 mm (centroid (20, 20)): a contact on
the bottom side at x has inward normal (0, 1) and moment m = x - 20; on the top side
m = 20 - x; on the left side m = 20 - y; on the right side m = y - 20 (m > 0 is CCW).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgrasp.boundary import Boundary
from jaxgrasp.closure import form_closure
from jaxgrasp.objective import PAPER_EPS, PAPER_PENALTY, paper_objective, paper_terms
from jaxgrasp.shapes import synthetic_suite

S = 40


def square_points(side=S):
    s = side
    bottom = [(x, 0) for x in range(s)]
    right = [(s, y) for y in range(s)]
    top = [(s - x, s) for x in range(s)]
    left = [(0, s - y) for y in range(s)]
    return np.array(bottom + right + top + left, float)


def idx(side, t, s=S):
    """Index of the square's point on a side at x = t (bottom/top) or y = t (left/right)."""
    return {"bottom": t, "right": s + t, "top": 2 * s + (s - t), "left": 3 * s + (s - t)}[side]


def moment(side, t):
    return {"bottom": t - 20, "top": 20 - t, "left": 20 - t, "right": t - 20}[side]


@pytest.fixture(scope="module")
def square():
    b = Boundary.from_points(square_points(), window=3)
    np.testing.assert_allclose(np.asarray(b.centroid), [20, 20], atol=1e-5)
    return b


def grasp(contacts):
    return jnp.asarray([idx(side, t) for side, t in contacts], jnp.int32)


def formula(moments):
    """The paper's value (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01), float64."""
    m = np.asarray(moments, np.float64)
    return np.abs(m).sum() / ((m < 0).sum() - (m > 0).sum() + PAPER_EPS)


def evaluate(b, q, **kw):
    t = paper_terms(b, q, **kw)
    return float(paper_objective(b, q, **kw)), float(t.value), int(t.violations), bool(t.form_closure)


# ---------------------------------------------------------------- feasible values
MIXED_2_2 = [("bottom", 10), ("top", 30), ("left", 10), ("right", 30)]  # m = -10, -10, +10, +10


def test_balanced_2_2_grasp_is_sum_of_moments_over_001(square):
    q = grasp(MIXED_2_2)
    np.testing.assert_allclose(np.asarray(square.moments)[np.asarray(q)], [-10, -10, 10, 10], atol=1e-4)
    obj, value, violations, closed = evaluate(square, q)
    assert closed and violations == 0
    assert value == pytest.approx(40 / 0.01, rel=1e-6)
    assert obj == value  # feasible: no penalty added, the value itself


@pytest.mark.parametrize(
    "contacts, n_cw, n_ccw",
    [
        # other balanced 2-2 grasps
        ([("bottom", 5), ("top", 28), ("left", 12), ("right", 35)], 2, 2),
        ([("bottom", 14), ("top", 22), ("left", 4), ("right", 24)], 2, 2),
        # 3 clockwise, 1 counter-clockwise: alpha = (0.3, 0.3, 1, 1) balances the moments
        ([("bottom", 10), ("top", 30), ("left", 30), ("right", 36)], 3, 1),
        # 1 clockwise, 3 counter-clockwise: the denominator is -1.99, the value negative
        ([("bottom", 30), ("top", 10), ("left", 10), ("right", 4)], 1, 3),
    ],
)
def test_feasible_values_follow_the_formula(square, contacts, n_cw, n_ccw):
    q = grasp(contacts)
    m = [moment(side, t) for side, t in contacts]
    np.testing.assert_allclose(np.asarray(square.moments)[np.asarray(q)], m, atol=1e-4)
    assert (np.array(m) < 0).sum() == n_cw and (np.array(m) > 0).sum() == n_ccw
    obj, value, violations, closed = evaluate(square, q)
    assert closed and violations == 0, (violations, closed)
    assert value == pytest.approx(formula(m), rel=1e-6)
    assert obj == value
    if (n_cw, n_ccw) == (1, 3):
        assert obj < 0  # the paper's formula ranks such feasible grasps below 3-1 and 2-2 ones


# ---------------------------------------------------------------- constraints
def test_u1_repeated_contact(square):
    # the same contact twice, also as i and i + N (indices are taken modulo N)
    for q in ([idx("bottom", 10), idx("bottom", 10), idx("top", 30), idx("left", 10)],
              [idx("bottom", 10), idx("bottom", 10) + 4 * S, idx("top", 30), idx("left", 10)]):
        obj, value, violations, closed = evaluate(square, jnp.asarray(q))
        # moments -10, -10, -10, +10: both senses; u1 and u4 (three distinct contacts)
        assert not closed and violations == 2
        assert obj == pytest.approx(2 * PAPER_PENALTY, rel=1e-6)


def test_u1_min_separation(square, compiles):
    q = grasp(MIXED_2_2)  # closest pairs: (10,0)-(0,10) and (30,40)-(40,30), 14.14 mm apart
    for sep, expect in ((0.0, 0), (14.0, 0), (14.2, 1), (30.0, 1)):
        obj, value, violations, closed = evaluate(square, q, min_separation_mm=sep)
        assert closed and violations == expect, sep
        assert value == pytest.approx(4000.0, rel=1e-6)
        assert obj == (value if expect == 0 else pytest.approx(PAPER_PENALTY, rel=1e-6))
    # a traced separation: one compilation, both answers
    f = jax.jit(lambda b, q, s: paper_terms(b, q, min_separation_mm=s).violations)
    with compiles() as compiled:
        assert int(f(square, q, 14.0)) == 0 and int(f(square, q, 14.2)) == 1
    assert len(compiled) == 1


def test_u3_moments_of_one_sign(square):
    pinwheel = grasp([("bottom", 30), ("right", 30), ("top", 10), ("left", 10)])  # all +10
    obj, value, violations, closed = evaluate(square, pinwheel)
    assert not closed and violations == 2  # u3 and u4 (one sense cannot be in closure)
    assert value == pytest.approx(40 / (0 - 4 + 0.01), rel=1e-6)
    assert obj == pytest.approx(2 * PAPER_PENALTY, rel=1e-6)
    midpoints = grasp([("bottom", 20), ("right", 20), ("top", 20), ("left", 20)])  # all 0
    obj, value, violations, closed = evaluate(square, midpoints)
    assert not closed and violations == 2 and abs(value) < 1e-2  # no sense at all: u3, u4


def test_u4_alone_both_senses_but_no_closure(square):
    # all four normals vertical: the square slides sideways; moments -10, +10, +10, -10
    q = grasp([("bottom", 10), ("bottom", 30), ("top", 10), ("top", 30)])
    obj, value, violations, closed = evaluate(square, q)
    assert not closed and violations == 1
    assert value == pytest.approx(4000.0, rel=1e-6)
    assert obj == pytest.approx(PAPER_PENALTY, rel=1e-6)
    assert not bool(form_closure(square, q))


def test_u2_collinear_contacts(square):
    q = grasp([("bottom", 5), ("bottom", 10), ("bottom", 30), ("bottom", 35)])  # -15 -10 10 15
    obj, value, violations, closed = evaluate(square, q)
    assert not closed and violations == 2  # u2 and u4
    # the same moments off one line: only u4
    q2 = grasp([("bottom", 5), ("bottom", 10), ("top", 10), ("top", 5)])  # -15 -10 10 15
    assert evaluate(square, q2)[2] == 1


def test_penalty_is_minus_1e20_per_violation_and_orders_by_count(square):
    cases = {
        0: grasp(MIXED_2_2),
        1: grasp([("bottom", 10), ("bottom", 30), ("top", 10), ("top", 30)]),  # u4
        2: grasp([("bottom", 30), ("right", 30), ("top", 10), ("left", 10)]),  # u3 u4
        3: jnp.asarray([idx("bottom", 30)] * 2 + [idx("right", 30), idx("top", 10)]),  # u1 u3 u4
        4: jnp.asarray([idx("bottom", 5)] * 2 + [idx("bottom", 10), idx("bottom", 15)]),  # all four
    }
    got = {}
    for k, q in cases.items():
        obj, value, violations, _ = evaluate(square, q)
        assert violations == k, k
        got[k] = obj
        if k:
            assert obj == pytest.approx(k * PAPER_PENALTY, rel=1e-6)
            assert obj == np.float32(value) + np.float32(k * PAPER_PENALTY)
    assert got[0] > got[1] > got[2] > got[3] > got[4]
    assert PAPER_PENALTY == -1e20


# ---------------------------------------------------------------- on the synthetic suite
@pytest.fixture(scope="module")
def suite_sample():
    suite = synthetic_suite(0, n_sequences=6, frames=3)
    rng = np.random.default_rng(11)
    out = []
    for pts in suite.shapes()[::2]:
        b = Boundary.from_points(pts)
        out.append((b, rng.integers(0, len(pts), size=(3000, 4)).astype(np.int32)))
    return out


@pytest.mark.slow
def test_feasible_values_are_exact_and_ordered(suite_sample):
    n_feasible = 0
    for b, quads in suite_sample:
        q = jnp.asarray(quads)
        t = paper_terms(b, q)
        obj = np.asarray(paper_objective(b, q))
        value = np.asarray(t.value)
        feas = np.asarray(t.violations) == 0
        m32 = np.asarray(b.moments)[quads % int(b.count)]  # float32, as the kernel sees them
        # the float32 formula, term by term in the paper's order
        total = np.abs(m32[:, 0]) + np.abs(m32[:, 1]) + np.abs(m32[:, 2]) + np.abs(m32[:, 3])
        denom = ((m32 < 0).sum(1) - (m32 > 0).sum(1)).astype(np.float32) + np.float32(PAPER_EPS)
        np.testing.assert_array_equal(value, total / denom)
        np.testing.assert_array_equal(obj[feas], value[feas])  # exact: no penalty mixed in
        # and the float64 formula to float32 rounding
        m64 = m32.astype(np.float64)
        ref = np.abs(m64).sum(1) / ((m64 < 0).sum(1) - (m64 > 0).sum(1) + 0.01)
        np.testing.assert_allclose(value, ref, rtol=1e-6)
        # order: among feasible grasps, paper_objective orders as the float64 formula
        f, r = obj[feas], ref[feas]
        assert len(f) >= 5
        i, j = np.triu_indices(len(f), 1)
        clear = np.abs(r[i] - r[j]) > 1e-5 * np.maximum(np.abs(r[i]), np.abs(r[j]))
        assert np.all(np.sign(f[i] - f[j])[clear] == np.sign(r[i] - r[j])[clear])
        # every infeasible grasp ranks below every feasible one
        if (~feas).any():
            assert obj[~feas].max() < obj[feas].min()
        n_feasible += feas.sum()
    assert n_feasible >= 100


@pytest.mark.slow
def test_paper_terms_and_paper_objective_agree(suite_sample):
    for b, quads in suite_sample[:3]:
        q = jnp.asarray(quads)
        t = paper_terms(b, q)
        obj = np.asarray(paper_objective(b, q))
        viol, value = np.asarray(t.violations), np.asarray(t.value)
        assert set(np.unique(viol)) <= {0, 1, 2, 3, 4} and len(np.unique(viol)) >= 2
        expect = np.where(viol == 0, value, value.astype(np.float32) + (viol * np.float32(-1e20)).astype(np.float32))
        np.testing.assert_array_equal(obj, expect.astype(np.float32))
        np.testing.assert_array_equal(np.asarray(t.form_closure), np.asarray(form_closure(b, q)))
        np.testing.assert_array_equal(viol == 0, obj > -1e19)
