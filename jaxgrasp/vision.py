"""The thin OpenCV front end: frames -> masks -> ordered boundaries -> :class:`Boundary`.

The pipeline of the paper's experiment (section 5): a grey camera frame is thresholded
into object and background, the object's edge is traced, and the edge pixels, in mm, are
the GA's design variables::

    iter_frames / load_frames      video file, image folder, glob, list of paths, arrays
      -> segment                   bool mask, object = True (Otsu, dark object by default)
      -> extract_boundary          ordered outer contour pixels (column, row), 8-connected
      -> pixels_to_mm              x = col * s, y = (H - 1 - row) * s  (y up, DESIGN.md)
      -> Boundary.from_points      (boundary.py)

:func:`boundaries_from_frames` runs all of it and returns one :class:`FrameBoundary` per
frame, ``"ok"`` or ``"failed"`` with a reason; :func:`batch_boundaries` pads the ok ones
into fixed-size batches for the batched GA.

This module (with ``datasets.py`` and the I/O layers above the kernels) is the only place
that imports ``cv2``; the kernels never see an image.

Conventions:
  * Frames are ``uint8`` 2D arrays (rows, columns). Colour input is converted to grey
    (BGR order, OpenCV's, unless ``channel_order="rgb"``).
  * Contours are ``(N, 2)`` int32 arrays of ``(column, row)``, without a repeated closing
    pixel, counter-clockwise *as seen on screen* (interior on the left when walking along
    it), which is counter-clockwise in the y-up mm frame, so ``Boundary.from_points``
    keeps their order: ``boundary.points[i] == pixels_to_mm(contour_px[i])``.
  * Frames of different sizes: :func:`iter_frames`/:func:`load_frames` raise
    :class:`VisionError` unless ``allow_mixed_sizes=True`` (one camera gives one size;
    a size change is a mistake worth stopping for). :func:`boundaries_from_frames` treats
    frames independently and accepts mixed sizes; each result records its image shape.
"""
from __future__ import annotations

import functools
import glob as _glob
import os
import re
import warnings
from pathlib import Path
from typing import Any, Iterable, Iterator, NamedTuple, Sequence

import cv2
import numpy as np

from .boundary import DEFAULT_WINDOW, MAX_BUCKET, Boundary, pad_boundaries

__all__ = [
    "VisionError",
    "VisionWarning",
    "IMAGE_EXTENSIONS",
    "iter_frames",
    "iter_chunks",
    "load_frames",
    "to_gray",
    "SegmentInfo",
    "segment",
    "Contour",
    "extract_boundary",
    "pixels_to_mm",
    "mm_to_pixels",
    "resample",
    "FrameBoundary",
    "boundary_from_contour",
    "iter_boundaries",
    "boundaries_from_frames",
    "BoundaryBatch",
    "batch_boundaries",
]


class VisionError(ValueError):
    """A frame source or a frame that cannot be used (the message names the path)."""


class VisionWarning(UserWarning):
    """Something in the input was skipped or guessed (non-image files, several objects)."""


#: File name endings read as still images (one frame each, ``cv2.imread``). Everything
#: else given as a single file or in a list (videos, animated ``.gif``) is read with
#: ``cv2.VideoCapture`` and contributes all its frames.
IMAGE_EXTENSIONS = frozenset({
    ".png", ".jpg", ".jpeg", ".jpe", ".bmp", ".dib", ".tif", ".tiff", ".pgm", ".ppm",
    ".pbm", ".pnm", ".pxm", ".webp", ".jp2", ".sr", ".ras", ".exr", ".hdr", ".pic", ".avif",
})
#: Endings that count as frames inside a folder or a glob (still images and GIFs).
_SEQUENCE_EXTENSIONS = IMAGE_EXTENSIONS | {".gif"}
_GLOB_CHARS = re.compile(r"[*?\[]")


# ============================================================================ frames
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
        rgb = channel_order.lower() == "rgb"
        if channel_order.lower() not in ("rgb", "bgr"):
            raise ValueError(f"channel_order must be 'bgr' or 'rgb', got {channel_order!r}")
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


def _natural_key(path: Path):
    """Sort key: by name, digit runs compared as numbers (t2 < t10)."""
    parts = re.split(r"(\d+)", path.name)
    return [(0, int(p), p) if p.isdigit() else (1, 0, p.lower()) for p in parts]


def _is_pathlike(x) -> bool:
    return isinstance(x, (str, os.PathLike))


def _read_image(path: Path) -> np.ndarray:
    # np.fromfile + imdecode also copes with non-ASCII paths on every platform
    try:
        buf = np.fromfile(str(path), dtype=np.uint8)
    except OSError as err:
        raise VisionError(f"cannot read image file {path}: {err}") from None
    img = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE) if buf.size else None
    if img is None:
        raise VisionError(f"cannot decode image file {path} (corrupt or not an image)")
    return img


