"""Sweep figures (jaxgrasp.sweep.figures) on synthetic rows: the points and the Pareto front
the trade-off figure draws, the per-value statistics of the gap figure, the PNGs, and the
message without matplotlib. No JAX, no GA run."""
from __future__ import annotations

import json
import sys

import cv2
import numpy as np
import pytest

from jaxgrasp.sweep import figures
from jaxgrasp.sweep.spec import GA_FIELDS

pytest.importorskip("matplotlib")

#: config -> (crossover_rate, stall_generations, selection, mean seconds a row, mean gap).
#: Front by construction: 0 (fastest), 1, 3 (best); 2 is beaten by 1, 4 by 3.
CONFIGS = {
    0: (0.8, 250, "paper", 0.002, 0.10),
    1: (0.8, 500, "feasible", 0.004, 0.05),
    2: (1.0, 500, "paper", 0.005, 0.08),
    3: (1.0, 2000, "feasible", 0.006, 0.01),
    4: (0.8, 2000, "paper", 0.008, 0.02),
}
FRONT, BEST_QUALITY, BEST_TIME = [0, 1, 3], 3, 0
SHAPES = ("synthetic:0", "synthetic:1", "synthetic:2")
FACTORS = (0.5, 1.0, 1.5)  # spread over shapes, mean 1: a configuration's means stay exact
SEEDS = (0, 1)
OPTIMUM = 7000.0


def _row(config, shape, seed, pc, stall, selection, seconds, gap, *, with_gap=True, feasible=True):
    row = {"config": config, "shape": shape, "seed": seed, **GA_FIELDS}
    row.update(crossover_rate=pc, stall_generations=stall, selection=selection, objective="paper")
    score = OPTIMUM * (1 - gap) if feasible else 10.0
    row.update(points=64, bucket=64, score=score, optimum=OPTIMUM if with_gap else None,
               gap=(gap if feasible else 1.0) if with_gap else None, value=score, feasible=feasible,
               generations=stall, seconds=seconds)
    return row


def _rows(*, with_gap=True):
    """Rows as written and read back from rows.jsonl."""
    rows = [_row(c, s, seed, pc, stall, sel, sec * f, gap * f, with_gap=with_gap)
            for c, (pc, stall, sel, sec, gap) in CONFIGS.items()
            for seed in SEEDS for s, f in zip(SHAPES, FACTORS)]
    return [json.loads(json.dumps(r)) for r in rows]


def test_swept_params_are_the_varied_fields():
    assert figures.swept_params(_rows()) == ["crossover_rate", "stall_generations", "selection"]


def test_tradeoff_front_and_best_with_gap(tmp_path):
    data = figures.tradeoff_figure(_rows(), tmp_path / "t.png")
    assert data["quality"] == "gap" and "optimum" in data["y_label"]
    assert data["front"] == FRONT
    assert (data["best_by_quality"], data["best_by_time"]) == (BEST_QUALITY, BEST_TIME)
    by = {p["config"]: p for p in data["points"]}
    assert sorted(by) == sorted(CONFIGS)
    for c, (pc, stall, sel, sec, gap) in CONFIGS.items():
        assert by[c]["seconds"] == pytest.approx(sec) and by[c]["y"] == pytest.approx(1 - gap)
        assert by[c]["y_q25"] <= by[c]["y"] <= by[c]["y_q75"]
        assert by[c]["changes"] == {"crossover_rate": pc, "stall_generations": stall, "selection": sel}
    assert by[BEST_QUALITY]["label"] == "pc 1, stall 2000, sel feasible"
    img = cv2.imread(str(data["path"]))
    assert img is not None and img.shape[0] > 400 and img.shape[1] > 600


def test_tradeoff_without_gap_uses_the_objective_and_drops_infeasible(tmp_path):
    rows = _rows(with_gap=False)
    # a configuration with no feasible row, fastest of all: the summary's quality for it is
    # -inf, so it cannot be drawn and must not be the front's first point
    rows += [_row(5, s, seed, 0.6, 100, "paper", 0.001, 0.0, with_gap=False, feasible=False)
             for seed in SEEDS for s in SHAPES]
    data = figures.tradeoff_figure(rows, tmp_path / "t.png")
    assert data["quality"] == "score" and "objective" in data["y_label"]
    assert data["left_out"] == [5] and 5 not in {p["config"] for p in data["points"]}
    assert data["front"] == FRONT
    assert (data["best_by_quality"], data["best_by_time"]) == (BEST_QUALITY, BEST_TIME)
    by = {p["config"]: p for p in data["points"]}
    assert by[3]["y"] == pytest.approx(OPTIMUM * (1 - CONFIGS[3][4]))
    assert cv2.imread(str(data["path"])) is not None


