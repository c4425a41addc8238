"""Inputs that used to give answers that look right and are not, and the messages of the
public entry points (issue 13): self-intersecting boundaries are rejected, a result says
whether its grasp is feasible, a wrong argument type names the function and what it
expected, and a boundary over the bucket limit names the resampling options."""
from __future__ import annotations


import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import vision as V
from jaxgrasp.boundary import self_crossing
from jaxgrasp.refine import RefineConfig, refine
from jaxgrasp.render import render_demo_frames

#: The GA's answer is not the point here: a short exact GA (and the default's structure,
#: robust, shortened: its stall limit and generation cap are traced).
EXACT = {"normal_tolerance_deg": 0.0, "slide_tolerance_mm": 0.0}
FAST = jg.GAConfig(stall_generations=60, max_generations=400, polish="none", **EXACT)
DEFAULT = jg.GAConfig(stall_generations=60, max_generations=400)
PAPER = jg.GAConfig.paper().replace(stall_generations=60, max_generations=400)


def ellipse(n=40, a=30.0, b=18.0) -> np.ndarray:
    t = 2 * np.pi * np.arange(n) / n
    return np.stack([a * np.cos(t), b * np.sin(t)], axis=1)


def figure_eight(n=80) -> np.ndarray:
    """Two lobes of different size crossing at (-10, 0) (no point at the crossing)."""
    t = 2 * np.pi * (np.arange(n) + 0.5) / n
    return np.stack([30 * np.cos(t) + 10 * np.cos(2 * t), 15 * np.sin(2 * t)], axis=1)


@pytest.fixture(scope="module")
def oval():
    return jg.Boundary.from_points(ellipse(60))


# ------------------------------------------------------------------ item 9: simple polygons
def test_two_swapped_points_are_rejected_naming_the_crossing_edges():
    pts = ellipse()
    pts[[10, 11]] = pts[[11, 10]]
    with pytest.raises(ValueError, match=r"not a simple polygon: its edges 9 .* and 11 .*in order along the outline"):
        jg.Boundary.from_points(pts)
    # the edges are named by the input's points, whatever the orientation
    with pytest.raises(ValueError, match=r"edges 9 \(points 9 -> 10\) and 11 \(points 11 -> 12\)"):
        jg.Boundary.from_points(pts)
    rev = pts[::-1].copy()  # clockwise: point k of the input is point 39 - k here
    with pytest.raises(ValueError, match=r"edges 27 .* and 29 "):
        jg.Boundary.from_points(rev)


def test_an_asymmetric_figure_eight_is_rejected():
    with pytest.raises(ValueError, match="not a simple polygon"):
        jg.Boundary.from_points(figure_eight())
    with pytest.raises(ValueError, match="not a simple polygon"):
        jg.pad_boundaries([ellipse(), figure_eight()])


@pytest.mark.parametrize("pts, edges", [
    # two squares touching at a corner: the point (2, 2) is visited twice
    ([[0, 0], [2, 0], [2, 2], [4, 2], [4, 4], [2, 4], [2, 2], [0, 2]], (1, 5)),
    # a vertex on another edge (a T)
    ([[0, 0], [4, 0], [4, 2], [2, 2], [2, 0.0], [1, 3], [0, 3]], (0, 3)),
    # a collinear overlap: edge 4 runs back along edge 0 (edge 3 ends on it first)
    ([[0, 0], [6, 0], [6, 2], [4, 2], [4, 0], [2, 0], [2, 3], [0, 3]], (0, 3)),
    # a thin spike is simple; one of zero width folds back along its own edge (edge 3 back
    # over edge 2: edge 4 leaves from inside edge 2 and overlaps it, edge 1 ends on it)
    ([[0, 0], [4, 0], [4, 4], [6, 4], [4, 4.0001], [0, 4]], None),
    ([[0, 0], [4, 0], [4, 4], [6, 4], [5, 4], [0, 4]], (1, 4)),
])
def test_touching_and_overlapping_edges_count_as_crossings(pts, edges):
    got = self_crossing(np.asarray(pts, float))
    assert got == edges
    if edges is not None:
        with pytest.raises(ValueError, match=f"edges {edges[0]} .* and {edges[1]} "):
            jg.Boundary.from_points(pts, window=1)


