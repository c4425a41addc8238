"""Fault injection of ``jaxgrasp track`` (issue 13): signals at random instants, then resume.

The target: ``jaxgrasp track`` killed with SIGINT and with SIGTERM at random instants
(during compile, mid-chunk, while writing), 20 times each, then resumed: every run ends
with exactly one record and one readable annotated frame per input frame, a readable
video, and a summary that agrees with them.

A fresh process compiles for 10-30 s, so the 20 + 20 interrupted runs are made in-process:
``cli.main`` runs in pytest's main thread (where the run installs its signal handlers) and
a ``threading.Timer`` sends ``os.kill(os.getpid(), sig)`` at an instant drawn from a seeded
RNG, spread over the duration of an uninterrupted reference run (a few right at the
start; a few after ``regrasp.forget_compiled_track()``, so that they land during a real
compile of the tracking program, whose other programs the worker keeps).
Each interrupted run is followed by ``--resume`` (itself interrupted half of the time),
then a last ``--resume`` to completion, and the outputs are checked whole.

What only a real process shows is checked with the console script: SIGINT during the
first compile (exit 130, never a crash at exit), SIGTERM mid-run (143), two SIGINTs (at
once, 130), and SIGKILL at random instants followed by ``--resume`` (the atomic writes
and the resume repair: nothing a handler could tidy up).

Every test is slow (the file takes about 2 minutes on a 2-core CPU, 3 when it is busy).
"""
from __future__ import annotations

import contextlib
import errno
import importlib
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import jax
import numpy as np
import pytest
from conftest import count_compiles, uncached  # tests/conftest.py
from helpers import TINY_TOML, recording_dir, video_frames  # tests/helpers.py

from jaxgrasp import annotate as A
from jaxgrasp import atomic, cli, regrasp
from jaxgrasp import results as R
from jaxgrasp.render import render_demo_frames

SIZE = 64
N_FRAMES = 16  # the in-process video: 4 chunks of 4 (3 safe points between them)
N_SUB = 64  # the subprocess video: 16 chunks of 4 (long enough for a signal to land mid-run)
CHUNK = 4
TRIALS = 20  # interrupted runs per signal (the target)
_PNG_END = b"IEND\xaeB`\x82"
_run_module = importlib.import_module("jaxgrasp.pipeline.run")


# ============================================================================ inputs
@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """(the 16-frame video, the 64-frame video, the tiny GA config)."""
    d = tmp_path_factory.mktemp("fault_inputs")
    cfg = d / "tiny.toml"
    cfg.write_text(TINY_TOML)
    video = A.write_video(d / "rec.mp4", render_demo_frames(N_FRAMES, size=SIZE, seed=0))
    video_sub = A.write_video(d / "rec_sub.mp4", render_demo_frames(N_SUB, size=SIZE, seed=1))
    return video, video_sub, cfg


def track_argv(video, cfg, out, *extra) -> list[str]:
    return ["track", str(video), "--config", str(cfg), "--out", str(out), "--chunk", str(CHUNK),
            "--bucket", "128", *extra]


# ============================================================================ checks
def strict_records(out: Path) -> list[dict]:
    """Every line of grasps.jsonl, each of which must be a whole JSON record."""
    lines = (out / "grasps.jsonl").read_text(encoding="utf-8").splitlines()
    recs = []
    for n, line in enumerate(lines, 1):
        try:
            recs.append(json.loads(line))
        except json.JSONDecodeError:
            pytest.fail(f"{out}/grasps.jsonl:{n} is not a whole record: {line[:80]!r}")
    return recs


def whole_png(path: Path) -> bool:
    """The file ends with PNG's IEND chunk and OpenCV decodes it."""
    data = path.read_bytes()
    return data.endswith(_PNG_END) and cv2.imread(str(path), cv2.IMREAD_COLOR) is not None


def partials(out: Path) -> list[str]:
    """Temporary files left anywhere under ``out`` (``.NAME.part...``)."""
    return sorted(str(p.relative_to(out)) for p in out.rglob(".*") if ".part" in p.name)


def the_video(out: Path) -> Path:
    """annotated.mp4 (or its Motion-JPEG fallback annotated.avi): exactly one of them."""
    found = [out / n for n in ("annotated.mp4", "annotated.avi") if (out / n).exists()]
    assert len(found) == 1, f"{out}: videos {[p.name for p in found]}"
    return found[0]