def _open_video(path_or_index) -> tuple[cv2.VideoCapture, np.ndarray]:
    """Open a capture and read its first frame (so that a bad file fails at once)."""
    cap = cv2.VideoCapture(path_or_index if isinstance(path_or_index, int) else str(path_or_index))
    if not cap.isOpened():
        cap.release()
        kind = "camera" if isinstance(path_or_index, int) else "video file"
        raise VisionError(
            f"cannot open {kind} {path_or_index} (corrupt, empty or a format OpenCV cannot read)"
        )
    ok, first = cap.read()
    if not ok or first is None:
        cap.release()
        raise VisionError(f"no frames could be decoded from {path_or_index} (corrupt or empty video)")
    return cap, first


def _video_frames(path_or_index) -> Iterator[tuple[np.ndarray, str]]:
    cap, first = _open_video(path_or_index)
    return _drain_capture(cap, first, path_or_index)


def _drain_capture(cap, first, name) -> Iterator[tuple[np.ndarray, str]]:
    try:
        frame, i = first, 0
        while True:
            yield to_gray(frame, channel_order="bgr", where=f"{name} frame {i}"), f"{name} frame {i}"
            ok, frame = cap.read()
            if not ok or frame is None:
                return
            i += 1
    finally:
        cap.release()


def _file_frames(path: Path, channel_order: str) -> Iterator[tuple[np.ndarray, str]]:
    """All frames of one file: a still image is one frame, anything else a video."""
    if path.suffix.lower() in IMAGE_EXTENSIONS:
        return iter([(_read_image(path), str(path))])
    return _video_frames(path)


def _lazy_files(paths: Sequence[Path], channel_order: str, sequence: bool):
    """Frames of several files, opened one at a time (bounded memory)."""
    for p in paths:
        if sequence:  # folder or glob: every entry is one still frame
            yield _read_image(p), str(p)
        else:
            yield from _file_frames(p, channel_order)


def _sequence_files(candidates: Iterable[Path], desc: str) -> list[Path]:
    files, skipped = [], []
    for p in candidates:
        if p.is_dir():
            continue
        (files if p.suffix.lower() in _SEQUENCE_EXTENSIONS else skipped).append(p)
    if skipped:
        names = ", ".join(p.name for p in sorted(skipped, key=_natural_key)[:5])
        more = f" and {len(skipped) - 5} more" if len(skipped) > 5 else ""
        warnings.warn(
            f"skipped {len(skipped)} non-image file(s) in {desc}: {names}{more}",
            VisionWarning,
            stacklevel=4,
        )
    if not files:
        raise VisionError(f"no frames: no image files in {desc}")
    return sorted(files, key=_natural_key)


def _plan(source, channel_order: str) -> tuple[Iterator[tuple[np.ndarray, str]], str]:
    """Check a source eagerly and return a lazy iterator of (grey frame, label)."""
    if isinstance(source, np.ndarray):
        arr = source
        desc = f"array of shape {arr.shape}"
        if arr.ndim == 2:
            arr = arr[None]
        if arr.ndim not in (3, 4) or arr.shape[0] == 0:
            if arr.ndim in (3, 4):
                raise VisionError(f"no frames: empty {desc}")
            raise VisionError(f"frames array must be (H, W), (T, H, W) or (T, H, W, C), got {arr.shape}")
        return ((to_gray(f, channel_order=channel_order, where=f"frame {i}"), f"frame {i}")
                for i, f in enumerate(arr)), desc
    if isinstance(source, bool):
        raise VisionError(f"not a frame source: {source!r}")
    if isinstance(source, (int, np.integer)):
        index = int(source)
        return _video_frames(index), f"camera {index}"
    if _is_pathlike(source):
        path = Path(source).expanduser()
        if path.is_dir():
            files = _sequence_files(path.iterdir(), f"folder {path}")
            return _lazy_files(files, channel_order, sequence=True), f"folder {path}"
        if path.is_file():
            return _file_frames(path, channel_order), str(path)
        if path.exists():
            raise VisionError(f"not a file or folder: {path}")
        pattern = str(path)
        if _GLOB_CHARS.search(pattern):
            matches = [Path(p) for p in _glob.glob(pattern)]
            if not matches:
                raise VisionError(f"no files match the pattern {pattern}")
            files = _sequence_files(matches, f"pattern {pattern}")
            return _lazy_files(files, channel_order, sequence=True), f"pattern {pattern}"
        raise VisionError(f"no such file or folder: {path}")
    if isinstance(source, (list, tuple)):
        if len(source) == 0:
            raise VisionError("no frames: empty list")
        if all(_is_pathlike(s) for s in source):
            paths = [Path(s).expanduser() for s in source]
            for p in paths:
                if not p.is_file():
                    raise VisionError(f"no such file: {p}" if not p.exists() else f"not a file: {p}")
            return _lazy_files(paths, channel_order, sequence=False), f"list of {len(paths)} paths"
        if any(_is_pathlike(s) for s in source):
            raise VisionError("a frame list must hold only paths or only arrays, not both")
        return ((to_gray(f, channel_order=channel_order, where=f"frame {i}"), f"frame {i}")
                for i, f in enumerate(source)), f"list of {len(source)} frames"
    if isinstance(source, Iterable):
        return ((to_gray(f, channel_order=channel_order, where=f"frame {i}"), f"frame {i}")
                for i, f in enumerate(source)), "frame iterable"
    raise VisionError(f"not a frame source: {type(source).__name__}")


