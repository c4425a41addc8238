"""What the camera resolves: the sub-pixel model's points at tips, corners and thin parts are
not graspable, on outlines rendered here; and the slide tolerance follows the camera's scale."""
from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import render, vision
from jaxgrasp.cli import _grasp_options, build_parser
from jaxgrasp.configs import load_config
from jaxgrasp.vision.resolution import DEFAULT_RESOLUTION, normal_spread, resolved_points

SIZE = 100


def frame(outline_px, seed=0):
    return render.render_outline(outline_px, render.lit_background((SIZE, SIZE)), rng=np.random.default_rng(seed))


def star_px(points=5, outer=40.0, inner=18.0):
    ang = np.arange(2 * points) * np.pi / points + 0.3
    r = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    return np.c_[49.5 + r * np.cos(ang), 49.5 + r * np.sin(ang)], np.c_[49.5 + outer * np.cos(ang[::2]),
                                                                      49.5 + outer * np.sin(ang[::2])]


def graspable_px(fb):
    """The boundary's points in pixels (column, row) and their graspable flags."""
    b = fb.boundary
    n = int(b.count)
    return vision.mm_to_pixels(np.asarray(b.points)[:n], SIZE), np.asarray(b.graspable)[:n]


def test_normal_spread_is_the_dense_definition():
    rng = np.random.default_rng(3)
    for n, radius in [(40, 0.7), (300, 1.5), (700, 3.0)]:
        t = np.sort(rng.uniform(0, 2 * np.pi, n))
        p = np.c_[30 * np.cos(t), 30 * np.sin(t)] + rng.normal(0, 0.4, (n, 2))
        a = rng.normal(size=(n, 2))
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        d2 = np.sum(np.square(p[:, None] - p[None]), axis=-1)
        dense = np.arccos(np.clip(np.min(np.where(d2 <= radius ** 2, a @ a.T, 1.0), axis=1), -1, 1))
        np.testing.assert_allclose(normal_spread(p, a, radius), dense, atol=1e-7)


def test_star_tips_are_not_graspable_and_its_sides_are():
    outline, tips = star_px()
    fb = vision.frame_boundary(frame(outline))
    px, ok = graspable_px(fb)
    to_tip = np.min(np.linalg.norm(px[:, None] - tips[None], axis=-1), axis=1)
    to_vertex = np.min(np.linalg.norm(px[:, None] - outline[None], axis=-1), axis=1)
    assert not ok[to_tip < 2.0].any()  # nothing within two pixels of a tip
    assert ok[to_vertex > 6.0].all()  # the sides between the tips and the inner corners are
    off = vision.frame_boundary(frame(outline), resolution=None)
    assert np.asarray(off.boundary.graspable)[: int(off.boundary.count)].all()  # the test can be turned off


def test_a_disc_is_resolved_everywhere():
    t = np.linspace(0, 2 * np.pi, 2048, endpoint=False)
    fb = vision.frame_boundary(frame(np.c_[49.5 + 30 * np.cos(t), 49.5 + 30 * np.sin(t)]))
    assert graspable_px(fb)[1].all()


def test_a_thin_part_is_graspable_only_along_its_sides():
    # a square body with an arm 3 px wide to the right (thinner arms do not survive the
    # segmentation's opening at 100x100); the arm's end is a tip: its points see both sides
    w = 3.0
    outline = np.array([[20, 30], [50, 30], [50, 50 - w / 2], [90, 50 - w / 2], [90, 50 + w / 2], [50, 50 + w / 2],
                        [50, 70], [20, 70]], float)
    fb = vision.frame_boundary(frame(outline))
    px, ok = graspable_px(fb)
    end = px[:, 0] > 89.0
    assert end.sum() >= 2 and not ok[end].any()
    side = (px[:, 0] > 60) & (px[:, 0] < 85)
    assert side.sum() > 40 and ok[side].all()
    body_side = (px[:, 0] < 45) & (px[:, 0] > 25) & (np.abs(px[:, 1] - 30) < 1.5)
    assert body_side.sum() > 10 and ok[body_side].all()


def test_a_strip_one_pixel_wide_is_nowhere_resolved():
    top = np.c_[np.arange(0.0, 30.0), np.zeros(30)]
    strip = np.r_[top, top[::-1] + [0.0, 1.0]]
    normals = np.r_[np.tile([0.0, 1.0], (30, 1)), np.tile([0.0, -1.0], (30, 1))]
    assert not resolved_points(strip, normals).any()
    assert resolved_points(strip * [1, 4], normals)[3:27].all()  # four pixels wide: its sides are


def test_the_mask_is_in_pixels_whatever_the_scale():
    outline, _ = star_px()
    f = frame(outline)
    masks = [np.asarray(vision.frame_boundary(f, mm_per_px=s).boundary.graspable) for s in (1.0, 0.1)]
    assert np.array_equal(*masks)


@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_no_planned_contact_is_at_a_tip():
    outline, tips = star_px(points=6)
    fb = vision.frame_boundary(frame(outline, seed=1))
    r = jg.solve(fb.boundary, jg.GAConfig(), jax.random.key(0))
    assert int(r.violations) == 0
    contacts_px = vision.mm_to_pixels(np.asarray(r.points), SIZE)
    assert np.min(np.linalg.norm(contacts_px[:, None] - tips[None], axis=-1)) > DEFAULT_RESOLUTION.radius_px