def check_outputs(out: Path, n_frames: int | None = None, *, video_entry: bool = True) -> dict:
    """The outputs of a run that stopped through its own finish step agree with each other:
    one record per frame (no duplicates), one whole PNG per record and no other, a video of
    as many frames as records, grasps.csv row by row the records, summary.json's counts the
    records' and (``video_entry``) its video the one in the folder, no temporary file left.
    With ``n_frames``: the records are frames 0..n_frames-1, all of them.

    Returns:
      summary.json.
    """
    folder = recording_dir(out)
    recs = strict_records(folder)
    frames = [int(r["frame"]) for r in recs]
    assert len(frames) == len(set(frames)), f"duplicate records: {sorted(frames)}"
    if n_frames is not None:
        assert sorted(frames) == list(range(n_frames)), f"records {sorted(frames)}"
    pngs = sorted(p.name for p in (folder / "annotated").glob("*.png") if not p.name.startswith("."))
    assert pngs == sorted(A.frame_name(f) for f in frames), f"PNGs {pngs} vs records {sorted(frames)}"
    unreadable = [p for p in pngs if not whole_png(folder / "annotated" / p)]
    assert not unreadable, f"unreadable PNGs {unreadable}"
    if frames:
        assert video_frames(the_video(folder)) == len(frames), "video frames != records"
    assert partials(out) == [], f"temporary files left: {partials(out)}"
    by_frame = sorted(recs, key=lambda r: int(r["frame"]))
    rows = R.read_csv(folder / "grasps.csv")
    assert [int(r["frame"]) for r in rows] == [int(r["frame"]) for r in by_frame], "CSV frames != records"
    for row, rec in zip(rows, by_frame):
        want = rec.get("objective")
        got = None if row["objective"] == "" else float(row["objective"])
        assert got == want, f"frame {rec['frame']}: CSV objective {got} vs record {want}"
        assert row["status"] == rec["status"]
    summary = json.loads((out / "summary.json").read_text())
    ok, infeasible, failed = (sum(r["status"] == k for r in recs) for k in ("ok", "infeasible", "failed"))
    assert ok + infeasible + failed == len(recs)
    counts = (summary["frames"], summary["ok"], summary["infeasible"], summary["failed"])
    assert counts == (len(recs), ok, infeasible, failed), f"summary {counts} vs records {len(recs), ok, infeasible, failed}"
    if frames and video_entry:
        rec = summary["recordings"][0]
        assert rec["files"]["video"] == the_video(folder).name and rec["video"]["frames"] == len(frames), \
            f"summary's video {rec['files']['video']!r} of {rec['video']['frames']} frames, the folder's " \
            f"{the_video(folder).name} of {len(frames)}"
        assert json.loads((folder / "summary.json").read_text())["frames"] == len(recs)
    return summary


