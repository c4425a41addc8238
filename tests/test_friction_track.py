"""Frictional grasps frame by frame (jaxgrasp.friction.track) and ``jaxgrasp track --fingers K
--friction MU``: the records, the CSV, the annotation, resume and the refusals."""
from __future__ import annotations

import itertools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import annotate as A
from jaxgrasp import cli
from jaxgrasp import results as R
from jaxgrasp.friction.ga import FrictionGAConfig
from jaxgrasp.friction.track import grasp_stack, plan_frame, track_friction
from jaxgrasp.render import render_demo_frames
from jaxgrasp.summary import SummaryAccumulator

from helpers import image_folder, recording_dir, records  # tests/helpers.py

TWO = jg.GraspProblem(fingers=2, friction=0.5)


def shapes(n=3):
    return [jg.Boundary.from_points(p) for p in jg.synthetic_suite(0).shapes()[:n]]


@pytest.mark.slow  # (the frictional tracking proof compiles: ~2.8 s of CPU in the dev loop)
def test_exact_track_is_each_frames_optimum_with_matched_travel():
    seq = shapes()
    out = track_friction(seq, TWO, jax.random.key(0), solver="exact")
    prev = None
    for b, g, travel in zip(seq, out.grasps, out.travel_mm):
        best = jg.friction_optimum(b, TWO)
        assert g.indices.tolist() == np.asarray(best.indices).tolist() and g.epsilon == float(best.epsilon)
        assert g.feasible and g.form_closure and g.generations == 0 and g.accessibility_closure is None
        np.testing.assert_array_equal(g.points, np.asarray(b.points)[g.indices])
        if prev is None:
            assert travel is None
        else:  # the oracle: every assignment of the fingers, the least total distance
            brute = min(sum(np.linalg.norm(g.points[i] - prev.points[j]) for i, j in enumerate(p))
                        for p in itertools.permutations(range(2)))
            assert travel == pytest.approx(brute, rel=1e-6)
        prev = g


@pytest.mark.slow  # (5 s: the frictional GA compiles)
def test_a_frame_without_contacts_keeps_the_grasp_before_it():
    seq = shapes()
    seq[1] = seq[1]._replace(graspable=np.arange(seq[1].points.shape[0]) < 1)  # one graspable point: no grasp
    out = track_friction(seq, TWO, jax.random.key(0), solver="exact")
    assert [g.indices.min() >= 0 for g in out.grasps] == [True, False, True]
    assert out.travel_mm[1] is None and out.travel_mm[2] == pytest.approx(
        min(sum(np.linalg.norm(out.grasps[2].points[i] - out.grasps[0].points[j]) for i, j in enumerate(p))
            for p in itertools.permutations(range(2))), rel=1e-6)  # from frame 0's grasp
    ga = track_friction(seq, TWO, jax.random.key(0))
    assert ga.warm == [False, True, True] and ga.travel_mm[1] is None  # frame 2 from frame 0's grasp, mapped


@pytest.mark.slow  # (4 s: a GA program of its own)
def test_a_warm_start_is_never_lost():
    """A GA too short to find the optimum alone returns it when started from it."""
    tiny = FrictionGAConfig(generation_size=4, max_generations=1, stall_generations=1, polish_sweeps=1,
                            completion_sweeps=0, polish_starts=0, islands=1)
    missed = 0
    for i, b in enumerate(shapes(4)):
        best = jg.friction_optimum(b, TWO)
        cold, _ = plan_frame(b, TWO, jax.random.key(i), config=tiny)
        warm, _ = plan_frame(b, TWO, jax.random.key(i), config=tiny, warm_start=np.asarray(best.indices))
        assert warm.epsilon == float(best.epsilon) and warm.indices.tolist() == np.asarray(best.indices).tolist()
        missed += cold.epsilon < float(best.epsilon)
    assert missed > 0  # (else this GA is not short enough to show anything)


