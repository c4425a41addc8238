"""Single frames: grey conversion, reading one image file, opening and decoding videos.

Frames are ``uint8`` 2D arrays (rows, columns). Colour input is converted to grey (BGR
order, OpenCV's, unless ``channel_order="rgb"``). Every failure is a :class:`VisionError`
whose message names the file.
"""
from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .errors import VisionError, VisionWarning

__all__ = ["open_video", "probe_video", "read_image", "to_gray", "video_frames"]


def to_gray(frame, *, channel_order: str = "bgr", where: str = "frame") -> np.ndarray:
    """One frame as a 2D ``uint8`` grey image.

    Args:
      frame: a 2D array (grey), or 3D (H, W, 1), (H, W, 3) colour or (H, W, 4) with alpha.
        dtypes: uint8 as is; bool -> {0, 255}; uint16 -> value / 257; other integers
        must lie in [0, 255]; floats in [0, 1] are scaled by 255, floats in [0, 255]
        are rounded.
      channel_order: ``"bgr"`` (OpenCV's order, the default) or ``"rgb"``.
      where: a name for the frame in error messages.

    Returns:
      A C-contiguous (H, W) uint8 array (the input itself when it already is one).

    Raises:
      VisionError: for other shapes, an empty frame, NaN, or values out of range.

    >>> to_gray(np.array([[0.0, 0.5], [1.0, 1.0]])).tolist()
    [[0, 128], [255, 255]]
    >>> to_gray(np.zeros((2, 3, 3), np.uint8)).shape
    (2, 3)
    """
    arr = np.asarray(frame)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise VisionError(
            f"{where}: a frame must be (H, W), (H, W, 3) or (H, W, 4), got shape {arr.shape}"
        )
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise VisionError(f"{where}: empty frame of shape {arr.shape}")
    arr = _to_uint8(arr, where)
    if arr.ndim == 3:
        order = channel_order.lower()
        if order not in ("rgb", "bgr"):
            raise ValueError(f"channel_order must be 'bgr' or 'rgb', got {channel_order!r}")
        rgb = order == "rgb"
        if arr.shape[2] == 3:
            code = cv2.COLOR_RGB2GRAY if rgb else cv2.COLOR_BGR2GRAY
        else:
            code = cv2.COLOR_RGBA2GRAY if rgb else cv2.COLOR_BGRA2GRAY
        arr = cv2.cvtColor(np.ascontiguousarray(arr), code)
    return np.ascontiguousarray(arr)


def _to_uint8(arr: np.ndarray, where: str) -> np.ndarray:
    if arr.dtype == np.uint8:
        return arr
    if arr.dtype == np.bool_:
        return arr.astype(np.uint8) * np.uint8(255)
    if arr.dtype == np.uint16:
        return ((arr.astype(np.float32) + 128.0) / 257.0).astype(np.uint8)
    if np.issubdtype(arr.dtype, np.integer):
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi > 255:
            raise VisionError(f"{where}: integer frame values must lie in [0, 255], got [{lo}, {hi}]")
        return arr.astype(np.uint8)
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)):
            raise VisionError(f"{where}: frame holds NaN or inf")
        lo, hi = float(arr.min()), float(arr.max())
        if lo >= 0.0 and hi <= 1.0:
            arr = arr * 255.0
        elif lo < 0.0 or hi > 255.0:
            raise VisionError(
                f"{where}: float frame values must lie in [0, 1] or [0, 255], got [{lo:g}, {hi:g}]"
            )
        return np.rint(arr).astype(np.uint8)
    raise VisionError(f"{where}: unsupported frame dtype {arr.dtype}")


def read_image(path: str | os.PathLike, *, where: str | None = None) -> np.ndarray:
    """Read one still image file as a grey frame.

    Args:
      path: the image file.
      where: how error messages name the file (default: the path).

    Returns:
      The (H, W) uint8 grey image.

    Raises:
      VisionError: the file cannot be read or decoded.
    """
    path = Path(path)
    where = str(path) if where is None else where
    # np.fromfile + imdecode also copes with non-ASCII paths on every platform
    try:
        buf = np.fromfile(str(path), dtype=np.uint8)
    except OSError as err:
        raise VisionError(f"cannot read image file {where}: {err}") from None
    img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE) if buf.size else None
    if img is None:
        raise VisionError(f"cannot decode image file {where} (corrupt or not an image)")
    return img


def open_video(source: str | os.PathLike | int) -> tuple[cv2.VideoCapture, np.ndarray]:
    """Open a video file or a camera and read its first frame, so that a bad file fails at once.

    Args:
      source: a video file, or an int camera index.

    Returns:
      (the open capture, its first frame as decoded).

    Raises:
      VisionError: an empty file, a file OpenCV cannot open, or no decodable frame.
    """
    camera = isinstance(source, int)
    if not camera and Path(source).is_file() and Path(source).stat().st_size == 0:
        raise VisionError(f"empty file: {source} (zero bytes, no frames)")
    cap = cv2.VideoCapture(source if camera else str(source))
    if not cap.isOpened():
        cap.release()
        kind = "camera" if camera else "video file"
        raise VisionError(f"cannot open {kind} {source} (corrupt, empty or a format OpenCV cannot read)")
    ok, first = cap.read()
    if not ok or first is None:
        cap.release()
        raise VisionError(f"no frames could be decoded from {source} (corrupt or empty video)")
    return cap, first


def video_frames(source: str | os.PathLike | int) -> Iterator[tuple[np.ndarray, str]]:
    """The grey frames of a video or camera, opened now and decoded one at a time.

    Args:
      source: a video file, or an int camera index.

    Returns:
      An iterator of (grey frame, label "SOURCE frame i"); it ends where OpenCV stops decoding.

    Raises:
      VisionError: as :func:`open_video`, at the call.

    Warns:
      VisionWarning: when the video ends before the frame count its container reports
        (a truncated file), naming the file and both counts.
    """
    cap, first = open_video(source)
    return _drain(cap, first, source, _reported_frame_count(cap))


def _reported_frame_count(cap: cv2.VideoCapture) -> int | None:
    """The frame count an open video's container reports (OpenCV's ``CAP_PROP_FRAME_COUNT``).

    Args:
      cap: an open capture.

    Returns:
      The count, or None when unknown (a camera, a stream without one).
    """
    n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
    return int(n) if n and n > 0 else None


def _drain(cap: cv2.VideoCapture, first: np.ndarray, name, reported: int | None) -> Iterator[tuple[np.ndarray, str]]:
    try:
        frame, i = first, 0
        while True:
            label = f"{name} frame {i}"
            yield to_gray(frame, channel_order="bgr", where=label), label
            ok, frame = cap.read()
            if not ok or frame is None:
                break
            i += 1
    finally:
        cap.release()
    if reported is not None and i + 1 < reported:
        warnings.warn(f"video {name} ended after {i + 1} of the {reported} frames its container reports"
                      " (truncated?)", VisionWarning, stacklevel=2)


def probe_video(path: str | os.PathLike) -> tuple[int | None, float | None]:
    """Check that a video opens and decodes a frame; its frame count and rate when known.

    Args:
      path: the video file.

    Returns:
      (the frame count the container reports (``CAP_PROP_FRAME_COUNT``; a truncated
      file reports more frames than it holds) or None, the frame rate or None).

    Raises:
      VisionError: as :func:`open_video`.
    """
    cap, _ = open_video(path)
    try:
        fps = cap.get(cv2.CAP_PROP_FPS)
        return _reported_frame_count(cap), (float(fps) if fps and 0 < fps < 1000 else None)
    finally:
        cap.release()
