"""Tests of jaxgrasp.results: records, JSONL/CSV writers, summary."""
from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from jaxgrasp import results as R


def fake_grasp(**kw):
    g = dict(indices=[0, 5, 9, 14], points=[[10.0, 40.0], [30.0, 40.0], [30.0, 10.0], [10.0, 10.0]],
             normals=[[0.0, -1.0], [-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], objective=6500.5, value=6500.5,
             violations=0, epsilon=0.125, form_closure=True, accessibility_closure=False,
             generations=321, stop_reason=1)
    g.update(kw)
    return SimpleNamespace(**g)


def ok_record(frame=0, **kw):
    return R.grasp_record(frame, fake_grasp(), image_shape=(50, 60), mm_per_px=0.5, seconds=0.01,
                          seconds_vision=0.002, seconds_ga=0.008, points=120, warm=frame > 0,
                          travel_mm=1.5 if frame else None, **kw)


def test_record_keys_and_pixels():
    r = ok_record(3)
    assert tuple(r)[: len(R.RECORD_KEYS)] == R.RECORD_KEYS
    assert set(R.EXTRA_KEYS) <= set(r)
    # x = column = x_mm / s, y = row = (H - 1) - y_mm / s
    assert r["contacts_px"][0] == [20.0, 49.0 - 80.0]
    assert r["contacts_mm"][0] == [10.0, 40.0]
    assert r["stop_reason"] == "stall" and r["form_closure"] is True and r["generations"] == 321
    f = R.failed_record(4, "no object: nothing left", image_shape=(50, 60))
    assert tuple(f)[: len(R.RECORD_KEYS)] == R.RECORD_KEYS
    assert f["status"] == "failed" and f["contacts_px"] is None and f["objective"] is None
    with pytest.raises(ValueError):
        R.failed_record(0, "")


def test_jsonl_round_trip_and_flush_per_record(tmp_path):
    path = tmp_path / "g.jsonl"
    recs = [ok_record(0), R.failed_record(1, "no object: x"), ok_record(2)]
    w = R.JsonlWriter(path)
    for i, rec in enumerate(recs):
        w.write(rec)
        # flushed at once: another reader sees every finished line while the writer is open
        assert len(path.read_text().splitlines()) == i + 1
    w.close()
    back = R.read_jsonl(path)
    assert back == json.loads(json.dumps(recs))
    assert R.finished_frames(path) == {0, 1, 2}
    assert R.finished_frames(tmp_path / "absent.jsonl") == set()


def test_jsonl_truncated_line_is_skipped_and_repaired(tmp_path):
    path = tmp_path / "g.jsonl"
    with R.JsonlWriter(path) as w:
        w.write(ok_record(0))
    with open(path, "a") as fh:
        fh.write('{"frame": 1, "status": "o')  # a run killed mid-line
    with pytest.warns(R.ResultsWarning):
        assert R.finished_frames(path) == {0}
    with pytest.warns(R.ResultsWarning, match="truncated"):
        w = R.JsonlWriter(path, append=True)
    w.write(ok_record(1))
    w.close()
    assert [r["frame"] for r in R.read_jsonl(path)] == [0, 1]
    # a fresh (non-append) writer starts over
    R.JsonlWriter(path).close()
    assert R.read_jsonl(path) == []


def test_csv_columns(tmp_path):
    recs = [ok_record(0), R.failed_record(1, "boundary too small: 4 contour pixels")]
    n = R.write_csv(iter(recs), tmp_path / "g.csv")
    assert n == 2
    with open(tmp_path / "g.csv") as fh:
        header = fh.readline().strip().split(",")
    assert tuple(header) == R.CSV_COLUMNS
    rows = R.read_csv(tmp_path / "g.csv")
    assert rows[0]["x1"] == "20.0" and rows[0]["y1"] == "-31.0" and rows[0]["x1_mm"] == "10.0"
    assert rows[0]["nx2"] == "-1.0" and rows[0]["form_closure"] == "True"
    assert rows[1]["status"] == "failed" and rows[1]["x1"] == "" and rows[1]["reason"].startswith("boundary")


def test_summary_counts():
    recs = [ok_record(0), ok_record(1, touches_border=True), R.failed_record(2, "no object: a"),
            R.failed_record(3, "no object: b"), R.failed_record(4, "unreadable image: c")]
    s = R.summarize(recs, name="x")
    assert s["name"] == "x" and (s["frames"], s["ok"], s["failed"]) == (5, 2, 3)
    assert s["touches_border"] == 1 and s["border_frames"] == [1]
    assert s["failure_kinds"] == {"no object": 2, "unreadable image": 1}
    assert s["accessibility_disagrees"] == 2 and s["form_closure"] == 2
    assert s["objective"]["mean"] == pytest.approx(6500.5) and s["travel_mm"]["mean"] == 1.5
    assert s["failures_listed"] == "all"
    json.dumps(s)


def test_write_summary_is_json_safe(tmp_path):
    p = R.write_summary({"a": float("nan"), "b": np.int64(3), "c": np.array([1.5]), "d": tmp_path}, tmp_path / "s.json")
    assert json.loads(p.read_text()) == {"a": None, "b": 3, "c": [1.5], "d": str(tmp_path)}


def test_results_imports_neither_jax_nor_opencv():
    code = ("import sys, jaxgrasp.results; "
            "assert 'jax' not in sys.modules and 'cv2' not in sys.modules, sorted(sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


def test_failure_kind():
    assert R.failure_kind("no object: nothing left") == "no object"
    assert R.failure_kind("failed") == "failed"
