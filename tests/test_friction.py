"""Tests for jaxgrasp.friction: frictional force closure, Ferrari-Canny L1 and L-infinity,
the grasp wrench space volume and the robust margin.

The oracle is scipy on the kernel's own float32 edge wrenches, in float64, independent of the
kernels' support-function formulation: force closure by a linear programme (HiGHS: max t s.t.
W alpha = 0, sum alpha = 1, alpha >= t, and rank W = 3), L1 epsilon and volume by
scipy.spatial.ConvexHull of the wrenches, L-infinity by ConvexHull of the 3^k sums of
{0, w_i^+, w_i^-}. Closure is compared except where the oracle's epsilon is in (0, BAND]
(within 10x of FRICTION_CLOSURE_TOL: there the threshold decides). Epsilons agree to 1e-5
relative or EPS_ATOL absolute: a float32 dot product of unit-size wrenches rounds to ~1e-7,
so a small epsilon cannot be closer than that (benchmark: experiments/bench_friction.py).
"""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

import jaxgrasp as jg
from jaxgrasp import friction as F
from jaxgrasp.boundary import Boundary, pad_boundaries
from jaxgrasp.shapes import synthetic_suite

KS = (2, 3, 4)
MUS = (0.0, 0.1, 0.3, 0.5, 1.0)
BAND = 10 * F.FRICTION_CLOSURE_TOL
RTOL = 1e-5
EPS_ATOL = 2.5e-7  # two float32 ulps of 1: the rounding of a dot product of unit-size wrenches
SHAPES = (3, 44, 85, 126, 167)  # the benchmark holds out others


# ---------------------------------------------------------------- the oracle (float64)
def lp_closure(w: np.ndarray) -> bool:
    """Rank 3 and a strictly positive null combination of the wrenches (n, 3)."""
    n = len(w)
    if n < 4 or np.linalg.svd(w, compute_uv=False)[-1] <= 1e-7:
        return False
    c = np.zeros(n + 1)
    c[-1] = -1.0
    a_eq = np.zeros((4, n + 1))
    a_eq[:3, :n], a_eq[3, :n] = w.T, 1.0
    res = linprog(c, A_ub=np.hstack([-np.eye(n), np.ones((n, 1))]), b_ub=np.zeros(n), A_eq=a_eq,
                  b_eq=[0, 0, 0, 1], bounds=[(0, None)] * n + [(None, 1)], method="highs")
    return bool(res.status == 0 and -res.fun > 1e-9)


def hull_eps(points: np.ndarray) -> float:
    try:
        off = ConvexHull(points).equations[:, 3]
    except QhullError:
        return 0.0
    return float(-off.max()) if np.all(off < 0) else 0.0


def hull_volume(points: np.ndarray) -> float:
    try:
        return float(ConvexHull(points).volume)
    except QhullError:
        return 0.0


def minkowski_points(w: np.ndarray) -> np.ndarray:
    return np.array([sum(c) for c in itertools.product(*[[np.zeros(3), wi[0], wi[1]] for wi in w])])


def _all_kernels(b, q, mu):
    """Every kernel on the same wrenches, in one program (one L1 graph: compile time)."""
    w = F.friction_wrenches(b, q, mu)
    return (F.force_closure_of_wrenches(w), F.ferrari_canny_l1_of_wrenches(w), F.ferrari_canny_linf_of_wrenches(w),
            F.gws_volume_of_wrenches(w), w)


_all = jax.jit(_all_kernels)


@pytest.fixture(scope="module")
def suite():
    return synthetic_suite(0)


def _oracle_rows(suite, ks, seed):
    """Random grasps (k x mu cells of 20, over five shapes): kernels and oracle."""
    shapes = suite.shapes()
    rng = np.random.default_rng(seed)
    rows = []
    for k in ks:
        for s in SHAPES:
            b = Boundary.from_points(shapes[s])
            q = rng.integers(0, int(b.count), (4 * len(MUS), k))
            for t, mu in enumerate(MUS):
                out = [np.asarray(x) for x in _all(b, jnp.asarray(q, jnp.int32), jnp.float32(mu))]
                for i in range(4 * t, 4 * t + 4):
                    w = out[4][i].astype(np.float64)
                    pts = w.reshape(-1, 3)
                    eps = hull_eps(pts)
                    rows.append(dict(k=k, mu=mu, closed=bool(out[0][i]), e1=float(out[1][i]), einf=float(out[2][i]),
                                     vol=float(out[3][i]), lp=lp_closure(pts), eps=eps, w=w,
                                     einf_ref=hull_eps(minkowski_points(w)) if eps > 0 else 0.0,
                                     vol_ref=hull_volume(pts)))
    return rows


