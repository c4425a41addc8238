"""Tests for jaxgrasp.shapes: the paper's 200 synthetic slowly deforming polygons."""
from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import directed_hausdorff, pdist

from jaxgrasp.shapes import (
    KINDS,
    SyntheticSuite,
    deform_step,
    is_simple,
    polygon_clearance,
    sample_polygon,
    starting_polygon,
    synthetic_suite,
)


# ---------------------------------------------------------------- independent helpers
def signed_area(p) -> float:
    p = np.asarray(p, float)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def _segments_intersect(a, b, c, d) -> bool:
    """Closed segments [a, b] and [c, d] share a point (textbook orientation test)."""

    def orient(p, q, r):
        v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        return 0 if abs(v) < 1e-12 else (1 if v > 0 else -1)

    def on_segment(p, q, r):  # q on [p, r], given collinear
        return min(p[0], r[0]) <= q[0] <= max(p[0], r[0]) and min(p[1], r[1]) <= q[1] <= max(p[1], r[1])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if o1 != o2 and o3 != o4:
        return True
    return ((o1 == 0 and on_segment(a, c, b)) or (o2 == 0 and on_segment(a, d, b))
            or (o3 == 0 and on_segment(c, a, d)) or (o4 == 0 and on_segment(c, b, d)))


def brute_force_simple(v) -> bool:
    """No two non-adjacent sides share a point (pure-Python double loop)."""
    n = len(v)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_intersect(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]):
                return False
    return True


def gaps(p) -> np.ndarray:
    return np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)


def hausdorff(a, b) -> float:
    return max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0])


@pytest.fixture(scope="module")
def suite() -> SyntheticSuite:
    return synthetic_suite(0)


@pytest.fixture(scope="module")
def coarse() -> SyntheticSuite:
    return synthetic_suite(0, spacing_mm=4.0)


def all_frames(s: SyntheticSuite):
    for seq_pts, seq_v in zip(s.sequences, s.vertices):
        for pts, v in zip(seq_pts, seq_v):
            yield pts, v


# ---------------------------------------------------------------- the suite
def test_default_suite_has_200_shapes(suite):
    assert len(suite) == 200
    assert suite.n_sequences == 20 and suite.frames == 10
    assert len(suite.shapes()) == 200
    assert all(len(seq) == 10 for seq in suite.sequences)
    assert all(len(seq) == 10 for seq in suite.vertices)
    assert len(suite.kinds) == 20 and set(suite.kinds) == set(KINDS)
    assert suite.seed == 0 and suite.spacing_mm == 1.0
    # sequence-major order
    assert suite.shapes()[13] is suite.sequences[1][3]
    for pts in suite.shapes():
        assert pts.dtype == np.float64 and pts.ndim == 2 and pts.shape[1] == 2


def test_starting_kinds_have_the_right_vertex_counts(suite):
    expect = {"rectangle": 4, "triangle": 3}
    for kind, seq in zip(suite.kinds, suite.vertices):
        if kind in expect:
            assert len(seq[0]) == expect[kind]
        else:
            assert 5 <= len(seq[0]) <= 9


def test_deterministic_for_a_seed_and_different_for_another(suite):
    again = synthetic_suite(0)
    for a, b in zip(suite.shapes(), again.shapes()):
        np.testing.assert_array_equal(a, b)
    other = synthetic_suite(1)
    assert any(a.shape != b.shape or not np.array_equal(a, b)
               for a, b in zip(suite.shapes(), other.shapes()))
    assert not np.array_equal(suite.vertices[0][0], other.vertices[0][0])


def test_vertices_do_not_depend_on_spacing_and_prefixes_agree(suite, coarse):
    for va, vb in zip(suite.vertices, coarse.vertices):
        for a, b in zip(va, vb):
            np.testing.assert_array_equal(a, b)
    small = synthetic_suite(0, n_sequences=3, frames=4)
    for s in range(3):
        for t in range(4):
            np.testing.assert_array_equal(small.vertices[s][t], suite.vertices[s][t])


def test_frames_are_ccw_simple_without_repeats(suite):
    for pts, v in all_frames(suite):
        assert signed_area(pts) > 0 and signed_area(v) > 0
        assert brute_force_simple(v)
        assert gaps(pts).min() > 1e-6  # no repeated consecutive points, no closing duplicate
        assert gaps(v).min() > 1e-6


def test_sampled_boundary_is_simple(suite):
    # the sampled polygon itself (not just its vertices) must not self-intersect
    for pts in suite.shapes()[::37]:
        assert is_simple(pts)


