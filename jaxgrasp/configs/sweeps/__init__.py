"""The sweep files shipped with the package, by name (``jaxgrasp sweep paper``).

``paper`` is a grid around the paper's GA over its 200 synthetic shapes; ``quick`` a
minute-long grid for trying the command; ``realtime`` the sweep that chose
``configs/realtime.toml``; ``solvers`` the GA against the exact solver, with and without
robust closure; ``friction`` the proven best grasp of 2, 3 and 4 fingers at three
frictions. The format is docs/sweeps.md.

>>> names()
['friction', 'paper', 'quick', 'realtime', 'solvers']
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path


def names() -> list[str]:
    """The names of the shipped sweep files."""
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))


def path(name: str) -> Path:
    """The file of a shipped sweep (``paper``, ``quick``, ``realtime``).

    Raises:
      ValueError: no shipped sweep has that name.
    """
    file = resources.files(__name__) / f"{name}.toml"
    if not file.is_file():
        raise ValueError(f"no shipped sweep named {name!r}; shipped: {names()}")
    return Path(str(file))
