"""Sweeps over the grasp problem's fingers and friction: the keys checked, the plan's
frictional groups, and a sweep end to end whose proven rows are ``friction_optimum``'s and
whose GA rows are never above them, with their gaps to the cached optima."""
from __future__ import annotations

import json

import pytest

import jaxgrasp as jg
from jaxgrasp import cli
from jaxgrasp.sweep import ROW_COLUMNS, SweepSpecError, make_plan, parse_spec
from jaxgrasp.sweep.shapes import load_shapes
from jaxgrasp.sweep.table import iter_lines

SHAPES = [{"source": "synthetic", "n_sequences": 2, "frames": 2, "spacing_mm": 6.0}]  # 41-48 points, bucket 64


def test_problem_keys_are_checked_by_name():
    bad = [({"grid": {"fingers": [2, 5]}}, "[grid] fingers", "fingers must be one of [2, 3, 4]"),
           ({"ga": {"friction": -0.1}}, "[ga] friction", "friction must be a finite number >= 0"),
           ({"grid": {"fingers": [2, 4]}}, "[grid] fingers = 2", "2 frictionless fingers never hold"),
           ({"ga": {"objective": "paper"}, "grid": {"friction": [0.0, 0.5]}}, "[grid] friction = 0.5",
            "eq. 2) is for four frictionless fingers"),
           ({"ga": {"fingers": 2}, "grid": {"mutation_rate": [0.1, 0.2]}}, "[grid] mutation_rate = 0.1",
            "runs the frictional GA's own parameters"),
           ({"ga": {"fingers": 2}, "grid": {"solver": ["ga", "exact"]}}, "[ga] fingers",
            "2 frictionless fingers never hold")]
    for data, key, reason in bad:
        with pytest.raises(SweepSpecError) as info:
            parse_spec({**data, "shapes": SHAPES}, source="s.toml")
        assert info.value.key == key and reason in str(info.value), (key, str(info.value))


def test_the_shipped_friction_sweep():
    from jaxgrasp.sweep import load_spec

    spec = load_spec("friction")
    assert [(p.fingers, p.friction, p.robust) for p in spec.problems()] == \
        [(k, mu, False) for k in (2, 3, 4) for mu in (0.3, 0.5, 1.0)]
    plan = make_plan(spec, load_shapes(spec.shapes, "s"))
    assert {g.solver for g in plan.groups} == {"exact"} and plan.total_rows == 9 * 20


def test_problems_follow_the_keys_and_the_config():
    spec = parse_spec({"ga": {"min_separation_mm": 4.0, "friction": 0.5},
                       "grid": {"fingers": [2, 3, 4]}, "shapes": SHAPES})
    problems = spec.problems()
    assert [(p.fingers, p.friction, p.objective) for p in problems] == [(k, 0.5, "epsilon") for k in (2, 3, 4)]
    assert all(p.min_separation_mm == 4.0 and p.normal_tolerance_deg == 3.0 and p.slide_tolerance_mm == 0.5
               for p in problems)  # the config's: robust force closure at the camera's tolerances
    assert parse_spec({"shapes": SHAPES}).problems() == [jg.GAConfig().problem]  # no key: the paper's problem
    plan = make_plan(spec, load_shapes(spec.shapes, "s"))
    assert [g.structure for g in plan.groups] == [("friction", k, True) for k in (2, 3, 4)]
    assert all(t.problems and t.problems[t.rows[0][0]]["fingers"] == problems[t.rows[0][0]].fingers
               for t in plan.tasks)
    auto = parse_spec({"sweep": {"solver": "auto"}, "ga": {"friction": 0.5}, "grid": {"fingers": [2, 3, 4]},
                       "shapes": [{"source": "synthetic", "n_sequences": 1, "frames": 2, "spacing_mm": 6.0},
                                  {"source": "synthetic", "name": "fine", "n_sequences": 1, "frames": 2,
                                   "spacing_mm": 0.5}]})  # buckets 64 and over 320
    groups = make_plan(auto, load_shapes(auto.shapes, "s")).groups
    assert {(g.structure[1], g.solver) for g in groups if g.bucket > 320} == {(2, "exact"), (3, "ga"), (4, "ga")}
    assert {g.solver for g in groups if g.bucket <= 320} == {"exact"}  # choices.FRICTION_AUTO_MAX_POINTS
    rand = parse_spec({"sweep": {"mode": "random", "samples": 12},
                       "random": {"fingers": {"min": 2, "max": 4}, "friction": {"min": 0.2, "max": 1.0}},
                       "shapes": SHAPES})
    drawn = [(p.fingers, p.friction) for p in rand.problems()]
    assert {k for k, _ in drawn} <= {2, 3, 4} and len({k for k, _ in drawn}) > 1
    assert all(0.2 <= mu <= 1.0 for _, mu in drawn) and drawn == [(p.fingers, p.friction) for p in rand.problems()]


@pytest.mark.slow  # (the frictional GA and proofs of k = 2, 3 compile: ~20 s)
def test_a_sweep_over_fingers_friction_and_solver(tmp_path):
    path = tmp_path / "friction.toml"
    path.write_text('[sweep]\nchunk = 8\n[ga]\nnormal_tolerance_deg = 0.0\nslide_tolerance_mm = 0.0\n'
                    '[grid]\nfingers = [2, 3]\nfriction = [0.3, 0.5]\nsolver = ["ga", "exact"]\n'
                    '[[shapes]]\nsource = "synthetic"\nn_sequences = 2\nframes = 2\nspacing_mm = 6.0\n')
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "-q"]) == 0
    rows = list(iter_lines(tmp_path / "out" / "rows.jsonl"))
    assert len(rows) == 8 * 4 and all(tuple(r) == ROW_COLUMNS for r in rows)
    spec = parse_spec({"grid": {"fingers": [2, 3]}, "ga": {"friction": 0.5}, "shapes": SHAPES})
    shapes = load_shapes(spec.shapes, "s")
    by = {(r["fingers"], r["friction"], r["solver"], r["shape"]): r for r in rows}
    for (k, mu, solver, sid), r in by.items():
        assert r["objective"] == "epsilon" and len(r["indices"]) == k
        assert r["max_generations"] == 60 and r["elitism"] is None  # the frictional GA's, not GAConfig's 5000
        if solver != "exact":
            continue
        best = jg.friction_optimum(shapes.boundary(sid), jg.GraspProblem(fingers=k, friction=mu))
        assert r["indices"] == best.indices.tolist() and r["stop_reason"] == "proven"
        assert abs(r["score"] - float(best.epsilon)) <= 1e-6 * float(best.epsilon)
        assert r["gap"] == 0.0 and r["optimum"] == r["score"]
        ga = by[(k, mu, "ga", sid)]
        assert ga["feasible"] and ga["score"] <= r["score"] * (1 + 1e-6)  # the proof bounds every grasp
        assert ga["optimum"] == r["optimum"] and abs(ga["gap"]) < 0.05
    higher = [by[(k, 0.5, "exact", s)]["score"] > by[(k, 0.3, "exact", s)]["score"] for k in (2, 3)
              for s in shapes.ids]
    assert all(higher)  # more friction, a better best grasp (what the sweep is for)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert {(g["solver"], g["structure"]["fingers"]) for g in summary["groups"]} == \
        {(s, k) for s in ("ga", "exact") for k in (2, 3)}
    assert all(g["structure"]["robust"] is False for g in summary["groups"])
    header = (tmp_path / "out" / "rows.csv").read_text().splitlines()[0].split(",")
    at = header.index("solver")
    assert header[at: at + 3] == ["solver", "fingers", "friction"]
