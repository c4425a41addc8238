"""Tests for jaxgrasp.closure: wrenches, exact form closure, epsilon, accessibility.

The exact test (signs of the four cofactors) is checked against an independent oracle,
a linear programme solved by scipy's HiGHS on the 3x4 wrench matrix W rebuilt here in
float64 from the boundary's float fields:

    form closure  <=>  rank W = 3  and  {W alpha = 0, alpha >= 1} is feasible

(Yoshikawa's two conditions; the LP alone is not enough: two contacts on each of two
parallel sides give a feasible LP with rank W = 2, and the object slides along the
sides). Exact arithmetic calls a grasp with a cofactor of 1e-8 "closure"; the kernel
calls |c_i| <= FORM_CLOSURE_TOL zero (two contacts on antiparallel sides on one line of
action give such cofactors: float32 noise, or exactly 0). For rank 3 the LP optimum is
alpha = c / min|c|, so max(alpha) / min(alpha) = max|c| / min|c| is the force ratio the
grasp needs; the oracle rejects force ratios above ALPHA_MAX. With |c_i| <= 2^(3/2)
(Hadamard), every grasp whose min|c| >= 10 * TOL has a ratio <= 2.9e4 < ALPHA_MAX, so
above the comparison band the bound never decides; below it (min|c| <= TOL / 10) it
rejects every grasp with max|c| > 0.1, i.e. every near-zero cofactor next to a sizeable
one. Without the bound the oracle would disagree with any threshold, TOL = 0 included.
"""
from __future__ import annotations

import itertools
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from jaxgrasp.boundary import Boundary, pad_boundaries
from jaxgrasp.closure import (
    FORM_CLOSURE_TOL,
    accessibility_closure,
    closure_cofactors,
    contact_wrenches,
    epsilon_quality,
    form_closure,
)
from jaxgrasp.objective import paper_objective, paper_terms
from jaxgrasp.shapes import synthetic_suite

TOL = FORM_CLOSURE_TOL
BAND = (TOL / 10, TOL * 10)  # min|c| in here: too close to the threshold to compare
RANK_TOL = 1e-6  # sigma_3(W) below this: rank 2 (|c_i| <= 4 sigma_3, so far below the band)
ALPHA_MAX = 1e5  # the largest force ratio the oracle accepts (see the module docstring)
WINDOW = 3

_fc = jax.jit(form_closure)
_eps = jax.jit(epsilon_quality)
_cof = jax.jit(closure_cofactors)
_acc = jax.jit(accessibility_closure)
_obj = jax.jit(paper_objective)
_terms = jax.jit(paper_terms)


# ---------------------------------------------------------------- independent helpers
def wrenches64(b: Boundary, quads) -> np.ndarray:
    """(M, 3, 4) wrench matrices in float64 from the boundary's points/normals/centroid."""
    n = int(b.count)
    idx = np.asarray(quads) % n
    p = np.asarray(b.points, np.float64)[idx] - np.asarray(b.centroid, np.float64)
    a = np.asarray(b.normals, np.float64)[idx]
    m = p[..., 0] * a[..., 1] - p[..., 1] * a[..., 0]
    return np.stack([a[..., 0], a[..., 1], m / float(b.rho)], axis=-2)


def lp_oracle(w: np.ndarray) -> tuple[bool, float, float]:
    """(form closure, sigma_3, force ratio) of one 3x4 wrench matrix, by SVD + HiGHS."""
    sigma3 = np.linalg.svd(w, compute_uv=False)[-1]
    res = linprog(np.ones(4), A_eq=w, b_eq=np.zeros(3), bounds=[(1.0, None)] * 4, method="highs")
    if res.status == 2:
        return False, sigma3, np.inf
    assert res.status == 0, res.message
    ratio = float(res.x.max() / res.x.min())
    return bool(sigma3 > RANK_TOL and ratio <= ALPHA_MAX), sigma3, ratio


def hull_epsilon(w: np.ndarray) -> float:
    """Ferrari-Canny L2: distance from the origin to the nearest facet of conv(w_1..w_4)."""
    hull = ConvexHull(w.T)  # equations: unit normal . x + offset <= 0 inside
    offsets = hull.equations[:, 3]
    return float(-offsets.max()) if np.all(offsets < 0) else 0.0


