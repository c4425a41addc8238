"""Interrupts of a run: SIGINT and SIGTERM become a request to stop at the next safe point.

Python's default SIGINT raises ``KeyboardInterrupt`` at whatever bytecode runs, which may
be inside JAX's tracing or compilation: the process then segfaults at exit, in JAX's
cache clean-up. During a run, both signals only set a flag instead; the run checks it
between frames and between compiled calls (:meth:`StopRequest.check`), finishes its
outputs and stops. A second signal stops at once (``os._exit``): records already written
stay, and ``--resume`` repairs the rest.

The command adds a bound (:func:`exit_guard`): Python runs signal handlers only in the
main thread between bytecodes, so a compile or a long compiled call delays them for
seconds. A watcher thread, woken by the signal itself (``signal.set_wakeup_fd``), gives
the run :data:`GRACE_SECONDS` to reach its safe point; if the run is still inside work
that writes nothing (:meth:`StopRequest.abandonable`: a compile, a compiled call,
reading frames), it runs the run's own interrupt path (:meth:`StopRequest.abandon_with`:
records so far, CSV, summaries) while that work is left
unfinished, says so and ends the process with 128 + the signal's number.
"""
from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator

__all__ = ["GRACE_SECONDS", "ExitGuard", "Interrupted", "StopRequest", "exit_guard", "exit_status_of_signal",
           "stop_on_signals"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: How long a run may take to reach its next safe point after a signal before the
#: watcher abandons its compile or compiled call (seconds; the interrupt path follows).
GRACE_SECONDS = 0.5
#: The watcher's polling step while it waits for a run's outputs (seconds).
_POLL = 0.02


class Interrupted(KeyboardInterrupt):
    """The run stopped on a signal, after writing its outputs.

    Attributes:
      signum: the signal (``signal.SIGINT`` or ``signal.SIGTERM``).
    """

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def exit_status_of_signal(signum: int) -> int:
    """The shell's exit status of a process stopped by ``signum``: 128 + its number.

    >>> exit_status_of_signal(signal.SIGINT), exit_status_of_signal(signal.SIGTERM)
    (130, 143)
    """
    return 128 + int(signum)


class StopRequest:
    """The signal received during a run, if any (set by the handler of
    :func:`stop_on_signals`, or by the watcher of :func:`exit_guard`; read by the run)."""

    def __init__(self):
        self.signum: int | None = None
        # held by a guarded run except inside abandonable work (None: no guard)
        self._outputs: threading.Lock | None = None
        self._on_abandon: Callable[[int], object] | None = None

    def abandon_with(self, on_abandon: Callable[[int], object]) -> None:
        """Name the run's interrupt path: under :func:`exit_guard`, ``on_abandon(signum)``
        runs when the guard abandons the run's :meth:`abandonable` work (the records so far,
        CSV, summaries), before the process ends. Without a guard it is never called."""
        self._on_abandon = on_abandon

    def check(self) -> None:
        """Raise :class:`Interrupted` when a signal arrived (call at a safe point)."""
        if self.signum is not None:
            raise Interrupted(self.signum)

    def handle(self, signum, _frame) -> None:
        """The signal handler: the first signal asks to stop, a second stops at once."""
        if self.signum is not None:
            print(f"\n{signal.Signals(signum).name} again: stopping now (--resume repairs the outputs)",
                  file=sys.stderr, flush=True)
            os._exit(exit_status_of_signal(signum))
        self.signum = int(signum)
        print(f"\n{signal.Signals(signum).name}: stopping after the current step (again to stop at once)",
              file=sys.stderr, flush=True)

    @contextlib.contextmanager
    def abandonable(self) -> Iterator[None]:
        """A step that writes no output (a compile, a compiled call, reading frames): under
        :func:`exit_guard`, a signal may end the process during it, after the run's
        interrupt path. Without a guard, nothing changes."""
        lock = self._outputs
        if lock is None:
            yield
            return
        lock.release()
        try:
            yield
        finally:  # (blocks for good once the watcher has taken the outputs: the process is ending)
            lock.acquire()


class ExitGuard:
    """The command's bound on an interrupt (made by :func:`exit_guard`; one per process).

    Args:
      farewell: ``farewell(signum)`` prints the command's last line (where the finished
        outputs are) when the watcher ends the process.
      grace: seconds a run has to reach its safe point after the first signal.
    """

    def __init__(self, farewell: Callable[[int], None], grace: float = GRACE_SECONDS):
        self.request = StopRequest()
        self.request._outputs = threading.Lock()
        self.farewell, self.grace = farewell, grace
        self._in_run = False
        self._ended_run = False  # a run block closed after the signal: its own path is ending the process
        self._ending = threading.Lock()  # whoever holds it prints the last line and ends the process
        self._read_fd = self._write_fd = -1
        self._pending: list[int] = []  # signals read from the wakeup pipe, not yet acted on

    # ---------------------------------------------------------------- main thread
    def handle(self, signum, _frame) -> None:
        """The Python-level handler (main thread, between bytecodes): the flag only, in a
        run or not; the watcher counts and reports signals and, outside a run, ends the
        process after the grace period (raised here, :class:`Interrupted` could land inside
        a lazy import and come out as an ImportError)."""
        if self.request.signum is None:
            self.request.signum = int(signum)

    @contextlib.contextmanager
    def run(self) -> Iterator[StopRequest]:
        """A run's block: it holds the outputs except in :meth:`StopRequest.abandonable` work."""
        if self._in_run:  # (a nested block: the outer run's interrupt path stands once it ends)
            outer = self.request._on_abandon
            try:
                yield self.request
            finally:
                self.request._on_abandon = outer
            return
        lock = self.request._outputs
        lock.acquire()
        self._in_run = True
        try:
            yield self.request
        finally:
            self._in_run, self.request._on_abandon = False, None
            self._ended_run = self.request.signum is not None
            lock.release()

    def claim_ending(self) -> bool:
        """True for the one caller (main thread or watcher) that prints the last line."""
        return self._ending.acquire(blocking=False)

    # -------------------------------------------------------------------- watcher
    def _next_signal(self, timeout: float | None) -> int | None:
        """The next SIGINT or SIGTERM from the wakeup pipe within ``timeout`` (None: wait);
        0 when the guard closes; None on timeout."""
        end = None if timeout is None else time.monotonic() + timeout
        while not self._pending:
            left = None if end is None else max(0.0, end - time.monotonic())
            ready, _, _ = select.select([self._read_fd], [], [], left)
            if not ready:
                return None
            # (another signal with a Python handler is not ours)
            self._pending.extend(sig for sig in os.read(self._read_fd, 64) if sig == 0 or sig in _SIGNALS)
        return self._pending.pop(0)

    def _watch(self) -> None:
        first = self._next_signal(None)
        if not first:
            return
        if self.request.signum is None:
            self.request.signum = first
        name = signal.Signals(first).name
        print(f"\n{name}: stopping (what is finished is kept; {name} again to stop at once)",
              file=sys.stderr, flush=True)
        deadline = time.monotonic() + self.grace
        while True:
            sig = self._next_signal(max(0.0, deadline - time.monotonic()))
            if sig == 0:
                return
            if sig:
                self._stop_now(sig)
            if time.monotonic() >= deadline:
                break
        self._take_over(first)

    def _take_over(self, signum: int) -> None:
        """The run did not reach its safe point in time: wait for its outputs to be
        consistent (a chunk being written, or its own finish step), run its interrupt
        path, and end the process."""
        lock = self.request._outputs
        while not lock.acquire(timeout=_POLL):
            sig = self._next_signal(0.0)
            if sig == 0:
                return
            if sig:
                self._stop_now(sig)
        if self._ended_run and not self._in_run:
            # the run finished its own interrupt path: the main thread is ending the process
            lock.release()
            end = time.monotonic() + self.grace
            while time.monotonic() < end:
                sig = self._next_signal(_POLL)
                if sig == 0:
                    return
                if sig:
                    self._stop_now(sig)
        on_abandon = self.request._on_abandon
        if self._in_run and on_abandon is not None:
            def finish():
                try:
                    on_abandon(signum)
                except Exception as err:  # noqa: BLE001 (the records are on disk; --resume finishes the rest)
                    print(f"\nthe summary could not be written: {err}", file=sys.stderr, flush=True)

            # in its own thread, so that a second signal still stops at once if it hangs
            finisher = threading.Thread(target=finish, name="jaxgrasp-interrupt-path", daemon=True)
            finisher.start()
            while finisher.is_alive():
                sig = self._next_signal(_POLL)
                if sig == 0:
                    finisher.join()
                    return
                if sig:
                    self._stop_now(sig)
        self._end(signum)

    def _stop_now(self, signum: int) -> None:
        print(f"\n{signal.Signals(signum).name} again: stopping now (--resume repairs the outputs)",
              file=sys.stderr, flush=True)
        os._exit(exit_status_of_signal(signum))

    def _end(self, signum: int) -> None:
        if self.claim_ending():
            with contextlib.suppress(Exception):
                self.farewell(signum)
        else:  # the main thread is printing it and ending the process: give it a moment
            time.sleep(self.grace)
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(exit_status_of_signal(signum))


_guard: ExitGuard | None = None


def active_guard() -> ExitGuard | None:
    """The process's :class:`ExitGuard`, when :func:`exit_guard` is in force."""
    return _guard


@contextlib.contextmanager
def exit_guard(farewell: Callable[[int], None], grace: float = GRACE_SECONDS) -> Iterator[ExitGuard | None]:
    """End the process within about ``grace`` seconds of SIGINT or SIGTERM, whatever runs.

    For a command's process only (it may call ``os._exit``): in the main thread, the
    signals are handled by an :class:`ExitGuard` until the block ends; runs inside
    (:func:`stop_on_signals`) share its request. Elsewhere than the main thread, nothing
    changes (None).

    Args:
      farewell: ``farewell(signum)`` prints the last line when the watcher ends the process.
      grace: seconds a run has to reach its safe point.
    """
    global _guard
    if threading.current_thread() is not threading.main_thread() or _guard is not None:
        yield _guard
        return
    guard = ExitGuard(farewell, grace)
    guard._read_fd, guard._write_fd = os.pipe()
    os.set_blocking(guard._write_fd, False)
    old_fd = signal.set_wakeup_fd(guard._write_fd, warn_on_full_buffer=False)
    old = {s: signal.signal(s, guard.handle) for s in _SIGNALS}
    watcher = threading.Thread(target=guard._watch, name="jaxgrasp-interrupts", daemon=True)
    _guard = guard
    watcher.start()
    try:
        yield guard
    finally:
        _guard = None
        for s, handler in old.items():
            signal.signal(s, handler)
        signal.set_wakeup_fd(old_fd)
        with contextlib.suppress(OSError):
            os.write(guard._write_fd, b"\0")  # the watcher's cue to end
        watcher.join(timeout=5.0)
        if not watcher.is_alive():
            os.close(guard._read_fd)
        os.close(guard._write_fd)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Turn SIGINT and SIGTERM into a :class:`StopRequest` for the duration of the block.

    Signal handlers can only be set in the main thread; elsewhere the request never fires
    and the signals keep their handlers. The old handlers come back on exit. Under
    :func:`exit_guard` the guard's request is used (:meth:`StopRequest.abandon_with`
    names the run's interrupt path).
    """
    if threading.current_thread() is not threading.main_thread():
        yield StopRequest()
        return
    guard = _guard
    if guard is not None:
        with guard.run() as request:
            yield request
        return
    request = StopRequest()
    old = {s: signal.signal(s, request.handle) for s in _SIGNALS}
    try:
        yield request
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