# ===================================================================== in-process runs
class Harness:
    """``cli.main`` with a signal at a chosen instant, and where the signal landed.

    ``stop_on_signals`` of the run is wrapped (not changed) to see whether the signal
    reached the run's handler (its StopRequest). Around it, this test's own handlers stand
    for the process's default ones: a SIGINT while ``main`` runs raises KeyboardInterrupt
    (Python's default), a SIGTERM is only noted (a real process would die at once: what
    the SIGKILL test covers), and a signal after ``main`` returned is only noted.
    """

    def __init__(self, monkeypatch, capsys):
        self.capsys = capsys
        self.requests: list = []
        self.outside: list[tuple[int, bool]] = []
        self.in_main = False
        real = _run_module.stop_on_signals

        @contextlib.contextmanager
        def watched():
            with real() as request:
                self.requests.append(request)
                yield request

        monkeypatch.setattr(_run_module, "stop_on_signals", watched)
        self.old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in self.old:
            signal.signal(s, self._outer)

    def _outer(self, signum, _frame):
        self.outside.append((signum, self.in_main))
        if signum == signal.SIGINT and self.in_main:
            raise KeyboardInterrupt

    def restore(self):
        for s, h in self.old.items():
            signal.signal(s, h)

    def main(self, argv, sig=None, delay=None) -> dict:
        """Run ``cli.main(argv)``, with ``sig`` sent ``delay`` s after the start.

        Returns:
          {"rc", "where": "run" (the run's handler got it), "main" (before or after the
          run's handlers, inside main), "after" (main had returned), "none" (not sent),
          "seconds", "err", "escaped" (a KeyboardInterrupt that left main), "dropped" (the
          objects in whose finalizer a KeyboardInterrupt was raised and dropped by CPython)}.
        """
        self.requests.clear()
        self.outside.clear()
        timer = None
        if sig is not None:
            timer = threading.Timer(delay, os.kill, (os.getpid(), sig))
        t0 = time.perf_counter()
        escaped = False
        self.in_main = True
        dropped: list[str] = []
        hook = sys.unraisablehook

        def note_dropped(unraisable):  # a KeyboardInterrupt raised inside a finalizer: CPython drops it
            if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
                dropped.append(repr(unraisable.object))  # (told by the result, not as pytest's warning)
            else:
                hook(unraisable)

        sys.unraisablehook = note_dropped
        try:
            if timer is not None:
                timer.start()
            rc = cli.main(argv)
        except KeyboardInterrupt:  # landed before main's own try (argument parsing)
            rc, escaped = 130, True
        finally:
            self.in_main = False
            sys.unraisablehook = hook
        seconds = time.perf_counter() - t0
        if timer is not None:
            timer.cancel()
            timer.join()
        err = self.capsys.readouterr().err
        if any(r.signum is not None and sig in (None, r.signum) for r in self.requests):
            where = "run"
        elif any(sig in (None, s) and inside for s, inside in self.outside):
            where = "main"
        else:
            where = "none" if sig is None and not self.outside else "after"
        return dict(rc=rc, where=where, seconds=seconds, err=err, escaped=escaped, dropped=dropped)


@pytest.fixture(scope="module")
def in_process():
    """In-process runs keep the command's persistent compilation cache off, and the
    session's (tests/conftest.py): a kill after ``regrasp.forget_compiled_track()`` must land in a real
    compile, and tests write nothing into the user's cache folder."""
    old = os.environ.get("JAXGRASP_COMPILE_CACHE")
    os.environ["JAXGRASP_COMPILE_CACHE"] = "off"
    with uncached():
        yield
    if old is None:
        os.environ.pop("JAXGRASP_COMPILE_CACHE", None)
    else:
        os.environ["JAXGRASP_COMPILE_CACHE"] = old


@pytest.fixture
def harness(in_process, monkeypatch, capsys):
    h = Harness(monkeypatch, capsys)
    try:
        yield h
    finally:
        h.restore()


@pytest.fixture(scope="module")
def reference(in_process, inputs, tmp_path_factory):
    """Durations of uninterrupted runs: (compiling run, warm run, the warm run's time to
    the run's signal handlers) in seconds; and the reference's exit status."""
    video, _, cfg = inputs
    d = tmp_path_factory.mktemp("reference")
    installed = []
    real = _run_module.stop_on_signals

    @contextlib.contextmanager
    def watched():
        installed.append(time.perf_counter())
        with real() as request:
            yield request

    _run_module.stop_on_signals = watched
    try:
        regrasp.forget_compiled_track()  # (only it: the worker's other programs serve later files)
        t0 = time.perf_counter()
        with count_compiles() as compiled:
            rc = cli.main(track_argv(video, cfg, d / "compiled", "-q"))
        compiling = time.perf_counter() - t0
        t0 = time.perf_counter()
        rc_warm = cli.main(track_argv(video, cfg, d / "warm", "-q"))
        warm = time.perf_counter() - t0
        to_handler = installed[-1] - t0
    finally:
        _run_module.stop_on_signals = real
    # the GA's compile takes seconds; small helper programs milliseconds
    assert compiled and max(compiled) > 1.0, \
        f"no compile of the GA after forget_compiled_track() ({compiled}): is a persistent compilation cache on?"
    assert rc == rc_warm and rc in (cli.EXIT_OK, cli.EXIT_FAILED)
    summary = check_outputs(d / "warm", N_FRAMES)
    assert rc == (cli.EXIT_FAILED if summary["failed"] else cli.EXIT_OK)
    return dict(compiling=compiling, warm=warm, to_handler=to_handler, rc=rc)