def brute_force(p) -> tuple[int, int] | None:
    """Every pair of edges tested (the definition of ``self_crossing``, O(N^2))."""
    n = len(p)
    best = None
    for i in range(n):
        a, b = p[i], p[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            c, d = p[j], p[(j + 1) % n]
            if _meet(a, b, c, d):
                best = (i, j) if best is None else min(best, (i, j))
    return best


def _meet(a, b, c, d) -> bool:
    def orient(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    def on(p, q, r):
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])

    s1, s2, s3, s4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if s1 * s2 < 0 and s3 * s4 < 0:
        return True
    return ((s1 == 0 and on(a, b, c)) or (s2 == 0 and on(a, b, d)) or (s3 == 0 and on(c, d, a))
            or (s4 == 0 and on(c, d, b)))


def test_self_crossing_agrees_with_every_pair_tested():
    rng = np.random.default_rng(0)
    for trial in range(400):
        n = int(rng.integers(4, 30))
        if trial % 2:  # small integer grids: many touching and collinear edges
            p = rng.integers(0, 5, (n, 2)).astype(float)
        else:  # star-shaped polygons, some with two points swapped
            t = np.sort(rng.uniform(0, 2 * np.pi, n))
            p = rng.uniform(1, 2, n)[:, None] * np.stack([np.cos(t), np.sin(t)], 1)
            if trial % 4 == 0:
                i = int(rng.integers(0, n - 1))
                p[[i, i + 1]] = p[[i + 1, i]]
        keep = np.ones(len(p), bool)
        keep[1:] = np.any(p[1:] != p[:-1], axis=1)
        p = p[keep]
        while len(p) > 1 and np.all(p[-1] == p[0]):
            p = p[:-1]
        if len(p) < 3:
            continue
        assert self_crossing(p) == brute_force(p), (trial, p.tolist())


def test_the_boundaries_the_library_makes_are_simple():
    suite = jg.synthetic_suite(0)
    assert all(self_crossing(s) is None for s in suite.shapes())
    # pixel contours (runs of collinear edges) and sub-pixel curves of rendered frames
    frames = render_demo_frames(40, seed=3)[::8]
    for model in V.BOUNDARY_MODELS:
        for fb in V.boundaries_from_frames(frames, model=model):
            assert fb.ok, (model, fb.reason)


@pytest.mark.slow
# ------------------------------------------------------------------ item 10: feasible
def test_a_grasp_that_misses_the_separation_is_not_feasible(oval):
    r = jg.solve(oval, FAST.replace(min_separation_mm=1000.0), jax.random.key(0))
    assert not bool(r.feasible) and int(r.violations) > 0
    assert float(r.objective) <= -1e20  # (the objective keeps its encoding)
    ok = jg.solve(oval, FAST, jax.random.key(0))
    assert bool(ok.feasible) and int(ok.violations) == 0 and bool(ok.form_closure)


@pytest.mark.slow
@pytest.mark.parametrize("config", [DEFAULT, PAPER], ids=["default", "paper"])
def test_an_ellipse_has_a_feasible_grasp(oval, config):
    r = jg.solve(oval, config, jax.random.key(1))
    assert bool(r.feasible) and int(r.violations) == 0
    if config.robust:  # feasible: the margin of the config's tolerance holds
        assert float(r.robust_margin) > 0
    bad = jg.solve(oval, config.replace(min_separation_mm=1000.0), jax.random.key(1))
    assert not bool(bad.feasible)


@pytest.mark.slow
def test_feasible_counts_the_robust_margin(oval):
    """A tolerance no grasp of the ellipse survives: exact form closure is not enough."""
    cfg = FAST.replace(normal_tolerance_deg=60.0)
    r = jg.solve(oval, cfg, jax.random.key(0))
    assert bool(r.form_closure) and not bool(r.feasible) and float(r.robust_margin) <= 0