def test_size_40_to_120_mm(suite):
    for seq in suite.vertices:
        start = pdist(seq[0]).max()
        assert 40.0 <= start <= 100.0 + 1e-9
        for v in seq:
            assert 40.0 <= pdist(v).max() <= 120.0 + 1e-9
    for pts in suite.shapes():
        extent = np.ptp(pts, axis=0).max()
        assert 40.0 <= extent <= 120.0 + 1e-9


@pytest.mark.parametrize("spacing", [1.0, 4.0])
def test_spacing_between_consecutive_points(spacing):
    s = synthetic_suite(0, spacing_mm=spacing) if spacing != 1.0 else synthetic_suite(0)
    for pts, v in all_frames(s):
        g = gaps(pts)
        assert g.max() <= 1.5 * spacing
        assert g.max() <= spacing + 1e-9  # in fact never above the spacing
        assert 0.5 * spacing <= np.median(g) <= spacing + 1e-9
        # every vertex is one of the sampled points, in order
        hits = [int(np.flatnonzero(np.all(pts == vert, axis=1))[0]) for vert in v]
        assert hits == sorted(hits) and hits[0] == 0


def test_point_counts_fit_the_camera_and_a_512_bucket(suite, coarse):
    fine = suite.counts()
    assert fine.shape == (20, 10)
    assert fine.max() <= 512
    assert 100 <= fine.min() and 150 <= np.median(fine) <= 400
    c4 = coarse.counts()
    assert c4.max() < fine.max() / 2 and np.median(c4) < np.median(fine) / 3
    assert np.all(c4 >= 4 * 3)


def test_consecutive_frames_change_slowly(suite):
    """Measures: relative area growth per step (= symmetric-difference area / area, since
    the new polygon contains the old one) and the Hausdorff distance between the sampled
    boundaries."""
    growth, dist = [], []
    for seq_pts, seq_v in zip(suite.sequences, suite.vertices):
        for t in range(len(seq_v) - 1):
            a0, a1 = signed_area(seq_v[t]), signed_area(seq_v[t + 1])
            growth.append((a1 - a0) / a0)
            dist.append(hausdorff(seq_pts[t], seq_pts[t + 1]))
    growth, dist = np.array(growth), np.array(dist)
    assert np.all(growth > 0) and growth.max() <= 0.15
    assert np.all(dist > 0) and dist.max() <= 8.0
    assert np.median(dist) <= 6.0


def test_each_step_splits_one_side_and_pushes_outward(suite):
    for seq in suite.vertices:
        for t in range(len(seq) - 1):
            old, new = seq[t], seq[t + 1]
            n, m = len(old), len(new)
            assert m > n  # a side was split: vertices were added
            # the old vertices are kept, in order, and the new ones form one contiguous run
            # inserted after some vertex i: new = old[:i+1] + inserted + old[i+1:]
            differs = [k for k in range(n) if not np.array_equal(new[k], old[k])]
            i = differs[0] - 1 if differs else n - 1
            np.testing.assert_array_equal(new[: i + 1], old[: i + 1])
            np.testing.assert_array_equal(new[i + 1 + (m - n):], old[i + 1:])
            inserted = new[i + 1: i + 1 + (m - n)]
            a, b = old[i], old[(i + 1) % n]
            e = b - a
            # strictly on the outward (right) side of the split side A -> B, and between
            # the perpendiculars through A and B
            cross = e[0] * (inserted[:, 1] - a[1]) - e[1] * (inserted[:, 0] - a[0])
            along = (inserted - a) @ e / (e @ e)
            assert np.all(cross < 0)
            assert np.all((along > 0) & (along < 1)) and np.all(np.diff(along) > 0)


# ---------------------------------------------------------------- boundaries
def test_boundaries_batch(suite):
    batch = suite.boundaries()
    assert batch.points.shape[0] == 200 and batch.points.shape[2] == 2
    assert batch.bucket <= 512 and batch.bucket % 64 == 0
    counts = np.asarray(batch.count)
    np.testing.assert_array_equal(counts, [len(p) for p in suite.shapes()])
    for k in (0, 57, 199):
        pts = suite.shapes()[k]
        np.testing.assert_allclose(np.asarray(batch.points[k, : len(pts)]), pts, atol=1e-4)
    assert np.all(np.asarray(batch.area) > 0)