def test_warm_start_is_checked():
    b = shapes(1)[0]
    with pytest.raises(ValueError, match="warm_start must be 2 integer point indices"):
        jg.friction_ga(b, TWO, jax.random.key(0), warm_start=[0, int(b.count)])


def test_too_few_graspable_points_is_an_infeasible_frame_without_contacts():
    b = shapes(1)[0]
    b = b._replace(graspable=np.arange(b.points.shape[0]) < 1)
    g, seconds = plan_frame(b, TWO, jax.random.key(0), solver="exact")
    assert not g.feasible and g.indices.tolist() == [-1, -1] and seconds == 0.0
    rec = R.grasp_record(0, g, image_shape=(100, 100), points=int(b.count), graspable=1, friction=0.5)
    assert rec["status"] == "infeasible" and rec["contacts_px"] is None and rec["indices"] is None
    assert rec["reason"].startswith("too few graspable points: 1") and rec["reason"].endswith("(a grasp needs 2)")


def test_problem_is_checked():
    with pytest.raises(ValueError, match="solves 2, 3 or 4 frictional fingers, not 4 with friction 0"):
        plan_frame(shapes(1)[0], jg.GraspProblem(), jax.random.key(0))
    with pytest.raises(ValueError, match="unknown solver"):
        plan_frame(shapes(1)[0], TWO, jax.random.key(0), solver="best")


def test_two_finger_record_csv_and_summary():
    b = shapes(1)[0]
    g, _ = plan_frame(b, TWO, jax.random.key(0), solver="exact")
    stacked = grasp_stack([[g, None]], 2)
    assert stacked.indices.shape == (1, 2, 2) and stacked.accessibility_closure is None
    one = jax.tree_util.tree_map(lambda x: x[0, 0], stacked)
    rec = R.grasp_record(3, one, image_shape=(400, 400), solver="exact", objective="epsilon", friction=0.5)
    assert rec["status"] == "ok" and len(rec["contacts_px"]) == 2 and rec["fingers"] == 2 and rec["friction"] == 0.5
    assert rec["accessibility_closure"] is None and rec["value"] == rec["epsilon"] > 0
    assert tuple(rec)[: len(R.RECORD_KEYS)] == R.RECORD_KEYS and set(R.EXTRA_KEYS) <= set(rec)
    row = R._csv_row(rec)
    assert row["x2"] != "" and row["x3"] == row["y4_mm"] == row["nx4"] == "" and row["fingers"] == 2
    acc = SummaryAccumulator()
    acc.add(rec)
    s = acc.summary()
    assert s["form_closure"] == 1 and s["accessibility_closure"] is None and s["accessibility_disagrees"] is None


def test_annotation_draws_the_friction_cones():
    rec = R.failed_record(0, "no object: x")
    rec.update(status="ok", contacts_px=[[20.0, 32.0], [44.0, 32.0]], normals=[[1.0, 0.0], [-1.0, 0.0]],
               form_closure=True, feasible=True, objective=0.3, epsilon=0.3, fingers=2)
    gray = np.full((64, 64), 255, np.uint8)
    with_cones = A.annotate_frame(gray, dict(rec, friction=0.5), scale=4, arrow_px=10)
    without = A.annotate_frame(gray, dict(rec, friction=0.0), scale=4, arrow_px=10)
    drawn = np.any(with_cones != without, -1)[: 64 * 4]
    assert drawn.sum() > 40
    rows, _ = np.nonzero(drawn)
    assert rows.min() < 32 * 4 - 8 and rows.max() > 32 * 4 + 8  # the edges open up and down from the normals
    assert np.array_equal(A.annotate_frame(gray, rec, scale=4, arrow_px=10), without)  # no friction key: none