def in_band(cof) -> np.ndarray:
    minc = np.min(np.abs(np.asarray(cof, np.float64)), axis=-1)
    return (minc >= BAND[0]) & (minc <= BAND[1])


def vertex_indices(points, vertices) -> np.ndarray:
    """Indices of the polygon vertices among the sampled boundary points."""
    return np.array([int(np.argmin(np.linalg.norm(points - v, axis=1))) for v in vertices])


def side_ranges(points, vertices, k=WINDOW) -> list[np.ndarray]:
    """Per side, the point indices at least k + 1 points from both end vertices (where
    the window-k normal is the side's normal)."""
    n = len(points)
    vi = vertex_indices(points, vertices)
    out = []
    for a, b in zip(vi, np.append(vi[1:], vi[0] + n)):
        if b - a > 2 * k + 4:
            out.append(np.arange(a + k + 1, b - k) % n)
    return out


def circle_points(n=360, radius=30.0, centre=(60.0, 55.0)):
    t = 2 * np.pi * np.arange(n) / n
    return np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)


def square_points(side=40):
    """A side x side square at 1 mm, CCW from (0, 0)."""
    s = side
    bottom = [(x, 0) for x in range(s)]
    right = [(s, y) for y in range(s)]
    top = [(s - x, s) for x in range(s)]
    left = [(0, s - y) for y in range(s)]
    return np.array(bottom + right + top + left, float)


def sq_index(side, t, s=40):
    """Index of the point of square_points(s) on a side at x = t (bottom, top) or y = t
    (right, left)."""
    return {"bottom": t, "right": s + t, "top": 2 * s + (s - t), "left": 3 * s + (s - t)}[side]


# ---------------------------------------------------------------- the suite and its draws
@pytest.fixture(scope="module")
def suite():
    return synthetic_suite(0)


def _draw_quadruples(rng, points, sides):
    """Uniform draws plus degenerate ones: repeated indices, 2-4 contacts on one straight
    side (parallel normals, collinear contacts), two contacts on each of two sides, and
    pairs on one line of action (see _aligned_pairs)."""
    n = len(points)
    q = [rng.integers(0, n, size=(230, 4))]
    rep = rng.integers(0, n, size=(40, 4))
    rep[0:10, 1] = rep[0:10, 0]  # a a b c
    rep[10:20, 2] = rep[10:20, 0]  # a b a c
    rep[20:30, 1], rep[20:30, 3] = rep[20:30, 0], rep[20:30, 2]  # a a b b
    rep[30:40] = rep[30:40, :1]  # a a a a
    q.append(rep)
    same = []
    for t in range(100):
        side = sides[rng.integers(len(sides))]
        k = 2 + t % 3
        row = list(rng.choice(side, size=k, replace=len(side) < k)) + list(rng.integers(0, n, 4 - k))
        rng.shuffle(row)
        same.append(row)
    q.append(np.array(same))
    pairs = []
    for _ in range(50):
        s1, s2 = rng.choice(len(sides), 2, replace=False)
        pairs.append(list(rng.choice(sides[s1], 2)) + list(rng.choice(sides[s2], 2)))
    q.append(np.array(pairs))
    kinds = ["uniform"] * 230 + ["repeated"] * 40 + ["same side"] * 100 + ["two sides"] * 50
    aligned = _aligned_pairs(rng, points, sides)
    if len(aligned):
        q.append(aligned)
        kinds += ["aligned pair"] * len(aligned)
    return np.concatenate(q).astype(np.int32), kinds