def _check_interrupted(result: dict, sig: int, out: Path) -> tuple[bool, str]:
    """The outcome of a run sent ``sig``: (whether it interrupted the run, a note).

    Where the run's handler got the signal: exit 128+sig after a finish step that wrote
    agreeing outputs and a summary that says so; or, when the signal came after the last
    safe point, a complete run (exit 0/3). Before the run's handlers (inside main):
    SIGINT is Python's KeyboardInterrupt, which main turns into 130 (unless it was raised
    inside a finalizer, where CPython drops it: then a complete run); SIGTERM is only
    noted (see :class:`Harness`). After main: a complete run.
    """
    rc, where, err = result["rc"], result["where"], result["err"]
    assert "Traceback" not in err, err
    name = signal.Signals(sig).name
    if where == "run":
        if rc == 128 + sig:
            # the summary's video entry is checked by test_summary_of_a_resume_stopped_in_its_first_chunk (a bug)
            summary = check_outputs(out, video_entry=False)
            assert summary["interrupted"] is True and summary["signal"] == name, \
                (summary["interrupted"], summary["signal"])
            assert f"stopped by {name}" in err
            return True, f"{summary['frames']} records, compile {summary['compile_seconds']:.1f}s"
        assert rc in (cli.EXIT_OK, cli.EXIT_FAILED), f"{name} in the run: exit {rc}\n{err}"
        check_outputs(out, N_FRAMES)  # it got past its last safe point: complete
        return False, "after the last safe point: complete"
    if where == "main" and sig == signal.SIGINT and result["dropped"] and rc in (cli.EXIT_OK, cli.EXIT_FAILED):
        # Python's default SIGINT outside the run's handlers raised KeyboardInterrupt inside a
        # finalizer (a __del__ or weakref callback that the garbage collector ran), where
        # CPython ignores it: the run went on, as it would in any Python program. (The
        # command's own process has its exit guard's handler there, not Python's default.)
        check_outputs(out, N_FRAMES)
        return False, f"missed: the KeyboardInterrupt was raised in a finalizer of {result['dropped'][0]}"
    if where == "main" and sig == signal.SIGINT:
        assert rc == 130, f"SIGINT before the run's handlers: exit {rc}\n{err}"
        assert f"stopped by {name}" in err or result["escaped"], err
        return True, "KeyboardInterrupt" + (" (escaped main)" if result["escaped"] else "")
    assert rc in (cli.EXIT_OK, cli.EXIT_FAILED), f"{name} outside the run ({where}): exit {rc}\n{err}"
    return False, "missed"


def _interrupt_and_resume(harness, sig: int, reference: dict, inputs, tmp_path):
    video, _, cfg = inputs
    rng = np.random.default_rng(1300 + sig)
    name = signal.Signals(sig).name
    kinds = ["start"] * 3 + ["compile"] + ["run"] * (TRIALS - 4)
    landed = 0
    log = [(f"reference: compiling run {reference['compiling']:.2f} s, warm run {reference['warm']:.3f} s, "
            f"handlers installed after {reference['to_handler'] * 1000:.1f} ms")]
    for trial, kind in enumerate(kinds):
        out = tmp_path / f"{name}_{trial:02d}"
        if kind == "start":
            delay = rng.uniform(0.0, reference["to_handler"])
        elif kind == "compile":
            regrasp.forget_compiled_track()
            delay = rng.uniform(reference["to_handler"], reference["compiling"])
        else:
            delay = rng.uniform(0.0, reference["warm"])
        with count_compiles() as compiled:
            first = harness.main(track_argv(video, cfg, out), sig, delay)
        if kind == "compile":  # the kill had a real compile to land in
            assert compiled and max(compiled) > 1.0, f"no compile of the GA after forget_compiled_track(): {compiled}"
        hit, note = _check_interrupted(first, sig, out)
        steps = [f"{kind} {delay:.3f}s -> {first['rc']} ({first['where']}: {note})"]
        for retry in range(2 if kind == "run" else 0):  # a run faster than the reference's: sooner, in a new folder
            if hit:
                break
            delay *= 0.4
            out = tmp_path / f"{name}_{trial:02d}_{retry + 1}"
            first = harness.main(track_argv(video, cfg, out), sig, delay)
            hit, note = _check_interrupted(first, sig, out)
            steps.append(f"again {delay:.3f}s -> {first['rc']} ({first['where']}: {note})")
        landed += hit
        if rng.random() < 0.5:  # the resume interrupted too
            delay2 = rng.uniform(0.0, reference["warm"])
            second = harness.main(track_argv(video, cfg, out, "--resume"), sig, delay2)
            _, note = _check_interrupted(second, sig, out)
            steps.append(f"resume {delay2:.3f}s -> {second['rc']} ({second['where']}: {note})")
        last = harness.main(track_argv(video, cfg, out, "--resume"))
        assert "Traceback" not in last["err"], last["err"]
        summary = check_outputs(out, N_FRAMES)
        assert last["rc"] == (cli.EXIT_FAILED if summary["failed"] else cli.EXIT_OK), last["err"]
        assert summary["interrupted"] is False and summary["signal"] is None
        steps.append(f"resume -> {last['rc']}")
        log.append(f"{name} {trial:02d}: " + "; ".join(steps))
    print("\n".join(log))
    # most must land (a run trial tries up to three instants, each sooner; the others came
    # after the run finished or before its handlers: noted in the log)
    assert landed > TRIALS // 2, f"only {landed} of {TRIALS} {name}s interrupted a run:\n" + "\n".join(log)


