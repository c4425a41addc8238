"""Paper-style figures (Figures 4, 8, 9 of the paper): the shape's outline, the four
contacts as filled circles and their inward normals as arrows, axes in mm, equal aspect.

matplotlib is optional (the ``plot`` and ``test`` extras): it is imported inside the
functions, and a missing matplotlib raises an ``ImportError`` that says how to install
it. Figures are built with ``matplotlib.figure.Figure`` (no pyplot, no global state, no
display needed), so this works on a headless machine and in threads.

Inputs are flexible: a boundary is a :class:`~jaxgrasp.boundary.Boundary` (unbatched),
a :class:`~jaxgrasp.vision.FrameBoundary` or an (N, 2) array of points in mm; a grasp is
a :class:`~jaxgrasp.ga.SolveResult` (unbatched), a record of ``grasps.jsonl`` (a dict
with ``contacts_mm`` and ``normals``), or None (the outline only).
"""
from __future__ import annotations

import string
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["require_matplotlib", "boundary_points", "grasp_arrays", "plot_grasp", "plot_sequence",
           "save_figure"]

_INSTALL_HINT = ("jaxgrasp.plot needs matplotlib, which is not installed: "
                 "pip install 'jaxgrasp[plot]' (or pip install matplotlib)")


def require_matplotlib():
    """Import matplotlib or raise an ``ImportError`` with the install command.

    Returns:
      The ``matplotlib`` module.
    """
    try:
        import matplotlib
        import matplotlib.figure  # noqa: F401
    except ImportError as err:  # pragma: no cover - exercised only without matplotlib
        raise ImportError(_INSTALL_HINT) from err
    return matplotlib