def _aligned_pairs(rng, points, sides, per_shape=40):
    """Contacts j, k on two antiparallel sides on (nearly) one line of action, so that
    w_j ~ -w_k and two cofactors are float32 noise (or exactly 0), plus two random
    contacts: only the tolerance separates these from 'closure' in floating point."""
    n = len(points)
    normals = []
    for side in sides:
        d = points[side[-1]] - points[side[0]]
        normals.append(np.array([-d[1], d[0]]) / np.linalg.norm(d))
    out = []
    pairs = [(i, j) for i in range(len(sides)) for j in range(len(sides))
             if i != j and normals[i] @ normals[j] < -0.9999]
    if not pairs:
        return np.zeros((0, 4), np.int64)
    for t in range(per_shape * 5):
        a, b = pairs[rng.integers(len(pairs))]
        j = rng.choice(sides[a])
        rel = points[sides[b]] - points[j]
        offset = np.abs(rel[:, 0] * normals[a][1] - rel[:, 1] * normals[a][0])  # off the line
        k = sides[b][np.argmin(offset)]
        if offset.min() < 0.5:
            out.append([j, k, *rng.integers(0, n, 2)])
        if len(out) == per_shape:
            break
    return np.array(out, np.int64).reshape(-1, 4)


@pytest.fixture(scope="module")
def oracle_data(suite):
    """>= 10,000 quadruples over 24 shapes: kernel results and the LP oracle."""
    shapes, verts = suite.shapes(), [v for seq in suite.vertices for v in seq]
    chosen = [10 * i + (3 * i) % 10 for i in range(20)] + [30, 60, 90, 120]  # + rectangles
    rng = np.random.default_rng(2007)
    rows = []
    t0 = time.perf_counter()
    for s in chosen:
        b = Boundary.from_points(shapes[s], window=WINDOW)
        n = int(b.count)
        quads, kinds = _draw_quadruples(rng, shapes[s], side_ranges(shapes[s], verts[s]))
        jq = jnp.asarray(quads)
        fc, cof = np.asarray(_fc(b, jq)), np.asarray(_cof(b, jq))
        eps, acc = np.asarray(_eps(b, jq)), np.asarray(_acc(b, jq))
        w = wrenches64(b, quads)
        for i in range(len(quads)):
            ok, sigma3, ratio = lp_oracle(w[i])
            rows.append(dict(shape=s, quad=quads[i], kind=kinds[i], fc=bool(fc[i]), cof=cof[i],
                             eps=float(eps[i]), acc=bool(acc[i]), lp=ok, sigma3=sigma3,
                             ratio=ratio, w=w[i]))
    seconds = time.perf_counter() - t0
    print(f"\nLP oracle: {len(rows)} quadruples on {len(chosen)} shapes in {seconds:.1f} s")
    return rows


# ---------------------------------------------------------------- the LP oracle
@pytest.mark.slow
def test_form_closure_agrees_with_lp_oracle(oracle_data, suite):
    rows = oracle_data
    assert len(rows) >= 10_000 and len({r["shape"] for r in rows}) >= 20
    band = np.array([in_band(r["cof"]) for r in rows])
    fc = np.array([r["fc"] for r in rows])
    lp = np.array([r["lp"] for r in rows])
    kinds = np.array([r["kind"] for r in rows])
    compared = ~band
    disagree = compared & (fc != lp)
    rank2_lp = sum(1 for r in rows if r["sigma3"] <= RANK_TOL and np.isfinite(r["ratio"]))
    ratio_cut = sum(1 for r in rows if r["sigma3"] > RANK_TOL and ALPHA_MAX < r["ratio"] < np.inf)
    print(f"compared {compared.sum()}, excluded in band {band.sum()}, disagreements "
          f"{disagree.sum()}; in closure {fc[compared].sum()}; LP feasible with rank 2: "
          f"{rank2_lp}; rank 3 with force ratio > {ALPHA_MAX:g}: {ratio_cut}")
    for kind in ("uniform", "repeated", "same side", "two sides", "aligned pair"):
        sel = compared & (kinds == kind)
        print(f"  {kind:10s} compared {sel.sum():5d}  closure {fc[sel].sum():4d}  "
              f"disagree {(disagree & sel).sum()}")
    assert band.sum() <= 0.01 * len(rows)
    bad = [(r["shape"], r["quad"].tolist(), r["fc"], r["lp"], r["cof"].tolist())
           for r, d in zip(rows, disagree) if d]
    assert not bad, f"{len(bad)} disagreements, e.g. {bad[:5]}"
    # the comparison has teeth: both answers occur often, also among degenerate draws
    assert fc[compared].sum() >= 300 and (~fc[compared]).sum() >= 5000
    # two contacts on each of two sides are never in closure (the forces need the sides
    # antiparallel, and then rank W = 2); same-side pairs plus two others can be
    assert not fc[kinds == "two sides"].any()
    assert fc[compared & (kinds == "same side")].sum() >= 10
    assert rank2_lp >= 20  # the rank condition was needed
    assert ratio_cut >= 5  # and so was the force-ratio bound