# ============================================================================= the command
def test_refused_combinations_say_why(run, tmp_path):
    folder = image_folder(tmp_path / "seq", render_demo_frames(1, size=64))
    rc, _, _, err = run(folder, extra=("--fingers", "2"))
    assert rc == 2 and "--fingers 2 --friction 0" in err and "give friction > 0" in err
    rc, _, _, err = run(folder, extra=("--fingers", "3", "--friction", "0.3", "--refine", "--objective", "paper"))
    assert rc == 2 and "--objective paper, --refine: not with --fingers 3" in err and "eq. 2" in err
    rc, _, _, err = run(folder, extra=("--fingers", "5", "--friction", "0.3"))
    assert rc == 2 and "--fingers" in err
    rc, _, _, err = run(folder, extra=("--hold", "0.1"))
    assert rc == 2 and "--hold keeps a frictional grasp" in err
    rc, _, _, err = run(folder, extra=("--fingers", "2", "--friction", "0.3", "--hold", "1"))
    assert rc == 2 and "--hold must be a fraction in [0, 1)" in err
    for problem in (("--fingers", "4", "--friction", "0.3"), ()):  # (a traceback from the proof before)
        rc, _, _, err = run(folder, extra=(*problem, "--solver", "exact", "--bucket", "1088"))
        assert rc == 2 and "--solver exact proves four fingers on buckets of up to 1024 points" in err


@pytest.mark.slow
def test_two_fingers_with_friction_end_to_end_and_resumed(run, tmp_path):
    imgs = render_demo_frames(8, size=64)
    whole_in = image_folder(tmp_path / "whole", imgs)
    rc, out, _, err = run(whole_in, out="whole_out", extra=("--fingers", "2", "--friction", "0.5"))
    assert rc == 0, err
    whole = records(out)
    assert [r["status"] for r in whole] == ["ok"] * 8
    assert all(r["fingers"] == 2 and r["friction"] == 0.5 and len(r["contacts_px"]) == 2 for r in whole)
    assert all(r["accessibility_closure"] is None and r["solver"] == "ga" for r in whole)
    assert whole[0]["warm"] is False and all(r["warm"] for r in whole[1:])
    assert whole[0]["travel_mm"] is None and all(r["travel_mm"] >= 0 for r in whole[1:])
    csv = R.read_csv(recording_dir(out) / "grasps.csv")
    assert len(csv) == 8 and csv[0]["x2"] != "" and csv[0]["x3"] == "" and csv[0]["fingers"] == "2"
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["problem"]["fingers"] == 2 and s["config"]["problem"]["objective"] == "epsilon"
    assert list(s["compile_seconds_by_program"]) == ["friction ga bucket 128"]
    assert all(r["held"] is False for r in whole) and s["held"] == 0
    # the same recording tracked in two runs, the second resumed: the same records
    part = image_folder(tmp_path / "part", imgs[:4])
    rc, out2, _, err = run(part, out="part_out", extra=("--fingers", "2", "--friction", "0.5"))
    assert rc == 0, err
    image_folder(part, imgs[4:], start=4)
    rc, out2, _, err = run(part, out="part_out", extra=("--fingers", "2", "--friction", "0.5", "--resume"))
    assert rc == 0, err
    resumed = records(out2)
    drop = ("seconds", "seconds_vision", "seconds_ga", "source")
    assert [{k: v for k, v in r.items() if k not in drop} for r in resumed] == \
        [{k: v for k, v in r.items() if k not in drop} for r in whole]
    # another problem is not resumed into these records
    rc, _, _, err = run(part, out="part_out", extra=("--fingers", "3", "--friction", "0.5", "--resume"))
    assert rc == 2 and "problem.fingers (--fingers) 2 then, 3 now" in err


@pytest.mark.slow
def test_three_fingers_proven_frame_by_frame(run, tmp_path):
    folder = image_folder(tmp_path / "seq", render_demo_frames(4, size=64))
    rc, out, _, err = run(folder, extra=("--fingers", "3", "--friction", "0.3", "--solver", "exact"))
    assert rc == 0, err
    recs = records(out)
    assert all(r["solver"] == "exact" and len(r["indices"]) == 3 and r["generations"] == 0 for r in recs)
    assert all(r["stop_reason"] == "proven" for r in recs)
    assert all(r["n_quadruples"] == math.comb(r["points"], 3) and r["incumbent"] is None for r in recs)


