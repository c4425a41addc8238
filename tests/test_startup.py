"""Start-up without JAX (issue 26, item 6): ``jaxgrasp --help``, ``--version``, ``track
--help`` and argument errors, in a fresh interpreter, import neither JAX, OpenCV nor
NumPy; ``import jaxgrasp`` and the command's interrupt handling neither; the parser's
choices and defaults are the library's own.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

_HEAVY = ("jax", "cv2", "numpy")

# runs the command's main in a fresh interpreter, then reports what it imported
_PROBE = ("import json, sys\n"
          "from jaxgrasp.cli import main\n"
          "rc = main(sys.argv[1:])\n"
          "print(json.dumps({'rc': rc, 'heavy': [m for m in %r if m in sys.modules]}))\n" % (_HEAVY,))


def _fresh(argv: list[str]) -> dict:
    proc = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv, rc", [(["--help"], 0), (["--version"], 0), (["track", "--help"], 0),
                                      (["sweep", "--help"], 0), (["demo", "--help"], 0), (["track"], 2),
                                      (["track", "x.mp4", "--chunk", "0"], 2), (["track", "x.mp4", "--bucket", "65"], 2),
                                      (["nonsense"], 2), ([], 2)])
def test_help_version_and_argument_errors_import_no_jax_opencv_or_numpy(argv, rc):
    got = _fresh(argv)
    assert got["rc"] == rc
    assert got["heavy"] == [], f"jaxgrasp {' '.join(argv)} imported {got['heavy']}"


def test_import_jaxgrasp_and_the_interrupt_guard_are_light():
    code = ("import sys, jaxgrasp, jaxgrasp.cli, jaxgrasp.pipeline.interrupts, jaxgrasp.choices\n"
            f"print([m for m in {_HEAVY!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout


def test_the_parser_offers_the_library_s_choices():
    """The parser's choices are what the library accepts (the objectives it has kernels for,
    the defaults its functions take)."""
    import inspect

    from jaxgrasp import boundary, certified, objective
    from jaxgrasp.ga import config
    from jaxgrasp.vision import subpixel

    assert set(config.OBJECTIVES) == set(objective.OBJECTIVE_VALUES)
    assert inspect.signature(boundary.Boundary.from_points).parameters["window"].default == boundary.DEFAULT_WINDOW
    from jaxgrasp.cli import build_parser

    track = build_parser().subcommands["track"]
    by_dest = {a.dest: a for a in track._actions}
    assert tuple(by_dest["solver"].choices) == certified.SOLVERS
    assert tuple(by_dest["boundary"].choices) == subpixel.BOUNDARY_MODELS
    assert tuple(by_dest["objective"].choices) == config.OBJECTIVES
    assert by_dest["window"].default == boundary.DEFAULT_WINDOW
