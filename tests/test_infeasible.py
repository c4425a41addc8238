"""Frames whose grasp is not feasible under the config (issue 24, item 3): their own status
"infeasible" with a reason, counted apart in every summary, exit status 3, and finished
for ``--resume``.

The records and summaries are checked without JAX (quick); the end-to-end runs track small
synthetic recordings of squares (a robust grasp with a wide margin) and discs (every
normal through the centre: no grasp in robust form closure exists) with the tiny GA of
tests/helpers.py under the default robust tolerances, and are marked slow.
"""
from __future__ import annotations

import itertools
import json
import re
from types import SimpleNamespace

import numpy as np
import pytest

from jaxgrasp import cli
from jaxgrasp import results as R
from jaxgrasp.pipeline import distributed
from jaxgrasp.pipeline import run as run_step
from jaxgrasp.render import lit_background, render_outline

from helpers import image_folder, recording_dir, records  # tests/helpers.py

SIZE = 64
ROBUST = ("--normal-tolerance", "3", "--slide-tolerance", "0.5")  # the default config's tolerances


# ============================================================================ frames
def square(deg: float, side: float = 26.0, centre=(32.0, 32.0)) -> np.ndarray:
    """The corners (column, row) of a square turned by ``deg`` degrees."""
    a, h = np.deg2rad(deg), side / 2
    corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return np.asarray(centre) + corners @ rot.T


def disc(radius: float = 16.0) -> np.ndarray:
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    return np.c_[32 + radius * np.cos(th), 32 + radius * np.sin(th)]


def render(outlines, seed: int = 0) -> list[np.ndarray]:
    """Grey 64x64 frames of dark objects (None: an empty frame, no object)."""
    rng = np.random.default_rng(seed)
    bg = lit_background((SIZE, SIZE))
    empty = lambda: np.clip(np.rint(bg + rng.normal(0.0, 5.0, bg.shape)), 0, 255).astype(np.uint8)
    return [render_outline(o, bg, rng=rng) if o is not None else empty() for o in outlines]


