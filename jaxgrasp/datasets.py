"""Readers for real shape data: Cell Tracking Challenge WKT tracks, mask folders, MPEG-7.

The data are third-party (see ``../shared/data/README.md``) and never copied into the
repository; :func:`default_data_dir` finds them. Every reader returns either pixel
contours / masks or :class:`~jaxgrasp.vision.FrameBoundary` results (mm, y up), the
same type the camera pipeline (:func:`jaxgrasp.vision.boundaries_from_frames`) gives, so
real data and recorded video feed the GA the same way.

Formats:
  * CTC WKT (``ctc-u373/wkt/{01,02}_{ST,GT}/SEG/cellK.wkt``): one line per frame,
    ``<t>; POLYGON((x y, x y, ...))`` with x = column, y = row of 8-connected boundary
    pixels in the 696x520 frame. A line with t = 1000 is a sentinel (it repeats frame 0)
    and is dropped.
  * Mask folders: one binary image per frame. DAVIS ``Annotations`` are a white object
    (255) on black (``object="light"``); the derived ``masks_02_ST_cell3_crop128`` are a
    black object on white (``object="dark"``), like the paper's black cloth.
  * MPEG-7 CE-Shape-1 part B: ``<Class>-<n>.gif`` silhouettes, white object on black,
    read as grey images.
"""
from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .boundary import DEFAULT_WINDOW, MAX_BUCKET
from .vision import (
    FrameBoundary,
    boundaries_from_frames,
    boundary_from_contour,
    load_frames,
    natural_key,
    read_image,
)

__all__ = [
    "CTC_FRAME_SHAPE",
    "CTC_SENTINEL_T",
    "DATA_ENV",
    "DataNotFoundError",
    "TrackFrame",
    "ctc_boundaries",
    "ctc_masks_dir",
    "ctc_track_path",
    "data_path",
    "davis_annotations_dir",
    "default_data_dir",
    "mask_boundaries",
    "masks_to_frames",
    "mpeg7_paths",
    "parse_wkt_polygon",
    "read_ctc_track",
    "read_mask_folder",
    "read_silhouette",
    "silhouette_boundaries",
]

#: Environment variable naming the data folder (overrides the default search).
DATA_ENV = "JAXGRASP_DATA"
#: (H, W) of the PhC-C2DH-U373 frames the CTC contours live in.
CTC_FRAME_SHAPE = (520, 696)
#: The time stamp of the sentinel line that ends each CTC WKT file (a copy of frame 0).
CTC_SENTINEL_T = 1000


class DataNotFoundError(FileNotFoundError):
    """A data set is not where it was looked for (the message says where and how to fix)."""


# ===================================================================== data folder
def _candidates() -> list[Path]:
    repo = Path(__file__).resolve().parents[1]
    return [repo.parent / "shared" / "data", Path.cwd().resolve().parent / "shared" / "data"]


def default_data_dir() -> Path:
    """The folder holding the shared data sets.

    ``$JAXGRASP_DATA`` when set; otherwise ``../shared/data`` beside the repository root
    (``<repo>/../shared/data``), then beside the working directory. The path is returned
    even when it does not exist (check with ``.is_dir()``; :func:`data_path` raises).

    Returns:
      A ``Path``.
    """
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser()
    cands = _candidates()
    for c in cands:
        if c.is_dir():
            return c
    return cands[0]


def data_path(*parts: str, data_dir: str | os.PathLike | None = None) -> Path:
    """A path inside the data folder, which must exist.

    Args:
      *parts: path components below the data folder, e.g. ``"mpeg7", "apple-1.gif"``.
      data_dir: the data folder (default :func:`default_data_dir`).

    Returns:
      The existing ``Path``.

    Raises:
      DataNotFoundError: naming the missing path and the ``JAXGRASP_DATA`` variable.
    """
    root = Path(data_dir).expanduser() if data_dir is not None else default_data_dir()
    p = root.joinpath(*parts)
    if not p.exists():
        raise DataNotFoundError(
            f"data not found: {p} (set {DATA_ENV} to the folder holding ctc-u373/, davis2016/, "
            "mpeg7/; see shared/data/README.md)")
    return p