@pytest.fixture(scope="module", params=[pytest.param((2, 3), id="k2-3", marks=pytest.mark.slow),
                                        pytest.param((4,), id="k4", marks=pytest.mark.slow)])
def oracle_rows(suite, request):
    """200 grasps with two and three fingers, 100 with four; both slow (the oracle LPs and
    the programs: ~7 s of the dev loop for k = 2, 3; the 56-triple L1 program of k = 4
    compiles for ~10 s on the loaded 2-core machine)."""
    return _oracle_rows(suite, request.param, 27 + len(request.param))


def test_force_closure_agrees_with_lp(oracle_rows):
    rows = oracle_rows
    near = [r for r in rows if 0 < r["eps"] <= BAND]
    compared = [r for r in rows if not 0 < r["eps"] <= BAND]
    bad = [(r["k"], r["mu"], r["closed"], r["lp"], r["eps"]) for r in compared if r["closed"] != r["lp"]]
    assert not bad, f"{len(bad)} disagreements, e.g. {bad[:5]}"
    assert len(near) <= 0.02 * len(rows)
    # teeth: both answers occur, closure in every frictional k, never for < 4 frictionless fingers
    assert sum(r["closed"] for r in compared) >= 20 and sum(not r["closed"] for r in compared) >= 30
    for k in {r["k"] for r in rows}:
        assert any(r["closed"] for r in compared if r["k"] == k and r["mu"] > 0)
    assert not any(r["closed"] for r in rows if r["k"] < 4 and r["mu"] == 0)  # k frictionless wrenches, k < 4


def test_epsilons_match_convex_hulls(oracle_rows):
    closed = [r for r in oracle_rows if r["closed"] and r["lp"]]
    assert len(closed) >= 20
    e1, ref = np.array([r["e1"] for r in closed]), np.array([r["eps"] for r in closed])
    np.testing.assert_allclose(e1, ref, rtol=RTOL, atol=EPS_ATOL)
    einf, ref_inf = np.array([r["einf"] for r in closed]), np.array([r["einf_ref"] for r in closed])
    np.testing.assert_allclose(einf, ref_inf, rtol=RTOL, atol=EPS_ATOL)
    assert np.all(einf >= e1 - EPS_ATOL)  # each contact's force <= 1 allows more than their sum <= 1
    assert all(r["e1"] == 0.0 and r["einf"] == 0.0 for r in oracle_rows if not r["closed"])


def test_volume_matches_convex_hull(oracle_rows):
    vol, ref = np.array([r["vol"] for r in oracle_rows]), np.array([r["vol_ref"] for r in oracle_rows])
    assert np.sum(ref > 1e-3) >= 0.5 * len(ref)
    np.testing.assert_allclose(vol, ref, rtol=2e-5, atol=1e-6)


# ---------------------------------------------------------------- k = 4, mu = 0: today's kernels
def _frictionless_vs_today(suite, kernel):
    """``kernel(b, q)`` -> (closure, eps) of four contacts against form_closure and
    epsilon_quality on 8,000 random grasps of four synthetic shapes: closure identical except
    near the thresholds (a cofactor or an epsilon within 10x of the 1e-5 tolerances)."""
    shapes = suite.shapes()
    rng = np.random.default_rng(4)
    today = jax.jit(lambda b, q: (jg.form_closure(b, q), jg.epsilon_quality(b, q), jg.closure_cofactors(b, q)))
    compared = closed = degenerate = 0
    for s in range(0, 200, 50):
        b = Boundary.from_points(shapes[s])
        q = jnp.asarray(rng.integers(0, int(b.count), (2000, 4)), jnp.int32)
        fc, eps = (np.asarray(x) for x in kernel(b, q))
        fc0, eps0, cof = (np.asarray(x) for x in today(b, q))
        near = (np.min(np.abs(cof), -1) <= BAND) | ((eps0 > 0) & (eps0 <= BAND)) | ((eps > 0) & (eps <= BAND))
        near &= fc | fc0
        degenerate += int(near.sum())
        np.testing.assert_array_equal(fc[~near], fc0[~near])
        both = fc & fc0
        np.testing.assert_allclose(eps[both], eps0[both], rtol=RTOL, atol=EPS_ATOL)
        assert np.all(eps[~fc] == 0)
        compared += int((~near).sum())
        closed += int(fc0[~near].sum())
    assert compared >= 7_500 and closed >= 200 and degenerate <= 0.01 * compared


