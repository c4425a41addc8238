"""The command's persistent compilation cache (jaxgrasp.compile_cache) and its traced
programs (jaxgrasp.trace_cache): where they go, how they are turned off, and that a run
from them gives the same records as one without."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest
from helpers import records  # tests/helpers.py

from jaxgrasp import annotate as A
from jaxgrasp.compile_cache import cache_dir_from_env, default_cache_dir
from jaxgrasp.render import render_demo_frames


def test_the_cache_folder_follows_the_environment(tmp_path):
    assert cache_dir_from_env({}) == default_cache_dir()
    assert cache_dir_from_env({"XDG_CACHE_HOME": str(tmp_path)}) is not None
    for off in ("0", "off", "OFF", "no", "false", ""):
        assert cache_dir_from_env({"JAXGRASP_COMPILE_CACHE": off}) is None
    assert cache_dir_from_env({"JAXGRASP_COMPILE_CACHE": str(tmp_path)}) == tmp_path


@pytest.mark.slow
def test_a_second_run_loads_the_compiled_programs(config, tmp_path):
    video = A.write_video(tmp_path / "rec.mp4", render_demo_frames(4, size=64))
    cache = tmp_path / "cache"
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "xdg"))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)

    def track(out, *extra, cache_env=str(cache)):
        argv = [sys.executable, "-m", "jaxgrasp.cli", "track", str(video), "--config", config, "--out",
                str(tmp_path / out), "--chunk", "4", "--bucket", "128", "-q", *extra]
        done = subprocess.run(argv, env=dict(env, JAXGRASP_COMPILE_CACHE=cache_env), capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        return records(tmp_path / out)

    first = track("a")
    kept = sorted(p.name for p in cache.iterdir())
    traces = sorted(p.name for p in (cache / "traces").iterdir())
    assert kept and traces, "the first run kept no compiled or traced program"
    second = track("b")
    assert sorted(p.name for p in cache.iterdir()) == kept  # loaded, nothing new compiled
    assert sorted(p.name for p in (cache / "traces").iterdir()) == traces  # nor traced
    strip = lambda rs: [{k: v for k, v in r.items() if not k.startswith("seconds")} for r in rs]
    assert strip(second) == strip(first)
    plain = track("c", "--no-compile-cache", cache_env=str(tmp_path / "cache2"))
    assert not (tmp_path / "cache2").exists() and not (tmp_path / "xdg").exists()
    assert strip(plain) == strip(first)  # the kept programs answer as the traced ones
