"""Interrupts of a run: SIGINT and SIGTERM become a request to stop at the next safe point.

Python's default SIGINT raises ``KeyboardInterrupt`` at whatever bytecode runs, which may
be inside JAX's tracing or compilation: the process then segfaults at exit, in JAX's
cache clean-up. During a run, both signals only set a flag instead; the run checks it
between frames and between compiled calls (:meth:`StopRequest.check`), finishes its
outputs and stops. A second signal stops at once (``os._exit``): records already written
stay, and ``--resume`` repairs the rest.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator

__all__ = ["Interrupted", "StopRequest", "exit_status_of_signal", "stop_on_signals"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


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
    :func:`stop_on_signals`, read by the run)."""

    def __init__(self):
        self.signum: int | None = None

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
def stop_on_signals() -> Iterator[StopRequest]:
    """Turn SIGINT and SIGTERM into a :class:`StopRequest` for the duration of the block.

    Signal handlers can only be set in the main thread; elsewhere the request never fires
    and the signals keep their handlers. The old handlers come back on exit.
    """
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    old = {s: signal.signal(s, request.handle) for s in _SIGNALS}
    try:
        yield request
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
