"""Tests of the OpenCV front end (jaxgrasp.vision) on synthetic frames made here."""
from __future__ import annotations

import dataclasses
import inspect
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from jaxgrasp import vision as V
from jaxgrasp.boundary import Boundary
from jaxgrasp.vision import VisionError, VisionWarning

H, W = 100, 100


# ---------------------------------------------------------------- synthetic scenes
def disk_mask(shape=(H, W), center=(50, 45), radius=25):
    m = np.zeros(shape, np.uint8)
    cv2.circle(m, center, radius, 1, -1)
    return m.astype(bool)


def render(mask, *, fg=40, bg=200, noise=6.0, blur=True, seed=0):
    """A grey frame: ``fg`` object on ``bg`` background, Gaussian blur and noise."""
    rng = np.random.default_rng(seed)
    img = np.where(mask, fg, bg).astype(np.float32)
    if blur:
        img = cv2.GaussianBlur(img, (5, 5), 1.0)
    img += rng.normal(0.0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def polygon_mask(shape=(H, W)):
    m = np.zeros(shape, np.uint8)
    pts = np.array([[20, 20], [80, 25], [70, 60], [85, 85], [30, 75], [40, 50]], np.int32)
    cv2.fillPoly(m, [pts], 1)
    return m.astype(bool)


def iou(a, b):
    return np.logical_and(a, b).sum() / np.logical_or(a, b).sum()


def write_video(path, frames, fourcc):
    h, w = frames[0].shape
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 10, (w, h), isColor=False)
    if not vw.isOpened():
        pytest.skip(f"OpenCV cannot write {fourcc} to {path.suffix} on this machine")
    for f in frames:
        vw.write(f)
    vw.release()


def moving_disk_frames(n=6):
    return [render(disk_mask(center=(35 + 5 * i, 50), radius=20), seed=i) for i in range(n)]


# ======================================================================== sources
def test_array_sources_give_uint8_2d_frames():
    gray = np.stack(moving_disk_frames(3))
    colour = np.repeat(gray[..., None], 3, axis=-1)
    for src in (gray, colour, list(gray), list(colour), gray[0]):
        frames = V.load_frames(src)
        assert frames.dtype == np.uint8 and frames.ndim == 3 and frames.shape[1:] == (H, W)
    np.testing.assert_array_equal(V.load_frames(colour), gray)
    assert V.load_frames(gray[0]).shape == (1, H, W)


def test_to_gray_dtypes_and_errors():
    assert V.to_gray(np.array([[True, False]])).tolist() == [[255, 0]]
    assert V.to_gray(np.array([[0, 65535]], np.uint16)).tolist() == [[0, 255]]
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 0] = 255  # pure red in RGB order = pure blue in BGR order
    assert V.to_gray(rgb, channel_order="rgb")[0, 0] != V.to_gray(rgb)[0, 0]
    with pytest.raises(VisionError, match="shape"):
        V.to_gray(np.zeros((4, 4, 2)))
    with pytest.raises(VisionError, match=r"\[0, 255\]"):
        V.to_gray(np.array([[-1, 3]]))
    with pytest.raises(VisionError, match="NaN"):
        V.to_gray(np.array([[np.nan, 0.0]]))


@pytest.mark.parametrize("name,fourcc", [("clip.mp4", "mp4v"), ("clip.avi", "MJPG")])
def test_video_roundtrip(tmp_path, name, fourcc):
    frames = moving_disk_frames(6)
    path = tmp_path / name
    write_video(path, frames, fourcc)
    back = V.load_frames(path)
    assert back.shape == (6, H, W) and back.dtype == np.uint8
    # lossy codecs: the object must still be where it was drawn
    for i, f in enumerate(back):
        m = V.segment(f)
        assert iou(m, disk_mask(center=(35 + 5 * i, 50), radius=20)) > 0.9
    res = V.boundaries_from_frames(path)
    assert [r.status for r in res] == ["ok"] * 6


