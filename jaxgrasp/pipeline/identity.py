"""What a run's outputs belong to: each recording's identity, written before its first record
(``input.json``) and checked by ``--resume``, and the refusal to run over an earlier run.

The identity is the recording's path, its size in bytes, its frame count and a SHA-256 of
its first bytes (a video's first MiB: its header and first frames; an image recording's
first three files): cheap at the start of a run and different for any other recording.
"""
from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path

from ..atomic import write_text
from ..results import writing
from ..vision import Recording
from .options import PipelineWarning

__all__ = [
    "IDENTITY_FILE",
    "RUN_FILES",
    "ResumeError",
    "check_fresh",
    "check_resumable",
    "recording_identity",
    "write_identity",
]

#: The file of a recording's output folder that records what it was made from.
IDENTITY_FILE = "input.json"
#: The files whose presence means a folder holds a run.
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
    differ = [k for k in _CONTENT_FIELDS if before.get(k) != identity.get(k)]
    if _grew(before, identity, differ):
        warnings.warn(f"resuming {out}: the recording grew from {before['n_frames']} to {identity['n_frames']} "
                      "frames", PipelineWarning, stacklevel=3)
        differ = []
    if differ:
        said = "; ".join(f"{k} {before.get(k)!r} then, {identity.get(k)!r} now" for k in differ)
        raise ResumeError(f"--resume: {out} holds the results of another recording ({before.get('path')}): "
                          f"{said}. Resume with the same input, or start afresh with --overwrite")
    if before.get("path") != identity["path"]:
        warnings.warn(f"resuming {out}: the recording was {before.get('path')}, now {identity['path']} "
                      "(same content)", PipelineWarning, stacklevel=3)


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