def test_resolved_points_follow_the_spread_threshold():
    p = np.c_[np.arange(10.0), np.zeros(10)]
    a = np.tile([0.0, 1.0], (10, 1))
    a[5] = [np.sin(np.radians(20)), np.cos(np.radians(20))]  # one normal 20 degrees off
    ok = resolved_points(p, a, DEFAULT_RESOLUTION._replace(radius_px=1.0, max_spread_deg=10.0))
    assert ok.tolist() == [True] * 4 + [False] * 3 + [True] * 3


@pytest.mark.parametrize("argv, expected_mm", [
    ([], 0.05),                                         # the default: 0.5 px at 0.1 mm a pixel
    (["--slide-tolerance", "1"], 0.1),                  # pixels
    (["--slide-tolerance-mm", "0.3"], 0.3),             # mm, whatever the scale
    (["--config", "paper"], 0.0),                       # a config that names mm keeps them
    (["--normal-tolerance", "0", "--slide-tolerance", "0"], 0.0),
])
def test_the_slide_tolerance_follows_the_camera(argv, expected_mm):
    args = build_parser().parse_args(["track", "x.mp4", "--mm-per-px", "0.1", *argv])
    assert _grasp_options(load_config(args.config), args).slide_tolerance_mm == pytest.approx(expected_mm)


def test_both_slide_units_at_once_is_an_error():
    from jaxgrasp.cli import CLIError

    args = build_parser().parse_args(["track", "x.mp4", "--slide-tolerance", "1", "--slide-tolerance-mm", "1"])
    with pytest.raises(CLIError, match="not both"):
        _grasp_options(load_config(args.config), args)


@pytest.mark.parametrize("resample_mm", [None, 2.0, 3.0])
def test_the_test_does_not_depend_on_the_sampling(resample_mm):
    # a narrow ellipse (semi-axes 40 and 6 px): its two tips are rounded, at any resampling
    t = np.linspace(0, 2 * np.pi, 2048, endpoint=False)
    fb = vision.frame_boundary(frame(np.c_[49.5 + 40 * np.cos(t), 49.5 + 6 * np.sin(t)]), resample_mm=resample_mm)
    px, ok = graspable_px(fb)
    tips = np.abs(px[:, 0] - 49.5) > 38.5
    assert tips.sum() >= 2 and not ok[tips].any()
    assert ok[np.abs(px[:, 0] - 49.5) < 20].all()  # its long sides are resolved


def test_a_coarse_camera_plans_with_the_largest_slide_and_says_so():
    import warnings

    args = build_parser().parse_args(["track", "x.mp4", "--mm-per-px", "3"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        config = _grasp_options(load_config(args.config), args)
    assert config.slide_tolerance_mm == jg.GAConfig().replace(slide_tolerance_mm=1.0).slide_tolerance_mm
    assert any("largest" in str(w.message) for w in caught)
    given = build_parser().parse_args(["track", "x.mp4", "--mm-per-px", "3", "--slide-tolerance", "0.5"])
    from jaxgrasp.cli import CLIError

    with pytest.raises(CLIError, match="smaller slide tolerance"):  # asked for: an error, not a cap
        _grasp_options(load_config(given.config), given)


def test_normal_spread_against_a_reference_is_the_dense_definition():
    """Against another curve (a coarse model judged at a pixel's density): points with no
    reference point within the radius have spread 0, the others the dense minimum."""
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0, 2 * np.pi, 200))
    p = np.c_[30 * np.cos(t), 30 * np.sin(t)] + rng.normal(0, 0.4, (200, 2))
    a = rng.normal(size=(200, 2))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    q, b = p[::7] + 0.3, a[::7]  # sparse: many points have no neighbour within 1.5
    d2 = np.sum(np.square(p[:, None] - q[None]), axis=-1)
    dense = np.arccos(np.clip(np.min(np.where(d2 <= 1.5 ** 2, a @ b.T, 1.0), axis=1), -1, 1))
    spread = normal_spread(p, a, 1.5, reference=(q, b))
    assert (d2.min(axis=1) > 1.5 ** 2).sum() > 50 and np.all(spread[d2.min(axis=1) > 1.5 ** 2] == 0)
    np.testing.assert_allclose(spread, dense, atol=1e-7)


def test_normal_spread_on_a_sparse_grid_is_the_dense_definition():
    """Points spread far wider than the radius (a grid of cells too large for a table: the
    sorted search) give the dense definition too."""
    rng = np.random.default_rng(11)
    p = np.r_[rng.uniform(0, 30, (150, 2)), rng.uniform(0, 30, (150, 2)) + 10000.0]  # two clusters far apart
    a = rng.normal(size=(300, 2))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    radius = 3.0  # (10030 / 3 + 3)^2 cells: more than the table takes
    d2 = np.sum(np.square(p[:, None] - p[None]), axis=-1)
    dense = np.arccos(np.clip(np.min(np.where(d2 <= radius ** 2, a @ a.T, 1.0), axis=1), -1, 1))
    assert ((d2 <= radius ** 2).sum(axis=1) > 1).sum() > 100  # (neighbours to compare with)
    np.testing.assert_allclose(normal_spread(p, a, radius), dense, atol=1e-7)
