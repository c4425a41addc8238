"""The sweep file: read, checked key by key, and expanded into GA configurations.

A sweep file is TOML (docs/sweeps.md): ``[sweep]`` (mode, seeds, base config, chunking),
``[ga]`` (fixed ``GAConfig`` fields over the base), ``[grid]`` (a list of values per
field: the cartesian product) or ``[random]`` (a list to choose from, or a
``{min, max}`` range, per field: ``samples`` seeded draws), and ``[[shapes]]`` (the shape
sources). Besides the GA fields, a configuration has a ``solver`` (:data:`SOLVERS`:
``"ga"`` by default), fixed in ``[sweep]`` or ``[ga]`` or varied like a field, and the grasp
problem's ``fingers`` (k: 2, 3 or 4) and ``friction`` (mu >= 0), fixed in ``[ga]`` or varied
(:data:`PROBLEM_KEYS`; 4 and 0 by default: the paper's problem). A configuration with friction
is planned by the frictional GA (its own defaults: the GA fields are the four frictionless
fingers') or proved, maximises epsilon (eq. 2 is for four frictionless fingers) and keeps the
configuration's separation and robust tolerances (:meth:`SweepSpec.problems`). Every key
is checked before anything runs: an unknown key, a value of the wrong type, an empty grid
or list, or a value out of range raises a :class:`SweepSpecError` that names the key and
the reason. The ranges are ``GAConfig``'s own: every configuration
of the sweep is constructed here.

This module imports no JAX.
"""
from __future__ import annotations

import dataclasses
import glob
import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..configs import file_digest, load_config
from ..configs import names as config_names
from ..configs.sweeps import names as shipped_names
from ..configs.sweeps import path as shipped_path
from ..ga.config import GAConfig, read_toml
from ..problem import FINGERS, GraspProblem

__all__ = [
    "CONFIG_FIELDS",
    "FEASIBILITY_FIELDS",
    "GA_FIELDS",
    "PROBLEM_KEYS",
    "SHAPE_SOURCES",
    "SOLVERS",
    "SOLVER_KEY",
    "Choice",
    "Range",
    "ShapeSpec",
    "SweepSpec",
    "SweepSpecError",
    "load_spec",
    "parse_spec",
]

#: The ``GAConfig`` fields a sweep may fix or vary, and their default values (the type).
GA_FIELDS = {f.name: f.default for f in dataclasses.fields(GAConfig)}
#: The key that picks how a configuration's grasps are planned, and its choices:
#: ``certified.SOLVERS`` (repeated so that this module needs no JAX; a test checks they agree).
SOLVER_KEY, SOLVERS = "solver", ("ga", "exact", "auto")
#: The grasp problem's keys a configuration fixes or varies besides the GA's (which carry the
#: objective, the separation and the tolerances), and their defaults: the paper's contacts.
PROBLEM_KEYS = {"fingers": 4, "friction": 0.0}
#: What a configuration fixes or varies: the GA fields, then the solver and the problem's keys.
CONFIG_FIELDS = (*GA_FIELDS, SOLVER_KEY, *PROBLEM_KEYS)
#: The GA fields that change what is feasible or what is maximised: the problem's.
FEASIBILITY_FIELDS = ("objective", "min_separation_mm", "normal_tolerance_deg", "slide_tolerance_mm")
#: Every field's default (its type), the problem's keys included.
_FIELD_DEFAULTS = {**GA_FIELDS, **PROBLEM_KEYS}
#: The shape sources and the keys each takes besides ``source``, ``name``, ``count``,
#: ``bucket`` and ``window``.
SHAPE_SOURCES = {
    "synthetic": ("seed", "n_sequences", "frames", "spacing_mm"),
    "ctc": ("sequence", "cell", "mm_per_px", "resample_mm", "data_dir"),
    "masks": ("path", "object", "mm_per_px", "resample_mm"),
    "mpeg7": ("classes", "object", "mm_per_px", "resample_mm", "data_dir"),
    "recordings": ("paths", "object", "mm_per_px", "resample_mm", "boundary", "min_points"),
}
_SHAPE_COMMON = ("source", "name", "count", "bucket", "window")
_SWEEP_KEYS = ("name", "mode", "samples", "seed", "seeds", "base", "chunk", "slots", "gap", "gap_max_points",
               SOLVER_KEY)
