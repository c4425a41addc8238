"""Annotated frames and videos: a frame's boundary, contacts and inward normals drawn on it.

:func:`annotate_frame` draws one record (``jaxgrasp.results``) on its grey frame;
:class:`AnnotatedWriter` writes a run's ``annotated/NNNNN.png`` and ``annotated.mp4``
frame by frame; :func:`write_video` writes any frames as a video (the demo's input).
Videos are ``mp4v``, or Motion-JPEG ``.avi`` (with a :class:`~jaxgrasp.results.ResultsWarning`)
where this OpenCV build cannot write mp4v.
"""
from __future__ import annotations

import contextlib
import itertools
import re
import warnings
from pathlib import Path
from typing import Any, Iterable, Mapping

import cv2
import numpy as np

from .results import ResultsWarning, failure_kind

__all__ = ["BOUNDARY_BGR", "CONTACT_BGR", "NORMAL_BGR", "TEXT_BGR", "FAILED_BGR", "BORDER_BGR",
           "annotation_scale", "annotate_frame", "frame_name", "open_video_writer", "AnnotatedWriter",
           "write_video"]

#: BGR colours of the annotation.
BOUNDARY_BGR = (60, 200, 60)
CONTACT_BGR = (40, 40, 230)
NORMAL_BGR = (230, 150, 30)
TEXT_BGR = (20, 220, 255)
FAILED_BGR = (40, 40, 230)
BORDER_BGR = (0, 165, 255)
_SHIFT = 4  # sub-pixel bits of cv2 drawing
_ONE = 1 << _SHIFT
#: The video codecs tried, in order, and the file ending each is written with.
_CODECS = (("mp4v", ".mp4"), ("MJPG", ".avi"))


