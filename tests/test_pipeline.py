"""Tests of a tracking run's steps (jaxgrasp.pipeline) on tiny synthetic recordings made here.

The runs use the tiny GA of tests/test_cli.py (``--chunk 4``, bucket 128) and are marked
slow; the steps before tracking (read, segment, the warm-frame policy) are quick.
"""
from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from jaxgrasp import pipeline as P
from jaxgrasp import results as R
from jaxgrasp.boundary import bucket_for
from jaxgrasp.configs import load_config
from jaxgrasp.ga.config import GAConfig
from jaxgrasp.regrasp import TrackConfig
from jaxgrasp.render import render_demo_frames
from jaxgrasp.vision import SegmentParams, resolve_inputs

from helpers import image_folder, recording_dir, records  # tests/helpers.py

SIZE = 64


def options(config, **kw) -> P.TrackOptions:
    loaded = load_config(config)
    return P.TrackOptions(config=loaded.ga, tracking=loaded.track, config_source=loaded.source, chunk=4, bucket=128,
                          quiet=True, **kw)


# ================================================================= the warm-frame policy
@pytest.mark.slow
def test_the_cli_uses_the_one_warm_frame_policy(tmp_path):
    """``jaxgrasp track`` runs its warm frames with ``TrackConfig``'s policy (what ``track``
    uses), with what the config's ``[track]`` table sets kept."""
    loaded = load_config("realtime")
    warm = loaded.track.warm_config(loaded.ga)
    assert (warm.stall_generations, warm.max_generations, warm.polish) == (50, 400, "single")
    default = load_config("default")
    assert default.track == TrackConfig()
    assert default.track.warm_config(default.ga) == TrackConfig().warm_config(GAConfig())
    frames = render_demo_frames(4, size=SIZE)
    out = tmp_path / "run"
    P.run_tracking(resolve_inputs([str(image_folder(tmp_path / "seq", list(frames)))]), out,
                   P.TrackOptions(config=default.ga.replace(stall_generations=30), annotate=False, quiet=True))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["warm_ga"]["stall_generations"] == 3  # a tenth of 30
    assert summary["config"]["warm_ga"]["polish"] == "pairs"  # for the default's triples
    assert [r["warm"] for r in records(out)] == [False, True, True, True]


# ============================================================ the read and segment steps
def test_read_chunk_segments_frames_and_records_why_they_failed(config, tmp_path):
    imgs = list(render_demo_frames(6, size=SIZE))
    imgs[2] = cv2.resize(imgs[2], (80, 72))
    imgs[4] = np.full_like(imgs[4], 200)
    folder = image_folder(tmp_path / "seq", imgs)
    (folder / "t003.png").write_bytes(b"garbage")
    opts = options(config)
    (recording,) = resolve_inputs([str(folder)])
    run = P.RecordingRun(recording, tmp_path / "out", opts)
    first = run.read_chunk(4, SegmentParams())
    assert [(c.kind, c.number) for c in first] == [("ok", 0), ("ok", 1), ("failed", 2), ("failed", 3)]
    assert first[2].reason.startswith("frame size differs: 80x72") and "64x64" in first[2].reason
    assert first[3].reason.startswith("unreadable image") and first[3].frame.source == "t003.png"
    assert first[0].boundary.ok and first[0].boundary.index == 0 and first[0].seconds > 0
    rest = run.read_chunk(4, SegmentParams())
    assert [(c.kind, c.number) for c in rest] == [("failed", 4), ("ok", 5)] and run.done
    assert rest[0].reason.startswith("no object")
    run.jsonl.close()


def test_resumed_run_passes_over_finished_frames(config, tmp_path):
    folder = image_folder(tmp_path / "seq", render_demo_frames(5, size=SIZE))
    out = tmp_path / "out"
    with R.JsonlWriter(out / "grasps.jsonl") as w:
        for n in (0, 1):
            w.write(R.failed_record(n, "no object: made up"))
    (recording,) = resolve_inputs([str(folder)])
    with pytest.warns(P.PipelineWarning, match="no input.json"):  # records of a run before input.json
        run = P.RecordingRun(recording, out, options(config, resume=True, annotate=False))
    assert run.finished == {0, 1} and run.records_before == 2
    chunk = run.read_chunk(2, SegmentParams())
    # finished frames do not count against the chunk's new frames
    assert [(c.kind, c.number) for c in chunk] == [("skip", 0), ("skip", 1), ("ok", 2), ("ok", 3)]
    run.jsonl.close()


