"""Reruns, resumes and output failures of ``jaxgrasp track`` (issue 13): nothing is lost and
nothing silently wrong. The runs use the tiny GA of tests/conftest.py (``run``) and are
slow; the refusals stop before any tracking.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import image_folder, recording_dir, records, video_frames  # tests/helpers.py

from jaxgrasp import annotate as A
from jaxgrasp import results as R
from jaxgrasp.annotate import whole_png
from jaxgrasp.pipeline.tracker import frame_seconds
from jaxgrasp.render import render_demo_frames

SIZE = 64


def frames(n, seed=0):
    return render_demo_frames(n, size=SIZE, seed=seed)


def assert_outputs_agree(out, n_frames: int) -> None:
    """One record, one whole PNG and one video frame per input frame; the CSV and the
    summary say the same as the records."""
    recs = records(out)
    assert [r["frame"] for r in recs] == list(range(n_frames))
    assert all(whole_png(recording_dir(out) / "annotated" / A.frame_name(n)) for n in range(n_frames))
    assert video_frames(recording_dir(out) / "annotated.mp4") == n_frames
    rows = R.read_csv(recording_dir(out) / "grasps.csv")
    assert [int(r["frame"]) for r in rows] == list(range(n_frames))
    assert [r["objective"] for r in rows] == ["" if r["objective"] is None else str(r["objective"]) for r in recs]
    s = json.loads((out / "summary.json").read_text())
    ok, infeasible = (sum(r["status"] == k for r in recs) for k in ("ok", "infeasible"))
    assert (s["frames"], s["ok"], s["infeasible"], s["failed"]) == (n_frames, ok, infeasible, n_frames - ok - infeasible)
    assert not [p.name for p in out.rglob("*") if ".part" in p.name]
    assert json.loads((recording_dir(out) / "summary.json").read_text())["frames"] == n_frames


# ============================================================================ reruns
@pytest.mark.slow
def test_a_rerun_is_refused_unless_resume_or_overwrite(run, tmp_path):
    folder = image_folder(tmp_path / "seq", frames(4))
    rc, out, _, err = run(folder)
    assert rc == 0, err
    before = (recording_dir(out) / "grasps.jsonl").read_bytes()
    rc, _, _, err = run(folder)
    assert rc == 2 and "--resume" in err and "--overwrite" in err and "Traceback" not in err
    assert (recording_dir(out) / "grasps.jsonl").read_bytes() == before  # nothing deleted
    assert len(list((recording_dir(out) / "annotated").iterdir())) == 4
    (recording_dir(out) / "annotated" / "00002.png").write_bytes(b"")  # a stale file of the old run
    rc, _, _, err = run(folder, extra=["--overwrite"])
    assert rc == 0, err
    assert_outputs_agree(out, 4)
    rc, _, _, err = run(folder, extra=["--overwrite", "--resume"])
    assert rc == 2 and "not allowed with" in err


@pytest.mark.slow
def test_resume_with_another_input_is_refused(run, tmp_path):
    a = A.write_video(tmp_path / "a.mp4", frames(6, seed=1))
    b = A.write_video(tmp_path / "b.mp4", frames(5, seed=2))
    rc, out, _, err = run(a)
    assert rc == 0, err
    summary = (out / "summary.json").read_text()
    rc, _, _, err = run(b, extra=["--resume"])
    assert rc == 2 and "another recording" in err and "n_frames 6 then, 5 now" in err
    assert (out / "summary.json").read_text() == summary  # the summary still names a.mp4
    moved = tmp_path / "moved.mp4"
    os.replace(a, moved)  # the same recording, moved: resumes in its folder, with a warning
    rc, _, _, err = run(moved, b, extra=["--resume"])  # not with a recording more
    assert rc == 2 and f"{b} is another recording" in err
    rc, _, _, err = run(moved, extra=["--resume"])
    assert rc == 0 and "same content" in err
    assert sorted(p.name for p in out.iterdir()) == ["a", "settings.json", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["recordings"][0]["name"] == "a"


@pytest.mark.slow
def test_a_run_in_the_layout_before_0_2(run, tmp_path):
    """One recording's files in DIR itself (before 0.2): --resume refuses and says where the
    files go now; --overwrite deletes them and writes DIR/<name>/."""
    folder = image_folder(tmp_path / "seq", frames(3))
    rc, out, _, err = run(folder)
    assert rc == 0, err
    for p in list(recording_dir(out).iterdir()):  # as a single recording was laid out before
        os.replace(p, out / p.name)
    (out / "seq").rmdir()
    rc, _, _, err = run(folder, extra=["--resume"])
    assert rc == 2 and "layout before jaxgrasp 0.2" in err and str(out / "seq") in err, err
    rc, _, _, err = run(folder, extra=["--overwrite"])
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["seq", "settings.json", "summary.json"]
    assert_outputs_agree(out, 3)


# ============================================================================ resumes
@pytest.mark.slow
def test_resume_repairs_cut_and_missing_outputs(run, tmp_path):
    """What a kill leaves (a zero-byte PNG with its record, a missing PNG, temporary files,
    a cut JSONL line, no CSV, summary or video): --resume makes every output whole again."""
    folder = image_folder(tmp_path / "seq", frames(8))
    rc, out, _, err = run(folder)
    assert rc == 0, err
    (recording_dir(out) / "annotated" / "00003.png").write_bytes(b"")
    png = (recording_dir(out) / "annotated" / "00005.png").read_bytes()
    (recording_dir(out) / "annotated" / "00005.png").write_bytes(png[: len(png) // 2])
    (recording_dir(out) / "annotated" / "00006.png").unlink()
    for name in ("grasps.csv", "summary.json", "annotated.mp4"):
        (recording_dir(out) / name).unlink()
    (out / "summary.json").unlink()
    (recording_dir(out) / ".annotated.mp4.part.mp4").write_bytes(b"\0" * 100)
    lines = (recording_dir(out) / "grasps.jsonl").read_text().splitlines(keepends=True)
    (recording_dir(out) / "grasps.jsonl").write_text("".join(lines[:7]) + lines[7][:20])  # frame 7 cut mid-line
    rc, _, _, err = run(folder, extra=["--resume"])
    assert rc == 0, err
    assert_outputs_agree(out, 8)
    s = json.loads((out / "summary.json").read_text())
    assert s["frames_this_run"] == 1  # frame 7 tracked again; the others redrawn, not re-tracked


@pytest.mark.slow
def test_a_resumed_run_writes_the_records_of_an_uninterrupted_one(run, tmp_path):
    """Killed after frame 2 of 8 (its records a prefix), then --resume: frames 3-7 get the
    records they get uninterrupted, though they now sit elsewhere in the chunks (keys are
    folded with a frame's number, and the carry is the last record's grasp)."""
    folder = image_folder(tmp_path / "seq", frames(8))
    rc, out, _, err = run(folder)
    assert rc == 0, err
    whole = records(out)
    lines = (recording_dir(out) / "grasps.jsonl").read_text().splitlines(keepends=True)
    (recording_dir(out) / "grasps.jsonl").write_text("".join(lines[:3]))
    rc, _, _, err = run(folder, extra=["--resume"])
    assert rc == 0, err
    resumed = records(out)
    assert json.loads((out / "summary.json").read_text())["frames_this_run"] == 5
    def untimed(recs):
        return [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in recs]
    assert untimed(resumed) == untimed(whole)


@pytest.mark.slow
def test_a_resumed_run_keeps_the_recordings_polarity(run, tmp_path):
    """--object auto fixes a recording's polarity at its first object; frames 3-5, the
    same scene inverted, are then "not an object". Resumed after frame 2, the run takes the
    polarity back from the earlier run's first grasped frame, not from frame 3."""
    shots = frames(6)
    folder = image_folder(tmp_path / "seq", [f if i < 3 else 255 - f for i, f in enumerate(shots)])
    rc, out, _, err = run(folder)
    whole = records(out)
    assert [r["status"] for r in whole] == ["ok"] * 3 + ["failed"] * 3, err
    assert all("not an object" in r["reason"] for r in whole[3:])
    lines = (recording_dir(out) / "grasps.jsonl").read_text().splitlines(keepends=True)
    (recording_dir(out) / "grasps.jsonl").write_text("".join(lines[:3]))
    rc, _, _, err = run(folder, extra=["--resume"])
    assert [(r["status"], r.get("reason", "")[:13]) for r in records(out)] == (
        [(r["status"], r.get("reason", "")[:13]) for r in whole])


