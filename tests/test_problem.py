"""The grasp problem apart from the solvers (``jaxgrasp.problem``): its defaults and checks,
what a ``GAConfig`` carries of it, and every solver taking it with the answer it gives to
the same problem spelt the old way."""
import jax
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import certified
from jaxgrasp.problem import DEFAULT_NORMAL_TOLERANCE_DEG, DEFAULT_SLIDE_TOLERANCE_MM, GraspProblem, problem_of
from jaxgrasp.sweep.optimum import FEASIBILITY_FIELDS, feasibility_key, problem_of_key

RECT = ([[x, 0] for x in range(0, 40, 4)] + [[40, y] for y in range(0, 24, 4)]
        + [[40 - x, 24] for x in range(0, 40, 4)] + [[0, 24 - y] for y in range(0, 24, 4)])


def rectangle():
    return jg.Boundary.from_points(RECT, window=1)


def test_defaults_follow_the_fingers_and_the_friction():
    p = GraspProblem()
    assert (p.fingers, p.friction, p.objective) == (4, 0.0, "paper")
    assert (p.normal_tolerance_deg, p.slide_tolerance_mm) == (DEFAULT_NORMAL_TOLERANCE_DEG, DEFAULT_SLIDE_TOLERANCE_MM)
    f = GraspProblem(fingers=3, friction=0.5)
    assert (f.objective, f.normal_tolerance_deg, f.slide_tolerance_mm, f.robust) == ("epsilon", 0.0, 0.0, False)
    assert GraspProblem(objective=None) == GraspProblem(objective="paper")  # None is resolved, not kept
    assert hash(GraspProblem()) == hash(GraspProblem(normal_tolerance_deg=3, slide_tolerance_mm=0.5))
    # a change of fingers or friction takes the new problem's defaults where the old ones were defaults
    moved = GraspProblem().replace(fingers=2, friction=0.3)
    assert moved == GraspProblem(fingers=2, friction=0.3)
    kept = GraspProblem(objective="epsilon", normal_tolerance_deg=0, slide_tolerance_mm=0.2).replace(friction=0.1)
    assert (kept.objective, kept.normal_tolerance_deg, kept.slide_tolerance_mm) == ("epsilon", 0.0, 0.2)


@pytest.mark.parametrize("fields, words", [
    ({"fingers": 5}, "fingers must be one of"),
    ({"fingers": True}, "fingers must be one of"),
    ({"fingers": 3}, "3 frictionless fingers never hold"),
    ({"fingers": 2, "friction": -0.1}, "friction must be a finite number >= 0"),
    ({"friction": float("nan")}, "friction must be a finite number"),
    ({"friction": 0.5, "objective": "paper"}, "defined for four frictionless fingers"),
    ({"objective": "volume"}, "unknown objective"),
    ({"normal_tolerance_deg": 90}, "normal_tolerance_deg must be in [0, 90)"),
    ({"slide_tolerance_mm": 1.5}, "slide_tolerance_mm must be in [0, 1.0]"),
    ({"min_separation_mm": -1}, "min_separation_mm must be a finite number >= 0"),
    ({"min_separation_mm": "2"}, "min_separation_mm must be a finite number, got '2'"),  # as GAConfig refuses it
    ({"friction": True}, "friction must be a finite number"),
])
def test_bad_problems_are_refused_with_what_is_wrong(fields, words):
    with pytest.raises(ValueError) as err:
        GraspProblem(**fields)
    assert words in str(err.value)


def test_from_dict_names_unknown_keys_and_reads_back_its_fields():
    p = GraspProblem(fingers=2, friction=0.3, min_separation_mm=4)
    assert GraspProblem.from_dict(p.fields()) == p
    with pytest.raises(ValueError, match=r"cfg.toml: unknown problem key\(s\) \['mu'\]"):
        GraspProblem.from_dict({"mu": 0.3}, "cfg.toml")
    with pytest.raises(ValueError, match="cfg.toml: fingers must be"):
        GraspProblem.from_dict({"fingers": 6}, "cfg.toml")