@pytest.mark.slow
def test_repeated_contacts_are_never_form_closure(oracle_data):
    rep = [r for r in oracle_data if len(set(r["quad"].tolist())) < 4]
    assert len(rep) >= 24 * 40
    assert not any(r["fc"] for r in rep)
    assert all(r["eps"] == 0.0 for r in rep)


@pytest.mark.slow
def test_epsilon_matches_convex_hull(oracle_data):
    closed = [r for r in oracle_data if r["fc"] and not in_band(r["cof"])]
    assert len(closed) >= 300
    got = np.array([r["eps"] for r in closed])
    ref = np.array([hull_epsilon(r["w"]) for r in closed])
    assert np.all(ref > 0) and np.all(got > 0)
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-7)
    not_closed = [r for r in oracle_data if not r["fc"]]
    assert all(r["eps"] == 0.0 for r in not_closed)


def test_contact_wrenches_are_normal_and_scaled_moment(suite):
    pts = suite.shapes()[5]
    b = Boundary.from_points(pts)
    quads = np.random.default_rng(0).integers(0, len(pts), size=(50, 4))
    w = np.asarray(contact_wrenches(b, jnp.asarray(quads)))
    assert w.shape == (50, 4, 3)
    np.testing.assert_allclose(w, np.swapaxes(wrenches64(b, quads), -1, -2), atol=2e-6)
    # the cofactors are a null vector of W
    cof = np.asarray(_cof(b, jnp.asarray(quads)), np.float64)
    np.testing.assert_allclose(np.einsum("mij,mj->mi", wrenches64(b, quads), cof), 0.0, atol=1e-6)


# ---------------------------------------------------------------- known cases
def test_four_contacts_on_a_circle_are_never_form_closure():
    b = Boundary.from_points(circle_points(), window=WINDOW)
    rng = np.random.default_rng(1)
    spread = np.arange(90)[:, None] + np.array([0, 90, 180, 270])  # the best spread there is
    quads = np.concatenate([rng.integers(0, 360, size=(5000, 4)), spread]).astype(np.int32)
    assert not np.asarray(_fc(b, jnp.asarray(quads))).any()
    assert not np.asarray(_eps(b, jnp.asarray(quads))).any()
    # ... yet the paper's accessibility test (translation only) calls the spread ones closure
    assert np.asarray(_acc(b, jnp.asarray(spread))).all()


@pytest.fixture(scope="module")
def square():
    return Boundary.from_points(square_points(40), window=WINDOW)


def _moments(b, quad):
    return np.asarray(b.moments)[np.asarray(quad)]


def test_square_edge_midpoints_can_rotate(square):
    quad = [sq_index("bottom", 20), sq_index("right", 20), sq_index("top", 20), sq_index("left", 20)]
    np.testing.assert_array_equal(np.asarray(square.points)[quad], [[20, 0], [40, 20], [20, 40], [0, 20]])
    np.testing.assert_allclose(_moments(square, quad), 0.0, atol=1e-5)
    assert not bool(_fc(square, jnp.asarray(quad)))
    assert float(_eps(square, jnp.asarray(quad))) == 0.0
    assert bool(_acc(square, jnp.asarray(quad)))  # no translation escapes


