"""The package's public surface: every exported name resolves, the layers that need no JAX
do not start it, and no module (nor an experiment) reaches into another's private names."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import jaxgrasp as jg

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxgrasp"

#: The names docs/design.md promises at the top level.
DESIGN_NAMES = {"Boundary", "pad_boundaries", "form_closure", "accessibility_closure", "epsilon_quality",
                "paper_objective", "GAConfig", "solve", "solve_batch", "exhaustive", "track", "synthetic_suite"}


def test_every_exported_name_resolves():
    assert DESIGN_NAMES <= set(jg.__all__)
    for name in jg.__all__:
        assert getattr(jg, name) is not None, name
    assert callable(jg.exhaustive) and callable(jg.solve) and callable(jg.ga.polish)
    for package in (jg.ga, jg.vision):
        for name in package.__all__:
            assert getattr(package, name) is not None, f"{package.__name__}.{name}"


def test_subpackages_are_attributes_of_the_package():
    assert callable(jg.vision.segment) and callable(jg.vision.load_frames)
    assert callable(jg.vision.boundaries_from_frames)
    assert callable(jg.datasets.read_silhouette)
    with pytest.raises(AttributeError, match="no attribute"):
        jg.not_a_name  # noqa: B018


@pytest.mark.parametrize("module", ["jaxgrasp", "jaxgrasp.results", "jaxgrasp.ga.config", "jaxgrasp.vision.units"])
def test_layers_without_jax_do_not_start_it(module):
    code = f"import sys, {module}; assert 'jax' not in sys.modules, sorted(m for m in sys.modules if 'jax' in m)"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def _private_imports(path: Path) -> list[str]:
    """``from .x import _y`` and ``from jaxgrasp.x import _y`` (a private name of another module)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("jaxgrasp")):
            found += [f"{path.relative_to(ROOT)}:{node.lineno} {alias.name}" for alias in node.names
                      if alias.name.startswith("_") and not alias.name.startswith("__")]
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            owner = node.value
            if isinstance(owner, ast.Name) and owner.id in ("jg", "jaxgrasp"):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {owner.id}.{node.attr}")
    return found


def test_no_module_imports_another_modules_private_name():
    found = [hit for path in sorted(PACKAGE.rglob("*.py")) for hit in _private_imports(path)]
    assert found == []


def test_experiments_use_only_public_names():
    found = [hit for path in sorted((ROOT / "experiments").glob("*.py")) for hit in _private_imports(path)]
    assert found == []
