"""Tests of the ``jaxgrasp`` command (jaxgrasp.cli) on tiny synthetic recordings made here.

Every run uses one tiny GA (written to a TOML), ``--chunk 4`` and ``--bucket 128`` with
at least 4 frames to track, so that the runs share one compiled program. The runs that
track frames are marked slow; the input and usage errors stop before any tracking.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from jaxgrasp import annotate as A
from jaxgrasp import cli
from jaxgrasp import results as R
from jaxgrasp.configs import load_config
from jaxgrasp.render import render_demo_frames

from conftest import uncached  # tests/conftest.py
from helpers import image_folder, recording_dir, records  # tests/helpers.py

SIZE = 64


def frames(n, seed=0):
    return render_demo_frames(n, size=SIZE, seed=seed)


def no_traceback(err: str):
    assert "Traceback" not in err


# ============================================================================= runs
@pytest.mark.slow
def test_video_track_writes_every_output(run, tmp_path):
    video = A.write_video(tmp_path / "rec.mp4", frames(6))
    rc, out, stdout, err = run(video)
    assert rc == 0, err
    recs = records(out)
    assert [r["frame"] for r in recs] == list(range(6))
    assert all(r["status"] == "ok" and r["form_closure"] for r in recs)
    assert all(tuple(r)[: len(R.RECORD_KEYS)] == R.RECORD_KEYS for r in recs)
    assert recs[0]["warm"] is False and all(r["warm"] for r in recs[1:])
    # contacts_px are the boundary pixels of the contacts: (column, row) inside the frame
    px = np.asarray([r["contacts_px"] for r in recs])
    assert px.shape == (6, 4, 2) and px.min() >= 0 and px.max() < SIZE
    # CSV: the columns, one row per frame
    with open(recording_dir(out) / "grasps.csv") as fh:
        assert tuple(fh.readline().strip().split(",")) == R.CSV_COLUMNS
    assert len(R.read_csv(recording_dir(out) / "grasps.csv")) == 6
    # annotated frames and video
    assert sorted(p.name for p in (recording_dir(out) / "annotated").iterdir()) == [A.frame_name(i) for i in range(6)]
    video_out = recording_dir(out) / "annotated.mp4" if (recording_dir(out) / "annotated.mp4").exists() else recording_dir(out) / "annotated.avi"
    cap = cv2.VideoCapture(str(video_out))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 6
    s = json.loads((out / "summary.json").read_text())
    assert (s["frames"], s["ok"], s["failed"]) == (6, 6, 0)
    assert s["recordings"][0]["name"] == "rec" and s["config"]["ga"]["stall_generations"] == 50
    assert "results in" in stdout


@pytest.mark.slow
def test_robust_grasps_refined_and_the_boundary_model(run, tmp_path):
    """The default config's robust margin, --refine, --objective and --boundary: every
    record carries its margin and whether it was refined; the summary the model used. A
    refined grasp that is still not robust is "infeasible" (this tiny GA on 64x64 frames
    finds few robust grasps: on some of these frames none exists), and the run exits 3."""
    video = A.write_video(tmp_path / "rec.mp4", frames(4))
    rc, out, _, err = run(video, extra=("--normal-tolerance", "3", "--slide-tolerance", "0.5", "--refine"))
    recs = records(out)
    summary = json.loads((out / "summary.json").read_text())
    infeasible = [r for r in recs if not r["feasible"]]
    assert rc == (cli.EXIT_FAILED if infeasible else cli.EXIT_OK), err
    assert (summary["ok"], summary["infeasible"], summary["failed"]) == (4 - len(infeasible), len(infeasible), 0)
    assert summary["boundary_model"] == "subpixel" and summary["refine"]["steps"] > 0
    assert summary["config"]["ga"]["normal_tolerance_deg"] == 3.0
    problem = summary["config"]["problem"]  # the problem the run solved, apart from the GA
    assert (problem["fingers"], problem["friction"], problem["normal_tolerance_deg"]) == (4, 0.0, 3.0)
    for r in recs:
        assert isinstance(r["refined"], bool)
        assert (r["robust_margin"] > 0) == (r["violations"] == 0)
        assert r["status"] == ("ok" if r["feasible"] else "infeasible")
        assert (r["reason"] == "") == r["feasible"] and r["contacts_px"] is not None
    assert all(r["reason"].startswith("no grasp in robust form closure: none found") for r in infeasible)
    header = (recording_dir(out) / "grasps.csv").read_text().splitlines()[0].split(",")
    assert "robust_margin" in header and "refined" in header
    rc, out, _, err = run(video, out="pix", extra=("--boundary", "pixels", "--objective", "epsilon",
                                                    "--normal-tolerance", "0"))
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["boundary_model"] == "pixels" and summary["config"]["ga"]["objective"] == "epsilon"
    recs = records(out)
    assert all(r["robust_margin"] == r["epsilon"] for r in recs if r["status"] == "ok")


def test_bad_tolerances_are_usage_errors(run, tmp_path, capsys):
    rc, _, _, err = run(tmp_path / "missing.mp4", extra=("--normal-tolerance", "-1"))
    assert rc == 2 and "--normal-tolerance" in err
    rc, _, _, err = run(tmp_path / "missing.mp4", extra=("--boundary", "splines"))
    assert rc == 2 and "--boundary" in err


@pytest.mark.slow
def test_resume_skips_finished_frames_and_starts_warm(run, tmp_path):
    imgs = frames(8)
    folder = image_folder(tmp_path / "seq", imgs[:4])
    rc, out, _, err = run(folder)
    assert rc == 0, err
    first = records(out)
    image_folder(folder, imgs[4:], start=4)  # the recording grew (or the run was interrupted)
    with open(recording_dir(out) / "grasps.jsonl", "a") as fh:
        fh.write('{"frame": 4, "sta')  # and a run was killed mid-line
    rc, out, _, err = run(folder, extra=["--resume"])
    assert rc == 0, err
    recs = records(out)
    assert [r["frame"] for r in recs] == list(range(8))
    assert recs[:4] == first  # finished frames kept as they were
    assert recs[4]["warm"] is True  # the first resumed frame starts from frame 3's grasp
    s = json.loads((out / "summary.json").read_text())
    assert s["frames_this_run"] == 4 and s["recordings"][0]["frames_resumed"] == 4 and s["frames"] == 8
    assert len(list((recording_dir(out) / "annotated").iterdir())) == 8
    assert len(R.read_csv(recording_dir(out) / "grasps.csv")) == 8
    # resuming a finished run does nothing and succeeds
    rc, out, _, err = run(folder, extra=["--resume"])
    assert rc == 0 and json.loads((out / "summary.json").read_text())["frames_this_run"] == 0


@pytest.mark.slow
def test_several_recordings_batched_into_subfolders(run, tmp_path):
    a = A.write_video(tmp_path / "a.mp4", frames(4, seed=1))
    b = image_folder(tmp_path / "b", frames(3, seed=2))  # shorter: padded with lengths
    c = A.write_video(tmp_path / "sub" / "a.mp4", frames(4, seed=3))  # same name: made unique
    rc, out, _, err = run(a, b, c)
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    names = [r["name"] for r in s["recordings"]]
    assert names == ["a", "b", "a-2"] and s["recordings_count"] == 3
    assert (s["frames"], s["ok"]) == (11, 11)
    for name, n in zip(names, (4, 3, 4)):
        d = out / name
        assert [r["frame"] for r in records(d)] == list(range(n))
        assert (d / "grasps.csv").exists() and (d / "summary.json").exists()
        assert len(list((d / "annotated").iterdir())) == n
    assert not (out / "grasps.jsonl").exists()


@pytest.mark.slow
def test_folder_of_recordings(run, tmp_path):
    root = tmp_path / "recordings"
    image_folder(root / "one", frames(4, seed=4))
    A.write_video(root / "two.mp4", frames(4, seed=5))
    image_folder(root / "three", frames(3, seed=6))
    (root / "notes.txt").write_text("not a recording")
    rc, out, _, err = run(root)
    assert rc == 0, err
    assert "notes.txt" in err  # skipped with a warning
    s = json.loads((out / "summary.json").read_text())
    assert [r["name"] for r in s["recordings"]] == ["one", "three", "two"]
    assert all((out / n / "grasps.jsonl").exists() for n in ("one", "two", "three"))


@pytest.mark.slow
def test_bucket_grows_when_a_boundary_does_not_fit(run, tmp_path):
    folder = image_folder(tmp_path / "seq", frames(4))
    rc, out, _, err = run(folder, extra=["--bucket", "64"])
    assert rc == 0 and "re-padding to 128" in err
    assert json.loads((out / "summary.json").read_text())["bucket"] == 128


@pytest.mark.slow
def test_glob_input(run, tmp_path):
    folder = image_folder(tmp_path / "seq", frames(4))
    cv2.imwrite(str(folder / "other.jpg"), frames(1)[0])  # not matched by the pattern
    rc, out, _, err = run(str(folder / "t*.png"))
    assert rc == 0, err
    assert [r["source"] for r in records(out)] == [f"t{i:03d}.png" for i in range(4)]


@pytest.mark.slow
def test_cold_and_seed_options(run, tmp_path):
    folder = image_folder(tmp_path / "seq", frames(4))
    rc, out, _, err = run(folder, extra=["--cold", "--seed", "3", "--progress"])
    assert rc == 0, err
    assert "4/4 frames" in err and "fps" in err  # the progress bar, on stderr
    assert all(r["warm"] is False for r in records(out))
    s = json.loads((out / "summary.json").read_text())
    assert s["warm_start"] is False and s["seed"] == 3


# ====================================================================== bad inputs
def test_missing_path_is_an_input_error(run, tmp_path):
    rc, _, _, err = run(tmp_path / "nope.mp4")
    assert rc == 2 and "jaxgrasp: error: no such file or folder" in err
    no_traceback(err)
    rc, _, _, err = run(str(tmp_path / "*.png"))
    assert rc == 2 and "no image files match" in err


def test_unreadable_image_file_is_an_input_error(run, tmp_path):
    bad = tmp_path / "frame.png"
    bad.write_bytes(b"\x89PNG this is not really a png")
    rc, _, _, err = run(bad)
    assert rc == 2 and "unreadable image file" in err
    no_traceback(err)


def test_corrupt_video_is_an_input_error(run, tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(os.urandom(4096))
    rc, _, _, err = run(bad)
    assert rc == 2 and "jaxgrasp: error:" in err and "broken.mp4" in err
    no_traceback(err)


def test_zero_frames_is_an_input_error(run, tmp_path):
    (tmp_path / "empty").mkdir()
    rc, _, _, err = run(tmp_path / "empty")
    assert rc == 2 and "no frames" in err
    (tmp_path / "empty.mp4").write_bytes(b"")
    rc, _, _, err = run(tmp_path / "empty.mp4")
    assert rc == 2 and "empty" in err
    only_text = tmp_path / "texts"
    only_text.mkdir()
    (only_text / "a.txt").write_text("x")
    rc, _, _, err = run(only_text)
    assert rc == 2 and "no frames" in err
    no_traceback(err)


@pytest.mark.slow
def test_non_image_files_are_skipped_with_a_warning(run, tmp_path):
    folder = image_folder(tmp_path / "seq", frames(4))
    (folder / "README.txt").write_text("notes")
    (folder / "labels.csv").write_text("a,b")
    rc, out, _, err = run(folder)
    assert rc == 0
    assert "jaxgrasp: warning: skipped 2 non-image file(s)" in err and "README.txt" in err
    assert len(records(out)) == 4


@pytest.mark.slow
def test_frame_without_object_fails_and_the_run_goes_on(run, tmp_path):
    imgs = frames(5)
    imgs[2] = np.clip(np.random.default_rng(0).normal(200, 5, imgs[2].shape), 0, 255).astype(np.uint8)
    folder = image_folder(tmp_path / "seq", imgs)
    rc, out, _, err = run(folder)
    assert rc == 3
    recs = records(out)
    assert [r["status"] for r in recs] == ["ok", "ok", "failed", "ok", "ok"]
    assert recs[2]["reason"].startswith("no object") and recs[2]["contacts_px"] is None
    assert recs[3]["warm"] is True  # warm from frame 1, over the failed frame
    assert (recording_dir(out) / "annotated" / "00002.png").exists()
    s = json.loads((out / "summary.json").read_text())
    assert s["failed"] == 1 and s["recordings"][0]["failure_kinds"] == {"no object": 1}
    assert "1 no object" in err
    no_traceback(err)


@pytest.mark.slow
def test_object_touching_the_border_is_flagged(run, tmp_path):
    imgs = frames(4)
    imgs[1] = np.roll(imgs[1], 30, axis=1)  # pushed out over the right edge
    imgs[1][:, -1] = imgs[1][:, -2]
    imgs[1][20:40, 55:] = 45
    folder = image_folder(tmp_path / "seq", imgs)
    rc, out, _, err = run(folder)
    recs = records(out)
    # the cut-off frame has no grasp in form closure on the part in view (the exact
    # solver proves it): "infeasible", with its grasp and the reason; the run exits 3
    assert rc == cli.EXIT_FAILED and [r["status"] for r in recs] == ["ok", "infeasible", "ok", "ok"]
    reason = recs[1]["reason"]  # (the frame's edge is not graspable: how many points are is said)
    assert reason.startswith("object cut by the frame border: no grasp in form closure found on the part in view (")
    assert reason.endswith(f" graspable points of {recs[1]['points']})"), reason
    assert recs[1]["contacts_px"] is not None and recs[1]["feasible"] is False
    assert [r["touches_border"] for r in recs] == [False, True, False, False]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["touches_border"] == 1 and (summary["ok"], summary["infeasible"], summary["failed"]) == (3, 1, 0)
    assert "infeasible frames: 1 object cut by the frame border" in err


@pytest.mark.slow
def test_boundary_too_small_fails(run, tmp_path):
    imgs = frames(5)
    imgs[3] = np.full_like(imgs[3], 200)
    imgs[3][30:35, 30:35] = 40  # 5x5 px: 12 boundary pixels after the opening
    folder = image_folder(tmp_path / "seq", imgs)
    rc, out, _, _ = run(folder)
    assert rc == 3
    rec = records(out)[3]
    assert rec["status"] == "failed" and rec["reason"].startswith("boundary too small")


@pytest.mark.slow
def test_frames_of_different_sizes_fail_with_a_reason(run, tmp_path):
    imgs = list(frames(5))
    imgs[2] = cv2.resize(imgs[2], (80, 72))
    folder = image_folder(tmp_path / "seq", imgs)
    rc, out, _, _ = run(folder)
    assert rc == 3
    recs = records(out)
    assert [r["status"] for r in recs] == ["ok", "ok", "failed", "ok", "ok"]
    assert "frame size differs: 80x72" in recs[2]["reason"] and "64x64" in recs[2]["reason"]


@pytest.mark.slow
def test_corrupt_image_inside_a_folder_fails_that_frame(run, tmp_path):
    folder = image_folder(tmp_path / "seq", frames(5))
    (folder / "t002.png").write_bytes(b"garbage")
    rc, out, _, _ = run(folder)
    assert rc == 3
    rec = records(out)[2]
    assert rec["status"] == "failed" and rec["reason"].startswith("unreadable image") and rec["source"] == "t002.png"


def test_usage_errors_exit_2(config, tmp_path, capsys):
    assert cli.main([]) == 2
    assert cli.main(["track"]) == 2
    assert cli.main(["track", str(tmp_path), "--chunk", "0"]) == 2
    assert cli.main(["track", str(tmp_path), "--mm-per-px", "-1"]) == 2
    assert cli.main(["track", str(tmp_path), "--object", "purple"]) == 2
    assert cli.main(["frobnicate"]) == 2
    assert cli.main(["--help"]) == 0
    err = capsys.readouterr().err
    assert "jaxgrasp: error:" in err
    no_traceback(err)


def test_bad_config_is_an_input_error(tmp_path, capsys):
    folder = image_folder(tmp_path / "seq", frames(4))
    assert cli.main(["track", str(folder), "--config", str(tmp_path / "none.toml")]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[ga]\ngeneration_sise = 60\n")
    assert cli.main(["track", str(folder), "--config", str(bad)]) == 2
    bad.write_text("[ga\n")
    assert cli.main(["track", str(folder), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "config file not found" in err and "unknown GA key" in err and "not valid TOML" in err
    no_traceback(err)
    for text in ("[ga]\nmutation_rate = 2\n", "[track]\nwarm_stall_generations = -1\n"):
        bad.write_text(text)
        assert cli.main(["track", str(folder), "--config", str(bad)]) == 2
        line = capsys.readouterr().err.strip()
        assert line.count(str(bad)) == 1, line  # the path once, not "config X: X: ..."


def test_named_configs_load():
    realtime = load_config("realtime")
    assert realtime.ga.max_generations == 400 and realtime.ga.mutation_rate == 0.3  # chosen by `jaxgrasp sweep realtime`
    assert realtime.track.warm_stall_generations == 50
    assert "realtime" in realtime.source
    paper = load_config("paper").ga
    assert paper.max_generations == 5000 and paper.stall_generations == 1000 and paper.selection == "paper"


# ============================================================================= demo
@pytest.mark.slow
def test_demo_runs(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = cli.main(["demo", "--out", str(out), "--frames", "6", "--chunk", "6"])
    stdout = capsys.readouterr().out
    assert rc == 0
    for name in ("summary.json", "figure.png", "deforming_blob/grasps.jsonl", "deforming_blob/grasps.csv",
                 "deforming_blob/summary.json"):
        assert (out / name).exists(), name
    assert (out / "deforming_blob.mp4").exists() or (out / "deforming_blob.avi").exists()
    assert len(list((out / "deforming_blob" / "annotated").iterdir())) == 6
    assert f"{out}/" in stdout and "deforming_blob/" in stdout
    assert "objective" in stdout and "results in" in stdout
    assert len([line for line in stdout.splitlines() if line.strip()[:1].isdigit()]) >= 6


@pytest.mark.slow
def test_console_script_subprocess(tmp_path):
    exe = Path(sys.executable).with_name("jaxgrasp")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "jaxgrasp.cli"]
    p = subprocess.run(cmd + ["track", str(tmp_path / "missing.mp4")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().startswith("jaxgrasp: error:") and "Traceback" not in p.stderr
    p = subprocess.run(cmd + ["--help"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "track" in p.stdout and "demo" in p.stdout


def test_unknown_options_print_the_subcommands_usage(capsys):
    assert cli.main(["track", "x.mp4", "--bogus"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: jaxgrasp track") and "unrecognized arguments: --bogus" in err
    assert cli.main(["demo", "--bogus"]) == 2
    assert capsys.readouterr().err.startswith("usage: jaxgrasp demo")


def test_object_polarity_defaults_to_auto():
    args = cli.build_parser().parse_args(["track", "x.mp4"])
    assert args.object == "auto" and args.min_contrast is None


@pytest.mark.slow
def test_a_faint_16_bit_object_is_reachable_with_min_contrast(run, tmp_path):
    """A 16-bit frame whose object differs by 2,000 of 65,535 levels (8 grey levels after
    scaling): it fails with a reason that names --min-contrast, and that option finds it."""
    frame = np.full((SIZE, SIZE), 30_000, np.uint16)
    cv2.circle(frame, (32, 32), 18, 28_000, -1)
    folder = tmp_path / "faint"
    folder.mkdir()
    for i in range(4):
        cv2.imwrite(str(folder / f"t{i:03d}.png"), frame)
    rc, out, _, err = run(folder)
    assert rc == 3
    reason = records(out)[0]["reason"]
    assert reason.startswith("no object: contrast") and "--min-contrast" in reason
    rc, out, _, err = run(folder, out="again", extra=["--min-contrast", "4"])
    assert rc == 0, err
    assert all(r["status"] == "ok" for r in records(out))


@pytest.mark.slow
def test_the_first_compile_is_announced_and_the_eta_leaves_it_out(config, tmp_path, capsys):
    video = A.write_video(tmp_path / "rec.mp4", frames(8))
    with uncached():  # (a program the other worker wrote to the session's cache loads in under a second)
        rc = cli.main(["track", str(video), "--config", config, "--out", str(tmp_path / "o"), "--chunk", "4",
                       "--bucket", "192", "--progress"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "compiling the GA for chunks of 4 frames of a 192-point bucket" in err
    assert err.index("compiling the GA") < err.index("frames")  # before any progress line
