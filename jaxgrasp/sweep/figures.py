"""Figures of a sweep's rows: quality against time with the Pareto front (the trade-off of
the paper's Figure 9), and the gap to the optimum against each swept parameter.

    tradeoff.png  one point per configuration: mean GA seconds per shape run against mean
                  quality, the Pareto front as a step line, the best by quality and by time
    gaps.png      one panel per swept parameter: the gap's median and interquartile range
                  per value, over configurations x shapes x seeds

The data each figure draws comes from :func:`tradeoff_data` and :func:`gap_data` (pure,
no matplotlib); the figure functions return it, so tests check what is drawn. Quality and
the front are the summary's (:func:`summary.summarize`), so the figure and
``summary.json`` agree. Rows are dicts as read back from ``rows.jsonl``
(``table.iter_lines``).

matplotlib is optional (the ``plot`` extra): it is imported inside the functions, and the
figures are ``matplotlib.figure.Figure`` s on an Agg canvas (no pyplot, no global backend,
no display). A PNG is rendered to memory and written whole or not at all.
"""
from __future__ import annotations

import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from ..atomic import write_bytes
from ..results import writing
from .spec import CONFIG_FIELDS, FEASIBILITY_FIELDS, GA_FIELDS
from .summary import summarize

__all__ = [
    "GAPS_FILE",
    "TRADEOFF_FILE",
    "gap_data",
    "gap_figure",
    "short_label",
    "swept_params",
    "tradeoff_data",
    "tradeoff_figure",
    "write_figures",
]

TRADEOFF_FILE, GAPS_FILE = "tradeoff.png", "gaps.png"

INSTALL_HINT = ("sweep figures need matplotlib, which is not installed: "
                "pip install 'jaxgrasp[plot]' (or pip install matplotlib)")

#: Short names of the GA fields for point labels (a field not listed keeps its name).
SHORT_NAMES = {
    "generation_size": "m", "crossover_rate": "pc", "mutation_rate": "pm", "max_generations": "gens",
    "stall_generations": "stall", "gain_tol": "tol", "elitism": "elit", "encoding": "enc", "selection": "sel",
    "min_separation_mm": "sep", "travel_weight": "travel", "polish": "polish", "gene_sampling": "genes",
    "objective": "obj", "normal_tolerance_deg": "ntol", "slide_tolerance_mm": "stol", "fingers": "k", "friction": "mu",
}