def boundary_points(boundary) -> np.ndarray:
    """The real (N, 2) mm points of a Boundary, FrameBoundary or point array.

    >>> boundary_points([[0, 0], [1, 0], [1, 1]]).shape
    (3, 2)
    """
    b = getattr(boundary, "boundary", boundary)  # FrameBoundary -> Boundary
    if b is None:
        raise ValueError("no boundary to plot (a failed frame)")
    if hasattr(b, "points") and hasattr(b, "count"):
        pts = np.asarray(b.points)
        if pts.ndim != 2:
            raise ValueError("plot a single boundary: index the batch first")
        return pts[: int(np.asarray(b.count))].astype(np.float64)
    pts = np.asarray(b, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must be (N, 2), got shape {pts.shape}")
    return pts


def grasp_arrays(result) -> tuple[np.ndarray, np.ndarray, dict] | None:
    """(contacts (k, 2) mm, normals (k, 2), info) from a SolveResult, a frictional
    ``friction.track.FrictionGrasp`` or a record (k = 2, 3 or 4); None when there is no
    grasp (None, a failed record, or a frame without contacts).

    ``info`` holds ``objective``, ``epsilon``, ``form_closure`` and ``friction`` (0 unless
    the grasp is frictional) when known.
    """
    if result is None:
        return None
    if isinstance(result, dict):
        if result.get("contacts_mm") is None:
            return None
        pts = np.asarray(result["contacts_mm"], np.float64)
        nrm = np.asarray(result.get("normals") or np.zeros_like(pts), np.float64)
        info = {k: result.get(k) for k in ("objective", "epsilon", "form_closure")}
        info["friction"] = float(result.get("friction") or 0.0)
        return pts, nrm, info
    pts = np.asarray(result.points, np.float64)
    nrm = np.asarray(result.normals, np.float64)
    if pts.ndim != 2 or pts.shape[0] not in (2, 3, 4) or pts.shape[1] != 2:
        raise ValueError(f"plot a single grasp: points must be (k, 2) with k = 2, 3 or 4, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        return None  # a frictional frame whose proof found no grasp
    info = {"objective": float(np.asarray(result.objective)), "epsilon": float(np.asarray(result.epsilon)),
            "form_closure": bool(np.asarray(result.form_closure)),
            "friction": float(np.asarray(getattr(result, "friction", 0.0)))}
    return pts, nrm, info


def _caption(info: dict) -> str:
    obj = info.get("objective")
    parts = []
    if obj is not None:
        parts.append(f"f = {obj:.3g}" if abs(obj) < 1e15 else "f = infeasible")
    if info.get("epsilon") is not None:
        parts.append(f"eps = {info['epsilon']:.3f}")
    if info.get("form_closure") is not None:
        parts.append("closed" if info["form_closure"] else "NOT closed")
    if info.get("friction"):
        parts.append(f"mu = {info['friction']:g}")
    return ", ".join(parts)


def plot_grasp(ax, boundary, result=None, *, arrow_mm: float | None = None, title: str | None = None,
               caption: bool = True, outline_kw: dict | None = None, contact_kw: dict | None = None,
               arrow_kw: dict | None = None, show_points: bool = False):
    """Draw one shape and its grasp on a matplotlib Axes, as in the paper's figures.

    Args:
      ax: a matplotlib ``Axes``.
      boundary: a Boundary, FrameBoundary or (N, 2) mm points (a closed polygon).
      result: a SolveResult, a frictional ``FrictionGrasp`` (``jg.plan_frame``,
        ``jg.track_friction``), a ``grasps.jsonl`` record, or None. A frictional grasp's
        friction cones are drawn as two thin lines at atan(mu) either side of each normal.
      arrow_mm: normal arrow length in mm (default 15% of the shape's larger extent).
      title: the axes title (default: none; ``caption`` adds f, eps and closure below).
      caption: write the objective f, epsilon and whether the grasp is in form closure
        ("closed") as the x-label's second line.
      outline_kw, contact_kw, arrow_kw: style overrides (``ax.plot``, ``ax.scatter``,
        ``ax.quiver`` keywords).
      show_points: also mark every boundary point (the GA's design variables).

    Returns:
      The Axes.
    """
    pts = boundary_points(boundary)
    closed = np.vstack([pts, pts[:1]])
    ax.plot(closed[:, 0], closed[:, 1], **{"color": "0.15", "lw": 1.2, **(outline_kw or {})})
    if show_points:
        ax.plot(pts[:, 0], pts[:, 1], ".", color="0.5", ms=2)
    extent = float(np.max(np.ptp(pts, axis=0))) if len(pts) else 1.0
    grasp = grasp_arrays(result)
    xlabel = "x (mm)"
    if grasp is not None:
        c, n, info = grasp
        length = 0.15 * extent if arrow_mm is None else float(arrow_mm)
        nn = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        ax.quiver(c[:, 0], c[:, 1], nn[:, 0] * length, nn[:, 1] * length, angles="xy",
                  scale_units="xy", scale=1.0, zorder=3,
                  **{"color": "tab:blue", "width": 0.006, **(arrow_kw or {})})
        mu = float(info.get("friction") or 0.0)
        if mu > 0:
            half = np.arctan(mu)
            for p, a in zip(c, nn):
                for turn in (-half, half):
                    e = np.array([np.cos(turn) * a[0] - np.sin(turn) * a[1], np.sin(turn) * a[0] + np.cos(turn) * a[1]])
                    ax.plot([p[0], p[0] + 0.8 * length * e[0]], [p[1], p[1] + 0.8 * length * e[1]],
                            color="tab:purple", lw=0.8, zorder=2)
        ax.scatter(c[:, 0], c[:, 1], zorder=4, **{"s": 45, "color": "tab:red", "edgecolors": "k",
                                                  "linewidths": 0.6, **(contact_kw or {})})
        if caption:
            text = _caption(info)
            if text:
                xlabel += "\n" + text
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("y (mm)")
    if title:
        ax.set_title(title)
    ax.grid(True, lw=0.3, alpha=0.5)
    return ax


def plot_sequence(boundaries: Sequence[Any], results: Sequence[Any] | None = None, *,
                  titles: Sequence[str] | None = None, ncols: int | None = None,
                  suptitle: str | None = None, panel_size: float = 3.0, path=None,
                  dpi: int = 150, **grasp_kw):
    """A Figure 4/8-style panel: frames (a), (b), ... side by side, each with its grasp.

    Args:
      boundaries: the frames' boundaries (Boundary, FrameBoundary or (N, 2) mm points).
      results: one grasp per frame (SolveResult, record, or None), or None for outlines.
      titles: panel titles (default "(a)", "(b)", ... ; with ``frame`` numbers if you pass
        them, e.g. ``["(a) frame 0", ...]``).
      ncols: panels per row (default: all in one row up to 4, else 3).
      suptitle: a title over the figure.
      panel_size: inches per panel.
      path: also save the figure here (PNG, :func:`save_figure`).
      dpi: resolution when saving.
      **grasp_kw: passed to :func:`plot_grasp`.

    Returns:
      A ``matplotlib.figure.Figure``.
    """
    require_matplotlib()
    from matplotlib.figure import Figure

    n = len(boundaries)
    if n == 0:
        raise ValueError("plot_sequence needs at least one frame")
    if results is not None and len(results) != n:
        raise ValueError(f"{n} boundaries but {len(results)} results")
    if ncols is None:
        ncols = n if n <= 4 else 3
    nrows = -(-n // ncols)
    fig = Figure(figsize=(panel_size * ncols, panel_size * nrows + 0.4 * bool(suptitle)),
                 layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    letters = string.ascii_lowercase
    for i in range(nrows * ncols):
        ax = axes[i // ncols][i % ncols]
        if i >= n:
            ax.set_axis_off()
            continue
        title = titles[i] if titles is not None else f"({letters[i % 26]})"
        plot_grasp(ax, boundaries[i], None if results is None else results[i], title=title, **grasp_kw)
    if suptitle:
        fig.suptitle(suptitle)
    if path is not None:
        save_figure(fig, path, dpi=dpi)
    return fig


def save_figure(fig, path, *, dpi: int = 150) -> Path:
    """Save a Figure as PNG (folders created).

    Args:
      fig: a matplotlib Figure.
      path: the file.
      dpi: resolution.

    Returns:
      The path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