@pytest.mark.slow  # (its kernels compile: ~2.3 s of CPU in the dev loop)
def test_frictionless_four_contacts_are_form_closure_and_epsilon(suite):
    """mu = 0 as a number: the frictionless variant (one wrench a contact)."""
    _frictionless_vs_today(suite, jax.jit(lambda b, q: (F.force_closure(b, q, 0.0), F.ferrari_canny_l1(b, q, 0.0))))


@pytest.mark.slow
def test_traced_zero_friction_is_form_closure_and_epsilon(suite):
    """mu = 0 traced: two coinciding edges a contact, the same answers (the 56-triple program)."""
    eps = jax.jit(F.ferrari_canny_l1)
    _frictionless_vs_today(suite, lambda b, q: (lambda e: (e > 0, e))(np.asarray(eps(b, q, jnp.float32(0.0)))))


# ---------------------------------------------------------------- known cases
def test_octahedron_and_cube():
    l1, vol = jax.jit(F.ferrari_canny_l1_of_wrenches), jax.jit(F.gws_volume_of_wrenches)
    octa = np.concatenate([np.eye(3), -np.eye(3)])[:, None, :]
    assert float(l1(octa)) == pytest.approx(1 / np.sqrt(3), rel=1e-6)
    assert float(vol(octa)) == pytest.approx(4 / 3, rel=1e-6)
    # the cube [-1, 1]^3 as four contacts' edge pairs: six square facets, four corners each
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    cube = corners.reshape(4, 2, 3)
    assert float(vol(cube)) == pytest.approx(8.0, rel=1e-6)
    # flat: every wrench on one plane
    flat = np.array([[[1.0, 0, 0], [0, 1.0, 0]], [[-1.0, 0, 0], [0, -1.0, 0]]])
    assert float(vol(flat)) == pytest.approx(0.0, abs=1e-7)
    assert not bool(jax.jit(F.force_closure_of_wrenches)(flat))


def test_square_pinch_closes_with_friction_only():
    side = 40
    pts = np.array([(x, 0) for x in range(side)] + [(side, y) for y in range(side)]
                   + [(side - x, side) for x in range(side)] + [(0, side - y) for y in range(side)], float)
    b = Boundary.from_points(pts, window=3)
    fc, l1 = jax.jit(F.force_closure), jax.jit(F.ferrari_canny_l1)
    pinch = jnp.array([20, 100])  # bottom and top midpoints: one line of action through the centroid
    assert not bool(jax.jit(lambda b, q: F.force_closure(b, q, 0.0))(b, pinch))
    assert not bool(fc(b, pinch, 0.0)) and bool(fc(b, pinch, 0.3))
    eps = [float(l1(b, pinch, mu)) for mu in (0.1, 0.3, 0.5, 1.0)]
    assert eps == sorted(eps) and eps[0] > 0  # a wider cone holds the old one: eps grows with mu
    off = jnp.array([5, 100])  # off the common normal by 15 mm of 40: needs mu > 15 / 40
    assert not bool(fc(b, off, 0.3)) and bool(fc(b, off, 0.5))


def test_raw_points_variant_matches_boundary_kernels(suite):
    b = Boundary.from_points(suite.shapes()[12])
    q = np.random.default_rng(1).integers(0, int(b.count), (200, 3))
    w = jax.jit(F.friction_wrenches)(b, jnp.asarray(q), 0.4)
    p, a = np.asarray(b.points)[q], np.asarray(b.normals)[q]
    w_raw = jax.jit(F.edge_wrenches)(p, a, 0.4, b.centroid, b.rho)
    np.testing.assert_allclose(w_raw, w, atol=1e-6)
    # and the float64 construction from the boundary's fields
    c = np.asarray(b.centroid, np.float64)
    t = np.stack([-a[..., 1], a[..., 0]], -1)
    for s, sign in enumerate((1.0, -1.0)):
        f = a + sign * 0.4 * t
        r = p - c
        ref = np.concatenate([f, ((r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0]) / float(b.rho))[..., None]], -1)
        np.testing.assert_allclose(np.asarray(w)[..., s, :], ref, atol=2e-6)
    np.testing.assert_allclose(jax.jit(F.ferrari_canny_l1_of_wrenches)(w),
                               jax.jit(F.ferrari_canny_l1)(b, jnp.asarray(q), 0.4), rtol=RTOL, atol=EPS_ATOL)