# ======================================================================== whole runs
@pytest.mark.slow
def test_records_are_appended_as_frames_finish(config, tmp_path):
    folder = image_folder(tmp_path / "seq", render_demo_frames(5, size=SIZE))
    out = tmp_path / "out"
    seen = []

    def check(rec, fb):
        # every finished frame is on disk before the next one is written
        seen.append(len((recording_dir(out) / "grasps.jsonl").read_text().splitlines()))

    P.run_tracking(resolve_inputs([str(folder)]), out, options(config), on_record=check)
    assert seen == [1, 2, 3, 4, 5]


@pytest.mark.slow
def test_interrupted_run_keeps_finished_frames(config, tmp_path):
    folder = image_folder(tmp_path / "seq", render_demo_frames(8, size=SIZE))
    out = tmp_path / "out"
    opts = options(config)

    def stop(rec, fb):
        if rec["frame"] == 3:
            raise KeyboardInterrupt  # Ctrl-C while frame 3 is being written

    with pytest.raises(KeyboardInterrupt):
        P.run_tracking(resolve_inputs([str(folder)]), out, opts, on_record=stop)
    assert [r["frame"] for r in records(out)] == [0, 1, 2, 3]
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True and s["frames"] == 4
    assert len(R.read_csv(recording_dir(out) / "grasps.csv")) == 4
    # --resume finishes the job
    opts.resume = True
    P.run_tracking(resolve_inputs([str(folder)]), out, opts)
    assert [r["frame"] for r in records(out)] == list(range(8))


@pytest.mark.slow
def test_summary_records_the_policy_used(config, tmp_path):
    folder = image_folder(tmp_path / "seq", render_demo_frames(4, size=SIZE))
    s = P.run_tracking(resolve_inputs([str(folder)]), tmp_path / "out", options(config))
    # the [track] table as configured (None: derived from the cold GA), and the warm GA it gave
    assert s["config"]["track"]["warm_stall_generations"] == 20 and s["config"]["track"]["warm_polish"] is None
    assert s["config"]["warm_ga"]["stall_generations"] == 20 and s["config"]["ga"]["stall_generations"] == 50
    assert s["config"]["warm_ga"]["polish"] == "none"
    # compile time apart from the frames', and by program: the GA's of the run's one bucket
    assert list(s["compile_seconds_by_program"]) == [f"ga bucket {s['bucket']}"]
    assert sum(s["compile_seconds_by_program"].values()) == pytest.approx(s["compile_seconds"])


def test_the_room_to_grow_stays_within_what_the_proof_takes(config):
    # a four-finger --solver exact run on a boundary the proof can take gets a bucket it
    # can take: the 25% room to grow stops at 1024 points (it gave 1088-1280 before, refused)
    for solver, need, first, grown in (("exact", 900, 1024, 1024), ("exact", 700, 896, 1024),
                                       ("ga", 900, 1152, 1472), ("exact", 1030, 1344, 1344)):
        tracker = P.ChunkTracker(1, 4, options(config, solver=solver), TrackConfig(), SegmentParams())
        tracker._fit_bucket(0, need)
        assert tracker.buckets[0] == first, (solver, need)
        tracker._fit_bucket(0, first + 1 if first < 1024 else need)
        assert tracker.buckets[0] == grown if first < 1024 else first, (solver, need)


def test_a_summary_written_during_a_compile_counts_its_seconds(config):
    # a signal may end the run while a compile is under way: its seconds so far are the
    # summary's, and an interrupted compile is booked too
    import time

    tracker = P.ChunkTracker(1, 4, options(config), TrackConfig(), SegmentParams())
    with tracker.compile_timer("ga bucket 128"):
        time.sleep(0.2)
        during = tracker.stats()
    assert during["compile_seconds"] >= 0.2
    assert during["compile_seconds_by_program"]["ga bucket 128"] == during["compile_seconds"]
    with pytest.raises(KeyboardInterrupt), tracker.compile_timer("exact bucket 128"):
        raise KeyboardInterrupt
    after = tracker.stats()
    assert set(after["compile_seconds_by_program"]) == {"ga bucket 128", "exact bucket 128"}
    assert after["compile_seconds"] == pytest.approx(sum(after["compile_seconds_by_program"].values()))
    assert after["compile_seconds"] >= during["compile_seconds"]