def test_same_sense_pinwheel_is_not_form_closure(square):
    # bottom right of centre, right above, top left, left below: every moment is +10 (CCW)
    quad = [sq_index("bottom", 30), sq_index("right", 30), sq_index("top", 10), sq_index("left", 10)]
    np.testing.assert_allclose(_moments(square, quad), [10, 10, 10, 10], atol=1e-4)
    assert not bool(_fc(square, jnp.asarray(quad)))
    assert float(_eps(square, jnp.asarray(quad))) == 0.0
    ok, _, _ = lp_oracle(wrenches64(square, np.array(quad)))
    assert not ok
    # the mirror image (all clockwise) neither
    mirror = [sq_index("bottom", 10), sq_index("right", 10), sq_index("top", 30), sq_index("left", 30)]
    np.testing.assert_allclose(_moments(square, mirror), [-10, -10, -10, -10], atol=1e-4)
    assert not bool(_fc(square, jnp.asarray(mirror)))


def test_mixed_sense_square_grasp_is_form_closure(square):
    # bottom left of centre, top right, left below, right above: moments -10, -10, +10, +10
    quad = [sq_index("bottom", 10), sq_index("top", 30), sq_index("left", 10), sq_index("right", 30)]
    np.testing.assert_array_equal(np.asarray(square.points)[quad], [[10, 0], [30, 40], [0, 10], [40, 30]])
    np.testing.assert_allclose(_moments(square, quad), [-10, -10, 10, 10], atol=1e-4)
    assert bool(_fc(square, jnp.asarray(quad)))
    eps = float(_eps(square, jnp.asarray(quad)))
    ref = hull_epsilon(wrenches64(square, np.array(quad)))
    assert eps > 0.05
    assert eps == pytest.approx(ref, rel=1e-5)
    # by hand: w = (0, 1, -r), (0, -1, -r), (1, 0, r), (-1, 0, r), r = 10 / (20 sqrt 2);
    # the two kinds of face planes are at r / sqrt(1 + r^2) and 2r / sqrt(1 + 4 r^2 + ...)
    r = 10 / (20 * np.sqrt(2))
    w = np.array([[0, 1, -r], [0, -1, -r], [1, 0, r], [-1, 0, r]])
    dists = []
    for face in itertools.combinations(range(4), 3):
        p0, p1, p2 = w[list(face)]
        normal = np.cross(p1 - p0, p2 - p0)
        dists.append(abs(normal @ p0) / np.linalg.norm(normal))
    assert eps == pytest.approx(min(dists), rel=1e-5)
    assert bool(_acc(square, jnp.asarray(quad)))


# ---------------------------------------------------------------- accessibility vs exact
@pytest.mark.parametrize("angle", [0.0, 0.3, 1.0, 2.5])
def test_accessibility_on_a_rotated_square(angle):
    c, s = np.cos(angle), np.sin(angle)
    b = Boundary.from_points(square_points(40) @ np.array([[c, -s], [s, c]]).T + [7.0, 3.0])
    quads = jnp.asarray([
        [sq_index("bottom", 10), sq_index("bottom", 30), sq_index("top", 10), sq_index("top", 30)],
        [sq_index("bottom", 10), sq_index("bottom", 11), sq_index("top", 25), sq_index("top", 30)],
        [sq_index("bottom", 5), sq_index("bottom", 10), sq_index("bottom", 20), sq_index("bottom", 30)],
        [sq_index("bottom", 10), sq_index("right", 10), sq_index("top", 10), sq_index("left", 10)],
        [sq_index("bottom", 10), sq_index("top", 30), sq_index("left", 10), sq_index("right", 30)],
    ])
    # two opposite sides only: it slides along them (the closed arcs meet in two directions);
    # one side: it lifts off; one contact per side: no translation escapes
    np.testing.assert_array_equal(np.asarray(_acc(b, quads)), [False, False, False, True, True])
    np.testing.assert_array_equal(np.asarray(_fc(b, quads)), [False, False, False, False, True])


