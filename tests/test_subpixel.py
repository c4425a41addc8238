"""The sub-pixel boundary model: the outline where the grey image crosses the threshold, a
smooth curve through it, corners restored; measured against outlines rendered here."""
from __future__ import annotations

import functools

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


# ---- the fast path against a straightforward reference (issue 26: the same boundaries within 1e-6 px)
# The reference is the model as first written: a dense design matrix and a dense solve, the
# curve evaluated point by point, a loop over the corners with an SVD line fit each, the
# threshold crossings searched on every interval of every profile.

def _ref_fit(points, spacing=2.0, smoothing=0.05):
    p = np.asarray(points, np.float64)
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    total = float(seg.sum())
    m = int(np.clip(round(total / spacing), 8, len(p)))
    u = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) * (m / total)
    j = np.floor(u).astype(np.int64)
    w = _ref_weights(u - j)[0]
    a = np.zeros((len(u), m))
    for i in range(4):
        np.add.at(a, (np.arange(len(u)), (j + i - 1) % m), w[i])
    d2 = np.roll(np.eye(m), -1, axis=1) - 2 * np.eye(m) + np.roll(np.eye(m), 1, axis=1)
    lhs = a.T @ a + smoothing * (len(p) / m) * d2.T @ d2
    return vision.curve.ClosedCurve(np.linalg.solve(lhs, a.T @ p), total / m)


def _ref_weights(t):
    s = 1.0 - t
    w = (s ** 3 / 6, (3 * t ** 3 - 6 * t ** 2 + 4) / 6, (-3 * t ** 3 + 3 * t ** 2 + 3 * t + 1) / 6, t ** 3 / 6)
    dw = (-s ** 2 / 2, (3 * t ** 2 - 4 * t) / 2, (-3 * t ** 2 + 2 * t + 1) / 2, t ** 2 / 2)
    return w, dw


def _ref_eval(control, u, derivative=False):
    m = len(control)
    u = np.mod(u, m)
    j = np.floor(u).astype(np.int64)
    w = _ref_weights(u - j)[1 if derivative else 0]
    return sum(w[i][:, None] * control[(j + i - 1) % m] for i in range(4))


def _ref_sample(curve, n, oversample=16):
    m = len(curve.control)
    fine = np.arange(m * oversample) / oversample
    pts = _ref_eval(curve.control, fine)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1))])
    u = np.interp(np.arange(n) * (s[-1] / n), s, np.concatenate([fine, [float(m)]]))
    d = _ref_eval(curve.control, u, derivative=True)
    normals = np.stack([-d[:, 1], d[:, 0]], -1)
    return _ref_eval(curve.control, u), normals / np.linalg.norm(normals, axis=1, keepdims=True), u


def _ref_edge(gray, px, threshold, dark=True, window=3, reach=2.5, step=0.125):
    px = np.asarray(px, np.int64)
    chord = np.roll(px, -window, axis=0) - np.roll(px, window, axis=0)
    n = np.stack([chord[:, 1], -chord[:, 0]], axis=1).astype(np.float64)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    x, y = px[:, 0].astype(np.float64), px[:, 1].astype(np.float64)
    n = -n if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0 else n
    h, w = gray.shape
    out = np.empty((len(px), 2))
    for i in range(len(px)):  # one profile at a time, every interval
        best, offset = np.inf, 0.5
        s = np.arange(-reach, reach + 1e-9, step)
        xs, ys = np.clip(px[i, 0] + s * n[i, 0], 0, w - 1), np.clip(px[i, 1] + s * n[i, 1], 0, h - 1)
        x0, y0 = np.minimum(np.floor(xs).astype(int), w - 2), np.minimum(np.floor(ys).astype(int), h - 2)
        fx, fy = xs - x0, ys - y0
        g = gray.astype(np.float64)
        level = ((g[y0, x0] * (1 - fx) + g[y0, x0 + 1] * fx) * (1 - fy)
                 + (g[y0 + 1, x0] * (1 - fx) + g[y0 + 1, x0 + 1] * fx) * fy)
        rising = level - threshold if dark else threshold - level
        for k in range(len(s) - 1):
            if rising[k] <= 0 < rising[k + 1]:
                where = s[k] + (-rising[k] / (rising[k + 1] - rising[k])) * step
                if abs(where - 0.5) < best:
                    best, offset = abs(where - 0.5), where
        out[i] = px[i] + offset * n[i]
    return out