@pytest.mark.slow
def test_track_and_exhaustive_say_whether_the_grasp_is_feasible(oval):
    frames = jg.pad_boundaries([ellipse(60), ellipse(60, 31.0, 17.5), ellipse(60, 32.0, 17.0)])
    tr = jg.track(frames, FAST, jax.random.key(0))
    assert tr.grasp.feasible.shape == (1, 3)
    np.testing.assert_array_equal(np.asarray(tr.grasp.feasible), np.asarray(tr.grasp.violations) == 0)
    tr = jg.track(frames, FAST.replace(min_separation_mm=1000.0), jax.random.key(0))
    assert not np.asarray(tr.grasp.feasible).any()
    ex = jg.exhaustive(oval)
    assert ex.feasible is True and ex.violations == 0
    ex = jg.exhaustive(oval, min_separation_mm=1000.0)
    assert ex.feasible is False and ex.n_feasible == 0


@pytest.mark.slow
def test_refined_results_keep_feasible(oval):
    batch = jg.pad_boundaries([ellipse(60)])
    # (the key as jg.solve passes it: the program of the separation test's solve of the oval)
    res = jg.solve_batch(batch, FAST, jax.random.key(0)[None])
    out = jg.refine_frames(batch, res, FAST, RefineConfig(steps=10))
    np.testing.assert_array_equal(np.asarray(out.feasible), np.asarray(out.violations) == 0)
    assert bool(out.feasible[0])


# ------------------------------------------------------------------ item 12: messages
def _batch():
    return jg.pad_boundaries([ellipse(), ellipse(40, 25.0, 20.0)])


@pytest.mark.parametrize("call, match", [
    (lambda b: jg.solve(ellipse(), FAST, jax.random.key(0)),
     (r"solve: boundary must be a jaxgrasp.Boundary \(build one with Boundary.from_points\(points_mm\)\), "
      r"got numpy.ndarray")),
    (lambda b: jg.solve(ellipse().tolist(), FAST, jax.random.key(0)), r"solve: boundary .* got list"),
    (lambda b: jg.solve(b, {"stall_generations": 10}, jax.random.key(0)),
     r"solve: config must be a GAConfig, got dict \(GAConfig\(\*\*d\) builds one"),
    (lambda b: jg.solve(b, "paper", jax.random.key(0)), r"solve: config must be a GAConfig, got str .*load_config"),
    (lambda b: jg.solve_batch(ellipse()[None], FAST, jax.random.key(0)),
     r"solve_batch: boundaries must be a batched jaxgrasp.Boundary .*pad_boundaries.*got numpy.ndarray"),
    (lambda b: jg.solve_batch(_batch(), {}, jax.random.key(0)), r"solve_batch: config must be a GAConfig, got dict"),
    (lambda b: jg.track([b, b], FAST, jax.random.key(0)), r"track: frames must be a jaxgrasp.Boundary .*got list"),
    (lambda b: jg.track(_batch(), {}, jax.random.key(0)), r"track: config must be a GAConfig, got dict"),
    (lambda b: jg.track(_batch(), FAST, jax.random.key(0), tracking={}),
     r"track: tracking must be a TrackConfig, got dict"),
    (lambda b: jg.exhaustive(ellipse()), r"exhaustive: boundary must be a jaxgrasp.Boundary .*got numpy.ndarray"),
    (lambda b: jg.refine_frames(ellipse(), None, FAST), r"refine_frames: boundaries must be a batched"),
    (lambda b: jg.refine_frames(_batch(), {}, FAST), r"refine_frames: results must be a SolveResult, got dict"),
    (lambda b: jg.refine_frames(_batch(), None, {}), r"refine_frames: results must be a SolveResult, got NoneType"),
    (lambda b: refine(ellipse(), jnp.arange(4), FAST.params(), FAST.structure()),
     r"refine: boundary must be a jaxgrasp.Boundary"),
    (lambda b: refine(b, jnp.arange(4), FAST, FAST.structure()),
     r"refine: params must be a GAParams, got jaxgrasp.GAConfig"),
    (lambda b: jg.pad_boundaries(b), r"pad_boundaries: boundaries must be a sequence .*got jaxgrasp.Boundary"),
    (lambda b: jg.pad_boundaries(ellipse()), r"pad_boundaries: boundaries must be a sequence .*got numpy.ndarray"),
    (lambda b: jg.pad_boundaries([b, {"x": 1}]), r"pad_boundaries: boundary 1 must be a jaxgrasp.Boundary or .*dict"),
    (lambda b: jg.form_closure(ellipse(), jnp.arange(4)), r"form_closure: boundary must be a jaxgrasp.Boundary"),
    (lambda b: jg.paper_objective(ellipse(), jnp.arange(4)), r"paper_objective: boundary must be"),
    (lambda b: jg.paper_terms(ellipse(), jnp.arange(4)), r"paper_terms: boundary must be"),
    (lambda b: jg.epsilon_quality(ellipse(), jnp.arange(4)), r"epsilon_quality: boundary must be"),
    (lambda b: jg.accessibility_closure(ellipse(), jnp.arange(4)), r"accessibility_closure: boundary must be"),
    (lambda b: jg.contact_wrenches(ellipse(), jnp.arange(4)), r"contact_wrenches: boundary must be"),
    (lambda b: jg.closure_cofactors(ellipse(), jnp.arange(4)), r"closure_cofactors: boundary must be"),
    (lambda b: jg.robust_margin(ellipse(), jnp.arange(4), 1.0, 0.1), r"robust_margin: boundary must be"),
    (lambda b: jg.gather_contacts(ellipse(), jnp.arange(4)), r"gather_contacts: boundary must be"),
])
def test_a_wrong_type_names_the_function_and_what_it_expected(oval, call, match):
    with pytest.raises(TypeError, match=match):
        call(oval)


