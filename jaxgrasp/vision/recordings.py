"""Recordings: the command line's inputs as named frame sequences, read frame by frame.

A recording is a video, an image folder, a glob or one image; a folder without images
is a folder of recordings (each subfolder of images and each video in it is one).
Unlike :func:`~jaxgrasp.vision.iter_frames`, reading a recording never stops at a bad
frame: an image that cannot be decoded is a :class:`Frame` with an error, so a tracking
run records that frame as failed and goes on. A video that ends before the frame count its
container reports warns, and its :class:`RecordingFrames` says how many frames it gave.
"""
from __future__ import annotations

import dataclasses
import re
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .discovery import (
    IMAGE_EXTENSIONS,
    VIDEO_EXTENSIONS,
    frame_files,
    glob_frame_files,
    is_glob,
    natural_key,
    warn_skipped,
)
from .errors import VisionError, VisionWarning
from .frames import probe_video, read_image, video_frames

__all__ = ["Frame", "Recording", "RecordingFrames", "iter_recording", "resolve_inputs"]


@dataclasses.dataclass
class Recording:
    """One input sequence.

    Attributes:
      name: a unique name (the output subfolder when there are several).
      path: what the user gave (or the entry of a folder of recordings).
      kind: "video", "folder", "glob" or "image".
      files: the frame files of a folder/glob/image, in order (None for a video).
      n_frames: the number of frames when known: a folder's files, or the count a video's
        container reports, which a truncated video falls short of (it warns when read;
        :attr:`RecordingFrames.frames_read` counts the frames it gave).
      fps: the video's frame rate, when known.
    """

    name: str
    path: str
    kind: str
    files: list | None = None
    n_frames: int | None = None
    fps: float | None = None


class Frame(NamedTuple):
    """One frame of a recording as read.

    Fields:
      number: the frame's position in its recording (0-based).
      gray: the (H, W) uint8 frame, None when it could not be read.
      error: why it could not be read ("" when it was).
      source: the frame's file name, for image recordings (None for a video).
    """

    number: int
    gray: np.ndarray | None
    error: str
    source: str | None


def _video_recording(path: Path) -> Recording:
    n, fps = probe_video(path)
    return Recording(path.stem, str(path), "video", None, n, fps)


def _image_recording(path: Path) -> Recording:
    try:
        read_image(path, where=path.name)
    except VisionError as err:
        raise VisionError(f"unreadable image file {path}: {err}") from None
    return Recording(path.stem, str(path), "image", [path], 1, None)


def _folder_recordings(path: Path) -> list[Recording]:
    """An image folder is one recording; a folder without images is a folder of recordings."""
    try:
        entries = sorted(path.iterdir(), key=natural_key)
    except OSError as err:
        raise VisionError(f"cannot read folder {path}: {err}") from None
    found = frame_files(entries)
    if found.files:
        warn_skipped(found.skipped, f"folder {path}")
        return [Recording(path.name or "frames", str(path), "folder", found.files, len(found.files), None)]
    recordings, skipped = [], []
    for entry in entries:
        if entry.name.startswith("."):
            continue
        if entry.is_dir():
            sub = frame_files(entry.iterdir())
            if sub.files:
                warn_skipped(sub.skipped, f"folder {entry}")
                recordings.append(Recording(entry.name, str(entry), "folder", sub.files, len(sub.files), None))
            else:
                skipped.append(entry.name + "/")
        elif entry.suffix.lower() in VIDEO_EXTENSIONS:
            recordings.append(_video_recording(entry))
        else:
            skipped.append(entry.name)
    if not recordings:
        raise VisionError(f"no frames: folder {path} holds no image files, no videos and no subfolders of images")
    if skipped:
        warnings.warn(f"skipped {len(skipped)} entr{'y' if len(skipped) == 1 else 'ies'} of {path} that are not "
                      f"recordings: {', '.join(skipped[:5])}{' ...' if len(skipped) > 5 else ''}", VisionWarning,
                      stacklevel=3)
    return recordings


def _glob_recording(spec: str) -> Recording:
    files = glob_frame_files(spec)
    return Recording(files[0].parent.name or "frames", spec, "glob", files, len(files), None)