_TABLES = ("sweep", "ga", "grid", "random", "shapes")
_RANGE_KEYS = ("min", "max", "log", "step")
#: Rows per compiled call by default: large enough that a call's fixed costs vanish,
#: small enough that a killed sweep loses little (docs/sweeps.md, "Chunks").
DEFAULT_CHUNK = 4000
#: Work-pool slots per device by default: with thousands of frames a call, more slots
#: than ``solve_batch``'s 16 vectorise better and the tail costs nothing (docs/sweeps.md).
DEFAULT_SLOTS = 64
#: The largest boundary whose exhaustive optimum a sweep computes by default (points).
DEFAULT_GAP_MAX_POINTS = 512


class SweepSpecError(ValueError):
    """A bad sweep file: the message names the file, the key and the reason.

    Attributes:
      key: the key at fault (``"[grid] crossover_rate"``), or "" for the file itself.
    """

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f"{source}: {key}: {reason}" if key else f"{source}: {reason}")
        self.key = key


@dataclasses.dataclass(frozen=True)
class Choice:
    """A random axis drawn uniformly from a list of values."""

    values: tuple


@dataclasses.dataclass(frozen=True)
class Range:
    """A random axis drawn from [lo, hi]: integers (on a ``step`` grid) when both ends are
    integers, else uniform floats, log-uniform with ``log``."""

    lo: float
    hi: float
    integer: bool
    log: bool = False
    step: int = 1


