"""Tests for jaxgrasp.boundary: building, validating and padding boundaries.

The reference values are computed independently here (shoelace formulas by hand,
matplotlib's point-in-polygon test, closed-form centroids), never by the library.
"""
from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path

from jaxgrasp.boundary import (
    BUCKET_MULTIPLE,
    DEFAULT_WINDOW,
    Boundary,
    bucket_for,
    pad_boundaries,
)


# ---------------------------------------------------------------- independent helpers
def signed_area(p) -> float:
    p = np.asarray(p, float)
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def sample_sides(vertices, spacing=1.0) -> np.ndarray:
    """Points every ``spacing`` along each side of a closed polygon (vertices included)."""
    v = np.asarray(vertices, float)
    out = []
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        m = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing - 1e-9)))
        out.extend(a + (j / m) * (b - a) for j in range(m))
    return np.array(out)


def circle(radius=20.0, n=200, centre=(50.0, 40.0)) -> np.ndarray:
    t = 2 * np.pi * np.arange(n) / n
    return np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)


#: An L: [0,40]x[0,10] u [0,10]x[10,30]; area 600, centroid (15, 10), perimeter 140.
L_VERTICES = np.array([[0, 0], [40, 0], [40, 10], [10, 10], [10, 30], [0, 30]], float)

#: A concave star (10 spikes), radius 15..30 mm.
def star(n_spikes=10, r_in=15.0, r_out=30.0) -> np.ndarray:
    t = np.pi * np.arange(2 * n_spikes) / n_spikes
    r = np.where(np.arange(2 * n_spikes) % 2 == 0, r_out, r_in)
    return np.stack([60 + r * np.cos(t), 60 + r * np.sin(t)], axis=1)


# ---------------------------------------------------------------- orientation, cleaning
def test_clockwise_input_is_made_counter_clockwise_keeping_point_zero():
    ccw = sample_sides(L_VERTICES)
    assert signed_area(ccw) > 0
    cw = np.concatenate([ccw[:1], ccw[:0:-1]])  # the same polygon, clockwise, point 0 first
    assert signed_area(cw) < 0
    b = Boundary.from_points(cw)
    pts = b.valid_points()
    assert signed_area(pts) > 0
    assert float(b.area) == pytest.approx(600.0, rel=1e-6)
    np.testing.assert_allclose(pts, ccw, atol=1e-5)  # exactly the CCW order, from point 0
    b2 = Boundary.from_points(ccw)
    np.testing.assert_array_equal(np.asarray(b2.points), np.asarray(b.points))
    np.testing.assert_array_equal(np.asarray(b2.normals), np.asarray(b.normals))


