"""The ``jaxgrasp`` command: argument parsing and ``main``.

    jaxgrasp track INPUT [INPUT ...] [--config default|paper|realtime|FILE.toml] [--out DIR]
                   [--mm-per-px S] [--cold] [--object dark|light|auto] [--resume]
                   [--chunk N] [--seed N] ...
    jaxgrasp demo [--out DIR] [--frames N]
    jaxgrasp sweep SWEEP.toml|paper|quick|realtime [--out DIR] [--resume | --overwrite] [--chunk N]

``track`` runs the paper's pipeline on every frame of every recording (``pipeline``) and
writes, per recording: ``grasps.jsonl`` (one record per frame, appended and flushed as
frames finish), ``grasps.csv``, ``annotated/NNNNN.png``, ``annotated.mp4`` and
``summary.json``. INPUT is a video file, an image folder, a glob (quote it), a single
image, or a folder of recordings (``vision.resolve_inputs``); several recordings are
tracked together; each recording writes into ``DIR/<name>/`` (one recording as several),
with one ``summary.json`` over all in DIR.
``demo`` is ``demo.run_demo``. ``sweep`` runs a grid or a random sample of GA parameters
over shapes and seeds (``sweep.run_sweep``, docs/sweeps.md) and writes ``rows.jsonl``
(appended per chunk), ``rows.csv``, ``chunks.jsonl``, ``optima.jsonl`` and ``summary.json``;
a bad sweep file exits 2 naming the key and the reason, before anything runs.

Exit status: 0 when every frame got a feasible grasp, 3 when some frames failed (no
object, too small, unreadable, another size: see ``reason``) or got only an infeasible
grasp (status "infeasible": no grasp in robust form closure found, the object cut by the
frame border, too few graspable points), 2 for usage and input errors (a message
``jaxgrasp: error: ...`` on stderr, no traceback; an output folder that holds an earlier
run without ``--resume`` or ``--overwrite``; ``--resume`` with other inputs), 4 when an
output cannot be written (a full disk: the message names the file; finished records are
kept), 130 on SIGINT (Ctrl-C) and 143 on SIGTERM: the run stops at the next safe point
with every output written (``pipeline.interrupts``). Warnings of the library (skipped
files, a grown bucket) are shown as ``jaxgrasp: warning: ...``.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

from typing import TYPE_CHECKING

# (the parser needs only these: ``--help``, ``--version`` and usage errors start neither NumPy,
# JAX nor OpenCV; a command imports what it runs)
from .choices import (AUTO_MAX_POINTS, BOUNDARY_MODELS, BUCKET_MULTIPLE, DEFAULT_SLIDE_TOLERANCE_PX, DEFAULT_WINDOW,
                      MAX_BUCKET, MAX_EXHAUSTIVE_BUCKET, MAX_SLIDE_TOLERANCE_MM, OBJECTIVES, SOLVERS)
from .compile_cache import ENV_VAR as COMPILE_CACHE_ENV
from .compile_cache import cache_dir_from_env, enable_compile_cache
from .pipeline.interrupts import Interrupted, active_guard, exit_guard, exit_status_of_signal

if TYPE_CHECKING:
    from .configs import LoadedConfig
    from .ga.config import GAConfig

__all__ = [
    "EXIT_ERROR",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_OUTPUT",
    "EXIT_TERMINATED",
    "PROG",
    "CLIError",
    "build_parser",
    "console_main",
    "main",
]

PROG = "jaxgrasp"
EXIT_OK, EXIT_ERROR, EXIT_FAILED, EXIT_OUTPUT, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 2, 3, 4, 130, 143


def _own_warnings() -> tuple[type, ...]:
    """The warnings shown as ``jaxgrasp: warning: ...`` lines (others keep Python's format)."""
    from .pipeline.options import PipelineWarning
    from .results import ResultsWarning
    from .vision import VisionWarning

    return VisionWarning, ResultsWarning, PipelineWarning


def _expected_errors() -> tuple[type, ...]:
    """The errors reported as ``jaxgrasp: error: ...`` with exit 2 (imported when one is raised)."""
    from .certified import ProofTooLarge
    from .pipeline.identity import ResumeError
    from .ray_engine import RayUnavailable
    from .sweep.spec import SweepSpecError
    from .vision import VisionError

    return CLIError, VisionError, ResumeError, SweepSpecError, RayUnavailable, ProofTooLarge, OSError


def _output_error() -> type:
    from .results import OutputError

    return OutputError


class CLIError(Exception):
    """An expected error (bad input, bad option): reported as ``jaxgrasp: error: ...``, exit 2."""


def _config(spec: str) -> LoadedConfig:
    from .configs import load_config

    try:
        return load_config(spec)
    except ValueError as err:  # the message names the file
        raise CLIError(str(err)) from None


def _kept(args) -> bool:
    """Whether DIR holds a finished record (or a sweep's row)."""
    out = Path(args.out)
    rows = [out / "rows.jsonl"] if args.command == "sweep" else [*out.glob("*/grasps.jsonl"), out / "grasps.jsonl"]
    with contextlib.suppress(OSError):
        return any(p.is_file() and p.stat().st_size > 0 for p in rows)
    return False


def _kept_note(args) -> str:
    """What an output error leaves: the finished records (or a sweep's rows) in DIR, to
    continue with --resume, or nothing (the error came before the first was written)."""
    what = "rows" if args.command == "sweep" else "records"
    if _kept(args):
        return f"; the finished {what} are kept in {args.out} (continue with --resume)"
    return f"; no {what[:-1]} was written"


def _exit_status(summary: dict) -> int:
    """EXIT_OK when every frame got a feasible grasp, else EXIT_FAILED (failed or
    infeasible frames)."""
    return EXIT_OK if summary["failed"] == 0 and summary["infeasible"] == 0 else EXIT_FAILED


# ============================================================================ commands
def _check_track(args) -> None:
    """The checks of ``track``'s options that argparse cannot make (before anything is imported)."""
    if args.threshold is not None and not 0 <= args.threshold <= 255:
        raise CLIError(f"--threshold must lie in [0, 255], got {args.threshold}")
    if args.bucket is not None and (args.bucket % BUCKET_MULTIPLE or args.bucket > MAX_BUCKET):
        raise CLIError(f"--bucket must be a multiple of {BUCKET_MULTIPLE} up to {MAX_BUCKET}, got {args.bucket}")
    if args.min_points < 4:
        raise CLIError(f"--min-points must be >= 4, got {args.min_points}")
    if args.solver == "exact" and args.fingers == 4 and (args.bucket or 0) > MAX_EXHAUSTIVE_BUCKET:
        raise CLIError(f"--solver exact proves four fingers on buckets of up to {MAX_EXHAUSTIVE_BUCKET} points, got "
                       f"--bucket {args.bucket} (--solver auto proves the buckets it can and plans the others with "
                       f"the GA)")
    if args.hold is not None and not 0 <= args.hold < 1:
        raise CLIError(f"--hold must be a fraction in [0, 1), got {args.hold:g}")
    if args.hold is not None and (args.fingers, args.friction) == (4, 0.0):
        raise CLIError("--hold keeps a frictional grasp (--fingers K with --friction); the frictionless GA's "
                       "travel_weight is its way to keep the fingers near the previous grasp")
    if (args.fingers, args.friction) != (4, 0.0):
        asked = [flag for flag, given in (("--objective paper", args.objective == "paper"),
                                          ("--refine", args.refine)) if given]
        if asked:
            raise CLIError(f"{', '.join(asked)}: not with --fingers {args.fingers} --friction {args.friction:g} "
                           "(a frictional grasp maximises epsilon: eq. 2 is for four frictionless contacts, and "
                           "--refine moves four frictionless contacts)")


def _track(args) -> int:
    from .configs import file_digest
    from .pipeline import TrackOptions, print_report, run_tracking
    from .refine import RefineConfig
    from .vision import resolve_inputs

    loaded = _config(args.config)
    segment = {"object": args.object}
    if args.min_contrast is not None:
        segment["min_contrast"] = args.min_contrast
    if args.threshold is not None:
        segment.update(method="fixed", threshold=args.threshold)
    recordings = resolve_inputs(args.inputs)
    ga = _grasp_options(loaded, args)
    problem = _problem(ga, args)
    opts = TrackOptions(
        config=ga, tracking=loaded.track, config_source=loaded.source, config_sha256=file_digest(args.config),
        warm=not args.cold,
        mm_per_px=args.mm_per_px, window=args.window, min_points=args.min_points, resample_mm=args.resample_mm,
        segment=segment, chunk=args.chunk, seed=args.seed, bucket=args.bucket, annotate=not args.no_annotated,
        pngs=not args.no_pngs, scale=args.annotate_scale, resume=args.resume, overwrite=args.overwrite, fps=args.fps,
        progress=True if args.progress else None, quiet=args.quiet, boundary_model=args.boundary,
        refine=RefineConfig() if args.refine else None, solver=args.solver, problem=problem, hold=args.hold)
    if args.ray is None:
        summary = run_tracking(recordings, Path(args.out), opts)
    else:
        from .pipeline.distributed import run_tracking_on_ray

        summary = run_tracking_on_ray(recordings, Path(args.out), opts, **_ray_options(args))
    if not args.quiet:
        print_report(summary, args.out)
    return _exit_status(summary)


def _ray_options(args) -> dict:
    """``--ray [ADDRESS]`` and ``--ray-cpus``: where Ray tasks run, and the compilation
    cache folder the workers share."""
    env = {COMPILE_CACHE_ENV: str(args.compile_cache)} if args.compile_cache else {COMPILE_CACHE_ENV: "off"}
    return {"address": None if args.ray == _LOCAL_RAY else args.ray, "cpus_per_task": args.ray_cpus, "env": env}


def _grasp_options(loaded: LoadedConfig, args) -> GAConfig:
    """The config with the command line's objective and robust tolerances applied. The slide
    tolerance follows the camera: ``--slide-tolerance`` is in pixels, and so is the default
    (``DEFAULT_SLIDE_TOLERANCE_PX``), both converted with ``--mm-per-px``; a config file that
    names ``slide_tolerance_mm`` keeps it in mm, and so does ``--slide-tolerance-mm``."""
    from .configs import ga_keys

    changes = {name: getattr(args, name) for name in ("objective", "normal_tolerance_deg", "slide_tolerance_mm")
               if getattr(args, name) is not None}
    try:
        config = loaded.ga.replace(**changes)
        slide_px = args.slide_tolerance_px
        if slide_px is not None and args.slide_tolerance_mm is not None:
            raise ValueError("give --slide-tolerance (pixels) or --slide-tolerance-mm, not both")
        if slide_px is None and args.slide_tolerance_mm is None and "slide_tolerance_mm" not in ga_keys(args.config):
            if config.slide_tolerance_mm > 0:
                return _default_slide(config, args.mm_per_px)
        return config if slide_px is None else config.slide_at_scale(args.mm_per_px, slide_px)
    except ValueError as err:
        raise CLIError(str(err)) from None


def _problem(config: GAConfig, args):
    """``--fingers`` and ``--friction``: None for the config's four frictionless fingers,
    else the frictional problem with the config's separation and robust tolerances as the
    command line resolved them (``_grasp_options``: by default the camera's 3 degrees and
    half a pixel), refused where no solver of ``track`` plans it."""
    if (args.fingers, args.friction) == (4, 0.0):
        return None
    from .problem import FINGERS, GraspProblem

    try:
        problem = GraspProblem(fingers=args.fingers, friction=args.friction,
                               min_separation_mm=config.min_separation_mm,
                               normal_tolerance_deg=config.normal_tolerance_deg,
                               slide_tolerance_mm=config.slide_tolerance_mm)
        problem.require("jaxgrasp track", FINGERS, frictional=True)
    except ValueError as err:
        raise CLIError(f"--fingers {args.fingers} --friction {args.friction:g}: {err}") from None
    return problem


def _default_slide(config: GAConfig, mm_per_px) -> GAConfig:
    """The default slide tolerance, DEFAULT_SLIDE_TOLERANCE_PX at the frame's scale; on a
    camera so coarse that it exceeds what a boundary's turn rate covers, that largest slide,
    with a warning (the user did not ask for the pixels)."""
    from .pipeline import PipelineWarning

    try:
        return config.slide_at_scale(mm_per_px, DEFAULT_SLIDE_TOLERANCE_PX)
    except ValueError:
        warnings.warn(f"at {mm_per_px} mm per pixel the default slide tolerance of {DEFAULT_SLIDE_TOLERANCE_PX} px "
                      f"is more than the largest {MAX_SLIDE_TOLERANCE_MM} mm; planning with "
                      f"{MAX_SLIDE_TOLERANCE_MM} mm (--slide-tolerance-mm sets it)", PipelineWarning, stacklevel=2)
        return config.replace(slide_tolerance_mm=MAX_SLIDE_TOLERANCE_MM)


def _demo(args) -> int:
    from .demo import run_demo

    summary = run_demo(args.out, _config(args.config), frames=args.frames, chunk=args.chunk, seed=args.seed)
    return _exit_status(summary)


def _sweep(args) -> int:
    from .ga import use_cpu_cores
    from .sweep.run import print_report, run_sweep
    from .sweep.spec import load_spec

    spec = load_spec(args.sweep)  # a bad file stops here: nothing is run or written
    with contextlib.suppress(RuntimeError):  # one work pool per core, unless JAX has started already
        use_cpu_cores()
    backend = None
    if args.ray is not None:
        from .sweep.backend import RayBackend

        backend = RayBackend(**_ray_options(args))
    try:
        summary = run_sweep(spec, Path(args.out), resume=args.resume, overwrite=args.overwrite, backend=backend,
                            progress=True if args.progress else None, quiet=args.quiet, chunk=args.chunk)
    except KeyboardInterrupt as err:
        signum = err.signum if isinstance(err, Interrupted) else signal.SIGINT
        _say_stopped(args, signum)
        return exit_status_of_signal(signum)
    if not args.quiet:
        print_report(summary, args.out)
    return EXIT_OK


# ============================================================================== parser
def _number(s: str, ok, what: str) -> float:
    """A finite float for which ``ok`` holds, else an argparse error naming ``what``."""
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not (ok(v) and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be {what}, got {s}")
    return v


def _positive_float(s: str) -> float:
    return _number(s, lambda v: v > 0, "a positive number")


def _nonnegative_float(s: str) -> float:
    return _number(s, lambda v: v >= 0, "a number >= 0")


_LOCAL_RAY = "local"


def _ray_option(parser, what: str) -> None:
    parser.add_argument("--ray", nargs="?", const=_LOCAL_RAY, default=None, metavar="ADDRESS",
                        help=f"run {what} as Ray tasks (the ray extra): on a local Ray instance (127.0.0.1 only), "
                             "or on the cluster at ADDRESS (HOST:PORT of its head, or auto)")
    parser.add_argument("--ray-cpus", type=_positive_int, default=None, metavar="N",
                        help="CPUs a Ray task asks for (default: all of this machine's)")


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors: exit 2 with the usual message
        self.print_usage(sys.stderr)
        print(f"{PROG}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_ERROR)


def _cache_option(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("--no-compile-cache", action="store_true",
                     help="do not keep compiled and traced programs between runs (default: kept in the user's "
                          f"cache folder, or in ${COMPILE_CACHE_ENV}; {COMPILE_CACHE_ENV}=off turns it off too)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``jaxgrasp`` command.

    Returns:
      The parser; each subcommand sets ``func`` (its implementation, args -> exit status).
    """
    from . import __version__

    p = _Parser(prog=PROG, description="Four-finger form-closure grasps of deforming objects, frame by frame "
                                       "(Dutta, Obinata, Terachi 2007), in JAX.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    t = sub.add_parser("track", help="track grasps through videos, image folders or globs",
                       description="Segment every frame, find four contacts in form closure (or two, three or "
                                   "four with friction: --fingers, --friction) with the GA "
                                   "(warm-started from the previous frame), and write grasps.jsonl, grasps.csv, "
                                   "annotated/NNNNN.png, annotated.mp4 and summary.json.")
    t.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="a video file, an image folder, a glob (quoted), an image, or a folder of recordings")
    t.add_argument("--config", default="default", metavar="NAME|FILE",
                   help="GA config: default, paper, realtime, or a TOML file (default: default)")
    t.add_argument("--out", default="jaxgrasp_out", metavar="DIR", help="output folder (default: jaxgrasp_out)")
    t.add_argument("--mm-per-px", type=_positive_float, default=1.0, metavar="S",
                   help="scale in mm per pixel (default 1.0)")
    t.add_argument("--cold", action="store_true",
                   help="solve every frame from random genomes (the paper's Case I); default warm (Case II)")
    t.add_argument("--object", choices=("dark", "light", "auto"), default="auto",
                   help="object polarity: auto (the background is what touches the frame's edge; default), dark "
                        "on light (the paper's black cloth), or light on dark")
    t.add_argument("--threshold", type=float, default=None, metavar="G",
                   help="a fixed grey threshold instead of Otsu's")
    t.add_argument("--min-contrast", type=_nonnegative_float, default=None, metavar="G",
                   help="the least grey-level difference between object and background (default 20; lower it "
                        "for faint objects, e.g. 16-bit microscopy)")
    runs = t.add_mutually_exclusive_group()
    runs.add_argument("--resume", action="store_true",
                      help="continue the run in DIR: keep its records, track only the frames without one (warm from "
                           "the last grasp), redraw missing annotated frames; refused if DIR's records are of "
                           "other inputs")
    runs.add_argument("--overwrite", action="store_true",
                      help="delete the results of an earlier run in DIR first (without --resume or --overwrite, "
                           "a DIR that holds a run is refused)")
    t.add_argument("--chunk", type=_positive_int, default=64, metavar="N",
                   help="frames per compiled call (bounded memory; default 64; 1 times every frame alone)")
    t.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    t.add_argument("--window", type=_positive_int, default=DEFAULT_WINDOW, metavar="K",
                   help=f"normal smoothing window k (default {DEFAULT_WINDOW})")
    t.add_argument("--min-points", type=int, default=16, metavar="N",
                   help="fewest boundary pixels accepted (default 16)")
    t.add_argument("--resample-mm", type=_positive_float, default=None, metavar="MM",
                   help="resample boundaries to this spacing (large frames)")
    t.add_argument("--bucket", type=_positive_int, default=None, metavar="N",
                   help="fixed boundary bucket (a multiple of 64; default from the first chunk, grown if needed)")
    t.add_argument("--fps", type=_positive_float, default=None, help="frame rate of annotated.mp4 "
                                                                      "(default: the input's, else 10)")
    t.add_argument("--annotate-scale", type=_positive_int, default=None, metavar="K",
                   help="upscaling of annotated frames (default: about 400 px on the long side)")
    t.add_argument("--boundary", choices=BOUNDARY_MODELS, default="subpixel",
                   help="boundary model: subpixel (the threshold crossing of the grey image, a smooth curve and "
                        "its normals; default) or pixels (pixel centres, window-k normals: the paper's)")
    t.add_argument("--objective", choices=OBJECTIVES, default=None,
                   help="what the GA maximises: paper (eq. 2) or epsilon (Ferrari-Canny); default the config's")
    t.add_argument("--normal-tolerance", dest="normal_tolerance_deg", type=_nonnegative_float, default=None,
                   metavar="DEG", help="robust closure: the grasp stays in form closure when every contact normal "
                                       "turns by up to DEG degrees (default the config's; 0: the exact test only)")
    t.add_argument("--slide-tolerance", dest="slide_tolerance_px", type=_nonnegative_float, default=None,
                   metavar="PX", help="robust closure: ... and every contact slides by up to PX pixels along the "
                                      f"boundary (converted with --mm-per-px; default {DEFAULT_SLIDE_TOLERANCE_PX} "
                                      "px, or the mm a config file names)")
    t.add_argument("--slide-tolerance-mm", dest="slide_tolerance_mm", type=_nonnegative_float, default=None,
                   metavar="MM", help="the same in mm, whatever the scale")
    t.add_argument("--solver", choices=SOLVERS, default="ga",
                   help="ga (default); exact: every frame's proven optimum (warm-started proofs); auto: exact where "
                        f"a frame's bucket holds at most {AUTO_MAX_POINTS} points, the GA beyond")
    t.add_argument("--fingers", type=int, choices=(2, 3, 4), default=4, metavar="K",
                   help="fingertips of a grasp: 2, 3 or 4 with --friction (planned by the frictional GA or, with "
                        "--solver exact, proven), or 4 without (default: the paper's frictionless problem)")
    t.add_argument("--friction", type=_nonnegative_float, default=0.0, metavar="MU",
                   help="Coulomb friction coefficient of every contact (default 0: frictionless, four fingers); "
                        "a frictional grasp is in robust force closure under the tolerances (--normal-tolerance, "
                        "--slide-tolerance; 0 and 0: exact force closure) and maximises epsilon")
    t.add_argument("--hold", type=float, default=None, metavar="F",
                   help="with --friction: keep the previous grasp while it stays feasible and within F (e.g. 0.1) "
                        "of the frame's best quality; the fingers move only when it no longer does")
    t.add_argument("--refine", action="store_true",
                   help="refine every grasp by moving its contacts continuously along the boundary (optax)")
    t.add_argument("--no-annotated", action="store_true", help="write no annotated frames or video")
    t.add_argument("--no-pngs", action="store_true", help="write the annotated video but not the PNGs")
    t.add_argument("--progress", action="store_true", help="draw the progress bar even when stderr is not a terminal")
    t.add_argument("-q", "--quiet", action="store_true", help="no progress and no final line")
    _cache_option(t)
    _ray_option(t, "the recordings (one task each; inputs and DIR on a filesystem every machine sees)")
    t.set_defaults(func=_track, check=_check_track)

    d = sub.add_parser("demo", help="render a synthetic deforming object, track it, write results and a figure",
                       description="What `make demo` runs: renders a slowly deforming dark object as 100x100 "
                                   "grey frames with noise and blur, tracks it with the real-time GA, prints a "
                                   "per-frame table and writes the outputs of `track` plus figure.png.")
    d.add_argument("--out", default="demo_out", metavar="DIR", help="output folder (default: demo_out)")
    d.add_argument("--frames", type=_positive_int, default=90, metavar="N", help="frames to render (default 90)")
    d.add_argument("--config", default="realtime", metavar="NAME|FILE", help="GA config (default: realtime)")
    d.add_argument("--chunk", type=_positive_int, default=None, metavar="N",
                   help="frames per compiled call (default: all frames in one call, one compilation)")
    d.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    _cache_option(d)
    d.set_defaults(func=_demo, check=None)

    w = sub.add_parser("sweep", help="sweep GA parameters over shapes and seeds into a table of rows",
                       description="Run every configuration of a sweep file (a grid or a random sample of GA "
                                   "parameters) on every shape with every seed, and write rows.jsonl (one row "
                                   "per configuration x shape x seed, appended per chunk), rows.csv, "
                                   "chunks.jsonl, optima.jsonl and summary.json (docs/sweeps.md).")
    w.add_argument("sweep", metavar="SWEEP", help="a sweep file (TOML), or a shipped one: paper, quick, realtime")
    w.add_argument("--out", default="jaxgrasp_sweep", metavar="DIR", help="output folder (default: jaxgrasp_sweep)")
    again = w.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the sweep in DIR: keep its rows, run only the missing ones; refused if the "
                            "sweep file or its shapes changed")
    again.add_argument("--overwrite", action="store_true",
                       help="delete the results of an earlier sweep in DIR first")
    w.add_argument("--chunk", type=_positive_int, default=None, metavar="N",
                   help="rows per compiled call (default: the file's [sweep] chunk, else 4000)")
    w.add_argument("--progress", action="store_true", help="draw the progress bar even when stderr is not a terminal")
    w.add_argument("-q", "--quiet", action="store_true", help="no progress and no final lines")
    _cache_option(w)
    _ray_option(w, "the chunks")
    w.set_defaults(func=_sweep, check=None)
    p.subcommands = {"track": t, "demo": d, "sweep": w}
    return p


# ================================================================================ main
@contextlib.contextmanager
def _warnings_as_lines() -> Iterator[None]:
    """Show the library's warnings as ``jaxgrasp: warning: ...`` on stderr, every time."""
    own = _own_warnings()
    with warnings.catch_warnings():
        for category in own:
            warnings.simplefilter("always", category)
        python_format = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, own):
                print(f"{PROG}: warning: {message}", file=sys.stderr, flush=True)
            else:
                python_format(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxgrasp`` command.

    Args:
      argv: the arguments (default ``sys.argv[1:]``).

    Returns:
      The exit status: 0 all frames ok, 3 some frames failed or infeasible, 2 usage or input error,
      4 an output could not be written, 130 SIGINT, 143 SIGTERM.
    """
    # FFmpeg's own messages about a corrupt video ("moov atom not found") would precede
    # ours on stderr; the user can still turn them on by setting the variable
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # with the usage of the subcommand they were given to, not the top level's
            parser.subcommands.get(getattr(args, "command", None), parser).error(
                f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as e:  # --help, --version, usage errors
        return e.code if isinstance(e.code, int) else EXIT_ERROR
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return EXIT_ERROR
    guard = active_guard()
    if guard is not None:  # what the command says when its guard ends the process
        guard.farewell = lambda signum: _stopped_line(args, signum)
    try:
        if args.check is not None:  # option errors, before JAX is imported
            args.check(args)
        own_cache = None if args.no_compile_cache else cache_dir_from_env()
        args.compile_cache = None if args.no_compile_cache else enable_compile_cache(own_cache)
        with _warnings_as_lines(), _traces_kept(own_cache if args.compile_cache is not None else None):
            return args.func(args)
    except KeyboardInterrupt as err:
        signum = err.signum if isinstance(err, Interrupted) else signal.SIGINT
        _say_stopped(args, signum)
        return exit_status_of_signal(signum)
    except CLIError as err:  # (first: an option's error needs no other module)
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except _output_error() as err:  # (the error classes are imported only when one is raised)
        print(f"{PROG}: error: {err}{_kept_note(args)}", file=sys.stderr)
        return EXIT_OUTPUT
    except _expected_errors() as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return EXIT_ERROR


@contextlib.contextmanager
def _traces_kept(folder: Path | None) -> Iterator[None]:
    """Inside the block, traced programs are kept in ``folder`` (beside the compiled ones,
    ``trace_cache``); None: not kept. Off again after the command (``main`` may run in a
    process that goes on)."""
    if folder is None:
        yield
        return
    from . import trace_cache  # imports JAX: only after the options were checked

    trace_cache.enable(folder)
    try:
        yield
    finally:
        trace_cache.enable(None)


def _say_stopped(args, signum: int) -> None:
    """The last line after a signal: where the finished outputs are. Printed once: under the
    exit guard, by whichever of the run and the guard's watcher ends the process."""
    guard = active_guard()
    if guard is None or guard.claim_ending():
        _stopped_line(args, signum)


def _stopped_line(args, signum: int) -> None:
    if not _kept(args):
        where, again = f"no {'row' if args.command == 'sweep' else 'record'} was written", ""
    else:
        where = (f"the finished rows are in {Path(args.out) / 'rows.jsonl'}" if args.command == "sweep"
                 else f"finished frames are in {args.out}")
        again = "" if args.command == "demo" else " (continue with --resume)"  # (the demo has no --resume)
    print(f"\n{PROG}: stopped by {signal.Signals(signum).name}; {where}{again}", file=sys.stderr, flush=True)


def _say_stopped_early(signum: int) -> None:
    """The last line after a signal that came before the arguments were read."""
    print(f"\n{PROG}: stopped by {signal.Signals(signum).name}", file=sys.stderr, flush=True)


def console_main() -> None:
    """The ``jaxgrasp`` console script: :func:`main`, then exit with its status. After an
    interrupt the process ends without Python's exit handlers (JAX's cache clean-up can
    crash when a signal cut into its compilation; every output is already written).

    SIGINT and SIGTERM end it within about a second whatever it is doing, a compile
    included (``pipeline.interrupts.exit_guard``): the records finished so far are kept,
    the summary says so, and ``--resume`` continues."""
    with exit_guard(_say_stopped_early):
        status = main()
    if status in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)


if __name__ == "__main__":  # pragma: no cover
    console_main()