def _checked(items, desc: str, allow_mixed_sizes: bool) -> Iterator[np.ndarray]:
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
          skipped with a :class:`VisionWarning`;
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

    >>> frames = iter_frames(np.zeros((3, 4, 5), np.uint8))
    >>> [f.shape for f in frames]
    [(4, 5), (4, 5), (4, 5)]
    """
    items, desc = _plan(source, channel_order)
    return _checked(items, desc, allow_mixed_sizes)


def iter_chunks(source, chunk_size: int, *, channel_order: str = "bgr") -> Iterator[np.ndarray]:
    """Stream frames in (n, H, W) uint8 chunks of at most ``chunk_size`` frames.

    Only ``chunk_size`` frames are held at a time. All frames must have one size.

    >>> [c.shape for c in iter_chunks(np.zeros((5, 2, 2), np.uint8), 2)]
    [(2, 2, 2), (2, 2, 2), (1, 2, 2)]
    """
    if not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    frames = iter_frames(source, channel_order=channel_order)

    def gen():
        buf = []
        for f in frames:
            buf.append(f)
            if len(buf) == chunk_size:
                yield np.stack(buf)
                buf = []
        if buf:
            yield np.stack(buf)

    return gen()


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


# ====================================================================== segmentation
class SegmentInfo(NamedTuple):
    """What :func:`segment` decided.

    Fields:
      threshold: the grey threshold used (NaN for ``"adaptive"``).
      object: the polarity used, ``"dark"`` or ``"light"`` (resolved for ``"auto"``).
      contrast: mean background grey minus mean object grey (sign flipped for light
        objects): how far the object stands out; 0 when nothing was found.
      areas: pixel areas (holes filled) of the significant connected components, largest
        first; the largest is counted exactly, the others estimated from their outer
        contours (polygon area + N/2 + 1, Pick's theorem).
      reason: "" when an object was found, else why not ("no object: ...").
    """

    threshold: float
    object: str
    contrast: float
    areas: tuple
    reason: str

    @property
    def found(self) -> bool:
        return not self.reason


@functools.lru_cache(maxsize=32)
def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def _border_pixels(gray: np.ndarray) -> np.ndarray:
    return np.concatenate([gray[0], gray[-1], gray[1:-1, 0], gray[1:-1, -1]])


_METHODS = ("otsu", "fixed", "adaptive")
_OBJECTS = ("dark", "light", "auto")


def _check_segment_args(method, threshold, object, open_px, close_px, blur_px, block_size,
                        min_contrast, significant):
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if object not in _OBJECTS:
        raise ValueError(f"object must be one of {_OBJECTS}, got {object!r}")
    if method == "fixed":
        if threshold is None:
            raise ValueError("method='fixed' needs a threshold in [0, 255]")
        if not 0 <= float(threshold) <= 255:
            raise ValueError(f"threshold must lie in [0, 255], got {threshold}")
    elif threshold is not None:
        raise ValueError(f"method={method!r} chooses its own threshold; pass method='fixed' to set one")
    for name, v in (("open_px", open_px), ("close_px", close_px), ("blur_px", blur_px)):
        if not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
    if block_size is not None and (block_size < 3 or block_size % 2 == 0):
        raise ValueError(f"block_size must be odd and >= 3, got {block_size}")
    if min_contrast < 0:
        raise ValueError(f"min_contrast must be >= 0, got {min_contrast}")
    if not 0 < significant <= 1:
        raise ValueError(f"significant must lie in (0, 1], got {significant}")


def _segment(frame, *, method="otsu", threshold=None, object="dark", open_px=1, close_px=1,
             fill_holes=True, blur_px=0, block_size=None, offset=5.0, min_contrast=20.0,
             significant=0.1, where="frame"):
    """Segmentation core: (uint8 0/255 mask, SegmentInfo, outer contour (N, 1, 2) or None)."""
    _check_segment_args(method, threshold, object, open_px, close_px, blur_px, block_size,
                        min_contrast, significant)
    gray = to_gray(frame, where=where)
    h, w = gray.shape
    if blur_px:
        gray = cv2.GaussianBlur(gray, (2 * blur_px + 1, 2 * blur_px + 1), 0)

    # ---- threshold and polarity
    if method == "fixed":
        t = float(threshold)
    else:
        t = float(cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)[0])
    polarity = object
    if object == "auto":  # the background touches the border: a light border, a dark object
        polarity = "dark" if np.mean(_border_pixels(gray) > t) >= 0.5 else "light"
    dark = polarity == "dark"
    if method == "adaptive":
        bs = block_size or max(3, (min(h, w) // 2) | 1)
        mask = cv2.adaptiveThreshold(
            gray, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C,
            cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY, bs,
            float(offset) if dark else -float(offset))
        t = float("nan")
    else:  # dark object: gray <= t; light object: gray > t
        mask = cv2.threshold(gray, t, 255, cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY)[1]

    def nothing(reason, areas=()):
        empty = np.zeros((h, w), np.uint8)
        return empty, SegmentInfo(t, polarity, 0.0, tuple(areas), reason), None

    # ---- clean-up: open (drop specks), close (bridge gaps)
    if open_px:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disk(open_px))
    if close_px:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disk(close_px))

    # ---- the largest 8-connected component, from the outer contours: one per component
    # not inside another's hole (RETR_EXTERNAL), so "fill holes, then keep the largest"
    # is "fill the largest outer contour" (islands in holes merge into their host).
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return nothing("no object: nothing left after thresholding and clean-up")
    # pixel area of a filled lattice contour (Pick): polygon area + N / 2 + 1
    areas = np.array([abs(cv2.contourArea(c)) + 0.5 * len(c) + 1.0 for c in contours])
    order = np.argsort(-areas, kind="stable")
    best = contours[order[0]]
    filled = np.zeros((h, w), np.uint8)
    cv2.drawContours(filled, [best], 0, 255, cv2.FILLED)
    if fill_holes:
        mask = filled
    else:  # the component itself, holes kept, islands in its holes dropped
        _, labels = cv2.connectedComponents(mask, connectivity=8)
        col, row = best[0, 0]
        mask = np.where(labels == labels[row, col], np.uint8(255), np.uint8(0))
    largest = cv2.countNonZero(filled)
    sig = (largest,) + tuple(int(round(a)) for a in areas[order[1:]] if a >= significant * largest)
    if largest == h * w:
        return nothing("no object: the whole frame is foreground (wrong polarity or threshold?)", sig)

    # ---- does it stand out? (rules out thresholded noise on an empty scene)
    inside = cv2.mean(gray, mask)[0]
    outside = cv2.mean(gray, cv2.bitwise_not(mask))[0]
    contrast = (outside - inside) if dark else (inside - outside)
    if contrast < min_contrast:
        return nothing(
            f"no object: contrast {contrast:.1f} grey levels < min_contrast {min_contrast:g}", sig)
    return mask, SegmentInfo(t, polarity, float(contrast), sig, ""), best


def segment(frame, *, method: str = "otsu", threshold: float | None = None, object: str = "dark",
            open_px: int = 1, close_px: int = 1, fill_holes: bool = True, blur_px: int = 0,
            block_size: int | None = None, offset: float = 5.0, min_contrast: float = 20.0,
            significant: float = 0.1, return_info: bool = False):
    """Segment one grey frame into object (True) and background.

    Steps: optional Gaussian blur; threshold; morphological opening (removes specks
    thinner than ``2 * open_px + 1``) then closing (bridges gaps); the largest
    8-connected component (by the area inside its outer contour; a component lying in
    another's hole counts as part of it); hole filling; a contrast check.

    Args:
      frame: a grey or colour frame (see :func:`to_gray`).
      method: ``"otsu"`` (Otsu's threshold, the default), ``"fixed"`` (``threshold``)
        or ``"adaptive"`` (Gaussian local mean over ``block_size`` minus ``offset``).
      threshold: the grey level for ``"fixed"``: a dark object is ``gray <= threshold``,
        a light one ``gray > threshold``.
      object: ``"dark"`` (a dark object on a light background, the paper's black cloth;
        default), ``"light"``, or ``"auto"``: decided from the border pixels, which
        belong to the background (mostly above the Otsu/fixed threshold -> dark object).
      open_px, close_px: radii (px) of the disks for opening and closing; 0 skips.
      fill_holes: fill background regions not connected to the frame border.
      blur_px: radius of a Gaussian blur before thresholding; 0 skips.
      block_size: odd window (px) for ``"adaptive"``; default about half the frame.
      offset: how far (grey levels) past the local mean ``"adaptive"`` needs.
      min_contrast: the least difference (grey levels) between the mean background and
        the mean object; below it the frame has no object. Thresholding an empty scene
        splits its noise in two: with Gaussian noise of sigma s the halves differ by
        about 0.6 s to 1.6 s, so the default 20 rejects empty frames up to s ~ 20
        (measured) and keeps objects that differ from the background by >= ~25.
      significant: a component with at least this fraction of the largest one's area is
        significant; when there are several, the largest is kept with a warning.
      return_info: also return a :class:`SegmentInfo`.

    Returns:
      An (H, W) bool mask, object = True, all False when no object was found (the info's
      ``reason`` says why); with ``return_info``, ``(mask, info)``.

    Warns:
      VisionWarning: when several significant components were found.

    >>> f = np.full((20, 20), 200, np.uint8); f[5:15, 4:12] = 30
    >>> m = segment(f)  # the opening (a 3x3 cross for open_px=1) rounds the 4 corners
    >>> int(m.sum()), bool(m[10, 8]), bool(m[0, 0])
    (76, True, False)
    >>> int(segment(f, open_px=0).sum())
    80
    >>> bool(segment(255 - f, object="auto")[10, 8])
    True
    """
    mask, info, _ = _segment(frame, method=method, threshold=threshold, object=object,
                          open_px=open_px, close_px=close_px, fill_holes=fill_holes,
                          blur_px=blur_px, block_size=block_size, offset=offset,
                          min_contrast=min_contrast, significant=significant)
    if info.found and len(info.areas) > 1:
        warnings.warn(
            f"{len(info.areas)} significant objects (areas {list(info.areas)} px); kept the largest",
            VisionWarning, stacklevel=2)
    out = mask.astype(bool)
    return (out, info) if return_info else out


# ========================================================================= contours
class Contour(NamedTuple):
    """The outer contour of a mask's object.

    Fields:
      pixels: (N, 2) int32 (column, row) of every boundary pixel, 8-connected, in order,
        counter-clockwise on screen (= CCW in y-up mm), no repeated closing pixel; it
        starts at the top-most (then left-most) pixel, as OpenCV traces it.
      touches_border: whether a contour pixel lies on the frame's edge (the object may
        be cut off by the field of view).
      image_shape: (H, W) of the mask.
    """

    pixels: np.ndarray
    touches_border: bool
    image_shape: tuple


def _touches_border(px: np.ndarray, shape) -> bool:
    h, w = shape
    return bool(np.any((px[:, 0] == 0) | (px[:, 1] == 0) | (px[:, 0] == w - 1) | (px[:, 1] == h - 1)))


def _screen_ccw(px: np.ndarray) -> np.ndarray:
    """Order pixels counter-clockwise on screen (negative shoelace in (col, row)), keeping px[0]."""
    if len(px) < 3:
        return px
    x = px[:, 0].astype(np.float64)
    y = px[:, 1].astype(np.float64)
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0:
        px = np.concatenate([px[:1], px[:0:-1]])
    return px


def extract_boundary(mask) -> Contour:
    """The ordered outer contour of the largest object in a mask.

    ``cv2.findContours`` with ``RETR_EXTERNAL`` (holes ignored) and ``CHAIN_APPROX_NONE``
    (every pixel). With several objects, the one of largest contour area is taken
    (:func:`segment` leaves only one).

    Args:
      mask: (H, W) bool or uint8 array, object = non-zero.

    Returns:
      A :class:`Contour` (pixels (N, 2) int32 (column, row), touches_border, image_shape).

    Raises:
      VisionError: when the mask is empty or not 2D.

    >>> m = np.zeros((6, 6), bool); m[1:4, 2:5] = True
    >>> c = extract_boundary(m)
    >>> c.pixels.tolist(), c.touches_border
    ([[2, 1], [2, 2], [2, 3], [3, 3], [4, 3], [4, 2], [4, 1], [3, 1]], False)
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise VisionError(f"a mask must be 2D, got shape {m.shape}")
    u8 = m.view(np.uint8) if m.dtype == np.bool_ else (m != 0).astype(np.uint8)
    contours, _ = cv2.findContours(np.ascontiguousarray(u8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise VisionError("the mask is empty: no object to trace")
    c = contours[0] if len(contours) == 1 else max(contours, key=lambda c: (cv2.contourArea(c), len(c)))
    px = _screen_ccw(c[:, 0, :].astype(np.int32))
    return Contour(px, _touches_border(px, m.shape), tuple(m.shape))


# ============================================================================ units
def _scale(mm_per_px) -> np.ndarray:
    s = np.broadcast_to(np.asarray(mm_per_px, np.float64), (2,))
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"mm_per_px must be positive, got {mm_per_px}")
    return s


def pixels_to_mm(contour_px, image_height: int, mm_per_px=1.0) -> np.ndarray:
    """Pixel (column, row) -> mm (x, y) with y up: ``x = col * s``, ``y = (H - 1 - row) * s``.

    Args:
      contour_px: (..., 2) array of (column, row).
      image_height: H, the number of rows of the frame.
      mm_per_px: s, a scalar or (sx, sy).

    Returns:
      (..., 2) float64 array of (x, y) in mm; the bottom-left pixel is the origin.

    >>> pixels_to_mm([[0, 99], [10, 0]], 100, 0.5).tolist()
    [[0.0, 0.0], [5.0, 49.5]]
    """
    px = np.asarray(contour_px, np.float64)
    s = _scale(mm_per_px)
    out = np.empty(px.shape, np.float64)
    out[..., 0] = px[..., 0] * s[0]
    out[..., 1] = (image_height - 1 - px[..., 1]) * s[1]
    return out


def mm_to_pixels(points_mm, image_height: int, mm_per_px=1.0, *, round: bool = False) -> np.ndarray:
    """The inverse of :func:`pixels_to_mm`: mm (x, y) -> pixel (column, row).

    Args:
      points_mm: (..., 2) array of (x, y) in mm.
      image_height: H, the number of rows of the frame.
      mm_per_px: s, a scalar or (sx, sy).
      round: round to the nearest pixel and return int64.

    Returns:
      (..., 2) float64 (or int64 with ``round``) array of (column, row).

    >>> mm_to_pixels([[5.0, 49.5]], 100, 0.5).tolist()
    [[10.0, 0.0]]
    """
    p = np.asarray(points_mm, np.float64)
    s = _scale(mm_per_px)
    out = np.empty(p.shape, np.float64)
    out[..., 0] = p[..., 0] / s[0]
    out[..., 1] = (image_height - 1) - p[..., 1] / s[1]
    return np.rint(out).astype(np.int64) if round else out


def resample(points_mm, spacing_mm: float | None = None, *, n: int | None = None) -> np.ndarray:
    """Resample a closed polygon to points evenly spaced in arc length.

    Args:
      points_mm: (N, 2) ordered closed polygon (no repeated closing point needed).
      spacing_mm: the target spacing; the count is ``round(perimeter / spacing)``, >= 4.
      n: the number of points instead of a spacing.

    Returns:
      (M, 2) float64 points, the first at ``points_mm[0]``, same orientation.

    >>> resample([[0, 0], [4, 0], [4, 4], [0, 4]], 2.0).tolist()[:3]
    [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]]
    >>> len(resample([[0, 0], [4, 0], [4, 4], [0, 4]], n=5))
    5
    """
    pts = np.asarray(points_mm, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"resample needs (N >= 2, 2) points, got shape {pts.shape}")
    if (spacing_mm is None) == (n is None):
        raise ValueError("give exactly one of spacing_mm and n")
    if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
    closed = np.concatenate([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    perimeter = s[-1]
    if perimeter <= 0:
        raise ValueError("resample: the polygon has zero length")
    if n is None:
        if not spacing_mm > 0:
            raise ValueError(f"spacing_mm must be positive, got {spacing_mm}")
        n = int(np.rint(perimeter / spacing_mm))
    n = max(4, int(n))
    t = np.arange(n) * (perimeter / n)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)


# ================================================================= frame boundaries
class FrameBoundary(NamedTuple):
    """The result for one frame: a :class:`Boundary` or the reason there is none.

    Fields:
      index: the frame's position in its source (or its time step, for tracks).
      status: ``"ok"`` or ``"failed"``.
      reason: "" when ok, else why it failed ("no object: ...", "boundary too small: ...").
      boundary: the :class:`Boundary` in mm (None when failed).
      contour_px: (N, 2) int32 (column, row) outer contour pixels; without resampling,
        ``boundary.points[i]`` is ``pixels_to_mm(contour_px[i])``. Empty (0, 2) when
        there was no object.
      touches_border: the object reaches the frame's edge (a flag, not a failure: the
        object may be cut off by the field of view).
      image_shape: (H, W) of the frame.
      mm_per_px: the scale used.
      notes: remarks that are not failures (e.g. several significant objects).
    """

    index: int
    status: str
    reason: str
    boundary: Boundary | None
    contour_px: np.ndarray
    touches_border: bool
    image_shape: tuple
    mm_per_px: Any = 1.0
    notes: tuple = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_pixels(self, points_mm, *, round: bool = False) -> np.ndarray:
        """Map mm points of this frame (e.g. contacts) back to (column, row) pixels."""
        return mm_to_pixels(points_mm, self.image_shape[0], self.mm_per_px, round=round)


_EMPTY_PX = np.zeros((0, 2), np.int32)


def boundary_from_contour(contour_px, image_shape, *, index: int = 0, mm_per_px=1.0,
                          window: int = DEFAULT_WINDOW, min_points: int = 16,
                          resample_mm: float | None = None, bucket: int | None = None,
                          max_bucket: int = MAX_BUCKET, touches_border: bool | None = None,
                          notes: tuple = ()) -> FrameBoundary:
    """Turn one ordered pixel contour into a :class:`FrameBoundary` (never raises for bad shapes).

    Args:
      contour_px: (N, 2) (column, row) pixels, in order (either orientation).
      image_shape: (H, W) of the frame (H flips y; W is used for ``touches_border``).
      index: the frame index to record.
      mm_per_px: the scale s.
      window: the normal smoothing window k of ``Boundary.from_points``.
      min_points: fewer contour pixels than this is a failure ("boundary too small").
      resample_mm: resample the mm polygon to this arc-length spacing (None keeps pixels).
      bucket, max_bucket: passed to ``Boundary.from_points``.
      touches_border: the flag to record; default computed from the pixels.
      notes: remarks to carry.

    Returns:
      A :class:`FrameBoundary`, ``"failed"`` with a reason when the contour has fewer than
      ``min_points`` pixels or ``Boundary.from_points`` rejects it.

    >>> sq = [[c, 2] for c in range(2, 8)] + [[7, r] for r in range(3, 8)]
    >>> sq += [[c, 7] for c in range(6, 1, -1)] + [[2, r] for r in range(6, 2, -1)]
    >>> fb = boundary_from_contour(sq, (10, 10))
    >>> fb.status, int(fb.boundary.count), fb.boundary.points[0].tolist()
    ('ok', 20, [2.0, 7.0])
    """
    h, w = (int(image_shape[0]), int(image_shape[1]))
    px = np.asarray(contour_px)
    if px.ndim != 2 or px.shape[1] != 2:
        raise ValueError(f"contour_px must be (N, 2), got shape {px.shape}")
    px = px.astype(np.int32) if np.issubdtype(px.dtype, np.integer) else px
    if len(px) > 1 and np.array_equal(px[0], px[-1]):
        px = px[:-1]  # a repeated closing pixel
    px = _screen_ccw(px)
    flag = _touches_border(px, (h, w)) if touches_border is None else bool(touches_border)

    def failed(reason):
        return FrameBoundary(index, "failed", reason, None, px, flag, (h, w), mm_per_px, tuple(notes))

    if len(px) < min_points:
        return failed(f"boundary too small: {len(px)} contour pixels < min_points {min_points}")
    pts = pixels_to_mm(px, h, mm_per_px)
    if resample_mm is not None:
        try:
            pts = resample(pts, resample_mm)
        except ValueError as err:
            return failed(f"cannot resample the boundary: {err}")
    try:
        b = Boundary.from_points(pts, window=window, bucket=bucket, max_bucket=max_bucket)
    except ValueError as err:
        return failed(f"invalid boundary: {err}")
    return FrameBoundary(index, "ok", "", b, px, flag, (h, w), mm_per_px, tuple(notes))


def _boundary_gen(frames, mm_per_px, window, min_points, resample_mm, bucket, max_bucket,
                  segment_kwargs):
    for i, frame in enumerate(frames):
        mask, info, contour = _segment(frame, where=f"frame {i}", **segment_kwargs)
        notes = ()
        if info.found and len(info.areas) > 1:
            notes = (f"{len(info.areas)} significant objects (areas {list(info.areas)} px); kept the largest",)
        if not info.found:
            yield FrameBoundary(i, "failed", info.reason, None, _EMPTY_PX, False, mask.shape,
                                mm_per_px, notes)
            continue
        px = _screen_ccw(contour[:, 0, :].astype(np.int32))  # the traced outer contour
        yield boundary_from_contour(
            px, mask.shape, index=i, mm_per_px=mm_per_px, window=window,
            min_points=min_points, resample_mm=resample_mm, bucket=bucket,
            max_bucket=max_bucket, notes=notes)


_SEGMENT_KEYS = frozenset({"method", "threshold", "object", "open_px", "close_px", "fill_holes",
                           "blur_px", "block_size", "offset", "min_contrast", "significant"})


def iter_boundaries(frames, *, mm_per_px=1.0, window: int = DEFAULT_WINDOW, min_points: int = 16,
                    resample_mm: float | None = None, bucket: int | None = None,
                    max_bucket: int = MAX_BUCKET, **segment_kwargs) -> Iterator[FrameBoundary]:
    """Stream :class:`FrameBoundary` results, one per frame (see :func:`boundaries_from_frames`).

    Frames are read lazily, so a long video is processed in bounded memory. Several
    significant objects are recorded in each result's ``notes`` (no warning).
    """
    unknown = set(segment_kwargs) - _SEGMENT_KEYS
    if unknown:
        raise TypeError(f"unknown segmentation argument(s): {sorted(unknown)}")
    _scale(mm_per_px)
    seg = dict(method="otsu", threshold=None, object="dark", open_px=1, close_px=1,
               blur_px=0, block_size=None, min_contrast=20.0, significant=0.1)
    seg.update(segment_kwargs)
    _check_segment_args(seg["method"], seg["threshold"], seg["object"], seg["open_px"],
                        seg["close_px"], seg["blur_px"], seg["block_size"], seg["min_contrast"],
                        seg["significant"])
    if min_points < 4:
        raise ValueError(f"min_points must be >= 4, got {min_points}")
    stream = iter_frames(frames, allow_mixed_sizes=True)
    return _boundary_gen(stream, mm_per_px, window, min_points, resample_mm, bucket, max_bucket,
                         segment_kwargs)


def boundaries_from_frames(frames, *, mm_per_px=1.0, window: int = DEFAULT_WINDOW,
                           min_points: int = 16, resample_mm: float | None = None,
                           bucket: int | None = None, max_bucket: int = MAX_BUCKET,
                           **segment_kwargs) -> list[FrameBoundary]:
    """Segment every frame and build its :class:`Boundary` (the paper's vision pipeline).

    A frame fails (``status == "failed"``, with a ``reason``) when it holds no object
    (nothing segmented, too little contrast, the whole frame foreground), when its
    boundary has fewer than ``min_points`` pixels after clean-up, or when the boundary is
    invalid or too long for ``max_bucket`` (resample it with ``resample_mm``). An object
    touching the frame's edge is not a failure: ``touches_border`` flags it. Frames may
    differ in size (each uses its own height for the y flip).

    Args:
      frames: any source of :func:`iter_frames` (video, folder, glob, paths, arrays).
      mm_per_px: the scale s (mm per pixel), scalar or (sx, sy).
      window: the normal smoothing window k (``Boundary.from_points``).
      min_points: the fewest contour pixels accepted.
      resample_mm: resample each boundary to this arc-length spacing in mm.
      bucket: a fixed bucket for every boundary (default: each its own smallest).
      max_bucket: the largest bucket allowed.
      **segment_kwargs: passed to :func:`segment` (method, threshold, object, open_px,
        close_px, fill_holes, blur_px, block_size, offset, min_contrast, significant).

    Returns:
      A list of :class:`FrameBoundary`, one per frame, in order.

    Raises:
      VisionError: for a bad source (see :func:`iter_frames`).

    Warns:
      VisionWarning: once, listing the frames where several significant objects were found.

    >>> f = np.full((2, 40, 40), 220, np.uint8); f[0, 10:30, 5:25] = 20
    >>> res = boundaries_from_frames(f)
    >>> [(r.status, r.reason[:9]) for r in res], int(res[0].boundary.count)
    ([('ok', ''), ('failed', 'no object')], 72)
    """
    results = list(iter_boundaries(frames, mm_per_px=mm_per_px, window=window,
                                   min_points=min_points, resample_mm=resample_mm,
                                   bucket=bucket, max_bucket=max_bucket, **segment_kwargs))
    multi = [r.index for r in results if r.notes]
    if multi:
        shown = ", ".join(map(str, multi[:10])) + (" ..." if len(multi) > 10 else "")
        warnings.warn(
            f"{len(multi)} of {len(results)} frames held several significant objects "
            f"(frames {shown}); kept the largest in each (see FrameBoundary.notes)",
            VisionWarning, stacklevel=2)
    return results


# ========================================================================= batching
class BoundaryBatch(NamedTuple):
    """A fixed-size batch of boundaries for the batched GA.

    Fields:
      indices: (chunk,) int frame index of each slot; -1 for filler slots.
      boundaries: a batched :class:`Boundary` (leading axis chunk) on one bucket.
      valid: (chunk,) bool, False for filler slots (copies of the last real boundary).
    """

    indices: np.ndarray
    boundaries: Boundary
    valid: np.ndarray


def batch_boundaries(results, *, chunk_size: int = 64, bucket: int | None = None,
                     pad_last: bool = True) -> Iterator[BoundaryBatch]:
    """Pad the ok results into batches of ``chunk_size`` on one bucket (``pad_boundaries``).

    Every batch has the same shapes (one compilation of the GA): the bucket defaults to
    the largest among all ok results, and the last batch is filled up with copies of its
    last boundary (``valid`` False, index -1) unless ``pad_last=False``.

    Args:
      results: :class:`FrameBoundary` results (failed ones are skipped) or Boundaries.
      chunk_size: boundaries per batch.
      bucket: the common bucket (default: the largest needed).
      pad_last: fill the last batch up to ``chunk_size``.

    Returns:
      An iterator of :class:`BoundaryBatch`; empty when nothing is ok.

    >>> f = np.full((3, 40, 40), 220, np.uint8); f[:, 10:30, 5:25] = 20; f[1] = 220
    >>> [(b.indices.tolist(), b.valid.tolist()) for b in batch_boundaries(boundaries_from_frames(f), chunk_size=2)]
    [([0, 2], [True, True])]
    """
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    items = []
    for k, r in enumerate(results):
        if isinstance(r, Boundary):
            items.append((k, r))
        elif r.ok:
            items.append((int(r.index), r.boundary))
    if bucket is None and items:
        bucket = max(b.bucket for _, b in items)

    def gen():
        for start in range(0, len(items), chunk_size):
            part = items[start:start + chunk_size]
            idx = [i for i, _ in part]
            bs = [b for _, b in part]
            valid = [True] * len(part)
            if pad_last and len(part) < chunk_size:
                fill = chunk_size - len(part)
                idx += [-1] * fill
                bs += [bs[-1]] * fill
                valid += [False] * fill
            yield BoundaryBatch(np.asarray(idx, np.int64), pad_boundaries(bs, bucket=bucket),
                                np.asarray(valid, bool))

    return gen()
