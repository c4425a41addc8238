"""Tests of jaxgrasp.annotate: annotated frames, the annotated video, write_video."""
from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from jaxgrasp import annotate as A
from jaxgrasp import results as R


def ok_record(frame=0):
    """The record of a made-up grasp of a 60x50 frame at 0.5 mm per pixel."""
    g = dict(indices=[0, 5, 9, 14], points=[[10.0, 40.0], [30.0, 40.0], [30.0, 10.0], [10.0, 10.0]],
             normals=[[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], objective=6500.5, value=6500.5,
             violations=0, epsilon=0.125, form_closure=True, accessibility_closure=False,
             generations=321, stop_reason=1)
    return R.grasp_record(frame, SimpleNamespace(**g), image_shape=(50, 60), mm_per_px=0.5, seconds=0.01)


def count_frames(path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    return n


def test_annotate_frame_draws_contacts_normals_and_boundary():
    gray = np.full((50, 60), 200, np.uint8)
    gray[10:40, 20:50] = 40
    rec = ok_record(0)
    rec["contacts_px"] = [[20, 10], [49, 10], [49, 39], [20, 39]]
    contour = np.array([[20, 10], [20, 39], [49, 39], [49, 10]])
    img = A.annotate_frame(gray, rec, contour_px=contour, scale=4, mm_per_px=0.5)
    assert img.shape == (200, 240, 3) and img.dtype == np.uint8
    # a filled red circle at each contact (BGR: red channel high, others low)
    for x, y in rec["contacts_px"]:
        b, g, r = img[int((y + 0.5) * 4 - 0.5), int((x + 0.5) * 4 - 0.5)]
        assert r > 180 and g < 100 and b < 100
    # the boundary is drawn in green, the normals in orange-blue
    assert np.any(np.all(img == A.BOUNDARY_BGR, axis=-1))
    assert np.any(np.all(np.abs(img.astype(int) - A.NORMAL_BGR) < 30, axis=-1))
    failed = A.annotate_frame(gray, R.failed_record(1, "no object: x"))
    assert failed.shape == (200, 240, 3)
    assert A.annotation_scale((100, 100)) == 4 and A.annotation_scale((1000, 500)) == 1


def test_annotated_writer_pngs_and_video(tmp_path):
    img = np.zeros((40, 48, 3), np.uint8)
    with A.AnnotatedWriter(tmp_path, fps=10) as w:
        for i in range(5):
            img[:] = 20 * i
            w.write(i, img)
        w.write(5, np.zeros((20, 20, 3), np.uint8))  # another size: resized into the video
    info = w.close()
    assert sorted(p.name for p in (tmp_path / "annotated").iterdir()) == [A.frame_name(i) for i in range(6)]
    assert info["codec"] in ("mp4v", "MJPG") and info["frames"] == 6
    cap = cv2.VideoCapture(info["video"])
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 6
    # a fresh writer with clear=True removes the old frames
    A.AnnotatedWriter(tmp_path, clear=True, video=False).close()
    assert list((tmp_path / "annotated").iterdir()) == []


def test_annotated_writer_falls_back_to_avi(tmp_path, monkeypatch):
    real = cv2.VideoWriter

    def no_mp4(path, fourcc, fps, size, *a):
        if fourcc == cv2.VideoWriter_fourcc(*"mp4v"):
            return real()  # an unopened writer
        return real(path, fourcc, fps, size, *a)

    monkeypatch.setattr(cv2, "VideoWriter", no_mp4)
    w = A.AnnotatedWriter(tmp_path, pngs=False)
    with pytest.warns(R.ResultsWarning, match="avi"):
        w.write(0, np.zeros((16, 16, 3), np.uint8))
    info = w.close()
    assert info["codec"] == "MJPG" and info["video"].endswith("annotated.avi") and "instead" in info["note"]
    assert not (tmp_path / "annotated.mp4").exists()



def test_write_video_streams_grey_frames(tmp_path):
    frames = (np.full((24, 32), 10 * i, np.uint8) for i in range(5))  # a generator: streamed
    path = A.write_video(tmp_path / "sub" / "v.mp4", frames, fps=10)
    assert path.parent == tmp_path / "sub" and path.suffix in (".mp4", ".avi")
    assert count_frames(path) == 5
    with pytest.raises(ValueError, match="no frames"):
        A.write_video(tmp_path / "empty.mp4", [])


def test_write_video_falls_back_to_avi(tmp_path, monkeypatch):
    real = cv2.VideoWriter

    def no_mp4(path, fourcc, fps, size, *a):
        if fourcc == cv2.VideoWriter_fourcc(*"mp4v"):
            return real()
        return real(path, fourcc, fps, size, *a)

    monkeypatch.setattr(cv2, "VideoWriter", no_mp4)
    with pytest.warns(R.ResultsWarning, match="Motion-JPEG"):
        path = A.write_video(tmp_path / "v.mp4", np.zeros((3, 16, 16), np.uint8))
    assert path.name == "v.avi" and count_frames(path) == 3
