"""The frictional two-, three- and four-finger solvers (jaxgrasp.friction.exhaustive, .ga,
.completion) against a float64 numpy brute force with its own wrenches and scipy hulls."""
from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import ConvexHull, QhullError

import jaxgrasp as jg
from jaxgrasp.boundary import Boundary
from jaxgrasp.friction import FrictionGAConfig, friction_ga, friction_optimum
from jaxgrasp.friction.completion import best_completion
from jaxgrasp.friction.exhaustive import sphere_directions, support_table
from jaxgrasp.friction.problem import point_table, separated

RTOL, ATOL = 1e-5, 2.5e-7  # float32 kernels against the float64 oracle (tests/test_friction.py's)


# ---------------------------------------------------------------- the oracle (float64)
def oracle_eps(b: Boundary, idx, mu: float) -> float:
    """eps_1 of contacts ``idx`` by scipy's hull of float64 wrenches built here from the
    boundary's points, normals, centroid and rho; 0 when the origin is not strictly inside."""
    p = np.asarray(b.points, np.float64)[list(idx)]
    a = np.asarray(b.normals, np.float64)[list(idx)]
    c = np.asarray(b.centroid, np.float64)
    rho = float(b.rho)
    w = []
    for pi, ai in zip(p, a):
        t = np.array([-ai[1], ai[0]])
        for s in (mu, -mu):
            f = ai + s * t
            r = pi - c
            w.append([f[0], f[1], (r[0] * f[1] - r[1] * f[0]) / rho])
    try:
        h = ConvexHull(np.array(w))
    except QhullError:  # flat: not in closure
        return 0.0
    off = h.equations[:, 3]
    return float(-off.max()) if np.all(off < 0) else 0.0


def brute_force(b: Boundary, k: int, mu: float, sep: float = 0.0):
    """Every feasible k-tuple's oracle eps: {indices: eps} over graspable, separated tuples."""
    n = int(b.count)
    pts = np.asarray(b.points, np.float64)
    ok = np.asarray(b.graspable)[:n]
    out = {}
    for t in itertools.combinations(range(n), k):
        if not all(ok[i] for i in t):
            continue
        if any(np.sum((pts[i] - pts[j]) ** 2) < sep * sep for i, j in itertools.combinations(t, 2)):
            continue
        e = oracle_eps(b, t, mu)
        if e > 1e-5:  # FRICTION_CLOSURE_TOL: the kernels' closure threshold
            out[t] = e
    return out


def tiny_boundary(rng, n: int, graspable_share: float = 1.0) -> Boundary:
    """A random star-shaped polygon of n points (mm), some points perhaps not graspable."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    ang = ang + np.linspace(0, 0.2, n)  # (no two angles equal)
    r = 20.0 * rng.uniform(0.7, 1.3, n)
    pts = np.stack([r * np.cos(ang), r * np.sin(ang)], -1)
    grasp = rng.uniform(size=n) < graspable_share
    grasp[:3] = True
    return Boundary.from_points(pts, window=1, graspable=grasp)


def check_against_oracle(b: Boundary, k: int, mu: float, sep: float):
    r = friction_optimum(b, k, mu, sep)
    every = brute_force(b, k, mu, sep)
    if not every:
        assert not bool(r.feasible)
        assert r.indices.tolist() == [-1] * k and float(r.epsilon) == 0.0
        return 0
    best = max(every.values())
    assert bool(r.feasible)
    got = tuple(r.indices.tolist())
    assert got in every, f"the proof's grasp {got} is not feasible by the oracle"
    assert abs(float(r.epsilon) - best) <= max(RTOL * best, ATOL), (float(r.epsilon), best)
    # the same grasp unless the oracle has another within float32 noise of the best
    near = sorted(t for t, e in every.items() if best - e <= max(RTOL * best, ATOL) * 2)
    if len(near) == 1:
        assert got == near[0]
    else:
        assert got in near
    return len(every)


# ---------------------------------------------------------------- the proof
@pytest.mark.parametrize("seed", range(6))
def test_proof_matches_numpy_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(12, 21))
    k = int(rng.integers(2, 4))
    mu = float(rng.choice([0.1, 0.3, 0.5, 1.0]))
    sep = float(rng.choice([0.0, 0.0, 8.0]))
    b = tiny_boundary(rng, n, graspable_share=float(rng.choice([1.0, 0.7])))
    feasible = check_against_oracle(b, k, mu, sep)
    if seed < 3:  # (the first cases are chosen to have feasible grasps: the test checks something)
        assert feasible > 0


def test_proof_covers_k_and_mu_grid():
    """Both k, low and high friction, on one tiny boundary: the optimum is the oracle's."""
    b = tiny_boundary(np.random.default_rng(7), 16)
    counts = [check_against_oracle(b, k, mu, 0.0) for k in (2, 3) for mu in (0.2, 1.0)]
    assert all(c > 0 for c in counts)


