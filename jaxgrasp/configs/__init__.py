"""The configurations shipped with the package, by name, and the loader of config files.

A config file is TOML with a ``[ga]`` table (``GAConfig`` fields), an optional
``[problem]`` table (``GraspProblem`` fields: what a feasible grasp is, replacing the
``[ga]`` table's objective, tolerances and separation; each key in one table only) and an
optional ``[track]`` table (``TrackConfig`` fields: the warm-frame policy), or GA keys at
the top level. The package ships ``paper`` (the paper's GA) and ``realtime`` (a GA for camera frame
rates); ``default`` is ``GAConfig()``.

>>> load_config("paper").ga == GAConfig.paper()
True
>>> sorted(names())
['default', 'paper', 'realtime']
"""
from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path
from typing import NamedTuple

from ..ga.config import CONFIG_TABLES, GAConfig, config_tables, read_toml


class LoadedConfig(NamedTuple):
    """A GA config and its tracking policy, and where they came from."""

    ga: GAConfig
    track: "TrackConfig"  # noqa: F821 (regrasp.TrackConfig, imported when loaded)
    source: str


def names() -> list[str]:
    """The names ``load_config`` accepts besides a path: ``default`` and the shipped files."""
    return ["default"] + sorted(p.name[:-5] for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))


def path(name: str) -> Path:
    """The file of a shipped config (``paper``, ``realtime``)."""
    file = resources.files(__name__) / f"{name}.toml"
    if not file.is_file():
        raise ValueError(f"no shipped config named {name!r}; shipped: {names()[1:]}")
    return Path(str(file))


def _config_file(spec: str) -> tuple[Path, str]:
    """The TOML file a spec names (a path, else a shipped name) and how to describe it."""
    file = Path(spec).expanduser()
    source = str(file)
    if not file.exists() and spec in names():
        file, source = path(spec), f"{spec} (jaxgrasp/configs/{spec}.toml)"
    elif not file.is_file():
        raise ValueError(f"config file not found: {spec} (give a TOML file or one of {', '.join(names())})")
    return file, source


def file_digest(spec: str | None = None) -> str | None:
    """A SHA-256 of the text of the file a config spec names (None for ``default``): part
    of a run's identity, so that an edited config file is not resumed as the same one.

    >>> file_digest("default") is None, len(file_digest("paper"))
    (True, 64)
    """
    if spec is None or spec == "default":
        return None
    return hashlib.sha256(_config_file(spec)[0].read_bytes()).hexdigest()


def ga_keys(spec: str | None = None) -> frozenset:
    """The ``[ga]`` and ``[problem]`` keys a config spec's file names (none for
    ``default``): e.g. whether it gives ``slide_tolerance_mm`` itself.

    >>> sorted(ga_keys("paper") & {"slide_tolerance_mm", "normal_tolerance_deg"})
    ['normal_tolerance_deg', 'slide_tolerance_mm']
    >>> "slide_tolerance_mm" in ga_keys("realtime"), ga_keys("default")
    (False, frozenset())
    """
    if spec is None or spec == "default":
        return frozenset()
    data = read_toml(_config_file(spec)[0])
    if not set(CONFIG_TABLES) & set(data):
        return frozenset(data)
    return frozenset(data.get("ga", {})) | frozenset(data.get("problem", {}))


def load_config(spec: str | None = None) -> LoadedConfig:
    """A GA config and its tracking policy from a name or a TOML file.

    Args:
      spec: None or ``"default"`` (``GAConfig()``, ``TrackConfig()``), the name of a
        shipped config (``"paper"``, ``"realtime"``), or the path of a TOML file. A name
        wins over a file of the same name only when no such file exists.

    Returns:
      ``LoadedConfig(ga, track, source)``.

    Raises:
      ValueError: a missing file, invalid TOML, unknown tables or keys, or values out of
        range; the message names the file once.
    """
    from ..regrasp import TrackConfig

    if spec is None or spec == "default":
        return LoadedConfig(GAConfig(), TrackConfig(), "default (GAConfig())")
    file, source = _config_file(spec)
    data = read_toml(file)
    where = f"config {file}"
    ga, problem, track = config_tables(data, str(file))
    config = GAConfig.from_dict(ga, source=where).with_problem_table(problem, ga, where)
    return LoadedConfig(config, TrackConfig.from_dict(track, source=where), source)
