"""Segmentation that knows when it has not found an object (issue 25, item 3) and its messages.

Each object check (``vision.objectness``) fires on a frame made for it and not on a proper
object; a polarity change over a recording is reported; ``--object auto`` explains its
choice once; an outline that crosses itself is repaired, or the frame fails in the user's
terms; several objects of about equal size and filled holes are noted. The data-dependent
tests (the DAVIS swan JPEGs, the annotations) skip without ../shared/data.
"""
from __future__ import annotations

import json
import warnings

import cv2
import numpy as np
import pytest

from jaxgrasp import datasets as D
from jaxgrasp import vision as V
from jaxgrasp.boundary import self_crossing
from jaxgrasp.render import render_demo_frames
from jaxgrasp.summary import failure_kind
from jaxgrasp.vision import VisionWarning
from jaxgrasp.vision.boundaries import TANGLED, repaired_boundary
from jaxgrasp.vision.objectness import MAX_EDGE_RUNS, MIN_EDGE_SHARE, NOT_AN_OBJECT, PolarityWatch
from jaxgrasp.vision.repair import largest_simple_loop

from helpers import image_folder, needs, records  # tests/helpers.py


def camera(mask, fg=40.0, bg=200.0, seed=0) -> np.ndarray:
    """A camera-like frame of a mask: blur and sensor noise."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(np.where(mask, fg, bg).astype(np.float32), (5, 5), 1.0)
    return np.clip(np.rint(img + rng.normal(0.0, 5.0, img.shape)), 0, 255).astype(np.uint8)


def disc(shape=(100, 100), center=(50, 50), radius=25) -> np.ndarray:
    yy, xx = np.mgrid[:shape[0], :shape[1]]
    return (xx - center[0]) ** 2 + (yy - center[1]) ** 2 <= radius ** 2


def mixed_background(seed=0) -> np.ndarray:
    """The swan's case: a dark scene with light patches on the frame's edge in many places
    (a wall on the right, leaves along the top); the largest holds about half of the light
    edge pixels."""
    light = np.zeros((100, 100), bool)
    light[20:50, 70:] = True  # on the right edge, 30 rows
    for c in range(4, 64, 6):  # 10 leaves of 3 columns on the top edge, 10 on the bottom edge
        light[:8, c:c + 3] = light[-8:, c:c + 3] = True
    return camera(light, fg=200.0, bg=60.0, seed=seed)


def kind(reason: str) -> str:
    return failure_kind(reason)


# ===================================================================== the checks
def test_a_proper_object_passes_every_check():
    for mask in (disc(), disc(center=(10, 50), radius=30)):  # inside, and cut off by the left edge
        _, info = V.segment(camera(mask), return_info=True)
        assert info.found, info.reason
        assert info.region.fill < 0.9 and info.region.border_share < 0.75 and info.region.edge_share == 1.0


def test_fill_check_fires_on_a_region_filling_the_frame():
    mask = np.zeros((100, 100), bool)
    mask[2:98, 2:98] = True  # 92% of the frame, clear of its edge
    _, info = V.segment(camera(mask), object="dark", return_info=True)
    assert not info.found and kind(info.reason) == NOT_AN_OBJECT
    assert "fills 92% of the frame" in info.reason and "--object light" in info.reason
    assert info.region.fill == pytest.approx(0.92, abs=0.01)
    # the same check let through with a higher threshold: it was the only one to fire
    assert V.segment(camera(mask), object="dark", max_fill=0.95, return_info=True)[1].found
    # a disc inscribed in its frame (MPEG-7's tightly cropped HCircle) fills 79%: an object
    _, info = V.segment(camera(disc(radius=50), fg=220.0, bg=0.0), return_info=True)
    assert info.found and 0.75 < info.region.fill < 0.8, info.reason


def test_border_check_fires_on_a_region_whose_outline_is_mostly_the_frame_edge():
    mask = np.zeros((20, 200), bool)
    mask[:, :90] = True  # a narrow frame's left part: 45% of the frame's edge, its outline mostly the edge
    _, info = V.segment(camera(mask), object="dark", return_info=True)
    assert not info.found and kind(info.reason) == NOT_AN_OBJECT
    assert "of the dark region's outline is the frame's edge" in info.reason
    assert info.region.border_share > 0.75
    assert V.segment(camera(mask), object="dark", max_border_share=0.99, return_info=True)[1].found


def test_edge_share_check_fires_on_a_background_of_mixed_brightness():
    _, info = V.segment(mixed_background(), return_info=True)
    assert info.object == "light" and not info.found and kind(info.reason) == NOT_AN_OBJECT
    assert "one piece of a light area that reaches the frame's edge in 21 places" in info.reason
    assert info.region.edge_share < MIN_EDGE_SHARE and info.region.edge_runs == 21 > MAX_EDGE_RUNS
    # one light patch on the edge alone is an object cut off by the frame
    light = np.zeros((100, 100), bool)
    light[20:50, 70:] = True
    _, info = V.segment(camera(light, fg=200.0, bg=60.0), return_info=True)
    assert info.found and info.region.edge_share == 1.0 and info.region.edge_runs == 1
    # the stretches counted let the leaves through up to max_edge_runs
    assert V.segment(mixed_background(), max_edge_runs=21, return_info=True)[1].found


def test_two_objects_cut_off_by_the_frame_are_not_a_background():
    mask = disc(center=(95, 30), radius=18) | disc(center=(2, 70), radius=16)  # at the right and the left edge
    _, info = V.segment(camera(mask), return_info=True)
    assert info.region.edge_share < MIN_EDGE_SHARE and info.region.edge_runs == 2
    assert info.found, info.reason


def test_the_checks_are_validated():
    for name in ("max_fill", "max_border_share", "min_edge_share"):
        with pytest.raises(ValueError, match=name):
            V.SegmentParams(**{name: 1.5})
    with pytest.raises(ValueError, match="max_edge_runs"):
        V.SegmentParams(max_edge_runs=-1)


# =============================================================== over a recording
def test_a_polarity_change_is_not_an_object():
    dark = camera(disc())
    light = camera(disc(), fg=200.0, bg=40.0)
    watch = PolarityWatch("rec", "auto")
    with pytest.warns(VisionWarning, match="auto chose a dark object") as caught:
        reasons = [watch.check(V.segment(f, return_info=True)[1], i) for i, f in enumerate([dark, dark, light, dark])]
    assert len(caught) == 1  # explained once
    assert reasons[0] == reasons[1] == reasons[3] == ""
    assert kind(reasons[2]) == NOT_AN_OBJECT and "frame 2 finds a light object" in reasons[2]
    assert "--object dark" in reasons[2]
    # a polarity asked for is not watched, and not explained
    forced = PolarityWatch("rec", "dark")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert forced.check(V.segment(light, object="light", return_info=True)[1], 0) == ""


def test_auto_explains_why_and_doubts_a_mixed_edge():
    _, sure = V.segment(camera(disc()), return_info=True)
    text = V.explain_auto(sure)
    assert "dark object on a light background" in text and "100% of the frame's edge is lighter" in text
    assert "uncertain" not in text
    _, mixed = V.segment(mixed_background(), return_info=True)
    assert "uncertain" in V.explain_auto(mixed) and "light object" in V.explain_auto(mixed)


def test_track_reports_frames_that_are_not_an_object(run, tmp_path):
    folder = image_folder(tmp_path / "wall", [mixed_background(s) for s in range(3)])
    rc, out, _, err = run(folder)
    assert rc == 3
    recs = records(out)
    assert [r["status"] for r in recs] == ["failed"] * 3
    assert all(kind(r["reason"]) == NOT_AN_OBJECT for r in recs)
    s = json.loads((out / "summary.json").read_text())
    assert s["failed"] == 3 and s["recordings"][0]["failure_kinds"] == {NOT_AN_OBJECT: 3}
    assert "3 not an object" in err
    assert err.count("--object auto chose a light object") == 1 and "uncertain" in err
    assert "Pass the points" not in err and "Traceback" not in err


@pytest.mark.slow
def test_track_fails_the_frame_whose_polarity_changed(run, tmp_path):
    imgs = list(render_demo_frames(4, size=64))
    imgs[2] = 255 - imgs[2]  # a light object on a dark background
    rc, out, _, err = run(image_folder(tmp_path / "seq", imgs))
    assert rc == 3
    recs = records(out)
    assert [r["status"] for r in recs] == ["ok", "ok", "failed", "ok"]
    assert kind(recs[2]["reason"]) == NOT_AN_OBJECT and "polarity changed" in recs[2]["reason"]
    assert err.count("--object auto chose a dark object") == 1
    # the polarity forced: that frame's background is then what touches the edge, no object
    rc, out, _, err = run(image_folder(tmp_path / "seq2", imgs), out="forced", extra=["--object", "dark"])
    assert kind(records(out)[2]["reason"]) == "no object" and "auto chose" not in err


# ======================================================================== notes
def test_two_equal_objects_say_which_was_kept():
    two = disc(center=(25, 50), radius=15) | disc(center=(75, 50), radius=15)
    fb = V.frame_boundary(camera(two))
    assert fb.ok and len(fb.notes) == 1
    assert "about equal" in fb.notes[0] and "kept the largest" not in fb.notes[0] and "crop" in fb.notes[0]
    col, row = fb.notes[0].split("top at column ")[1].split(")")[0].split(", row ")
    assert int(row) == fb.contour_px[:, 1].min() and int(col) in fb.contour_px[fb.contour_px[:, 1] == int(row), 0]
    unequal = disc(center=(30, 50), radius=18) | disc(center=(80, 50), radius=10)
    fb = V.frame_boundary(camera(unequal))
    assert fb.ok and fb.notes[0].endswith("kept the largest")


def test_a_filled_hole_is_noted():
    ring = disc(radius=30) & ~disc(radius=12)
    fb = V.frame_boundary(camera(ring))
    assert fb.ok and any(n.startswith("filled a hole of") and "outer outline" in n for n in fb.notes)
    area = int(fb.notes[0].split("hole of ")[1].split(" px")[0])
    assert abs(area - disc(radius=12).sum()) < 0.15 * disc(radius=12).sum()
    # no hole, no note; holes kept, no note
    assert V.frame_boundary(camera(disc())).notes == ()
    _, info = V.segment(camera(ring), fill_holes=False, return_info=True)
    assert info.found and info.notes == ()


# ======================================================================= repair
def curl(loop=3.0, step=1.0) -> np.ndarray:
    """A square (10..90, CCW, y up, a point each ``step``) whose bottom edge makes one small
    curl of size ``loop`` (an alpha: up, back, and down across its own path) at x = 50."""
    alpha = loop * np.array([[0.5, 0.25], [0.75, 0.75], [0.5, 1.25], [0.0, 1.5], [-0.5, 1.25], [-0.75, 0.75],
                             [-0.5, 0.25], [0.5, -0.15]])
    xs = np.arange(10.0, 90.0, step)
    bottom = [[x, 10.0] for x in xs if x <= 50.0] + (alpha + [50.0, 10.0]).tolist() + \
             [[x, 10.0] for x in xs if x > 50.0 + loop]
    right = [[90.0, y] for y in np.arange(10.0, 90.0, step)]
    top = [[x, 90.0] for x in np.arange(90.0, 10.0, -step)]
    left = [[10.0, y] for y in np.arange(90.0, 10.0, -step)]
    return np.array(bottom + right + top + left, float)


def test_the_repaired_polygon_is_simple_and_keeps_the_body():
    pts = curl()
    assert self_crossing(pts) is not None
    fix = largest_simple_loop(pts)
    assert fix is not None and fix.cuts >= 1
    assert self_crossing(pts[fix.keep]) is None and len(fix.keep) > 0.9 * len(pts)
    assert np.all(np.diff(fix.keep) > 0)  # the input's order
    assert not fix.graspable.all()  # the points at the cut
    # a simple polygon is left alone
    square = curl()[np.r_[:41, 49:len(curl())]]  # the curl's points left out
    assert self_crossing(square) is None and largest_simple_loop(square) is None


def test_repaired_boundary_notes_the_cut_and_a_tangle_fails_in_the_users_terms():
    pts = curl()
    b, notes = repaired_boundary(pts, None, np.ones(len(pts), bool), window=3)
    assert int(b.count) > 0.9 * len(pts) and len(notes) == 1 and notes[0].startswith("the outline crossed itself")
    graspable = np.asarray(b.graspable)[:int(b.count)]
    assert not graspable.all() and graspable.sum() > 0.8 * len(pts)
    with pytest.raises(ValueError) as err:
        repaired_boundary(np.array([[0, 0], [2, 2], [2, 0], [0, 2]], float), None, np.ones(4, bool), window=1)
    assert str(err.value) == TANGLED.split(": ", 1)[1] and "Pass the points" not in str(err.value)
    # other invalid boundaries keep the library's message
    with pytest.raises(ValueError, match="max_bucket"):
        repaired_boundary(pts, None, np.ones(len(pts), bool), window=3, max_bucket=64)


def test_a_contour_that_crosses_itself_gives_a_repaired_frame_boundary():
    px = curl(loop=8.0)
    px = np.c_[px[:, 0], 99.0 - px[:, 1]]  # (column, row) on screen
    assert self_crossing(px) is not None
    fb = V.boundary_from_contour(px, (100, 100))  # (float pixels: traced as given)
    assert fb.ok, fb.reason
    assert any(n.startswith("the outline crossed itself") for n in fb.notes)
    assert self_crossing(np.asarray(fb.boundary.points)[:int(fb.boundary.count)]) is None


def test_a_repaired_outline_is_held_to_min_points():
    pts = curl()
    kept = len(largest_simple_loop(pts).keep)
    b, _ = repaired_boundary(pts, None, np.ones(len(pts), bool), window=3, min_points=kept)
    assert int(b.count) == kept
    with pytest.raises(ValueError, match="too small"):
        repaired_boundary(pts, None, np.ones(len(pts), bool), window=3, min_points=kept + 1)
    px = curl(loop=8.0)
    px = np.c_[px[:, 0], 99.0 - px[:, 1]]
    fb = V.boundary_from_contour(px, (100, 100), min_points=len(px))  # the contour passes, its repaired part not
    assert not fb.ok and "too small" in fb.reason and "Pass the points" not in fb.reason


# =================================================================== real data
def test_the_swan_jpegs_with_auto_are_not_an_object():
    folder = needs("davis2016", "blackswan", "JPEGImages")
    frames = V.load_frames(folder)
    reasons = [V.segment(f, return_info=True)[1].reason for f in frames[::5]]
    assert all(kind(r) == NOT_AN_OBJECT for r in reasons), reasons


def test_the_annotations_of_the_same_frames_are_objects():
    folder = needs("davis2016", "blackswan", "Annotations")
    masks = D.read_mask_folder(folder)[::5]
    for frames in (D.masks_to_frames(masks), D.masks_to_frames(masks, object_value=255, background_value=0)):
        infos = [V.segment(f, return_info=True)[1] for f in frames]
        assert all(i.found for i in infos), [i.reason for i in infos if not i.found]


def test_the_swan_frame_whose_fitted_outline_crossed_itself_is_repaired():
    frame = V.read_image(needs("davis2016", "blackswan", "JPEGImages", "00021.jpg"))
    checks_off = V.SegmentParams(max_fill=1.0, max_border_share=1.0, min_edge_share=0.0)
    fb = V.frame_boundary(frame, params=checks_off)  # (the wall, as before the checks)
    assert fb.ok, fb.reason
    assert any(n.startswith("the outline crossed itself") for n in fb.notes)
