"""What a run's outputs belong to: each recording's identity, written before its first record
(``input.json``) and checked by ``--resume``, and the refusal to run over an earlier run.

The identity is the recording's path, its size in bytes, its frame count and a SHA-256 of
its first bytes (a video's first MiB: its header and first frames; an image recording's
first three files): cheap at the start of a run and different for any other recording.

A run's identity is also its settings (:func:`run_settings`, ``DIR/settings.json``): every
option that changes a record (the config, its file's content, the scale, the boundary
model, the objective and tolerances, the solver, warm or cold, segmentation, refine, seed,
window, resampling, fewest points, a fixed bucket, the package version), one flat field
each, so that ``--resume`` compares them field by field and names each that changed. What
does not change a record (chunk, annotated frames, PNGs, progress, quiet, fps, scale, the
compile cache, Ray) is not in it and does not block a resume.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import warnings
from pathlib import Path

from .. import __version__
from ..atomic import write_text
from ..results import writing
from ..vision import Recording, SegmentParams
from .options import PipelineWarning, TrackOptions

__all__ = [
    "IDENTITY_FILE",
    "RUN_FILES",
    "SETTINGS_FILE",
    "ResumeError",
    "check_fresh",
    "check_not_flat",
    "check_resumable",
    "check_settings",
    "holds_flat_run",
    "recording_identity",
    "resume_folders",
    "run_settings",
    "write_identity",
    "write_settings",
]

#: The file of a recording's output folder that records what it was made from.
IDENTITY_FILE = "input.json"
#: The file of DIR that records the settings of the run (:func:`run_settings`).
SETTINGS_FILE = "settings.json"
#: The files whose presence means a folder holds a run (DIR's settings.json alone does
#: not: a run that stopped before its first recording started left nothing to keep).
RUN_FILES = ("grasps.jsonl", IDENTITY_FILE, "summary.json")
_HASHED_BYTES = 1 << 20
_HASHED_FILES = 3
#: The fields that must match for ``--resume`` (the path may differ: a moved recording).
_CONTENT_FIELDS = ("kind", "size_bytes", "n_frames", "head_sha256")


class ResumeError(ValueError):
    """An output folder does not fit the run asked for: an earlier run there without
    ``--resume`` or ``--overwrite``, or ``--resume`` with other inputs."""


def _head_hash(files: list[Path], per_file: int, *, names: bool) -> str:
    digest = hashlib.sha256()
    for f in files:
        if names:  # an image recording's order is its file names'
            digest.update(f.name.encode())
        with open(f, "rb") as fh:
            digest.update(fh.read(per_file))
    return digest.hexdigest()


def recording_identity(recording: Recording) -> dict:
    """The identity of a recording (see the module docstring).

    Args:
      recording: from ``vision.resolve_inputs``.

    Returns:
      ``{"path", "kind", "size_bytes", "n_frames", "head_sha256"}``.
    """
    files = [Path(recording.path)] if recording.kind == "video" else [Path(f) for f in recording.files]
    size = sum(os.stat(f).st_size for f in files)
    video = recording.kind == "video"
    head = _head_hash(files[:1] if video else files[:_HASHED_FILES], _HASHED_BYTES, names=not video)
    return {"path": str(Path(recording.path).resolve()) if recording.kind != "glob" else recording.path,
            "kind": recording.kind, "size_bytes": size, "n_frames": recording.n_frames, "head_sha256": head}


def write_identity(out: Path, identity: dict) -> None:
    """Write ``out/input.json`` (whole or not at all)."""
    path = out / IDENTITY_FILE
    with writing(path):
        write_text(path, json.dumps(identity, indent=2) + "\n")


def check_resumable(out: Path, identity: dict) -> None:
    """Refuse to resume ``out`` with a recording other than the one its records are of.

    Args:
      out: the recording's output folder.
      identity: :func:`recording_identity` of the recording given now.

    Raises:
      ResumeError: the recorded identity differs in kind, size, frame count or content
        (an image folder or glob may have gained frames after the same first ones).

    Warns:
      PipelineWarning: the folder has records but no ``input.json`` (a run of an older
        version, or one killed before it started), or the recording moved.
    """
    path = out / IDENTITY_FILE
    if not path.exists():
        if (out / "grasps.jsonl").exists():
            warnings.warn(f"{out} has records but no {IDENTITY_FILE}: cannot check that they are of "
                          f"{identity['path']}", PipelineWarning, stacklevel=3)
        return
    try:
        before = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ResumeError(f"cannot read {path} ({err}): start afresh with --overwrite") from None
    differ = _differences(before, identity)
    if not differ and before.get("n_frames") != identity.get("n_frames"):
        warnings.warn(f"resuming {out}: the recording grew from {before['n_frames']} to {identity['n_frames']} "
                      "frames", PipelineWarning, stacklevel=3)
    if differ:
        said = _said(before, identity, differ)
        raise ResumeError(f"--resume: {out} holds the results of another recording ({before.get('path')}): "
                          f"{said}. Resume with the same input, or start afresh with --overwrite")
    if before.get("path") != identity["path"]:
        warnings.warn(f"resuming {out}: the recording was {before.get('path')}, now {identity['path']} "
                      "(same content)", PipelineWarning, stacklevel=3)


def _differences(before: dict, now: dict) -> list[str]:
    """The content fields in which two identities differ; none for an image recording that
    only grew."""
    differ = [k for k in _CONTENT_FIELDS if before.get(k) != now.get(k)]
    return [] if _grew(before, now, differ) else differ


def _said(before: dict, now: dict, differ: list[str]) -> str:
    return "; ".join(f"{k} {before.get(k)!r} then, {now.get(k)!r} now" for k in differ)


def _earlier_identities(out: Path) -> dict[str, dict]:
    """The identities in DIR/<name>/input.json of an earlier run, by folder name (one that
    cannot be read counts: :func:`check_resumable` reports it)."""
    found = {}
    for folder in sorted(p for p in out.iterdir() if (p / IDENTITY_FILE).is_file()):
        try:
            found[folder.name] = json.loads((folder / IDENTITY_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            found[folder.name] = {}
    return found


def resume_folders(out: Path, recordings: list[Recording]) -> list[Path]:
    """Each recording's output folder for ``--resume``: ``DIR/<name>/`` when the earlier run
    has it, else the earlier folder of a recording with the same content (a moved or
    renamed file); a DIR without an earlier run starts afresh.

    Args:
      out: DIR.
      recordings: the recordings given now.

    Returns:
      One folder per recording, in order.

    Raises:
      ResumeError: a recording is not one of the earlier run's, or one of those is not
        given now (the summary over all would lose it).
    """
    earlier = _earlier_identities(out)
    if not earlier:
        return [out / r.name for r in recordings]
    folders: list[Path] = []
    for r in recordings:
        if r.name in earlier:
            folders.append(out / r.name)
            continue
        now = recording_identity(r)
        same = [name for name, before in earlier.items()
                if before and not _differences(before, now) and out / name not in folders]
        if same:
            folders.append(out / same[0])
            continue
        said = ""
        if len(earlier) == 1 and len(recordings) == 1:
            ((name, before),) = earlier.items()
            said = f" ({out / name} holds {before.get('path')}: {_said(before, now, _differences(before, now))})"
        raise ResumeError(f"--resume: {r.path} is another recording than those of the run in {out}{said}. "
                          "Resume with the same inputs, track it into another --out, or start afresh with "
                          "--overwrite")
    left = sorted(set(earlier) - {f.name for f in folders})
    if left:
        raise ResumeError(f"--resume: the run in {out} also tracked {', '.join(left)}, not given now: resume "
                          "with the same inputs (its summary is over all of them), or start afresh with --overwrite")
    return folders


def _grew(before: dict, now: dict, differ: list[str]) -> bool:
    """An image recording that gained frames (a camera still writing): the same first
    files, more of them. A video that changed size is another file."""
    return (now["kind"] in ("folder", "glob") and set(differ) <= {"size_bytes", "n_frames"}
            and isinstance(before.get("n_frames"), int) and now["n_frames"] > before["n_frames"])


def check_fresh(folders: list[Path]) -> None:
    """Refuse to start a run over an earlier one (its records would be lost).

    Args:
      folders: the output folders of the run (DIR and each recording's folder).

    Raises:
      ResumeError: one of them holds a run's files.
    """
    for folder in folders:
        found = [name for name in RUN_FILES if (folder / name).exists()]
        if found:
            raise ResumeError(f"{folder} holds an earlier run ({', '.join(found)}): continue it with --resume, or "
                              "start afresh with --overwrite (deletes its results)")


def holds_flat_run(out: Path) -> bool:
    """Whether DIR itself holds a recording's records (the layout before 0.2)."""
    return (out / "grasps.jsonl").exists() and (out / IDENTITY_FILE).exists()


def check_not_flat(out: Path, names: list[str]) -> None:
    """Refuse to resume a run written in the layout before 0.2, where a single recording's
    files lay in DIR itself: resuming into ``DIR/<name>/`` would start afresh beside them.

    Args:
      out: DIR.
      names: the recordings' folder names.

    Raises:
      ResumeError: DIR holds a recording's records itself.
    """
    if holds_flat_run(out):
        where = out / names[0] if len(names) == 1 else out / "<name>"
        raise ResumeError(f"{out} holds a run in the layout before jaxgrasp 0.2 (grasps.jsonl in {out} itself; "
                          f"each recording now writes into {where}/): move its files there to resume it, or "
                          "start afresh with --overwrite (deletes its results)")


# ============================================================================ settings
#: The option of ``jaxgrasp track`` that sets a settings field, for the messages.
_OPTION_OF = {
    "jaxgrasp": "the jaxgrasp version", "config": "--config", "config_sha256": "--config: the file's content",
    "mm_per_px": "--mm-per-px", "boundary_model": "--boundary", "solver": "--solver", "warm": "--cold",
    "seed": "--seed", "window": "--window", "resample_mm": "--resample-mm", "min_points": "--min-points",
    "bucket": "--bucket", "refine": "--refine", "ga.objective": "--objective",
    "problem.fingers": "--fingers", "problem.friction": "--friction", "hold": "--hold",
    "problem.normal_tolerance_deg": "--normal-tolerance",
    "problem.slide_tolerance_mm": "--slide-tolerance or --slide-tolerance-mm",
    "ga.normal_tolerance_deg": "--normal-tolerance",
    "ga.slide_tolerance_mm": "--slide-tolerance or --slide-tolerance-mm", "segment.object": "--object",
    "segment.min_contrast": "--min-contrast", "segment.method": "--threshold", "segment.threshold": "--threshold",
}


def run_settings(opts: TrackOptions) -> dict:
    """The settings of a run that change its records, as one flat ``{field: value}``
    (JSON values): what ``--resume`` compares field by field.

    Args:
      opts: the run's options.

    Returns:
      ``jaxgrasp`` (the version), ``config`` (its source), ``config_sha256``, ``ga.<field>``
      for every ``GAConfig`` field (the objective and robust tolerances among them),
      ``track.<field>`` for the warm-frame policy, ``segment.<field>`` for every
      ``SegmentParams`` field (defaults filled in), ``mm_per_px``, ``boundary_model``,
      ``solver``, ``warm``, ``refine`` (its fields, or None), ``seed``, ``window``,
      ``resample_mm``, ``min_points`` and ``bucket`` (a fixed bucket pads every frame
      alike: the GA's draws follow it), and for a frictional run ``problem.<field>`` for
      every ``GraspProblem`` field and ``hold``.
    """
    settings = {"jaxgrasp": __version__, "config": opts.config_source, "config_sha256": opts.config_sha256}
    for prefix, fields in (("ga", dataclasses.asdict(opts.config)), ("track", dataclasses.asdict(opts.tracking)),
                           ("segment", dataclasses.asdict(SegmentParams.from_kwargs(opts.segment)))):
        settings.update({f"{prefix}.{k}": v for k, v in fields.items()})
    settings.update(mm_per_px=opts.mm_per_px, boundary_model=opts.boundary_model, solver=opts.solver,
                    warm=opts.warm, refine=None if opts.refine is None else dataclasses.asdict(opts.refine),
                    seed=opts.seed, window=opts.window, resample_mm=opts.resample_mm, min_points=opts.min_points,
                    bucket=opts.bucket)
    if opts.frictional:  # only then: the settings of a frictionless run read as they did before friction
        settings.update({f"problem.{k}": v for k, v in opts.problem.fields().items()}, hold=opts.hold)
    return json.loads(json.dumps(settings))  # as read back: tuples as lists, numbers as JSON has them


def write_settings(out: Path, settings: dict) -> None:
    """Write ``out/settings.json`` (whole or not at all)."""
    path = out / SETTINGS_FILE
    with writing(path):
        write_text(path, json.dumps(settings, indent=2) + "\n")


def check_settings(out: Path, settings: dict) -> None:
    """Refuse to resume the run in ``out`` with settings other than its own: its records
    and the new ones would disagree, and the summary would claim the new settings for all.

    Args:
      out: DIR of a run being resumed.
      settings: :func:`run_settings` of the run asked for now.

    Raises:
      ResumeError: a field differs (the message names each, with the option that sets it,
        the value then and now; the config's source alone may differ when its file's
        content is the same), ``settings.json`` cannot be read, or DIR holds records of
        a run that recorded no settings (written before jaxgrasp recorded them: its
        settings cannot be checked, so it is not resumed).
    """
    if not _earlier_identities(out):
        return  # nothing to resume: the run starts afresh
    path = out / SETTINGS_FILE
    if not path.exists():
        raise ResumeError(f"--resume: {out} holds a run without {SETTINGS_FILE} (written before jaxgrasp recorded "
                          "a run's settings): they cannot be checked against these, so its records are not resumed. "
                          "Start afresh with --overwrite (deletes its results), or track into another --out")
    try:
        before = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(before, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as err:
        raise ResumeError(f"cannot read {path} ({err}): start afresh with --overwrite") from None
    differ = [k for k in (*settings, *(k for k in before if k not in settings)) if before.get(k) != settings.get(k)]
    if before.get("config_sha256") is not None and before.get("config_sha256") == settings.get("config_sha256"):
        differ = [k for k in differ if k != "config"]  # the same file's content elsewhere: the same records
    if differ:
        said = "; ".join(_setting_said(k, before, settings) for k in differ)
        raise ResumeError(f"--resume: {out} was tracked with other settings: {said}. Resume with the settings of "
                          "that run, or start afresh with --overwrite (deletes its results)")


def _setting_said(key: str, before: dict, now: dict) -> str:
    """``key (--option) OLD then, NEW now`` (a field one side lacks: "not recorded")."""
    option = _OPTION_OF.get(key)
    then = repr(before[key]) if key in before else "not recorded"
    new = repr(now[key]) if key in now else "not recorded"
    return f"{key}{f' ({option})' if option else ''} {then} then, {new} now"
