"""A recording's answer is its own (issue 25, item 6): tracked alone or with other
recordings, in any order, its records are the same. ``track``'s ``streams`` give each
sequence the stream it draws from, so a batch does not shift a sequence's numbers."""
from __future__ import annotations

import jax
import numpy as np
import pytest
from helpers import TINY_TOML, image_folder, records

import jaxgrasp as jg
from jaxgrasp.configs import load_config
from jaxgrasp.pipeline import TrackOptions, run_tracking
from jaxgrasp.render import render_demo_frames
from jaxgrasp.vision import resolve_inputs

_SHORT = jg.GAConfig(max_generations=60, stall_generations=20, polish="none")


def _answers(res, s: int) -> tuple:
    g = res.grasp
    return (np.asarray(g.indices)[s].tolist(), np.asarray(g.objective)[s].tolist(),
            np.asarray(g.generations)[s].tolist())


@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_a_sequence_given_stream_0_tracks_as_it_does_alone():
    seqs = jg.synthetic_suite(0).sequence_boundaries().select(slice(0, 3))
    key = jax.random.key(5)
    alone = jg.track(seqs.select(slice(2, 3)), _SHORT, key)
    together = jg.track(seqs, _SHORT, key, streams=[0, 0, 0])
    by_place = jg.track(seqs, _SHORT, key)
    assert _answers(together, 2) == _answers(alone, 0)
    # by place (the default), the third sequence draws stream 2: not what it draws alone
    assert _answers(by_place, 2) != _answers(alone, 0)
    assert _answers(by_place, 0) == _answers(together, 0)  # stream 0 either way


@pytest.mark.parametrize("streams", [[0, 0], [0, -1, 0], [0.0, 0.0, 0.0]])
def test_streams_of_the_wrong_shape_or_kind_are_refused(streams):
    seqs = jg.synthetic_suite(0).sequence_boundaries().select(slice(0, 3))
    with pytest.raises(ValueError, match="streams must be 3 integers"):
        jg.track(seqs, _SHORT, jax.random.key(0), streams=streams)


def _without_timings(recs: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in recs]


def _tiny_runner(tmp_path):
    """``run(inputs, out)``: run_tracking of the tiny GA, chunks of 4, no annotation ->
    the summary (DIR ``tmp_path / out``)."""
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    cfg = load_config(str(tmp_path / "tiny.toml"))

    def run(inputs, out):
        opts = TrackOptions(config=cfg.ga, tracking=cfg.track, config_source=cfg.source, chunk=4, quiet=True,
                            progress=False, annotate=False)
        return run_tracking(resolve_inputs([str(p) for p in inputs]), tmp_path / out, opts)
    return run


@pytest.mark.slow
def test_a_recording_alone_and_with_others_writes_the_same_records(tmp_path):
    a = image_folder(tmp_path / "a", render_demo_frames(5, size=64, seed=1))
    b = image_folder(tmp_path / "b", render_demo_frames(4, size=72, seed=2))
    run = _tiny_runner(tmp_path)

    run([a], "alone_a")
    run([b], "alone_b")
    run([b, a], "together")  # a second in the batch, b the first
    alone_a, alone_b = records(tmp_path / "alone_a"), records(tmp_path / "alone_b")
    assert len(alone_a) == 5 and len(alone_b) == 4
    assert _without_timings(records(tmp_path / "together" / "a")) == _without_timings(alone_a)
    assert _without_timings(records(tmp_path / "together" / "b")) == _without_timings(alone_b)


@pytest.mark.slow
def test_recordings_of_different_buckets_each_run_on_their_own(tmp_path):
    # a small object is not padded to a large one's bucket (issue 26, item 4): each
    # recording keeps the bucket it gets alone, so its records are those it gets alone
    small = image_folder(tmp_path / "small", render_demo_frames(4, size=64, seed=1))
    large = image_folder(tmp_path / "large", render_demo_frames(4, size=200, seed=2))
    run = _tiny_runner(tmp_path)

    alone_small, alone_large = run([small], "alone_small"), run([large], "alone_large")
    together = run([large, small], "together")
    assert alone_small["bucket"] < alone_large["bucket"]
    assert together["buckets"] == [alone_large["bucket"], alone_small["bucket"]]
    assert together["bucket"] == alone_large["bucket"]
    # one GA program for each bucket
    assert sorted(together["compile_seconds_by_program"]) == sorted(
        f"ga bucket {b}" for b in (alone_small["bucket"], alone_large["bucket"]))
    assert together["padded_slots"] == 0
    for name, alone in (("small", "alone_small"), ("large", "alone_large")):
        assert _without_timings(records(tmp_path / "together" / name)) == _without_timings(records(tmp_path / alone))