@pytest.mark.slow  # (the four-finger proof compiles: ~5 s of CPU in the dev loop)
def test_four_finger_proof_matches_numpy_brute_force():
    """k = 4 with friction: two random boundaries (one partly graspable, one with a
    separation), low and high friction; the proof is the oracle's optimum."""
    counts = []
    for seed, share, sep in ((400, 1.0, 0.0), (401, 0.7, 8.0)):
        rng = np.random.default_rng(seed)
        b = tiny_boundary(rng, 13, graspable_share=share)
        counts += [check_against_oracle(b, 4, mu, sep) for mu in (0.1, 1.0)]
    assert all(c > 0 for c in counts)


def test_proof_ties_go_to_the_smallest_indices():
    # the square's corner diagonals: (0, 4) and (2, 6) are the same grasp turned by 90 degrees
    sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1)
    r = friction_optimum(sq, 2, 0.5)
    assert r.indices.tolist() == [0, 4]
    e = jg.friction.ferrari_canny_l1(sq, jnp.array([[0, 4], [2, 6]]), 0.5)
    assert float(e[0]) == float(e[1]) == float(r.epsilon)


def test_proof_nothing_feasible():
    sq = Boundary.from_points([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]], window=1,
                              graspable=[True, True, True, False, False, False, False, False])
    r = friction_optimum(sq, 2, 0.1)  # three points on one side: no force closure
    assert not bool(r.feasible) and r.indices.tolist() == [-1, -1] and float(r.epsilon) == 0.0


@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_proof_respects_separation_on_a_shape():
    b = jg.synthetic_suite(0, n_sequences=1, frames=1, spacing_mm=4.0).boundaries().select(0)
    free = friction_optimum(b, 3, 0.5)
    sep = 40.0
    held = friction_optimum(b, 3, 0.5, sep)
    p = np.asarray(b.points)[np.asarray(held.indices)]
    assert all(np.sum((p[i] - p[j]) ** 2) >= sep * sep for i, j in itertools.combinations(range(3), 2))
    assert float(held.epsilon) <= float(free.epsilon)
    # and it is the best among separated triples: the kernel on every one of them
    n = int(b.count)
    t = np.array(list(itertools.combinations(range(n), 3)), np.int32)
    pts = np.asarray(b.points)[:n]
    d2 = [np.sum((pts[t[:, i]] - pts[t[:, j]]) ** 2, -1) for i, j in itertools.combinations(range(3), 2)]
    keep = np.all(np.stack(d2) >= sep * sep, 0)
    eps = np.asarray(jg.friction.ferrari_canny_l1(b, jnp.asarray(t[keep]), 0.5))
    assert abs(float(held.epsilon) - eps.max()) <= 1e-6 * eps.max()
    assert held.indices.tolist() == t[keep][int(np.argmax(eps))].tolist()