def matched_travel(a, b) -> float:
    """The fingers' least total travel between two grasps (the best of 24 assignments)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return min(sum(np.linalg.norm(a[i] - b[p[i]]) for i in range(4)) for p in itertools.permutations(range(4)))


# =========================================================================== records
def fake_grasp(**kw):
    g = dict(indices=[0, 5, 9, 14], points=[[10.0, 40.0], [30.0, 40.0], [30.0, 10.0], [10.0, 10.0]],
             normals=[[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], objective=-1e20 + 3.0, value=3.0,
             violations=1, epsilon=0.01, robust_margin=-0.05, form_closure=True, accessibility_closure=False,
             generations=77, stop_reason=1)
    g.update(kw)
    return SimpleNamespace(**g)


def test_an_infeasible_grasp_is_kept_with_its_own_status_and_reason():
    rec = R.grasp_record(2, fake_grasp(), image_shape=(50, 60), points=120, graspable=120, warm=True)
    assert rec["status"] == "infeasible" and rec["feasible"] is False
    assert rec["reason"] == "no grasp in robust form closure: none found on this boundary"
    # the grasp stays for inspection; form_closure keeps its meaning (the exact test)
    assert rec["contacts_mm"][0] == [10.0, 40.0] and rec["indices"] == [0, 5, 9, 14]
    assert rec["form_closure"] is True and rec["violations"] == 1 and rec["robust_margin"] == -0.05
    assert rec["objective"] == pytest.approx(-1e20) and rec["generations"] == 77
    assert tuple(rec)[: len(R.RECORD_KEYS)] == R.RECORD_KEYS
    ok = R.grasp_record(3, fake_grasp(violations=0, objective=3.0), image_shape=(50, 60), points=120)
    assert (ok["status"], ok["reason"], ok["feasible"]) == ("ok", "", True)
    # an explicit feasible field wins over the count (the exact solver's results carry one)
    assert R.grasp_record(4, fake_grasp(feasible=False, violations=0), image_shape=(50, 60))["status"] == "infeasible"


def test_the_reason_is_what_the_record_knows():
    grasp, shape = fake_grasp(), (50, 60)
    border = R.grasp_record(0, grasp, image_shape=shape, points=90, graspable=60, touches_border=True)
    assert border["reason"] == ("object cut by the frame border: no grasp in robust form closure found on the part in "
                                "view (60 graspable points of 90)")
    few = R.grasp_record(0, grasp, image_shape=shape, points=40, graspable=3, touches_border=True)
    assert few["reason"] == "too few graspable points: 3 of 40 (a grasp needs 4)"
    proven = R.grasp_record(0, grasp, image_shape=shape, points=90, graspable=90, solver="exact")
    assert proven["reason"] == "no grasp in robust form closure: none exists on this boundary (proven)"
    proven_border = R.grasp_record(0, grasp, image_shape=shape, points=90, graspable=60, solver="exact",
                                   touches_border=True)
    assert proven_border["reason"].endswith("exists on the part in view (60 graspable points of 90) (proven)")
    fewer = R.grasp_record(0, grasp, image_shape=shape, points=90, graspable=80)  # some not resolved by the camera
    assert fewer["reason"] == "no grasp in robust form closure: none found on its 80 graspable points of 90"
    exact_test = R.grasp_record(0, grasp, image_shape=shape, points=90, closure="form closure")
    assert exact_test["reason"] == "no grasp in form closure: none found on this boundary"
    for rec in (border, few, proven, exact_test, fewer):
        assert R.failure_kind(rec["reason"]) in ("object cut by the frame border", "too few graspable points",
                                                 "no grasp in robust form closure", "no grasp in form closure")


def test_closure_terms_follow_the_config():
    from jaxgrasp.ga.config import GAConfig
    from jaxgrasp.pipeline.recording import closure_terms

    assert closure_terms(GAConfig()) == "robust form closure"
    assert closure_terms(GAConfig(normal_tolerance_deg=0.0, slide_tolerance_mm=0.0)) == "form closure"
    assert closure_terms(GAConfig(min_separation_mm=2.5)) == "robust form closure with contacts at least 2.5 mm apart"


def _records():
    grasp = fake_grasp()
    ok = lambda n: R.grasp_record(n, fake_grasp(violations=0, objective=5.0, value=5.0), image_shape=(50, 60),
                                  points=100, warm=n > 0, travel_mm=1.0 if n else None)
    return [ok(0), R.grasp_record(1, grasp, image_shape=(50, 60), points=100, graspable=100, warm=True),
            R.failed_record(2, "no object: empty"),
            R.grasp_record(3, grasp, image_shape=(50, 60), points=80, graspable=50, touches_border=True, warm=True),
            ok(4)]


def test_summaries_count_infeasible_frames_apart():
    s = R.summarize(_records())
    assert (s["frames"], s["ok"], s["infeasible"], s["failed"]) == (5, 2, 2, 1)
    assert s["ok"] + s["infeasible"] + s["failed"] == s["frames"]
    assert s["infeasible_kinds"] == {"no grasp in robust form closure": 1, "object cut by the frame border": 1}
    assert [f["frame"] for f in s["infeasible_frames"]] == [1, 3] and s["infeasible_listed"] == "all"
    assert s["failure_kinds"] == {"no object": 1} and [f["frame"] for f in s["failures"]] == [2]
    # the grasp statistics are over the frames with a grasp: ok and infeasible
    assert s["generations"]["count"] == 4 and s["form_closure"] == 4 and s["warm_started"] == 3
    assert s["objective_feasible"]["count"] == 2
    json.dumps(s)


def test_the_summary_over_all_the_final_line_and_the_exit_status(tmp_path, capsys):
    from jaxgrasp.pipeline.options import TrackOptions

    per = [dict(R.summarize(_records()), frames_this_run=5, frames_short=0, out=str(tmp_path / "a")),
           dict(R.summarize(_records()[:1]), frames_this_run=1, frames_short=0, out=str(tmp_path / "b"))]
    opts = TrackOptions()
    stats = dict(wall_seconds=1.0, compile_seconds=0.5)
    over = run_step.summary_over(per, opts, opts.tracking, stats)
    assert (over["frames"], over["ok"], over["infeasible"], over["failed"]) == (6, 3, 2, 1)
    run_step.print_report(over, tmp_path)
    out, err = capsys.readouterr()
    assert "3 ok, 2 infeasible, 1 failed" in out
    assert "infeasible frames: 1 no grasp in robust form closure, 1 object cut by the frame border" in err
    assert "failed frames: 1 no object" in err
    assert cli._exit_status(over) == cli.EXIT_FAILED
    assert cli._exit_status(dict(over, failed=0)) == cli.EXIT_FAILED  # infeasible alone: 3 too
    assert cli._exit_status(dict(over, failed=0, infeasible=0)) == cli.EXIT_OK


def test_the_distributed_path_counts_them_from_the_records_on_disk(tmp_path):
    """``track --ray``: a recording whose task did not finish is summarised from its records."""
    from jaxgrasp.vision import Recording

    folder = tmp_path / "rec"
    with R.JsonlWriter(folder / "grasps.jsonl") as w:
        for rec in _records():
            w.write(rec)
    recording = Recording(name="rec", path=str(tmp_path / "in"), kind="folder", n_frames=5)
    s = distributed._on_disk(recording, folder)
    assert (s["frames"], s["ok"], s["infeasible"], s["failed"]) == (5, 2, 2, 1) and s["unfinished"]


def test_resume_treats_an_infeasible_record_as_finished_and_starts_from_its_grasp(config, tmp_path):
    from jaxgrasp import pipeline as P
    from jaxgrasp.configs import load_config
    from jaxgrasp.vision import SegmentParams, resolve_inputs

    folder = image_folder(tmp_path / "seq", render([square(0), disc(), square(8), square(12)]))
    out = tmp_path / "out"
    recs = _records()[:2]  # frame 0 ok, frame 1 infeasible: the last grasp
    with R.JsonlWriter(out / "grasps.jsonl") as w:
        for rec in recs:
            w.write(rec)
    assert R.finished_frames(out / "grasps.jsonl") == {0, 1}
    loaded = load_config(config)
    opts = P.TrackOptions(config=loaded.ga, tracking=loaded.track, chunk=4, bucket=128, quiet=True, resume=True,
                          annotate=False)
    (recording,) = resolve_inputs([str(folder)])
    with pytest.warns(P.PipelineWarning, match="no input.json"):
        run = P.RecordingRun(recording, out, opts)
    assert run.finished == {0, 1}
    assert run.last_ok_record["frame"] == 1 and run.last_ok_record["status"] == "infeasible"
    chunk = run.read_chunk(2, SegmentParams())
    assert [(c.kind, c.number) for c in chunk] == [("skip", 0), ("skip", 1), ("ok", 2), ("ok", 3)]
    assert run.last_ok_gray is not None  # frame 1's image: the warm start is segmented from it
    run.jsonl.close()


def test_an_infeasible_grasp_is_drawn(tmp_path):
    from jaxgrasp import annotate as A

    gray = np.full((50, 60), 200, np.uint8)
    rec = R.grasp_record(1, fake_grasp(), image_shape=(50, 60), points=100)
    failed = R.failed_record(1, "no object: x", image_shape=(50, 60))
    drawn, blank = A.annotate_frame(gray, rec), A.annotate_frame(gray, failed)
    h = 50 * A.annotation_scale((50, 60))
    contact = np.all(drawn[:h] == np.asarray(A.CONTACT_BGR, np.uint8), axis=-1)
    assert contact.sum() > 0 and not np.all(blank[:h] == np.asarray(A.CONTACT_BGR, np.uint8), axis=-1).any()


# ========================================================================= end to end
@pytest.mark.slow
def test_a_disc_is_infeasible_counted_apart_exits_3_and_resumes_from_its_grasp(run, tmp_path):
    """A recording ending with a disc: "infeasible" with the reason, the grasp kept, the
    summaries counting it apart, exit 3; ``--resume`` keeps it and starts the next frame
    warm from its grasp (as a run that goes on does); a cut-off square says so."""
    cut = square(0, centre=(58.0, 32.0))  # its right side beyond the frame's edge
    imgs = render([square(0), square(4), square(8), disc(), cut, square(12), None, square(16)])
    folder = image_folder(tmp_path / "seq", imgs[:4])
    rc, out, stdout, err = run(folder, extra=ROBUST)
    assert rc == cli.EXIT_FAILED, err
    first = records(out)
    assert [r["status"] for r in first] == ["ok", "ok", "ok", "infeasible"]
    disc_rec = first[3]
    assert re.fullmatch(r"no grasp in robust form closure: none found on (this boundary|its \d+ graspable points of "
                        rf"{disc_rec['points']})", disc_rec["reason"]), disc_rec["reason"]
    assert disc_rec["feasible"] is False and disc_rec["violations"] > 0 and disc_rec["robust_margin"] < 0
    assert disc_rec["contacts_px"] is not None and disc_rec["indices"] is not None and disc_rec["objective"] < -1e19
    assert all(r["feasible"] and r["reason"] == "" for r in first[:3])
    for s in (json.loads((out / "summary.json").read_text()),
              json.loads((recording_dir(out) / "summary.json").read_text())):
        assert (s["frames"], s["ok"], s["infeasible"], s["failed"]) == (4, 3, 1, 0)
    per = json.loads((recording_dir(out) / "summary.json").read_text())
    assert per["infeasible_kinds"] == {"no grasp in robust form closure": 1}
    assert per["infeasible_frames"] == [{"frame": 3, "reason": disc_rec["reason"]}] and per["failures"] == []
    rows = R.read_csv(recording_dir(out) / "grasps.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "infeasible"] and rows[3]["x1"] != ""
    assert rows[3]["reason"] == disc_rec["reason"]
    assert (recording_dir(out) / "annotated" / "00003.png").exists()
    assert "3 ok, 1 infeasible, 0 failed" in stdout
    assert "infeasible frames: 1 no grasp in robust form closure" in err

    image_folder(folder, imgs[4:], start=4)  # the recording grew
    rc, out, stdout, err = run(folder, extra=(*ROBUST, "--resume"))
    assert rc == cli.EXIT_FAILED, err
    recs = records(out)
    assert recs[:4] == first  # the infeasible frame is finished: not redone
    s = json.loads((out / "summary.json").read_text())
    assert s["frames_this_run"] == 4 and s["recordings"][0]["frames_resumed"] == 4
    assert [r["status"] for r in recs[4:]] == ["infeasible", "ok", "failed", "ok"]
    assert recs[4]["touches_border"] and recs[4]["reason"].startswith("object cut by the frame border: no grasp in ")
    assert recs[6]["reason"].startswith("no object")
    assert (s["frames"], s["ok"], s["infeasible"], s["failed"]) == (8, 5, 2, 1)
    # the first resumed frame started warm from the disc's (infeasible) grasp, not frame 2's
    assert recs[4]["warm"] is True
    from_disc = matched_travel(recs[4]["contacts_mm"], disc_rec["contacts_mm"])
    from_square = matched_travel(recs[4]["contacts_mm"], first[2]["contacts_mm"])
    assert recs[4]["travel_mm"] == pytest.approx(from_disc, abs=2e-3) and abs(from_square - from_disc) > 0.1
    assert "5 ok, 2 infeasible, 1 failed" in stdout

    rc, out, _, err = run(folder, extra=(*ROBUST, "--resume"))  # nothing left: still not every frame feasible
    assert rc == cli.EXIT_FAILED and json.loads((out / "summary.json").read_text())["frames_this_run"] == 0
    assert records(out) == recs

    # the same tolerances on a recording of squares only: every frame ok, exit 0
    rc, out, stdout, err = run(image_folder(tmp_path / "squares", render([square(a) for a in (0, 5, 10, 15)])),
                               out="squares", extra=ROBUST)
    assert rc == cli.EXIT_OK, err
    assert all(r["status"] == "ok" and r["reason"] == "" for r in records(out))
    assert "4 ok, 0 infeasible, 0 failed" in stdout


@pytest.mark.slow
def test_the_exact_solver_proves_a_disc_infeasible(run, tmp_path):
    folder = image_folder(tmp_path / "seq", render([square(0), disc(), square(0, centre=(58.0, 32.0))]))
    rc, out, stdout, err = run(folder, extra=(*ROBUST, "--solver", "exact"))
    assert rc == cli.EXIT_FAILED, err
    recs = records(out)
    assert [r["status"] for r in recs] == ["ok", "infeasible", "infeasible"]
    assert all(r["solver"] == "exact" and r["stop_reason"] == "proven" for r in recs)
    assert re.fullmatch(r"no grasp in robust form closure: none exists on (this boundary|its \d+ graspable points "
                        rf"of {recs[1]['points']}) \(proven\)", recs[1]["reason"]), recs[1]["reason"]
    assert re.fullmatch(r"object cut by the frame border: no grasp in robust form closure exists on the part in view "
                        rf"\(\d+ graspable points of {recs[2]['points']}\) \(proven\)", recs[2]["reason"]), recs[2]["reason"]
    assert recs[1]["contacts_px"] is not None and recs[1]["n_quadruples"] > 0
    s = json.loads((out / "summary.json").read_text())
    assert (s["frames"], s["ok"], s["infeasible"], s["failed"]) == (3, 1, 2, 0)
    assert "1 ok, 2 infeasible, 0 failed" in stdout


def test_an_older_runs_not_feasible_ok_record_reads_as_infeasible(tmp_path):
    """Runs before the status wrote a grasp that was not feasible as "ok": read back (resume,
    summaries), it is infeasible, with a reason."""
    from jaxgrasp import results as R

    path = tmp_path / "grasps.jsonl"
    old = [{"frame": 0, "status": "ok", "reason": "", "feasible": True, "form_closure": True},
           {"frame": 1, "status": "ok", "reason": "", "feasible": False, "form_closure": False}]
    path.write_text("".join(json.dumps(r) + "\n" for r in old))
    recs = R.records_by_frame(path)
    assert [r["status"] for r in recs] == ["ok", "infeasible"]
    assert recs[1]["reason"].startswith("no grasp in")
    s = R.summarize(recs)
    assert (s["ok"], s["infeasible"], s["failed"]) == (1, 1, 0)