def test_a_config_carries_a_frictionless_four_finger_problem():
    assert jg.GAConfig().problem == GraspProblem()
    assert jg.GAConfig.paper().problem == GraspProblem.paper()
    cfg = jg.GAConfig(objective="epsilon", min_separation_mm=3, slide_tolerance_mm=0.25)
    assert cfg.with_problem(cfg.problem) == cfg
    p = GraspProblem(objective="epsilon", normal_tolerance_deg=1.0, slide_tolerance_mm=0.0, min_separation_mm=2.0)
    moved = jg.GAConfig.paper().with_problem(p)
    assert moved.problem == p
    assert moved.replace(**{k: getattr(jg.GAConfig.paper(), k) for k in FEASIBILITY_FIELDS}) == jg.GAConfig.paper()
    assert jg.GAConfig().slide_at_scale(0.1) == jg.GAConfig().with_problem(GraspProblem().slide_at_scale(0.1))
    with pytest.raises(ValueError, match=r"solve_batch solves 4 frictionless fingers, not 3 with friction 0.5: "
                                         r"jaxgrasp.friction_ga\(boundary, problem, key\) plans it"):
        jg.GAConfig().with_problem(GraspProblem(fingers=3, friction=0.5), "solve_batch")
    with pytest.raises(TypeError, match="problem must be a GraspProblem, got dict"):
        jg.GAConfig().with_problem({"fingers": 4})
    assert problem_of("x", jg.GAConfig()) is not None
    with pytest.raises(TypeError, match="x: expected a GraspProblem"):
        problem_of("x", "paper")


def test_the_feasibility_keys_of_sweeps_are_what_they_were():
    cfg = jg.GAConfig(objective="epsilon", min_separation_mm=2, normal_tolerance_deg=1, slide_tolerance_mm=0.25)
    old = (str(cfg.objective),) + tuple(float(getattr(cfg, k)) for k in FEASIBILITY_FIELDS[1:])  # the former rule
    assert feasibility_key(cfg) == old == feasibility_key({**cfg.__dict__, "seed": 3}) == cfg.problem.feasibility_key()
    for p in (GraspProblem(), GraspProblem.paper(), GraspProblem(fingers=2, friction=0.3, min_separation_mm=1)):
        assert problem_of_key(list(p.feasibility_key())) == p
    assert len(GraspProblem(fingers=3, friction=0.5).feasibility_key()) == 6  # frictional keys say k and mu


def _same_proofs(b, problem):
    new = jg.exhaustive(b, problem)
    old = jg.exhaustive(b, problem.objective, min_separation_mm=problem.min_separation_mm,
                        normal_tolerance_deg=problem.normal_tolerance_deg, slide_tolerance_mm=problem.slide_tolerance_mm)
    for f in ("indices", "value", "objective", "violations", "feasible", "n_feasible"):
        np.testing.assert_array_equal(getattr(new, f), getattr(old, f), err_msg=f)


@pytest.mark.slow  # (12 s in the dev loop: the plain proofs of two structures compile)
def test_the_proofs_take_the_problem_and_give_the_old_answer():
    b = rectangle()
    for problem in (GraspProblem.paper(), GraspProblem.paper().replace(min_separation_mm=6.0)):  # one program
        _same_proofs(b, problem)
    grasp, cert = certified.exact_frame(b, GraspProblem.paper())
    grasp_cfg, cert_cfg = certified.exact_frame(b, jg.GAConfig.paper())
    assert grasp.indices.tolist() == grasp_cfg.indices.tolist() and cert.optimum == cert_cfg.optimum
    with pytest.raises(TypeError, match="min_separation_mm given beside a GraspProblem"):
        jg.exhaustive(b, GraspProblem(), min_separation_mm=1.0)
    with pytest.raises(ValueError, match=r"friction_optimum\(boundary, problem\) proves it"):
        jg.exhaustive(b, GraspProblem(fingers=2, friction=0.5))
    with pytest.raises(ValueError, match=r"not 4 with friction 0.5: jaxgrasp.friction_ga\(boundary"):
        jg.exhaustive(b, GraspProblem(friction=0.5))
    with pytest.raises(TypeError, match="exact_frame: expected a GraspProblem"):
        certified.exact_frame(b, "paper")