@pytest.mark.parametrize("call, match", [
    (lambda b: jg.solve(_batch(), FAST, jax.random.key(0)),
     r"solve: boundary must be one unbatched Boundary, got a batch of shape \(2,\) \(use solve_batch"),
    (lambda b: jg.solve_batch(b, FAST, jax.random.key(0)), r"solve_batch: boundaries must be a batched Boundary"),
    (lambda b: jg.solve(b, FAST, 0), r"solve: keys must be jax.random.key values .*got int"),
    (lambda b: jg.solve(b, FAST, jax.random.PRNGKey(0)), r"solve: keys must be .*jax.random.key\(seed\)"),
    (lambda b: jg.exhaustive(_batch()), r"exhaustive: boundary must be one unbatched Boundary"),
    (lambda b: jg.form_closure(_batch(), jnp.arange(4)), r"form_closure: boundary must be one unbatched .*vmap"),
    (lambda b: jg.form_closure(b, jnp.arange(3)), r"form_closure: indices must have shape \(\.\.\., 4\) .*got \(3,\)"),
    (lambda b: jg.paper_objective(b, [[0, 1, 2]]), r"paper_objective: indices must have shape .*got \(1, 3\)"),
])
def test_a_wrong_shape_names_the_function_and_what_it_expected(oval, call, match):
    with pytest.raises(ValueError, match=match):
        call(oval)


@pytest.mark.slow
def test_the_checks_hold_under_jit_and_vmap(oval):
    """The checks look at types and shapes on the host: traced arguments pass them."""
    idx = jnp.array([0, 15, 30, 45])
    want = bool(jg.form_closure(oval, idx))
    assert bool(jax.jit(jg.form_closure)(oval, idx)) == want
    batch = jg.pad_boundaries([ellipse(60), ellipse(60)])
    np.testing.assert_array_equal(np.asarray(jax.vmap(jg.form_closure)(batch, jnp.stack([idx, idx]))), [want, want])
    assert jax.jit(jg.paper_objective)(oval, idx).shape == ()


# ------------------------------------------------------------------ item 13: the bucket limit
def test_a_boundary_over_the_bucket_limit_names_the_resampling_options():
    pts = ellipse(5000, 300.0, 200.0)
    with pytest.raises(ValueError, match=r"5000 points.*max_bucket 4096.*resample_mm=.*--resample-mm"):
        jg.Boundary.from_points(pts)
    with pytest.raises(ValueError, match=r"more than bucket 64 holds.*bucket=128"):
        jg.Boundary.from_points(ellipse(100), bucket=64)
    (fb,) = V.boundaries_from_frames(render_demo_frames(1), max_bucket=64)
    assert not fb.ok and "--resample-mm" in fb.reason and "resample_mm=" in fb.reason