@pytest.mark.slow  # (a four-finger proof compiles: ~5 s; the GA's k = 4 program, ~27 s, is
# test_friction_solvers.py's, and its path through the command is k = 2's above)
def test_four_fingers_with_friction_proven_by_auto(run, tmp_path):
    """--fingers 4 --friction --solver auto: the 128-point bucket is proved, every frame
    with four contacts, each proven (the frame's optimum)."""
    folder = image_folder(tmp_path / "seq", render_demo_frames(3, size=64))
    rc, out, _, err = run(folder, extra=("--fingers", "4", "--friction", "0.3", "--solver", "auto",
                                         "--normal-tolerance", "0", "--slide-tolerance-mm", "0"))
    assert rc == 0, err
    recs = records(out)
    assert all(r["fingers"] == 4 and len(r["contacts_px"]) == 4 and r["status"] == "ok" for r in recs)
    assert all(r["solver"] == "exact" and r["stop_reason"] == "proven" for r in recs)
    assert all(r["n_quadruples"] == math.comb(r["points"], 4) for r in recs)
    csv = R.read_csv(recording_dir(out) / "grasps.csv")
    assert csv[0]["x4"] != "" and csv[0]["fingers"] == "4"


def test_auto_proves_every_two_finger_bucket_and_small_three_finger_ones():
    from jaxgrasp.certified import solver_for
    from jaxgrasp.pipeline import TrackOptions

    two, three, four = (TrackOptions(problem=jg.GraspProblem(fingers=k, friction=0.5)) for k in (2, 3, 4))
    solvers = [[solver_for("auto", b, o.auto_max_points) for b in (320, 384, 4096)]
               for o in (two, three, four, TrackOptions())]
    assert solvers == [["exact"] * 3, ["exact", "ga", "ga"], ["exact", "ga", "ga"], ["exact", "ga", "ga"]]


@pytest.mark.slow
def test_frames_without_a_robust_grasp_are_infeasible_without_contacts(run, tmp_path):
    """Friction too low for a grasp that survives the tolerances: the proof finds none, and
    the records, the summary and the annotation say so (no travel, no warm start)."""
    folder = image_folder(tmp_path / "seq", render_demo_frames(4, size=64))
    rc, out, _, err = run(folder, extra=("--fingers", "2", "--friction", "0.05", "--solver", "exact",
                                         "--normal-tolerance", "3", "--slide-tolerance-mm", "0.5"))
    assert rc == cli.EXIT_FAILED, err
    recs = records(out)
    assert [r["status"] for r in recs] == ["infeasible"] * 4
    assert all(r["contacts_px"] is None and r["travel_mm"] is None and r["warm"] is False for r in recs)
    assert recs[0]["reason"] == "no grasp in robust force closure with friction 0.05: none exists on this boundary " \
                                "(proven)"
    s = json.loads((out / "summary.json").read_text())
    assert s["infeasible"] == 4 and s["config"]["problem"]["normal_tolerance_deg"] == 3.0
    assert "friction_ga" in s["config"] and "ga" not in s["config"]
    png = A.annotate_frame(np.full((64, 64), 255, np.uint8), recs[0])
    assert png.shape == A.annotated_shape((64, 64))
    # the tolerance is what rules the grasps out: in exact force closure every frame has one
    rc, out, _, err = run(folder, out="exact_out", extra=("--fingers", "2", "--friction", "0.05", "--solver", "exact"))
    assert rc == 0, err
    assert [r["status"] for r in records(out)] == ["ok"] * 4