def _same_cycle(a, b) -> bool:
    """a is a cyclic rotation of b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return False
    return any(np.array_equal(np.roll(a, -s, axis=0), b) for s in range(len(a)))


def test_closing_duplicate_and_consecutive_duplicates_are_removed():
    pts = sample_sides(L_VERTICES)
    n = len(pts)
    closed = np.concatenate([pts, pts[:1]])
    b = Boundary.from_points(closed)
    assert int(b.count) == n
    assert _same_cycle(b.valid_points(), pts)
    dup = np.repeat(pts, np.where(np.arange(n) % 7 == 0, 3, 1), axis=0)  # some points x3
    assert len(dup) > n
    b = Boundary.from_points(np.concatenate([dup, pts[:1], pts[:1]]))
    assert int(b.count) == n
    assert _same_cycle(b.valid_points(), pts)
    # no two consecutive points (cyclically) are equal
    v = b.valid_points()
    assert np.all(np.linalg.norm(v - np.roll(v, 1, axis=0), axis=1) > 0)
    # duplicates in the middle keep the order and point 0 first
    b = Boundary.from_points(dup)
    np.testing.assert_array_equal(b.valid_points(), pts)


def test_closing_duplicate_keeps_point_zero_first():
    sq = [[0, 0], [10, 0], [10, 10], [0, 10]]
    b = Boundary.from_points(sq + [[0, 0]])
    np.testing.assert_array_equal(b.valid_points(), sq)


# ---------------------------------------------------------------- normals
@pytest.mark.parametrize("name", ["circle", "L", "star"])
@pytest.mark.parametrize("window", [1, 3])
def test_normals_are_unit_and_point_inward(name, window):
    pts = {"circle": circle(), "L": sample_sides(L_VERTICES), "star": sample_sides(star())}[name]
    for points in (pts, pts[::-1]):  # both orientations
        b = Boundary.from_points(points, window=window)
        n = int(b.count)
        p = np.asarray(b.points, float)[:n]
        a = np.asarray(b.normals, float)[:n]
        np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-6)
        poly = Path(p)
        inside = poly.contains_points(p + 0.5 * a)
        outside = poly.contains_points(p - 0.5 * a)
        assert inside.all(), f"{(~inside).sum()} normals of {name} point outward"
        assert not outside.any()


def test_normals_on_straight_sides_are_the_side_normal():
    b = Boundary.from_points(sample_sides(L_VERTICES), window=DEFAULT_WINDOW)
    p = b.valid_points()
    a = np.asarray(b.normals)[: int(b.count)]
    bottom = (p[:, 1] == 0) & (p[:, 0] >= 3) & (p[:, 0] <= 37)  # >= k from the corners
    right = (p[:, 0] == 40) & (p[:, 1] >= 3) & (p[:, 1] <= 7)
    left = (p[:, 0] == 0) & (p[:, 1] >= 3) & (p[:, 1] <= 27)
    assert bottom.sum() == 35 and right.sum() == 5 and left.sum() == 25
    np.testing.assert_allclose(a[bottom], np.tile([0.0, 1.0], (35, 1)), atol=1e-7)
    np.testing.assert_allclose(a[right], np.tile([-1.0, 0.0], (5, 1)), atol=1e-7)
    np.testing.assert_allclose(a[left], np.tile([1.0, 0.0], (25, 1)), atol=1e-7)


@pytest.mark.parametrize("window", [1, 2, 3, 5])
def test_normals_are_the_left_normal_of_the_window_chord(window):
    pts = sample_sides(star())  # corners and reflex corners: the window matters
    b = Boundary.from_points(pts, window=window)
    n = len(pts)
    chord = np.roll(pts, -window, axis=0) - np.roll(pts, window, axis=0)  # x[i+k] - x[i-k]
    left = np.stack([-chord[:, 1], chord[:, 0]], axis=1)
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    np.testing.assert_allclose(np.asarray(b.normals)[:n], left, atol=1e-6)
    other = Boundary.from_points(pts, window=window + 1)
    assert np.abs(np.asarray(other.normals)[:n] - left).max() > 0.05


def test_normals_of_a_circle_are_radial():
    c = np.array([50.0, 40.0])
    for window in (1, 3, 5):
        b = Boundary.from_points(circle(centre=c), window=window)
        p = b.valid_points().astype(float)
        a = np.asarray(b.normals, float)[: int(b.count)]
        radial = (c - p) / np.linalg.norm(c - p, axis=1, keepdims=True)
        np.testing.assert_allclose(a, radial, atol=1e-5)


# ---------------------------------------------------------------- centroid, rho, perimeter
def test_l_shape_centroid_area_rho_perimeter_moments():
    for spacing in (1.0, 5.0):
        b = Boundary.from_points(sample_sides(L_VERTICES, spacing))
        np.testing.assert_allclose(np.asarray(b.centroid), [15.0, 10.0], atol=1e-5)
        assert float(b.area) == pytest.approx(600.0, rel=1e-6)
        assert float(b.perimeter) == pytest.approx(140.0, rel=1e-6)
        assert float(b.rho) == pytest.approx(np.hypot(25.0, 10.0), rel=1e-6)  # vertex (40, 0)
    # the vertex-only L gives the same area centroid (it is not the vertex mean)
    b = Boundary.from_points(L_VERTICES, window=1)
    np.testing.assert_allclose(np.asarray(b.centroid), [15.0, 10.0], atol=1e-5)
    assert not np.allclose(L_VERTICES.mean(axis=0), [15.0, 10.0])
    # moments m_i = (p_i - c) x a_i
    b = Boundary.from_points(sample_sides(L_VERTICES))
    n = int(b.count)
    p = np.asarray(b.points, float)[:n] - np.asarray(b.centroid, float)
    a = np.asarray(b.normals, float)[:n]
    np.testing.assert_allclose(np.asarray(b.moments)[:n], p[:, 0] * a[:, 1] - p[:, 1] * a[:, 0], atol=1e-4)
    # arclength: cumulative side lengths from point 0
    np.testing.assert_allclose(np.asarray(b.arclength)[:n], np.arange(n) * 1.0, atol=1e-4)


def test_centroid_of_a_translated_circle_is_its_centre():
    b = Boundary.from_points(circle(radius=25.0, n=300, centre=(80.0, 30.0)))
    np.testing.assert_allclose(np.asarray(b.centroid), [80.0, 30.0], atol=1e-4)
    assert float(b.rho) == pytest.approx(25.0, rel=1e-5)


# ---------------------------------------------------------------- buckets, padding
@pytest.mark.parametrize("n", [4, 63, 64, 65, 200, 301])
def test_bucket_is_a_multiple_of_64_and_padding_copies_point_j_mod_count(n):
    pts = circle(n=n)
    b = Boundary.from_points(pts, window=1)
    assert b.bucket % 64 == 0 and BUCKET_MULTIPLE == 64
    assert b.bucket == bucket_for(n) and b.bucket - 64 < n <= b.bucket
    assert int(b.count) == n
    idx = np.arange(b.bucket) % n
    for field in ("points", "normals", "moments", "arclength", "freedom_start", "freedom_width"):
        arr = np.asarray(getattr(b, field))
        assert arr.shape[0] == b.bucket
        np.testing.assert_array_equal(arr, arr[idx], err_msg=field)


def test_explicit_bucket():
    b = Boundary.from_points(circle(n=100), bucket=256)
    assert b.bucket == 256 and int(b.count) == 100
    with pytest.raises(ValueError, match="multiple of 64"):
        Boundary.from_points(circle(n=100), bucket=200)
    with pytest.raises(ValueError, match="100 points"):
        Boundary.from_points(circle(n=100), bucket=64)


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "points, match",
    [
        ([[0, 0], [1, 0], [0, 1]], "at least 4 distinct points, got 3"),
        ([[0, 0], [1, 0], [1, 0], [0, 1], [0, 0]], "at least 4 distinct points, got 3"),
        ([[0, 0], [1, 0], [0, 1], [1, 0], [0, 1]], "at least 4 distinct points, got 3"),
        ([[0, 0], [1, 0], [np.nan, 1], [0, 1]], "NaN or inf"),
        ([[0, 0], [1, 0], [1, np.inf], [0, 1]], "NaN or inf"),
        ([[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]], "zero area"),
        ([[0, 0], [1, 0], [2, 0], [3, 0], [2, 0], [1, 0]], "zero area"),
        ([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], r"shape \(N, 2\), got \(4, 3\)"),
        ([0, 1, 2, 3, 4, 5, 6, 7], r"shape \(N, 2\), got \(8,\)"),
        ([["a", "b"], ["c", "d"], ["e", "f"], ["g", "h"]], "must be numbers"),
    ],
)
def test_invalid_input_raises_a_useful_value_error(points, match):
    with pytest.raises(ValueError, match=match):
        Boundary.from_points(points)


def test_too_long_for_max_bucket_raises():
    pts = circle(n=200)
    with pytest.raises(ValueError, match=r"200 points.*max_bucket 128.*resample"):
        Boundary.from_points(pts, max_bucket=128)
    assert int(Boundary.from_points(pts, max_bucket=256).count) == 200
    with pytest.raises(ValueError, match="5000 points"):
        Boundary.from_points(circle(n=5000))  # default MAX_BUCKET 4096


@pytest.mark.parametrize("window", [0, -1, 1.5])
def test_bad_window_raises(window):
    with pytest.raises(ValueError, match="window"):
        Boundary.from_points(circle(), window=window)


# ---------------------------------------------------------------- batching
def test_pad_boundaries_on_different_lengths():
    shapes = [circle(n=50), sample_sides(L_VERTICES), circle(n=130, radius=30), sample_sides(star())]
    counts = [len(s) for s in shapes]
    assert len(set(counts)) == 4
    batch = pad_boundaries(shapes)
    assert batch.is_batched and batch.batch_size == 4
    assert batch.points.shape == (4, bucket_for(max(counts)), 2)
    assert batch.normals.shape == batch.points.shape
    assert batch.centroid.shape == (4, 2) and batch.rho.shape == (4,)
    assert [int(c) for c in batch.count] == counts
    for i, pts in enumerate(shapes):
        one = Boundary.from_points(pts)
        sel = batch.select(i)
        n = counts[i]
        idx = np.arange(batch.bucket) % n
        np.testing.assert_array_equal(np.asarray(sel.points), np.asarray(one.points)[idx])
        np.testing.assert_array_equal(np.asarray(sel.normals), np.asarray(one.normals)[idx])
        np.testing.assert_array_equal(np.asarray(sel.centroid), np.asarray(one.centroid))
        assert float(sel.rho) == float(one.rho) and float(sel.area) == float(one.area)
    # an explicit common bucket
    assert pad_boundaries(shapes, bucket=512).points.shape == (4, 512, 2)
    with pytest.raises(ValueError):
        pad_boundaries([])
    with pytest.raises(ValueError):
        pad_boundaries([batch])


def test_repad():
    b = Boundary.from_points(sample_sides(star()))
    n = int(b.count)
    big = b.repad(512)
    assert big.bucket == 512 and int(big.count) == n
    idx = np.arange(512) % n
    for field in ("points", "normals", "moments", "arclength", "freedom_start", "freedom_width"):
        np.testing.assert_array_equal(np.asarray(getattr(big, field)), np.asarray(getattr(b, field))[idx])
    for field in ("centroid", "rho", "perimeter", "area", "count"):
        np.testing.assert_array_equal(np.asarray(getattr(big, field)), np.asarray(getattr(b, field)))
    back = big.repad(b.bucket)
    np.testing.assert_array_equal(np.asarray(back.points), np.asarray(b.points))
    with pytest.raises(ValueError):
        b.repad(64 * (n // 64) if n % 64 else n - 64)  # too small for n points
    with pytest.raises(ValueError):
        b.repad(b.bucket + 1)
    # a batch (any leading axes) re-pads every boundary on its own count; host stays host
    other = Boundary.from_points(circle(n=50))
    batch = pad_boundaries([b, other, other, b], shape=(2, 2)).repad(512)
    assert batch.points.shape == (2, 2, 512, 2)
    np.testing.assert_array_equal(np.asarray(batch.moments[1, 1]), np.asarray(big.moments))
    np.testing.assert_array_equal(np.asarray(batch.points[0, 1]), np.asarray(other.repad(512).points))
    host = pad_boundaries([b, other]).to_host().repad(512)
    assert isinstance(host.points, np.ndarray) and host.points.shape == (2, 512, 2)
    with pytest.raises(ValueError, match="shape"):
        pad_boundaries([b, other], shape=(3,))
