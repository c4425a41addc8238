"""Tests of the real-data readers (jaxgrasp.datasets).

The tests marked by ``needs(...)`` read /work/shared/data (or ``$JAXGRASP_DATA``) and skip,
saying what is missing, when it is absent (a user's machine will not have it; CI does).
"""
from __future__ import annotations

import numpy as np
import pytest

from jaxgrasp import datasets as D
from jaxgrasp import vision as V

from helpers import needs  # noqa: E402 (tests/helpers.py)

DATA = D.default_data_dir()


def _closed_8_connected(px):
    steps = np.abs(np.diff(np.vstack([px, px[:1]]), axis=0)).max(axis=1)
    return bool(np.all(steps == 1))


# ============================================================= no data needed
def test_default_data_dir_honours_env(tmp_path, monkeypatch):
    monkeypatch.setenv(D.DATA_ENV, str(tmp_path))
    assert D.default_data_dir() == tmp_path
    with pytest.raises(D.DataNotFoundError, match=D.DATA_ENV):
        D.data_path("mpeg7")
    (tmp_path / "mpeg7").mkdir()
    assert D.data_path("mpeg7") == tmp_path / "mpeg7"
    monkeypatch.delenv(D.DATA_ENV)
    assert D.default_data_dir().parts[-2:] == ("shared", "data")


def test_wkt_reader_drops_sentinel(tmp_path):
    ring = "10 5,11 5,12 6,12 7,11 8,10 8,9 7,9 6,10 5"
    path = tmp_path / "cell.wkt"
    path.write_text(f"0; POLYGON(({ring}))\r\n1; POLYGON(({ring}))\r\n\r\n1000; POLYGON(({ring}))\r\n")
    track = D.read_ctc_track(path)
    assert [f.t for f in track] == [0, 1]
    assert track[0].contour_px.dtype == np.int32 and len(track[0].contour_px) == 8  # closing vertex dropped
    assert [f.t for f in D.read_ctc_track(path, drop_sentinel=False)] == [0, 1, 1000]
    (fb, _) = D.ctc_boundaries(track, image_shape=(20, 30), min_points=4, window=1)
    assert fb.ok and fb.index == 0
    np.testing.assert_allclose(fb.boundary.valid_points(), V.pixels_to_mm(fb.contour_px, 20))


def test_wkt_reader_errors(tmp_path):
    bad = tmp_path / "bad.wkt"
    bad.write_text("0; POLYGON((1 2, 3 4, 5 6, 1 2))\n1; LINESTRING(1 2, 3 4)\n")
    with pytest.raises(ValueError, match=r"bad.wkt:2"):
        D.read_ctc_track(bad)
    with pytest.raises(D.DataNotFoundError, match="nope.wkt"):
        D.read_ctc_track(tmp_path / "nope.wkt")


# ================================================================ shared data
def test_ctc_cell3_sentinel_dropped_and_frames_complete():
    path = needs("ctc-u373", "wkt", "02_ST", "SEG", "cell3.wkt")
    track = D.read_ctc_track(path)
    assert [f.t for f in track] == list(range(115))
    raw = D.read_ctc_track(path, drop_sentinel=False)
    assert raw[-1].t == D.CTC_SENTINEL_T
    np.testing.assert_array_equal(raw[-1].contour_px, raw[0].contour_px)  # the sentinel repeats frame 0
    assert all(_closed_8_connected(f.contour_px) for f in track)


def test_ctc_boundaries_y_flip():
    track = D.read_ctc_track(needs("ctc-u373", "wkt", "02_ST", "SEG", "cell3.wkt"))
    res = D.ctc_boundaries(track[:10], mm_per_px=0.5)
    assert all(r.ok for r in res) and [r.index for r in res] == list(range(10))
    px = res[0].contour_px
    k = int(np.argmin(px[:, 1]))  # the top-most pixel (smallest row) is the highest point in mm
    pts = res[0].boundary.valid_points()
    np.testing.assert_allclose(pts[k], [px[k, 0] * 0.5, (520 - 1 - px[k, 1]) * 0.5])
    assert np.isclose(pts[:, 1].max(), (519 - px[:, 1].min()) * 0.5)


def test_ctc_wkt_matches_derived_masks():
    """The derived crop masks (offset x0=119, y0=121) trace to the WKT contours exactly."""
    track = D.read_ctc_track(needs("ctc-u373", "wkt", "02_ST", "SEG", "cell3.wkt"))
    masks = D.read_mask_folder(needs("ctc-u373", "masks_02_ST_cell3_crop128"), object="dark")
    for t in (0, 57, 114):
        c = V.extract_boundary(masks[t]).pixels
        want = {tuple(p) for p in (track[t].contour_px - [119, 121]).tolist()}
        assert {tuple(p) for p in c.tolist()} == want


@pytest.mark.slow  # every frame of the sequence through the sub-pixel model
def test_ctc_derived_masks_folder():
    folder = needs("ctc-u373", "masks_02_ST_cell3_crop128")
    frames = V.load_frames(folder)
    assert frames.shape == (115, 128, 128) and set(np.unique(frames)) <= {0, 255}
    res = D.mask_boundaries(folder, object="dark")
    assert len(res) == 115 and all(r.ok for r in res)
    assert not any(r.touches_border for r in res)
    # the same folder through the camera pipeline with its defaults (Otsu, dark object)
    cam = V.boundaries_from_frames(folder, open_px=0, close_px=0)
    assert all(r.ok for r in cam)
    np.testing.assert_array_equal(cam[40].contour_px, res[40].contour_px)


@pytest.mark.slow  # every frame of the sequence through the sub-pixel model
def test_davis_blackswan_masks():
    folder = needs("davis2016", "blackswan", "Annotations")
    masks = D.read_mask_folder(folder, object="light")
    assert masks.shape == (50, 480, 854) and masks.dtype == bool
    assert 0.01 < masks.mean() < 0.5
    res = D.mask_boundaries(folder, object="light", resample_mm=2.0)
    assert len(res) == 50 and all(r.ok for r in res)
    # rendered as a dark object on light (the paper's scene) it segments the same
    frames = D.masks_to_frames(masks[:3])
    again = V.boundaries_from_frames(frames, open_px=0, close_px=0)
    np.testing.assert_array_equal(again[0].contour_px, res[0].contour_px)


def test_mpeg7_silhouettes():
    needs("mpeg7")
    paths = D.mpeg7_paths(["apple", "bone"])[:3] + D.mpeg7_paths("device0")[:2]
    assert [p.name for p in paths[:3]] == ["apple-1.gif", "apple-2.gif", "apple-3.gif"]
    for p in paths:
        m = D.read_silhouette(p)
        assert m.ndim == 2 and 0 < m.mean() < 1
    # the same files through the generic loader: one GIF (read as a video), a glob of GIFs
    import cv2
    np.testing.assert_array_equal(V.load_frames(paths[0])[0],
                                  cv2.imread(str(paths[0]), cv2.IMREAD_GRAYSCALE))
    apples = V.load_frames(str(DATA / "mpeg7" / "apple-*.gif"), allow_mixed_sizes=True)
    assert len(apples) == 20
    with pytest.raises(V.VisionError, match="different sizes"):
        V.load_frames([paths[0], paths[-1]])  # apple 256x256, device0 512x512
    res = D.silhouette_boundaries(paths, resample_mm=2.0)
    assert all(r.ok for r in res), [r.reason for r in res]
    with pytest.raises(D.DataNotFoundError, match="unicorn"):
        D.mpeg7_paths("unicorn")
