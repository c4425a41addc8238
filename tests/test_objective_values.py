"""A result's ``objective`` and ``value`` are the configured objective's, everywhere.

With ``GAConfig(objective="epsilon")`` (``--objective epsilon``) every result and record
holds epsilon in ``value`` and, for a feasible grasp, in ``objective`` (issue 25, item 2):
through ``solve``, ``solve_batch``, ``refine_frames``, ``track``, ``exhaustive`` and the
exact solver, the command line's records, CSV and summary, and a sweep's rows and gaps.
With the default (eq. 2) they hold the paper's value, recomputed here from the contacts'
moments.
"""
from __future__ import annotations

import json
import tomllib

import jax
import numpy as np
import pytest

import jaxgrasp as jg
from helpers import TINY_SWEEP, image_folder, recording_dir, records  # tests/helpers.py
from jaxgrasp import results as R
from jaxgrasp.certified import exact_frame
from jaxgrasp.ga.config import OBJECTIVES
from jaxgrasp.objective import OBJECTIVE_VALUES, epsilon_value, objective_value, paper_value
from jaxgrasp.render import render_demo_frames
from jaxgrasp.sweep import run_sweep
from jaxgrasp.sweep.optimum import gap_of
from jaxgrasp.sweep.shapes import load_shapes
from jaxgrasp.sweep.spec import parse_spec
from jaxgrasp.sweep.table import iter_lines

#: A short GA without a robust margin (a GA this short may find no robust grasp); no polish:
#: the finalize computes every field after it, and each polish compiles a program more.
SHORT = dict(max_generations=200, stall_generations=50, polish="none", normal_tolerance_deg=0.0,
             slide_tolerance_mm=0.0)
EPS = jg.GAConfig(objective="epsilon", **SHORT)
PAPER = jg.GAConfig(**SHORT)


@pytest.fixture(scope="module")
def suite():
    """Two short sequences of three frames, about 60 points each (one bucket of 64)."""
    return jg.synthetic_suite(0, n_sequences=2, frames=3, spacing_mm=4.0)


def eq2_value(boundary, indices) -> float:
    """Eq. 2's feasible value recomputed in float64 from the contacts' moments."""
    m = np.asarray(boundary.moments, np.float64)[np.asarray(indices)]
    return float(np.abs(m).sum() / ((m < 0).sum() - (m > 0).sum() + 0.01))


def unbatched(batch, i):
    return jax.tree_util.tree_map(lambda x: x[i], batch)


def assert_holds_epsilon(value, objective, epsilon, feasible):
    """value == epsilon everywhere, objective == epsilon where feasible (to the bit)."""
    value, objective, epsilon, feasible = (np.asarray(a).reshape(-1) for a in (value, objective, epsilon, feasible))
    assert feasible.any(), "no feasible grasp: the test would check nothing"
    np.testing.assert_array_equal(value, epsilon)
    np.testing.assert_array_equal(objective[feasible], epsilon[feasible])
    assert np.all(objective[~feasible] < -1e19)  # an infeasible grasp keeps its penalty


def assert_holds_eq2(boundaries, result, n):
    """value is eq. 2's (and objective too where feasible), recomputed per frame."""
    for i in range(n):
        b, idx = unbatched(boundaries, i), np.asarray(result.indices[i])
        want = eq2_value(b, idx)
        assert float(result.value[i]) == pytest.approx(want, rel=1e-5)
        assert float(result.value[i]) == float(jg.paper_terms(b, idx).value)
        if bool(result.feasible[i]):
            assert float(result.objective[i]) == float(result.value[i])
        # the paper's value is in mm, far from epsilon: the two cannot be confused
        assert float(result.value[i]) != float(result.epsilon[i])


def test_objective_values_are_the_config_list():
    assert tuple(OBJECTIVE_VALUES) == OBJECTIVES
    assert objective_value("paper") is paper_value and objective_value("epsilon") is epsilon_value
    with pytest.raises(ValueError, match="unknown objective 'mm'; choose one of"):
        objective_value("mm")


def test_a_record_writes_epsilon_once():
    """A record keeps epsilon to EPSILON_DECIMALS: with the epsilon objective its objective
    and value are written the same, so that they equal its epsilon; the paper's value keeps
    every digit."""
    eps = np.float32(0.155879974)
    g = jg.SolveResult(indices=np.arange(4), points=np.zeros((4, 2)), normals=np.zeros((4, 2)), objective=eps,
                       value=eps, violations=0, feasible=True, epsilon=eps, robust_margin=eps, form_closure=True,
                       accessibility_closure=True, generations=1, stop_reason=1, refined=False, history=None)
    r = R.grasp_record(0, g, image_shape=(10, 10), objective="epsilon")
    assert r["objective"] == r["value"] == r["epsilon"] == round(float(eps), R.EPSILON_DECIMALS)
    paper = g._replace(objective=np.float32(6543.21), value=np.float32(6543.21))
    r = R.grasp_record(0, paper, image_shape=(10, 10))
    assert r["objective"] == r["value"] == float(np.float32(6543.21))
    infeasible = g._replace(objective=eps - np.float32(1e20), violations=1, feasible=False)
    r = R.grasp_record(0, infeasible, image_shape=(10, 10), objective="epsilon")
    assert r["status"] == "infeasible" and r["objective"] < -1e19 and r["value"] == r["epsilon"]


