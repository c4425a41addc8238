"""``jaxgrasp sweep``: bad sweep files, a tiny sweep end to end, rows that do not depend on
the chunking, interrupt and resume, refused reruns, the exhaustive gap, the solver key
(GA rows and proven rows in one sweep)."""
from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from helpers import TINY_SWEEP as TINY  # tests/helpers.py

from jaxgrasp import cli
from jaxgrasp.ga import GAConfig
from jaxgrasp.sweep import ROW_COLUMNS, load_spec, make_plan, parse_spec, run_sweep
from jaxgrasp.sweep import backend as sweep_backend
from jaxgrasp.sweep.shapes import load_shapes
from jaxgrasp.sweep.table import iter_lines

N_ROWS = 24


def _write(tmp_path, text, name="sweep.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _sweep(path, out, *extra):
    return cli.main(["sweep", str(path), "--out", str(out), "-q", *extra])


def _rows(out):
    return list(iter_lines(out / "rows.jsonl"))


def _by_key(rows, drop=("seconds",)):
    return {(r["config"], r["shape"], r["seed"]): {k: v for k, v in r.items() if k not in drop} for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the tiny sweep in one chunk: (folder, rows by key)."""
    d = tmp_path_factory.mktemp("sweep_ref")
    path = _write(d, TINY)
    assert _sweep(path, d / "out", "--chunk", "100") == 0
    return d / "out", _by_key(_rows(d / "out"))


# ========================================================================== bad files
BAD = [
    ("[sweep]\nsamplez = 3\n", "[sweep] samplez", "unknown key"),
    ("[grid]\ncrossover_rat = [0.5]\n", "[grid] crossover_rat", "unknown GA field"),
    ("[gird]\ncrossover_rate = [0.5]\n", "gird", "unknown table"),
    ('[grid]\ncrossover_rate = ["high"]\n', "[grid] crossover_rate", "wrong type"),
    ("[grid]\ncrossover_rate = 0.5\n", "[grid] crossover_rate", "wrong type"),
    ('[sweep]\nseeds = "3"\n', "[sweep] seeds", "wrong type"),
    ("[ga]\nmax_generations = 10.5\n", "[ga] max_generations", "wrong type"),
    ("[grid]\nmutation_rate = []\n", "[grid] mutation_rate", "empty grid"),
    ("[grid]\n", "[grid]", "empty grid"),
    ("[grid]\nmutation_rate = [0.1, 1.5]\n", "[grid] mutation_rate", "out of range"),
    ("[grid]\ngeneration_size = [60, 61]\n", "[grid] generation_size", "out of range"),
    ("[ga]\nstall_generations = 0\n", "[ga] stall_generations", "out of range"),
    ("[sweep]\nchunk = 0\n", "[sweep] chunk", "out of range"),
    ('[sweep]\nmode = "random"\nsamples = 3\n[random]\nmutation_rate = {min = 0.5, max = 0.1}\n',
     "[random] mutation_rate", "empty range"),
    ('[sweep]\nmode = "random"\n[random]\nmutation_rate = [0.1]\n', "[sweep] samples", "needs samples"),
    ('[[shapes]]\nsource = "synthetc"\n', "[[shapes]] #1 source", "unknown source"),
    ('[[shapes]]\nsource = "synthetic"\nspacing_mm = -1.0\n', "[[shapes]] #1 spacing_mm", "out of range"),
    ('[[shapes]]\nsource = "synthetic"\npath = "x"\n', "[[shapes]] #1 path", "unknown key"),
    ("[sweep]\nseeds = []\n", "[sweep] seeds", "empty list"),
    ("[grid]\ncrossover_rate = [0.5, 0.5]\n", "[grid] crossover_rate", "repeated"),
    ("[ga]\ncrossover_rate = 0.5\n[grid]\ncrossover_rate = [0.5]\n", "[grid] crossover_rate", "also given in [ga]"),
    ("[sweep\n", "", "not valid TOML"),
    ('[sweep]\nsolver = "exhaustive"\n', "[sweep] solver", "not one of"),
    ('[grid]\nsolver = ["ga", "fast"]\n', "[grid] solver", "not one of"),
    ('[grid]\nsolver = "exact"\n', "[grid] solver", "wrong type"),
    ("[ga]\nsolver = 1\n", "[ga] solver", "wrong type"),
    ('[grid]\nsolver = ["ga", "ga"]\n', "[grid] solver", "repeated"),
    ('[sweep]\nsolver = "exact"\n[ga]\nsolver = "ga"\n', "[ga] solver", "also given in [sweep]"),
    ('[sweep]\nsolver = "exact"\n[grid]\nsolver = ["ga"]\n', "[grid] solver", "also given in [sweep]"),
    ('[ga]\nsolver = "exact"\n[grid]\nsolver = ["ga"]\n', "[grid] solver", "also given in [ga]"),
    ('[sweep]\nmode = "random"\nsamples = 2\n[random]\nsolver = {min = "ga", max = "exact"}\n', "[random] solver",
     "wrong type"),
]


@pytest.mark.parametrize("text,key,reason", BAD, ids=[f"{b[1] or 'toml'}-{b[2]}" for b in BAD])
def test_bad_sweep_file_exits_2_naming_the_key(tmp_path, capsys, text, key, reason):
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert _sweep(path, out) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxgrasp: error: "), err
    assert key in err and reason in err, err
    assert "Traceback" not in err
    assert not out.exists()  # nothing ran, nothing was written


def test_missing_sweep_file_and_unknown_name(tmp_path, capsys):
    assert _sweep(tmp_path / "nope.toml", tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert "sweep file not found" in err and "paper" in err


def test_spec_error_names_the_key():
    from jaxgrasp.sweep import SweepSpecError

    with pytest.raises(SweepSpecError) as info:
        parse_spec({"grid": {"mutation_rate": [2.0]}}, source="s.toml")
    assert info.value.key == "[grid] mutation_rate"
    assert str(info.value).startswith("s.toml: [grid] mutation_rate: out of range")


# ============================================================================= specs
def test_shipped_paper_sweep():
    spec = load_spec("paper")
    configs = spec.configurations()
    assert len(configs) == 100 and spec.seeds == (0, 1, 2) and spec.gap
    paper = GAConfig.paper()
    assert spec.base_config == paper
    assert {c.structure() for c in configs} == {paper.structure()}  # one compiled program
    assert paper in configs  # the paper's own parameters are a point of the grid
    assert spec.shapes[0].source == "synthetic" and spec.shapes[0].count is None


def test_random_sweep_is_seeded_and_in_range():
    data = {"sweep": {"mode": "random", "samples": 7, "seed": 3},
            "random": {"mutation_rate": {"min": 0.01, "max": 0.5, "log": True},
                       "stall_generations": {"min": 100, "max": 1000, "step": 100},
                       "selection": ["paper", "feasible"]}}
    a, b = parse_spec(data).configurations(), parse_spec(data).configurations()
    assert a == b and len(a) == 7
    assert all(0.01 <= c.mutation_rate <= 0.5 and c.stall_generations % 100 == 0 for c in a)
    other = parse_spec({**data, "sweep": {**data["sweep"], "seed": 4}}).configurations()
    assert other != a


def test_plan_groups_by_structure_and_bucket():
    spec = parse_spec({"ga": {"max_generations": 10, "stall_generations": 5},
                       "grid": {"polish": ["none", "single"], "mutation_rate": [0.1, 0.2, 0.3]},
                       "shapes": [{"source": "synthetic", "count": 4, "spacing_mm": 4.0, "bucket": "shape"},
                                  {"source": "synthetic", "name": "fine", "count": 2, "bucket": "common"}]})
    shapes = load_shapes(spec.shapes)
    plan = make_plan(spec, shapes, chunk=5)
    buckets = {shapes.bucket(s) for s in shapes.ids}
    assert len(plan.groups) == 2 * len(buckets)  # one compile per structure and bucket
    assert plan.total_rows == 6 * 6 * 1
    for task in plan.tasks:
        group = plan.groups[task.group]
        assert len(task.rows) <= task.frames == group.frames <= 5
        assert {shapes.bucket(s) for _, s, _ in task.rows} == {task.bucket}
        assert {plan.configs[c].structure() for c, _, _ in task.rows} == {group.structure}
    keys = [r for t in plan.tasks for r in t.rows]
    assert len(keys) == len(set(keys)) == plan.total_rows
    again = make_plan(spec, shapes, done=set(keys[:7]), chunk=5)
    assert again.done_rows == 7 and again.remaining_rows == plan.total_rows - 7


# ======================================================================== end to end
@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_tiny_sweep_end_to_end(reference, capsys):
    out, rows = reference
    assert len(rows) == N_ROWS
    assert {(c, s) for c, _, s in rows} == {(c, s) for c in (0, 1) for s in (0, 1)}
    row = next(iter(_rows(out)))
    assert tuple(row) == ROW_COLUMNS
    assert row["generation_size"] == 60 and row["max_generations"] == 60
    assert all(r["generations"] <= 60 and r["evaluations"] == 60 * r["generations"] for r in rows.values())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["rows"] == N_ROWS and summary["configs_count"] == 2
    assert summary["evaluations_per_second"] > 0 and summary["quality"] == "score"
    assert set(summary["pareto"]) <= {0, 1} and summary["best_by_quality"] and summary["best_by_time"]
    assert len((out / "rows.csv").read_text().splitlines()) == N_ROWS + 1
    assert sum(c["rows"] for c in iter_lines(out / "chunks.jsonl")) == N_ROWS


@pytest.mark.slow  # over 5 s (the quick loop's rule)
def test_final_lines_say_where_and_how_fast(tmp_path, capsys):
    path = _write(tmp_path, TINY)
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 0
    cap = capsys.readouterr()
    assert "genome evaluations/s" in cap.out and str(tmp_path / "o" / "rows.csv") in cap.out
    assert "24 rows" in cap.err  # the plan line


@pytest.mark.slow
def test_rows_do_not_depend_on_chunking(reference, tmp_path):
    path = _write(tmp_path, TINY)
    assert _sweep(path, tmp_path / "out", "--chunk", "5") == 0
    chunks = list(iter_lines(tmp_path / "out" / "chunks.jsonl"))
    assert len(chunks) == 5 and all(c["frames"] == 5 for c in chunks)
    assert _by_key(_rows(tmp_path / "out")) == reference[1]


@pytest.mark.slow  # the module's reference sweep (~7 s, compiling) is run for the first of these
def test_rerun_refused_then_overwrite(reference, tmp_path, capsys):
    path = _write(tmp_path, TINY)
    out = tmp_path / "out"
    assert _sweep(path, out, "--chunk", "100") == 0
    before = (out / "rows.jsonl").read_text()
    assert _sweep(path, out) == 2
    assert "holds an earlier sweep" in capsys.readouterr().err
    assert (out / "rows.jsonl").read_text() == before
    assert _sweep(path, out, "--overwrite", "--chunk", "100") == 0
    assert len(_rows(out)) == N_ROWS


def test_resume_with_a_changed_file_refused(tmp_path, capsys):
    path = _write(tmp_path, TINY)
    out = tmp_path / "out"
    assert _sweep(path, out, "--chunk", "100") == 0
    _write(tmp_path, TINY.replace("[0.8, 1.0]", "[0.8, 0.9]"))
    assert _sweep(path, out, "--resume") == 2
    err = capsys.readouterr().err
    assert "changed" in err and "crossover_rate" in err and "0.9" in err


@pytest.mark.slow
def test_interrupt_after_a_chunk_then_resume(reference, tmp_path, monkeypatch, capsys):
    path = _write(tmp_path, TINY)
    out = tmp_path / "out"
    real = sweep_backend.execute_chunk

    def first_then_sigint(task, shapes):
        result = real(task, shapes)
        os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C: the run stops after this chunk
        return result

    monkeypatch.setattr(sweep_backend, "execute_chunk", first_then_sigint)
    assert _sweep(path, out, "--chunk", "10") == 130
    assert "--resume" in capsys.readouterr().err
    assert len(_rows(out)) == 10  # the finished chunk, and nothing else
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and summary["rows"] == 10
    monkeypatch.setattr(sweep_backend, "execute_chunk", real)
    assert _sweep(path, out, "--resume", "--chunk", "10") == 0
    rows = _rows(out)
    assert len(rows) == N_ROWS and _by_key(rows) == reference[1]  # one row per key, the same rows
    assert json.loads((out / "summary.json").read_text())["complete"]


@pytest.mark.slow
def test_a_killed_sweep_keeps_its_finished_rows(reference, tmp_path, monkeypatch):
    spec = load_spec(str(_write(tmp_path, TINY)))
    out = tmp_path / "out"
    real, calls = sweep_backend.execute_chunk, []

    def crash_on_second(task, shapes):
        calls.append(task.chunk)
        if len(calls) == 2:
            raise RuntimeError("killed")
        return real(task, shapes)

    monkeypatch.setattr(sweep_backend, "execute_chunk", crash_on_second)
    with pytest.raises(RuntimeError, match="killed"):
        run_sweep(spec, out, quiet=True, chunk=8)
    assert len(_rows(out)) == 8
    with open(out / "rows.jsonl", "a") as fh:  # a kill in the middle of the next line
        fh.write('{"config": 1, "shape": "synth')
    monkeypatch.setattr(sweep_backend, "execute_chunk", real)
    with pytest.warns(UserWarning, match="truncated"):
        summary = run_sweep(spec, out, resume=True, quiet=True, chunk=8)
    assert summary["complete"] and summary["resumed_rows"] == 8
    assert _by_key(_rows(out)) == reference[1]


# ============================================================================== gaps
@pytest.mark.slow
def test_gap_to_the_exhaustive_optimum_is_cached(tmp_path):
    text = TINY.replace("gap = false", "gap = true").replace("count = 6", "count = 3")
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert _sweep(path, out) == 0
    rows = _rows(out)
    assert all(r["optimum"] is not None and r["gap"] is not None and r["gap"] >= -1e-6 for r in rows)
    assert all(r["gap"] == 1.0 for r in rows if not r["feasible"])
    optima = list(iter_lines(out / "optima.jsonl"))
    assert len(optima) == 3  # one per shape: the rates do not change what is optimal
    summary = json.loads((out / "summary.json").read_text())
    assert summary["quality"] == "gap" and summary["configs"][0]["within_1pct"] is not None
    # a resume computes no optimum again
    (out / "rows.jsonl").write_text("".join(line + "\n" for line in (out / "rows.jsonl").read_text().splitlines()[:5]))
    assert _sweep(path, out, "--resume") == 0
    assert len(list(iter_lines(out / "optima.jsonl"))) == 3 and len(_rows(out)) == 12


@pytest.mark.slow
def test_structure_groups_and_a_folder_of_frames(tmp_path):
    import numpy as np
    from helpers import image_folder

    frames = []
    for k in range(3):  # a dark rectangle on a light background, growing
        img = np.full((48, 48), 220, np.uint8)
        img[10:36, 8:30 + 3 * k] = 30
        frames.append(img)
    image_folder(tmp_path / "frames", frames)
    text = ('[sweep]\nmode = "random"\nsamples = 3\nseed = 1\n[ga]\nmax_generations = 40\nstall_generations = 10\n'
            'normal_tolerance_deg = 0.0\nslide_tolerance_mm = 0.0\n'
            '[random]\npolish = ["none", "single"]\nmutation_rate = {min = 0.05, max = 0.3}\n'
            '[[shapes]]\nsource = "recordings"\npaths = ["frames"]\nboundary = "pixels"\n')
    spec = load_spec(str(_write(tmp_path, text)))
    summary = run_sweep(spec, tmp_path / "out", quiet=True)
    rows = _rows(tmp_path / "out")
    assert summary["complete"] and len(rows) == 3 * 3
    assert {r["shape"] for r in rows} == {f"recordings:frames/{i:05d}" for i in range(3)}
    assert len(summary["groups"]) == len({c.structure() for c in spec.configurations()})
    assert all(r["optimum"] is None and r["gap"] is None for r in rows)  # gap is off for recordings


_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.mark.slow
@pytest.mark.skipif(not (_DATA / "ctc-u373").exists() or not (_DATA / "mpeg7").exists(),
                    reason="the real data (../shared/data: ctc-u373, mpeg7) is not on this machine")
def test_dataset_reader_sources(tmp_path):
    """The ctc, masks and mpeg7 sources through the command: every shape of each source
    gets its rows, ids say the source."""
    text = f"""
[sweep]
base = "paper"
seeds = 1
gap = false
[ga]
max_generations = 40
stall_generations = 10
[grid]
mutation_rate = [0.12, 0.3]
[[shapes]]
source = "ctc"
count = 3
data_dir = "{_DATA}"
[[shapes]]
source = "masks"
path = "{_DATA / 'ctc-u373' / 'masks_02_ST_cell3_crop128'}"
object = "dark"
count = 2
[[shapes]]
source = "mpeg7"
classes = ["apple"]
count = 2
resample_mm = 3.0
data_dir = "{_DATA}"
"""
    path = _write(tmp_path, text)
    assert _sweep(path, tmp_path / "out") == 0
    rows = _rows(tmp_path / "out")
    sources = sorted({r["shape"].split(":")[0] for r in rows})
    assert sources == ["ctc", "masks", "mpeg7"]
    assert len(rows) == 2 * (3 + 2 + 2) and all(r["points"] >= 4 for r in rows)


# ============================================================================ solver
#: The tiny sweep, every configuration once with the GA and once proved, with the gap:
#: 4 configurations x 6 shapes x 2 seeds = 48 rows, one GA chunk and one proof chunk.
MIXED = TINY.replace("gap = false", "gap = true").replace(
    "crossover_rate = [0.8, 1.0]\n", 'crossover_rate = [0.8, 1.0]\nsolver = ["ga", "exact"]\n')
CERTIFICATE = ("n_feasible", "closing_bound", "boxes_opened")


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """The mixed sweep in one chunk a group: (folder, rows by key)."""
    d = tmp_path_factory.mktemp("sweep_mixed")
    assert _sweep(_write(d, MIXED), d / "out", "--chunk", "100") == 0
    return d / "out", _by_key(_rows(d / "out"))


def test_solver_key_fixed_or_varied():
    from jaxgrasp.certified import SOLVERS
    from jaxgrasp.sweep.spec import SOLVERS as SPEC_SOLVERS

    assert SPEC_SOLVERS == SOLVERS  # the spec's copy (no JAX there) is the solvers' own list
    plain = parse_spec({"grid": {"crossover_rate": [0.8, 1.0]}})
    assert plain.solvers() == ["ga", "ga"] and "solver" not in json.dumps(plain.data)  # an older file's identity
    for table in ("sweep", "ga"):
        fixed = parse_spec({table: {"solver": "exact"}, "grid": {"crossover_rate": [0.8, 1.0]}})
        assert fixed.solvers() == ["exact", "exact"] and fixed.configurations() == plain.configurations()
        assert fixed.changes() == plain.changes() and fixed.digest() != plain.digest()
    grid = parse_spec({"grid": {"crossover_rate": [0.8, 1.0], "solver": ["ga", "auto"]}})
    assert grid.solvers() == ["ga", "auto", "ga", "auto"]
    assert grid.changes()[1] == {"crossover_rate": 0.8, "solver": "auto"}
    assert [c.crossover_rate for c in grid.configurations()] == [0.8, 0.8, 1.0, 1.0]
    drawn = parse_spec({"sweep": {"mode": "random", "samples": 6}, "random": {"solver": ["ga", "exact"]}})
    assert set(drawn.solvers()) <= {"ga", "exact"} and drawn.solvers() == drawn.solvers()


def test_auto_resolves_by_bucket(tmp_path, capsys):
    from jaxgrasp.certified import AUTO_MAX_POINTS, solver_for

    shapes_toml = ('[[shapes]]\nsource = "synthetic"\ncount = 2\nspacing_mm = 4.0\n'
                   '[[shapes]]\nsource = "synthetic"\nname = "big"\ncount = 1\nspacing_mm = 4.0\nbucket = {big}\n')
    big = AUTO_MAX_POINTS + 64  # a multiple of 64 beyond what auto proves
    spec = load_spec(str(_write(tmp_path, '[sweep]\nsolver = "auto"\nseeds = 2\n' + shapes_toml.format(big=big))))
    shapes = load_shapes(spec.shapes)
    plan = make_plan(spec, shapes)
    assert sorted((g.solver, g.bucket) for g in plan.groups) == [("exact", 128), ("ga", big)]
    assert all(t.solver == solver_for("auto", t.bucket) for t in plan.tasks)
    exact = next(t for t in plan.tasks if t.solver == "exact")
    assert exact.frames == 2 and len(exact.rows) == 4  # each shape proved once for its 2 seeds
    # "exact" on a bucket the exact solver does not take: refused before anything runs
    path = _write(tmp_path, '[sweep]\nsolver = "exact"\n' + shapes_toml.format(big=1088), "big.toml")
    assert _sweep(path, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert "[sweep] solver" in err and "1088" in err and "'auto'" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow  # the mixed sweep's proofs (its fixture) take ~15 s
def test_mixed_sweep_proves_the_exact_rows(mixed):
    out, rows = mixed
    assert len(rows) == 48
    optima = {o["shape"]: o for o in iter_lines(out / "optima.jsonl")}
    exact = [r for r in rows.values() if r["solver"] == "exact"]
    ga = [r for r in rows.values() if r["solver"] == "ga"]
    assert {r["config"] for r in exact} == {1, 3} and {r["config"] for r in ga} == {0, 2} and len(exact) == 24
    for r in exact:
        assert r["gap"] == 0 and r["score"] == r["optimum"] and r["feasible"]  # the optimum, to the bit
        assert r["indices"] == optima[r["shape"]]["indices"]
        assert (r["generations"], r["stop_reason"], r["evaluations"], r["n_feasible"]) == (0, "proven", 0, -1)
        assert r["boxes_opened"] >= 1 and (r["closing_bound"] is None or r["closing_bound"] < r["score"])
    by_shape = {}
    for r in _rows(out):  # the same proof (and its time) for every seed and both configurations
        if r["solver"] == "exact":
            by_shape.setdefault(r["shape"], set()).add((tuple(r["indices"]), r["score"], r["seconds"]))
    assert all(len(v) == 1 for v in by_shape.values())
    assert all(r["generations"] > 0 and all(r[k] is None for k in CERTIFICATE) for r in ga)
    assert all(r["gap"] >= 0 for r in ga)
    chunks = list(iter_lines(out / "chunks.jsonl"))
    assert [(c["solver"], c["rows"]) for c in chunks] == [("ga", 24), ("exact", 24)] and chunks[1]["proofs"] == 6
    summary = json.loads((out / "summary.json").read_text())
    assert summary["quality"] == "gap" and summary["proof_seconds"] > 0 and summary["solve_seconds"] > 0
    assert [e["solvers"] for e in summary["configs"]] == [["ga"], ["exact"], ["ga"], ["exact"]]
    assert set(summary["best_by_quality"][:2]) == {1, 3}  # the proofs: gap 0
    assert [g["solver"] for g in summary["groups"]] == ["ga", "exact"]
    assert len((out / "rows.csv").read_text().splitlines()) == 49


@pytest.mark.slow  # the mixed sweep's proofs (its fixture) take ~15 s
def test_mixed_sweep_figures(mixed):
    pytest.importorskip("matplotlib")
    from jaxgrasp.sweep import figures

    out, _ = mixed
    rows = list(iter_lines(out / "rows.jsonl"))
    assert figures.swept_params(rows) == ["crossover_rate", "solver"]
    points = {p["config"]: p for p in figures.tradeoff_data(rows)["points"]}
    assert sorted(points) == [0, 1, 2, 3] and points[1]["y"] == points[3]["y"] == 1.0
    panel = figures.gap_data(rows)["params"]["solver"]
    assert panel["values"] == ["exact", "ga"] and panel["median"][0] == 0 and panel["n"] == [24, 24]
    assert (out / "tradeoff.png").exists() and (out / "gaps.png").exists()


@pytest.mark.slow  # the mixed sweep's proofs (its fixture) take ~15 s
def test_resume_of_a_mixed_sweep(mixed, tmp_path):
    import shutil

    ref, rows = mixed
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    lines = (out / "rows.jsonl").read_text().splitlines()
    kept = [line for i, line in enumerate(lines) if i % 3]  # GA rows and single seeds of proofs gone
    (out / "rows.jsonl").write_text("".join(line + "\n" for line in kept))
    assert _sweep(_write(tmp_path, MIXED), out, "--resume", "--chunk", "100") == 0
    again = _rows(out)
    assert len(again) == 48 and _by_key(again) == rows  # every row once, the same rows
    new = list(iter_lines(out / "chunks.jsonl"))[2:]
    assert [c["solver"] for c in new] == ["ga", "exact"] and sum(c["rows"] for c in new) == 16


@pytest.mark.slow  # the module's reference sweep (~7 s, compiling) is run for the first of these
def test_resume_of_a_sweep_written_before_the_solver_key(reference, tmp_path):
    import shutil

    ref, rows = reference
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    old = [{k: v for k, v in r.items() if k not in ("solver", *CERTIFICATE)} for r in _rows(out)[:10]]
    (out / "rows.jsonl").write_text("".join(json.dumps(r) + "\n" for r in old))
    assert _sweep(_write(tmp_path, TINY), out, "--resume", "--chunk", "100") == 0
    assert _by_key(_rows(out), drop=("seconds", "solver", *CERTIFICATE)) == _by_key(
        rows.values(), drop=("seconds", "solver", *CERTIFICATE))
    import csv

    with open(out / "rows.csv", newline="") as fh:
        assert {r["solver"] for r in csv.DictReader(fh)} == {"ga"}  # an older row is a GA row


@pytest.mark.slow
def test_exact_rows_do_not_depend_on_chunking(mixed, tmp_path):
    text = TINY.replace("[sweep]\n", '[sweep]\nsolver = "exact"\n')  # the mixed sweep's proofs alone
    out = tmp_path / "out"
    assert _sweep(_write(tmp_path, text), out, "--chunk", "8") == 0
    chunks = list(iter_lines(out / "chunks.jsonl"))
    assert [(c["solver"], c["frames"], c["rows"]) for c in chunks] == [("exact", 2, 8)] * 3  # 2 shapes x 4 rows
    drop = ("seconds", "optimum", "gap")
    rows = _by_key(_rows(out), drop=drop)
    # the mixed sweep's configurations 1 and 3 (solver exact) are this one's 0 and 1
    expect = {(c // 2, s, seed): {k: v for k, v in r.items() if k not in drop} | {"config": c // 2}
              for (c, s, seed), r in mixed[1].items() if r["solver"] == "exact"}
    assert rows == expect