class _SignalsWhenCollected:
    """An object whose finalizer sends this process SIGINT: Python's handler then raises
    KeyboardInterrupt inside the finalizer, where CPython drops it."""

    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(1000))  # bytecodes inside the finalizer, where the handler runs


@pytest.mark.slow  # (alone it compiles the tiny GA's track program, ~5 s; beside the tests it serves, none)
def test_a_sigint_that_python_drops_in_a_finalizer_is_told_apart(harness, inputs, tmp_path, monkeypatch):
    """The random-instant tests accept a complete run after a SIGINT outside the run's
    handlers only when the harness saw CPython drop the KeyboardInterrupt in a finalizer:
    here one is made to happen before the run's handlers are installed."""
    video, _, cfg = inputs
    real = _run_module.prepare_run

    def prepare_and_collect(*args, **kwargs):
        _SignalsWhenCollected()  # (collected at once: its finalizer runs here)
        return real(*args, **kwargs)

    monkeypatch.setattr(_run_module, "prepare_run", prepare_and_collect)
    out = tmp_path / "dropped"
    result = harness.main(track_argv(video, cfg, out, "-q"))
    assert result["where"] == "main" and result["rc"] in (cli.EXIT_OK, cli.EXIT_FAILED), result
    assert result["dropped"] and "_SignalsWhenCollected" in result["dropped"][0]
    hit, note = _check_interrupted(result, signal.SIGINT, out)
    assert not hit and note.startswith("missed: the KeyboardInterrupt was raised in a finalizer"), note
    monkeypatch.setattr(_run_module, "prepare_run", real)
    result = harness.main(track_argv(video, cfg, tmp_path / "again", "-q"), signal.SIGINT, 0.0)
    if not result["dropped"]:  # a SIGINT outside any finalizer (nearly always): KeyboardInterrupt, 130
        assert _check_interrupted(result, signal.SIGINT, tmp_path / "again")[0], result


@pytest.mark.slow
def test_sigint_at_random_instants_then_resume(harness, reference, inputs, tmp_path):
    _interrupt_and_resume(harness, signal.SIGINT, reference, inputs, tmp_path)


@pytest.mark.slow
def test_sigterm_at_random_instants_then_resume(harness, reference, inputs, tmp_path):
    _interrupt_and_resume(harness, signal.SIGTERM, reference, inputs, tmp_path)


# ======================================================================= subprocesses
def console_command() -> list[str]:
    script = Path(sys.executable).with_name("jaxgrasp")
    return [str(script)] if script.exists() else [sys.executable, "-m", "jaxgrasp.cli"]


@pytest.fixture(scope="module")
def jax_cache(tmp_path_factory):
    """A persistent compilation cache shared by the subprocess runs that need not compile
    (the first of them fills it): the runs then take seconds, not 10-30 s."""
    return tmp_path_factory.mktemp("jax_cache")


