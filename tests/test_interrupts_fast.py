"""Interrupts that act within 2 s, a compile included (issue 25, item 5), and the compile
notice said once, only when a compile is slow enough to notice.

The guard (``pipeline.interrupts.exit_guard``) is first checked in a small process that
blocks its main thread as a compile does (fast: no JAX); then with the console script on
a small video: SIGINT during the first compile (no persistent cache) exits 130 within
2 s with a summary that says so, ``--resume`` completes every frame once and announces
its compile once, and SIGTERM mid-run exits 143 within 2 s (slow: a real compile).
"""
from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from jaxgrasp.pipeline.tracker import late_notice

#: The issue's target: from the signal to the process's exit (seconds).
BOUND_S = 2.0
CHUNK = 4
N_FRAMES = 16

# A process that runs a guarded "run" whose main thread blocks in a C call, as a compile
# does, inside abandonable work: the guard's watcher must end it, after the interrupt path.
_BLOCKED = textwrap.dedent("""
    import os, signal, sys
    from jaxgrasp.pipeline.interrupts import exit_guard, stop_on_signals
    out = sys.argv[1]
    where = sys.argv[2]

    def farewell(signum):
        print(f"stopped by {signum}", file=sys.stderr, flush=True)

    def block():  # a C call that holds the main thread, as a compile does: the signal goes to
        # another thread, and Python's handler cannot run until the call returns
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        print("ready", flush=True)
        r, w = os.pipe()
        os.read(r, 1)

    with exit_guard(farewell):
        if where == "outside":
            block()
        with stop_on_signals() as stop:
            stop.abandon_with(lambda signum: open(out, "w").write(f"finished {signum}"))
            with stop.abandonable():
                block()
    print("unreachable", flush=True)
""")