def test_video_streams_in_chunks(tmp_path):
    frames = moving_disk_frames(7)
    path = tmp_path / "clip.avi"
    write_video(path, frames, "MJPG")
    chunks = list(V.load_frames(path, chunk_size=3))
    assert [c.shape[0] for c in chunks] == [3, 3, 1]
    np.testing.assert_array_equal(np.concatenate(chunks), V.load_frames(path))
    it = V.iter_frames(path)
    assert not isinstance(it, (list, tuple, np.ndarray))
    assert next(it).shape == (H, W)


def test_iter_frames_is_lazy():
    pulled = []

    def gen():
        for i in range(100):
            pulled.append(i)
            yield np.full((8, 8), i, np.uint8)

    it = V.iter_frames(gen())
    next(it)
    next(it)
    assert len(pulled) == 2


def test_folder_sorted_by_name_and_non_images_skipped(tmp_path):
    for k in (2, 10, 1):
        cv2.imwrite(str(tmp_path / f"t{k}.png"), np.full((12, 9), k, np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    (tmp_path / "sub").mkdir()
    with pytest.warns(VisionWarning, match="notes.txt"):
        frames = V.load_frames(tmp_path)
    assert [int(f[0, 0]) for f in frames] == [1, 2, 10]
    # a glob pattern gives the same
    assert [int(f[0, 0]) for f in V.load_frames(str(tmp_path / "t*.png"))] == [1, 2, 10]


def test_list_of_paths_mixes_images_and_videos(tmp_path):
    frames = moving_disk_frames(3)
    write_video(tmp_path / "a.avi", frames, "MJPG")
    cv2.imwrite(str(tmp_path / "b.png"), frames[0])
    out = V.load_frames([tmp_path / "a.avi", str(tmp_path / "b.png")])
    assert out.shape == (4, H, W)
    np.testing.assert_array_equal(out[3], frames[0])


# ===================================================================== bad inputs
def test_missing_path(tmp_path):
    missing = tmp_path / "nope.mp4"
    with pytest.raises(VisionError, match="nope.mp4"):
        V.iter_frames(missing)  # raised at the call, not at the first frame
    with pytest.raises(VisionError, match="no files match"):
        V.iter_frames(str(tmp_path / "*.png"))
    with pytest.raises(VisionError, match="nope.mp4"):
        V.load_frames([missing])


def test_corrupt_video(tmp_path):
    bad = tmp_path / "random.mp4"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(VisionError, match="random.mp4"):
        V.load_frames(bad)
    with pytest.raises(VisionError, match="random.mp4"):
        V.boundaries_from_frames(bad)


def test_corrupt_image_in_folder(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((5, 5), np.uint8))
    (tmp_path / "b.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(VisionError, match="b.png"):
        V.load_frames(tmp_path)


def test_zero_frames(tmp_path):
    with pytest.raises(VisionError, match="no image files"):
        V.load_frames(tmp_path)  # an empty folder
    (tmp_path / "readme.md").write_text("x")
    with pytest.warns(VisionWarning), pytest.raises(VisionError, match=str(tmp_path.name)):
        V.load_frames(tmp_path)
    with pytest.raises(VisionError, match="no frames"):
        V.load_frames([])
    with pytest.raises(VisionError, match="no frames"):
        V.load_frames(np.zeros((0, 4, 4), np.uint8))
    with pytest.raises(VisionError, match="no frames"):
        V.load_frames(iter([]))


def test_frames_of_different_sizes(tmp_path):
    cv2.imwrite(str(tmp_path / "f0.png"), np.zeros((10, 10), np.uint8))
    cv2.imwrite(str(tmp_path / "f1.png"), np.zeros((12, 10), np.uint8))
    with pytest.raises(VisionError, match="different sizes.*f1.png"):
        V.load_frames(tmp_path)
    mixed = V.load_frames(tmp_path, allow_mixed_sizes=True)
    assert [f.shape for f in mixed] == [(10, 10), (12, 10)]
    # boundaries_from_frames takes each frame on its own, with its own height
    frames = [render(disk_mask((60, 80), (40, 30), 15)), render(disk_mask((100, 90), (40, 50), 20))]
    res = V.boundaries_from_frames(frames)
    assert [r.status for r in res] == ["ok", "ok"]
    assert [r.image_shape for r in res] == [(60, 80), (100, 90)]


# =================================================================== segmentation
def test_segment_dark_light_auto():
    truth = polygon_mask()
    dark_obj = render(truth, fg=40, bg=200)
    light_obj = render(truth, fg=210, bg=30)
    assert iou(V.segment(dark_obj), truth) > 0.95
    assert iou(V.segment(light_obj, object="light"), truth) > 0.95
    assert iou(V.segment(dark_obj, object="auto"), truth) > 0.95
    assert iou(V.segment(light_obj, object="auto"), truth) > 0.95
    _, info = V.segment(light_obj, object="auto", return_info=True)
    assert info.object == "light"
    # the wrong polarity takes the background: it fills the frame, so no object
    mask, info = V.segment(light_obj, object="dark", return_info=True)
    assert not mask.any() and "whole frame" in info.reason


@pytest.mark.parametrize("kw", [dict(method="fixed", threshold=120), dict(method="adaptive"),
                                dict(method="otsu", blur_px=2)])
def test_segment_methods(kw):
    truth = disk_mask()
    assert iou(V.segment(render(truth), **kw), truth) > 0.93


def test_segment_bad_arguments():
    f = render(disk_mask())
    with pytest.raises(ValueError, match="threshold"):
        V.segment(f, method="fixed")
    with pytest.raises(ValueError, match="method"):
        V.segment(f, method="canny")
    with pytest.raises(ValueError, match="object"):
        V.segment(f, object="grey")


def test_fill_holes():
    ring = disk_mask(radius=30) & ~disk_mask(radius=12)
    f = render(ring)
    assert V.segment(f)[45, 50]
    assert not V.segment(f, fill_holes=False)[45, 50]


def test_largest_component_with_warning():
    big = disk_mask(center=(30, 50), radius=18)
    small = disk_mask(center=(80, 50), radius=10)
    with pytest.warns(VisionWarning, match="2 significant"):
        m = V.segment(render(big | small))
    assert iou(m, big) > 0.95 and not m[50, 80]
    # a small speck (< 10 % of the largest) is dropped silently
    speck = disk_mask(center=(85, 85), radius=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = V.segment(render(big | speck))
    assert not m[85, 85]


def test_opening_removes_specks():
    truth = disk_mask()
    f = render(truth, noise=0)
    f[5, 5] = f[90, 10] = 0  # isolated dark pixels
    _, info = V.segment(f, return_info=True, significant=1e-4)
    assert info.areas == (int(V.segment(f).sum()),)  # only one component survives the opening
    with pytest.warns(VisionWarning, match="3 significant"):
        _, info = V.segment(f, open_px=0, return_info=True, significant=1e-4)
    assert len(info.areas) == 3


# ======================================================================= contours
def _is_closed_8_connected(px):
    steps = np.abs(np.diff(np.vstack([px, px[:1]]), axis=0)).max(axis=1)
    return bool(np.all(steps == 1))


def _shoelace(p):
    x, y = p[:, 0].astype(float), p[:, 1].astype(float)
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


@pytest.mark.parametrize("mask", [disk_mask(), polygon_mask()], ids=["disk", "polygon"])
def test_contour_ordered_closed_ccw(mask):
    c = V.extract_boundary(mask)
    px = c.pixels
    assert px.dtype == np.int32 and px.shape[1] == 2
    assert _is_closed_8_connected(px)
    assert len(np.unique(px, axis=0)) == len(px)  # no pixel twice (a blob without spurs)
    assert mask[px[:, 1], px[:, 0]].all()  # (column, row) on the object
    # every object pixel with a 4-neighbour outside is on the contour
    pad = np.pad(mask, 1)
    inner = pad[1:-1, 1:-1] & pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    edge = {(int(cc), int(r)) for r, cc in zip(*np.nonzero(mask & ~inner))}
    assert edge <= {tuple(p) for p in px.tolist()}
    assert _shoelace(px) < 0  # counter-clockwise on screen (rows grow down)
    assert _shoelace(V.pixels_to_mm(px, mask.shape[0])) > 0  # CCW in mm (y up)
    assert not c.touches_border


def test_extract_boundary_empty_mask():
    with pytest.raises(VisionError, match="empty"):
        V.extract_boundary(np.zeros((5, 5), bool))


# ========================================================================== units
def test_y_flip_known_pixel():
    s = 0.25
    # the top-left pixel is the highest point; the bottom-left is the origin
    np.testing.assert_allclose(V.pixels_to_mm([[0, 0], [0, 99], [7, 3]], 100, s),
                               [[0, 99 * s], [0, 0], [7 * s, 96 * s]])
    px = np.array([[7, 3], [0, 99]])
    np.testing.assert_array_equal(V.mm_to_pixels(V.pixels_to_mm(px, 100, s), 100, s, round=True), px)
    np.testing.assert_allclose(V.pixels_to_mm([[2, 1]], 10, (0.5, 2.0)), [[1.0, 16.0]])
    with pytest.raises(ValueError):
        V.pixels_to_mm([[0, 0]], 10, 0.0)


def test_boundary_y_flip_from_frame():
    m = np.zeros((H, W), bool)
    m[10:30, 60:90] = True  # rows 10..29, columns 60..89
    (r,) = V.boundaries_from_frames(render(m, noise=0, blur=False), mm_per_px=0.5, open_px=0, model="pixels")
    pts = r.boundary.valid_points()
    np.testing.assert_allclose(pts.min(0), [60 * 0.5, (H - 1 - 29) * 0.5])
    np.testing.assert_allclose(pts.max(0), [89 * 0.5, (H - 1 - 10) * 0.5])
    # the boundary keeps the contour's order: point i is contour pixel i
    np.testing.assert_allclose(pts, V.pixels_to_mm(r.contour_px, H, 0.5))
    np.testing.assert_array_equal(r.to_pixels(pts, round=True), r.contour_px)


def test_resample_even_spacing():
    c = V.extract_boundary(disk_mask()).pixels
    pts = V.pixels_to_mm(c, H)
    out = V.resample(pts, 2.0)
    seg = np.linalg.norm(np.diff(np.vstack([out, out[:1]]), axis=0), axis=1)
    assert seg.std() / seg.mean() < 0.15
    assert abs(seg.mean() - 2.0) < 0.2
    np.testing.assert_array_equal(out[0], pts[0])
    (r,) = V.boundaries_from_frames(render(disk_mask()), resample_mm=2.0, model="pixels")
    expect = len(V.resample(V.pixels_to_mm(r.contour_px, H), 2.0))
    assert r.ok and int(r.boundary.count) == expect
    assert abs(float(r.boundary.perimeter) / expect - 2.0) < 0.1
    # the sub-pixel model samples its curve at the spacing asked (a disc has no corner)
    (r,) = V.boundaries_from_frames(render(disk_mask()), resample_mm=2.0)
    seg = np.linalg.norm(np.diff(r.boundary.valid_points(), axis=0), axis=1)
    assert r.ok and abs(seg.mean() - 2.0) < 0.1 and seg.std() < 0.05


# ============================================================ boundaries_from_frames
def test_frame_results_ok_failed_flagged():
    ok = render(disk_mask())
    empty = render(np.zeros((H, W), bool), noise=8.0)
    border = render(disk_mask(center=(5, 50), radius=25))
    tiny = render(disk_mask(radius=1), noise=0, blur=False)
    res = V.boundaries_from_frames([ok, empty, border, tiny], open_px=0)
    assert [r.index for r in res] == [0, 1, 2, 3]
    assert [r.status for r in res] == ["ok", "failed", "ok", "failed"]
    assert isinstance(res[0].boundary, Boundary) and not res[0].touches_border
    assert res[1].reason.startswith("no object") and res[1].boundary is None
    assert res[1].contour_px.shape == (0, 2)
    assert res[2].touches_border and res[2].reason == ""
    assert "too small" in res[3].reason and res[3].boundary is None


def test_boundaries_min_points_and_max_bucket():
    f = render(disk_mask(radius=25))
    (r,) = V.boundaries_from_frames(f, min_points=1000)
    assert not r.ok and "min_points 1000" in r.reason
    (r,) = V.boundaries_from_frames(f, max_bucket=64)
    assert not r.ok and "invalid boundary" in r.reason
    with pytest.raises(TypeError, match="unknown"):
        V.boundaries_from_frames(f, thresh=3)


def test_several_objects_warn_once():
    two = render(disk_mask(center=(30, 50), radius=18) | disk_mask(center=(80, 50), radius=12))
    with pytest.warns(VisionWarning) as rec:
        res = V.boundaries_from_frames([two, two, render(disk_mask())])
    assert len([w for w in rec if issubclass(w.category, VisionWarning)]) == 1
    assert "frames 0, 1" in str(rec[0].message)
    assert res[0].notes and not res[2].notes


def test_iter_boundaries_streams():
    seen = []

    def gen():
        for i in range(50):
            seen.append(i)
            yield render(disk_mask(radius=15 + i % 5), seed=i)

    it = V.iter_boundaries(gen())
    first = next(it)
    assert first.ok and len(seen) == 1


def test_batch_boundaries():
    frames = [render(disk_mask(radius=10 + 3 * i), seed=i) for i in range(5)]
    frames[2] = render(np.zeros((H, W), bool))
    with warnings.catch_warnings():
        warnings.simplefilter("error", VisionWarning)  # an empty frame's noise is not "several objects"
        res = V.boundaries_from_frames(frames)
    batches = list(V.batch_boundaries(res, chunk_size=3))
    assert [b.indices.tolist() for b in batches] == [[0, 1, 3], [4, -1, -1]]
    assert [b.valid.tolist() for b in batches] == [[True] * 3, [True, False, False]]
    buckets = {b.boundaries.points.shape for b in batches}
    assert len(buckets) == 1  # one shape: one compilation
    np.testing.assert_array_equal(batches[1].boundaries.count[1:], batches[1].boundaries.count[0])
    assert list(V.batch_boundaries([res[2]])) == []


# ================================================== discovery: one for sources and recordings
def test_natural_key_orders_numbers_as_numbers():
    names = ["t10.png", "t2.png", "T1.png", "t2b.png", "a.png"]
    assert sorted(names, key=V.natural_key) == ["a.png", "T1.png", "t2.png", "t2b.png", "t10.png"]
    assert V.natural_key("x/t2.png") == V.natural_key(Path("y") / "t2.png")


def test_frame_files_split_and_sorted(tmp_path):
    for name in ("t10.png", "t2.gif", "notes.txt", ".t0.png", ".DS_Store"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "sub").mkdir()
    found = V.frame_files(tmp_path.iterdir())
    assert [p.name for p in found.files] == ["t2.gif", "t10.png"]
    assert [p.name for p in found.skipped] == ["notes.txt"]  # hidden files and folders: neither


def test_library_and_recordings_discover_the_same_frames(tmp_path):
    for k in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"t{k}.png"), np.full((6, 5), k, np.uint8))
    cv2.imwrite(str(tmp_path / ".t0.png"), np.zeros((6, 5), np.uint8))  # hidden: not a frame
    (tmp_path / "notes.txt").write_text("x")
    with pytest.warns(VisionWarning, match="skipped 1 non-image file.*notes.txt"):
        frames = V.load_frames(tmp_path)
    with pytest.warns(VisionWarning, match="skipped 1 non-image file.*notes.txt"):
        (rec,) = V.resolve_inputs([str(tmp_path)])
    assert rec.kind == "folder" and rec.n_frames == 3
    read = list(V.iter_recording(rec))
    assert [f.source for f in read] == ["t1.png", "t2.png", "t10.png"]
    np.testing.assert_array_equal(np.stack([f.gray for f in read]), frames)
    # a glob: the same files both ways
    pattern = str(tmp_path / "t*.png")
    (globbed,) = V.resolve_inputs([pattern])
    assert globbed.kind == "glob" and globbed.files == rec.files
    np.testing.assert_array_equal(V.load_frames(pattern), frames)


def test_resolve_inputs_recordings_and_names(tmp_path):
    root = tmp_path / "recs"
    for sub in ("b", "a"):
        (root / sub).mkdir(parents=True)
        cv2.imwrite(str(root / sub / "f1.png"), np.zeros((6, 5), np.uint8))
    (root / "empty").mkdir()
    write_video(root / "c.avi", moving_disk_frames(2), "MJPG")
    (root / "readme.md").write_text("x")
    with pytest.warns(VisionWarning, match="2 entries .* not recordings: empty/, readme.md"):
        recs = V.resolve_inputs([str(root), str(root / "a")])
    assert [(r.name, r.kind) for r in recs] == [("a", "folder"), ("b", "folder"), ("c", "video"), ("a-2", "folder")]
    assert recs[2].n_frames in (2, None) and recs[2].files is None
    assert [f.number for f in V.iter_recording(recs[2])] == [0, 1]


def test_resolve_inputs_errors_are_vision_errors(tmp_path):
    assert issubclass(VisionError, ValueError)
    with pytest.raises(VisionError, match="no such file or folder"):
        V.resolve_inputs([str(tmp_path / "nope.mp4")])
    with pytest.raises(VisionError, match="no image files match"):
        V.resolve_inputs([str(tmp_path / "*.png")])
    (tmp_path / "empty.mp4").write_bytes(b"")
    with pytest.raises(VisionError, match="empty file"):
        V.resolve_inputs([str(tmp_path / "empty.mp4")])
    (tmp_path / "bad.png").write_bytes(b"garbage")
    with pytest.raises(VisionError, match="unreadable image file .*bad.png"):
        V.resolve_inputs([str(tmp_path / "bad.png")])
    (tmp_path / "none").mkdir()
    with pytest.raises(VisionError, match="no frames: folder .*none holds no image files"):
        V.resolve_inputs([str(tmp_path / "none")])


def test_read_image_names_the_file(tmp_path):
    bad = tmp_path / "b.png"
    bad.write_bytes(b"garbage")
    with pytest.raises(VisionError, match=r"cannot decode image file b\.png"):
        V.read_image(bad, where="b.png")
    with pytest.raises(VisionError, match="cannot read image file"):
        V.read_image(tmp_path / "missing.png")


# ========================================================================= segmentation
def test_segment_defaults_are_segment_params_defaults():
    sig = inspect.signature(V.segment).parameters
    params = V.SegmentParams()
    for name in (f.name for f in dataclasses.fields(params)):
        assert sig[name].default == getattr(params, name), name
    with pytest.raises(TypeError, match="unknown"):
        V.SegmentParams.from_kwargs({"thresh": 3})
    with pytest.raises(ValueError, match="threshold"):
        V.SegmentParams(method="fixed")


def test_frame_boundary_is_one_step_of_iter_boundaries():
    frames = [render(disk_mask(radius=10 + 3 * i), seed=i) for i in range(3)]
    streamed = list(V.iter_boundaries(frames, mm_per_px=0.5))
    for i, f in enumerate(frames):
        one = V.frame_boundary(f, index=i, mm_per_px=0.5)
        assert one.index == streamed[i].index and one.status == streamed[i].status
        np.testing.assert_array_equal(one.contour_px, streamed[i].contour_px)
        np.testing.assert_array_equal(one.boundary.points, streamed[i].boundary.points)