def _env(cache: Path | None) -> dict:
    """The environment of a subprocess run: no persistent compilation cache (neither JAX's
    nor the command's, ``JAXGRASP_COMPILE_CACHE``), or ``cache`` as both."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")
           and not k.startswith("JAX_PERSISTENT_CACHE")}
    env["JAXGRASP_COMPILE_CACHE"] = "off" if cache is None else str(cache)
    if cache is not None:
        env.update(JAX_COMPILATION_CACHE_DIR=str(cache), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                   JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    return env


class Console:
    """One ``jaxgrasp track`` process, its stderr in a file that can be polled."""

    def __init__(self, argv, cwd: Path, cache: Path | None, tag: str, prefix: tuple[str, ...] = ()):
        self.err_path = cwd / f"{tag}.stderr"
        self._err = open(self.err_path, "w")
        self.proc = subprocess.Popen([*prefix, *console_command(), *argv], cwd=cwd, env=_env(cache),
                                     stdout=subprocess.DEVNULL, stderr=self._err)

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def wait_for(self, ready, timeout: float = 180.0, poll: float = 0.005) -> None:
        """Poll until ``ready()``; fail if the process ends first."""
        end = time.monotonic() + timeout
        while not ready():
            if self.proc.poll() is not None:
                pytest.fail(f"the run ended (exit {self.proc.returncode}) before the instant to signal it:\n"
                            f"{self.stderr()}")
            if time.monotonic() > end:
                self.proc.kill()
                pytest.fail(f"timed out waiting:\n{self.stderr()}")
            time.sleep(poll)

    def wait(self, timeout: float = 180.0) -> int:
        try:
            rc = self.proc.wait(timeout)
        finally:
            self._err.close()
        return rc


def count_lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def compile_line_seen(console: Console) -> bool:
    return any(line.startswith("compiling the GA") for line in console.stderr().splitlines())


@pytest.mark.slow
def test_sigint_during_first_compile_exits_130_with_summary(inputs, tmp_path):
    """No persistent cache: the signal lands in a real first compile. The compile is
    abandoned (issue 25: within 2 s, not after the chunk), the run's interrupt path writes
    the summary, and it exits 130: not a crash at exit (139) in JAX's clean-up."""
    _, video, cfg = inputs
    out = tmp_path / "out"
    run = Console(track_argv(video, cfg, out), tmp_path, None, "sigint_compile")
    run.wait_for(lambda: compile_line_seen(run))
    run.proc.send_signal(signal.SIGINT)
    rc = run.wait()
    err = run.stderr()
    assert rc != 139 and rc != -signal.SIGSEGV, f"crashed at exit:\n{err}"
    assert rc == 130, err
    assert "stopped by SIGINT" in err and "Traceback" not in err, err
    summary = check_outputs(out)
    assert summary["interrupted"] is True and summary["signal"] == "SIGINT"
    # the chunk being compiled is abandoned (unless its compile ends within the guard's grace)
    assert summary["frames"] in (0, CHUNK), summary["frames"]


@pytest.mark.slow
def test_sigterm_mid_run_exits_143(inputs, tmp_path, jax_cache):
    _, video, cfg = inputs
    out = tmp_path / "out"
    run = Console(track_argv(video, cfg, out), tmp_path, jax_cache, "sigterm")
    run.wait_for(lambda: count_lines(out / video.stem / "grasps.jsonl") >= CHUNK)
    run.proc.send_signal(signal.SIGTERM)
    rc = run.wait()
    err = run.stderr()
    assert rc == 143, err
    assert "stopped by SIGTERM" in err and "Traceback" not in err, err
    summary = check_outputs(out)
    assert summary["interrupted"] is True and summary["signal"] == "SIGTERM"
    assert CHUNK <= summary["frames"] < N_SUB, summary["frames"]


@pytest.mark.slow
def test_two_sigints_stop_at_once_with_130(inputs, tmp_path):
    """Both during the first compile (no persistent cache), which goes on for seconds: the
    second ends the process at once, before the chunk finishes (no record, no summary)."""
    _, video, cfg = inputs
    out = tmp_path / "out"
    run = Console(track_argv(video, cfg, out), tmp_path, None, "two_sigints")
    run.wait_for(lambda: compile_line_seen(run))
    run.proc.send_signal(signal.SIGINT)
    run.wait_for(lambda: "SIGINT: stopping" in run.stderr())
    t0 = time.perf_counter()
    run.proc.send_signal(signal.SIGINT)
    rc = run.wait()
    latency = time.perf_counter() - t0
    err = run.stderr()
    assert rc == 130, err
    assert "SIGINT again: stopping now" in err, err
    assert latency < 2.0, f"the second SIGINT took {latency:.1f} s to stop the process"
    assert not (out / "summary.json").exists()
    assert count_lines(out / video.stem / "grasps.jsonl") == 0


