"""Frame sources: what can be read as a sequence of grey frames, streamed or loaded whole.

A source is a video file or a still image, a folder of images, a glob, a list of paths,
arrays, or a camera index (see :func:`iter_frames`). Sources are checked when they are
opened (a missing path or an unreadable video raises at once) and then read one frame at
a time. One camera gives one frame size: :func:`iter_frames`/:func:`load_frames` raise
for a size change unless ``allow_mixed_sizes=True``.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from .discovery import IMAGE_EXTENSIONS, folder_frame_files, glob_frame_files, is_glob
from .errors import VisionError
from .frames import read_image, to_gray, video_frames

__all__ = ["iter_chunks", "iter_frames", "load_frames"]


def _is_pathlike(x) -> bool:
    return isinstance(x, (str, os.PathLike))


def _file_frames(path: Path) -> Iterator[tuple[np.ndarray, str]]:
    """All frames of one file: a still image is one frame, anything else a video."""
    if path.suffix.lower() in IMAGE_EXTENSIONS:
        return iter([(read_image(path), str(path))])
    return video_frames(path)


def _files_frames(paths: Sequence[Path], *, stills: bool) -> Iterator[tuple[np.ndarray, str]]:
    """Frames of several files, opened one at a time (bounded memory); ``stills``: every
    file is one still frame (the entries of a folder or a glob)."""
    for p in paths:
        if stills:
            yield read_image(p), str(p)
        else:
            yield from _file_frames(p)


def _array_frames(frames: Iterable, channel_order: str) -> Iterator[tuple[np.ndarray, str]]:
    return ((to_gray(f, channel_order=channel_order, where=f"frame {i}"), f"frame {i}")
            for i, f in enumerate(frames))


def _open(source, channel_order: str) -> tuple[Iterator[tuple[np.ndarray, str]], str]:
    """Check a source now; return a lazy iterator of (grey frame, label) and a description."""
    if isinstance(source, np.ndarray):
        desc = f"array of shape {source.shape}"
        arr = source[None] if source.ndim == 2 else source
        if arr.ndim not in (3, 4):
            raise VisionError(f"frames array must be (H, W), (T, H, W) or (T, H, W, C), got {source.shape}")
        if arr.shape[0] == 0:
            raise VisionError(f"no frames: empty {desc}")
        return _array_frames(arr, channel_order), desc
    if isinstance(source, bool):
        raise VisionError(f"not a frame source: {source!r}")
    if isinstance(source, (int, np.integer)):
        return video_frames(int(source)), f"camera {int(source)}"
    if _is_pathlike(source):
        path = Path(source).expanduser()
        if path.is_dir():
            return _files_frames(folder_frame_files(path), stills=True), f"folder {path}"
        if path.is_file():
            return _file_frames(path), str(path)
        if path.exists():
            raise VisionError(f"not a file or folder: {path}")
        if is_glob(path):
            return _files_frames(glob_frame_files(str(path)), stills=True), f"pattern {path}"
        raise VisionError(f"no such file or folder: {path}")
    if isinstance(source, (list, tuple)):
        if len(source) == 0:
            raise VisionError("no frames: empty list")
        if all(_is_pathlike(s) for s in source):
            paths = [Path(s).expanduser() for s in source]
            for p in paths:
                if not p.is_file():
                    raise VisionError(f"no such file: {p}" if not p.exists() else f"not a file: {p}")
            return _files_frames(paths, stills=False), f"list of {len(paths)} paths"
        if any(_is_pathlike(s) for s in source):
            raise VisionError("a frame list must hold only paths or only arrays, not both")
        return _array_frames(source, channel_order), f"list of {len(source)} frames"
    if isinstance(source, Iterable):
        return _array_frames(source, channel_order), "frame iterable"
    raise VisionError(f"not a frame source: {type(source).__name__}")


def _checked(items: Iterator[tuple[np.ndarray, str]], desc: str, allow_mixed_sizes: bool) -> Iterator[np.ndarray]:
    shape = None
    n = 0
    for frame, label in items:
        if shape is None:
            shape = frame.shape
        elif frame.shape != shape and not allow_mixed_sizes:
            raise VisionError(
                f"frames of different sizes in {desc}: {label} is {frame.shape[1]}x{frame.shape[0]}"
                f" (width x height), the first frame {shape[1]}x{shape[0]}"
                " (pass allow_mixed_sizes=True to accept)"
            )
        n += 1
        yield frame
    if n == 0:
        raise VisionError(f"no frames in {desc}")


def iter_frames(source, *, allow_mixed_sizes: bool = False, channel_order: str = "bgr") -> Iterator[np.ndarray]:
    """Stream grey frames from a video, an image folder, a glob, paths or arrays.

    The source is checked when this is called (a missing path, an empty folder or a video
    that OpenCV cannot open raise at once); frames are then read one at a time, so a long
    video streams in bounded memory.

    Args:
      source: one of
        * a video file (anything ``cv2.VideoCapture`` reads: mp4, avi, an animated gif...)
          or a single still image (by extension, see ``IMAGE_EXTENSIONS``);
        * a folder: its image files (still images and gifs, one frame each) sorted by
          name with numbers compared as numbers (``t2`` before ``t10``); other files are
          skipped with a :class:`VisionWarning`, hidden files silently;
        * a glob pattern (``"frames/*.png"``): the matching image files, as for a folder;
        * a list of paths: every file in turn, each contributing all of its frames;
        * an array (H, W) (one frame), (T, H, W) or (T, H, W, C), or a list/iterable of
          2D/3D arrays;
        * an int: a camera index (``cv2.VideoCapture(index)``), read until it stops.
      allow_mixed_sizes: accept frames of different sizes (default: raise).
      channel_order: ``"bgr"`` or ``"rgb"`` for colour *arrays* (files are read by OpenCV).

    Returns:
      An iterator of (H, W) uint8 arrays.

    Raises:
      VisionError: a missing path, an unreadable or corrupt file, zero frames, a bad
        array, or (unless allowed) a frame whose size differs from the first.

    Warns:
      VisionWarning: a video that ends before the frame count its container reports
        (a truncated file: its frames up to there are given).

    >>> frames = iter_frames(np.zeros((3, 4, 5), np.uint8))
    >>> [f.shape for f in frames]
    [(4, 5), (4, 5), (4, 5)]
    """
    items, desc = _open(source, channel_order)
    return _checked(items, desc, allow_mixed_sizes)


def iter_chunks(source, chunk_size: int, *, channel_order: str = "bgr") -> Iterator[np.ndarray]:
    """Stream frames in (n, H, W) uint8 chunks of at most ``chunk_size`` frames.

    Only ``chunk_size`` frames are held at a time. All frames must have one size.

    Args:
      source: any source of :func:`iter_frames`.
      chunk_size: the most frames in a chunk.
      channel_order: ``"bgr"`` or ``"rgb"`` for colour arrays.

    Returns:
      An iterator of (n, H, W) uint8 arrays, n = ``chunk_size`` except in the last.

    >>> [c.shape for c in iter_chunks(np.zeros((5, 2, 2), np.uint8), 2)]
    [(2, 2, 2), (2, 2, 2), (1, 2, 2)]
    """
    if not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    frames = iter_frames(source, channel_order=channel_order)

    def chunks():
        buf = []
        for f in frames:
            buf.append(f)
            if len(buf) == chunk_size:
                yield np.stack(buf)
                buf = []
        if buf:
            yield np.stack(buf)

    return chunks()


def load_frames(source, *, chunk_size: int | None = None, allow_mixed_sizes: bool = False,
                channel_order: str = "bgr"):
    """Read all frames of a source (see :func:`iter_frames` for the sources accepted).

    Args:
      source: a video, folder, glob, list of paths, or arrays.
      chunk_size: None to read everything; else return an iterator of (n, H, W) chunks
        of at most ``chunk_size`` frames (bounded memory; :func:`iter_chunks`).
      allow_mixed_sizes: accept frames of different sizes; the result is then a list.
      channel_order: ``"bgr"`` or ``"rgb"`` for colour arrays.

    Returns:
      A (T, H, W) uint8 array; a list of (H, W) arrays when ``allow_mixed_sizes``; an
      iterator of (n, H, W) arrays when ``chunk_size`` is given.

    Raises:
      VisionError: as :func:`iter_frames`.

    >>> load_frames([np.zeros((2, 3)), np.ones((2, 3))]).shape
    (2, 2, 3)
    """
    if chunk_size is not None:
        if allow_mixed_sizes:
            raise ValueError("chunks are stacked arrays: chunk_size needs frames of one size")
        return iter_chunks(source, chunk_size, channel_order=channel_order)
    frames = list(iter_frames(source, allow_mixed_sizes=allow_mixed_sizes, channel_order=channel_order))
    return frames if allow_mixed_sizes else np.stack(frames)