def _make_names_unique(recordings: list[Recording]) -> None:
    """Names safe as folder names, a second "a" becoming "a-2"."""
    seen: dict[str, int] = {}
    for r in recordings:
        base = re.sub(r"[^\w.-]+", "_", r.name) or "recording"
        k = seen.get(base, 0)
        seen[base] = k + 1
        r.name = base if k == 0 else f"{base}-{k + 1}"


def resolve_inputs(inputs: Sequence[str]) -> list[Recording]:
    """Turn inputs into recordings, checked: every path exists, every video opens and
    yields a frame, every folder holds frames.

    Args:
      inputs: video files, image folders, globs, single images, or folders of recordings.

    Returns:
      A list of :class:`Recording`, names made unique.

    Raises:
      VisionError: a missing path, an unreadable or corrupt file, zero frames.

    Warns:
      VisionWarning: files and entries skipped as neither frames nor recordings.
    """
    recordings: list[Recording] = []
    for spec in inputs:
        path = Path(spec).expanduser()
        if path.is_dir():
            recordings.extend(_folder_recordings(path))
        elif path.is_file():
            is_image = path.suffix.lower() in IMAGE_EXTENSIONS
            recordings.append(_image_recording(path) if is_image else _video_recording(path))
        elif path.exists():
            raise VisionError(f"not a file or folder: {path}")
        elif is_glob(spec):
            recordings.append(_glob_recording(str(spec)))
        else:
            raise VisionError(f"no such file or folder: {spec}")
    if not recordings:
        raise VisionError("no recordings to track")
    _make_names_unique(recordings)
    return recordings


class RecordingFrames(Iterator[Frame]):
    """A recording's frames as they are read (what :func:`iter_recording` returns).

    An iterator of :class:`Frame` that counts what it gave, so that after the iteration a
    caller can tell a video that ended early (a truncated file: OpenCV stops decoding
    before the count its container reports) from a complete one.

    Args:
      recording: the recording to read.

    Attributes:
      recording: the recording read.
      frames_read: the frames given so far; once the iterator is exhausted, every frame
        the recording gave (an unreadable image counts: it is a frame with an error).
      finished: whether the iterator is exhausted.
    """

    def __init__(self, recording: Recording):
        self.recording = recording
        self.frames_read = 0
        self.finished = False
        self._frames = _read_frames(recording)

    def __iter__(self) -> RecordingFrames:
        return self

    def __next__(self) -> Frame:
        try:
            frame = next(self._frames)
        except StopIteration:
            self.finished = True
            raise
        self.frames_read += 1
        return frame

    @property
    def shortfall(self) -> int:
        """How many of the recording's ``n_frames`` never came: 0 until the iterator is
        exhausted, and when ``n_frames`` is unknown."""
        expected = self.recording.n_frames
        if not self.finished or expected is None:
            return 0
        return max(0, expected - self.frames_read)

    def close(self) -> None:
        """Stop reading early and release the video (as a generator's ``close``)."""
        self._frames.close()


def iter_recording(recording: Recording) -> RecordingFrames:
    """Stream a recording's frames, one at a time (bounded memory).

    Args:
      recording: a :class:`Recording` (from :func:`resolve_inputs`).

    Returns:
      A :class:`RecordingFrames`, an iterator of :class:`Frame`. An image file that cannot
      be decoded gives ``gray=None`` and the error; a video ends where OpenCV stops
      decoding. After the iteration its ``frames_read`` is the number of frames read and
      its ``shortfall`` how many of ``recording.n_frames`` never came.

    Raises:
      VisionError: a video that no longer opens (at the first frame).

    Warns:
      VisionWarning: a video that ends before the frame count its container reports
        (at the end of the iteration; ``shortfall`` is then positive).
    """
    return RecordingFrames(recording)


def _read_frames(recording: Recording) -> Iterator[Frame]:
    if recording.kind == "video":
        for i, (gray, _) in enumerate(video_frames(recording.path)):
            yield Frame(i, gray, "", None)
        return
    for i, p in enumerate(recording.files):
        try:
            yield Frame(i, read_image(p, where=p.name), "", p.name)
        except VisionError as err:
            yield Frame(i, None, f"unreadable image: {err}", p.name)