@dataclasses.dataclass(frozen=True)
class ShapeSpec:
    """One shape source of a sweep (a ``[[shapes]]`` table).

    Attributes:
      source: one of :data:`SHAPE_SOURCES`.
      name: the prefix of its shape ids (``name:index``); unique within the sweep.
      options: the source's own keys (paths resolved against the sweep file's folder).
      count: only the first ``count`` shapes (None: all).
      bucket: ``"common"`` (one bucket for all its shapes: one compile), ``"shape"`` (each
        its own smallest bucket) or a fixed multiple of 64.
      window: the normal smoothing window of ``Boundary.from_points``.
    """

    source: str
    name: str
    options: dict
    count: int | None = None
    bucket: str | int = "common"
    window: int | None = None


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A checked sweep file.

    Attributes:
      source: where it came from (a path, or ``name (jaxgrasp/configs/sweeps/name.toml)``).
      name: the sweep's name.
      mode: ``"grid"`` or ``"random"``.
      samples: the number of random configurations (random mode).
      seed: the sweep's seed: the random draws, and every row's GA key with the row's seed.
      seeds: the GA seeds every configuration runs on every shape with.
      base: the config the sweep starts from (a ``load_config`` spec).
      base_config: the base with the ``[ga]`` table applied.
      axes: each varied field's values (grid: a tuple; random: a :class:`Choice` or
        :class:`Range`), in file order; ``solver`` may be one of them.
      shapes: the shape sources.
      chunk: rows per compiled call.
      slots: work-pool slots per device.
      gap: compute the exhaustive optimum of each shape (and every row's gap to it).
      gap_max_points: shapes with more points get no optimum (gap null).
      data: the file's tables as read, with the base config's fields: the sweep's identity.
      solver: the solver of every configuration unless ``solver`` is an axis (``"ga"``,
        ``"exact"`` or ``"auto"``).
      base_sha256: a SHA-256 of the base config file's text when the sweep was read
        (``configs.file_digest``; None for ``default``): with the package version, part
        of the sweep's identity.
      problem_fields: ``fingers`` and ``friction`` where ``[ga]`` fixes them.
    """

    source: str
    name: str
    mode: str
    samples: int | None
    seed: int
    seeds: tuple[int, ...]
    base: str
    base_config: GAConfig
    axes: dict
    shapes: tuple[ShapeSpec, ...]
    chunk: int
    slots: int
    gap: bool
    gap_max_points: int
    data: dict
    solver: str = "ga"
    base_sha256: str | None = None
    problem_fields: dict = dataclasses.field(default_factory=dict)

    def configurations(self) -> list[GAConfig]:
        """The sweep's configurations in a fixed order: the grid's cartesian product (the
        last axis fastest), or ``samples`` seeded draws.

        Raises:
          SweepSpecError: a combination ``GAConfig`` refuses (naming its keys).
        """
        table = "[grid]" if self.mode == "grid" else "[random]"
        out = []
        for changes in self.changes():
            fields = {k: v for k, v in changes.items() if k in GA_FIELDS}  # (the solver, fingers, friction: not)
            try:
                out.append(self.base_config.replace(**fields))
            except ValueError as err:
                keys = ", ".join(f"{k} = {v!r}" for k, v in changes.items())
                raise SweepSpecError(self.source, f"{table} {keys}", str(err)) from None
        return out

    def problems(self) -> list[GraspProblem]:
        """Each configuration's grasp problem, in order: the config's own (``GAConfig.problem``)
        for four frictionless fingers; with ``fingers`` or ``friction`` changed, that many
        frictional fingers maximising epsilon, with the config's separation and robust
        tolerances (robust force closure under them).

        Raises:
          SweepSpecError: a combination no problem has (two frictionless fingers), the
            paper's objective named beside friction, or a GA field varied beside friction
            (the frictional GA runs its own parameters), naming the keys.
        """
        table = "[grid]" if self.mode == "grid" else "[random]"
        named_objective = "objective" in self.data.get("ga", {})
        out = []
        for changes, cfg in zip(self.changes(), self.configurations()):
            fields = {**PROBLEM_KEYS, **self.problem_fields,
                      **{k: v for k, v in changes.items() if k in PROBLEM_KEYS}}
            if (fields["fingers"], float(fields["friction"])) == (4, 0.0):
                out.append(cfg.problem)
                continue
            where = lambda *names: _keys_at_fault(names, changes, table, self.data.get("ga", {}))
            if cfg.objective == "paper" and ("objective" in changes or named_objective):
                raise SweepSpecError(self.source, where("objective", *PROBLEM_KEYS),
                                     "the paper's objective (eq. 2) is for four frictionless fingers: a "
                                     "configuration with friction maximises epsilon")
            ga_varied = [k for k in changes if k in GA_FIELDS and k not in FEASIBILITY_FIELDS]
            if ga_varied:  # its rows would repeat each other: the frictional GA runs its own defaults
                raise SweepSpecError(self.source, where(*ga_varied, *PROBLEM_KEYS),
                                     "a configuration with friction runs the frictional GA's own parameters (the "
                                     "GA fields are the four frictionless fingers'): vary them in a sweep of its own")
            try:
                out.append(GraspProblem(fingers=fields["fingers"], friction=float(fields["friction"]),
                                        objective="epsilon", normal_tolerance_deg=cfg.normal_tolerance_deg,
                                        slide_tolerance_mm=cfg.slide_tolerance_mm,
                                        min_separation_mm=cfg.min_separation_mm))
            except ValueError as err:
                raise SweepSpecError(self.source, where(*PROBLEM_KEYS), str(err)) from None
        return out

    def solvers(self) -> list[str]:
        """Each configuration's solver (``"ga"``, ``"exact"`` or ``"auto"``), in order."""
        return [changes.get(SOLVER_KEY, self.solver) for changes in self.changes()]

    def changes(self) -> list[dict]:
        """Each configuration as its varied fields (``{field: value}``, the solver among
        them when it is varied), in order."""
        if not self.axes:
            return [{}]
        names = list(self.axes)
        if self.mode == "grid":
            return [dict(zip(names, combo)) for combo in itertools.product(*self.axes.values())]
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x5EED]))
        return [{k: _draw(rng, self.axes[k]) for k in names} for _ in range(self.samples)]

    def digest(self) -> str:
        """A SHA-256 of :attr:`data` (what ``--resume`` compares)."""
        return hashlib.sha256(json.dumps(self.data, sort_keys=True).encode()).hexdigest()


def _keys_at_fault(names, changes: dict, table: str, fixed: dict) -> str:
    """Where a configuration's error lies: those of ``names`` it varies (``[grid] k = v``),
    else those the ``[ga]`` table fixes."""
    varied = [k for k in names if k in changes]
    if varied:
        return f"{table} " + ", ".join(f"{k} = {changes[k]!r}" for k in varied)
    return "[ga] " + ", ".join(k for k in names if k in fixed)


