"""Helpers shared by the end-to-end tests of the pipeline and the CLI."""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import cv2

from jaxgrasp import datasets as D
from jaxgrasp import results as R

#: A small GA for runs that only need a grasp a frame (no robust margin: a GA this short
#: may find none on a 64x64 frame): its [track] table sets the warm frames.
TINY_TOML = ('[ga]\nstall_generations = 50\nmax_generations = 200\npolish = "none"\n'
             "normal_tolerance_deg = 0.0\nslide_tolerance_mm = 0.0\n"
             "[track]\nwarm_stall_generations = 20\n")


#: A tiny sweep: 2 configurations x 6 small shapes x 2 seeds = 24 rows, short GA runs.
TINY_SWEEP = """
[sweep]
base = "paper"
seeds = 2
gap = false
[ga]
max_generations = 60
stall_generations = 20
[grid]
crossover_rate = [0.8, 1.0]
[[shapes]]
source = "synthetic"
count = 6
spacing_mm = 4.0
"""


def image_folder(path: Path, imgs, start: int = 0) -> Path:
    """Write frames as ``tNNN.png`` into ``path`` (created); returns ``path``."""
    path.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(imgs):
        cv2.imwrite(str(path / f"t{start + i:03d}.png"), f)
    return path


def recording_dir(out: Path) -> Path:
    """The output folder of the one recording a run into ``out`` tracked (``out/<name>/``),
    or ``out`` itself when it is a recording's folder."""
    if (out / "input.json").exists():
        return out
    found = [p for p in out.iterdir() if (p / "input.json").exists()]
    assert len(found) == 1, f"{out} holds {len(found)} recordings' folders, not one"
    return found[0]


def records(out: Path) -> list[dict]:
    """The records of a run's ``grasps.jsonl`` (``out`` as for :func:`recording_dir`)."""
    return R.read_jsonl(recording_dir(out) / "grasps.jsonl")


def video_frames(path) -> int | None:
    """The frames OpenCV decodes from a video (None when it does not open): a stronger
    check than the container's count."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return None
        n = 0
        while cap.read()[0]:
            n += 1
        return n
    finally:
        cap.release()


def needs(*parts) -> Path:
    """The path of ../shared/data/<parts>; the test skips, saying what is missing, without it."""
    import pytest

    p = D.default_data_dir().joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared data not available: {p} is missing (set {D.DATA_ENV})")
    return p


#: What a local ``ray.cluster_utils.Cluster`` of the tests needs in the environment: no usage
#: reports, and its nodes on 127.0.0.1 on any platform.
RAY_CLUSTER_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


@contextlib.contextmanager
def ray_cluster_environment():
    """``RAY_CLUSTER_ENV`` set inside the block, the variables as they were after it."""
    saved = {k: os.environ.get(k) for k in RAY_CLUSTER_ENV}
    os.environ.update(RAY_CLUSTER_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