@pytest.mark.slow
def test_recordings_of_two_buckets_and_lengths_give_their_records_alone(config, tmp_path, capsys):
    """Two recordings tracked together (each on its own bucket, one shorter) write the
    records each writes when tracked alone."""
    small = image_folder(tmp_path / "small", render_demo_frames(3, size=64))
    large = image_folder(tmp_path / "large", render_demo_frames(5, size=128, seed=1))
    common = ["--config", config, "--fingers", "2", "--friction", "0.5", "--solver", "exact", "--chunk", "4",
              "--no-annotated", "-q"]
    assert cli.main(["track", str(small), str(large), "--out", str(tmp_path / "both"), *common]) == 0
    for name, folder in (("small", small), ("large", large)):
        assert cli.main(["track", str(folder), "--out", str(tmp_path / name), *common]) == 0
    s = json.loads((tmp_path / "both" / "summary.json").read_text())
    assert len(set(s["buckets"])) == 2  # (else the merge of two calls is not what is tested)
    drop = ("seconds", "seconds_vision", "seconds_ga")
    for name in ("small", "large"):
        together, alone = records(tmp_path / "both" / name), records(tmp_path / name)
        assert [{k: v for k, v in r.items() if k not in drop} for r in together] == \
            [{k: v for k, v in r.items() if k not in drop} for r in alone]
    assert [len(records(tmp_path / "both" / n)) for n in ("small", "large")] == [3, 5]
    capsys.readouterr()


@pytest.mark.slow  # (5 s: a robust proof compiles)
def test_hold_keeps_the_previous_grasp_while_it_is_good_enough():
    b = shapes(1)[0]
    same = track_friction([b] * 3, TWO, jax.random.key(0), solver="exact", hold=0.05)
    assert [g.held for g in same.grasps] == [False, True, True] and same.travel_mm[1:] == [0.0, 0.0]
    seq = shapes(4)  # other shapes: the mapped grasp is kept only where feasible and within 10%
    robust = TWO.replace(normal_tolerance_deg=2.0, slide_tolerance_mm=0.2)
    best = track_friction(seq, robust, jax.random.key(0), solver="exact")
    held = track_friction(seq, robust, jax.random.key(0), solver="exact", hold=0.1)
    assert any(g.held for g in held.grasps[1:]) and not held.grasps[0].held
    for b, g, o in zip(seq, held.grasps, best.grasps):
        if g.held:
            idx = jnp.asarray(g.indices)
            assert bool(jg.force_closure(b, idx, 0.5)) and float(jg.friction_margin(b, idx, 0.5, 2.0, 0.2)) > 0
            assert g.epsilon >= 0.9 * o.epsilon and g.feasible and g.robust_margin > 0
        else:
            assert g.indices.tolist() == o.indices.tolist()
    with pytest.raises(ValueError, match="hold must be a fraction in"):
        track_friction(seq, TWO, jax.random.key(0), hold=1.0)


@pytest.mark.slow
def test_hold_from_the_command_line(run, tmp_path):
    folder = image_folder(tmp_path / "seq", render_demo_frames(6, size=64))
    rc, out, _, err = run(folder, extra=("--fingers", "2", "--friction", "0.5", "--solver", "exact", "--hold", "0.2"))
    assert rc == 0, err
    recs = records(out)
    s = json.loads((out / "summary.json").read_text())
    assert recs[0]["held"] is False and s["held"] == sum(r["held"] for r in recs) > 0
    assert all(r["travel_mm"] < 1.0 for r in recs if r["held"])  # (held: the fingers follow the outline only)
    rc, _, _, err = run(folder, extra=("--fingers", "2", "--friction", "0.5", "--solver", "exact", "--hold", "0.1",
                                       "--resume"))
    assert rc == 2 and "hold (--hold) 0.2 then, 0.1 now" in err


def test_plot_grasp_draws_a_frictional_grasp_and_its_cones():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxgrasp.plot import grasp_arrays, plot_grasp

    b = shapes(1)[0]
    g, _ = plan_frame(b, TWO, jax.random.key(0), solver="exact")
    pts, _, info = grasp_arrays(g)
    assert pts.shape == (2, 2) and info["friction"] == 0.5
    fig, ax = plt.subplots()
    plot_grasp(ax, b, g)
    assert len(ax.lines) == 1 + 2 * 2 and "mu = 0.5" in ax.get_xlabel()  # the outline, two edges a contact
    plt.close(fig)
    none = g._replace(points=np.full((2, 2), np.nan), indices=np.full(2, -1))
    assert grasp_arrays(none) is None