def annotation_scale(image_shape, target: int = 400, max_scale: int = 4) -> int:
    """The integer upscaling that makes a frame about ``target`` pixels on its long side
    (a 100x100 camera frame is drawn at 4x, so contacts and arrows are legible).

    >>> annotation_scale((100, 100)), annotation_scale((480, 854))
    (4, 1)
    """
    return int(max(1, min(max_scale, target // max(1, max(image_shape[:2])))))


def _to_canvas(gray, scale: int) -> np.ndarray:
    g = np.asarray(gray)
    if g.ndim == 3:
        img = g if g.shape[2] == 3 else cv2.cvtColor(g, cv2.COLOR_BGRA2BGR)
    else:
        img = cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)
    if scale != 1:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(img)


def _canvas_px(px, scale: int) -> np.ndarray:
    """Pixel (column, row) centres -> fixed-point canvas coordinates."""
    p = (np.asarray(px, np.float64) + 0.5) * scale - 0.5
    return np.rint(p * _ONE).astype(np.int32)


def _caption(img: np.ndarray, text: str, y: int, colour, font: float) -> None:
    """Text with a black outline, legible on any background."""
    cv2.putText(img, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, font, colour, 1, cv2.LINE_AA)


def annotate_frame(gray, record: Mapping[str, Any] | None = None, *, contour_px=None,
                   scale: int | None = None, mm_per_px=1.0, arrow_px: float | None = None,
                   label: str | None = None) -> np.ndarray:
    """Draw a frame's grasp: the grey frame in colour, the boundary, the four contacts as
    filled circles and their inward normals as arrows, and a one-line caption.

    Args:
      gray: the (H, W) grey frame (or a BGR image).
      record: the frame's record (``results.grasp_record`` / ``results.failed_record``);
        None draws only the frame and the boundary.
      contour_px: (N, 2) (column, row) boundary pixels to draw (optional).
      scale: integer upscaling (default :func:`annotation_scale`).
      mm_per_px: the scale of the record's normals (mm frame, y up) -> pixel directions.
      arrow_px: arrow length in frame pixels (default 12% of the smaller side).
      label: caption prefix (default ``"frame N"``).

    Returns:
      (H * scale, W * scale, 3) uint8 BGR image.

    >>> from jaxgrasp.results import failed_record
    >>> img = annotate_frame(np.full((20, 30), 200, np.uint8), failed_record(0, "no object"))
    >>> img.shape
    (80, 120, 3)
    """
    g = np.asarray(gray)
    h, w = g.shape[:2]
    scale = annotation_scale((h, w)) if scale is None else int(scale)
    img = _to_canvas(g, scale)
    thick = max(1, scale // 2)
    if contour_px is not None and len(contour_px) > 1:
        cv2.polylines(img, [_canvas_px(contour_px, scale).reshape(-1, 1, 2)], True, BOUNDARY_BGR,
                      thick, cv2.LINE_AA, _SHIFT)
    ok = record is not None and record.get("status") == "ok" and record.get("contacts_px") is not None
    if ok:
        px = np.asarray(record["contacts_px"], np.float64)
        s = np.broadcast_to(np.asarray(mm_per_px, np.float64), (2,))
        normals = record.get("normals")
        length = (0.12 * min(h, w) if arrow_px is None else float(arrow_px)) * scale
        if normals is not None:
            n = np.asarray(normals, np.float64)
            d = np.stack([n[:, 0] / s[0], -n[:, 1] / s[1]], axis=1)  # y up -> rows down
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            start = (px + 0.5) * scale - 0.5
            for p0, di in zip(start, d):
                p1 = p0 + di * length
                cv2.arrowedLine(img, tuple(np.rint(p0 * _ONE).astype(int)), tuple(np.rint(p1 * _ONE).astype(int)),
                                NORMAL_BGR, thick, cv2.LINE_AA, _SHIFT, 0.25)
        radius = int(round(max(2.0, 1.4 * scale) * _ONE))
        for c in _canvas_px(px, scale):
            cv2.circle(img, (int(c[0]), int(c[1])), radius, CONTACT_BGR, -1, cv2.LINE_AA, _SHIFT)
    if record is not None:
        head = label if label is not None else f"frame {record.get('frame')}"
        if ok:
            fc = "FC" if record.get("form_closure") else "no FC"
            obj = record.get("objective")
            obj_s = "-" if obj is None else (f"{obj:.4g}" if abs(obj) < 1e15 else f"{obj:.1e}")
            text, colour = f"{head}  f={obj_s}  eps={record.get('epsilon') or 0:.3f}  {fc}", TEXT_BGR
        else:
            text, colour = f"{head}  FAILED: {failure_kind(str(record.get('reason', '')))}", FAILED_BGR
        font = max(0.3, 0.0011 * img.shape[1])
        _caption(img, text, int(14 * font / 0.45), colour, font)
        if record.get("touches_border"):
            _caption(img, "touches border", img.shape[0] - 6, BORDER_BGR, font)
    return img


def frame_name(frame: int) -> str:
    """The file name of an annotated frame: ``NNNNN.png`` (zero-padded to 5 digits).

    >>> frame_name(7)
    '00007.png'
    """
    return f"{int(frame):05d}.png"


_FRAME_PNG = re.compile(r"^\d{5,}\.png$")


def open_video_writer(path, fps: float, size: tuple[int, int]) -> tuple[cv2.VideoWriter, Path, str] | None:
    """Open a video writer: ``mp4v`` at ``path``, else Motion-JPEG beside it as ``.avi``.

    Args:
      path: the video file wanted (its ending is replaced for the fallback).
      fps: frames per second.
      size: (width, height) of the frames.

    Returns:
      (the open writer, the path it writes, the codec), or None when OpenCV can open
      neither here.
    """
    path = Path(path)
    for codec, ending in _CODECS:
        target = path.with_suffix(ending)
        writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*codec), float(fps), size)
        if writer.isOpened():
            return writer, target, codec
        writer.release()
        with contextlib.suppress(OSError):  # a failed writer may leave an empty file
            target.unlink()
    return None


def _fallback_note(written: Path) -> str:
    return f"OpenCV cannot write mp4v video here; wrote {written.name} (Motion-JPEG) instead"


class AnnotatedWriter:
    """Write annotated frames as ``DIR/annotated/NNNNN.png`` and one video
    ``DIR/annotated.mp4`` (OpenCV ``mp4v``).

    When OpenCV cannot open an ``mp4v`` writer (a build without that encoder), the video
    falls back to ``annotated.avi`` with Motion-JPEG and a warning says so
    (:attr:`video_note`). The video takes its size from the first frame; later frames of
    another size are resized into it.

    Args:
      out_dir: the output folder (``annotated/`` is created in it).
      fps: frames per second of the video.
      pngs: write the PNG files.
      video: write the video.
      png_compression: zlib level 0-9 of the PNGs (1: fast, the default).
      clear: remove old ``annotated/NNNNN.png`` files first (a fresh run).

    Attributes:
      video_path: the video written (None before the first frame or without video).
      video_codec: "mp4v" or "MJPG".
      video_note: "" or the fallback message.
      frames: frames written.
    """

    def __init__(self, out_dir, *, fps: float = 30.0, pngs: bool = True, video: bool = True,
                 png_compression: int = 1, clear: bool = False):
        self.out_dir = Path(out_dir)
        self.png_dir = self.out_dir / "annotated"
        self.fps = float(fps) if fps and fps > 0 else 30.0
        self.pngs, self.video = bool(pngs), bool(video)
        self._png_params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]
        if self.pngs:
            self.png_dir.mkdir(parents=True, exist_ok=True)
            if clear:
                for p in self.png_dir.iterdir():
                    if _FRAME_PNG.match(p.name):
                        p.unlink()
        self._writer = None
        self._size = None
        self.video_path = None
        self.video_codec = None
        self.video_note = ""
        self.frames = 0

    def png_path(self, frame: int) -> Path:
        """Where frame ``frame``'s PNG goes."""
        return self.png_dir / frame_name(frame)

    def _open(self, size: tuple[int, int]) -> None:
        opened = open_video_writer(self.out_dir / "annotated.mp4", self.fps, size)
        if opened is None:
            self.video = False
            self.video_note = "OpenCV could open no video writer (mp4v, MJPG): no video written"
        else:
            self._writer, self.video_path, self.video_codec = opened
            if self.video_codec != _CODECS[0][0]:
                self.video_note = _fallback_note(self.video_path)
        if self.video_note:
            warnings.warn(self.video_note, ResultsWarning, stacklevel=3)

    def write(self, frame: int, image: np.ndarray, *, png: bool | None = None) -> None:
        """Add one annotated image (BGR): its PNG (unless ``png`` is False) and a video frame."""
        if self.pngs and (png is None or png):
            if not cv2.imwrite(str(self.png_path(frame)), image, self._png_params):
                raise OSError(f"cannot write {self.png_path(frame)}")
        if self.video:
            if self._writer is None:
                self._size = (image.shape[1], image.shape[0])
                self._open(self._size)
            if self._writer is not None:
                if (image.shape[1], image.shape[0]) != self._size:
                    image = cv2.resize(image, self._size, interpolation=cv2.INTER_AREA)
                self._writer.write(image)
        self.frames += 1

    def rewrite_png(self, frame: int) -> bool:
        """Add frame ``frame``'s existing PNG (an earlier run's) to the video.

        Returns:
          Whether the PNG was there and readable.
        """
        png = self.png_path(frame)
        image = cv2.imread(str(png), cv2.IMREAD_COLOR) if png.exists() else None
        if image is None:
            return False
        self.write(frame, image, png=False)
        return True

    def close(self) -> dict:
        """Finish the video; returns ``{"video", "codec", "note", "frames"}``."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        return {"video": None if self.video_path is None else str(self.video_path),
                "codec": self.video_codec, "note": self.video_note, "frames": self.frames}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_video(path, frames: Iterable[np.ndarray], fps: float = 30.0) -> Path:
    """Write frames (grey or BGR; an array or any iterable, streamed) as a video: ``mp4v``,
    or ``.avi`` Motion-JPEG (with a :class:`ResultsWarning`) when OpenCV cannot write mp4 here.

    Args:
      path: the ``.mp4`` file (its folder is created).
      frames: (T, H, W) array or an iterable of (H, W) / (H, W, 3) uint8 frames.
      fps: frames per second.

    Returns:
      The path written.

    Raises:
      ValueError: no frames. OSError: OpenCV can open no video writer here.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise ValueError("no frames to write")
    h, w = first.shape[:2]
    opened = open_video_writer(path, fps, (w, h))
    if opened is None:
        raise OSError(f"OpenCV cannot write a video to {path}")
    writer, written, codec = opened
    if codec != _CODECS[0][0]:
        warnings.warn(_fallback_note(written), ResultsWarning, stacklevel=2)
    try:
        for frame in itertools.chain([first], it):
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame)
    finally:
        writer.release()
    return written