def _blocked_process(tmp_path: Path, where: str) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "finished.txt"
    proc = subprocess.Popen([sys.executable, "-c", _BLOCKED, str(out), where], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc, out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_the_guard_ends_a_blocked_run_after_its_interrupt_path(tmp_path, sig):
    proc, out = _blocked_process(tmp_path, "run")
    t0 = time.perf_counter()
    proc.send_signal(sig)
    rc = proc.wait(10)
    latency = time.perf_counter() - t0
    err = proc.stderr.read()
    assert rc == 128 + sig, err
    assert latency < BOUND_S, f"{latency:.2f} s from the signal to the exit"
    assert out.read_text() == f"finished {int(sig)}", "the run's interrupt path did not run"
    assert err.count(f"stopped by {int(sig)}") == 1, err
    assert "unreachable" not in proc.stdout.read()


def test_the_guard_ends_a_process_blocked_outside_a_run(tmp_path):
    proc, out = _blocked_process(tmp_path, "outside")
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(10)
    assert rc == 143 and time.perf_counter() - t0 < BOUND_S
    assert not out.exists()  # no run: no interrupt path to run


def test_a_second_signal_ends_a_blocked_run_at_once(tmp_path):
    proc, out = _blocked_process(tmp_path, "run")
    proc.send_signal(signal.SIGINT)
    time.sleep(0.1)  # within the grace period: the watcher waits for the run's safe point
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(10)
    assert rc == 130 and time.perf_counter() - t0 < 0.4
    assert "SIGINT again: stopping now" in proc.stderr.read()
    assert not out.exists()  # at once: not even the interrupt path


def test_the_notice_is_said_once_and_only_when_slow():
    buf = io.StringIO()
    with late_notice("compiling", after=0.2, file=buf) as said:
        time.sleep(0.6)
    assert buf.getvalue() == "compiling\n" and said.is_set()
    quick = io.StringIO()
    with late_notice("compiling", after=0.3, file=quick) as said:
        time.sleep(0.01)
    time.sleep(0.5)  # (a timer that was not cancelled would print now)
    assert quick.getvalue() == "" and not said.is_set()
    with late_notice(None, after=0.0) as said:  # nothing to say (quiet, or said already)
        time.sleep(0.05)
    assert not said.is_set()


# ================================================================== the console script
def _console() -> list[str]:
    script = Path(sys.executable).with_name("jaxgrasp")
    return [str(script)] if script.exists() else [sys.executable, "-m", "jaxgrasp.cli"]


def _env(cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}
    env["JAXGRASP_COMPILE_CACHE"] = str(cache)
    return env


class _Track:
    """One ``jaxgrasp track`` process; its stderr in a file that can be polled."""

    def __init__(self, video: Path, cfg: Path, out: Path, cache: Path, *extra: str):
        self.err_path = out.parent / f"{out.name}.{len(list(out.parent.glob(out.name + '.*.err')))}.err"
        self._err = open(self.err_path, "w")
        argv = ["track", str(video), "--config", str(cfg), "--out", str(out), "--chunk", str(CHUNK),
                "--bucket", "128", *extra]
        self.proc = subprocess.Popen([*_console(), *argv], stdout=subprocess.DEVNULL, stderr=self._err,
                                     env=_env(cache))

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def wait_for(self, ready, timeout: float = 300.0) -> None:
        end = time.monotonic() + timeout
        while not ready():
            assert self.proc.poll() is None, f"ended (exit {self.proc.returncode}) too soon:\n{self.stderr()}"
            assert time.monotonic() < end, f"timed out:\n{self.stderr()}"
            time.sleep(0.005)

    def signal_and_wait(self, sig) -> tuple[int, float]:
        t0 = time.perf_counter()
        self.proc.send_signal(sig)
        rc = self.proc.wait(60)
        self._err.close()
        return rc, time.perf_counter() - t0

    def wait(self) -> int:
        rc = self.proc.wait(600)
        self._err.close()
        return rc


def _frames(folder: Path) -> list[int]:
    path = folder / "grasps.jsonl"
    return [json.loads(line)["frame"] for line in path.read_text().splitlines()] if path.exists() else []


@pytest.mark.slow
def test_sigint_in_the_first_compile_then_resume_then_sigterm(tmp_path):
    """The compile is abandoned within 2 s (exit 130, a summary that says interrupted);
    ``--resume`` compiles once (one notice) and completes every frame once; SIGTERM while
    tracking exits 143 within 2 s with whole records."""
    from helpers import TINY_TOML  # tests/helpers.py

    from jaxgrasp import annotate as A
    from jaxgrasp.render import render_demo_frames

    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_TOML)
    video = A.write_video(tmp_path / "rec.mp4", render_demo_frames(N_FRAMES, size=64, seed=3))
    cache, out = tmp_path / "cache", tmp_path / "out"  # an empty cache: a real first compile
    run = _Track(video, cfg, out, cache)
    run.wait_for(lambda: "compiling the GA" in run.stderr())
    rc, latency = run.signal_and_wait(signal.SIGINT)
    err = run.stderr()
    assert rc == 130, err
    assert latency < BOUND_S, f"SIGINT during the compile: {latency:.2f} s to exit"
    assert "stopped by SIGINT" in err and "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["signal"] == "SIGINT"
    assert summary["frames"] == len(_frames(out / video.stem)) <= CHUNK

    again = _Track(video, cfg, out, cache, "--resume")
    assert again.wait() == 0, again.stderr()
    assert sorted(_frames(out / video.stem)) == list(range(N_FRAMES)), "every frame once"
    assert again.stderr().count("compiling the GA") == 1, again.stderr()
    assert json.loads((out / "summary.json").read_text())["frames"] == N_FRAMES

    late = _Track(video, cfg, tmp_path / "out2", cache)
    late.wait_for(lambda: len(_frames(tmp_path / "out2" / video.stem)) >= CHUNK)
    rc, latency = late.signal_and_wait(signal.SIGTERM)
    assert rc == 143, late.stderr()
    assert latency < BOUND_S, f"SIGTERM while tracking: {latency:.2f} s to exit"
    summary = json.loads((tmp_path / "out2" / "summary.json").read_text())
    assert summary["signal"] == "SIGTERM" and summary["frames"] == len(_frames(tmp_path / "out2" / video.stem))


_SIGNAL_IN_AN_IMPORT = """
import os, signal, sys, time
from jaxgrasp.pipeline.interrupts import exit_guard
with exit_guard(lambda s: print('farewell', s, file=sys.stderr, flush=True)):
    os.kill(os.getpid(), signal.SIGINT)
    import jax.numpy  # what the command imports lazily: the signal must not turn into an ImportError
    time.sleep(10)
print('unreachable')
"""


def test_a_signal_outside_a_run_ends_the_command_through_the_guard_even_in_an_import():
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _SIGNAL_IN_AN_IMPORT], capture_output=True, text=True, timeout=60)
    assert out.returncode == 130, out.stderr
    assert "farewell 2" in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert "unreachable" not in out.stdout and time.perf_counter() - t0 < 10