# ---------------------------------------------------------------- the completion move
@pytest.mark.slow  # over 5 s of CPU in the dev loop, most of it compiling
def test_completion_is_the_best_with_one_finger_in_the_window():
    b = tiny_boundary(np.random.default_rng(3), 20)
    mu, center, window = 0.5, 7, 8
    table = point_table(b)
    v, idx, _ = best_completion(table, support_table(table, jnp.float32(mu), sphere_directions()),
                                separated(b, 0.0), jnp.float32(mu), jnp.int32(center), jnp.float32(-jnp.inf), 3,
                                window)
    start = min(max(center - window // 2, 0), 64 - window)
    every = brute_force(b, 3, mu)
    mine = {t: e for t, e in every.items() if any(start <= i < start + window for i in t)}
    best = max(mine.values())
    assert abs(float(v) - best) <= max(RTOL * best, ATOL)
    assert tuple(idx.tolist()) in mine


# ---------------------------------------------------------------- the GA
#: The bucket of the ten shapes of test_ga_reaches_the_proof_on_shapes (172-285 points).
SHAPES_BUCKET = 320


@pytest.mark.slow
def test_ga_reaches_the_proof_on_shapes():
    """On ten synthetic shapes, both k at mu = 0.5: the GA is never above the proof (the
    proof bounds every feasible grasp) and is at it on at least 9 of 10 each (its measured
    rate on the 200 shapes is 99-100%: docs/performance.md, "The frictional GA at the proof").
    Every shape padded to the largest one's bucket (320): one program a solver and k instead
    of three (the answers are those of each shape's own bucket, measured)."""
    suite = jg.synthetic_suite(0)
    shapes = [suite.shapes()[i] for i in range(3, 200, 20)]
    for k in (2, 3):
        hits = 0
        for i, pts in enumerate(shapes):
            b = Boundary.from_points(pts).repad(SHAPES_BUCKET)
            r = friction_optimum(b, k, 0.5)
            g = friction_ga(b, k, 0.5, jax.random.key(i))
            assert bool(g.feasible)
            assert float(g.epsilon) <= float(r.epsilon) * (1 + 1e-6) + ATOL
            hits += abs(float(g.epsilon) - float(r.epsilon)) <= 1e-6 * float(r.epsilon)
        assert hits >= 9, (k, hits)


@pytest.mark.slow  # (three GA programs compile: ~25 s)
def test_ga_on_a_tiny_boundary_is_the_optimum_and_deterministic():
    b = tiny_boundary(np.random.default_rng(11), 18)
    for k in (2, 3, 4):
        r = friction_optimum(b, k, 0.5)
        g1 = friction_ga(b, k, 0.5, jax.random.key(0))
        g2 = friction_ga(b, k, 0.5, jax.random.key(0))
        assert g1.indices.tolist() == g2.indices.tolist() and float(g1.epsilon) == float(g2.epsilon)
        assert g1.indices.tolist() == sorted(g1.indices.tolist())
        assert abs(float(g1.epsilon) - float(r.epsilon)) <= 1e-6 * float(r.epsilon)


@pytest.mark.slow  # (two GA programs with a travel cost compile: ~10 s)
def test_ga_with_a_travel_weight_is_the_best_of_quality_minus_travel():
    """The GA's fitness with a travel weight against a float64 brute force of eps_1 (scipy
    hulls) minus the weight x the matched travel (every assignment) from the reference."""
    b = tiny_boundary(np.random.default_rng(5), 16)
    pts = np.asarray(b.points, np.float64)
    for k, w in ((2, 0.02), (3, 0.01)):
        eps = brute_force(b, k, 0.5)
        plain = max(eps, key=eps.get)
        ref = pts[list(min(eps, key=eps.get))][::-1]  # the weakest feasible grasp: travel pulls away from the best
        def value(t):
            travel = min(sum(np.linalg.norm(pts[t[c]] - ref[p[c]]) for c in range(k))
                         for p in itertools.permutations(range(k)))
            return eps[t] - w * travel
        best = max(eps, key=value)
        cfg = FrictionGAConfig(travel_weight=w)
        g = friction_ga(b, k, 0.5, jax.random.key(0), cfg, reference=ref)
        assert bool(g.feasible) and tuple(g.indices.tolist()) in eps
        assert float(g.fitness) == pytest.approx(value(best), rel=RTOL, abs=1e-5), (k, g.indices, best)
        assert float(g.fitness) == pytest.approx(value(tuple(g.indices.tolist())), rel=RTOL, abs=1e-5)
        assert float(g.epsilon) == pytest.approx(eps[tuple(g.indices.tolist())], rel=RTOL, abs=ATOL)
        assert best != plain, "the reference must move the optimum for the test to tell"
        # a weight so large that every feasible grasp's fitness is below 0: still feasible
        far = ref + 60.0  # (every contact tens of mm from it)
        heavy = friction_ga(b, k, 0.5, jax.random.key(0), FrictionGAConfig(travel_weight=1.0), reference=far)
        assert bool(heavy.feasible) and float(heavy.fitness) < 0 and float(heavy.epsilon) > 0
        assert tuple(heavy.indices.tolist()) in eps
        # without a reference the same config plans eps_1 alone, in the same program
        free = friction_ga(b, k, 0.5, jax.random.key(0), cfg)
        assert float(free.epsilon) == pytest.approx(eps[plain], rel=RTOL, abs=ATOL)
        # (the completion's box and the final gather round one grasp's eps_1 apart by an ulp)
        assert float(free.fitness) == pytest.approx(float(free.epsilon), rel=1e-6)


def test_rows_of_two_three_and_four_are_sorted():
    from jaxgrasp.friction.ga import sort_rows

    rows = np.array(list(itertools.permutations(range(4))), np.int32)
    assert np.asarray(sort_rows(jnp.asarray(rows))).tolist() == [[0, 1, 2, 3]] * 24
    for k in (2, 3):
        rows = np.array(list(itertools.permutations(range(k))), np.int32)
        assert np.asarray(sort_rows(jnp.asarray(rows))).tolist() == [list(range(k))] * len(rows)


@pytest.mark.slow  # (a GA program compiles: ~9 s)
def test_ga_respects_the_mask_and_separation():
    rng = np.random.default_rng(5)
    b = tiny_boundary(rng, 20, graspable_share=0.6)
    g = friction_ga(b, 3, 1.0, jax.random.key(1), min_separation_mm=10.0)
    ok = np.asarray(b.graspable)
    assert bool(g.feasible)
    assert all(ok[i] for i in g.indices.tolist())
    p = np.asarray(b.points)[np.asarray(g.indices)]
    assert all(np.sum((p[i] - p[j]) ** 2) >= 100.0 for i, j in itertools.combinations(range(3), 2))


# ---------------------------------------------------------------- bad inputs
SQUARE = [[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [2, 4], [0, 4], [0, 2]]


@pytest.mark.parametrize("solve", [lambda b, k, mu, **kw: friction_optimum(b, k, mu, **kw),
                                   lambda b, k, mu, **kw: friction_ga(b, k, mu, jax.random.key(0), **kw)],
                         ids=["proof", "ga"])
@pytest.mark.parametrize("k, mu, match", [
    (5, 0.5, "k must be 2, 3 or 4"), (1, 0.5, "k must be 2, 3 or 4"), (2.0, 0.5, "k must be 2, 3 or 4"),
    (True, 0.5, "k must be 2, 3 or 4"), (2, 0.0, "mu must be a finite number > 0"), (4, 0.0, "four are the"),
    (3, -0.2, "mu must be a finite number > 0"), (2, float("nan"), "mu must be a finite number > 0"),
    (3, float("inf"), "mu must be a finite number > 0"), (2, "x", "mu must be a finite number > 0")])
def test_bad_k_and_mu(solve, k, mu, match):
    with pytest.raises(ValueError, match=match):
        solve(Boundary.from_points(SQUARE, window=1), k, mu)


@pytest.mark.parametrize("solve", [friction_optimum, pytest.param(
    lambda b, k, mu: friction_ga(b, k, mu, jax.random.key(0)), id="ga", marks=pytest.mark.slow)], ids=["proof", "ga"])
def test_too_few_graspable_points(solve):
    b = Boundary.from_points(SQUARE, window=1, graspable=[True, False, False, False, True, False, False, False])
    with pytest.raises(ValueError, match="2 graspable point\\(s\\) of 8, fewer than the k = 3"):
        solve(b, 3, 0.5)
    assert solve(b, 2, 0.5).indices.tolist() == [0, 4]  # two are enough for two fingers


def test_bad_separation_boundary_and_config():
    b = Boundary.from_points(SQUARE, window=1)
    with pytest.raises(ValueError, match="min_separation_mm must be a finite number >= 0"):
        friction_optimum(b, 2, 0.5, -1.0)
    with pytest.raises(TypeError, match="boundary must be"):
        friction_optimum(np.zeros((8, 2)), 2, 0.5)
    with pytest.raises(ValueError, match="generation_size"):
        FrictionGAConfig(generation_size=5)
    with pytest.raises(ValueError, match="completion_window"):
        FrictionGAConfig(completion_window=0)
    with pytest.raises(ValueError, match="islands"):
        FrictionGAConfig(islands=0)
    with pytest.raises(TypeError, match="FrictionGAConfig"):
        friction_ga(b, 2, 0.5, jax.random.key(0), config={"islands": 2})
    with pytest.raises(ValueError, match="keys must be jax.random.key"):
        friction_ga(b, 2, 0.5, 0)
    for bad in (-0.1, float("nan"), float("inf"), True, "0.1"):
        with pytest.raises(ValueError, match="travel_weight must be a finite number >= 0"):
            FrictionGAConfig(travel_weight=bad)
    for bad in (np.zeros((3, 2)), np.zeros(4), np.array([[0.0, 1.0], [np.nan, 0.0]])):
        with pytest.raises(ValueError, match="reference must be the 2 contact points"):
            friction_ga(b, 2, 0.5, jax.random.key(0), FrictionGAConfig(travel_weight=0.1), reference=bad)


# ---------------------------------------------------------------- robust force closure
def oracle_margin(b: Boundary, idx, mu: float, angle_deg: float, slide_mm: float) -> float:
    """friction_margin's definition in float64 (margin.py, steps 1-3): the oracle's eps_1
    less the largest wrench reach of the contacts."""
    p = np.asarray(b.points, np.float64)[list(idx)]
    r = np.linalg.norm(p - np.asarray(b.centroid, np.float64), axis=1) / float(b.rho)
    turn = np.asarray(b.turn_rate, np.float64)[list(idx)]
    a = 2 * np.sin(0.5 * np.minimum(np.deg2rad(angle_deg) + slide_mm * turn, np.pi))
    eta = np.sqrt(1 + mu * mu) * np.sqrt(a ** 2 + (a * r + slide_mm / float(b.rho)) ** 2)
    return oracle_eps(b, idx, mu) - float(eta.max())


@pytest.mark.slow  # (25 s: the robust proofs and GAs of k = 2, 3 compile)
@pytest.mark.parametrize("case", range(4))
def test_robust_proof_matches_numpy_brute_force(case):
    """With tolerances the proof's optimum is the best grasp whose oracle margin is positive
    (within float32 noise of 0), and the GA's answer keeps a positive margin too."""
    seed = (300, 302, 303, 306)[case]  # (301 draws a polygon that crosses itself)
    rng = np.random.default_rng(seed)
    k, mu = (2, 3)[case % 2], (0.5, 1.0)[case // 2]
    b = tiny_boundary(rng, 18)
    angle, slide = 1.0, 0.2
    problem = jg.GraspProblem(fingers=k, friction=mu, normal_tolerance_deg=angle, slide_tolerance_mm=slide)
    every = brute_force(b, k, mu)
    margins = {t: oracle_margin(b, t, mu, angle, slide) for t in every}
    robust = {t: e for t, e in every.items() if margins[t] > 0}
    assert 0 < len(robust) < len(every)  # the tolerance rules some closed grasps out, not all
    r = friction_optimum(b, problem)
    got = tuple(r.indices.tolist())
    assert bool(r.feasible) and got in every and margins[got] > -1e-5
    best = max(robust.values())
    loose = max(e for t, e in every.items() if margins[t] > -1e-5)  # what float32 noise could let in
    assert best - max(RTOL * best, ATOL) <= float(r.epsilon) <= loose + max(RTOL * loose, ATOL)
    cold = friction_optimum(b, k, mu)
    assert float(cold.epsilon) >= float(r.epsilon)  # a robust grasp is a grasp
    tiny = FrictionGAConfig(generation_size=8, max_generations=4, stall_generations=4, completion_sweeps=1)
    g = friction_ga(b, problem, jax.random.key(seed), tiny)
    assert bool(g.feasible) and float(jg.friction_margin(b, g.indices, mu, angle, slide)) > 0
    assert float(g.epsilon) <= float(r.epsilon) + max(RTOL * float(r.epsilon), ATOL)
