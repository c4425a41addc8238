"""The thin OpenCV front end: frames -> masks -> ordered boundaries -> :class:`Boundary`.

The pipeline of the paper's experiment (section 5): a grey camera frame is thresholded
into object and background, the object's edge is traced, and the edge pixels, in mm, are
the GA's design variables::

    iter_frames / load_frames      video file, image folder, glob, list of paths, arrays
      -> segment                   bool mask, object = True (Otsu; polarity auto: the background is on the edge)
      -> extract_boundary          ordered outer contour pixels (column, row), 8-connected
      -> pixels_to_mm              x = col * s, y = (H - 1 - row) * s  (y up, docs/design.md)
      -> Boundary.from_points      (boundary.py)

One concept per module:

    errors        VisionError, VisionWarning
    units         pixels <-> mm (numpy only: what ``jaxgrasp.results`` imports)
    frames        to_gray, reading one image, opening and decoding videos
    discovery     file kinds, natural sort, the frame files of a folder or glob, skip warnings
    sources       frame sources: iter_frames, iter_chunks, load_frames
    recordings    the command line's inputs: Recording, resolve_inputs, iter_recording, RecordingFrames
    segmentation  segment, SegmentParams, SegmentInfo
    objectness    is the region an object: the checks, PolarityWatch (a recording's polarity)
    contours      extract_boundary, orientation, resample
    repair        an outline that crosses itself cut at the crossings, the largest loop kept
    subpixel      the outline at sub-pixel precision: threshold crossings, a smooth curve
    resolution    what the camera resolves: the points whose normal the image fixes
    boundaries    FrameBoundary, boundaries_from_frames, batch_boundaries (imports JAX)

Names are imported on first use, so ``jaxgrasp.vision.units`` costs neither OpenCV nor
JAX. This package (with ``datasets`` and the output layers) is the only place that
imports ``cv2``; the kernels never see an image.
"""
from __future__ import annotations

from ..lazy import lazy_attributes

#: The public names and the module each lives in.
_EXPORTS = {
    **dict.fromkeys(["VisionError", "VisionWarning"], "errors"),
    **dict.fromkeys(["scale_xy", "pixels_to_mm", "mm_to_pixels"], "units"),
    **dict.fromkeys(["to_gray", "read_image", "open_video", "video_frames", "probe_video"],
                    "frames"),
    **dict.fromkeys(["IMAGE_EXTENSIONS", "FRAME_EXTENSIONS", "VIDEO_EXTENSIONS", "natural_key", "is_glob",
                     "FrameFiles", "frame_files", "warn_skipped", "folder_frame_files", "glob_frame_files"],
                    "discovery"),
    **dict.fromkeys(["iter_frames", "iter_chunks", "load_frames"], "sources"),
    **dict.fromkeys(["Recording", "Frame", "RecordingFrames", "resolve_inputs", "iter_recording"], "recordings"),
    **dict.fromkeys(["METHODS", "OBJECTS", "SegmentParams", "SegmentInfo", "segment", "segment_with_contour"],
                    "segmentation"),
    **dict.fromkeys(["NOT_AN_OBJECT", "RegionStats", "region_stats", "not_an_object", "PolarityWatch",
                     "explain_auto"], "objectness"),
    **dict.fromkeys(["Repair", "largest_simple_loop"], "repair"),
    **dict.fromkeys(["Contour", "extract_boundary", "ccw_on_screen", "touches_border", "resample"], "contours"),
    **dict.fromkeys(["BOUNDARY_MODELS", "subpixel_edge", "curve_samples", "curve_boundary"], "subpixel"),
    **dict.fromkeys(["Resolution", "DEFAULT_RESOLUTION", "normal_spread", "resolved_points"], "resolution"),
    **dict.fromkeys(["FrameBoundary", "boundary_from_contour", "frame_boundary", "iter_boundaries",
                     "boundaries_from_frames", "BoundaryBatch", "batch_boundaries", "repaired_boundary"],
                    "boundaries"),
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_attributes(__name__, globals(), _EXPORTS)
