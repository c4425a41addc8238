"""The documentation says what the code does: the README's Python runs as it stands, every
record field has its unit in docs/design.md, the exit statuses are the command's, every
cited design document exists, and the package carries its license."""
from __future__ import annotations

import ast
import builtins
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from jaxgrasp import results as R

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DESIGN = ROOT / "docs" / "design.md"


def python_blocks(text: str) -> list[str]:
    """The bodies of the ```python fenced blocks of a Markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```\s*$", text, flags=re.DOTALL | re.MULTILINE)


def section(text: str, heading: str) -> str:
    """The text under a ``## heading`` up to the next ``## ``."""
    start = text.index(f"\n## {heading}\n")
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


def undefined_names(code: str) -> set[str]:
    """Names a block reads that it neither assigns, imports nor gets from builtins."""
    tree = ast.parse(code)
    bound, read = set(dir(builtins)), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            (bound if isinstance(node.ctx, (ast.Store, ast.Del)) else read).add(node.id)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            bound.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            bound.add(node.name)
        elif isinstance(node, ast.arg):
            bound.add(node.arg)
    return read - bound


def test_readme_python_is_self_contained():
    """The library snippet defines every name it uses (it once used points_mm and p0..p2
    without defining them)."""
    text = README.read_text(encoding="utf-8")
    assert python_blocks(section(text, "The library")), "no ```python block under '## The library'"
    code = "\n".join(python_blocks(text))
    compile(code, "README.md", "exec")
    assert undefined_names(code) == set()


@pytest.mark.slow
def test_readme_python_runs(tmp_path):
    """Every ```python block of the README, in order, in a fresh interpreter (~30 s: compiling)."""
    code = "\n".join(python_blocks(README.read_text(encoding="utf-8")))
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=900,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-4000:]


def documented_fields(text: str) -> set[str]:
    """The field names of the first column of the records table of docs/design.md."""
    table = section(text, "Records: fields, units and frames")
    return set(re.findall(r"^\| `([a-z_0-9]+)` \|", table, flags=re.MULTILINE))


def test_every_record_field_has_its_unit():
    text = DESIGN.read_text(encoding="utf-8")
    fields = documented_fields(text)
    assert set(R.RECORD_KEYS) | set(R.EXTRA_KEYS) | {"feasible"} <= fields, (
        sorted(set(R.RECORD_KEYS) | set(R.EXTRA_KEYS) - fields))
    rows = {line.split("|")[1].strip(" `"): line for line in section(text, "Records: fields, units and frames")
            .splitlines() if line.startswith("| `")}
    for key in ("contacts_px", "contacts_mm", "normals", "objective", "epsilon", "seconds", "travel_mm"):
        assert re.search(r"\b(mm|pixels|seconds|unit-free)\b", rows[key]), rows[key]
    assert "mm" in rows["objective"] and "unit-free" in rows["epsilon"] and "down" in rows["contacts_px"]
    flat = re.compile(r"^(x|y)[1-4](_mm)?$|^n(x|y)[1-4]$")
    for column in R.CSV_COLUMNS:
        assert column in fields or flat.match(column), column
    for names in ("x1, y1 .. x4, y4", "x1_mm, y1_mm .. x4_mm, y4_mm", "nx1, ny1 .. nx4, ny4"):
        assert names in text
    # the README names the frames and links the table
    readme = README.read_text(encoding="utf-8")
    assert "docs/design.md#records-fields-units-and-frames" in readme and "y **up**" in readme


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^a-z0-9 _-]", "", heading.strip().lower()).replace(" ", "-")


def test_readme_links_resolve():
    readme = README.read_text(encoding="utf-8")
    for path, anchor in re.findall(r"\]\(([\w./-]+\.md|LICENSE)(?:#([\w-]+))?\)", readme):
        target = ROOT / path
        assert target.is_file(), path
        if anchor:
            headings = re.findall(r"^#+ (.+)$", target.read_text(encoding="utf-8"), flags=re.MULTILINE)
            assert anchor in {slug(h) for h in headings}, f"{path}#{anchor}"


def test_exit_statuses_are_the_commands():
    """The README's exit-status table lists exactly the statuses the command returns."""
    from jaxgrasp import cli

    statuses = {getattr(cli, name) for name in cli.__all__ if name.startswith("EXIT_")}
    text = README.read_text(encoding="utf-8")
    block = text[text.index("- **Exit status**"):text.index("- **Reruns**")]
    listed = {int(n) for n in re.findall(r"^\s*\| (\d+) \|", block, flags=re.MULTILINE)}
    assert listed == statuses == {0, 2, 3, 4, 130, 143}
    assert "SIGINT" in block and "SIGTERM" in block
    reruns = text[text.index("- **Reruns**"):]
    reruns = reruns[:reruns.index("\n\n")]
    assert "--resume" in reruns and "--overwrite" in reruns and "exit 2" in reruns


def test_design_citations_point_to_docs_design_md():
    """Modules cite the design document by a path that exists (there is no upper-case one)."""
    missing = "DESIGN" + ".md"  # spelt apart, so that this file does not cite it
    assert DESIGN.is_file() and not (ROOT / missing).exists()
    cited = []
    for folder in ("jaxgrasp", "tests", "experiments", "docs", "configs"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix in (".py", ".md", ".toml") and missing in path.read_text(encoding="utf-8"):
                cited.append(str(path.relative_to(ROOT)))
    if missing in README.read_text(encoding="utf-8"):
        cited.append("README.md")
    assert cited == []
    text = DESIGN.read_text(encoding="utf-8")
    for what in ("y up", "Inward unit normal", "The paper's objective (eq. 2)", "## The GA (GA.M)",
                 "The pitfall", "## The public API", "without a closing duplicate"):
        assert what in text, what


def test_license():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License") and "Copyright (c) 2026 the jaxgrasp developers" in text
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert meta["project"]["license"] == "MIT" and meta["project"]["license-files"] == ["LICENSE"]
    setuptools = [r for r in meta["build-system"]["requires"] if r.startswith("setuptools")]
    assert setuptools and int(re.search(r">=\s*(\d+)", setuptools[0]).group(1)) >= 77  # SPDX license strings
