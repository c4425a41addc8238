"""Finding frame files: file kinds by ending, natural sort order, the files of a folder or
a glob, skip warnings (no OpenCV).

The one implementation behind both the frame sources (:func:`~jaxgrasp.vision.iter_frames`)
and the recordings of ``jaxgrasp track`` (:func:`~jaxgrasp.vision.resolve_inputs`).
Hidden files (names starting with ".") are never frames and are skipped silently.
"""
from __future__ import annotations

import glob
import os
import re
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

from .errors import VisionError, VisionWarning

__all__ = [
    "FRAME_EXTENSIONS",
    "IMAGE_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "FrameFiles",
    "folder_frame_files",
    "frame_files",
    "glob_frame_files",
    "is_glob",
    "natural_key",
    "warn_skipped",
]

#: File name endings read as still images (one frame each, ``cv2.imdecode``). Everything
#: else given as a single file or in a list (videos, animated ``.gif``) is read with
#: ``cv2.VideoCapture`` and contributes all its frames.
IMAGE_EXTENSIONS = frozenset({
    ".png", ".jpg", ".jpeg", ".jpe", ".bmp", ".dib", ".tif", ".tiff", ".pgm", ".ppm",
    ".pbm", ".pnm", ".pxm", ".webp", ".jp2", ".sr", ".ras", ".exr", ".hdr", ".pic", ".avif",
})
#: Endings that count as frames inside a folder or a glob (still images and GIFs, one
#: frame each).
FRAME_EXTENSIONS = IMAGE_EXTENSIONS | {".gif"}
#: Files in a folder of recordings that are read as videos.
VIDEO_EXTENSIONS = frozenset({
    ".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".wmv", ".webm", ".flv", ".ogv",
    ".3gp", ".mjpeg", ".mjpg", ".h264", ".ts", ".mts",
})
_GLOB_CHARS = re.compile(r"[*?\[]")


def natural_key(path: str | os.PathLike) -> list:
    """Sort key of a file: by name, digit runs compared as numbers (``t2`` before ``t10``).

    >>> sorted(["t10.png", "t2.png", "T1.png"], key=natural_key)
    ['T1.png', 't2.png', 't10.png']
    """
    parts = re.split(r"(\d+)", Path(path).name)
    return [(0, int(p), p) if p.isdigit() else (1, 0, p.lower()) for p in parts]


def is_glob(spec: str | os.PathLike) -> bool:
    """Whether a path holds glob characters (``*``, ``?``, ``[``)."""
    return bool(_GLOB_CHARS.search(str(spec)))


class FrameFiles(NamedTuple):
    """The entries of a folder or a glob, sorted by :func:`natural_key`.

    Fields:
      files: the frame files (endings in :data:`FRAME_EXTENSIONS`).
      skipped: the other files (not folders, not hidden files).
    """

    files: list
    skipped: list


def frame_files(entries: Iterable[Path]) -> FrameFiles:
    """Split paths into frame files and skipped files, each in natural order.

    Args:
      entries: paths (a folder's entries, a glob's matches); folders and hidden files are
        left out of both lists.

    Returns:
      A :class:`FrameFiles`.
    """
    files, skipped = [], []
    for p in map(Path, entries):
        if p.name.startswith(".") or p.is_dir():
            continue
        (files if p.suffix.lower() in FRAME_EXTENSIONS else skipped).append(p)
    return FrameFiles(sorted(files, key=natural_key), sorted(skipped, key=natural_key))


def warn_skipped(skipped: list, where: str) -> None:
    """Warn (:class:`VisionWarning`) about the non-image files of a folder or glob, if any.

    Args:
      skipped: the skipped paths (``FrameFiles.skipped``).
      where: what they were skipped from, e.g. ``"folder frames"``.
    """
    if not skipped:
        return
    names = ", ".join(p.name for p in skipped[:5])
    more = f" and {len(skipped) - 5} more" if len(skipped) > 5 else ""
    warnings.warn(f"skipped {len(skipped)} non-image file(s) in {where}: {names}{more}", VisionWarning,
                  stacklevel=3)


def folder_frame_files(folder: Path) -> list[Path]:
    """The frame files of a folder, in natural order; other files are skipped with a warning.

    Raises:
      VisionError: the folder cannot be listed or holds no frame files.
    """
    try:
        found = frame_files(folder.iterdir())
    except OSError as err:
        raise VisionError(f"cannot read folder {folder}: {err}") from None
    warn_skipped(found.skipped, f"folder {folder}")
    if not found.files:
        raise VisionError(f"no frames: no image files in folder {folder}")
    return found.files


def glob_frame_files(pattern: str) -> list[Path]:
    """The frame files that match a glob pattern (``~`` expanded), in natural order; other
    matching files are skipped with a warning.

    Raises:
      VisionError: no frame file matches.
    """
    matches = [Path(p) for p in glob.glob(os.path.expanduser(pattern))]
    found = frame_files(matches)
    warn_skipped(found.skipped, f"pattern {pattern}")
    if not found.files:
        why = "no files match it at all" if not matches else f"{len(matches)} paths match, none an image file"
        raise VisionError(f"no frames: no image files match the pattern {pattern} ({why})")
    return found.files