def _ref_sharpen(points, normals, spacing, flags=None):
    from jaxgrasp.vision.subpixel import CORNER_FIT_PX, CORNER_GAP_PX, CORNER_TURN_DEG, CORNER_WINDOW_PX, VERTEX_SPLIT

    n = len(points)
    angle = np.unwrap(np.arctan2(normals[:, 1], normals[:, 0]))
    closing = np.arctan2(normals[-1, 0] * normals[0, 1] - normals[-1, 1] * normals[0, 0], normals[-1] @ normals[0])
    total = angle[-1] - angle[0] + closing
    lifted = np.concatenate([angle - total, angle, angle + total])
    half = max(1, int(round(0.5 * CORNER_WINDOW_PX / spacing)))
    turn = np.abs(lifted[np.arange(n) + n + half] - lifted[np.arange(n) + n - half])
    gap, fit = max(1, int(round(CORNER_GAP_PX / spacing))), max(2, int(round(CORNER_FIT_PX / spacing)))
    corners = [c for c in np.flatnonzero(turn > np.radians(CORNER_TURN_DEG))
               if turn[c] >= turn[np.arange(c - half, c + half + 1) % n].max()]
    points, normals, flags = points.copy(), normals.copy(), None if flags is None else list(flags)
    taken, split = np.zeros(n, bool), []

    def line(q):
        centre = q.mean(axis=0)
        return centre, np.linalg.svd(q - centre)[2][0]

    for c in corners:
        zone = np.arange(c - gap - fit, c + gap + fit + 1) % n
        if taken[zone].any():
            continue
        before, after = points[np.arange(c - gap - fit, c - gap) % n], points[np.arange(c + gap + 1, c + gap + fit + 1) % n]
        (p0, d0), (p1, d1) = line(before), line(after)
        forward = after.mean(axis=0) - before.mean(axis=0)
        d0, d1 = (d0 if d0 @ forward > 0 else -d0), (d1 if d1 @ forward > 0 else -d1)
        det = d0[1] * d1[0] - d0[0] * d1[1]
        if abs(det) < np.sin(np.radians(CORNER_TURN_DEG / 2)):
            continue
        vertex = p0 + ((p1 - p0)[1] * d1[0] - (p1 - p0)[0] * d1[1]) / det * d0
        if np.linalg.norm(vertex - points[c]) > 2 * CORNER_GAP_PX:
            continue
        if np.any((points[np.arange(c - gap - fit, c) % n] - vertex) @ d0 >= 0) or \
                np.any((points[np.arange(c + 1, c + gap + fit + 1) % n] - vertex) @ d1 <= 0):
            continue
        n0, n1 = np.array([-d0[1], d0[0]]), np.array([-d1[1], d1[0]])
        for k in range(c - gap, c + gap + 1):
            j = k % n
            if k < c:
                points[j], normals[j] = p0 + ((points[j] - p0) @ d0) * d0, n0
            elif k > c:
                points[j], normals[j] = p1 + ((points[j] - p1) @ d1) * d1, n1
            else:
                points[j], normals[j] = vertex - VERTEX_SPLIT * spacing * d0, n0
                split.append((j, vertex + VERTEX_SPLIT * spacing * d1, n1))
        taken[zone] = True
    for j, point, normal in sorted(split, key=lambda e: -e[0]):
        points, normals = np.insert(points, j + 1, point, axis=0), np.insert(normals, j + 1, normal, axis=0)
        if flags is not None:
            flags.insert(j + 1, flags[j])
    return (points, normals) if flags is None else (points, normals, np.asarray(flags))


