"""A small version of experiments/real_silhouettes.py: real masks as camera frames, the
planned grasps scored on the truth, the boundary model's error model.

The scoring is checked on known shapes first (a pinwheel grasp of a rounded rectangle holds,
the side midpoints do not, a finger meets the side of a thin strip that faces it), then a
few Kimia and CTC frames at 100x100 go through the whole pipeline without the optima. The
tests that read ../shared/data skip, saying what is missing, when it is absent; the run
through the GA (about 20 s) is marked slow.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import datasets as D
from jaxgrasp import vision
from jaxgrasp.boundary import self_crossing

_PATH = Path(__file__).resolve().parents[1] / "experiments" / "real_silhouettes.py"
_spec = importlib.util.spec_from_file_location("real_silhouettes", _PATH)
RS = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("real_silhouettes", RS)
_spec.loader.exec_module(RS)

from helpers import needs  # noqa: E402 (tests/helpers.py)


def _rounded_rectangle(w=60.0, h=30.0, r=3.0, centre=(50.0, 50.0), step=0.1) -> RS.Truth:
    """A CCW rounded rectangle (mm) with its exact inward normals, as a Truth: straight sides
    and quarter circles of radius r, points about ``step`` apart."""
    pts, nrm = [], []
    a, b = w / 2 - r, h / 2 - r
    corners = [(a, -b), (a, b), (-a, b), (-a, -b)]
    for k, (ox, oy) in enumerate(corners):  # the corner at -90 + 90 k degrees .. 90 k, then the side after it
        t = np.radians(-90 + 90 * k) + np.linspace(0, np.pi / 2, int(np.pi / 2 * r / step), endpoint=False)
        pts.append(np.c_[ox + r * np.cos(t), oy + r * np.sin(t)])
        nrm.append(-np.c_[np.cos(t), np.sin(t)])
        start = np.array([ox + r * np.cos(np.radians(90 * k)), oy + r * np.sin(np.radians(90 * k))])
        nx, ny = corners[(k + 1) % 4]
        end = np.array([nx + r * np.cos(np.radians(90 * k)), ny + r * np.sin(np.radians(90 * k))])
        u = np.linspace(0, 1, int(np.linalg.norm(end - start) / step), endpoint=False)[:, None]
        pts.append(start + u * (end - start))
        nrm.append(np.tile(-np.array([np.cos(np.radians(90 * k)), np.sin(np.radians(90 * k))]), (len(u), 1)))
    return RS.Truth(np.vstack(pts) + np.asarray(centre), np.vstack(nrm), 100, 1.0)


def test_scoring_a_pinwheel_grasp_holds_and_the_side_midpoints_do_not():
    truth = _rounded_rectangle()
    (cx, cy), w, h = truth.centroid, 60.0, 30.0
    # a pinwheel: every side pressed off its middle, the vertical pair turning the object one
    # way (moments +20, +20) and the horizontal pair the other (-10, -10): form closure
    pin = np.array([[cx + 20, cy - h / 2], [cx + w / 2, cy - 10], [cx - 20, cy + h / 2], [cx - w / 2, cy + 10]])
    normals = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    s = RS.score_on_truth(truth, pin + 0.2 * normals, normals)  # a little inside: the nearest facing side
    assert s["holds"] and s["form_closure"] and s["epsilon"] > 0
    assert np.all(s["gap_px"] < 0.25) and np.all(s["normal_error_deg"] < 1.0)
    assert np.all(s["corner_px"] > 2.5) and np.allclose(s["width_px"][[0, 2]], h, atol=0.2)
    mid = np.array([[cx, cy - h / 2], [cx + w / 2, cy], [cx, cy + h / 2], [cx - w / 2, cy]])
    bad = RS.score_on_truth(truth, mid, normals)  # every normal through the centroid: it can turn
    assert not bad["holds"] and bad["value"] is None
    below = np.c_[cx + np.array([-25.0, -10.0, 10.0, 25.0]), np.full(4, cy - h / 2)]
    assert not RS.score_on_truth(truth, below, np.tile([0.0, 1.0], (4, 1)))["holds"]  # nothing pushes down
    # the pinwheel's contacts with their normals the wrong way round: each finger comes from
    # the far side and meets the outline there, a side's length away
    flipped = RS.score_on_truth(truth, pin, -normals)
    assert np.all(flipped["gap_px"] > h - 2) and np.all(flipped["normal_error_deg"] < 90)


def test_a_finger_meets_the_side_of_a_thin_strip_that_faces_it():
    x = np.arange(0.0, 40.0, 0.1)
    top = np.c_[x[::-1], np.full_like(x, 51.0)]
    bottom = np.c_[x, np.full_like(x, 49.0)]
    pts = np.r_[bottom, top] + [30, 0]
    nrm = np.r_[np.tile([0.0, 1.0], (len(x), 1)), np.tile([0.0, -1.0], (len(x), 1))]
    truth = RS.Truth(pts, nrm, 100, 1.0)
    feet, normals, gap = truth.facing([[50.0, 51.2]], [[0.0, 1.0]])  # just above the strip, pressing up
    assert feet[0, 1] == pytest.approx(49.0) and normals[0] == pytest.approx([0.0, 1.0])
    assert gap[0] == pytest.approx(2.2, abs=1e-6)
    assert truth.width(feet, normals)[0] == pytest.approx(2.0, abs=1e-6)
    assert truth.corner[np.argmin(np.abs(pts[:, 0] - 50) + np.abs(pts[:, 1] - 49))] == False  # noqa: E712
    assert truth.corner.any()  # the strip's ends turn by 90 degrees within a pixel


def test_a_round_fingertip_touches_sides_and_arcs_where_their_normal_is_its_own():
    truth = _rounded_rectangle()  # sides 60 x 30 about (50, 50), corners of radius 3
    for radius in (0.5, 1.0, 2.0):
        feet, normals, ok = truth.fingertip([[60.0, 35.3], [80.2, 50.0]], [[0.0, 1.0], [-1.0, 0.0]], radius)
        assert ok.all()
        assert feet == pytest.approx(np.array([[60.0, 35.0], [80.0, 50.0]]), abs=1e-6)
        assert normals == pytest.approx(np.array([[0.0, 1.0], [-1.0, 0.0]]), abs=1e-6)
        # pressing diagonally into a rounded corner: the disc meets the arc where its normal is the push
        a = -np.array([1.0, 1.0]) / np.sqrt(2.0)
        centre = np.array([77.0, 62.0])  # the top right corner's centre
        feet, normals, ok = truth.fingertip([centre - 3 * a], [a], radius)
        assert ok[0] and normals[0] == pytest.approx(a, abs=2e-3) and feet[0] == pytest.approx(centre - 3 * a, abs=0.01)
    # around the outline's first point (77, 35), where its arc wraps past the last point
    feet, normals, ok = truth.fingertip([[76.5, 35.3], [76.5, 35.3]], [[0.0, 1.0], [0.0, 1.0]], 0.0)
    assert ok.all() and feet[0] == pytest.approx([76.5, 35.0], abs=1e-9) and normals[0] == pytest.approx([0.0, 1.0])
    assert truth.fingertip([[76.5, 35.3]], [[0.0, 1.0]], 0.5)[0][0] == pytest.approx([76.5, 35.0], abs=1e-6)
    # a disc sent 3 px inside the outline (more than its 2 px lead) starts on the side: nothing
    assert not truth.fingertip([[60.0, 38.0]], [[0.0, 1.0]], 1.0)[2][0]
    # a finger that would meet a side from inside (a planned normal pointing out of the object)
    assert not truth.fingertip([[60.0, 35.5]], [[0.0, -1.0]], 0.0)[2][0]
    assert not truth.fingertip([[60.0, 35.5]], [[0.0, -1.0]], 1.0)[2][0]


def test_a_round_fingertip_rests_on_a_serration_a_point_finger_follows():
    """A top edge serrated 0.1 px deep every 0.5 px (flank normals atan(0.4) = 21.8
    degrees off): a point finger meets a flank, a disc of radius r the tips, within
    asin(0.25 / r) of vertical."""
    x = np.arange(0.0, 40.0, 0.0125)
    y = 51.0 + 0.1 * (1.0 - np.abs(((x / 0.5) % 1.0) * 2.0 - 1.0))  # tips at x = 0.25 + 0.5 k
    slope = np.where(((x / 0.5) % 1.0) < 0.5, 0.4, -0.4)
    top = np.c_[x, y][::-1] + [30, 0]
    top_n = (np.c_[slope, -np.ones_like(x)] / np.hypot(slope, 1.0)[:, None])[::-1]
    bottom = np.c_[x + 30, np.full_like(x, 45.0)]
    truth = RS.Truth(np.r_[bottom, top], np.r_[np.tile([0.0, 1.0], (len(x), 1)), top_n], 100, 1.0)
    q, a = np.array([[50.1, 51.05]]), np.array([[0.0, -1.0]])  # on a flank, pressing down
    off_deg = lambda n: float(np.degrees(np.arccos(np.clip(n[0] @ a[0], -1.0, 1.0))))  # noqa: E731
    assert off_deg(truth.facing(q, a)[1]) == pytest.approx(np.degrees(np.arctan(0.4)), abs=0.5)
    assert off_deg(truth.fingertip(q, a, 0.0)[1]) == pytest.approx(np.degrees(np.arctan(0.4)), abs=0.5)
    for radius in (1.0, 2.0):
        feet, normals, ok = truth.fingertip(q, a, radius)
        assert ok[0] and feet[0, 1] == pytest.approx(51.1, abs=1e-3)  # on a tip
        assert off_deg(normals) <= np.degrees(np.arcsin(0.25 / radius)) + 0.1


def test_a_notch_one_pixel_wide_leaves_the_truth_simple():
    mask = np.zeros((80, 80), bool)
    mask[10:70, 10:70] = True
    mask[10:22, 40] = False  # a notch one native pixel wide, 12 deep
    box = RS.box_of([RS.native_contour(mask)])
    raw = RS.build_truth(RS.native_contour(mask), box, 100)
    assert self_crossing(raw.points) is not None  # smoothed, its sides cross at its tip
    truth = RS.truth_of_mask(mask, box, 100)
    assert truth.loops_cut == 1 and self_crossing(truth.points) is None
    assert len(truth.points) > len(raw.points) - 20  # only the loop's few points went
    assert truth.area == pytest.approx(raw.area, rel=1e-3)


def test_cases_map_the_truth_inside_the_frame():
    needs("kimia99")
    needs("ctc-u373", "wkt")
    for source in ("kimia", "ctc"):
        cs = RS.cases(source, 100, n=3)
        assert len(cs) == 3 and len({c.name for c in cs}) == 3
        for c in cs:
            assert c.frame.shape == (100, 100) and c.frame.dtype == np.uint8
            px = c.points_px
            assert px.min() >= 0 and px.max() <= 99
            ext = px.max(axis=0) - px.min(axis=0)
            # the longer side fills FILL of the frame (less what the smoothing takes off the tips)
            assert RS.FILL * 100 - 4 < ext.max() <= RS.FILL * 100 + 0.5
            assert c.truth.area > 0 and self_crossing(c.truth.points) is None  # simple, CCW in mm
            assert np.allclose(np.linalg.norm(c.normals_mm, axis=1), 1.0)
            tangent = np.roll(c.points_mm, -1, axis=0) - np.roll(c.points_mm, 1, axis=0)
            assert np.median(np.einsum("ij,ij->i", np.c_[-tangent[:, 1], tangent[:, 0]], c.normals_mm)) > 0
            # the frame is dark inside the truth and light outside it, where it is clear
            inside = c.truth.points_px + 2.5 * c.truth.normals_px
            outside = c.truth.points_px - 2.5 * c.truth.normals_px
            wide = c.truth.width(c.points_mm, c.normals_mm) > 6
            ii = np.rint(inside[wide]).astype(int)
            oo = np.clip(np.rint(outside[wide]).astype(int), 0, 99)
            assert np.median(c.frame[ii[:, 1], ii[:, 0]]) < 90 < np.median(c.frame[oo[:, 1], oo[:, 0]])
        again = RS.cases(source, 100, n=3)
        assert all(np.array_equal(a.frame, b.frame) for a, b in zip(cs, again))  # seeded


def test_the_truths_own_boundary_has_no_error():
    needs("ctc-u373", "wkt")
    c = RS.cases("ctc", 100, n=1)[0]
    b, _ = RS.truth_boundary(c.truth, 1.0)
    e = RS.point_errors(c.truth, b)
    assert np.max(e["position_px"]) < 1e-3 and np.max(e["normal_error_deg"]) < 0.1
    fb = vision.frame_boundary(c.frame)
    model = RS.point_errors(c.truth, fb.boundary)
    assert len(model["position_px"]) == int(fb.boundary.count)
    # a cell at 100x100: the sub-pixel model is within a fraction of a pixel almost everywhere
    assert np.median(model["position_px"]) < 0.3 and np.median(model["normal_error_deg"]) < 5.0


@pytest.mark.slow
def test_a_small_run_scores_its_grasps_and_fills_the_tables():
    needs("kimia99")
    needs("ctc-u373", "wkt")
    res = RS.run_size(100, ["kimia", "ctc"], n=3, seed=0, config=jg.GAConfig(), optima=False, verbose=False)
    rows = res["rows"]
    assert len(rows) == 6 and all(r["ok"] for r in rows)
    given = [r for r in rows if r["delivered"]]
    assert len(given) >= 4
    for r in given:
        assert r["violations"] == 0 and len(r["gap_px"]) == 4
        assert np.all(np.isfinite(r["gap_px"])) and np.all(r["gap_px"] < 3.0)
        # the score is the exact test on the true contacts
        case = next(c for c in RS.cases(r["source"], 100, n=3) if c.name == r["name"])
        again = RS.wrench_terms(case.truth, np.asarray(r["true_points"]), np.asarray(r["true_normals"]))
        assert again["form_closure"] == r["holds"]
    table = {(t["source"], t["size"]): t for t in RS.summarize(rows)}
    assert set(table) == {("kimia", 100), ("ctc", 100), ("all", 100)}
    for t in table.values():
        assert set(RS.SUMMARY_COLUMNS) <= set(t)
        assert t["ratio_median"] is None  # no optima in this run
    assert table[("all", 100)]["coverage"] == pytest.approx(len(given) / 6)
    errs = RS.error_summary({100: res["errors"]})[100]
    bins = errs["normal_by_bins"]
    assert bins[0]["by"] == "all"
    total = bins[0]["points"]
    assert total == sum(r["points"] for r in rows)
    for r in RS.SPREAD_RADII:  # every point falls in one spread bin per radius, and in one corner bin
        assert sum(b["points"] for b in bins if b["by"] == f"spread r={r} px (deg)") == total
    assert sum(b["points"] for b in bins if b["by"] == "corner distance (px)") == total
    for b in bins:
        assert set(b) == {"by", "bin", "points", "p50", "p95", "p99", "max"}
        assert b["p50"] <= b["p95"] <= b["p99"] <= b["max"] <= 180
    by_source = {(e["source"], e["value"], e["subset"]): e for e in errs["per_source"]}
    assert by_source[("ctc", "position_px", "all")]["p50"] < 0.3