def _matplotlib():
    """The ``Figure`` class and the Agg canvas, or an ImportError with the install command."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return Figure, FigureCanvasAgg


def _fmt(v) -> str:
    """A parameter value or a number in a few characters (0.12, 2000, 6.8e+03, paper)."""
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def swept_params(rows: Iterable[Mapping]) -> list[str]:
    """The GA fields (and the solver) whose value varies among the rows, in ``GAConfig``
    order, the solver last.

    >>> swept_params([{"crossover_rate": 0.8, "mutation_rate": 0.1},
    ...               {"crossover_rate": 1.0, "mutation_rate": 0.1}])
    ['crossover_rate']
    """
    seen: dict[str, set] = {}
    for r in rows:
        # a frictional row's GA columns are the frictional GA's own: not what the sweep varied
        frictional = r.get("friction", 0.0) != 0
        for name in CONFIG_FIELDS:
            if name in r and not (frictional and name in GA_FIELDS and name not in FEASIBILITY_FIELDS):
                seen.setdefault(name, set()).add(repr(r[name]))  # repr: 1 and True stay apart
    return [name for name in CONFIG_FIELDS if len(seen.get(name, ())) > 1]


def short_label(changes: Mapping) -> str:
    """A configuration's changed parameters in a few characters.

    >>> short_label({"crossover_rate": 0.8, "stall_generations": 500})
    'pc 0.8, stall 500'
    """
    return ", ".join(f"{SHORT_NAMES.get(k, k)} {_fmt(v)}" for k, v in changes.items()) or "base"


def _changes(rows: Sequence[Mapping], params: list[str]) -> list[dict]:
    """Each configuration's values of the swept parameters, indexed by configuration number
    (what ``summarize`` takes as ``changes``; every row of a configuration has the same)."""
    first: dict[int, Mapping] = {}
    for r in rows:
        first.setdefault(int(r["config"]), r)
    out = [{} for _ in range(max(first) + 1)] if first else []
    for c, r in first.items():
        out[c] = {p: r.get(p) for p in params}
    return out


def _time_scale(seconds: list[float]) -> tuple[float, str]:
    """(factor, unit) that shows the times as numbers near 1 to 1000."""
    top = max(seconds, default=1.0)
    if top < 1e-3:
        return 1e6, "µs"
    if top < 1.0:
        return 1e3, "ms"
    return 1.0, "s"


def tradeoff_data(rows: Sequence[Mapping]) -> dict:
    """What the trade-off figure draws: one point per configuration, the Pareto front, the
    best by quality and by time.

    Quality is the summary's: with a gap on every row, ``1 - mean gap`` (the mean of
    score / optimum, an infeasible row counting 0; 1 is optimal); otherwise the mean score
    of the feasible rows (the objective, as in the paper's Figure 9). Time is the mean
    seconds of GA solve per row (one shape and seed; compile excluded).

    Args:
      rows: the sweep's rows.

    Returns:
      A dict: ``quality`` ("gap" or "score"), ``y_label``, ``points`` (per configuration:
      ``config``, ``changes``, ``label``, ``rows``, ``seconds``, ``y``, ``y_q25``,
      ``y_q75`` over its rows; only configurations with a quality), ``front`` (the Pareto
      configurations, fastest first), ``best_by_quality``, ``best_by_time`` (a
      configuration or None) and ``left_out`` (configurations without a feasible row).

    Raises:
      ValueError: no rows.
    """
    if not rows:
        raise ValueError("no rows to plot")
    params = swept_params(rows)
    summary = summarize(list(rows), _changes(rows, params), [])
    by_gap = summary["quality"] == "gap"
    per_row: dict[int, list[float]] = {}
    for r in rows:
        if by_gap:
            per_row.setdefault(int(r["config"]), []).append(1.0 - float(r["gap"]))
        elif r.get("feasible") and r.get("score") is not None:
            per_row.setdefault(int(r["config"]), []).append(float(r["score"]))
    points, left_out = [], []
    for e in summary["configs"]:
        y = (1.0 - e["mean_gap"]) if by_gap else e["mean_score"]
        if y is None or e["config"] not in per_row:
            left_out.append(e["config"])
            continue
        q25, q75 = np.percentile(per_row[e["config"]], [25, 75])
        points.append({"config": e["config"], "changes": e["changes"], "label": short_label(e["changes"]),
                       "rows": e["rows"], "seconds": e["mean_seconds"], "y": y, "y_q25": float(q25),
                       "y_q75": float(q75)})
    shown = {p["config"] for p in points}
    objectives = {str(r.get("objective")) for r in rows}
    if by_gap:
        y_label = "mean score / exhaustive optimum (1 = optimal, infeasible = 0)"
    elif objectives == {"paper"}:
        y_label = "mean objective (paper eq. 2) of feasible rows"
    elif objectives == {"epsilon"}:
        y_label = "mean epsilon (Ferrari-Canny) of feasible rows"
    else:
        y_label = "mean score of feasible rows (each configuration's objective)"

    def first(key):  # the summary's best that is drawn (not a configuration without a feasible row)
        return next((c for c in summary[key] if c in shown), None)

    return {"quality": summary["quality"], "y_label": y_label, "points": points,
            "front": [c for c in summary["pareto"] if c in shown],
            "best_by_quality": first("best_by_quality"), "best_by_time": first("best_by_time"),
            "left_out": left_out}


#: A numeric parameter with more distinct values than this (a random sweep) is drawn in
#: :data:`BINS` bins of equal count, each at its median value.
MAX_VALUES, BINS = 12, 8


def _value_order(values: Iterable) -> tuple[list, bool]:
    """The distinct values in axis order, and whether the axis is categorical."""
    distinct = list({repr(v): v for v in values}.values())
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct)
    return (sorted(distinct), False) if numeric else (sorted(distinct, key=str), True)


def _panel(pairs: list[tuple]) -> dict:
    """One panel's statistics of (parameter value, y) pairs: per value, or per bin when a
    numeric parameter has more than :data:`MAX_VALUES` values."""
    values, categorical = _value_order(v for v, _ in pairs)
    edges = None
    if categorical or len(values) <= MAX_VALUES:
        groups: dict[str, list[float]] = {}
        for v, y in pairs:
            groups.setdefault(repr(v), []).append(y)
        keyed = [(v, groups[repr(v)]) for v in values]
    else:
        edges = np.quantile(np.asarray(values, float), np.linspace(0, 1, BINS + 1))  # over distinct values
        xs, ys = (np.array(a, float) for a in zip(*pairs))
        which = np.clip(np.searchsorted(edges, xs, side="right") - 1, 0, BINS - 1)
        keyed = [(float(np.median(xs[which == b])), ys[which == b].tolist()) for b in range(BINS)
                 if (which == b).any()]
    stats = [np.percentile(ys, [25, 50, 75]) for _, ys in keyed]
    return {"values": [v for v, _ in keyed], "categorical": categorical,
            "bins": None if edges is None else edges.tolist(), "n": [len(ys) for _, ys in keyed],
            "q25": [float(q[0]) for q in stats], "median": [float(q[1]) for q in stats],
            "q75": [float(q[2]) for q in stats]}


def gap_data(rows: Sequence[Mapping], params: Sequence[str] | None = None) -> dict:
    """What the gap figure draws: per parameter and value, the median and interquartile
    range of the gap over every row with that value (configurations x shapes x seeds).
    A numeric parameter with more than :data:`MAX_VALUES` values (a random sweep) is
    grouped in :data:`BINS` bins of equal count instead.

    Without a gap on any row (``gap = false``, or every shape over ``gap_max_points``) it
    is the score of the feasible rows instead (``metric`` says which).

    Args:
      rows: the sweep's rows.
      params: the parameters (row columns) to draw; default :func:`swept_params`. With
        none, one panel over all rows.

    Returns:
      A dict: ``metric`` ("gap" or "score"), ``rows`` (the rows drawn), ``left_out`` (rows
      without a gap, or infeasible rows for the score), ``params`` (name -> ``values``,
      ``categorical``, ``n``, ``median``, ``q25``, ``q75``: lists in axis order; ``bins``:
      None, or the bin edges when the values are binned, each value then a bin's median).

    Raises:
      ValueError: no rows, or a parameter no row has.
    """
    if not rows:
        raise ValueError("no rows to plot")
    params = swept_params(rows) if params is None else list(params)
    unknown = [p for p in params if not any(p in r for r in rows)]
    if unknown:
        raise ValueError(f"no row has {', '.join(unknown)}; swept parameters: {', '.join(swept_params(rows)) or 'none'}")
    by_gap = any(r.get("gap") is not None for r in rows)
    if by_gap:
        used = [(r, float(r["gap"])) for r in rows if r.get("gap") is not None]
    else:
        used = [(r, float(r["score"])) for r in rows if r.get("feasible") and r.get("score") is not None]
    out = {p: _panel([(r.get(p), y) for r, y in used]) for p in params}
    if not params:  # no parameter varies: one panel of every row
        out["all rows"] = _panel([("all rows", y) for _, y in used])
    return {"metric": "gap" if by_gap else "score", "rows": len(used), "left_out": len(rows) - len(used),
            "params": out}


def _log_x(ax) -> None:
    """A logarithmic x axis with labels on the decades only (minor labels crowd a short span)."""
    from matplotlib.ticker import NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())


def _save(fig, canvas_class, path, dpi: int) -> Path:
    """Render the figure as PNG in memory, then write it atomically (folders created)."""
    path = Path(path)
    canvas_class(fig)  # the Agg canvas, without touching pyplot's global backend
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    with writing(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, buf.getvalue())
    return path


def tradeoff_figure(rows: Sequence[Mapping], path, *, dpi: int = 150) -> dict:
    """Quality against time per configuration, with its Pareto front (the paper's Figure 9
    trade-off of a better grasp in more time against a worse one in less).

    Each configuration is a point at (mean GA seconds per shape run, mean quality) with a
    bar over its rows' interquartile range; the Pareto front (no configuration better and
    faster) is a step line through its highlighted points, each labelled with its number;
    the best by quality (a star) and the best by time (a diamond) are named in the legend
    below the axes with their changed parameters, quality and time. The time axis is in
    µs, ms or s, logarithmic when the times span more than a decade.

    Args:
      rows: the sweep's rows.
      path: the PNG to write.
      dpi: resolution.

    Returns:
      :func:`tradeoff_data` of the rows, with ``path``.

    Raises:
      ImportError: no matplotlib (the message says how to install it).
      ValueError: no rows.
      OutputError: the file cannot be written.
    """
    Figure, canvas_class = _matplotlib()
    data = tradeoff_data(rows)
    pts = data["points"]
    scale, unit = _time_scale([p["seconds"] for p in pts])
    fig = Figure(figsize=(7.5, 6.2), layout="constrained")
    ax = fig.subplots()
    x = np.array([p["seconds"] * scale for p in pts])
    y = np.array([p["y"] for p in pts])
    if pts:
        ax.vlines(x, [p["y_q25"] for p in pts], [p["y_q75"] for p in pts], color="0.75", lw=1, zorder=1,
                  label="interquartile range over shapes x seeds")
        ax.scatter(x, y, s=18, color="tab:blue", zorder=2, label="configuration (mean)")
    where = {p["config"]: i for i, p in enumerate(pts)}
    front = [where[c] for c in data["front"]]
    if front:
        ax.step(x[front], y[front], where="post", color="tab:red", lw=1.5, zorder=3)
        ax.scatter(x[front], y[front], s=48, facecolor="none", edgecolor="tab:red", lw=1.5, zorder=4,
                   label=f"Pareto front ({len(front)})")
    if len(x) and x.min() > 0 and x.max() / x.min() > 10:
        _log_x(ax)
    q, t = data["best_by_quality"], data["best_by_time"]
    # the best get their own markers and their labels in the legend below the axes: no note
    # hides a point however the configurations lie
    marks = [(q, "best by quality" + (" and by time" if q == t else ""), "*", 190, "gold")]
    if t != q:
        marks.append((t, "best by time", "D", 60, "tab:green"))
    for c, what, marker, size, color in marks:
        if c is None:
            continue
        i = where[c]
        quality = f"mean gap {100 * (1 - y[i]):.3g} %" if data["quality"] == "gap" else _fmt(y[i])
        ax.scatter(x[i], y[i], marker=marker, s=size, color=color, edgecolor="black", lw=0.8, zorder=5,
                   label=f"{what}: #{c} {pts[i]['label']} ({quality} in {_fmt(x[i])} {unit})")
    for i in front:
        ax.annotate(f"#{pts[i]['config']}", (x[i], y[i]), xytext=(5, -11), textcoords="offset points",
                    fontsize=7, color="tab:red")
    proved = any(r.get("solver") == "exact" for r in rows)  # then a point's time may be a proof's
    ax.set_xlabel(f"mean {'GA or proof' if proved else 'GA'} time per shape run ({unit}, compile excluded)")
    ax.set_ylabel(data["y_label"])
    title = f"{len(pts)} configurations: quality against time"
    if data["left_out"]:
        title += f" ({len(data['left_out'])} without a feasible row not shown)"
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if pts:
        fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", fontsize=8, frameon=False)
    _save(fig, canvas_class, path, dpi)
    return {**data, "path": Path(path)}


def gap_figure(rows: Sequence[Mapping], path, params: Sequence[str] | None = None, *, dpi: int = 150) -> dict:
    """The gap to the exhaustive optimum against each swept parameter: one panel per
    parameter, its values on x (categorical for strings and booleans, logarithmic for
    positive numbers over more than a decade), the median gap with its interquartile
    range over every row of that value (configurations x shapes x seeds) on y. A random
    sweep's numeric parameter is drawn in bins of equal count (:func:`gap_data`).

    Without a gap on any row, the panels show the score of the feasible rows instead, and
    the title says so.

    Args:
      rows: the sweep's rows.
      path: the PNG to write.
      params: the parameters to draw (default: those that vary among the rows).
      dpi: resolution.

    Returns:
      :func:`gap_data` of the rows, with ``path``.

    Raises:
      ImportError: no matplotlib (the message says how to install it).
      ValueError: no rows, or a parameter no row has.
      OutputError: the file cannot be written.
    """
    Figure, canvas_class = _matplotlib()
    from matplotlib.ticker import PercentFormatter

    data = gap_data(rows, params)
    panels = data["params"]
    ncols = min(3, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(3.4 * ncols + 0.4, 2.9 * nrows + 0.7), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    by_gap = data["metric"] == "gap"
    for k, ax in enumerate(axes.flat):
        if k >= len(panels):
            ax.set_axis_off()
            continue
        name, p = list(panels.items())[k]
        med, q25, q75 = (np.array(p[key]) for key in ("median", "q25", "q75"))
        x = np.arange(len(p["values"])) if p["categorical"] else np.array(p["values"], float)
        ax.errorbar(x, med, yerr=[med - q25, q75 - med], fmt="o" if p["categorical"] else "o-", ms=4, capsize=3,
                    lw=1, color="tab:blue")
        if p["categorical"]:
            ax.set_xticks(x, [_fmt(v) for v in p["values"]], rotation=30 if len(x) > 4 else 0)
            ax.set_xlim(-0.5, len(x) - 0.5)
        elif x.min() > 0 and x.max() / x.min() > 10:
            _log_x(ax)
        if by_gap:
            ax.yaxis.set_major_formatter(PercentFormatter(xmax=1.0))
        ax.set_xlabel(name if p["bins"] is None else f"{name} ({len(p['values'])} bins, at their medians)")
        if k % ncols == 0:
            ax.set_ylabel("gap to optimum" if by_gap else "score (feasible rows)")
        ax.grid(True, alpha=0.3)
    if by_gap:
        title = f"gap to the exhaustive optimum: median and interquartile range over {data['rows']} rows"
        if data["left_out"]:
            title += f"\n({data['left_out']} rows without an optimum left out)"
    else:
        title = (f"no row has an exhaustive optimum (gap off or shapes too large): the objective instead,\n"
                 f"median and interquartile range of the score over {data['rows']} feasible rows")
    if list(panels) == ["all rows"]:
        title += "\n(no parameter varies)"
    fig.suptitle(title, fontsize=9)
    _save(fig, canvas_class, path, dpi)
    return {**data, "path": Path(path)}


def write_figures(rows: Sequence[Mapping], folder, *, dpi: int = 150) -> list[Path]:
    """Write both figures of a sweep's rows into its folder: :data:`TRADEOFF_FILE` and
    :data:`GAPS_FILE`.

    Args:
      rows: the sweep's rows.
      folder: the output folder (created if needed).
      dpi: resolution.

    Returns:
      The files written (none without rows).

    Raises:
      ImportError: no matplotlib (the message says how to install it).
      OutputError: a file cannot be written.
    """
    if not rows:
        return []
    folder = Path(folder)
    return [tradeoff_figure(rows, folder / TRADEOFF_FILE, dpi=dpi)["path"],
            gap_figure(rows, folder / GAPS_FILE, dpi=dpi)["path"]]
