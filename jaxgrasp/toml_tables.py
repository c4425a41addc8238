"""TOML config files read into frozen dataclasses: the one reader of the project's config
files and the one check of a table's keys (``GAConfig``, ``GraspProblem``, ``TrackConfig``).

This module imports no JAX.
"""
from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

__all__ = ["check_table_keys", "dataclass_from_table", "read_toml"]


def read_toml(path) -> dict:
    """The tables of a TOML file: the one reader of the project's config files.

    Raises:
      ValueError: a missing or unreadable file, or invalid TOML (the message names it).
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"config file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"cannot read config {path}: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"config {path} is not valid TOML: {err}") from None


def dataclass_from_table(cls, data: dict, source: str, table: str):
    """A frozen config dataclass from a TOML table: unknown keys and bad values raise a
    ValueError that starts with ``source`` and names the ``table`` ("GA", "[track]")."""
    check_table_keys(cls, data, source, table)
    try:
        return cls(**data)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{source}: {err}") from None


def check_table_keys(cls, data: dict, source: str, table: str) -> None:
    """Refuse keys of a TOML table that are not fields of the dataclass ``cls``: a
    ValueError that starts with ``source``, names the ``table`` and lists the known keys."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{source}: unknown {table} key(s) {unknown}; known keys: {sorted(names)}")