def test_a_proofs_feasible_objective_is_its_value():
    """The proof computes objective and value apart (1 ulp off on a demo frame with epsilon);
    the host result keeps one number for a feasible optimum, the penalty otherwise."""
    from jaxgrasp.exact.result import result_fields

    out = dict(indices=np.arange(4), objective=np.float32(0.2286929), value=np.float32(0.228693),
               violations=np.int32(0), form_closure=True, epsilon=np.float32(0.228693),
               robust_margin=np.float32(0.2), n_feasible=(1, 0), n_within=(1, 0), n_boxes=1, n_opened_boxes=1,
               n_dense_boxes=0, n_exact_boxes=1, top_indices=np.arange(4)[None], top_fitness=np.float32([0.228693]),
               closing_bound=np.float32(-np.inf), incumbent_best=np.float32(-np.inf), restarts=0)
    assert out["objective"] != out["value"]
    f = result_fields(out, 1, 0.0, True)
    assert f["objective"] == f["value"] == np.float32(0.228693)
    f = result_fields({**out, "violations": np.int32(1), "objective": np.float32(-1e20)}, 1, 0.0, True)
    assert f["objective"] == np.float32(-1e20)


@pytest.mark.slow
def test_solve_solve_batch_and_refine(suite):
    batch = suite.boundaries()
    out = jg.solve_batch(batch, EPS, jax.random.key(1))
    assert_holds_epsilon(out.value, out.objective, out.epsilon, out.feasible)
    one = unbatched(batch, 0)
    assert float(out.epsilon[0]) == pytest.approx(float(jg.epsilon_quality(one, out.indices[0])), rel=1e-5)
    refined = jg.refine_frames(batch, out, EPS, jg.RefineConfig(steps=30))
    assert np.asarray(refined.refined).any(), "no frame refined: refine's fields unchecked"
    assert_holds_epsilon(refined.value, refined.objective, refined.epsilon, refined.feasible)
    paper = jg.solve(one, PAPER, jax.random.key(0))
    assert_holds_eq2(batch, jax.tree_util.tree_map(lambda x: None if x is None else np.asarray(x)[None], paper), 1)


@pytest.mark.slow
def test_track(suite):
    frames = suite.sequence_boundaries()
    # cold frames: one GA a frame (the warm one compiles a second); the finalize is the same
    g = jg.track(frames, EPS, jax.random.key(2), warm=False).grasp
    assert_holds_epsilon(g.value, g.objective, g.epsilon, g.feasible)


@pytest.mark.slow
def test_exhaustive_and_the_exact_solver(suite):
    b = unbatched(suite.boundaries(), 0)
    e = jg.exhaustive(b, "epsilon")  # (the program the sweep's optima run)
    assert e.feasible and e.value == e.epsilon == e.objective == e.top_fitness[0]
    grasp, cert = exact_frame(b, EPS, tile=16)  # the same program
    assert grasp.value == grasp.epsilon == grasp.objective == cert.optimum == e.value
    p = jg.exhaustive(b, "paper", count=False)
    assert p.feasible and p.objective == p.value == pytest.approx(eq2_value(b, p.indices), rel=1e-5)
    assert p.value != p.epsilon


@pytest.mark.slow
def test_command_line_records_csv_and_summary(run, tmp_path):
    from jaxgrasp.vision import frame_boundary

    imgs = render_demo_frames(4, size=64, seed=0)
    folder = image_folder(tmp_path / "seq", imgs)
    rc, out, _, err = run(folder, out="eps", extra=("--objective", "epsilon", "--cold"))
    assert rc == 0, err
    recs = records(out)
    ok = [r for r in recs if r["status"] == "ok"]
    assert ok, "no feasible frame"
    assert all(r["objective"] == r["value"] == r["epsilon"] for r in ok)
    assert all(r["value"] == r["epsilon"] for r in recs)
    rows = R.read_csv(recording_dir(out) / "grasps.csv")
    assert all(float(r["objective"]) == float(r["epsilon"]) for r in rows if r["status"] == "ok")
    summary = json.loads((recording_dir(out) / "summary.json").read_text())
    if len(ok) == len(recs):
        assert summary["objective"] == summary["epsilon"]
    rc, out, _, err = run(folder, out="paper", extra=("--cold",))
    assert rc == 0, err
    for r in records(out):
        if r["status"] != "ok":
            continue
        fb = frame_boundary(imgs[r["frame"]], index=r["frame"])  # the command's default vision
        assert int(fb.boundary.count) == r["points"]
        assert r["objective"] == r["value"] == pytest.approx(eq2_value(fb.boundary, r["indices"]), rel=1e-5)
        assert r["value"] != r["epsilon"]


@pytest.mark.slow
def test_sweep_rows_and_gap_in_the_configured_objective(tmp_path):
    text = (TINY_SWEEP.replace("gap = false", "gap = true").replace("count = 6", "count = 2")
            .replace("seeds = 2", "seeds = 1")
            .replace("[ga]\n", '[ga]\nobjective = "epsilon"\nnormal_tolerance_deg = 0.0\nslide_tolerance_mm = 0.0\n'))
    spec = parse_spec(tomllib.loads(text))
    out = tmp_path / "out"
    run_sweep(spec, out, quiet=True)
    rows = list(iter_lines(out / "rows.jsonl"))
    assert len(rows) == 4 and any(r["feasible"] for r in rows)
    shapes = load_shapes(spec.shapes)
    for r in rows:
        assert r["objective"] == "epsilon"
        assert r["score"] == r["value"] == r["epsilon"]
        if r["feasible"]:
            assert r["penalized"] == r["epsilon"]
        optimum = jg.exhaustive(shapes.boundary(r["shape"]), "epsilon")
        assert r["optimum"] == float(optimum.value) == float(optimum.epsilon)
        assert r["gap"] == gap_of(r["score"], r["feasible"], r["optimum"])
        assert r["gap"] >= -1e-6