@pytest.mark.slow
def test_summary_agrees_with_the_records_after_an_interrupt(run, config, tmp_path, monkeypatch):
    from jaxgrasp import cli

    video = A.write_video(tmp_path / "rec.mp4", frames(12))
    out = tmp_path / "out"
    real = R.JsonlWriter.write
    calls = []

    def interrupt_at_the_sixth(self, record):  # Ctrl-C (Python's own) while frame 5 is written
        calls.append(record["frame"])
        if len(calls) == 6:
            raise KeyboardInterrupt
        real(self, record)

    monkeypatch.setattr(R.JsonlWriter, "write", interrupt_at_the_sixth)
    rc = cli.main(["track", str(video), "--config", config, "--out", str(out), "--chunk", "4", "--bucket", "128",
                   "-q"])
    assert rc == 130
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["frames"] == len(records(out)) == 5
    assert len(R.read_csv(recording_dir(out) / "grasps.csv")) == 5
    monkeypatch.setattr(R.JsonlWriter, "write", real)
    rc, out, _, err = run(video, extra=["--resume"])
    assert rc == 0, err
    assert_outputs_agree(out, 12)
    assert json.loads((out / "summary.json").read_text())["frames_this_run"] == 7


# ====================================================================== output errors
@pytest.mark.slow
def test_a_file_that_cannot_grow_names_its_path_and_keeps_the_records(config, tmp_path):
    """A file-size limit (what a full disk looks like to the writer): exit 4, the message
    names the file, every finished record is whole and the CSV and summary agree with them."""
    video = A.write_video(tmp_path / "rec.mp4", frames(40))
    out = tmp_path / "out"

    argv = [sys.executable, "-m", "jaxgrasp.cli", "track", str(video), "--config", config, "--out", str(out),
            "--chunk", "8", "--bucket", "128", "--no-annotated", "-q"]
    # files of at most 12 KiB; a write past it fails with EFBIG (SIGXFSZ ignored)
    limited = ["bash", "-c", 'ulimit -f 12 && trap "" XFSZ && exec "$@"', "limited", *argv]
    # no persistent compilation cache: its entries would be cut at the limit too (tests/conftest.py sets one)
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    done = subprocess.run(limited, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 4, done.stderr
    assert f"cannot write {out / 'rec' / 'grasps.jsonl'}" in done.stderr and "Traceback" not in done.stderr
    recs = records(out)
    assert 0 < len(recs) < 40 and [r["frame"] for r in recs] == list(range(len(recs)))
    assert (recording_dir(out) / "grasps.jsonl").read_bytes().endswith(b"\n")
    assert len(R.read_csv(recording_dir(out) / "grasps.csv")) == len(recs)
    assert json.loads((out / "summary.json").read_text())["frames"] == len(recs)
    done = subprocess.run(argv + ["--resume"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert [r["frame"] for r in records(out)] == list(range(40))


# ============================================================================ records
def test_frame_seconds_are_each_frames_share():
    gens = np.array([[10, 30, 5], [20, 40, 99]])
    share = frame_seconds(gens, np.array([3, 2]), 2.0)
    assert share.sum() == pytest.approx(2.0)
    assert share[1, 2] == 0.0  # a padded step of the shorter recording
    assert share[0, 1] == pytest.approx(2.0 * 30 / 105) and share[1, 1] == pytest.approx(2.0 * 40 / 105)


def test_the_csv_holds_every_scalar_field_of_a_record():
    from types import SimpleNamespace as NS

    g = NS(indices=[0, 5, 9, 14], points=[[1, 98], [6, 98], [9, 90], [1, 90]], normals=[[0, -1]] * 4,
           objective=-1e20, value=3.0, violations=1, epsilon=0.1, form_closure=True, accessibility_closure=True,
           generations=12, stop_reason=1)
    rec = R.grasp_record(3, g, image_shape=(100, 100), points=40)
    assert rec["feasible"] is False  # a violated constraint: form closure alone is not feasibility
    scalars = {k for k, v in rec.items() if not isinstance(v, (list, tuple, dict))}
    assert scalars <= set(R.CSV_COLUMNS)


def test_the_eta_leaves_out_compile_time(capsys):
    from jaxgrasp.progress import ProgressBar

    bar = ProgressBar(100, tty=False)
    bar.t0 -= 10.0  # 10 s ago, 9 of them compiling
    bar.exclude(9.0)
    bar.update(ok=10)
    line = capsys.readouterr().err.strip().splitlines()[-1]
    rate = float(line.split(" fps")[0].split()[-1])
    eta = float(line.split("ETA")[1].split()[0])
    assert 8.0 < rate < 10.5 and 8 <= eta <= 12  # without the exclusion: 1 fps and 90 s
