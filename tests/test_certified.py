"""Certified tracking (``certified``, ``jaxgrasp track --solver exact|auto``): every frame's
proven optimum, warm-started from the previous frame's, the same as a cold proof of it and
never beaten by the GA."""
from __future__ import annotations

import numpy as np
import pytest
from helpers import TINY_TOML, records

import jaxgrasp as jg
from jaxgrasp import annotate as A
from jaxgrasp import cli
from jaxgrasp.certified import AUTO_MAX_POINTS, exact_frame, solver_for, track_exact
from jaxgrasp.render import render_demo_frames


def test_solver_for():
    assert solver_for("exact", 1024) == "exact" and solver_for("ga", 64) == "ga"
    assert solver_for("auto", AUTO_MAX_POINTS) == "exact" and solver_for("auto", AUTO_MAX_POINTS + 64) == "ga"
    with pytest.raises(ValueError, match="unknown solver"):
        solver_for("bnb", 64)


@pytest.mark.slow
def test_track_exact_is_every_frames_cold_proof():
    suite = jg.synthetic_suite(0, n_sequences=2, frames=3, spacing_mm=3.0)
    frames = suite.sequence_boundaries()
    for config in (jg.GAConfig.paper(), jg.GAConfig(min_separation_mm=4.0)):
        out, certs = track_exact(frames, config)
        for s in range(2):
            for t in range(3):
                b = frames.select((s, t))
                # uncounted as track_exact's own proofs, to reuse their programs (counts: test_exact_warm.py)
                cold, cert = exact_frame(b, config, count=False)
                assert np.asarray(out.grasp.indices[s, t]).tolist() == np.asarray(cold.indices).tolist()
                assert float(out.grasp.objective[s, t]) == float(cold.objective)
                assert int(out.grasp.stop_reason[s, t]) == jg.ga.STOP_PROVEN
                assert certs[s][t].n_quadruples == cert.n_quadruples
                assert (t > 0) == (not np.isnan(certs[s][t].incumbent))  # warm from frame 1 on
        assert np.all(out.valid)


@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_a_cold_and_a_warm_proof_share_one_program(compiles):
    # a cold proof gets the warm proofs' rows (of -1): one compiled program a bucket
    frames = jg.synthetic_suite(0, n_sequences=1, frames=2, spacing_mm=3.0).sequence_boundaries()
    config = jg.GAConfig.paper()
    track_exact(frames.select(slice(0, 1)), config, warm=False)  # cold proofs only
    with compiles() as compiled:
        out, certs = track_exact(frames, config)  # frame 1 warm from frame 0
    assert not np.isnan(certs[0][1].incumbent)
    assert [c for c in compiled if c > 0.5] == []  # (small host-side helpers may compile)


@pytest.mark.slow
def test_track_solver_exact_never_loses_to_the_ga(tmp_path):
    video = A.write_video(tmp_path / "rec.mp4", render_demo_frames(4, size=64, seed=5))
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_TOML)
    common = ["track", str(video), "--config", str(cfg), "--bucket", "128", "-q", "--no-annotated"]
    assert cli.main([*common, "--out", str(tmp_path / "ga")]) == 0
    assert cli.main([*common, "--out", str(tmp_path / "exact"), "--solver", "exact"]) == 0
    assert cli.main([*common, "--out", str(tmp_path / "auto"), "--solver", "auto"]) == 0
    ga, exact, auto = (records(tmp_path / d) for d in ("ga", "exact", "auto"))
    assert [r["solver"] for r in exact] == ["exact"] * 4 and [r["stop_reason"] for r in exact] == ["proven"] * 4
    assert all(r["solver"] == "ga" and r["n_quadruples"] is None for r in ga)
    for g, e in zip(ga, exact):
        assert e["objective"] >= g["objective"], (g["frame"], g["objective"], e["objective"])
        assert e["n_quadruples"] > 0 and e["feasible"]
    assert [r["objective"] for r in auto] == [r["objective"] for r in exact]  # a 128 bucket: proved