# ====================================================================== CTC tracks
class TrackFrame(NamedTuple):
    """One frame of a CTC contour track: time step ``t`` and the (N, 2) int32 (column, row)
    boundary pixels, in file order, without the repeated closing pixel."""

    t: int
    contour_px: np.ndarray


_WKT_LINE = re.compile(r"^\s*(-?\d+)\s*;\s*(.*?)\s*$", re.DOTALL)
_WKT_POLY = re.compile(r"^POLYGON\s*\(\s*\((.*?)\)(.*)\)$", re.DOTALL | re.IGNORECASE)


def parse_wkt_polygon(text: str) -> np.ndarray:
    """The outer ring of a WKT ``POLYGON((x y, ...))`` as an (N, 2) array.

    The ring's repeated closing vertex is dropped; holes (further rings) are ignored.
    Integer coordinates give int32, others float64.

    Args:
      text: the WKT string.

    Returns:
      (N, 2) array of (x, y).

    Raises:
      ValueError: when the text is not a WKT polygon.

    >>> parse_wkt_polygon("POLYGON((1 2, 3 2, 3 5, 1 2))").tolist()
    [[1, 2], [3, 2], [3, 5]]
    """
    m = _WKT_POLY.match(text.strip())
    if not m:
        head = text.strip()[:40]
        raise ValueError(f"not a WKT POLYGON: {head!r}")
    try:
        pts = np.array([[float(v) for v in pair.split()] for pair in m.group(1).split(",")])
    except ValueError:
        raise ValueError(f"bad coordinates in WKT polygon: {m.group(1)[:40]!r}") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError("WKT polygon vertices must have two coordinates")
    if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
    if np.all(pts == np.rint(pts)):
        return pts.astype(np.int32)
    return pts


def read_ctc_track(path: str | os.PathLike, *, drop_sentinel: bool = True) -> list[TrackFrame]:
    """Read a Cell Tracking Challenge WKT contour track.

    Args:
      path: a ``cellK.wkt`` file: lines ``<t>; POLYGON((x y, ...))``, x = column, y = row.
      drop_sentinel: drop every line with ``t == 1000`` (the sentinel that repeats frame 0).

    Returns:
      A list of :class:`TrackFrame` ``(t, contour_px)`` in file order.

    Raises:
      DataNotFoundError: when the file is missing.
      ValueError: for a malformed line (the message gives the file and line number) or a
        file without frames.
    """
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"no such WKT track file: {path}")
    out = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            m = _WKT_LINE.match(line)
            if not m:
                raise ValueError(f"{path}:{lineno}: expected '<t>; POLYGON((...))'")
            t = int(m.group(1))
            if drop_sentinel and t == CTC_SENTINEL_T:
                continue
            try:
                px = parse_wkt_polygon(m.group(2))
            except ValueError as err:
                raise ValueError(f"{path}:{lineno}: {err}") from None
            out.append(TrackFrame(t, px))
    if not out:
        raise ValueError(f"no frames in WKT track {path}")
    return out


def ctc_track_path(sequence: str = "02_ST", cell: int = 3, *, data_dir=None) -> Path:
    """The path of ``ctc-u373/wkt/<sequence>/SEG/cell<cell>.wkt`` (default: the best track)."""
    return data_path("ctc-u373", "wkt", sequence, "SEG", f"cell{cell}.wkt", data_dir=data_dir)