# ---------------------------------------------------------------- the robust margin
def _rotate(v, angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)


@pytest.mark.slow  # over 5 s (the quick loop's rule)
def test_margin_is_a_lower_bound_under_perturbation(suite):
    """Where the margin is positive, every sampled perturbation within the tolerances stays
    in closure (by the LP oracle) with an L1 epsilon of at least the margin (ConvexHull)."""
    b = Boundary.from_points(suite.shapes()[60])
    rng = np.random.default_rng(9)
    q = rng.integers(0, int(b.count), (3000, 3))
    p, a = np.asarray(b.points, np.float64)[q], np.asarray(b.normals, np.float64)[q]
    c, rho = np.asarray(b.centroid, np.float64), float(b.rho)
    mu, angle, slide, dmu = 0.6, 3.0, 0.5, 0.1
    margin_of = jax.jit(F.friction_margin_of_points)
    margin = np.asarray(margin_of(p, a, mu, c, rho, angle, slide, dmu))
    eps = np.asarray(margin_of(p, a, mu, c, rho, 0.0, 0.0, 0.0))
    assert np.all(margin <= eps)
    robust = np.flatnonzero(margin > 0)
    assert len(robust) >= 20
    checked, edges = 0, jax.jit(F.edge_wrenches)
    for i in robust[:40]:
        for _ in range(5):
            d = rng.uniform(-1, 1, 3) * np.deg2rad(angle)
            shift = rng.normal(size=(3, 2))
            shift *= (rng.uniform(0, 1, (3, 1)) * slide / np.linalg.norm(shift, axis=1, keepdims=True))
            mu_true = rng.uniform(mu - dmu, mu + 0.5)
            w = np.asarray(edges(p[i] + shift, _rotate(a[i], d), mu_true, c, rho), np.float64)
            pts = w.reshape(-1, 3)
            assert lp_closure(pts)
            assert hull_eps(pts) >= margin[i] - EPS_ATOL
            checked += 1
    assert checked >= 100
    # on a boundary (slides turn the normal): larger tolerances only lower the margin
    qj = jnp.asarray(q[:500])
    margin_on = jax.jit(F.friction_margin)
    m0 = np.asarray(margin_on(b, qj, mu, 0.0, 0.0, 0.0))
    m1 = np.asarray(margin_on(b, qj, mu, angle, slide, dmu))
    np.testing.assert_allclose(m0, np.asarray(jax.jit(F.ferrari_canny_l1)(b, qj, mu)), rtol=RTOL, atol=EPS_ATOL)
    assert np.all(m1 <= m0) and np.any(m1 > 0)
    # four frictionless contacts: at least closure.robust_margin (|p - c| where it uses rho)
    q4 = jnp.asarray(rng.integers(0, int(b.count), (2000, 4)), jnp.int32)
    ours = np.asarray(jax.jit(lambda b, q: F.friction_margin(b, q, 0.0, angle, slide))(b, q4))
    today = np.asarray(jax.jit(lambda b, q: jg.robust_margin(b, q, angle, slide))(b, q4))
    closed = np.asarray(jax.jit(jg.form_closure)(b, q4))
    assert np.all(ours[closed] >= today[closed] - EPS_ATOL) and np.sum(today[closed] > 0) >= 5