@pytest.mark.slow
def test_a_resumed_cold_run_with_hold_writes_the_records_of_a_whole_run(run, tmp_path):
    """--cold --hold: the frames after a resume still hold and travel from the grasp before."""
    imgs = render_demo_frames(8, size=64)
    common = ("--fingers", "2", "--friction", "0.5", "--solver", "exact", "--hold", "0.2", "--cold")
    rc, out, _, err = run(image_folder(tmp_path / "whole", imgs), out="whole_out", extra=common)
    assert rc == 0, err
    whole = records(out)
    part = image_folder(tmp_path / "part", imgs[:4])
    assert run(part, out="part_out", extra=common)[0] == 0
    image_folder(part, imgs[4:], start=4)
    rc, out2, _, err = run(part, out="part_out", extra=(*common, "--resume"))
    assert rc == 0, err
    drop = ("seconds", "seconds_vision", "seconds_ga")
    assert [{k: v for k, v in r.items() if k not in drop} for r in records(out2)] == \
        [{k: v for k, v in r.items() if k not in drop} for r in whole]
    assert whole[4]["travel_mm"] is not None and any(r["held"] for r in whole[4:])


@pytest.mark.parametrize("problem", [("--fingers", "4", "--friction", "0.3"), ()])
def test_a_bucket_the_data_chooses_over_the_proofs_limit_is_refused(problem, tmp_path, capsys):
    """Four fingers and --solver exact on a boundary of over 1024 points, without --bucket:
    exit 2 with what to do, before anything compiles (a traceback from the proof before)."""
    from jaxgrasp import cli

    folder = image_folder(tmp_path / "seq", render_demo_frames(1, size=64))
    rc = cli.main(["track", str(folder), "--out", str(tmp_path / "out"), "--solver", "exact", "--resample-mm",
                   "0.08", *problem])  # (1367 points; at 0.12 mm, 912 points: a 1024-point bucket, proved)
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err, err
    assert "proof of four fingers takes buckets of up to 1024 points" in err and "--solver auto" in err
    assert "a boundary of 1367 points" in err


@pytest.mark.slow  # (a frictional GA program with a travel cost compiles: ~4 s)
def test_a_configs_travel_weight_reaches_the_frictional_gas_plans(tmp_path, capsys):
    import json

    from jaxgrasp import cli

    folder = image_folder(tmp_path / "seq", render_demo_frames(6, size=64))
    cfg = tmp_path / "travel.toml"
    cfg.write_text("[ga]\ntravel_weight = 0.5\n")
    problem = ("--fingers", "2", "--friction", "0.5", "--config", str(cfg), "--chunk", "3")
    assert cli.main(["track", str(folder), "--out", str(tmp_path / "ga"), *problem]) == 0
    summary = json.loads((tmp_path / "ga" / "summary.json").read_text())
    assert summary["config"]["friction_ga"]["travel_weight"] == 0.5
    recs = records(tmp_path / "ga")
    assert [r["status"] for r in recs] == ["ok"] * 6
    capsys.readouterr()
    assert cli.main(["track", str(folder), "--out", str(tmp_path / "exact"), *problem, "--solver", "exact"]) == 0
    assert "travel_weight 0.5 weighs the frictional GA's plans only" in capsys.readouterr().err
    # 0.5 a mm against a quality of about 0.3: the GA's fingers stay nearly put, the proof's move
    proof = records(tmp_path / "exact")
    ga_travel, proof_travel = (sum(r["travel_mm"] for r in rs[1:]) for rs in (recs, proof))
    assert proof_travel > 1.0 and ga_travel < 0.25 * proof_travel, (ga_travel, proof_travel)