def test_a_growing_object_is_padded_for_its_growth(config):
    # a bucket chosen for a boundary growing half a point a frame holds what it grows to by
    # the recording's end (no compile mid-stream), or over AHEAD_FRAMES for a camera (at
    # most 4x its points); a still one gets the 25% room it always got
    from jaxgrasp.pipeline import ahead

    for rate, left, bucket in ((0.5, 352, 320), (0.5, None, bucket_for(min(127 + 0.5 * ahead.AHEAD_FRAMES, 127 * ahead.AHEAD_MAX_GROWTH))),
                               (0.0, 352, 192), (0.5, 8, 192)):
        tracker = P.ChunkTracker(1, 32, dataclasses.replace(options(config), bucket=None), TrackConfig(), SegmentParams())
        tracker._fit_bucket(0, 127, rate, left)
        assert tracker.buckets[0] == bucket, (rate, left)
    tracker = P.ChunkTracker(1, 32, dataclasses.replace(options(config), bucket=None), TrackConfig(), SegmentParams())
    tracker._fit_bucket(0, 50, 30.0, 5000)  # entering the frame: padded to 4x its points, not to MAX_BUCKET
    assert tracker.buckets[0] == bucket_for(50 * ahead.AHEAD_MAX_GROWTH)
    tracker._fit_bucket(0, 260, 0.5, 400)  # outgrowing a bucket with nothing compiled ahead: padded again
    assert tracker.buckets[0] == bucket_for(260 + 0.5 * 400)


def test_padding_for_growth_keeps_the_solver_and_the_proofs_limit(config):
    # --solver auto: the growth's padding does not take a provable bucket past the limit
    # (the frames would move from the proof to the GA); four-finger --solver exact: the
    # bucket compiled ahead is one the proof takes
    from jaxgrasp.certified import solver_for

    auto = P.ChunkTracker(1, 32, dataclasses.replace(options(config, solver="auto"), bucket=None), TrackConfig(),
                          SegmentParams())
    auto._fit_bucket(0, 150, 0.2, 1000)  # 350 points by its end: a 384-point bucket is the GA's
    assert auto.buckets[0] == 320 and solver_for("auto", 320) == "exact"
    exact = P.ChunkTracker(1, 32, dataclasses.replace(options(config, solver="exact"), bucket=None), TrackConfig(),
                           SegmentParams())
    assert exact._ahead_target(896, [850], [1.0], [1000]) == 1024


@pytest.mark.slow
def test_a_growing_object_is_padded_ahead_or_finds_its_next_bucket_compiled_ahead(config, tmp_path, monkeypatch):
    # the boundary grows from 105 to 256 points over 16 frames: its first chunk's growth pads
    # it to a bucket that holds it to the last frame (one program, nothing compiled ahead);
    # without that padding, a chunk nearing the bucket of 192 has the 256-point program
    # compiled in the background, and the chunk that outgrows 192 runs on it; neither
    # changes a record
    import jaxgrasp.pipeline.tracker as tracker_module
    from jaxgrasp.render import render_growing_frames

    folder = image_folder(tmp_path / "seq", render_growing_frames(16, size=128, scale=(0.55, 1.25)))
    opts = lambda: dataclasses.replace(options(config), bucket=None, annotate=False)  # noqa: E731
    padded = P.run_tracking(resolve_inputs([str(folder)]), tmp_path / "padded", opts())
    assert len(padded["buckets"]) == 1 and padded["buckets"][0] >= 256
    assert list(padded["compile_seconds_by_program"]) == [f"ga bucket {padded['buckets'][0]}"]
    assert padded["programs_from_ahead"] == [] and padded["compiled_ahead_seconds"] == {}
    monkeypatch.setattr(tracker_module, "growth_horizon", lambda *args: 0)  # no padding for growth
    s = P.run_tracking(resolve_inputs([str(folder)]), tmp_path / "ahead", opts())
    assert s["buckets"] == [256]
    assert s["programs_from_ahead"] == ["ga bucket 256"]
    assert "ga bucket 256" in s["compiled_ahead_seconds"]

    def untimed(out):
        return [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in records(out)]
    assert untimed(tmp_path / "ahead") == untimed(tmp_path / "padded")