@pytest.mark.slow  # robust proofs compile for ~5 s each
def test_robust_proofs_take_the_problem_and_give_the_old_answer():
    _same_proofs(rectangle(), GraspProblem(min_separation_mm=6.0, slide_tolerance_mm=0.0))


@pytest.mark.slow  # (the frictional GA and proof compile: ~2.9 s of CPU in the dev loop)
def test_the_frictional_solvers_take_the_problem():
    b = rectangle()
    p = GraspProblem(fingers=2, friction=0.5, min_separation_mm=5.0)
    new, old = jg.friction_optimum(b, p), jg.friction_optimum(b, 2, 0.5, 5.0)
    assert new.indices.tolist() == old.indices.tolist() and float(new.epsilon) == float(old.epsilon)
    with pytest.raises(TypeError, match="mu given beside a GraspProblem"):
        jg.friction_optimum(b, p, 0.5)
    with pytest.raises(ValueError, match="friction_optimum solves 2, 3 or 4 frictional fingers, not 4 with friction 0: "
                                         "jaxgrasp.solve, solve_batch and track plan it"):
        jg.friction_optimum(b, GraspProblem())
    robust = jg.friction_optimum(b, p.replace(normal_tolerance_deg=2.0))  # robust force closure: its margin > 0
    assert bool(robust.feasible) and float(jg.friction_margin(b, robust.indices, 0.5, 2.0)) > 0


@pytest.mark.slow
def test_the_gas_take_the_problem_and_give_the_old_answer_bit_for_bit():
    b = rectangle()
    cfg = jg.GAConfig.paper().replace(stall_generations=60, max_generations=200)
    problem = GraspProblem(objective="epsilon", slide_tolerance_mm=0.25)
    new = jg.solve(b, cfg, jax.random.key(3), problem=problem)
    old = jg.solve(b, cfg.replace(objective="epsilon", normal_tolerance_deg=DEFAULT_NORMAL_TOLERANCE_DEG,
                                  slide_tolerance_mm=0.25), jax.random.key(3))
    for f in ("indices", "objective", "generations", "feasible", "robust_margin"):
        np.testing.assert_array_equal(np.asarray(getattr(new, f)), np.asarray(getattr(old, f)), err_msg=f)
    fp = GraspProblem(fingers=3, friction=0.5)
    cfg_f = jg.FrictionGAConfig(max_generations=20, stall_generations=20)
    a = jg.friction_ga(b, fp, jax.random.key(1), cfg_f)  # (boundary, problem, key, config)
    c = jg.friction_ga(b, 3, 0.5, jax.random.key(1), cfg_f)
    assert np.asarray(a.indices).tolist() == np.asarray(c.indices).tolist()
    assert float(a.epsilon) == float(c.epsilon)
    with pytest.raises(ValueError, match=r"solve_batch solves 4 frictionless fingers.*friction_ga"):
        jg.solve(b, cfg, jax.random.key(0), problem=fp)


def test_a_config_file_states_the_problem_in_its_own_table(tmp_path):
    from jaxgrasp.configs import ga_keys, load_config

    f = tmp_path / "c.toml"
    f.write_text('[ga]\nstall_generations = 50\n[problem]\nobjective = "epsilon"\nslide_tolerance_mm = 0.2\n')
    loaded = load_config(str(f))
    assert loaded.ga == jg.GAConfig(stall_generations=50, objective="epsilon", slide_tolerance_mm=0.2)
    assert loaded.ga.problem == GraspProblem(objective="epsilon", slide_tolerance_mm=0.2)
    assert {"stall_generations", "slide_tolerance_mm"} <= ga_keys(str(f))
    f.write_text('[ga]\nobjective = "paper"\n[problem]\nobjective = "epsilon"\n')
    with pytest.raises(ValueError, match=r"\['objective'\] in both \[ga\] and \[problem\]"):
        load_config(str(f))
    f.write_text('[problem]\nfingers = 3\nfriction = 0.5\n')
    with pytest.raises(ValueError, match=r"c.toml: \[problem\] asks for 3 fingers with friction 0.5; a config "
                                         r"file's GA plans four frictionless fingers \(on the command line: "
                                         r"--fingers, --friction; in a sweep: fingers, friction"):
        load_config(str(f))
    f.write_text('[problem]\nmu = 0.5\n')
    with pytest.raises(ValueError, match=r"c.toml: unknown problem key\(s\) \['mu'\]"):
        load_config(str(f))