def ctc_boundaries(track, *, image_shape=CTC_FRAME_SHAPE, mm_per_px=1.0,
                   window: int = DEFAULT_WINDOW, min_points: int = 16,
                   resample_mm: float | None = None, bucket: int | None = None,
                   max_bucket: int = MAX_BUCKET) -> list[FrameBoundary]:
    """mm boundaries of a CTC track, y flipped with the frame height (520 for U373).

    Args:
      track: a WKT path or the list returned by :func:`read_ctc_track`.
      image_shape: (H, W) of the frames the pixels live in.
      mm_per_px, window, min_points, resample_mm, bucket, max_bucket: as in
        :func:`jaxgrasp.vision.boundary_from_contour`.

    Returns:
      One :class:`FrameBoundary` per frame, ``index`` = the time step t.
    """
    if isinstance(track, (str, os.PathLike)):
        track = read_ctc_track(track)
    return [
        boundary_from_contour(f.contour_px, image_shape, index=int(f.t), mm_per_px=mm_per_px,
                              window=window, min_points=min_points, resample_mm=resample_mm,
                              bucket=bucket, max_bucket=max_bucket)
        for f in track
    ]


# ==================================================================== mask folders
def ctc_masks_dir(*, data_dir=None) -> Path:
    """The derived ``masks_02_ST_cell3_crop128`` folder (black cell on white, 128x128)."""
    return data_path("ctc-u373", "masks_02_ST_cell3_crop128", data_dir=data_dir)


def davis_annotations_dir(sequence: str = "blackswan", *, data_dir=None) -> Path:
    """The ``davis2016/<sequence>/Annotations`` folder (white object on black)."""
    return data_path("davis2016", sequence, "Annotations", data_dir=data_dir)


def read_mask_folder(folder, *, object: str = "light", threshold: int = 127) -> np.ndarray:
    """Read a folder (or glob, or list) of binary mask images as a stack of bool masks.

    Args:
      folder: any source of :func:`jaxgrasp.vision.load_frames` (frames of one size).
      object: ``"light"`` (object brighter than ``threshold``: DAVIS, MPEG-7) or
        ``"dark"`` (object at most ``threshold``: the derived CTC masks).
      threshold: the grey level between object and background.

    Returns:
      (T, H, W) bool array, object = True.

    Raises:
      VisionError: for a missing/empty folder or unreadable files.
    """
    if object not in ("light", "dark"):
        raise ValueError(f"object must be 'light' or 'dark', got {object!r}")
    frames = load_frames(folder)
    return frames > threshold if object == "light" else frames <= threshold


def masks_to_frames(masks, *, object_value: int = 0, background_value: int = 255) -> np.ndarray:
    """Render bool masks as grey frames: by default a black object on white, the paper's scene.

    >>> masks_to_frames(np.array([[True, False]])).tolist()
    [[0, 255]]
    """
    m = np.asarray(masks, bool)
    return np.where(m, np.uint8(object_value), np.uint8(background_value))


_MASK_SEGMENT = {"method": "fixed", "threshold": 127, "open_px": 0, "close_px": 0}


def mask_boundaries(masks, *, object: str = "light", mm_per_px=1.0, window: int = DEFAULT_WINDOW,
                    min_points: int = 16, resample_mm: float | None = None,
                    bucket: int | None = None, max_bucket: int = MAX_BUCKET,
                    fill_holes: bool = True) -> list[FrameBoundary]:
    """Boundaries of mask images (a folder, glob, list, or a (T, H, W) array).

    The masks are exact, so no opening or closing is applied; holes are filled and the
    largest object is kept (a warning lists frames with several).

    Args:
      masks: a mask folder / glob / list of paths, or an array of masks (bool, or uint8
        with ``object`` telling the polarity).
      object: ``"light"`` (255 = object, DAVIS) or ``"dark"`` (0 = object, derived CTC).
        For a bool array, True is the object whatever ``object`` says.
      mm_per_px, window, min_points, resample_mm, bucket, max_bucket: as in
        :func:`jaxgrasp.vision.boundaries_from_frames`.
      fill_holes: fill holes in the masks.

    Returns:
      One :class:`FrameBoundary` per mask.
    """
    arr = masks if isinstance(masks, np.ndarray) else None
    if arr is not None and arr.dtype == np.bool_:
        object = "light"
    return boundaries_from_frames(masks, mm_per_px=mm_per_px, window=window, min_points=min_points,
                                  resample_mm=resample_mm, bucket=bucket, max_bucket=max_bucket,
                                  object=object, fill_holes=fill_holes, **_MASK_SEGMENT)


