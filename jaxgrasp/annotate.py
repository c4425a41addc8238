"""Annotated frames and videos: a frame's boundary, contacts, inward normals and friction cones drawn on it.

:func:`annotate_frame` draws one record (``jaxgrasp.results``) on its grey frame;
:class:`AnnotatedWriter` writes a run's ``annotated/NNNNN.png`` and ``annotated.mp4``
frame by frame; :func:`write_video` writes any frames as a video (the demo's input).
Videos are ``mp4v``, or Motion-JPEG ``.avi`` (with a :class:`~jaxgrasp.results.ResultsWarning`)
where this OpenCV build cannot write mp4v.

An annotated image is the frame upscaled by an integer ``scale`` (:func:`annotation_scale`)
with a dark band under it: a caption line (frame, objective, epsilon, closure, or why the
frame failed) and a legend line (the boundary, contact and normal colours, and "touches
border" when the record says so). Nothing is drawn over the frame but its boundary,
contacts and normals, and frame pixel (column, row) stays at canvas pixel
``((column + 0.5) * scale - 0.5, (row + 0.5) * scale - 0.5)``. The band's height depends
only on the canvas width (:func:`band_height`), so every frame of a run has one size,
:func:`annotated_shape`: ``(H * scale + band_height(W * scale), W * scale, 3)``; a
100x100 frame gives 440x400.

Outputs are whole or absent: a PNG is encoded in memory and written with
:func:`jaxgrasp.atomic.write_bytes`, and a video is written under a temporary name
(:func:`partial_video_path`) and renamed to its own only when it is finished, so a run
killed at any instant leaves the old file or the new one, never a truncated one.
"""
from __future__ import annotations

import contextlib
import errno
import itertools
import os
import re
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .atomic import partial_path, remove_partials, write_bytes
from .results import ResultsWarning, failure_kind

__all__ = [
    "ARROW_FRACTION", "BAND_BGR", "BORDER_BGR", "BOUNDARY_BGR", "CONE_BGR", "CONTACT_BGR", "FAILED_BGR", "LABEL_BGR",
    "NORMAL_BGR",
    "TEXT_BGR", "AnnotatedWriter", "annotate_frame", "annotated_shape", "annotation_scale", "band_height",
    "frame_name", "open_video_writer", "partial_video_path", "remove_frame_pngs", "VIDEO_NAMES", "video_frame_count",
    "whole_png", "write_video",
]

#: BGR colours of the annotation.
BOUNDARY_BGR = (60, 200, 60)
CONTACT_BGR = (40, 40, 230)
NORMAL_BGR = (230, 150, 30)
#: The friction cone's edges (a frictional record: ``friction`` > 0).
CONE_BGR = (200, 90, 230)
TEXT_BGR = (20, 220, 255)
FAILED_BGR = (40, 40, 230)
BORDER_BGR = (0, 165, 255)
#: The band under the frame (and the box behind every text), and the legend's labels.
BAND_BGR = (32, 32, 32)
LABEL_BGR = (225, 225, 225)
#: A normal arrow's length, as a fraction of the object's size (the larger side of the
#: bounding box of its boundary, or of its contacts when no boundary is drawn).
ARROW_FRACTION = 0.2
_MIN_ARROW_PX = 2.0  # frame pixels: shorter arrows have no visible head
_SHIFT = 4  # sub-pixel bits of cv2 drawing
_ONE = 1 << _SHIFT
_FONT = cv2.FONT_HERSHEY_SIMPLEX
#: The video codecs tried, in order, and the file ending each is written with.
_CODECS = (("mp4v", ".mp4"), ("MJPG", ".avi"))
#: The names the annotated video of a run may have (``AnnotatedWriter``).
VIDEO_NAMES = tuple(f"annotated{ending}" for _, ending in _CODECS)
#: The last chunk of every whole PNG file (a killed write leaves a file without it).
_PNG_END = b"IEND\xaeB`\x82"


