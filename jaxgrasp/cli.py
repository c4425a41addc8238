"""The ``jaxgrasp`` command: track grasps through recordings, and a self-contained demo.

    jaxgrasp track INPUT [INPUT ...] [--config default|paper|realtime|FILE.toml] [--out DIR]
                   [--mm-per-px S] [--cold] [--object dark|light|auto] [--resume]
                   [--chunk N] [--seed N] ...
    jaxgrasp demo [--out DIR] [--frames N]

``track`` runs the paper's pipeline on every frame (vision: threshold, trace, mm; GA: four
contacts in form closure, warm-started from the previous frame's grasp) and writes, per
recording: ``grasps.jsonl`` (one record per frame, appended and flushed as frames finish),
``grasps.csv``, ``annotated/NNNNN.png``, ``annotated.mp4`` and ``summary.json``.

INPUT is a video file, an image folder, a glob (quote it), a single image, or a folder of
recordings (its subfolders of images and its video files, each a recording). Several
recordings are tracked together as one batched program (``regrasp.track``: vmap over
recordings, lax.scan over frames), each into its own subfolder of DIR, with one
``summary.json`` over all in DIR. Frames stream in chunks of ``--chunk`` frames, the
tracking state carried from chunk to chunk, so memory stays bounded on long videos.

Per-frame time (``seconds``): the frame's segmentation time, measured, plus its share of
its chunk's GA time: one compiled call runs a whole chunk, and the time of scan step t is
split by the most generations any recording ran at that step (the step's latency). With
``--chunk 1`` every frame is its own call and its GA time is measured directly.

Exit status: 0 when every frame got a grasp, 3 when some frames failed (no object, too
small, unreadable, another size: see ``reason``), 2 for usage and input errors (a message
``jaxgrasp: error: ...`` on stderr, no traceback), 130 when interrupted.
"""
from __future__ import annotations

import argparse
import dataclasses
import glob as _glob
import math
import os
import re
import sys
import time
import tomllib
import warnings
from pathlib import Path
from typing import Any, Callable, Iterator, NamedTuple, Sequence

import cv2
import numpy as np

from . import results as R
from . import vision
from .boundary import BUCKET_MULTIPLE, DEFAULT_WINDOW, MAX_BUCKET, Boundary, bucket_for
from .ga import GAConfig

__all__ = ["main", "build_parser", "CLIError", "Recording", "resolve_inputs", "load_config",
           "TrackOptions", "run_tracking", "render_demo_frames", "iter_demo_frames", "write_video", "REALTIME"]

PROG = "jaxgrasp"
#: Files in a folder of recordings that are read as videos.
VIDEO_EXTENSIONS = frozenset({
    ".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".wmv", ".webm", ".flv", ".ogv",
    ".3gp", ".mjpeg", ".mjpg", ".h264", ".ts", ".mts",
})
#: Files of an image folder (one frame each).
FRAME_EXTENSIONS = frozenset(vision.IMAGE_EXTENSIONS) | {".gif"}
_GLOB_CHARS = re.compile(r"[*?\[]")
CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
#: The real-time GA (configs/realtime.toml; used when that file is not installed).
REALTIME = {
    "ga": {"generation_size": 60, "crossover_rate": 0.80, "mutation_rate": 0.12,
           "max_generations": 1000, "stall_generations": 200, "encoding": "positions",
           "selection": "feasible", "elitism": "paper", "polish": "single"},
    "track": {"warm_stall_generations": 50, "warm_max_generations": 400},
}
TRACK_KEYS = {"warm_stall_generations", "warm_max_generations", "warm_mutation_rate", "warm_polish", "mapping",
              "n_mutants", "mutant_radius"}
EXIT_OK, EXIT_ERROR, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130


class CLIError(Exception):
    """An expected error (bad input, bad option): reported as ``jaxgrasp: error: ...``, exit 2."""


def _warn(msg: str) -> None:
    print(f"{PROG}: warning: {msg}", file=sys.stderr, flush=True)


# ============================================================================ config
def load_config(spec: str | None) -> tuple[GAConfig, dict, str]:
    """A GA config and its tracking options from a name or a TOML file.

    Args:
      spec: ``None``/``"default"`` (``GAConfig()``: the paper's rates and limits with the
        positions encoding), ``"paper"`` (``configs/paper.toml``, the paper's GA
        literally), ``"realtime"`` (``configs/realtime.toml``), or a TOML path. A TOML
        holds GA keys at the top level or under ``[ga]``, and optionally a ``[track]``
        table: ``warm_stall_generations``, ``warm_max_generations``,
        ``warm_mutation_rate``, ``warm_polish`` (the GA of warm-started frames; default
        a quarter of the stall limit and single-finger polish), ``mapping``,
        ``n_mutants``, ``mutant_radius`` (see ``regrasp.track``).

    Returns:
      (GAConfig, track options dict, a description of where it came from).

    Raises:
      CLIError: a missing file, invalid TOML, or unknown/invalid keys.
    """
    if spec is None or spec == "default":
        return GAConfig(), {}, "default (GAConfig())"
    path = Path(spec).expanduser()
    if not path.exists() and spec in ("paper", "realtime"):
        path = CONFIG_DIR / f"{spec}.toml"
        if not path.exists():
            if spec == "paper":
                return GAConfig.paper(), {}, "paper (GAConfig.paper())"
            return _config_from_dict(REALTIME, "realtime (built in)")
        cfg, track, _ = _config_from_dict(_read_toml(path), str(path))
        return cfg, track, f"{spec} (configs/{spec}.toml)"
    if not path.is_file():
        raise CLIError(f"config file not found: {spec} (give a TOML file or one of default, paper, realtime)")
    return _config_from_dict(_read_toml(path), str(path))