@pytest.mark.slow
def test_accessibility_disagreement_rate(oracle_data, suite):
    uni = [r for r in oracle_data if r["kind"] == "uniform"]
    acc = np.array([r["acc"] for r in uni])
    fc = np.array([r["fc"] for r in uni])
    rate = float(np.mean(acc != fc))
    acc_only = [r for r in uni if r["acc"] and not r["fc"]]
    fc_only = [r for r in uni if r["fc"] and not r["acc"]]
    ex = acc_only[0]
    s = ex["shape"]
    print(f"\naccessibility vs exact on {len(uni)} uniform quadruples: disagree {rate:.2%} "
          f"(accessibility only {len(acc_only)}, exact only {len(fc_only)}); e.g. shape {s} "
          f"(sequence {s // 10} frame {s % 10}, {suite.kinds[s // 10]}) quad {ex['quad'].tolist()}: "
          f"accessibility closure, exact not (cofactors {np.round(ex['cof'], 4).tolist()})")
    assert 0.0 < rate < 1.0
    # the disagreement is mostly the paper's test ignoring rotation
    assert len(acc_only) > len(fc_only)


@pytest.mark.slow
def test_exact_closure_implies_no_translation_escape_away_from_corners(oracle_data, suite):
    """Where all four contacts are more than k points from a polygon vertex (their normal
    and freedom arc both come from one straight side), form closure implies that no
    translation escapes. Near a corner the two models differ: the window-k normal is
    tilted towards the bisector (a half-plane constraint), the freedom arc is wider than
    pi (only the corner's interior cone is blocked), so the exact test can say closure
    while an escape translation exists. E.g. shape 0 (a rectangle), contacts
    [227, 170, 136, 72]: one on the top, one on the left and two on the right side, 136
    only 2 points from the bottom-right corner; its window-3 normal is tilted ~11 degrees
    upwards, so the exact test finds closure (epsilon 0.06), while nothing pushes the
    rectangle up through the bottom and it can slide down (the arc test sees this)."""
    shapes, verts = suite.shapes(), [v for seq in suite.vertices for v in seq]
    far, near_fc_only = 0, 0
    for r in oracle_data:
        pts = shapes[r["shape"]]
        n = len(pts)
        vi = vertex_indices(pts, verts[r["shape"]])
        d = np.abs(r["quad"][:, None] % n - vi[None, :])
        if np.minimum(d, n - d).min() > WINDOW:
            far += 1
            if r["fc"] and not in_band(r["cof"]):
                assert r["acc"], (r["shape"], r["quad"].tolist())
        elif r["fc"] and not r["acc"]:
            near_fc_only += 1
    print(f"\nfar from corners: {far}; near a corner, exact closure but a translation escapes: {near_fc_only}")
    assert far >= 2000


# ---------------------------------------------------------------- invariance properties
def _transform(points, angle, shift, scale):
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return scale * points @ rot.T + np.asarray(shift)


@pytest.fixture(scope="module")
def pools(suite):
    """Per test shape: its points and quadruples far from the band (and, for 'feasible',
    paper-feasible with every |m_i| > 1e-3 rho so that no moment sign is ambiguous)."""
    shapes = suite.shapes()
    out = []
    rng = np.random.default_rng(7)
    for s in (3, 47, 88, 135, 171):  # rectangle, triangle, polygon, triangle, polygon
        pts = np.asarray(shapes[s])
        b = Boundary.from_points(pts, bucket=POOL_BUCKET)  # one bucket: one compilation
        quads = rng.integers(0, len(pts), size=(4000, 4)).astype(np.int32)
        jq = jnp.asarray(quads)
        cof, terms = np.asarray(_cof(b, jq)), _terms(b, jq)
        m = np.abs(np.asarray(b.moments)[quads])
        clean = ~in_band(cof)
        feasible = clean & (np.asarray(terms.violations) == 0) & (m.min(axis=1) > 1e-3 * float(b.rho))
        assert feasible.sum() >= 40 and clean.sum() >= 300
        out.append(dict(points=pts, feasible=quads[feasible][:40], mixed=quads[clean][:300]))
    return out


POOL_BUCKET = 320
_SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                     suppress_health_check=[HealthCheck.function_scoped_fixture])


def _similarities(test):
    """A shape of the pool (drawn in the test) and a rotation, shift and scale of it."""
    return _SETTINGS(given(
        data=st.data(),
        angle=st.floats(0.0, 2 * np.pi),
        shift=st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0)),
        scale=st.floats(0.5, 2.0),
    )(test))


