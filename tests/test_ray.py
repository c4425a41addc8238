"""The Ray engine on a local Ray instance: it listens on 127.0.0.1 only, and ``track``
through it writes the records a local run writes. Slow: a Ray instance takes seconds to
start and every worker compiles."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import TINY_SWEEP, TINY_TOML, image_folder, records

from jaxgrasp.configs import load_config
from jaxgrasp.pipeline import TrackOptions, run_tracking
from jaxgrasp.render import render_demo_frames
from jaxgrasp.vision import resolve_inputs

ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'jaxgrasp[ray]')")

pytestmark = pytest.mark.slow


def _listening() -> set[tuple[str, int]]:
    """(address, port) of every listening TCP socket of the machine (/proc/net/tcp{,6})."""
    found = set()
    for name in ("tcp", "tcp6"):
        path = Path("/proc/net") / name
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A":  # LISTEN
                addr, port = local.split(":")
                found.add((addr, int(port, 16)))
    return found


_LOOPBACK = {"0100007F", "0000000000000000FFFF00000100007F", "00000000000000000000000001000000"}


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux's /proc/net/tcp")
def test_a_local_instance_listens_on_loopback_only():
    from jaxgrasp.ray_engine import ray_session

    before = _listening()
    with ray_session(None) as r:
        assert r.get(r.remote(lambda: 1).remote()) == 1
        new = _listening() - before
    assert new, "no listening socket seen: the check would pass on anything"
    assert {addr for addr, _ in new} <= _LOOPBACK, f"Ray listens beyond 127.0.0.1: {sorted(new)}"


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance for the runs below: each run joins it (``ray_session`` keeps a
    caller's session) instead of starting its own, and its workers keep what they compiled.
    The test above starts and stops its own, which is what it checks."""
    from jaxgrasp.ray_engine import ray_session

    with ray_session(None) as r:
        yield r


def _options(cfg, **kw) -> TrackOptions:
    return TrackOptions(config=cfg.ga, tracking=cfg.track, config_source=cfg.source, chunk=4, bucket=128,
                        quiet=True, progress=False, **kw)


def _without_timings(recs: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in recs]


def test_track_on_ray_writes_what_a_local_run_writes(ray_instance, tmp_path):
    from jaxgrasp.pipeline.distributed import run_tracking_on_ray

    a = image_folder(tmp_path / "a", render_demo_frames(5, size=64, seed=1))
    b = image_folder(tmp_path / "b", render_demo_frames(4, size=64, seed=2))
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    cfg = load_config(str(tmp_path / "tiny.toml"))
    out = tmp_path / "ray"
    summary = run_tracking_on_ray(resolve_inputs([str(a), str(b)]), out, _options(cfg))
    assert (summary["frames"], summary["recordings_count"]) == (9, 2)
    assert summary["engine"]["name"] == "ray"
    assert json.loads((out / "summary.json").read_text())["frames"] == 9
    for name, folder in (("a", a), ("b", b)):
        run_tracking(resolve_inputs([str(folder)]), tmp_path / f"local_{name}", _options(cfg))
        assert _without_timings(records(out / name)) == _without_timings(records(tmp_path / f"local_{name}"))
        assert json.loads((out / name / "summary.json").read_text())["frames"] == len(records(out / name))
    # a rerun is refused by the driver, before any task starts
    from jaxgrasp.pipeline import ResumeError
    with pytest.raises(ResumeError, match="--resume"):
        run_tracking_on_ray(resolve_inputs([str(a), str(b)]), out, _options(cfg))
    summary = run_tracking_on_ray(resolve_inputs([str(a), str(b)]), out, _options(cfg, resume=True))
    assert summary["frames_this_run"] == 0 and summary["frames"] == 9


#: Two configurations of two structures (two groups, two compiles) x 6 shapes x 2 seeds.
SWEEP = TINY_SWEEP.replace("crossover_rate = [0.8, 1.0]\n", 'crossover_rate = [0.8, 1.0]\nelitism = ["paper", "gordy"]\n')
assert SWEEP != TINY_SWEEP


def test_sweep_on_ray_writes_the_rows_of_a_local_sweep(ray_instance, tmp_path):
    from jaxgrasp import cli
    from jaxgrasp.sweep.table import iter_lines

    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)

    def rows(out):
        return {(r["config"], r["shape"], r["seed"]): {k: v for k, v in r.items() if k != "seconds"}
                for r in iter_lines(out / "rows.jsonl")}

    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "local"), "-q", "--chunk", "8"]) == 0
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "ray"), "-q", "--chunk", "10", "--ray"]) == 0
    local, on_ray = rows(tmp_path / "local"), rows(tmp_path / "ray")
    assert len(local) == 4 * 6 * 2 and on_ray == local
    backends = {json.loads(line)["backend"] for line in (tmp_path / "ray" / "chunks.jsonl").read_text().splitlines()}
    assert backends == {"ray"}


def test_track_through_the_command_with_ray(ray_instance, tmp_path, capsys):
    from jaxgrasp import cli

    a = image_folder(tmp_path / "a", render_demo_frames(3, size=64, seed=3))
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    out = tmp_path / "out"
    rc = cli.main(["track", str(a), "--config", str(tmp_path / "tiny.toml"), "--out", str(out), "--bucket", "128",
                   "--ray", "-q"])
    assert rc == 0, capsys.readouterr().err
    assert [r["frame"] for r in records(out / "a")] == [0, 1, 2]
    assert json.loads((out / "summary.json").read_text())["engine"]["name"] == "ray"