def _read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise CLIError(f"cannot read config {path}: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise CLIError(f"config {path} is not valid TOML: {err}") from None


def _config_from_dict(data: dict, source: str):
    if "ga" in data or "track" in data:
        ga, track = dict(data.get("ga", {})), dict(data.get("track", {}))
        other = sorted(set(data) - {"ga", "track"})
        if other:
            raise CLIError(f"config {source}: unknown table(s) or key(s) {other} beside [ga]/[track]")
    else:
        ga, track = dict(data), {}
    try:
        cfg = GAConfig.from_dict(ga, source=source)
    except (TypeError, ValueError) as err:
        raise CLIError(f"config {source}: {err}") from None
    unknown = sorted(set(track) - TRACK_KEYS)
    if unknown:
        raise CLIError(f"config {source}: unknown [track] key(s) {unknown}; known: {sorted(TRACK_KEYS)}")
    return cfg, track, source


def _warm_config(cfg: GAConfig, track: dict) -> GAConfig:
    """The GA of warm frames of ``jaxgrasp track``: a quarter of the stall limit and the
    single-finger polish when the config polishes (cheaper than ``track``'s own default,
    ``regrasp.default_warm_config``: the CLI aims at frame rate), with the ``[track]``
    overrides."""
    changes = {"stall_generations": max(1, cfg.stall_generations // 4)}
    if hasattr(cfg, "polish"):
        changes["polish"] = "single" if cfg.polish != "none" else "none"
    if "warm_stall_generations" in track:
        changes["stall_generations"] = int(track["warm_stall_generations"])
    if "warm_max_generations" in track:
        changes["max_generations"] = int(track["warm_max_generations"])
    if "warm_mutation_rate" in track:
        changes["mutation_rate"] = float(track["warm_mutation_rate"])
    if "warm_polish" in track:
        changes["polish"] = str(track["warm_polish"])
    try:
        return cfg.replace(**changes)
    except (TypeError, ValueError) as err:
        raise CLIError(f"[track]: {err}") from None


# ============================================================================ inputs
@dataclasses.dataclass
class Recording:
    """One input sequence.

    Attributes:
      name: a unique name (the output subfolder when there are several).
      path: what the user gave (or the entry of a folder of recordings).
      kind: "video", "folder", "glob" or "image".
      files: the frame files of a folder/glob/image, in order (None for a video).
      n_frames: the number of frames when known (a video's count is OpenCV's estimate).
      fps: the video's frame rate, when known.
    """

    name: str
    path: str
    kind: str
    files: list | None = None
    n_frames: int | None = None
    fps: float | None = None


def _natural_key(p: Path):
    parts = re.split(r"(\d+)", p.name)
    return [(0, int(x), x) if x.isdigit() else (1, 0, x.lower()) for x in parts]


def _frame_files(entries, desc: str) -> list[Path]:
    files, skipped = [], []
    for p in entries:
        if p.is_dir() or p.name.startswith("."):
            continue
        (files if p.suffix.lower() in FRAME_EXTENSIONS else skipped).append(p)
    if files and skipped:
        names = ", ".join(p.name for p in sorted(skipped, key=_natural_key)[:5])
        more = f" and {len(skipped) - 5} more" if len(skipped) > 5 else ""
        _warn(f"skipped {len(skipped)} non-image file(s) in {desc}: {names}{more}")
    return sorted(files, key=_natural_key)


def _probe_video(path: Path) -> tuple[int | None, float | None]:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise CLIError(f"cannot open video file {path} (corrupt, empty or a format OpenCV cannot read)")
        ok, frame = cap.read()
        if not ok or frame is None:
            raise CLIError(f"no frames could be decoded from {path} (corrupt or empty video)")
        n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
        fps = cap.get(cv2.CAP_PROP_FPS)
        return (int(n) if n and n > 0 else None), (float(fps) if fps and 0 < fps < 1000 else None)
    finally:
        cap.release()


def _video_recording(path: Path, name: str) -> Recording:
    if path.stat().st_size == 0:
        raise CLIError(f"empty file: {path} (zero bytes, no frames)")
    n, fps = _probe_video(path)
    return Recording(name, str(path), "video", None, n, fps)


def resolve_inputs(inputs: Sequence[str]) -> list[Recording]:
    """Turn the command line's INPUTs into recordings (checked: every path exists, every
    video opens and yields a frame, every folder holds frames).

    Args:
      inputs: video files, image folders, globs, single images, or folders of recordings.

    Returns:
      A list of :class:`Recording`, names made unique.

    Raises:
      CLIError: for a missing path, an unreadable or corrupt file, zero frames.
    """
    recs: list[Recording] = []
    for spec in inputs:
        path = Path(spec).expanduser()
        if path.is_dir():
            recs.extend(_folder_recordings(path))
        elif path.is_file():
            if path.suffix.lower() in vision.IMAGE_EXTENSIONS:
                try:
                    _read_image(path)
                except (OSError, vision.VisionError) as err:
                    raise CLIError(f"unreadable image file {path}: {err}") from None
                recs.append(Recording(path.stem, str(path), "image", [path], 1, None))
            else:
                recs.append(_video_recording(path, path.stem))
        elif path.exists():
            raise CLIError(f"not a file or folder: {path}")
        elif _GLOB_CHARS.search(spec):
            matches = [Path(p) for p in _glob.glob(os.path.expanduser(spec))]
            files = _frame_files(matches, f"pattern {spec}")
            if not files:
                raise CLIError(f"no frames: no image files match the pattern {spec}")
            name = files[0].parent.name or "frames"
            recs.append(Recording(name, spec, "glob", files, len(files), None))
        else:
            raise CLIError(f"no such file or folder: {spec}")
    if not recs:
        raise CLIError("no recordings to track")
    seen: dict[str, int] = {}
    for r in recs:
        base = re.sub(r"[^\w.-]+", "_", r.name) or "recording"
        k = seen.get(base, 0)
        seen[base] = k + 1
        r.name = base if k == 0 else f"{base}-{k + 1}"
    return recs


def _folder_recordings(path: Path) -> list[Recording]:
    try:
        entries = sorted(path.iterdir(), key=_natural_key)
    except OSError as err:
        raise CLIError(f"cannot read folder {path}: {err}") from None
    files = _frame_files(entries, f"folder {path}")
    if files:
        return [Recording(path.name or "frames", str(path), "folder", files, len(files), None)]
    # a folder of recordings: subfolders with frames, and video files
    recs, skipped = [], []
    for e in entries:
        if e.name.startswith("."):
            continue
        if e.is_dir():
            sub = _frame_files(sorted(e.iterdir(), key=_natural_key), f"folder {e}")
            if sub:
                recs.append(Recording(e.name, str(e), "folder", sub, len(sub), None))
            else:
                skipped.append(e.name + "/")
        elif e.suffix.lower() in VIDEO_EXTENSIONS:
            recs.append(_video_recording(e, e.stem))
        else:
            skipped.append(e.name)
    if not recs:
        raise CLIError(f"no frames: folder {path} holds no image files, no videos and no subfolders of images")
    if skipped:
        _warn(f"skipped {len(skipped)} entr{'y' if len(skipped) == 1 else 'ies'} of {path} that are not "
              f"recordings: {', '.join(skipped[:5])}{' ...' if len(skipped) > 5 else ''}")
    return recs


class Frame(NamedTuple):
    """One frame of a recording as read: ``gray`` None when it could not be read."""

    number: int
    gray: np.ndarray | None
    error: str
    source: str | None


def _read_image(path: Path) -> np.ndarray:
    buf = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE) if buf.size else None
    if img is None:
        raise vision.VisionError(f"cannot decode image file {path.name} (corrupt or not an image)")
    return img


def iter_recording(rec: Recording) -> Iterator[Frame]:
    """Stream a recording's frames, one at a time (bounded memory).

    Args:
      rec: a :class:`Recording` (from :func:`resolve_inputs`).

    Returns:
      An iterator of :class:`Frame` (number, grey frame, error, source file). An image file
      that cannot be decoded gives ``gray=None`` and the error (the run records that frame
      as failed and goes on); a video ends where OpenCV stops decoding.
    """
    if rec.kind == "video":
        try:
            stream = vision.iter_frames(rec.path)
        except vision.VisionError as err:
            raise CLIError(str(err)) from None
        for i, g in enumerate(stream):
            yield Frame(i, g, "", None)
        return
    for i, p in enumerate(rec.files):
        try:
            yield Frame(i, _read_image(p), "", p.name)
        except (OSError, vision.VisionError) as err:
            yield Frame(i, None, f"unreadable image: {err}", p.name)


# ======================================================================== tracking
@dataclasses.dataclass
class TrackOptions:
    """Everything ``run_tracking`` needs besides the inputs (the command's options)."""

    config: GAConfig = dataclasses.field(default_factory=GAConfig)
    track: dict = dataclasses.field(default_factory=dict)
    config_source: str = "default"
    warm: bool = True
    mm_per_px: float = 1.0
    window: int = DEFAULT_WINDOW
    min_points: int = 16
    resample_mm: float | None = None
    segment: dict = dataclasses.field(default_factory=dict)
    chunk: int = 64
    seed: int = 0
    bucket: int | None = None
    annotate: bool = True
    pngs: bool = True
    scale: int | None = None
    resume: bool = False
    fps: float | None = None
    progress: bool | None = None  # None: a bar when stderr is a terminal, else lines
    quiet: bool = False


class _Item(NamedTuple):
    kind: str  # "skip", "failed", "ok"
    frame: Frame | None
    number: int
    fb: Any  # FrameBoundary or None
    reason: str
    seconds: float


class _Seq:
    """Per-recording state of a run."""

    def __init__(self, rec: Recording, out: Path, opts: TrackOptions):
        self.rec, self.out = rec, out
        out.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = out / "grasps.jsonl"
        self.acc = R.SummaryAccumulator()
        self.finished: set[int] = set()
        self.missing_png: dict[int, dict] = {}
        self.annot = None
        self.last_ok_record: dict | None = None  # the grasp to warm-start a resumed run from
        self.last_ok_gray: np.ndarray | None = None
        if opts.resume and self.jsonl_path.exists():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", R.ResultsWarning)
                for r in R.iter_jsonl(self.jsonl_path):
                    n = int(r["frame"])
                    if n in self.finished:
                        continue
                    self.finished.add(n)
                    self.acc.add(r)
                    if opts.annotate and opts.pngs and not (out / "annotated" / R.frame_name(n)).exists():
                        self.missing_png[n] = r
                    if (r.get("status") == "ok" and r.get("indices") is not None
                            and (self.last_ok_record is None or n > int(self.last_ok_record["frame"]))):
                        self.last_ok_record = r
        self.records_before = len(self.finished)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", R.ResultsWarning)
            self.jsonl = R.JsonlWriter(self.jsonl_path, append=opts.resume)
        if opts.annotate:
            self.annot = R.AnnotatedWriter(out, fps=opts.fps or rec.fps or 10.0, pngs=opts.pngs,
                                           clear=not opts.resume)
        self.stream = iter_recording(rec)
        self.done = False
        self.first_shape = None
        self.processed = 0
        self.tracked = 0
        self.items: list[_Item] = []
        self.sorted = True
        self.last_written = -1


def _segment_frame(frame: Frame, seq: _Seq, opts: TrackOptions):
    """(FrameBoundary or None, reason, seconds) for one read frame."""
    t0 = time.perf_counter()
    if frame.gray is None:
        return None, frame.error, time.perf_counter() - t0
    g = frame.gray
    if seq.first_shape is None:
        seq.first_shape = g.shape
    elif g.shape != seq.first_shape:
        h0, w0 = seq.first_shape
        return None, (f"frame size differs: {g.shape[1]}x{g.shape[0]} (width x height), the recording's "
                      f"first frame is {w0}x{h0}"), time.perf_counter() - t0
    fb = next(vision.iter_boundaries(g[None], mm_per_px=opts.mm_per_px, window=opts.window,
                                     min_points=opts.min_points, resample_mm=opts.resample_mm,
                                     max_bucket=MAX_BUCKET, **opts.segment))
    fb = fb._replace(index=frame.number)
    return fb, ("" if fb.ok else fb.reason), time.perf_counter() - t0


def _leaves(b) -> dict:
    return {k: np.asarray(v) for k, v in b._asdict().items()}


def _repad_leaf(x: np.ndarray, count, old: int, new: int, axis: int) -> np.ndarray:
    if x.ndim <= axis or x.shape[axis] != old or old == new:
        return x
    idx = np.arange(new)[None, :] % np.asarray(count).reshape(-1, 1)  # (S or 1, new)
    if axis == 0:
        return x[idx[0]]
    return np.take_along_axis(x, idx.reshape(idx.shape + (1,) * (x.ndim - 2)), axis=1)


def _stack(boundaries: list, bucket: int, lead: tuple) -> Boundary:
    """Unbatched boundaries -> one Boundary with leading axes ``lead`` on ``bucket``."""
    fields = {}
    per = [_leaves(b) for b in boundaries]
    for name in per[0]:
        arrs = []
        for b, d in zip(boundaries, per):
            x = d[name]
            old = d["points"].shape[0]
            arrs.append(_repad_leaf(x, d["count"], old, bucket, 0) if x.ndim >= 1 and x.shape[0] == old else x)
        fields[name] = np.stack(arrs).reshape(lead + arrs[0].shape)
    return Boundary(**fields)


def _repad_batched(b: Boundary, bucket: int) -> Boundary:
    d = _leaves(b)
    old = d["points"].shape[1]
    return Boundary(**{k: _repad_leaf(v, d["count"], old, bucket, 1) for k, v in d.items()})


class _Progress:
    """A small progress bar on stderr (a line per update when stderr is not a terminal)."""

    def __init__(self, total: int | None, enabled: bool | None, quiet: bool):
        self.total = total
        self.quiet = quiet
        self.tty = bool(enabled) if enabled is not None else sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.done = self.ok = self.failed = 0
        self._last = 0.0
        self._last_line = -1

    def update(self, ok: int = 0, failed: int = 0, final: bool = False):
        self.done += ok + failed
        self.ok += ok
        self.failed += failed
        if self.quiet:
            return
        now = time.perf_counter()
        if not final and now - self._last < (0.1 if self.tty else 5.0):
            return
        self._last = now
        el = max(now - self.t0, 1e-9)
        rate = self.done / el
        tail = f" {self.done}" + (f"/{self.total}" if self.total else "") + f" frames  {rate:5.1f} fps  ok {self.ok}"
        tail += f"  failed {self.failed}" if self.failed else ""
        if self.total:
            frac = min(1.0, self.done / self.total)
            bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
            left = (self.total - self.done) / rate if rate > 0 and self.done < self.total else 0.0
            line = f"[{bar}] {100 * frac:3.0f}%" + tail + (f"  ETA {left:4.0f} s" if not final else "")
        else:
            line = "tracking" + tail
        if self.tty:
            print("\r" + line.ljust(100)[:118], end="\n" if final else "", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)


def run_tracking(recordings: Sequence[Recording], out_dir, opts: TrackOptions, *,
                 on_record: Callable[[dict, Any], None] | None = None) -> dict:
    """Track every recording, writing its records, annotated frames, CSV and summary.

    Recordings are tracked together (S = len(recordings)), chunk by chunk: each chunk
    reads up to ``opts.chunk`` frames per recording, segments them, and runs one
    ``regrasp.track`` call over the ok boundaries of every recording (failed frames are
    left out of the scan and recorded with their reason; recordings with fewer frames
    are padded with ``lengths``); the state is carried to the next chunk.

    Args:
      recordings: from :func:`resolve_inputs`.
      out_dir: DIR; with several recordings, each writes into ``DIR/<name>/``.
      opts: the :class:`TrackOptions`.
      on_record: called as ``on_record(record, frame_boundary_or_None)`` after each
        record is written (the demo prints its table with it).

    Returns:
      The run's summary (also written to ``DIR/summary.json``).
    """
    import jax

    from .regrasp import TrackCarry, initial_carry, track

    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CLIError(f"cannot create the output folder {out_dir}: {err}") from None
    if not os.access(out_dir, os.W_OK):
        raise CLIError(f"the output folder {out_dir} is not writable")
    multi = len(recordings) > 1
    seqs = [_Seq(r, out_dir / r.name if multi else out_dir, opts) for r in recordings]
    S = len(seqs)
    cfg = opts.config
    warm_cfg = _warm_config(cfg, opts.track)
    mapping = opts.track.get("mapping", "position")
    n_mutants = opts.track.get("n_mutants")
    radius = float(opts.track.get("mutant_radius", 0.05))
    known = [r.n_frames for r in recordings]
    remaining = [None if n is None else max(0, n - len(s.finished)) for n, s in zip(known, seqs)]
    T = opts.chunk
    if all(n is not None for n in remaining) and max(remaining) > 0:
        T = max(1, min(opts.chunk, max(remaining)))
    total = sum(remaining) if all(n is not None for n in remaining) else None
    progress = _Progress(total, opts.progress, opts.quiet)
    key = jax.random.key(opts.seed)
    bucket = opts.bucket
    compiled: set = set()
    carry = None  # numpy TrackCarry (S-batched)
    offset = 0
    t_start = time.perf_counter()
    compile_s = 0.0
    ga_s = 0.0
    chunks = 0
    wasted = 0
    interrupted = False
    track_kw = dict(warm=opts.warm, warm_config=warm_cfg, mapping=mapping, mutant_radius=radius)
    if n_mutants is not None:
        track_kw["n_mutants"] = int(n_mutants)

    def emit(seq: _Seq, rec: dict, fb, gray):
        seq.jsonl.write(rec)
        seq.acc.add(rec)
        if rec["frame"] < seq.last_written:
            seq.sorted = False
        seq.last_written = rec["frame"]
        if seq.annot is not None:
            if gray is None:  # an unreadable frame: a grey placeholder keeps the video in step
                gray = np.full(seq.first_shape or (100, 100), 128, np.uint8)
            img = R.annotate_frame(gray, rec, contour_px=None if fb is None else fb.contour_px,
                                   scale=opts.scale, mm_per_px=opts.mm_per_px)
            seq.annot.write(rec["frame"], img)
        if on_record is not None:
            on_record(rec, fb)

    try:
        while not all(s.done for s in seqs):
            # ---------------------------------------------------------------- read
            for s in seqs:
                s.items = []
                n_proc = 0
                while not s.done and n_proc < T:
                    try:
                        fr = next(s.stream)
                    except StopIteration:
                        s.done = True
                        break
                    if fr.number in s.finished:
                        if s.first_shape is None and fr.gray is not None:
                            s.first_shape = fr.gray.shape
                        keep = None
                        if fr.number in s.missing_png:
                            keep = fr
                        if (s.last_ok_record is not None and fr.number == int(s.last_ok_record["frame"])
                                and fr.gray is not None):
                            s.last_ok_gray = fr.gray
                        s.items.append(_Item("skip", keep, fr.number, None, "", 0.0))
                        continue
                    fb, reason, sec = _segment_frame(fr, s, opts)
                    n_proc += 1
                    if fb is not None and fb.ok:
                        s.items.append(_Item("ok", fr, fr.number, fb, "", sec))
                    else:
                        s.items.append(_Item("failed", fr, fr.number, fb, reason, sec))
            # ---------------------------------------------------------------- track
            oks = [[it for it in s.items if it.kind == "ok"] for s in seqs]
            n_ok = [len(o) for o in oks]
            res = None
            if any(n_ok):
                need = max(int(it.fb.boundary.count) for o in oks for it in o)
                # room for the object to grow (a new bucket recompiles), within MAX_BUCKET
                roomy = max(bucket_for(need), min(bucket_for(int(math.ceil(need * 1.25))), MAX_BUCKET))
                if bucket is None:
                    bucket = roomy
                elif need > bucket:
                    old = bucket
                    bucket = roomy
                    if not opts.quiet:
                        _warn(f"a boundary of {need} points exceeds the bucket {old}: re-padding to "
                              f"{bucket} (one more compilation)")
                    if carry is not None:
                        carry = carry._replace(boundary=_repad_batched(carry.boundary, bucket))
                filler_any = oks[[i for i, n in enumerate(n_ok) if n][0]][0].fb.boundary
                flat = []
                for si, s in enumerate(seqs):
                    bs = [it.fb.boundary for it in oks[si]]
                    if bs:
                        fill = bs[-1]
                    elif carry is not None and bool(carry.have_prev[si]):
                        fill = Boundary(**{k: np.asarray(v)[si] for k, v in carry.boundary._asdict().items()})
                    else:
                        fill = filler_any
                    flat.extend(bs + [fill] * (T - len(bs)))
                frames_b = _stack(flat, bucket, (S, T))
                if carry is None:
                    carry = _host_carry(initial_carry(frames_b))
                carry = _resume_carry(carry, seqs, oks, bucket, opts)
                lengths = np.asarray(n_ok, np.int32)
                have_prev_before = np.asarray(carry.have_prev).copy()
                # recordings with nothing to track in this chunk must not make frame 0 of the
                # others cold (track cold-starts frame 0 when a carry has no grasp): mark them,
                # and restore after (their carry does not change: length 0)
                idle = (lengths == 0) & ~have_prev_before
                if idle.any():
                    carry = carry._replace(have_prev=have_prev_before | idle)
                cold_first = opts.warm and not bool(np.all(carry.have_prev))
                shape_key = (S, T, bucket, cold_first)
                if shape_key not in compiled:  # compile on a one-generation run
                    tc = time.perf_counter()
                    one = dict(max_generations=1, stall_generations=1)
                    kw = dict(track_kw, warm_config=warm_cfg.replace(**one))
                    jax.block_until_ready(track(frames_b, cfg.replace(**one), key, lengths=lengths, carry=carry,
                                                frame_offset=offset, **kw))
                    compile_s += time.perf_counter() - tc
                    compiled.add(shape_key)
                tg = time.perf_counter()
                out = track(frames_b, cfg, key, lengths=lengths, carry=carry, frame_offset=offset, **track_kw)
                jax.block_until_ready(out)
                wall = time.perf_counter() - tg
                ga_s += wall
                chunks += 1
                offset += T
                wasted += S * T - int(lengths.sum())
                res = jax.tree_util.tree_map(np.asarray, out._replace(carry=None))
                carry = _host_carry(out.carry)
                if idle.any():
                    carry = carry._replace(have_prev=np.where(idle, False, carry.have_prev))
                gens = res.grasp.generations.astype(np.float64)
                step = np.max(np.where(np.arange(T)[None, :] < lengths[:, None], gens, 0.0), axis=0)
                denom = max(float(np.sum(np.max(gens, axis=0))), 1.0)
                step_s = wall * step / denom  # (T,) seconds of each scan step (its latency)
            # ---------------------------------------------------------------- write
            for si, s in enumerate(seqs):
                slot = 0
                n_ok_s = n_fail_s = 0
                for it in s.items:
                    if it.kind == "skip":
                        _emit_skipped(s, it)
                        continue
                    fr = it.frame
                    src = fr.source
                    if it.kind == "failed":
                        fb = it.fb
                        rec = R.failed_record(
                            it.number, it.reason or "failed", seconds=it.seconds,
                            image_shape=None if fr.gray is None else fr.gray.shape,
                            touches_border=bool(fb.touches_border) if fb is not None else False,
                            points=len(fb.contour_px) if fb is not None and len(fb.contour_px) else None,
                            source=src, notes=fb.notes if fb is not None else ())
                        emit(s, rec, fb, fr.gray)
                        n_fail_s += 1
                        continue
                    t = slot
                    slot += 1
                    g = jax.tree_util.tree_map(lambda x: x[si, t], res.grasp)
                    sec_ga = float(step_s[t])
                    was_warm = opts.warm and (t > 0 or (bool(have_prev_before[si]) and not cold_first))
                    fb = it.fb
                    rec = R.grasp_record(
                        it.number, g, image_shape=fb.image_shape, mm_per_px=opts.mm_per_px,
                        seconds=it.seconds + sec_ga, seconds_vision=it.seconds, seconds_ga=sec_ga,
                        points=int(fb.boundary.count), touches_border=fb.touches_border,
                        travel_mm=float(res.total_travel[si, t]) if (t > 0 or have_prev_before[si]) else None,
                        warm=was_warm, source=src, notes=fb.notes)
                    emit(s, rec, fb, fr.gray)
                    n_ok_s += 1
                s.processed += n_ok_s + n_fail_s
                s.tracked += n_ok_s
                s.items = []
                progress.update(n_ok_s, n_fail_s)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        wall_total = time.perf_counter() - t_start
        summary = _finish(seqs, out_dir, opts, cfg, warm_cfg, dict(
            wall_seconds=wall_total, compile_seconds=compile_s, ga_seconds=ga_s, chunks=chunks,
            chunk_frames=T, bucket=bucket, padded_slots=wasted, interrupted=interrupted))
        progress.update(final=True)
    if interrupted:
        raise KeyboardInterrupt
    return summary


def _host_carry(c):
    """A TrackCarry with numpy leaves (cheap to edit between chunks)."""
    from .regrasp import TrackCarry

    return TrackCarry(Boundary(**_leaves(c.boundary)), np.asarray(c.indices), np.asarray(c.points),
                      np.asarray(c.have_prev))


def _resume_carry(carry, seqs, oks, bucket, opts):
    """Seed the carry of recordings resumed after an ok frame: re-segment that frame and
    take its recorded grasp (a warm start from where the last run stopped)."""
    from .regrasp import TrackCarry

    changed = False
    b = {k: np.array(v) for k, v in carry.boundary._asdict().items()}
    idx, pts, have = np.array(carry.indices), np.array(carry.points), np.array(carry.have_prev)
    for si, s in enumerate(seqs):
        if s.last_ok_gray is None or not oks[si]:
            continue  # nothing to seed, or keep it for the chunk that tracks a frame
        rec, gray = s.last_ok_record, s.last_ok_gray
        s.last_ok_gray = None
        if have[si] or not opts.warm:
            continue
        fb = next(vision.iter_boundaries(gray[None], mm_per_px=opts.mm_per_px, window=opts.window,
                                         min_points=opts.min_points, resample_mm=opts.resample_mm,
                                         max_bucket=MAX_BUCKET, **opts.segment))
        if not fb.ok or int(fb.boundary.count) != rec.get("points") or int(fb.boundary.count) > bucket:
            continue
        one = _stack([fb.boundary], bucket, (1,))
        for k in b:
            b[k][si] = np.asarray(getattr(one, k))[0]
        ii = np.asarray(rec["indices"], np.int32)
        idx[si] = ii
        pts[si] = np.asarray(fb.boundary.points)[ii]
        have[si] = True
        changed = True
    if not changed:
        return carry
    return TrackCarry(Boundary(**b), idx, pts, have)


def _emit_skipped(s: _Seq, it: _Item):
    """A frame finished by an earlier run: its PNG (or a re-drawn one) goes into the video."""
    if s.annot is None or not s.annot.video:
        return
    png = s.annot.png_path(it.number)
    if png.exists():
        img = cv2.imread(str(png), cv2.IMREAD_COLOR)
        if img is not None:
            s.annot.write(it.number, img, png=False)
            return
    rec = s.missing_png.pop(it.number, None)
    if rec is not None and it.frame is not None and it.frame.gray is not None:
        s.annot.write(it.number, R.annotate_frame(it.frame.gray, rec))


def _finish(seqs, out_dir: Path, opts: TrackOptions, cfg: GAConfig, warm_cfg: GAConfig, run: dict) -> dict:
    per = []
    for s in seqs:
        s.jsonl.close()
        video = s.annot.close() if s.annot is not None else None
        records = R.iter_jsonl(s.jsonl_path)
        if not s.sorted or s.records_before:
            records = iter(sorted(R.read_jsonl(s.jsonl_path), key=lambda r: int(r["frame"])))
        R.write_csv(records, s.out / "grasps.csv")
        summ = s.acc.summary(
            name=s.rec.name, input=s.rec.path, kind=s.rec.kind, out=str(s.out),
            frames_this_run=s.processed, frames_resumed=s.records_before,
            files={"jsonl": "grasps.jsonl", "csv": "grasps.csv",
                   "annotated": "annotated/" if (opts.annotate and opts.pngs) else None,
                   "video": None if not video or not video["video"] else Path(video["video"]).name},
            video=video)
        per.append(summ)
        if len(seqs) > 1:
            R.write_summary(summ, s.out / "summary.json")
    frames = sum(p["frames_this_run"] for p in per)
    busy = max(run["wall_seconds"] - run["compile_seconds"], 1e-9)
    summary = {
        "command": "jaxgrasp track",
        "recordings_count": len(per),
        "frames": sum(p["frames"] for p in per),
        "ok": sum(p["ok"] for p in per),
        "failed": sum(p["failed"] for p in per),
        "touches_border": sum(p["touches_border"] for p in per),
        "form_closure": sum(p["form_closure"] for p in per),
        "frames_this_run": frames,
        "fps": frames / busy if frames else None,
        "fps_including_compile": frames / max(run["wall_seconds"], 1e-9) if frames else None,
        **run,
        "config": {"source": opts.config_source, "ga": dataclasses.asdict(cfg),
                   "warm_ga": dataclasses.asdict(warm_cfg), "track": dict(opts.track)},
        "warm_start": opts.warm,
        "seed": opts.seed,
        "mm_per_px": opts.mm_per_px,
        "segment": dict(opts.segment),
        "window": opts.window,
        "min_points": opts.min_points,
        "resample_mm": opts.resample_mm,
        "recordings": per,
    }
    R.write_summary(summary, out_dir / "summary.json")
    return summary


# ============================================================================ demo
def iter_demo_frames(n: int = 60, *, size: int = 100, seed: int = 0, noise: float = 5.0,
                     blur: float = 0.8) -> Iterator[np.ndarray]:
    """Stream the frames of :func:`render_demo_frames` one at a time (bounded memory).

    Args:
      n, size, seed, noise, blur: as in :func:`render_demo_frames`.

    Returns:
      An iterator of (size, size) uint8 frames.
    """
    rng = np.random.default_rng(seed)
    ss = 4
    theta = np.linspace(0, 2 * np.pi, 240, endpoint=False)
    ks = np.arange(2, 6)
    a0 = rng.uniform(0.03, 0.10, len(ks))
    w = rng.uniform(0.02, 0.06, len(ks)) * rng.choice([-1, 1], len(ks))
    phi0 = rng.uniform(0, 2 * np.pi, len(ks))
    yy, xx = np.mgrid[0:size, 0:size] / max(size - 1, 1)
    light = 200.0 + 12.0 * (xx - 0.5) - 8.0 * (yy - 0.5)
    period = max(n, 40)
    for t in range(n):
        amp = a0 * (1.0 + 0.5 * np.sin(0.05 * t + phi0))
        r = 1.0 + np.sum(amp[:, None] * np.cos(ks[:, None] * theta[None] + phi0[:, None] + w[:, None] * t), 0)
        pod = 0.22 * (0.5 - 0.5 * np.cos(2 * np.pi * t / period))
        r += pod * np.exp(-((np.angle(np.exp(1j * (theta - 0.6 - 0.01 * t)))) / 0.35) ** 2)
        radius = 0.27 * size * r
        cx = 0.5 * size + 0.04 * size * np.sin(0.03 * t)
        cy = 0.5 * size + 0.03 * size * np.cos(0.025 * t)
        pts = np.stack([cx + radius * np.cos(theta), cy + radius * np.sin(theta)], 1)
        hi = np.zeros((size * ss, size * ss), np.uint8)
        cv2.fillPoly(hi, [np.rint((pts * ss + (ss - 1) / 2) * 16).astype(np.int32)], 255, cv2.LINE_AA, 4)
        cover = cv2.resize(hi, (size, size), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        img = light * (1 - cover) + 45.0 * cover
        if blur > 0:
            img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), blur)
        img = img + rng.normal(0.0, noise, img.shape)
        yield np.clip(np.rint(img), 0, 255).astype(np.uint8)


def render_demo_frames(n: int = 60, *, size: int = 100, seed: int = 0, noise: float = 5.0,
                       blur: float = 0.8) -> np.ndarray:
    """A slowly deforming dark blob on a light background, as a grey camera would see it.

    The outline is r(theta, t) = R (1 + sum_k a_k(t) cos(k theta + phi_k(t))), k = 2..5,
    with amplitudes and phases that drift a little each frame, and a pseudopod that grows
    and retracts once over the n frames; it is rasterised at 4x with ``cv2.fillPoly`` and
    averaged down (soft edges), blurred, lit with a mild gradient and given Gaussian
    sensor noise: a dark object of grey ~45 on a background of ~200. About 1 px per mm at
    the default size (the paper's 100x100 camera).

    Args:
      n: frames.
      size: the frame's side in pixels.
      seed: the noise and shape seed.
      noise: sensor noise sigma in grey levels.
      blur: Gaussian blur sigma in pixels (0: none).

    Returns:
      (n, size, size) uint8 frames.

    >>> render_demo_frames(2, size=64).shape
    (2, 64, 64)
    """
    return np.stack(list(iter_demo_frames(n, size=size, seed=seed, noise=noise, blur=blur)))


def write_video(path, frames, fps: float = 30.0) -> Path:
    """Write frames (grey or BGR; an array or any iterable, streamed) as a video: ``mp4v``,
    or ``.avi`` Motion-JPEG (with a warning) when OpenCV cannot write mp4 here.

    Args:
      path: the ``.mp4`` file.
      frames: (T, H, W) array or an iterable of (H, W) / (H, W, 3) uint8 frames.
      fps: frames per second.

    Returns:
      The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    it = iter(frames)
    try:
        first = next(it)
    except StopIteration:
        raise CLIError("no frames to write") from None
    h, w = first.shape[:2]
    for p, codec in ((path, "mp4v"), (path.with_suffix(".avi"), "MJPG")):
        vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*codec), float(fps), (w, h))
        if vw.isOpened():
            for f in _chain(first, it):
                vw.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR) if f.ndim == 2 else f)
            vw.release()
            if p != path:
                _warn(f"OpenCV cannot write mp4v here; wrote {p.name} (Motion-JPEG) instead")
            return p
        vw.release()
    raise CLIError(f"OpenCV cannot write a video to {path}")


def _chain(first, rest):
    yield first
    yield from rest


def _demo(args) -> int:
    t0 = time.perf_counter()
    out = Path(args.out)
    n = args.frames
    if n < 1:
        raise CLIError("--frames must be >= 1")
    print(f"rendering {n} frames of a slowly deforming dark object (100x100 px, noise and blur) ...")
    frames = render_demo_frames(n, seed=args.seed)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CLIError(f"cannot create {out}: {err}") from None
    video = write_video(out / "input.mp4", frames, fps=30.0)
    cfg, track_opts, source = load_config(args.config)
    opts = TrackOptions(config=cfg, track=track_opts, config_source=source, chunk=args.chunk or n, seed=args.seed,
                        progress=False, quiet=True, fps=30.0)
    recs = resolve_inputs([str(video)])
    picks = sorted({int(round(i * (n - 1) / 5)) for i in range(6)}) if n > 1 else [0]
    kept: dict[int, tuple] = {}
    print(f"tracking with the {source} GA (the first call compiles: a few seconds) ...\n")
    header = f"{'frame':>5}  {'contacts (column, row) px':<34} {'objective':>10} {'epsilon':>8} {'closure':>8} {'gens':>5} {'ms':>7}"
    print(header)
    print("-" * len(header))

    def row(rec, fb):
        if rec["status"] == "ok":
            c = " ".join(f"({x:.0f},{y:.0f})" for x, y in rec["contacts_px"])
            clo = "form" if rec["form_closure"] else "none"
            print(f"{rec['frame']:>5}  {c:<34} {rec['objective']:>10.1f} {rec['epsilon']:>8.4f} {clo:>8} "
                  f"{rec['generations']:>5} {1e3 * rec['seconds']:>7.2f}", flush=True)
        else:
            print(f"{rec['frame']:>5}  failed: {rec['reason']}", flush=True)
        if rec["frame"] in picks and fb is not None and fb.ok:
            kept[rec["frame"]] = (fb.boundary, rec)

    summary = run_tracking(recs, out, opts, on_record=row)
    fig_path = None
    if kept:
        try:
            from . import plot

            frames_k = sorted(kept)
            letters = "abcdef"
            fig_path = out / "figure.png"
            plot.plot_sequence(
                [kept[f][0] for f in frames_k], [kept[f][1] for f in frames_k],
                titles=[f"({letters[i]}) frame {f}" for i, f in enumerate(frames_k)],
                suptitle="jaxgrasp demo: four-finger form-closure grasps of a deforming object",
                path=fig_path)
        except ImportError as err:
            _warn(f"{err}; skipped figure.png")
    ok, failed = summary["ok"], summary["failed"]
    print()
    print(f"{summary['frames']} frames: {ok} ok, {failed} failed, {summary['form_closure']} in form closure; "
          f"{summary['fps']:.1f} frames/s after {summary['compile_seconds']:.1f} s of compilation; "
          f"total {time.perf_counter() - t0:.1f} s")
    rec_summary = summary["recordings"][0]
    print(f"results in {out}/:")
    print(f"  {video.name:<16} the rendered input video")
    print(f"  {'grasps.jsonl':<16} one record per frame       {'grasps.csv':<14} the same as a table")
    vid = (rec_summary.get("video") or {}).get("video")
    print(f"  {'annotated/':<16} NNNNN.png per frame        "
          f"{(Path(vid).name if vid else '-'):<14} the annotated video")
    print(f"  {'summary.json':<16} counts and timings" + (f"         {'figure.png':<14} paper-style panel (a-f)"
                                                         if fig_path else ""))
    return EXIT_OK if failed == 0 else EXIT_FAILED


# ============================================================================ track
def _positive_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {s}")
    return v


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _nonneg_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {s!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _track(args) -> int:
    cfg, track_opts, source = load_config(args.config)
    seg = {"object": args.object}
    if args.threshold is not None:
        if not 0 <= args.threshold <= 255:
            raise CLIError(f"--threshold must lie in [0, 255], got {args.threshold}")
        seg.update(method="fixed", threshold=args.threshold)
    if args.bucket is not None and (args.bucket % BUCKET_MULTIPLE or args.bucket > MAX_BUCKET):
        raise CLIError(f"--bucket must be a multiple of {BUCKET_MULTIPLE} up to {MAX_BUCKET}, got {args.bucket}")
    if args.min_points < 4:
        raise CLIError(f"--min-points must be >= 4, got {args.min_points}")
    recs = resolve_inputs(args.inputs)
    opts = TrackOptions(
        config=cfg, track=track_opts, config_source=source, warm=not args.cold, mm_per_px=args.mm_per_px,
        window=args.window, min_points=args.min_points, resample_mm=args.resample_mm, segment=seg,
        chunk=args.chunk, seed=args.seed, bucket=args.bucket, annotate=not args.no_annotated,
        pngs=not args.no_pngs, scale=args.annotate_scale, resume=args.resume, fps=args.fps,
        progress=True if args.progress else None, quiet=args.quiet)
    summary = run_tracking(recs, Path(args.out), opts)
    if not args.quiet:
        n_rec = summary["recordings_count"]
        border = f", {summary['touches_border']} touching the border" if summary["touches_border"] else ""
        fps = f"; {summary['fps']:.1f} frames/s" if summary.get("fps") else ""
        print(f"tracked {summary['frames']} frames of {n_rec} recording{'s' * (n_rec > 1)}: "
              f"{summary['ok']} ok, {summary['failed']} failed{border}{fps}; results in {args.out}")
        if summary["failed"]:
            kinds = {}
            for p in summary["recordings"]:
                for k, v in p["failure_kinds"].items():
                    kinds[k] = kinds.get(k, 0) + v
            print("failed frames: " + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())), file=sys.stderr)
    return EXIT_OK if summary["failed"] == 0 else EXIT_FAILED


# ============================================================================ parser
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors: exit 2 with the usual message
        self.print_usage(sys.stderr)
        print(f"{PROG}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_ERROR)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``jaxgrasp`` command."""
    p = _Parser(prog=PROG, description="Four-finger form-closure grasps of deforming objects, frame by frame "
                                       "(Dutta, Obinata, Terachi 2007), in JAX.")
    from . import __version__

    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    t = sub.add_parser("track", help="track grasps through videos, image folders or globs",
                       description="Segment every frame, find four contacts in form closure with the GA "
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
    t.add_argument("--object", choices=("dark", "light", "auto"), default="dark",
                   help="object polarity: dark on light (the paper's black cloth; default), light, or auto")
    t.add_argument("--threshold", type=float, default=None, metavar="G",
                   help="a fixed grey threshold instead of Otsu's")
    t.add_argument("--resume", action="store_true",
                   help="keep DIR's records and track only the frames without one (warm from the last grasp)")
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
    t.add_argument("--no-annotated", action="store_true", help="write no annotated frames or video")
    t.add_argument("--no-pngs", action="store_true", help="write the annotated video but not the PNGs")
    t.add_argument("--progress", action="store_true", help="draw the progress bar even when stderr is not a terminal")
    t.add_argument("-q", "--quiet", action="store_true", help="no progress and no final line")
    t.set_defaults(func=_track)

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
    d.set_defaults(func=_demo)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``jaxgrasp`` command.

    Args:
      argv: the arguments (default ``sys.argv[1:]``).

    Returns:
      The exit status: 0 all frames ok, 3 some frames failed, 2 usage or input error,
      130 interrupted.
    """
    # FFmpeg's own messages about a corrupt video ("moov atom not found") would precede
    # ours on stderr; the user can still turn them on by setting the variable
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, usage errors
        return e.code if isinstance(e.code, int) else EXIT_ERROR
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return EXIT_ERROR
    try:
        return args.func(args)
    except CLIError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except vision.VisionError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        out = getattr(args, "out", None)
        print(f"\n{PROG}: interrupted; finished frames are in {out} (continue with --resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