@_similarities
def test_similarity_leaves_closure_and_epsilon_unchanged(pools, data, angle, shift, scale):
    pool = pools[data.draw(st.integers(0, len(pools) - 1), label="shape")]
    quads = pool["mixed"]
    b0 = Boundary.from_points(pool["points"], bucket=POOL_BUCKET)
    b1 = Boundary.from_points(_transform(pool["points"], angle, shift, scale), bucket=POOL_BUCKET)
    assert b1.bucket == b0.bucket and int(b1.count) == int(b0.count)
    jq = jnp.asarray(quads)
    fc0, fc1 = np.asarray(_fc(b0, jq)), np.asarray(_fc(b1, jq))
    np.testing.assert_array_equal(fc1, fc0)
    assert 0 < fc0.sum() < len(fc0)
    np.testing.assert_allclose(np.asarray(_eps(b1, jq)), np.asarray(_eps(b0, jq)), rtol=1e-4, atol=1e-6)


@_similarities
def test_similarity_scales_the_feasible_paper_objective(pools, data, angle, shift, scale):
    pool = pools[data.draw(st.integers(0, len(pools) - 1), label="shape")]
    quads = jnp.asarray(pool["feasible"])
    b0 = Boundary.from_points(pool["points"], bucket=POOL_BUCKET)
    rigid = Boundary.from_points(_transform(pool["points"], angle, shift, 1.0), bucket=POOL_BUCKET)
    scaled = Boundary.from_points(_transform(pool["points"], angle, shift, scale), bucket=POOL_BUCKET)
    f0 = np.asarray(_obj(b0, quads), np.float64)
    assert np.all(np.abs(f0) < 1e19)  # feasible: no penalty
    np.testing.assert_allclose(np.asarray(_obj(rigid, quads)), f0, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(_obj(scaled, quads)), scale * f0, rtol=1e-4)


@_SETTINGS
@given(data=st.data(), perm=st.permutations(range(4)))
def test_permuting_the_contacts_changes_nothing(pools, data, perm):
    pool = pools[data.draw(st.integers(0, len(pools) - 1), label="shape")]
    b = Boundary.from_points(pool["points"], bucket=POOL_BUCKET)
    quads = np.concatenate([pool["mixed"], pool["feasible"]])
    q0, q1 = jnp.asarray(quads), jnp.asarray(quads[:, list(perm)])
    np.testing.assert_array_equal(np.asarray(_fc(b, q1)), np.asarray(_fc(b, q0)))
    np.testing.assert_allclose(np.asarray(_eps(b, q1)), np.asarray(_eps(b, q0)), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(_obj(b, q1)), np.asarray(_obj(b, q0)), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(_acc(b, q1)), np.asarray(_acc(b, q0)))


# ---------------------------------------------------------------- jit and vmap
def test_no_recompilation_for_a_new_boundary_in_the_same_bucket(suite, compiles):
    shapes = suite.shapes()
    b1, b2 = Boundary.from_points(shapes[0]), Boundary.from_points(shapes[9])
    assert b1.bucket == b2.bucket and int(b1.count) != int(b2.count)
    quads = jnp.asarray(np.random.default_rng(3).integers(0, 250, size=(64, 4)), jnp.int32)
    traces = []

    def counted(b, q):
        traces.append(1)  # runs only while tracing
        return form_closure(b, q)

    for fn in (form_closure, paper_objective, epsilon_quality, accessibility_closure):
        # a fresh function: jax.jit(fn) would share its cache with the module's _fc etc.
        jitted = jax.jit(lambda b, q, fn=fn: fn(b, q))
        with compiles() as compiled:
            r1 = jitted(b1, quads)
        assert len(compiled) == 1, fn.__name__
        with compiles() as compiled:
            r2 = jitted(b2, quads)
        assert len(compiled) == 0, fn.__name__
        assert not np.array_equal(np.asarray(r1), np.asarray(r2)) or fn is accessibility_closure
    jc = jax.jit(counted)
    jc(b1, quads), jc(b2, quads), jc(b1, quads + 1)
    assert len(traces) == 1