def _draw(rng: np.random.Generator, axis) -> Any:
    if isinstance(axis, Choice):
        return axis.values[int(rng.integers(len(axis.values)))]
    if axis.integer:
        steps = (int(axis.hi) - int(axis.lo)) // axis.step
        return int(axis.lo) + axis.step * int(rng.integers(steps + 1))
    if axis.log:
        v = math.exp(rng.uniform(math.log(axis.lo), math.log(axis.hi)))
    else:
        v = rng.uniform(axis.lo, axis.hi)
    return float(f"{min(max(v, axis.lo), axis.hi):.6g}")  # 6 digits: readable tables, same draws


# ============================================================================ loading
def load_spec(spec: str) -> SweepSpec:
    """A checked sweep from a file or the name of a shipped one (``paper``, ``quick``).

    Args:
      spec: a TOML file, or a shipped name (a name wins only when no such file exists).

    Returns:
      A :class:`SweepSpec` whose every configuration was constructed.

    Raises:
      SweepSpecError: a missing or invalid file, or a bad key (named with the reason).
    """
    file = Path(spec).expanduser()
    source = str(file)
    if not file.exists() and spec in shipped_names():
        file, source = shipped_path(spec), f"{spec} (jaxgrasp/configs/sweeps/{spec}.toml)"
    elif not file.is_file():
        raise SweepSpecError(spec, "", f"sweep file not found (give a TOML file or one of {shipped_names()})")
    try:
        data = read_toml(file)
    except ValueError as err:
        raise SweepSpecError(source, "", str(err)) from None
    return parse_spec(data, source=source, folder=file.parent)


def parse_spec(data: dict, *, source: str = "sweep", folder: Path | None = None) -> SweepSpec:
    """Check a sweep file's tables (see the module docstring) and build the spec.

    Args:
      data: the TOML tables.
      source: the file's name for messages.
      folder: relative paths of shape sources are taken from here (default: the current
        folder).

    Returns:
      A :class:`SweepSpec`; every configuration was constructed (``GAConfig`` checks).

    Raises:
      SweepSpecError: an unknown key or table, a wrong type, an empty grid, list or
        range, or a value out of range.
    """
    err = lambda key, reason: SweepSpecError(source, key, reason)
    for key, value in data.items():
        if key not in _TABLES:
            raise err(key, f"unknown table or key; known: {list(_TABLES)}")
        if key != "shapes" and not isinstance(value, dict):
            raise err(key, f"must be a table ([{key}]), got {_kind(value)}")
    sweep = data.get("sweep", {})
    for key in sweep:
        if key not in _SWEEP_KEYS:
            raise err(f"[sweep] {key}", f"unknown key; known: {list(_SWEEP_KEYS)}")
    get = lambda key, check, default: _checked(sweep, key, check, default, f"[sweep] {key}", err)
    mode = get("mode", ("grid", "random"), "grid")
    samples = get("samples", "int>=1", None)
    if mode == "random" and samples is None:
        raise err("[sweep] samples", "mode = 'random' needs samples = N (the number of configurations)")
    if mode == "grid" and samples is not None:
        raise err("[sweep] samples", "only for mode = 'random' (a grid's size is its product)")
    other = "random" if mode == "grid" else "grid"
    if other in data:
        raise err(f"[{other}]", f"a table of mode = '{other}', but mode = '{mode}'")
    seed = get("seed", "int>=0", 0)
    seeds = _seeds(sweep.get("seeds", 1), err)
    base = get("base", "str", "default")
    try:
        loaded = load_config(base).ga
    except ValueError as e:
        raise err("[sweep] base", f"{e} (a GA config: {', '.join(config_names())} or a TOML file)") from None
    fixed = _ga_table(data.get("ga", {}), "[ga]", loaded, err)
    solver = _fixed_solver(sweep, fixed, err)
    problem_fields = {k: fixed.pop(k) for k in PROBLEM_KEYS if k in fixed}
    try:
        base_config = loaded.replace(**fixed)
    except ValueError as e:
        raise err("[ga]", str(e)) from None
    table = "grid" if mode == "grid" else "random"
    axes_data = data.get(table, {})
    if table in data and not axes_data:
        raise err(f"[{table}]", f"empty {table}: the table has no keys (omit it for the base configuration alone)")
    axes = {}
    for key, value in axes_data.items():
        where = f"[{table}] {key}"
        if key not in CONFIG_FIELDS:
            raise err(where, f"unknown GA field; known: {sorted(CONFIG_FIELDS)}")
        if key in data.get("ga", {}):
            raise err(where, "also given in [ga] (a field is either fixed or varied)")
        if key == SOLVER_KEY and SOLVER_KEY in sweep:
            raise err(where, "also given in [sweep] (a field is either fixed or varied)")
        axes[key] = (_grid_axis if mode == "grid" else _random_axis)(value, key, where, base_config, err)
    shapes = _shape_specs(data.get("shapes", [{"source": "synthetic"}]), folder or Path("."), err)
    gap = get("gap", "bool", all(s.source == "synthetic" for s in shapes))
    spec = SweepSpec(
        source=source, name=get("name", "str", Path(source.split(" ")[0]).stem), mode=mode, samples=samples,
        seed=seed, seeds=seeds, base=base, base_config=base_config, axes=axes, shapes=shapes,
        chunk=get("chunk", "int>=1", DEFAULT_CHUNK), slots=get("slots", "int>=1", DEFAULT_SLOTS), gap=gap,
        gap_max_points=get("gap_max_points", "int>=4", DEFAULT_GAP_MAX_POINTS),
        data={**_plain(data), "base_config": dataclasses.asdict(loaded)}, solver=solver,
        base_sha256=file_digest(base), problem_fields=problem_fields)
    spec.problems()  # every configuration and its problem constructed before anything runs
    return spec