def _ref_resolved(points, normals, resolution=vision.DEFAULT_RESOLUTION, reference=None):
    q, b = (points, normals) if reference is None else reference
    d2 = np.sum(np.square(points[:, None] - q[None]), axis=-1)
    cos = np.min(np.where(d2 <= resolution.radius_px ** 2, normals @ b.T, 1.0), axis=1)
    return np.arccos(np.clip(cos, -1, 1)) <= np.radians(resolution.max_spread_deg)


@functools.lru_cache(maxsize=1)
def _reference_frames():  # (rendered once for the nine cases)
    square = np.array([[30.0, 30.0], [70.0, 30.0], [70.0, 70.0], [30.0, 70.0]])
    t = np.linspace(0, 2 * np.pi, 10, endpoint=False)
    star = np.c_[50 + np.where(np.arange(10) % 2, 16.0, 38.0) * np.cos(t), 50 + np.where(np.arange(10) % 2, 16.0, 38.0) * np.sin(t)]
    cut = np.array([[40.0, 20.0], [130.0, 35.0], [130.0, 80.0], [35.0, 75.0]])  # cut off by the frame's right edge
    thin = np.array([[20.0, 46.0], [80.0, 46.0], [80.0, 49.0], [52.0, 50.0], [52.0, 80.0], [48.0, 80.0], [48.0, 50.0], [20.0, 49.0]])
    frames = [frame(o, seed) for seed, o in enumerate([square, star, circle_px(27.0), cut, thin])]
    return frames + list(render.render_demo_frames(40)[::13])


@pytest.mark.parametrize("k", range(9))
def test_the_fast_model_is_a_straightforward_reference_implementation(k, monkeypatch):
    """Every step of the sub-pixel model (the crossings, the spline fit and its sampling, the
    corners, what the camera resolves) and their composition, against the plain definitions
    above: points and normals within 1e-9 px, the same counts and graspable flags."""
    from jaxgrasp.vision import subpixel as S

    f = _reference_frames()[k]
    mask, info, contour, gray = vision.segment_with_contour(f, vision.SegmentParams())
    px = vision.ccw_on_screen(contour[:, 0, :].astype(np.int32))
    edge = subpixel_edge(gray, px, info.edge_level, dark=info.object == "dark")
    np.testing.assert_allclose(edge, _ref_edge(gray, px, info.edge_level), rtol=0, atol=1e-9)
    flipped = np.c_[edge[:, 0], -edge[:, 1]]
    curve, ref_curve = fit_closed_curve(flipped), _ref_fit(flipped)
    np.testing.assert_allclose(curve.control, ref_curve.control, rtol=0, atol=1e-9)
    for n in (len(edge), 64):
        for got, want in zip(sample_curve(curve, n), _ref_sample(curve, n)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    points, normals, _ = sample_curve(curve, len(edge))
    got, want = sharpen_corners(points, normals, 1.0, flags=np.arange(len(points))), _ref_sharpen(points, normals, 1.0, np.arange(len(points)))
    assert got[0].shape == want[0].shape and np.array_equal(got[2], want[2])
    np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-9)
    assert np.array_equal(vision.resolved_points(points, normals), _ref_resolved(points, normals))
    # the composition: curve_samples with every step the reference's
    width = gray.shape[1] if vision.touches_border(px, gray.shape) else None
    fast = S.curve_samples(edge, gray.shape[0], 0.5, image_width=width)
    for name, ref in (("fit_closed_curve", _ref_fit), ("sample_curve", _ref_sample), ("sharpen_corners", _ref_sharpen),
                      ("resolved_points", _ref_resolved)):
        monkeypatch.setattr(S, name, ref)
    slow = S.curve_samples(edge, gray.shape[0], 0.5, image_width=width)
    assert fast[0].shape == slow[0].shape and np.array_equal(fast[2], slow[2])
    np.testing.assert_allclose(fast[0], slow[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast[1], slow[1], rtol=0, atol=1e-9)
    if k in (0, 1):  # (the corners are restored: the test sees the corner path)
        assert len(fast[0]) > len(edge)
