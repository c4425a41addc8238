"""Inputs that must not pass silently (issue 13): the wrong polarity, a truncated video.

Item 7: a white object on black segmented as a dark object takes the background; the
front end must fail such a frame ("no object: ...") instead of grasping the background,
and the default polarity is ``"auto"`` (the background is what touches the frame's edge).
Item 11: a video that ends before the frame count its container reports warns and says
how many frames it gave.
"""
from __future__ import annotations

import inspect
import warnings

import cv2
import numpy as np
import pytest

from jaxgrasp import datasets as D
from jaxgrasp import vision as V
from jaxgrasp.render import render_demo_frames
from jaxgrasp.vision import VisionWarning

H, W = 100, 100

#: a polygon well inside the frame, and one cut off by the frame's left edge
INSIDE = np.array([[20, 20], [80, 25], [70, 60], [85, 85], [30, 75], [40, 50]], np.int32)
CUT_OFF = np.array([[0, 30], [60, 20], [75, 55], [45, 85], [0, 70]], np.int32)


def white_on_black(pts) -> np.ndarray:
    """A silhouette as MPEG-7 draws them: a white (255) object on a black (0) frame."""
    img = np.zeros((H, W), np.uint8)
    cv2.fillPoly(img, [pts], 255)
    return img


def dark_on_light(mask, seed=0) -> np.ndarray:
    """A camera-like frame: a dark object on a lit background, blur and noise."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(np.where(mask, 40.0, 200.0).astype(np.float32), (5, 5), 1.0)
    return np.clip(np.rint(img + rng.normal(0.0, 6.0, img.shape)), 0, 255).astype(np.uint8)


def iou(a, b):
    return np.logical_and(a, b).sum() / np.logical_or(a, b).sum()


# ============================================================ item 7: the polarity
def test_auto_is_the_default_polarity():
    assert V.SegmentParams().object == "auto"
    public = [getattr(V, name) for name in V.__all__]
    defaults = {f: _parameters(f)["object"].default for f in public
                if callable(f) and "object" in _parameters(f)
                and _parameters(f)["object"].default is not inspect.Parameter.empty}
    assert V.segment in defaults and V.SegmentParams in defaults
    assert all(d == "auto" for d in defaults.values()), defaults


def _parameters(f):
    try:
        return inspect.signature(f).parameters
    except (TypeError, ValueError):  # builtins without a signature
        return {}


def _same_boundary(frame, **kw):
    """The frame's boundary with the default polarity and with ``object="dark"``."""
    auto = V.frame_boundary(frame, params=V.SegmentParams(**kw))
    dark = V.frame_boundary(frame, params=V.SegmentParams(object="dark", **kw))
    return auto, dark


@pytest.mark.parametrize("kw", [{}, {"method": "adaptive"}, {"method": "fixed", "threshold": 120}])
def test_auto_gives_the_dark_boundary_on_dark_on_light_frames(kw):
    frames = list(render_demo_frames(4, seed=3))  # the demo's renders (jaxgrasp.render)
    frames.append(dark_on_light(white_on_black(INSIDE) > 0))
    frames.append(dark_on_light(white_on_black(CUT_OFF) > 0, seed=1))  # cut off, still dark
    for frame in frames:
        auto, dark = _same_boundary(frame, **kw)
        assert dark.ok and auto.ok, (dark.reason, auto.reason)
        np.testing.assert_array_equal(auto.contour_px, dark.contour_px)
        np.testing.assert_array_equal(np.asarray(auto.boundary.points), np.asarray(dark.boundary.points))
    _, info = V.segment(frames[-1], return_info=True)
    assert info.object == "dark"


def test_white_on_black_as_dark_fails_with_the_background_reason():
    img = white_on_black(CUT_OFF)  # cut off: the black background is not a ring around it
    mask, info = V.segment(img, object="dark", return_info=True)
    assert not mask.any() and not info.found
    assert info.reason.split(":")[0] == "no object"
    assert "background" in info.reason and "--object light" in info.reason and "auto" in info.reason
    fb = V.frame_boundary(img, params=V.SegmentParams(object="dark"))
    assert fb.status == "failed" and fb.reason == info.reason
    # the same silhouette with its polarity found: the white object, flagged as cut off
    truth = img > 0
    mask, info = V.segment(img, return_info=True)
    assert info.found and info.object == "light" and iou(mask, truth) > 0.97
    fb = V.frame_boundary(img)
    assert fb.ok and fb.touches_border
    assert truth[fb.contour_px[:, 1], fb.contour_px[:, 0]].all()  # its outline lies on the object


