"""Frame boundaries: frames -> :class:`~jaxgrasp.boundary.Boundary` in mm, one result per frame.

:func:`boundaries_from_frames` runs the whole front end and returns one
:class:`FrameBoundary` per frame, ``"ok"`` or ``"failed"`` with a reason;
:func:`batch_boundaries` pads the ok ones into fixed-size batches for the batched GA.
Frames are taken one by one: they may differ in size (each uses its own height for the
y flip, and each result records its image shape).
"""
from __future__ import annotations

import warnings
from typing import Any, Iterator, NamedTuple

import numpy as np

from ..boundary import DEFAULT_WINDOW, MAX_BUCKET, Boundary, pad_boundaries, self_crossing
from . import contours
from .contours import ccw_on_screen, resample
from .errors import VisionWarning
from .resolution import DEFAULT_RESOLUTION, Resolution
from .segmentation import SegmentParams, segment_with_contour
from .repair import largest_simple_loop
from .subpixel import BOUNDARY_MODELS, curve_samples, subpixel_edge
from .sources import iter_frames
from .units import mm_to_pixels, pixels_to_mm, scale_xy

__all__ = ["FrameBoundary", "TANGLED", "boundary_from_contour", "frame_boundary", "iter_boundaries",
           "boundaries_from_frames", "BoundaryBatch", "batch_boundaries", "repaired_boundary"]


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
        object may be cut off by the field of view). The boundary's points on the edge
        (``contours.on_border``) are then not graspable (``Boundary.graspable``): the
        frame's edge is not the object's, so no solver puts a contact there.
      image_shape: (H, W) of the frame.
      mm_per_px: the scale used.
      notes: remarks that are not failures (e.g. several significant objects, holes filled).
      segment_info: what the segmentation decided (``SegmentInfo``: the polarity and why),
        for frames that were segmented (None for a contour given as such).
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
    segment_info: Any = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_pixels(self, points_mm, *, round: bool = False) -> np.ndarray:
        """Map mm points of this frame (e.g. contacts) back to (column, row) pixels."""
        return mm_to_pixels(points_mm, self.image_shape[0], self.mm_per_px, round=round)


_NO_PIXELS = np.zeros((0, 2), np.int32)