def _seeds(value, err) -> tuple[int, ...]:
    where = "[sweep] seeds"
    if _is_int(value):
        if value < 1:
            raise err(where, f"a count of seeds must be >= 1, got {value}")
        return tuple(range(value))
    if not isinstance(value, list):
        raise err(where, f"wrong type: expected a count or a list of seeds, got {_kind(value)}")
    if not value:
        raise err(where, "empty list: give at least one seed")
    for v in value:
        if not _is_int(v) or v < 0:
            raise err(where, f"seeds must be integers >= 0, got {v!r}")
    if len(set(value)) != len(value):
        raise err(where, f"repeated seeds in {value}")
    return tuple(value)


def _ga_table(table: dict, name: str, base: GAConfig, err) -> dict:
    """The ``[ga]`` table: each key a GA field (or the solver) of the right type, in range
    on its own."""
    for key, value in table.items():
        where = f"{name} {key}"
        if key not in CONFIG_FIELDS:
            raise err(where, f"unknown GA field; known: {sorted(CONFIG_FIELDS)}")
        _ga_value(value, key, where, base, err)
    return dict(table)


def _fixed_solver(sweep: dict, fixed: dict, err) -> str:
    """The solver fixed in ``[sweep]`` or ``[ga]`` (taken out of ``fixed``), else ``"ga"``."""
    if SOLVER_KEY in sweep and SOLVER_KEY in fixed:
        raise err(f"[ga] {SOLVER_KEY}", "also given in [sweep] (give the solver once)")
    if SOLVER_KEY in sweep:
        _ga_value(sweep[SOLVER_KEY], SOLVER_KEY, f"[sweep] {SOLVER_KEY}", None, err)
        return sweep[SOLVER_KEY]
    return fixed.pop(SOLVER_KEY, "ga")


def _ga_value(value, key: str, where: str, base: GAConfig | None, err) -> None:
    """One GA value (or solver, or problem key): of the field's type, and accepted by
    ``GAConfig`` on the base (a solver: one of :data:`SOLVERS`; fingers: one of
    ``problem.FINGERS``; friction: a finite number >= 0; their combination is checked by
    ``SweepSpec.problems``)."""
    if key == SOLVER_KEY:
        if not isinstance(value, str):
            raise err(where, f"wrong type: expected a str, got {_kind(value)} {value!r}")
        if value not in SOLVERS:
            raise err(where, f"out of range: {value!r} is not one of {list(SOLVERS)}")
        return
    if key == "fingers":
        if not _is_int(value) or value not in FINGERS:
            raise err(where, f"out of range: fingers must be one of {list(FINGERS)}, got {value!r}")
        return
    if key == "friction":
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            raise err(where, f"out of range: friction must be a finite number >= 0, got {value!r}")
        return
    default = GA_FIELDS[key]
    if isinstance(default, (bool, str)):
        ok, want = isinstance(value, type(default)), f"a {type(default).__name__}"
    elif isinstance(default, int):
        ok, want = _is_int(value), "an integer"
    else:
        ok, want = _is_number(value), "a number"
    if not ok:
        raise err(where, f"wrong type: expected {want}, got {_kind(value)} {value!r}")
    try:
        base.replace(**{key: value})
    except ValueError as e:
        raise err(where, f"out of range: {e}") from None