# ---------------------------------------------------------------- jit, vmap, shapes
@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_batched_shapes_and_vmap(suite):
    shapes = [suite.shapes()[i] for i in (0, 50, 101)]
    bs = pad_boundaries(shapes)
    q = jnp.asarray(np.random.default_rng(2).integers(0, 100, (3, 7, 5, 2)), jnp.int32)
    mu = jnp.linspace(0.0, 1.0, 5)  # one coefficient per grasp of the trailing axis
    for fn in (F.force_closure, F.ferrari_canny_l1, F.ferrari_canny_linf, F.gws_volume, F.friction_margin):
        out = jax.jit(jax.vmap(fn, in_axes=(0, 0, None)))(bs, q, mu)
        assert out.shape == (3, 7, 5)
        one = jax.jit(fn)(Boundary.from_points(shapes[1]), q[1], mu)
        np.testing.assert_allclose(out[1], one, rtol=1e-6, atol=1e-7)
    assert F.friction_wrenches(Boundary.from_points(shapes[0]), q[0], 0.2).shape == (7, 5, 2, 2, 3)
    w = F.edge_wrenches(np.zeros((6, 2, 2)), np.tile([0.0, 1.0], (6, 2, 1)), 0.1, [0.0, 0.0], 1.0)
    assert w.shape == (6, 2, 2, 3)
    for fn in (F.force_closure_of_wrenches, F.ferrari_canny_l1_of_wrenches, F.ferrari_canny_linf_of_wrenches,
               F.gws_volume_of_wrenches):
        assert jax.jit(fn)(w).shape == (6,)
    # one contact: never in closure, any mu
    b = Boundary.from_points(shapes[0])
    assert not np.asarray(jax.jit(F.force_closure)(b, jnp.arange(8)[:, None], 0.5)).any()


def test_bad_inputs_say_what_is_wrong(suite):
    b = Boundary.from_points(suite.shapes()[0])
    with pytest.raises(ValueError, match=r"indices must have shape \(\.\.\., k\) with k >= 1"):
        F.force_closure(b, jnp.zeros((5, 0), jnp.int32), 0.5)
    with pytest.raises(ValueError, match="friction coefficient mu must be >= 0"):
        F.ferrari_canny_l1(b, jnp.zeros((5, 3), jnp.int32), -0.1)
    with pytest.raises(ValueError, match="friction coefficient mu must be >= 0"):
        F.gws_volume(b, jnp.zeros((5, 3), jnp.int32), float("nan"))
    with pytest.raises(ValueError, match="friction-coefficient error dmu must be >= 0"):
        F.friction_margin(b, jnp.zeros((5, 3), jnp.int32), 0.5, dmu=-1.0)
    with pytest.raises(ValueError, match="one unbatched Boundary"):
        F.ferrari_canny_linf(pad_boundaries([suite.shapes()[0]] * 2), jnp.zeros((5, 3), jnp.int32), 0.5)
    with pytest.raises(TypeError, match="must be a jaxgrasp.Boundary"):
        F.force_closure(np.zeros((10, 2)), jnp.zeros((5, 3), jnp.int32), 0.5)
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., k, 2\)"):
        F.edge_wrenches(np.zeros((4, 3)), np.zeros((4, 3)), 0.5, [0, 0], 1.0)
    with pytest.raises(ValueError, match="same number of contacts"):
        F.friction_margin_of_points(np.zeros((4, 2)), np.zeros((3, 2)), 0.5, [0, 0], 1.0)
    with pytest.raises(ValueError, match=r"wrenches must have shape \(\.\.\., k, e, 3\)"):
        F.ferrari_canny_l1_of_wrenches(np.zeros((4, 3)))
    # the margin's tolerances: a slide beyond turn_rate's 1 mm reach has no bound on the normal's turn
    with pytest.raises(ValueError, match="slide_mm must be >= 0 and at most 1"):
        F.friction_margin(b, jnp.zeros((5, 3), jnp.int32), 0.5, slide_mm=3.0)
    with pytest.raises(ValueError, match="slide_mm must be >= 0"):
        F.friction_margin_of_points(np.zeros((2, 2)), np.ones((2, 2)), 0.5, [0, 0], 1.0, slide_mm=-0.5)
    with pytest.raises(ValueError, match="angle_deg must be >= 0"):
        F.friction_margin(b, jnp.zeros((5, 3), jnp.int32), 0.5, angle_deg=-5.0)


def test_fewer_than_four_generators_have_no_volume(suite):
    # one contact (two edges), or two frictionless ones: no volume, not an error
    b = Boundary.from_points(suite.shapes()[0])
    assert float(F.gws_volume(b, jnp.array([1]), 0.5)) == 0.0
    assert np.asarray(F.gws_volume(b, jnp.array([[1, 5], [2, 9]]), 0.0)).tolist() == [0.0, 0.0]


def test_public_names():
    for name in ("force_closure", "ferrari_canny_l1", "ferrari_canny_linf", "gws_volume", "friction_margin",
                 "friction_wrenches", "edge_wrenches", "FRICTION_CLOSURE_TOL"):
        assert getattr(jg, name) is getattr(F, name)