def test_what_the_review_found_is_mended(tmp_path):
    from jaxgrasp.configs import load_config

    # a [problem] table changes the keys it names, not the ones [ga] set
    f = tmp_path / "c.toml"
    f.write_text('[ga]\nobjective = "epsilon"\nnormal_tolerance_deg = 0.0\nslide_tolerance_mm = 0.0\n'
                 '[problem]\nmin_separation_mm = 4.0\n')
    assert load_config(str(f)).ga.problem == GraspProblem(objective="epsilon", normal_tolerance_deg=0,
                                                            slide_tolerance_mm=0, min_separation_mm=4)
    assert jg.GAConfig.from_toml(f) == load_config(str(f)).ga  # the same file, the same config
    # GAConfig refuses what the problem refuses (and, for JSON, NumPy scalars)
    with pytest.raises(ValueError, match="min_separation_mm must be a Python int or float, got '2'"):
        jg.GAConfig(min_separation_mm="2")
    with pytest.raises(ValueError, match=r"slide_tolerance_mm must be in \[0, 1.0\]"):
        jg.GAConfig(slide_tolerance_mm=2.0)
    b = rectangle()
    with pytest.raises(ValueError, match="give problem= or params=, not both"):
        jg.solve(b, jg.GAConfig(), jax.random.key(0), problem=GraspProblem(), params=jg.GAConfig().params())
    with pytest.raises(TypeError, match="mu given beside a GraspProblem"):  # mu= by name is not the key
        jg.friction_ga(b, GraspProblem(fingers=2, friction=0.5), mu=0.5, key=jax.random.key(0))
    with pytest.raises(TypeError, match="problem and config given"):
        certified.track_exact(None, GraspProblem(), config=jg.GAConfig())
    with pytest.raises(TypeError, match="give the problem to prove"):
        certified.exact_frame(b)
    assert feasibility_key({**jg.GAConfig().__dict__, "fingers": 2, "friction": 0.5, "objective": "epsilon",
                            "normal_tolerance_deg": 0, "slide_tolerance_mm": 0}) == GraspProblem(
        fingers=2, friction=0.5, min_separation_mm=0).feasibility_key()


def test_from_toml_and_load_config_read_the_same_tables(tmp_path):
    from jaxgrasp.configs import load_config

    f = tmp_path / "c.toml"
    f.write_text('mutation_rate = 0.2\n[problem]\nmin_separation_mm = 4.0\n')  # top-level GA keys beside a table
    for read in (jg.GAConfig.from_toml, lambda p: load_config(str(p))):
        with pytest.raises(ValueError, match=r"unknown table\(s\) or key\(s\) \['mutation_rate'\] beside"):
            read(f)
    f.write_text('[trak]\nwarm_stall_generations = 5\n')  # a misspelt table: GA keys at the top level
    for read in (jg.GAConfig.from_toml, lambda p: load_config(str(p))):
        with pytest.raises(ValueError, match=r"unknown GA key\(s\) \['trak'\]"):
            read(f)
    f.write_text('[track]\nwarm_stall_generations = 5\n')  # a [track] table alone: the default GA
    assert jg.GAConfig.from_toml(f) == load_config(str(f)).ga == jg.GAConfig()
    f.write_text('[problem]\nfingers = 2\n')  # checked merged: the message is about the four-finger GA
    with pytest.raises(ValueError, match="2 frictionless fingers never hold"):
        load_config(str(f))
    with pytest.raises(ValueError, match="travel_weight must be a finite number"):
        jg.GAConfig(travel_weight=True)
    with pytest.raises(ValueError, match="min_separation_mm must be a Python int or float, got np.float32"):
        jg.GAConfig(min_separation_mm=np.float32(2.0))
    with pytest.raises(TypeError, match="mu given beside a GraspProblem"):  # mu= by name, no key: still mu
        jg.friction_ga(rectangle(), GraspProblem(fingers=2, friction=0.5), mu=0.5)