# ======================================================================== MPEG-7
def mpeg7_paths(classes: str | Sequence[str] | None = None, *, data_dir=None) -> list[Path]:
    """The MPEG-7 CE-Shape-1 GIFs, sorted by class then number.

    Args:
      classes: a class name (``"apple"``) or several; None for all 70 classes.
      data_dir: the data folder.

    Returns:
      A list of paths (``<Class>-<n>.gif``).

    Raises:
      DataNotFoundError: when the folder is missing or a class has no files.
    """
    root = data_path("mpeg7", data_dir=data_dir)
    if isinstance(classes, str):
        classes = [classes]
    files = [p for p in root.iterdir() if p.suffix.lower() == ".gif"]
    if classes is not None:
        wanted = {c.lower() for c in classes}
        files = [p for p in files if p.stem.rsplit("-", 1)[0].lower() in wanted]
        found = {p.stem.rsplit("-", 1)[0].lower() for p in files}
        if wanted - found:
            raise DataNotFoundError(f"no MPEG-7 files for class(es) {sorted(wanted - found)} in {root}")
    return sorted(files, key=natural_key)


def read_silhouette(path: str | os.PathLike, *, object: str = "light", threshold: int = 127) -> np.ndarray:
    """One silhouette image (MPEG-7 GIF, Kimia PNG) as a bool mask, object = True.

    Args:
      path: the image, read as grey (:func:`jaxgrasp.vision.read_image`).
      object: ``"light"`` (white object on black, the default) or ``"dark"``.
      threshold: the grey level between object and background.

    Returns:
      (H, W) bool array.

    Raises:
      DataNotFoundError: missing file. VisionError: a file OpenCV cannot decode.
    """
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"no such silhouette file: {path}")
    img = read_image(path)
    return img > threshold if object == "light" else img <= threshold


def silhouette_boundaries(paths: Iterable, *, object: str = "light", mm_per_px=1.0,
                          window: int = DEFAULT_WINDOW, min_points: int = 16,
                          resample_mm: float | None = None, bucket: int | None = None,
                          max_bucket: int = MAX_BUCKET, open_px: int = 0,
                          close_px: int = 0) -> list[FrameBoundary]:
    """Boundaries of silhouette images (any sizes), one :class:`FrameBoundary` per path.

    The images are read one at a time. Silhouettes hold holes, thin parts and specks:
    holes are filled, the largest object kept; large ones may exceed ``max_bucket``
    (failed, "resample it"): pass ``resample_mm``.

    Args:
      paths: image paths (e.g. :func:`mpeg7_paths`).
      object: ``"light"`` (white on black, MPEG-7 and Kimia) or ``"dark"``.
      open_px, close_px: optional clean-up radii (0: the silhouettes as drawn).
      mm_per_px, window, min_points, resample_mm, bucket, max_bucket: as in
        :func:`jaxgrasp.vision.boundaries_from_frames`.

    Returns:
      A list of :class:`FrameBoundary`, ``index`` = position in ``paths``.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("silhouette_boundaries needs at least one path")
    masks = (read_silhouette(p, object=object) for p in paths)
    seg = dict(_MASK_SEGMENT, open_px=open_px, close_px=close_px)
    return boundaries_from_frames(masks, mm_per_px=mm_per_px, window=window, min_points=min_points,
                                  resample_mm=resample_mm, bucket=bucket, max_bucket=max_bucket,
                                  object="light", **seg)