def test_gap_figure_per_value_statistics(tmp_path):
    rows = _rows()
    data = figures.gap_figure(rows, tmp_path / "g.png")
    assert data["metric"] == "gap" and data["rows"] == len(rows) and data["left_out"] == 0
    assert list(data["params"]) == ["crossover_rate", "stall_generations", "selection"]
    stall = data["params"]["stall_generations"]
    assert stall["values"] == [250, 500, 2000] and not stall["categorical"]
    sel = data["params"]["selection"]
    assert sel["values"] == ["feasible", "paper"] and sel["categorical"]
    for p in data["params"].values():
        assert sum(p["n"]) == len(rows)
    for i, v in enumerate(sel["values"]):
        gaps = [r["gap"] for r in rows if r["selection"] == v]
        assert sel["median"][i] == pytest.approx(np.median(gaps))
        assert (sel["q25"][i], sel["q75"][i]) == pytest.approx(tuple(np.percentile(gaps, [25, 75])))
    img = cv2.imread(str(data["path"]))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 800


def test_gap_figure_without_gap_plots_the_objective(tmp_path):
    data = figures.gap_figure(_rows(with_gap=False), tmp_path / "g.png", params=["selection"])
    assert data["metric"] == "score" and list(data["params"]) == ["selection"]
    assert max(data["params"]["selection"]["median"]) < OPTIMUM
    assert cv2.imread(str(data["path"])) is not None
    with pytest.raises(ValueError, match="no row has bogus"):
        figures.gap_figure(_rows(), tmp_path / "x.png", params=["bogus"])


def test_gap_figure_mixed_rows_and_one_configuration(tmp_path):
    rows = _rows()
    for r in rows[:6]:
        r["gap"] = None
    data = figures.gap_figure(rows, tmp_path / "g.png")
    assert data["metric"] == "gap" and data["left_out"] == 6
    one = [r for r in _rows() if r["config"] == 3]
    data = figures.gap_figure(one, tmp_path / "one.png")
    assert list(data["params"]) == ["all rows"] and data["params"]["all rows"]["n"] == [len(one)]
    assert cv2.imread(str(data["path"])) is not None


def test_gap_figure_bins_a_random_sweeps_values(tmp_path):
    rows = []
    for c in range(figures.MAX_VALUES + 8):  # one value a configuration, as a random sweep draws
        pm = round(0.01 * 1.2 ** c, 6)
        rows += [_row(c, s, 0, 0.8, 500, "paper", 0.001 * (1 + c), 0.01 * f, with_gap=True) | {"mutation_rate": pm}
                 for s, f in zip(SHAPES, FACTORS)]
    data = figures.gap_figure(rows, tmp_path / "g.png")
    pm = data["params"]["mutation_rate"]
    assert pm["bins"] is not None and len(pm["values"]) == figures.BINS and sum(pm["n"]) == len(rows)
    assert pm["values"] == sorted(pm["values"]) and pm["bins"][0] <= pm["values"][0] <= pm["values"][-1] <= pm["bins"][-1]
    data = figures.tradeoff_figure(rows, tmp_path / "t.png")  # times over more than a decade: log axis
    assert data["front"] == [0] and cv2.imread(str(data["path"])) is not None


def test_proven_rows_are_points_like_any_configuration(tmp_path):
    rows = [r | {"solver": "ga"} for r in _rows()]
    # configuration 5: configuration 0 proved (solver exact: generations 0, gap 0), the slowest
    rows += [_row(5, s, seed, 0.8, 250, "paper", 0.02, 0.0) | {"solver": "exact", "generations": 0}
             for seed in SEEDS for s in SHAPES]
    assert figures.swept_params(rows)[-1] == "solver"
    data = figures.tradeoff_figure(rows, tmp_path / "t.png")
    by = {p["config"]: p for p in data["points"]}
    assert by[5]["y"] == 1.0 and by[5]["changes"]["solver"] == "exact" and "solver exact" in by[5]["label"]
    assert data["front"] == [*FRONT, 5] and (data["best_by_quality"], data["best_by_time"]) == (5, BEST_TIME)
    panel = figures.gap_figure(rows, tmp_path / "g.png")["params"]["solver"]
    assert panel["values"] == ["exact", "ga"] and panel["n"] == [len(SHAPES) * len(SEEDS), len(rows) - 6]
    assert panel["median"][0] == 0.0
    assert cv2.imread(str(tmp_path / "t.png")) is not None and cv2.imread(str(tmp_path / "g.png")) is not None


def test_write_figures(tmp_path):
    out = tmp_path / "sweep"
    written = figures.write_figures(_rows(), out)
    assert [p.name for p in written] == [figures.TRADEOFF_FILE, figures.GAPS_FILE]
    assert all(cv2.imread(str(p)) is not None for p in written)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in written)  # no partial file left
    assert figures.write_figures([], out) == []


def test_without_matplotlib_says_how_to_install(tmp_path, monkeypatch):
    for name in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, name, None)  # None in sys.modules: the import fails
    for call in (lambda: figures.tradeoff_figure(_rows(), tmp_path / "t.png"),
                 lambda: figures.gap_figure(_rows(), tmp_path / "g.png"),
                 lambda: figures.write_figures(_rows(), tmp_path)):
        with pytest.raises(ImportError, match=r"pip install 'jaxgrasp\[plot\]'"):
            call()
    assert list(tmp_path.iterdir()) == []
    assert figures.tradeoff_data(_rows())["front"] == FRONT  # the data needs no matplotlib
