"""A small version of experiments/real_object.py: grasps planned on camera frames, scored on
the true outline.

The scoring is checked on its own first (a grasp of the truth's own optimum holds on the
truth; a disc has no grasp), then the pipelines: the default (sub-pixel boundary, robust
margin) must deliver only grasps that hold on the real object, and find none on a disc,
which the pixel boundary without a margin claims to grasp.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import jaxgrasp as jg

_PATH = Path(__file__).resolve().parents[1] / "experiments" / "real_object.py"
_spec = importlib.util.spec_from_file_location("real_object", _PATH)
R = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("real_object", R)
_spec.loader.exec_module(R)

pytestmark = pytest.mark.slow


def _disc(radius=30.0, n=4096):
    theta = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.c_[np.cos(theta), np.sin(theta)]
    return R.Truth("smooth", radius * pts + (R.SIZE - 1) / 2, -pts, polygon=False)  # inward normals


def test_the_truths_own_optimum_holds_on_the_truth():
    truth = R.shapes(0, 1, 0, 0)[0]
    opt = R.true_optimum(truth, jg.GAConfig())
    assert int(opt.violations) == 0
    s = R.score_on_truth(truth, np.asarray(R.truth_boundary(truth).points)[np.asarray(opt.indices)])
    assert s["form_closure"] and s["feasible"]
    assert s["value"] == pytest.approx(float(opt.value), rel=1e-4)
    assert s["epsilon"] > 0


def test_a_disc_has_no_grasp_and_scoring_says_so():
    truth = _disc(n=128)  # 128 true points (1.5 mm apart): the search stays small
    assert int(R.true_optimum(truth, jg.GAConfig(normal_tolerance_deg=0, slide_tolerance_mm=0)).violations) > 0
    quad = truth.points[[0, 32, 64, 96]]
    assert not R.score_on_truth(truth, quad)["form_closure"]


def test_default_pipeline_finds_no_grasp_of_a_disc_the_pixel_one_does():
    rows = R.run([_disc()], seed=0, pipelines={k: R.PIPELINES[k] for k in ("before", "after")}, optima=False)
    by = {r["pipeline"]: r for r in rows}
    assert by["before"]["ok"] and by["after"]["ok"]
    # the pixel boundary's normals miss the centre: a grasp "in form closure" that is not
    assert by["before"]["delivered"] and not by["before"]["true_form_closure"]
    assert not by["after"]["delivered"]


def test_default_grasps_hold_on_the_real_object():
    truths = R.shapes(0, 2, 1, 2)
    rows = R.run(truths, seed=0, pipelines={k: R.PIPELINES[k] for k in ("after", "after+refine")}, optima=False)
    assert all(r["ok"] for r in rows)
    delivered = [r for r in rows if r["delivered"]]
    assert len(delivered) >= 4
    assert all(r["true_form_closure"] for r in delivered), [(r["kind"], r["shape"]) for r in rows]
    table = {(t["pipeline"], t["kind"]): t for t in R.summarize(rows)}
    assert table[("after", "all")]["valid"] == 1.0
    # refinement never makes a grasp worse on its own boundary
    after = {r["shape"]: r for r in rows if r["pipeline"] == "after"}
    for r in rows:
        if r["pipeline"] == "after+refine" and r["delivered"]:
            assert r["planned_value"] >= after[r["shape"]]["planned_value"]
