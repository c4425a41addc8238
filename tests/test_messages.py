"""The command's messages say what is true and what the user can do (issue 25, item 4): an
output folder that cannot be made, a frame too large to track, ``--overwrite`` with other
inputs, ``--solver auto`` on boundaries too long to prove, a sweep file's missing masks.
"""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from helpers import image_folder, records  # tests/helpers.py

from jaxgrasp import cli
from jaxgrasp.render import render_demo_frames


def test_an_output_folder_that_cannot_be_made_keeps_no_records(config, tmp_path, capsys):
    folder = image_folder(tmp_path / "seq", render_demo_frames(2, size=64))
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    rc = cli.main(["track", str(folder), "--config", config, "--out", str(blocker / "out"), "-q"])
    err = capsys.readouterr().err
    assert rc == cli.EXIT_OUTPUT, err
    assert "cannot create the output folder" in err and "no record was written" in err, err
    assert "--resume" not in err and "kept" not in err  # there is nothing to continue


@pytest.mark.slow
def test_a_frame_too_large_to_track_says_which_resample_mm_fits(config, tmp_path):
    from jaxgrasp.boundary import MAX_BUCKET
    from jaxgrasp.vision import frame_boundary

    img = np.full((2400, 2400), 220, np.uint8)
    cv2.circle(img, (1200, 1200), 1000, 30, -1)  # about 6300 px of outline: more than the largest bucket
    cv2.imwrite(str(tmp_path / "big.png"), img)
    out = tmp_path / "out"
    argv = ["track", str(tmp_path / "big.png"), "--config", config, "--out", str(out), "--no-annotated", "-q"]
    assert cli.main(argv) == cli.EXIT_FAILED
    (rec,) = records(out)
    reason = rec["reason"]
    assert rec["status"] == "failed" and "max_bucket" not in reason, reason
    assert f"more than the {MAX_BUCKET} a frame may have" in reason, reason
    spacing = float(reason.split("--resample-mm ")[1].split()[0])
    outline = 2 * np.pi * 1000  # mm: at least this spacing puts it in MAX_BUCKET points; the advice rounds up a little
    assert outline / MAX_BUCKET <= spacing < 1.25 * outline / MAX_BUCKET, reason
    fits = frame_boundary(img, index=0, resample_mm=spacing, max_bucket=MAX_BUCKET)  # the advice followed
    assert fits.ok and int(fits.boundary.count) <= MAX_BUCKET, fits.reason


@pytest.mark.slow
def test_overwrite_with_other_inputs_removes_the_earlier_recordings(run, tmp_path):
    a = image_folder(tmp_path / "a", render_demo_frames(2, size=64, seed=1))
    b = image_folder(tmp_path / "b", render_demo_frames(2, size=64, seed=2))
    rc, out, _, err = run(a, extra=["--no-annotated"])
    assert rc == 0, err
    (out / "a" / "notes.txt").write_text("the user's")  # a file that is not the run's stays
    rc, out, _, err = run(b, extra=["--no-annotated", "--overwrite"])
    assert rc == 0, err
    assert sorted(p.name for p in (out / "a").iterdir()) == ["notes.txt"]  # the earlier run's results are gone
    assert "removed the earlier run's results of a" in err and "notes.txt" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert [r["name"] for r in summary["recordings"]] == ["b"] and summary["frames"] == 2
    rc, out, _, err = run(a, extra=["--no-annotated", "--overwrite"])
    assert rc == 0, err
    assert not (out / "b").exists()  # nothing but the run's files: the folder goes too
    assert sorted(p.name for p in out.iterdir()) == ["a", "settings.json", "summary.json"]


@pytest.mark.slow
def test_solver_auto_says_once_when_the_bucket_is_too_large_to_prove(config, tmp_path, capsys):
    frames = []
    for r in (46, 47, 46):  # an outline of about 290 points: padded to 384 with room to grow
        img = np.full((128, 128), 220, np.uint8)
        cv2.circle(img, (64, 64), r, 30, -1)
        frames.append(img)
    folder = image_folder(tmp_path / "cell", frames)
    out = tmp_path / "out"
    rc = cli.main(["track", str(folder), "--config", config, "--out", str(out), "--solver", "auto", "--chunk", "1",
                   "--no-annotated", "-q"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert err.count("--solver auto:") == 1, err  # three chunks, one note
    assert "padded to 384 points, more than the 320" in err and "--bucket 320" in err, err
    assert {r["solver"] for r in records(out)} == {"ga"}
    assert max(r["points"] for r in records(out)) <= 320  # so --bucket 320 holds them: auto proves them


def test_a_missing_masks_path_names_the_sweep_file_and_the_key(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text('[sweep]\ngap = false\n[[shapes]]\nsource = "synthetic"\ncount = 2\n'
                     '[[shapes]]\nsource = "masks"\npath = "nowhere/*.png"\n')
    assert cli.main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert f"{sweep}: [[shapes]] #2 path: no file matches the pattern 'nowhere/*.png'" in err, err
    assert str(tmp_path / "nowhere") in err  # where a relative path was looked for
    assert not (tmp_path / "out").exists()  # refused before anything ran
    sweep.write_text('[[shapes]]\nsource = "masks"\npath = "masks_folder"\n')
    assert cli.main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "-q"]) == 2
    assert f"{sweep}: [[shapes]] #1 path: no such file or folder: 'masks_folder'" in capsys.readouterr().err


def test_overwrite_keeps_folders_that_are_not_a_recordings(tmp_path):
    """Only a recording's folder (its input.json) goes with --overwrite: a sweep or another
    run kept inside DIR keeps its summary."""
    from jaxgrasp.pipeline import TrackOptions
    from jaxgrasp.pipeline.run import prepare_run

    out = tmp_path / "runs"
    for name, files in (("sweep1", ("summary.json", "rows.jsonl")), ("old", ("summary.json", "settings.json")),
                        ("rec", ("input.json", "grasps.jsonl", "summary.json"))):
        (out / name).mkdir(parents=True)
        for f in files:
            (out / name / f).write_text("{}\n")
    prepare_run([], out, TrackOptions(overwrite=True))
    assert sorted(p.name for p in (out / "sweep1").iterdir()) == ["rows.jsonl", "summary.json"]
    assert sorted(p.name for p in (out / "old").iterdir()) == ["settings.json", "summary.json"]
    assert not (out / "rec").exists()