def test_sequence_boundaries_shape(suite):
    sb = suite.sequence_boundaries(window=2)
    bucket = sb.points.shape[2]
    assert sb.points.shape == (20, 10, bucket, 2) and bucket <= 512
    assert sb.normals.shape == (20, 10, bucket, 2)
    assert sb.count.shape == (20, 10) and sb.centroid.shape == (20, 10, 2)
    np.testing.assert_array_equal(np.asarray(sb.count), suite.counts())
    np.testing.assert_allclose(np.asarray(sb.points[3, 7, : len(suite.sequences[3][7])]),
                               suite.sequences[3][7], atol=1e-4)


def test_suite_is_fast():
    synthetic_suite(3)  # warm
    t0 = time.perf_counter()
    synthetic_suite(4)
    assert time.perf_counter() - t0 < 1.0


def test_arrays_are_read_only(suite):
    with pytest.raises(ValueError):
        suite.sequences[0][0][0, 0] = 1.0
    with pytest.raises(ValueError):
        suite.vertices[0][0][0, 0] = 1.0


def test_bad_arguments():
    with pytest.raises(ValueError):
        synthetic_suite(0, n_sequences=0)
    with pytest.raises(ValueError):
        synthetic_suite(0, kinds=("circle",))
    with pytest.raises(ValueError):
        sample_polygon([[0, 0], [1, 0], [0, 1]], 0.0)
    with pytest.raises(ValueError):
        starting_polygon(0, "circle")
    with pytest.raises(ValueError):  # no side long enough to split
        deform_step(0, [[0, 0], [5, 0], [5, 5], [0, 5]])


# ---------------------------------------------------------------- helpers
def test_sample_polygon_reverses_clockwise_input():
    cw = [[0, 0], [0, 3], [3, 3], [3, 0]]
    pts = sample_polygon(cw, 1.0)
    assert signed_area(pts) > 0
    np.testing.assert_array_equal(pts[0], [0, 0])
    assert len(pts) == 12 and np.allclose(gaps(pts), 1.0)


@settings(max_examples=50, deadline=None)
@given(
    w=st.floats(5, 100), h=st.floats(5, 100), spacing=st.floats(0.3, 7.0),
    angle=st.floats(0, 6.3),
)
def test_sample_polygon_gap_property(w, h, spacing, angle):
    c, s = np.cos(angle), np.sin(angle)
    rect = np.array([[0, 0], [w, 0], [w, h], [0, h]]) @ np.array([[c, s], [-s, c]])
    pts = sample_polygon(rect, spacing)
    g = gaps(pts)
    assert g.max() <= spacing * (1 + 1e-9) and g.min() > 0
    assert abs(g.sum() - 2 * (w + h)) < 1e-6 * (w + h)


def test_clearance_and_simplicity_helpers():
    square = [[0, 0], [10, 0], [10, 10], [0, 10]]
    assert polygon_clearance(square) == pytest.approx(10.0)
    assert is_simple(square) and not is_simple(square, clearance_mm=10.0)
    bowtie = [[0, 0], [10, 10], [10, 0], [0, 10]]
    assert not is_simple(bowtie) and not brute_force_simple(bowtie)
    folded = [[0, 0], [10, 0], [5, 5], [10, 10], [0, 10], [5, 0]]  # last side folds back on the first
    assert not is_simple(folded)
    assert not is_simple([[0, 0], [10, 0], [10, 10], [5, 0], [0, 10]])  # vertex on a side
    assert polygon_clearance([[0, 0], [1, 0], [0, 1]]) == float("inf")


def test_deform_step_is_pure_for_a_seed():
    square = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]])
    before = square.copy()
    a = deform_step(7, square)
    b = deform_step(np.random.default_rng(7), square)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(square, before)  # input untouched
    assert len(a) in (5, 6) and signed_area(a) > signed_area(square)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), kind=st.sampled_from(KINDS))
def test_deform_chain_stays_valid(seed, kind):
    rng = np.random.default_rng(seed)
    v = starting_polygon(rng, kind)
    for _ in range(6):
        sides = np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)
        if sides.max() < 15.0:  # nothing left to split: the documented end of a chain
            with pytest.raises(ValueError, match="no side"):
                deform_step(rng, v)
            break
        new = deform_step(rng, v)
        assert len(new) > len(v)
        assert brute_force_simple(new) and signed_area(new) > signed_area(v) > 0
        assert (signed_area(new) - signed_area(v)) / signed_area(v) <= 0.12 + 1e-9
        assert pdist(new).max() <= 120.0 + 1e-9
        v = new