def _kill_when(run: Console, folder: Path, rng, n_frames: int, done: int = 0) -> str:
    """SIGKILL at a random instant: when the run has written a random number k of its
    ``n_frames`` records (k = 0: during the compile), plus a random fraction of a chunk's
    time (``done``: the records already in the file)."""
    k = int(rng.integers(0, n_frames - 2 * CHUNK))
    extra = float(rng.uniform(0.0, 0.06))
    if k == 0:
        run.wait_for(lambda: compile_line_seen(run))
    else:
        run.wait_for(lambda: count_lines(folder / "grasps.jsonl") >= done + k)
    time.sleep(extra)
    run.proc.send_signal(signal.SIGKILL)
    return f"after {k} records + {extra * 1000:.0f} ms"


def _check_after_kill(folder: Path) -> None:
    """What a SIGKILL leaves: every whole record has a whole PNG (drawn before its record,
    written under a temporary name), and every file under its final name is whole."""
    if (folder / "grasps.jsonl").exists():
        for line in (folder / "grasps.jsonl").read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by the kill: the resume cuts it
            png = folder / "annotated" / A.frame_name(int(rec["frame"]))
            assert png.exists() and whole_png(png), f"record {rec['frame']} without a whole PNG"
    for name in ("summary.json", "input.json"):
        if (folder / name).exists():
            json.loads((folder / name).read_text())
    if (folder / "grasps.csv").exists():
        R.read_csv(folder / "grasps.csv")
    for name in ("annotated.mp4", "annotated.avi"):
        if (folder / name).exists():
            assert video_frames(folder / name), f"{name} under its final name does not play"
    pngs = sorted((folder / "annotated").glob("[0-9]*.png")) if (folder / "annotated").exists() else []
    cut = [p.name for p in pngs if not whole_png(p)]
    assert not cut, f"PNGs cut under their final name: {cut}"


@pytest.mark.slow
def test_sigkill_at_random_instants_then_resume_completes(inputs, tmp_path, jax_cache):
    """SIGKILL (what a scheduler sends after its grace period) at a random instant of the
    run and again of its resume, then a resume to completion: the outputs are complete."""
    _, video, cfg = inputs
    out = tmp_path / "out"
    rng = np.random.default_rng(139)
    notes = []
    run = Console(track_argv(video, cfg, out), tmp_path, jax_cache, "kill1")
    folder = out / video.stem
    notes.append(_kill_when(run, folder, rng, N_SUB))
    assert run.wait() == -signal.SIGKILL
    _check_after_kill(folder)
    notes.append(f"left {partials(out)}")
    run = Console(track_argv(video, cfg, out, "--resume"), tmp_path, jax_cache, "kill2")
    done = count_lines(folder / "grasps.jsonl")
    notes.append(_kill_when(run, folder, rng, N_SUB - done, done) if N_SUB - done > 2 * CHUNK
                 else "resume not killed")
    rc = run.wait()
    assert rc in (-signal.SIGKILL, cli.EXIT_OK, cli.EXIT_FAILED), run.stderr()
    _check_after_kill(folder)
    run = Console(track_argv(video, cfg, out, "--resume"), tmp_path, jax_cache, "final")
    rc = run.wait()
    err = run.stderr()
    assert "Traceback" not in err, err
    summary = check_outputs(out, N_SUB)
    assert rc == (cli.EXIT_FAILED if summary["failed"] else cli.EXIT_OK), err
    print("; ".join(notes))


# ===================================================================== full disk (bugs)
class _FullDisk(io.FileIO):
    """A file on a full disk: every write fails with ENOSPC, as the kernel answers."""

    def write(self, b):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _open_on_full_disk(path, mode="r", buffering=-1, encoding=None, errors=None, newline=None, closefd=True,
                       opener=None):
    buf = io.BufferedWriter(_FullDisk(path, "w"))
    return buf if "b" in mode else io.TextIOWrapper(buf, encoding=encoding or "utf-8", newline=newline)