def _grid_axis(value, key: str, where: str, base: GAConfig, err) -> tuple:
    if not isinstance(value, list):
        raise err(where, f"wrong type: a grid axis is a list of values, got {_kind(value)} {value!r} "
                         "(a fixed value goes in [ga])")
    if not value:
        raise err(where, "empty grid: the list has no values")
    for v in value:
        _ga_value(v, key, where, base, err)
    if len({json.dumps(v) for v in value}) != len(value):
        raise err(where, f"repeated values in {value}")
    return tuple(value)


def _random_axis(value, key: str, where: str, base: GAConfig, err):
    if isinstance(value, list):
        if not value:
            raise err(where, "empty list: nothing to draw from")
        for v in value:
            _ga_value(v, key, where, base, err)
        return Choice(tuple(value))
    if not isinstance(value, dict) or key == SOLVER_KEY:
        want = "a list of solvers" if key == SOLVER_KEY else "a list of values or a {min, max} range"
        raise err(where, f"wrong type: a random axis is {want}, got {_kind(value)} {value!r}")
    for k in value:
        if k not in _RANGE_KEYS:
            raise err(f"{where}.{k}", f"unknown range key; known: {list(_RANGE_KEYS)}")
    for k in ("min", "max"):
        if k not in value:
            raise err(where, f"a range needs min and max, {k} is missing")
        _ga_value(value[k], key, f"{where}.{k}", base, err)
    lo, hi = value["min"], value["max"]
    if isinstance(lo, str):
        raise err(where, "a range needs numbers; draw strings from a list")
    if lo > hi:
        raise err(where, f"empty range: min {lo!r} > max {hi!r}")
    integer = isinstance(_FIELD_DEFAULTS[key], int) and not isinstance(_FIELD_DEFAULTS[key], bool)
    log = value.get("log", False)
    if not isinstance(log, bool):
        raise err(f"{where}.log", f"wrong type: expected a bool, got {_kind(log)} {log!r}")
    if log and (integer or lo <= 0):
        raise err(f"{where}.log", "a log range needs float ends > 0")
    step = value.get("step", 1)
    if not _is_int(step) or step < 1 or (step != 1 and not integer):
        raise err(f"{where}.step", f"an integer >= 1, for integer fields only; got {step!r}")
    return Range(lo, hi, integer, log, step)


def _shape_specs(value, folder: Path, err) -> tuple[ShapeSpec, ...]:
    tables = [value] if isinstance(value, dict) else value
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise err("[[shapes]]", f"wrong type: a table per shape source, got {_kind(value)}")
    if not tables:
        raise err("[[shapes]]", "empty: give at least one shape source")
    out, names = [], set()
    for i, t in enumerate(tables):
        at = f"[[shapes]] #{i + 1}"
        source = t.get("source")
        if source not in SHAPE_SOURCES:
            raise err(f"{at} source", f"{'missing' if source is None else f'unknown source {source!r}'}; "
                                      f"choose one of {list(SHAPE_SOURCES)}")
        allowed = _SHAPE_COMMON + SHAPE_SOURCES[source]
        for k in t:
            if k not in allowed:
                raise err(f"{at} {k}", f"unknown key for source = '{source}'; known: {list(allowed)}")
        c = lambda k, check, default, t=t, at=at: _checked(t, k, check, default, f"{at} {k}", err)
        name = c("name", "str", source)
        if name in names or ":" in name or not name:
            raise err(f"{at} name", f"{name!r} must be unique, non-empty and without ':' (shape ids are name:index)")
        names.add(name)
        bucket = t.get("bucket", "common")
        if not (bucket in ("common", "shape") or (_is_int(bucket) and bucket > 0 and bucket % 64 == 0)):
            raise err(f"{at} bucket", f"'common', 'shape' or a positive multiple of 64, got {bucket!r}")
        options = {}
        for k in SHAPE_SOURCES[source]:
            if k in t:
                options[k] = _shape_option(t, k, f"{at} {k}", folder, err)
        required = {"masks": "path", "recordings": "paths"}.get(source)
        if required and required not in options:
            raise err(f"{at} {required}", f"source = '{source}' needs {required}")
        out.append(ShapeSpec(source, name, options, c("count", "int>=1", None), bucket, c("window", "int>=1", None)))
    return tuple(out)