def boundary_from_contour(contour_px, image_shape, *, index: int = 0, mm_per_px=1.0,
                          window: int = DEFAULT_WINDOW, min_points: int = 16,
                          resample_mm: float | None = None, bucket: int | None = None,
                          max_bucket: int = MAX_BUCKET, touches_border: bool | None = None,
                          notes: tuple = (), gray: np.ndarray | None = None, edge_level: float | None = None,
                          dark: bool = True, resolution: Resolution | None = DEFAULT_RESOLUTION) -> FrameBoundary:
    """Turn one ordered pixel contour into a :class:`FrameBoundary` (never raises for bad shapes).

    With the grey frame (``gray`` and the ``edge_level`` of its object's edge), the boundary
    is the ``subpixel`` model: the threshold crossings next to the contour pixels, a smooth
    closed curve fitted to them, and the boundary sampled from the curve with its normals
    (about one point a pixel). Without, it is the contour's pixel centres with window-k
    normals (the ``pixels`` model, the paper's). Either way, the points on the frame's edge
    (``contours.on_border``: the contour pixels there, or the curve's points in those
    pixels when the contour reaches the edge) are not graspable (``Boundary.graspable``);
    resampling carries the flags.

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
      gray: the frame the contour was traced on (the ``subpixel`` model), or None.
      edge_level: the grey level of the object's edge (``SegmentInfo.edge_level``).
      dark: the object is darker than its background.
      resolution: the ``subpixel`` model's test of what the camera resolves
        (``resolution.Resolution``): its points at tips, corners and thin parts are not
        graspable. None: every point off the frame's edge is. The ``pixels`` model has none.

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
    px = ccw_on_screen(contours.largest_loop(px) if np.issubdtype(px.dtype, np.integer) else px)
    flag = contours.touches_border(px, (h, w)) if touches_border is None else bool(touches_border)

    def failed(reason):
        return FrameBoundary(index, "failed", reason, None, px, flag, (h, w), mm_per_px, tuple(notes))

    if len(px) < min_points:
        return failed(f"boundary too small: {len(px)} contour pixels < min_points {min_points}")
    if gray is not None:
        return _subpixel_boundary(px, flag, index, mm_per_px, window, resample_mm, bucket, max_bucket, notes, gray,
                                  edge_level, dark, resolution, min_points)
    pts = pixels_to_mm(px, h, mm_per_px)
    graspable = ~contours.on_border(px, (h, w))  # the frame's edge is not the object's boundary
    if resample_mm is not None:
        try:
            pts, graspable = resample(pts, resample_mm, graspable=graspable)
        except ValueError as err:
            return failed(f"cannot resample the boundary: {err}")
    try:
        b, note = repaired_boundary(pts, None, graspable, min_points=min_points * len(pts) / len(px), window=window,
                                    bucket=bucket, max_bucket=max_bucket)
    except ValueError as err:
        return failed(f"invalid boundary: {err}")
    return FrameBoundary(index, "ok", "", b, px, flag, (h, w), mm_per_px, tuple(notes) + note)


#: Why an outline the front end made is no simple polygon, in the user's terms (the library's
#: message is about points a caller passed).
TANGLED = ("invalid boundary: the object's outline crosses itself where thin parts touch, and cutting it at "
           "the crossings left no outline to grasp (a ragged or tangled region: try another --threshold, or a "
           "plainer background)")


def repaired_boundary(points, normals, graspable, *, min_points: float = 0, **kwargs) -> tuple[Boundary, tuple]:
    """``Boundary.from_points`` of an outline the front end traced or fitted, repaired
    (``repair.largest_simple_loop``) when it crosses or touches itself.

    Args:
      points: (N, 2) mm points in order; normals: (N, 2) or None; graspable: (N,) bool.
      min_points: the fewest of these points a repaired outline may keep (the caller's
        ``min_points`` of contour pixels, as a share of the outline).
      **kwargs: window, bucket, max_bucket of ``Boundary.from_points``.

    Returns:
      (the Boundary, a tuple of notes: one when the outline was cut).

    Raises:
      ValueError: the boundary is invalid for another reason (the library's message: too
        many points for max_bucket ...), also once repaired; or it crosses itself and cannot
        be repaired (the message of :data:`TANGLED`).
    """
    try:
        return Boundary.from_points(points, normals=normals, graspable=graspable, **kwargs), ()
    except ValueError:
        pts = np.asarray(points, np.float64)
        if len(pts) < 3 or np.any(np.all(pts == np.roll(pts, 1, axis=0), axis=1)) or self_crossing(pts) is None:
            raise  # not a crossing (repeated points are the library's to name)
    fix = largest_simple_loop(pts)
    if fix is None:
        raise ValueError(TANGLED.split(": ", 1)[1]) from None
    keep = fix.keep  # (simple now: what the Boundary may still reject, e.g. its size, is the library's to say)
    if len(keep) < min_points:  # (the contour passed min_points; what is left of it must too)
        raise ValueError(f"the outline crosses itself where thin parts touch, and the largest part left once cut "
                         f"there is too small ({len(keep)} of {len(pts)} points, fewer than min_points allows)")
    b = Boundary.from_points(pts[keep], normals=None if normals is None else np.asarray(normals)[keep],
                             graspable=np.asarray(graspable, bool)[keep] & fix.graspable, **kwargs)
    note = (f"the outline crossed itself where thin parts touch: cut there ({fix.cuts} cut{'s' * (fix.cuts > 1)}), "
            f"kept the largest part ({len(keep)} of {len(pts)} points)")
    return b, (note,)


def _check_model(model: str) -> None:
    if model not in BOUNDARY_MODELS:
        raise ValueError(f"unknown boundary model {model!r}; choose one of {BOUNDARY_MODELS}")


def _subpixel_boundary(px, flag, index, mm_per_px, window, resample_mm, bucket, max_bucket, notes, gray,
                       edge_level, dark, resolution, min_points) -> FrameBoundary:
    """The ``subpixel`` model of a contour (``boundary_from_contour``)."""
    shape = tuple(gray.shape[:2])
    # a contour that reaches the frame's edge was cut there: its curve's points in the edge
    # pixels are not graspable (one that does not keeps them all, whatever the curve's noise)
    cut = contours.touches_border(px, shape)
    edge = subpixel_edge(gray, px, edge_level, dark=dark, window=window)
    samples = None
    if resample_mm is not None:
        length = float(np.sum(np.linalg.norm(np.diff(pixels_to_mm(edge, shape[0], mm_per_px), axis=0), axis=1)))
        samples = max(16, int(round(length / resample_mm)))
    try:
        mm, normals, graspable = curve_samples(edge, shape[0], mm_per_px, samples=samples,
                                               image_width=shape[1] if cut else None, resolution=resolution)
        b, note = repaired_boundary(mm, normals, graspable, min_points=min_points * len(mm) / len(px), window=window,
                                    bucket=bucket, max_bucket=max_bucket)
    except ValueError as err:
        return FrameBoundary(index, "failed", f"invalid boundary: {err}", None, px, flag, shape, mm_per_px,
                             tuple(notes))
    return FrameBoundary(index, "ok", "", b, px, flag, shape, mm_per_px, tuple(notes) + note)


def frame_boundary(frame, *, index: int = 0, mm_per_px=1.0, window: int = DEFAULT_WINDOW, min_points: int = 16,
                   resample_mm: float | None = None, bucket: int | None = None, max_bucket: int = MAX_BUCKET,
                   params: SegmentParams | None = None, model: str = "subpixel",
                   resolution: Resolution | None = DEFAULT_RESOLUTION) -> FrameBoundary:
    """Segment one frame and build its boundary (the per-frame step of :func:`iter_boundaries`).

    Args:
      frame: a grey or colour frame.
      index: the frame index to record.
      mm_per_px, window, min_points, resample_mm, bucket, max_bucket: as in
        :func:`boundaries_from_frames`.
      params: the segmentation settings (default ``SegmentParams()``).
      model: ``"subpixel"`` (the threshold crossing of the grey frame and a smooth curve:
        the default) or ``"pixels"`` (pixel centres and window-k normals, the paper's);
        see ``subpixel.BOUNDARY_MODELS``.
      resolution: what the camera resolves (``boundary_from_contour``); None: no such test.

    Returns:
      A :class:`FrameBoundary`; several significant objects are noted in its ``notes``.
    """
    _check_model(model)
    mask, info, contour, gray = segment_with_contour(frame, params or SegmentParams(), where=f"frame {index}")
    notes = info.notes
    if not info.found:
        return FrameBoundary(index, "failed", info.reason, None, _NO_PIXELS, False, mask.shape, mm_per_px, notes,
                             info)
    traced = ccw_on_screen(contour[:, 0, :].astype(np.int32))
    grey = dict(gray=gray, edge_level=info.edge_level, dark=info.object == "dark") if model == "subpixel" else {}
    fb = boundary_from_contour(traced, mask.shape, index=index, mm_per_px=mm_per_px, window=window,
                               min_points=min_points, resample_mm=resample_mm, bucket=bucket,
                               max_bucket=max_bucket, notes=notes, resolution=resolution, **grey)
    return fb._replace(segment_info=info)


def iter_boundaries(frames, *, mm_per_px=1.0, window: int = DEFAULT_WINDOW, min_points: int = 16,
                    resample_mm: float | None = None, bucket: int | None = None,
                    max_bucket: int = MAX_BUCKET, model: str = "subpixel",
                    **segment_kwargs) -> Iterator[FrameBoundary]:
    """Stream :class:`FrameBoundary` results, one per frame (see :func:`boundaries_from_frames`).

    Frames are read lazily, so a long video is processed in bounded memory. Several
    significant objects are recorded in each result's ``notes`` (no warning). The
    arguments are checked at the call.

    Returns:
      An iterator of :class:`FrameBoundary`.
    """
    params = SegmentParams.from_kwargs(segment_kwargs)
    scale_xy(mm_per_px)
    if min_points < 4:
        raise ValueError(f"min_points must be >= 4, got {min_points}")
    _check_model(model)
    stream = iter_frames(frames, allow_mixed_sizes=True)
    return (frame_boundary(frame, index=i, mm_per_px=mm_per_px, window=window, min_points=min_points,
                           resample_mm=resample_mm, bucket=bucket, max_bucket=max_bucket, params=params, model=model)
            for i, frame in enumerate(stream))


def boundaries_from_frames(frames, *, mm_per_px=1.0, window: int = DEFAULT_WINDOW,
                           min_points: int = 16, resample_mm: float | None = None,
                           bucket: int | None = None, max_bucket: int = MAX_BUCKET, model: str = "subpixel",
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
      model: the boundary model, ``"subpixel"`` (default) or ``"pixels"`` (:func:`frame_boundary`).
      **segment_kwargs: passed to :func:`segment` (method, threshold, object, open_px,
        close_px, fill_holes, blur_px, block_size, offset, min_contrast, significant).

    Returns:
      A list of :class:`FrameBoundary`, one per frame, in order.

    Raises:
      VisionError: for a bad source (see :func:`iter_frames`).

    Warns:
      VisionWarning: once, listing the frames where several significant objects were found.

    >>> f = np.full((2, 40, 40), 220, np.uint8); f[0, 10:30, 5:25] = 20
    >>> res = boundaries_from_frames(f)  # a square: its 72 edge pixels, each corner's vertex twice
    >>> [(r.status, r.reason[:9]) for r in res], int(res[0].boundary.count)
    ([('ok', ''), ('failed', 'no object')], 76)
    """
    results = list(iter_boundaries(frames, mm_per_px=mm_per_px, window=window,
                                   min_points=min_points, resample_mm=resample_mm,
                                   bucket=bucket, max_bucket=max_bucket, model=model, **segment_kwargs))
    multi = [r.index for r in results if any("significant objects" in n for n in r.notes)]
    if multi:
        shown = ", ".join(map(str, multi[:10])) + (" ..." if len(multi) > 10 else "")
        warnings.warn(
            f"{len(multi)} of {len(results)} frames held several significant objects "
            f"(frames {shown}); kept the largest in each (see FrameBoundary.notes)",
            VisionWarning, stacklevel=2)
    return results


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

    def batches():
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

    return batches()
