"""Continuous refinement with optax: never worse, feasible, jit- and vmap-safe."""
from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import render, vision
from jaxgrasp.refine import RefineConfig, contacts_at, refine


@pytest.fixture(scope="module")
def camera_frames():
    """Boundaries of the demo's camera frames, through the sub-pixel model."""
    fbs = vision.boundaries_from_frames(render.render_demo_frames(12))
    return jg.pad_boundaries([fb.boundary for fb in fbs])


@pytest.mark.slow
@pytest.mark.parametrize("config", [jg.GAConfig(), jg.GAConfig.paper(), jg.GAConfig(objective="epsilon")],
                         ids=["default", "paper", "epsilon"])
def test_refinement_is_never_worse_and_stays_feasible(camera_frames, config):
    r = jg.solve_batch(camera_frames, config.replace(stall_generations=100), jax.random.key(0))
    out = jg.refine_frames(camera_frames, r, config)
    feasible = np.asarray(r.violations) == 0
    assert feasible.any()
    maximised = "epsilon" if config.objective == "epsilon" else "value"
    before, after = np.asarray(getattr(r, maximised)), np.asarray(getattr(out, maximised))
    assert np.all(after[feasible] >= before[feasible])
    assert np.all(np.asarray(out.violations)[feasible] == 0)
    refined = np.asarray(out.refined)
    assert not refined[~feasible].any()  # nothing feasible to start from: left alone
    for name in ("indices", "points", "value", "objective", "epsilon"):  # the rest: bit for bit
        np.testing.assert_array_equal(np.asarray(getattr(out, name))[~refined], np.asarray(getattr(r, name))[~refined])
    if config.robust:
        assert np.all(np.asarray(out.robust_margin)[refined] > 0)


@pytest.mark.slow
def test_refinement_finds_what_the_paper_ga_leaves(camera_frames):
    """The paper's GA (no polish) stops short of the best grasp now and then; the contacts'
    continuous moves then gain."""
    cfg = jg.GAConfig.paper()
    r = jg.solve_batch(camera_frames, cfg, jax.random.key(1))
    out = jg.refine_frames(camera_frames, r, cfg)
    refined = np.asarray(out.refined)
    assert refined.any()
    assert np.all(np.asarray(out.value)[refined] > np.asarray(r.value)[refined])


def test_contacts_at_points_interpolate_the_polyline():
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    b = jg.Boundary.from_points(np.c_[20 * np.cos(t), 20 * np.sin(t)], normals=-np.c_[np.cos(t), np.sin(t)])
    con = contacts_at(b, jax.numpy.array([0.0, 0.5, 10.25, 63.5]))
    p = np.asarray(b.points)
    np.testing.assert_allclose([con.px[1], con.py[1]], (p[0] + p[1]) / 2, atol=1e-5)
    np.testing.assert_allclose([con.px[3], con.py[3]], (p[63] + p[0]) / 2, atol=1e-5)  # wraps
    assert [int(i) for i in con.index] == [0, 1, 10, 0]
    a = np.hypot(np.asarray(con.ax), np.asarray(con.ay))
    np.testing.assert_allclose(a, 1.0, rtol=1e-6)
    with pytest.raises(ValueError, match="steps"):
        RefineConfig(steps=0)


@pytest.mark.slow
def test_track_refines_every_frame_when_asked(camera_frames):
    seq = jax.tree_util.tree_map(lambda x: x[None, :6], camera_frames)
    cfg = jg.GAConfig.paper()
    tr = jg.track(seq, cfg, jax.random.key(0), refine=RefineConfig(steps=40))
    assert np.asarray(tr.grasp.refined).shape == (1, 6)
    plain = jg.track(seq, cfg, jax.random.key(0))
    assert not np.asarray(plain.grasp.refined).any()
    f0 = refine(jax.tree_util.tree_map(lambda x: x[0, 0], seq), plain.grasp.indices[0, 0], cfg.params(),
                cfg.structure(), RefineConfig(steps=40))
    # the same refinement inside track's program (fused differently: float32 rounding apart)
    assert float(tr.grasp.value[0, 0]) == pytest.approx(float(np.where(f0.improved, f0.value,
                                                                       plain.grasp.value[0, 0])), rel=1e-6)
