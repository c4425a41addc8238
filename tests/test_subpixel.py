"""The sub-pixel boundary model: the outline where the grey image crosses the threshold, a
smooth curve through it, corners restored; measured against outlines rendered here."""
from __future__ import annotations

import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import render, vision
from jaxgrasp.vision.curve import fit_closed_curve, sample_curve
from jaxgrasp.vision.subpixel import sharpen_corners, subpixel_edge

SIZE = 100


def frame(outline_px, seed=0, blur=0.8, noise=5.0):
    return render.render_outline(outline_px, render.lit_background((SIZE, SIZE)), blur=blur, noise=noise,
                                 rng=np.random.default_rng(seed))


def circle_px(radius=30.0, n=2048, centre=(49.5, 49.5)):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)]


def test_the_edge_of_a_blurred_noisy_disc_is_found_to_a_tenth_of_a_pixel():
    f = frame(circle_px())
    mask, info, contour, gray = vision.segment_with_contour(f, vision.SegmentParams())
    px = vision.ccw_on_screen(contour[:, 0, :])
    edge = subpixel_edge(gray, px, info.edge_level)
    radius = np.linalg.norm(edge - 49.5, axis=1)
    pixel_radius = np.linalg.norm(px - 49.5, axis=1)
    assert np.abs(radius - 30.0).mean() < 0.1 and np.abs(radius - 30.0).max() < 0.5
    assert np.abs(pixel_radius - 30.0).mean() > 3 * np.abs(radius - 30.0).mean()  # pixel centres are further off


def _normal_error_deg(boundary, centre_mm):
    """Degrees between a disc boundary's normals and the true ones (towards the centre)."""
    n = int(boundary.count)
    p, a = np.asarray(boundary.points)[:n], np.asarray(boundary.normals)[:n]
    true = (centre_mm - p) / np.linalg.norm(centre_mm - p, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * true, axis=1), -1, 1)))


@pytest.mark.parametrize("radius", [20.0, 35.0])
def test_subpixel_normals_err_less_than_half_of_the_window_normals(radius):
    """The target of the sub-pixel model: on smooth shapes, at most half the mean normal
    error of the pixel boundary's window-k normals."""
    errs = {}
    for model in ("subpixel", "pixels"):
        e = []
        for seed in range(3):
            fb = vision.frame_boundary(frame(circle_px(radius), seed), model=model)
            e.append(_normal_error_deg(fb.boundary, np.array([49.5, SIZE - 1 - 49.5])))
        errs[model] = np.concatenate(e)
    assert errs["subpixel"].mean() <= 0.5 * errs["pixels"].mean(), {k: v.mean() for k, v in errs.items()}
    assert np.percentile(errs["subpixel"], 95) < 2.5


def test_corners_are_restored_on_the_lines_of_their_sides():
    square = np.array([[30.0, 30.0], [70.0, 30.0], [70.0, 70.0], [30.0, 70.0]])  # pixels
    fb = vision.frame_boundary(frame(square))
    b = fb.boundary
    n = int(b.count)
    p = np.asarray(b.points)[:n]
    true = vision.pixels_to_mm(square, SIZE)
    for v in true:  # a vertex, twice, within half a pixel of the true one
        d = np.linalg.norm(p - v, axis=1)
        assert np.sort(d)[1] < 0.5
    assert n == len(fb.contour_px) + 4
    # along the sides the normals are the sides' (the noise of the grey levels moves them a little)
    a = np.asarray(b.normals)[:n]
    side = (np.abs(p[:, 1] - true[0, 1]) < 0.3) & (p[:, 0] > true[0, 0] + 1.5) & (p[:, 0] < true[1, 0] - 1.5)
    assert side.sum() > 30
    err = np.degrees(np.arccos(np.clip(a[side] @ np.array([0.0, -1.0]), -1, 1)))
    assert err.mean() < 1.0 and err.max() < 4.0
    # and the normal turns at the vertices, not along the sides
    assert float(np.asarray(b.turn_rate)[:n][side].max()) < 0.1


def test_sharpen_corners_leaves_a_smooth_curve_alone():
    pts = circle_px(25.0, 200)
    curve = fit_closed_curve(pts)
    points, normals, _ = sample_curve(curve, 157)
    p2, n2 = sharpen_corners(points, normals, 1.0)
    np.testing.assert_array_equal(p2, points)
    np.testing.assert_array_equal(n2, normals)


def test_the_pixel_model_is_still_there_and_models_are_checked():
    f = frame(circle_px())
    fb = vision.frame_boundary(f, model="pixels")
    np.testing.assert_allclose(fb.boundary.valid_points(), vision.pixels_to_mm(fb.contour_px, SIZE))
    with pytest.raises(ValueError, match="boundary model"):
        vision.frame_boundary(f, model="splines")
    with pytest.raises(ValueError, match="boundary model"):
        vision.boundaries_from_frames([f], model="splines")
    assert jg.vision.BOUNDARY_MODELS == ("subpixel", "pixels")
