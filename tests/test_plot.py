"""Tests of jaxgrasp.plot: paper-style figures (outline, contacts, inward normals, mm axes)."""
from __future__ import annotations

import sys

import jax
import numpy as np
import pytest

pytest.importorskip("matplotlib")

import jaxgrasp as jg  # noqa: E402
from jaxgrasp import plot  # noqa: E402

SQUARE = [[x, 0] for x in range(20)] + [[20, y] for y in range(15)] + \
         [[20 - x, 15] for x in range(20)] + [[0, 15 - y] for y in range(15)]


@pytest.fixture(scope="module")
def solved():
    b = jg.Boundary.from_points(SQUARE)
    r = jg.solve(b, jg.GAConfig(stall_generations=50, max_generations=200, polish="none"), jax.random.key(0))
    return b, r


def _figure():
    from matplotlib.figure import Figure

    return Figure()


@pytest.mark.slow  # a GA compiles for its fixture: ~4 s in the dev loop
def test_plot_grasp_draws_outline_contacts_normals(solved):
    b, r = solved
    ax = _figure().subplots()
    plot.plot_grasp(ax, b, r)
    line = ax.lines[0].get_xydata()
    assert len(line) == int(b.count) + 1 and np.allclose(line[0], line[-1])  # a closed outline
    contacts = ax.collections[-1].get_offsets()
    assert np.allclose(np.asarray(contacts), np.asarray(r.points))
    quiver = [c for c in ax.collections if c.__class__.__name__ == "Quiver"][0]
    assert quiver.N == 4
    # arrows point inward: along the normals
    uv = np.stack([quiver.U, quiver.V], 1)
    cos = np.sum(uv * np.asarray(r.normals), 1) / np.linalg.norm(uv, axis=1)
    assert np.all(cos > 0.999)
    assert ax.get_aspect() == 1.0 and ax.get_xlabel().startswith("x (mm)") and ax.get_ylabel() == "y (mm)"


def test_plot_grasp_accepts_records_points_and_none():
    rec = {"contacts_mm": [[0, 0], [20, 0], [20, 15], [0, 15]], "normals": [[1, 1], [-1, 1], [-1, -1], [1, -1]],
           "objective": 6500.0, "epsilon": 0.2, "form_closure": True}
    ax = _figure().subplots()
    plot.plot_grasp(ax, np.asarray(SQUARE, float), rec)
    assert "f = 6.5e+03" in ax.get_xlabel() and "closed" in ax.get_xlabel()
    ax2 = _figure().subplots()
    plot.plot_grasp(ax2, SQUARE, None)
    assert len(ax2.collections) == 0
    ax3 = _figure().subplots()
    plot.plot_grasp(ax3, SQUARE, {"contacts_mm": None, "status": "failed"})  # a failed record: outline only
    assert len(ax3.collections) == 0


@pytest.mark.slow  # a GA compiles for its fixture: ~4.7 s in the dev loop
def test_plot_sequence_saves_png(tmp_path, solved):
    b, r = solved
    fig = plot.plot_sequence([b] * 5, [r] * 4 + [None], suptitle="test", path=tmp_path / "panel.png")
    assert (tmp_path / "panel.png").stat().st_size > 1000
    titled = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titled == ["(a)", "(b)", "(c)", "(d)", "(e)"]
    with pytest.raises(ValueError):
        plot.plot_sequence([b, b], [r])


def test_missing_matplotlib_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r"pip install 'jaxgrasp\[plot\]'"):
        plot.require_matplotlib()
