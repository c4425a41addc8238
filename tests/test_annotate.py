"""Tests of jaxgrasp.annotate: annotated frames, the annotated video, write_video."""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from jaxgrasp import annotate as A
from jaxgrasp import results as R


def ok_record(frame=0):
    """The record of a made-up grasp of a 60x50 frame at 0.5 mm per pixel."""
    g = SimpleNamespace(indices=[0, 5, 9, 14], points=[[10.0, 40.0], [30.0, 40.0], [30.0, 10.0], [10.0, 10.0]],
                        normals=[[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], objective=6500.5, value=6500.5,
                        violations=0, epsilon=0.125, form_closure=True, accessibility_closure=False,
                        generations=321, stop_reason=1)
    return R.grasp_record(frame, g, image_shape=(50, 60), mm_per_px=0.5, seconds=0.01)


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
    assert img.shape == (200 + A.band_height(240), 240, 3) and img.dtype == np.uint8
    # a filled red circle at each contact (BGR: red channel high, others low)
    for x, y in rec["contacts_px"]:
        b, g, r = img[int((y + 0.5) * 4 - 0.5), int((x + 0.5) * 4 - 0.5)]
        assert r > 180 and g < 100 and b < 100
    # the boundary is drawn in green, the normals in orange-blue (on the frame, not only the legend)
    assert np.any(np.all(img[:200] == A.BOUNDARY_BGR, axis=-1))
    assert np.any(np.all(np.abs(img[:200].astype(int) - A.NORMAL_BGR) < 30, axis=-1))
    failed = A.annotate_frame(gray, R.failed_record(1, "no object: x"))
    assert failed.shape == img.shape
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


# ============================================================ the caption band (issue 13, item 16)
def square_record(lo, hi, frame=0):
    """A record of a 100x100 frame whose contacts sit mid-side on the square [lo, hi]^2 (pixels)."""
    rec = ok_record(frame)
    mid = (lo + hi) / 2
    rec["image_shape"] = [100, 100]
    rec["contacts_px"] = [[mid, lo], [hi, mid], [mid, hi], [lo, mid]]
    rec["normals"] = [[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]  # inward, mm frame (y up)
    return rec


def square_contour(lo, hi):
    return np.array([[lo, lo], [lo, hi], [hi, hi], [hi, lo]])


def is_colour(px, bgr, tol=30):
    return np.all(np.abs(np.asarray(px, int) - np.asarray(bgr, int)) < tol, axis=-1)


def test_annotated_size_is_predictable():
    """Every frame of a run has one size, whatever its record: the frame upscaled, and a
    band of a height fixed by the canvas width under it."""
    gray = np.full((100, 100), 200, np.uint8)
    shape = A.annotated_shape((100, 100))
    assert shape == (400 + A.band_height(400), 400, 3) == (440, 400, 3)
    border = dict(square_record(30, 70), touches_border=True)
    for rec in (None, ok_record(0), square_record(30, 70), border, R.failed_record(3, "no object: x")):
        assert A.annotate_frame(gray, rec).shape == shape
    assert A.annotated_shape((50, 60), scale=4) == (200 + A.band_height(240), 240, 3)
    assert A.annotate_frame(np.zeros((50, 60), np.uint8), ok_record(0), scale=4).shape == A.annotated_shape((50, 60), 4)


def test_caption_is_drawn_once_over_a_box(monkeypatch):
    """Under OpenCV 5 a thick outline pass and a thin fill pass of one text have different
    widths (garbled): every text is drawn once, over a dark box, and the caption's pixels
    are blends of the box and the text colour only."""
    calls = []
    real = cv2.putText

    def spy(img, text, org, font, scale, colour, thickness=1, *a):
        calls.append(text)
        return real(img, text, org, font, scale, colour, thickness, *a)

    monkeypatch.setattr(cv2, "putText", spy)
    img = A.annotate_frame(np.full((100, 100), 200, np.uint8), square_record(30, 70))
    assert calls and len(calls) == len(set(calls)), calls  # no text drawn twice
    caption = img[400:400 + A.band_height(400) // 2].reshape(-1, 3).astype(float)
    box, text = np.asarray(A.BAND_BGR, float), np.asarray(A.TEXT_BGR, float)
    t = np.clip((caption - box) @ (text - box) / ((text - box) @ (text - box)), 0, 1)
    assert np.abs(caption - (box + t[:, None] * (text - box))).max() < 4  # nothing but box and text
    assert (t > 0.9).sum() > 50  # and the text is there
    calls.clear()
    A.annotate_frame(np.full((100, 100), 200, np.uint8), dict(square_record(30, 70), feasible=False))
    assert any(c.endswith("infeasible") for c in calls)  # a grasp that misses a constraint says so


def test_contacts_at_the_top_stay_visible():
    """The caption is in a band of its own: a contact at row 0, where the caption used to
    be drawn, keeps its colour."""
    gray = np.full((100, 100), 200, np.uint8)
    rec = square_record(30, 70)
    rec["contacts_px"] = [[12, 0], [24, 0], [36, 0], [48, 0]]
    img = A.annotate_frame(gray, rec, scale=4).astype(int)
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    for col, row in rec["contacts_px"]:
        cx, cy = (col + 0.5) * 4 - 0.5, (row + 0.5) * 4 - 0.5
        assert is_colour(img[int(cy), int(cx)], A.CONTACT_BGR)
        disc = (yy - cy) ** 2 + (xx - cx) ** 2 <= 3.5 ** 2
        assert is_colour(img[disc], A.CONTACT_BGR).all(), (col, row)


def test_legend_in_the_band():
    """The band's legend shows the boundary, contact and normal colours, and "touches
    border" (in its colour) only when the record says so."""
    gray = np.full((100, 100), 200, np.uint8)
    rec = square_record(30, 70)
    plain = A.annotate_frame(gray, rec)[400:]
    flagged = A.annotate_frame(gray, dict(rec, touches_border=True))[400:]
    for colour in (A.BOUNDARY_BGR, A.CONTACT_BGR, A.NORMAL_BGR):
        assert is_colour(plain, colour, 10).sum() >= 4, colour
    assert is_colour(flagged, A.BORDER_BGR, 10).sum() > 10
    assert not is_colour(plain, A.BORDER_BGR, 10).any()
    # a frame without a record still has the band, with the legend
    assert is_colour(A.annotate_frame(gray)[400:], A.BOUNDARY_BGR, 10).sum() >= 4


def normal_pixels(img, frame_rows):
    """(row, col) canvas pixels of the normals' colour in the frame part of an image."""
    return np.argwhere(is_colour(img[:frame_rows], A.NORMAL_BGR, 30))


def test_arrows_scale_with_the_object():
    """Normal arrows are a fraction of the object's size, not of the frame: a small
    object's stay inside it, a large object's are long enough to see."""
    gray = np.full((100, 100), 200, np.uint8)
    small_lo, small_hi = 45, 54  # 10 px across
    img = A.annotate_frame(gray, square_record(small_lo, small_hi), contour_px=square_contour(small_lo, small_hi),
                           scale=4)
    pix = normal_pixels(img, 400)
    assert len(pix)
    lo, hi = (small_lo + 0.5) * 4 - 0.5, (small_hi + 0.5) * 4 - 0.5
    assert pix.min() >= lo - 2 and pix.max() <= hi + 2  # inside the square (the line's width aside)
    big_lo, big_hi = 10, 89  # 80 px across
    for contour in (square_contour(big_lo, big_hi), None):  # from the boundary, or the contacts' spread
        img = A.annotate_frame(gray, square_record(big_lo, big_hi), contour_px=contour, scale=4)
        pix = normal_pixels(img, 400)
        top = pix[np.abs(pix[:, 1] - ((big_lo + big_hi) / 2 + 0.5) * 4) < 6]  # the top contact's arrow
        reach = (top[:, 0].max() - ((big_lo + 0.5) * 4 - 0.5)) / 4  # frame pixels
        assert reach >= 0.18 * (big_hi - big_lo), reach


# =============================================================== atomic outputs (issue 13, item 16)
def test_png_is_replaced_whole(tmp_path, monkeypatch):
    """A kill between writing a PNG and renaming it leaves the old PNG, never a partial
    one; a finished write leaves the new one, decodable."""
    from jaxgrasp import atomic

    w = A.AnnotatedWriter(tmp_path, video=False)
    old = np.full((16, 16, 3), 10, np.uint8)
    w.write(0, old)
    old_bytes = w.png_path(0).read_bytes()

    def killed(src, dst):
        raise KeyboardInterrupt  # the instant before the rename

    monkeypatch.setattr(atomic, "os", SimpleNamespace(replace=killed, fsync=lambda fd: None))
    with pytest.raises(KeyboardInterrupt):
        w.write(0, np.full((16, 16, 3), 200, np.uint8))
    assert w.png_path(0).read_bytes() == old_bytes
    assert sorted(p.name for p in w.png_dir.iterdir()) == ["00000.png"]  # no partial left
    monkeypatch.undo()
    w.write(0, np.full((16, 16, 3), 200, np.uint8))
    assert (cv2.imread(str(w.png_path(0))) == 200).all()
    w.close()


def test_png_write_error_names_the_path(tmp_path, monkeypatch):
    from jaxgrasp import atomic

    def full(path, data):
        raise OSError(28, "No space left on device")

    w = A.AnnotatedWriter(tmp_path, video=False)
    monkeypatch.setattr(atomic, "write_bytes", full)
    monkeypatch.setattr(A, "write_bytes", full, raising=False)
    with pytest.raises(OSError, match="00003.png") as err:
        w.write(3, np.zeros((8, 8, 3), np.uint8))
    assert err.value.errno == 28


def test_video_has_its_final_name_only_when_closed(tmp_path):
    """The video is written under a temporary name and renamed in close(): a run killed
    before close leaves no annotated.mp4 (or the old one), a closed one a readable video."""
    w = A.AnnotatedWriter(tmp_path, fps=10, pngs=False)
    for i in range(4):
        w.write(i, np.full((32, 48, 3), 30 * i, np.uint8))
    assert not (tmp_path / "annotated.mp4").exists() and not (tmp_path / "annotated.avi").exists()
    assert [p.name for p in tmp_path.iterdir()] == [".annotated.mp4.part.mp4"]
    info = w.close()
    final = tmp_path / Path(info["video"]).name
    assert final.name in ("annotated.mp4", "annotated.avi") and str(final) == info["video"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [final.name]
    assert count_frames(final) == 4
    # a second run not closed leaves the first run's video as it was
    before = final.read_bytes()
    w2 = A.AnnotatedWriter(tmp_path, fps=10, pngs=False)
    w2.write(0, np.zeros((32, 48, 3), np.uint8))
    assert final.read_bytes() == before
    w2.close()
    assert count_frames(final) == 1