@pytest.mark.slow
def test_vmap_over_padded_boundaries_matches_one_by_one(suite):
    shapes = [suite.shapes()[s] for s in (0, 31, 62, 113, 164, 199)]
    counts = [len(p) for p in shapes]
    batch = pad_boundaries(shapes)
    assert len(set(counts)) == 6 and batch.bucket == max(Boundary.from_points(p).bucket for p in shapes)
    rng = np.random.default_rng(4)
    # indices in [-N, 2N): every kernel takes them modulo N
    quads = np.stack([rng.integers(-n, 2 * n, size=(300, 4)) for n in counts]).astype(np.int32)

    @jax.jit
    def batched(b, q):
        return {name: jax.vmap(fn)(b, q) for name, fn in KERNELS.items()}

    out = {k: np.asarray(v) for k, v in batched(batch, quads).items()}
    assert out["fc"].any() and not out["fc"].all()
    own_bucket_checked = 0
    for i, pts in enumerate(shapes):
        q = jnp.asarray(quads[i] % counts[i])
        singles = [batch.select(i)]
        own = Boundary.from_points(pts)
        if own.bucket != batch.bucket and own_bucket_checked < 2:  # padding is never read
            singles.append(own)
            own_bucket_checked += 1
        for one in singles:
            np.testing.assert_array_equal(out["fc"][i], np.asarray(_fc(one, q)))
            np.testing.assert_array_equal(out["acc"][i], np.asarray(_acc(one, q)))
            # floats to float32 rounding (a cofactor's noise is ~1e-7, FORM_CLOSURE_TOL)
            np.testing.assert_allclose(out["eps"][i], np.asarray(_eps(one, q)), rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(out["obj"][i], np.asarray(_obj(one, q)), rtol=1e-6)
    assert own_bucket_checked == 2


KERNELS = {"fc": form_closure, "eps": epsilon_quality, "acc": accessibility_closure, "obj": paper_objective}


@pytest.mark.slow
def test_row_and_column_tables_gather_the_same_contacts(suite):
    """The GA's shared tables (one array for many frames, each frame at its offset) give
    the contacts ``gather_contacts`` gives on each frame alone, bit for bit; the table's
    spare columns hold the freedom arcs that a grasp's report reads."""
    from jaxgrasp.contacts import (TABLE_FREEDOM_START, TABLE_FREEDOM_WIDTH, BoundaryScalars, ColumnTable, RowTable,
                                   contact_columns, contact_table, gather_contacts)

    batch = suite.boundaries()
    frames = np.array([0, 7, 99, 199])
    n, bucket = batch.points.shape[:2]
    rng = np.random.default_rng(5)
    counts = np.asarray(batch.count)[frames]
    quads = jnp.asarray((rng.random((len(frames), 50, 4)) * counts[:, None, None]).astype(np.int32))
    rows = contact_table(batch).reshape(n * bucket, -1)
    tables = {"rows": RowTable(rows, None), "columns": ColumnTable(contact_columns(batch), None)}
    for name, table in tables.items():
        @jax.jit
        def gathered(q, table=table):
            def one(f, q):
                scalars = BoundaryScalars(batch.count[f], batch.rho[f])
                return gather_contacts(scalars, q, table._replace(offset=f * bucket), in_range=True)
            return jax.vmap(one)(jnp.asarray(frames), q)

        got = gathered(quads)
        for k, f in enumerate(frames):
            want = gather_contacts(batch.select(int(f)), quads[k])
            for field in ("px", "py", "ax", "ay", "moment", "index"):
                for j in range(4):
                    np.testing.assert_array_equal(np.asarray(getattr(got, field)[j][k]),
                                                  np.asarray(getattr(want, field)[j]), err_msg=f"{name} {field}")
    np.testing.assert_array_equal(np.asarray(rows[:, TABLE_FREEDOM_START]).reshape(n, bucket),
                                  np.asarray(batch.freedom_start))
    np.testing.assert_array_equal(np.asarray(rows[:, TABLE_FREEDOM_WIDTH]).reshape(n, bucket),
                                  np.asarray(batch.freedom_width))