@pytest.mark.slow
def test_full_disk_leaves_no_temporary_file(tmp_path, monkeypatch):
    """What ``jaxgrasp track --out`` on a full tmpfs left (``.grasps.csv.part``, 0 bytes):
    the writes of grasps.csv, summary.json and a PNG fail, each must leave no temporary file."""
    monkeypatch.setattr(atomic, "open", _open_on_full_disk, raising=False)
    writes = {
        "grasps.csv": lambda: R.write_csv([R.failed_record(i, "no object") for i in range(3)], tmp_path / "grasps.csv"),
        "summary.json": lambda: R.write_summary({"frames": 3}, tmp_path / "summary.json"),
        "00001.png": lambda: atomic.write_bytes(tmp_path / "00001.png", b"\x89PNG" + bytes(100)),
    }
    for name, write in writes.items():
        with pytest.raises(OSError, match="No space left"):
            write()
        assert not (tmp_path / name).exists()
    assert partials(tmp_path) == []


def _file_size_limit(limit: int) -> tuple[str, ...]:
    """A command prefix: the command runs with files that can grow to ``limit`` bytes; a
    write beyond it fails with EFBIG (a full disk for that file; SIGXFSZ ignored). A
    launcher that sets the limit and execs (no preexec_fn: JAX's threads and fork)."""
    code = ("import os, resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, resource.getrlimit(resource.RLIMIT_FSIZE)[1])); "
            "os.execv(sys.argv[1], sys.argv[1:])")
    return (sys.executable, "-c", code)


@pytest.mark.slow
def test_resume_on_a_full_disk_keeps_a_playable_video(inputs, tmp_path, jax_cache):
    """A complete run, then ``--resume`` where the video no longer fits (the files of the
    process may grow to half the video's size: every other output fits). Either the
    resume fails (exit 4) or it succeeds; in both cases annotated.mp4 must play whole."""
    _, video, cfg = inputs
    out = tmp_path / "out"
    run = Console(track_argv(video, cfg, out), tmp_path, jax_cache, "complete")
    assert run.wait() in (cli.EXIT_OK, cli.EXIT_FAILED), run.stderr()
    check_outputs(out, N_SUB)
    mp4 = the_video(recording_dir(out))
    others = [p.stat().st_size for p in out.rglob("*") if p.is_file() and p != mp4]
    limit = mp4.stat().st_size // 2
    assert max(others) < limit, "the limit must hit the video only"
    run = Console(track_argv(video, cfg, out, "--resume"), tmp_path, jax_cache, "resume_full",
                  prefix=_file_size_limit(limit))
    rc = run.wait()
    assert rc in (cli.EXIT_OK, cli.EXIT_FAILED, cli.EXIT_OUTPUT), run.stderr()
    assert video_frames(mp4) == N_SUB, f"exit {rc}: annotated.mp4 ({mp4.stat().st_size} bytes) plays " \
                                       f"{video_frames(mp4)} of {N_SUB} frames"
    if rc != cli.EXIT_OUTPUT:
        check_outputs(out, N_SUB)


@pytest.mark.slow
def test_summary_of_a_resume_stopped_in_its_first_chunk(harness, inputs, tmp_path, monkeypatch):
    """Deterministic: the signal arrives while a chunk is read (it is sent from inside
    ``read_chunk``), so the run stops at the check after it. A run stopped in its 2nd chunk
    (4 records), then a resume stopped in its 1st (nothing written): the summary must still
    describe the outputs in the folder, video included."""
    video, _, cfg = inputs
    out = tmp_path / "out"
    real = _run_module.RecordingRun.read_chunk
    calls = {"n": 0, "signal_on": 2}

    def read_then_signal(self, *args, **kwargs):
        items = real(self, *args, **kwargs)
        calls["n"] += 1
        if calls["n"] == calls["signal_on"]:
            os.kill(os.getpid(), signal.SIGTERM)
        return items

    monkeypatch.setattr(_run_module.RecordingRun, "read_chunk", read_then_signal)
    first = harness.main(track_argv(video, cfg, out))
    assert first["rc"] == 143 and first["where"] == "run", first["err"]
    check_outputs(out)  # 4 records, a 4-frame video, a summary that says so
    assert json.loads((out / "summary.json").read_text())["frames"] == CHUNK
    calls.update(n=0, signal_on=1)
    second = harness.main(track_argv(video, cfg, out, "--resume"))
    assert second["rc"] == 143 and second["where"] == "run", second["err"]
    check_outputs(out)