_OPTION_CHECKS = {
    "seed": "int>=0", "n_sequences": "int>=1", "frames": "int>=1", "spacing_mm": "num>0", "sequence": "str",
    "cell": "int>=0", "mm_per_px": "num>0", "resample_mm": "num>0", "data_dir": "path", "path": "path",
    "object": ("light", "dark", "auto"), "classes": "strs", "paths": "paths", "boundary": ("subpixel", "pixels"),
    "min_points": "int>=4",
}


def _shape_option(t: dict, k: str, where: str, folder: Path, err):
    v = _checked(t, k, _OPTION_CHECKS[k], None, where, err)
    if k == "object" and v == "auto" and t.get("source") != "recordings":
        raise err(where, "'light' or 'dark' for masks and silhouettes ('auto' is for recordings)")
    if k in ("path", "data_dir"):  # (a glob too: its folder part is resolved the same way)
        resolved = str(v if Path(v).is_absolute() else folder / v)
        if k == "path":
            _check_exists(v, resolved, where, folder, err)
        return resolved
    if k == "paths":
        resolved = [str(p if Path(p).is_absolute() else folder / p) for p in v]
        for given, p in zip(v, resolved):
            _check_exists(given, p, where, folder, err)
        return resolved
    return v


def _check_exists(given: str, path: str, where: str, folder: Path, err) -> None:
    """A shape source's file, folder or glob must name something (refused here, naming the
    sweep file and the key, rather than later by the reader)."""
    pattern = any(c in path for c in "*?[")
    if (glob.glob(path) if pattern else Path(path).exists()):
        return
    said = ("" if Path(given).is_absolute()
            else f" (a relative path is taken from the sweep file's folder: {Path(path).absolute()})")
    what = "no file matches the pattern" if pattern else "no such file or folder:"
    raise err(where, f"{what} {given!r}{said}")


def _checked(table: dict, key: str, check, default, where: str, err):
    """``table[key]`` checked against ``check`` (a kind or a tuple of choices), or ``default``."""
    if key not in table:
        return default
    v = table[key]
    if isinstance(check, tuple):
        if v not in check:
            raise err(where, f"{v!r} is not one of {list(check)}")
        return v
    kinds = {
        "int>=0": (_is_int(v), "an integer", lambda: v >= 0, ">= 0"),
        "int>=1": (_is_int(v), "an integer", lambda: v >= 1, ">= 1"),
        "int>=4": (_is_int(v), "an integer", lambda: v >= 4, ">= 4"),
        "num>0": (_is_number(v), "a number", lambda: math.isfinite(v) and v > 0, "a finite number > 0"),
        "str": (isinstance(v, str), "a string", lambda: True, ""),
        "path": (isinstance(v, str), "a path (string)", lambda: bool(v), "a non-empty path"),
        "bool": (isinstance(v, bool), "true or false", lambda: True, ""),
        "strs": (isinstance(v, str) or (isinstance(v, list) and all(isinstance(s, str) for s in v)),
                 "a string or a list of strings", lambda: bool(v), "not empty"),
        "paths": (isinstance(v, list) and all(isinstance(s, str) for s in v), "a list of paths (strings)",
                  lambda: bool(v), "not empty"),
    }
    ok, want, in_range, range_text = kinds[check]
    if not ok:
        raise err(where, f"wrong type: expected {want}, got {_kind(v)} {v!r}")
    if not in_range():
        raise err(where, f"out of range: must be {range_text}, got {v!r}")
    return v


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _kind(v) -> str:
    return {bool: "a bool", int: "an integer", float: "a float", str: "a string", list: "a list",
            dict: "a table"}.get(type(v), type(v).__name__)


def _plain(x):
    """The TOML data as JSON values (dates as strings): what ``sweep.json`` stores."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_plain(v) for v in x]
    return x if isinstance(x, (str, int, float, bool)) or x is None else str(x)