def test_the_background_named_whatever_the_polarity_asked():
    # a dark-on-light frame asked as light takes the light background: --object dark
    frame = dark_on_light(white_on_black(CUT_OFF) > 0)
    _, info = V.segment(frame, object="light", return_info=True)
    assert not info.found and "background" in info.reason and "--object dark" in info.reason
    # a ring of background (holes kept): the same rule, not only the filled frame
    _, info = V.segment(white_on_black(INSIDE), object="dark", fill_holes=False, return_info=True)
    assert not info.found and "background" in info.reason and "--object light" in info.reason


def test_whole_frame_foreground_names_the_fix():
    _, info = V.segment(white_on_black(INSIDE), object="dark", return_info=True)
    assert info.reason.startswith("no object: the whole frame is foreground")
    assert "--object light" in info.reason and "auto" in info.reason


def test_an_object_cut_off_on_a_long_stretch_is_still_an_object():
    # a dark object over the whole bottom edge and up both sides: under half the edge
    mask = np.zeros((H, W), bool)
    mask[55:, :] = True
    frame = dark_on_light(mask)
    for obj in ("dark", "auto"):
        fb = V.frame_boundary(frame, params=V.SegmentParams(object=obj))
        assert fb.ok and fb.touches_border, fb.reason


def _mpeg7_silhouettes(n=6):
    try:
        paths = D.mpeg7_paths()
    except D.DataNotFoundError as err:
        pytest.skip(f"MPEG-7 data not available: {err}")
    touching = []
    for p in paths:
        img = V.read_image(p)
        if (np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]]) > 127).any():
            touching.append((p, img))
        if len(touching) == n:
            break
    return touching


def test_mpeg7_silhouettes_touching_the_edge():
    items = _mpeg7_silhouettes()
    assert items, "no MPEG-7 silhouette touches its frame's edge"
    for path, img in items:
        dark = V.frame_boundary(img, params=V.SegmentParams(object="dark"))
        assert dark.status == "failed" and "background" in dark.reason, (path.name, dark.reason)
        _, info = V.segment(img, return_info=True)
        assert info.found and info.object == "light", (path.name, info.reason)


# ===================================================== item 11: a truncated video
def _mjpg_avi(path, n=200):
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48), isColor=False)
    if not vw.isOpened():
        pytest.skip("OpenCV cannot write MJPG .avi on this machine")
    rng = np.random.default_rng(0)
    for i in range(n):
        f = np.full((48, 64), 200, np.uint8)
        cv2.circle(f, (12 + i % 40, 24), 8, 30, -1)
        vw.write(np.clip(f + rng.normal(0, 8, f.shape), 0, 255).astype(np.uint8))
    vw.release()
    return path


def _truncated(tmp_path, n=200, keep=0.4):
    full = _mjpg_avi(tmp_path / "full.avi", n)
    data = full.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: int(len(data) * keep)])
    return full, cut


def test_truncated_video_warns_and_counts(tmp_path):
    full, cut = _truncated(tmp_path)
    [rec] = V.resolve_inputs([str(cut)])
    assert rec.n_frames == 200  # the container still reports every frame
    frames = V.iter_recording(rec)
    with pytest.warns(VisionWarning, match=r"ended after \d+ of the 200 frames its container reports"
                                           r" \(truncated\?\)") as caught:
        numbers = [f.number for f in frames]
    read = len(numbers)
    assert 0 < read < 200 and numbers == list(range(read))
    assert frames.frames_read == read and frames.shortfall == 200 - read
    message = str(next(w for w in caught if issubclass(w.category, VisionWarning)).message)
    assert str(cut) in message and f"after {read} of the 200" in message
    # the generic loader warns the same way
    with pytest.warns(VisionWarning, match=f"ended after {read} of the 200"):
        assert len(V.load_frames(cut)) == read
    # a whole video reads every frame, silently
    [rec] = V.resolve_inputs([str(full)])
    frames = V.iter_recording(rec)
    with warnings.catch_warnings():
        warnings.simplefilter("error", VisionWarning)
        assert sum(1 for _ in frames) == 200
    assert frames.frames_read == 200 and frames.shortfall == 0


def test_recording_frames_count_as_they_are_read(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((8, 8), 50 * i, np.uint8))
    (tmp_path / "f3.png").write_bytes(b"not a png")  # unreadable: still a frame of the recording
    [rec] = V.resolve_inputs([str(tmp_path)])
    frames = V.iter_recording(rec)
    assert frames.frames_read == 0 and frames.shortfall == 0
    next(frames)
    assert frames.frames_read == 1 and frames.shortfall == 0  # not finished: no shortfall yet
    rest = list(frames)
    assert len(rest) == 3 and rest[-1].gray is None
    assert frames.frames_read == rec.n_frames == 4 and frames.shortfall == 0