def whole_png(path) -> bool:
    """Whether ``path`` is a complete PNG file (it exists and ends with the IEND chunk):
    a cheap test, no decoding, of what a kill mid-write leaves.

    >>> import tempfile; d = Path(tempfile.mkdtemp())
    >>> _ = (d / "a.png").write_bytes(cv2.imencode(".png", np.zeros((2, 2), np.uint8))[1].tobytes())
    >>> whole_png(d / "a.png"), whole_png(d / "missing.png")
    (True, False)
    """
    try:
        with open(path, "rb") as fh:
            fh.seek(0, 2)
            if fh.tell() < 8 + len(_PNG_END):
                return False
            fh.seek(-len(_PNG_END), 2)
            return fh.read() == _PNG_END
    except OSError:
        return False


def annotation_scale(image_shape, target: int = 400, max_scale: int = 4) -> int:
    """The integer upscaling that makes a frame about ``target`` pixels on its long side
    (a 100x100 camera frame is drawn at 4x, so contacts and arrows are legible).

    >>> annotation_scale((100, 100)), annotation_scale((480, 854))
    (4, 1)
    """
    return int(max(1, min(max_scale, target // max(1, max(image_shape[:2])))))


def _line_height(width: int) -> int:
    """One text line of the band: 5% of the canvas width, at least 14 pixels."""
    return max(14, round(0.05 * int(width)))


def band_height(width: int) -> int:
    """The height of the band under an annotated frame whose canvas is ``width`` pixels
    wide: two lines (caption, legend) of ``max(14, round(0.05 * width))`` pixels each.
    It depends on nothing else (not on the record, nor on the OpenCV version's font
    metrics: texts are fitted into it), so every frame of a run has one size.

    >>> band_height(400), band_height(120), band_height(854)
    (40, 28, 86)
    """
    return 2 * _line_height(width)


def annotated_shape(image_shape, scale: int | None = None) -> tuple[int, int, int]:
    """The shape of :func:`annotate_frame`'s image of an (H, W) frame.

    Args:
      image_shape: (H, W) of the frame.
      scale: the upscaling (default :func:`annotation_scale`).

    Returns:
      ``(H * scale + band_height(W * scale), W * scale, 3)``.

    >>> annotated_shape((100, 100)), annotated_shape((480, 854))
    ((440, 400, 3), (566, 854, 3))
    """
    h, w = int(image_shape[0]), int(image_shape[1])
    s = annotation_scale((h, w)) if scale is None else int(scale)
    return h * s + band_height(w * s), w * s, 3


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


def _fit_font(texts: Iterable[str], font: float, height: int, width: float) -> float:
    """The largest font scale, at most ``font``, at which the texts, side by side, are at
    most ``width`` wide and each fits ``height`` (measured, so any OpenCV's metrics do)."""
    texts = list(texts)
    for _ in range(8):  # text size is close to linear in the scale: one or two steps do
        sizes = [cv2.getTextSize(t, _FONT, font, 1) for t in texts]
        w = sum(s[0][0] for s in sizes)
        h = max(s[0][1] + s[1] for s in sizes)
        if w <= width and h <= height:
            return font
        font *= 0.97 * min(1.0, width / max(w, 1), height / max(h, 1))
    return font


def _caption(img: np.ndarray, text: str, x: int, top: int, height: int, colour, font: float) -> int:
    """Draw ``text`` once on a filled dark box sized by ``cv2.getTextSize``, centred in the
    line of ``height`` pixels starting at row ``top``: legible on any background and under
    any OpenCV (an outline drawn as a second, thicker text does not line up with the fill
    under OpenCV 5, whose glyph advances grow with the thickness). Returns the x after it."""
    (tw, th), base = cv2.getTextSize(text, _FONT, font, 1)
    y0 = top + max(0, (height - th - base) // 2)
    cv2.rectangle(img, (x, y0), (x + tw, min(top + height, y0 + th + base) - 1), BAND_BGR, -1)
    cv2.putText(img, text, (x, y0 + th), _FONT, font, colour, 1, cv2.LINE_AA)
    return x + tw


def _caption_text(record: Mapping[str, Any] | None, label: str | None, ok: bool) -> tuple[str, tuple]:
    if record is None:
        return ("" if label is None else label), TEXT_BGR
    head = label if label is not None else f"frame {record.get('frame')}"
    if not ok:
        return f"{head}  FAILED: {failure_kind(str(record.get('reason', '')))}", FAILED_BGR
    mu = record.get("friction") or 0
    fc = ("FC" if record.get("form_closure") else "no FC") if not mu else \
        f"{'force closure' if record.get('form_closure') else 'no closure'} mu={mu:g}"
    obj = record.get("objective")
    obj_s = "-" if obj is None else (f"{obj:.4g}" if abs(obj) < 1e15 else f"{obj:.1e}")
    text = f"{head}  f={obj_s}  eps={record.get('epsilon') or 0:.3f}  {fc}"
    if record.get("feasible") is False:
        text += "  infeasible"
    return text, TEXT_BGR


_LEGEND = ("boundary", "contact", "inward normal")
_BORDER_TEXT = "touches border"


def _draw_band(width: int, caption: str, colour, touches_border: bool) -> np.ndarray:
    """The band under a frame: the caption line, then the legend line."""
    line = _line_height(width)
    band = np.empty((2 * line, width, 3), np.uint8)
    band[:] = BAND_BGR
    pad = max(2, line // 4)
    font = max(0.3, 0.0011 * width)  # the size the caption has had: about 0.45 at 400 px
    text_h = line - 2
    if caption:
        _caption(band, caption, pad, 0, line, colour,
                 _fit_font([caption], font, text_h, width - 2 * pad))
    # the legend: a swatch then its label per item, "touches border" kept room for always
    # so that the legend does not shift between frames
    swatch = line
    gap = 2 * pad
    labels = [*_LEGEND, _BORDER_TEXT]
    room = width - pad - len(_LEGEND) * (swatch + pad) - len(labels) * gap
    lf = _fit_font(labels, font, text_h, max(room, 1))
    thick = max(1, line // 10)
    mid = line + line // 2
    x = pad
    for name in _LEGEND:
        x0, x1 = x, x + swatch
        if name == "boundary":
            cv2.line(band, (x0 + 1, mid), (x1 - 1, mid), BOUNDARY_BGR, max(2, thick), cv2.LINE_AA)
        elif name == "contact":
            cv2.circle(band, ((x0 + x1) // 2, mid), max(2, line // 4), CONTACT_BGR, -1, cv2.LINE_AA)
        else:
            cv2.arrowedLine(band, (x0 + 1, mid), (x1 - 1, mid), NORMAL_BGR, max(2, thick), cv2.LINE_AA, 0, 0.35)
        x = _caption(band, name, x1 + pad, line, line, LABEL_BGR, lf) + gap
    if touches_border:
        _caption(band, _BORDER_TEXT, x, line, line, BORDER_BGR, lf)
    return band


def _arrow_length(contour_px, contacts_px) -> float:
    """The normals' length in frame pixels: :data:`ARROW_FRACTION` of the object's size."""
    ref = contour_px if contour_px is not None and len(contour_px) > 1 else contacts_px
    size = float(np.ptp(np.asarray(ref, np.float64).reshape(-1, 2), axis=0).max())
    return max(_MIN_ARROW_PX, ARROW_FRACTION * size)


def annotate_frame(gray, record: Mapping[str, Any] | None = None, *, contour_px=None,
                   scale: int | None = None, mm_per_px=1.0, arrow_px: float | None = None,
                   label: str | None = None) -> np.ndarray:
    """Draw a frame's grasp: the grey frame in colour, the boundary, the contacts as filled
    circles and their inward normals as arrows (with friction, each contact's friction cone
    as two thin lines at atan(mu) either side of its normal), and under the frame a band
    with a one-line caption and a legend (module docstring).

    Args:
      gray: the (H, W) grey frame (or a BGR image).
      record: the frame's record (``results.grasp_record`` / ``results.failed_record``);
        None draws only the frame, the boundary and the legend.
      contour_px: (N, 2) (column, row) boundary pixels to draw (optional).
      scale: integer upscaling (default :func:`annotation_scale`).
      mm_per_px: the scale of the record's normals (mm frame, y up) -> pixel directions.
      arrow_px: arrow length in frame pixels (default :data:`ARROW_FRACTION` of the
        object's size: the larger side of the bounding box of ``contour_px``, or of the
        contacts without it; at least 2 pixels).
      label: caption prefix (default ``"frame N"``).

    Returns:
      (H * scale + band_height(W * scale), W * scale, 3) uint8 BGR image
      (:func:`annotated_shape`); frame pixel (column, row) is canvas pixel
      ((column + 0.5) * scale - 0.5, (row + 0.5) * scale - 0.5).

    >>> from jaxgrasp.results import failed_record
    >>> img = annotate_frame(np.full((20, 30), 200, np.uint8), failed_record(0, "no object"))
    >>> img.shape == annotated_shape((20, 30)) == (80 + band_height(120), 120, 3)
    True
    """
    g = np.asarray(gray)
    h, w = g.shape[:2]
    scale = annotation_scale((h, w)) if scale is None else int(scale)
    img = _to_canvas(g, scale)
    thick = max(1, scale // 2)
    if contour_px is not None and len(contour_px) > 1:
        cv2.polylines(img, [_canvas_px(contour_px, scale).reshape(-1, 1, 2)], True, BOUNDARY_BGR,
                      thick, cv2.LINE_AA, _SHIFT)
    # an infeasible grasp is drawn too (its caption says so): the record keeps it for inspection
    searched = record is not None and record.get("status") in ("ok", "infeasible")
    if searched and record.get("contacts_px") is not None:  # (a proof that found none has no contacts)
        px = np.asarray(record["contacts_px"], np.float64)
        s = np.broadcast_to(np.asarray(mm_per_px, np.float64), (2,))
        normals = record.get("normals")
        length = (_arrow_length(contour_px, px) if arrow_px is None else float(arrow_px)) * scale
        if normals is not None and length > 0:
            n = np.asarray(normals, np.float64)
            d = np.stack([n[:, 0] / s[0], -n[:, 1] / s[1]], axis=1)  # y up -> rows down
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            start = (px + 0.5) * scale - 0.5
            tip = min(0.5, max(0.25, 3.0 * thick / length))  # a short arrow keeps a visible head
            mu = float(record.get("friction") or 0.0)
            if mu > 0:  # the cone's edges, turned in the mm frame (a scale that differs in x and y skews them)
                half = np.arctan(mu)
                for p0, ni in zip(start, n):
                    for a in (-half, half):
                        c, si = np.cos(a), np.sin(a)
                        e = np.array([(c * ni[0] - si * ni[1]) / s[0], -(si * ni[0] + c * ni[1]) / s[1]])
                        p1 = p0 + e / max(np.linalg.norm(e), 1e-12) * length * 0.8
                        cv2.line(img, tuple(np.rint(p0 * _ONE).astype(int)), tuple(np.rint(p1 * _ONE).astype(int)),
                                 CONE_BGR, max(1, thick // 2), cv2.LINE_AA, _SHIFT)
            for p0, di in zip(start, d):
                p1 = p0 + di * length
                cv2.arrowedLine(img, tuple(np.rint(p0 * _ONE).astype(int)), tuple(np.rint(p1 * _ONE).astype(int)),
                                NORMAL_BGR, thick, cv2.LINE_AA, _SHIFT, tip)
        radius = round(max(2.0, 1.4 * scale) * _ONE)
        for c in _canvas_px(px, scale):
            cv2.circle(img, (int(c[0]), int(c[1])), radius, CONTACT_BGR, -1, cv2.LINE_AA, _SHIFT)
    text, colour = _caption_text(record, label, searched)
    band = _draw_band(img.shape[1], text, colour, bool(record is not None and record.get("touches_border")))
    return np.concatenate([img, band], axis=0)


def frame_name(frame: int) -> str:
    """The file name of an annotated frame: ``NNNNN.png`` (zero-padded to 5 digits).

    >>> frame_name(7)
    '00007.png'
    """
    return f"{int(frame):05d}.png"


_FRAME_PNG = re.compile(r"^\d{5,}\.png$")


def remove_frame_pngs(png_dir) -> None:
    """Delete the annotated frames (``NNNNN.png``) in ``png_dir``, other files kept; a
    missing folder is nothing to delete."""
    with contextlib.suppress(FileNotFoundError):
        for p in Path(png_dir).iterdir():
            if _FRAME_PNG.match(p.name):
                p.unlink()


def partial_video_path(path) -> Path:
    """The temporary name of a video while it is written: ``.NAME.part.EXT`` beside it
    (:func:`jaxgrasp.atomic.partial_path` with the video's ending kept, by which OpenCV
    picks the container).

    >>> partial_video_path("out/annotated.mp4").name
    '.annotated.mp4.part.mp4'
    """
    p = Path(path)
    tmp = partial_path(p)
    return tmp.with_name(tmp.name + p.suffix)


def _open_video(path, fps: float, size: tuple[int, int], partial: bool):
    """(writer, final path, path written, codec) of the first codec that opens, or None."""
    path = Path(path)
    for codec, ending in _CODECS:
        final = path.with_suffix(ending)
        target = partial_video_path(final) if partial else final
        writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*codec), float(fps), size)
        if writer.isOpened():
            return writer, final, target, codec
        writer.release()
        with contextlib.suppress(OSError):  # a failed writer may leave an empty file
            target.unlink()
    return None


def open_video_writer(path, fps: float, size: tuple[int, int]) -> tuple[cv2.VideoWriter, Path, str] | None:
    """Open a video writer: ``mp4v`` at ``path``, else Motion-JPEG beside it as ``.avi``.

    It writes ``path`` itself; :class:`AnnotatedWriter` and :func:`write_video` write a
    temporary name and rename it when the video is finished.

    Args:
      path: the video file wanted (its ending is replaced for the fallback).
      fps: frames per second.
      size: (width, height) of the frames.

    Returns:
      (the open writer, the path it writes, the codec), or None when OpenCV can open
      neither here.
    """
    opened = _open_video(path, fps, size, partial=False)
    return None if opened is None else (opened[0], opened[2], opened[3])


def _fallback_note(written: Path) -> str:
    return f"OpenCV cannot write mp4v video here; wrote {written.name} (Motion-JPEG) instead"


class AnnotatedWriter:
    """Write annotated frames as ``DIR/annotated/NNNNN.png`` and one video
    ``DIR/annotated.mp4`` (OpenCV ``mp4v``).

    Every PNG is written whole (encoded in memory, then :func:`jaxgrasp.atomic.write_bytes`:
    a temporary file renamed over the old one). The video is written as
    ``DIR/.annotated.mp4.part.mp4`` (:func:`partial_video_path`) and renamed to
    ``annotated.mp4`` by :meth:`close`: a run killed before it leaves the earlier run's
    video, or none, under the final name, never an unreadable one. Partial files that a
    killed run left are removed when a writer starts.

    When OpenCV cannot open an ``mp4v`` writer (a build without that encoder), the video
    falls back to ``annotated.avi`` with Motion-JPEG and a warning says so
    (:attr:`video_note`). The video takes its size from the first frame; later frames of
    another size are resized into it (:func:`annotate_frame` gives the frames of one
    recording one size: :func:`annotated_shape`).

    Args:
      out_dir: the output folder (``annotated/`` is created in it).
      fps: frames per second of the video.
      pngs: write the PNG files.
      video: write the video.
      png_compression: zlib level 0-9 of the PNGs (1: fast, the default).
      clear: remove old ``annotated/NNNNN.png`` files first (a fresh run).

    Attributes:
      video_path: where the video goes (None before the first frame or without video);
        it has that name once :meth:`close` has run.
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
            remove_partials(self.png_dir)  # PNGs a killed run did not finish
            if clear:
                remove_frame_pngs(self.png_dir)
        for _, ending in _CODECS:  # a killed run's unfinished video
            with contextlib.suppress(OSError):
                partial_video_path(self.out_dir / f"annotated{ending}").unlink()
        self._writer = None
        self._partial = None
        self._size = None
        self.video_path = None
        self.video_codec = None
        self.video_note = ""
        self.frames = 0
        self._video_frames = 0

    def png_path(self, frame: int) -> Path:
        """Where frame ``frame``'s PNG goes."""
        return self.png_dir / frame_name(frame)

    def _open(self, size: tuple[int, int]) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        opened = _open_video(self.out_dir / "annotated.mp4", self.fps, size, partial=True)
        if opened is None:
            self.video = False
            self.video_note = "OpenCV could open no video writer (mp4v, MJPG): no video written"
        else:
            self._writer, self.video_path, self._partial, self.video_codec = opened
            if self.video_codec != _CODECS[0][0]:
                self.video_note = _fallback_note(self.video_path)
        if self.video_note:
            warnings.warn(self.video_note, ResultsWarning, stacklevel=3)

    def _write_png(self, frame: int, image: np.ndarray) -> None:
        path = self.png_path(frame)
        ok, buf = cv2.imencode(".png", image, self._png_params)
        if not ok:
            raise OSError(f"cannot encode {path} as PNG")
        try:
            write_bytes(path, buf.tobytes())
        except OSError as e:  # disk full, permission: the message names the file
            if e.errno is None:
                raise OSError(f"cannot write {path}: {e}") from e
            raise OSError(e.errno, e.strerror or str(e), str(path)) from e

    def write(self, frame: int, image: np.ndarray, *, png: bool | None = None) -> None:
        """Add one annotated image (BGR): its PNG (unless ``png`` is False) and a video frame.

        Raises:
          OSError: the PNG could not be written (its path in the message); the old PNG,
            if any, is left as it was.
        """
        if self.pngs and (png is None or png):
            self._write_png(frame, image)
        if self.video:
            if self._writer is None:
                self._size = (image.shape[1], image.shape[0])
                self._open(self._size)
            if self._writer is not None:
                if (image.shape[1], image.shape[0]) != self._size:
                    image = cv2.resize(image, self._size, interpolation=cv2.INTER_AREA)
                self._writer.write(image)
                self._video_frames += 1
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
        """Finish the video and give it its name (idempotent); returns ``{"video",
        "codec", "note", "frames"}``, ``video`` the path of the finished video or None.

        Raises:
          OSError: the finished video could not be renamed (its path in the message).
        """
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self._partial is not None:
            partial, self._partial = self._partial, None
            written = video_frame_count(partial)
            if written != self._video_frames:  # OpenCV reports no write errors: a full disk shows here
                with contextlib.suppress(OSError):
                    partial.unlink()
                raise OSError(errno.EIO, f"the video holds {written} of the {self._video_frames} frames written "
                                         "(a full disk?); the earlier video, if any, is kept", str(self.video_path))
            try:
                os.replace(partial, self.video_path)
            except OSError as e:
                raise OSError(e.errno, f"cannot finish the video {self.video_path}: {e.strerror}",
                              str(partial)) from e
        return {"video": None if self.video_path is None else str(self.video_path),
                "codec": self.video_codec, "note": self.video_note, "frames": self.frames}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def video_frame_count(path) -> int:
    """The frames a finished video file holds, as its container says (0 when it does not
    open or does not exist)."""
    cap = cv2.VideoCapture(str(path))
    try:
        return int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    finally:
        cap.release()


def write_video(path, frames: Iterable[np.ndarray], fps: float = 30.0) -> Path:
    """Write frames (grey or BGR; an array or any iterable, streamed) as a video: ``mp4v``,
    or ``.avi`` Motion-JPEG (with a :class:`ResultsWarning`) when OpenCV cannot write mp4 here.

    The video is written under :func:`partial_video_path` and renamed when finished: an
    interrupted call leaves no truncated video under ``path``.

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
    opened = _open_video(path, fps, (w, h), partial=True)
    if opened is None:
        raise OSError(f"OpenCV cannot write a video to {path}")
    writer, final, partial, codec = opened
    if codec != _CODECS[0][0]:
        warnings.warn(_fallback_note(final), ResultsWarning, stacklevel=2)
    try:
        for frame in itertools.chain([first], it):
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else frame)
    except BaseException:
        writer.release()
        with contextlib.suppress(OSError):
            partial.unlink()
        raise
    writer.release()
    os.replace(partial, final)
    return final
