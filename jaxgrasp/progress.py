"""The progress bar of a tracking run, on stderr."""
from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]

_WIDTH = 24


class ProgressBar:
    """A one-line progress bar on stderr, redrawn in place on a terminal; elsewhere (a log
    file, a pipe) a plain line at most every 5 s.

    Args:
      total: the frames expected, or None when unknown (no bar, no ETA).
      tty: draw in place (default: whether stderr is a terminal).
      quiet: count but print nothing.
    """

    def __init__(self, total: int | None, *, tty: bool | None = None, quiet: bool = False):
        self.total = total
        self.quiet = quiet
        self.tty = bool(tty) if tty is not None else sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.excluded = 0.0
        self.done = self.ok = self.failed = self.infeasible = 0
        self._last = 0.0

    def exclude(self, seconds: float) -> None:
        """Leave ``seconds`` (a compilation) out of the frame rate and the time left: the
        frames after it run at the rate measured without it."""
        self.excluded += max(0.0, float(seconds))

    def update(self, ok: int = 0, failed: int = 0, infeasible: int = 0, final: bool = False) -> None:
        """Count finished frames and redraw when it is time (always when ``final``): ``ok``
        frames with a grasp, of which ``infeasible`` are not feasible, and ``failed``."""
        self.done += ok + failed
        self.ok += ok - infeasible
        self.failed += failed
        self.infeasible += infeasible
        if self.quiet:
            return
        now = time.perf_counter()
        if not final and now - self._last < (0.1 if self.tty else 5.0):
            return
        self._last = now
        rate = self.done / max(now - self.t0 - self.excluded, 1e-9)
        tail = f" {self.done}" + (f"/{self.total}" if self.total else "") + f" frames  {rate:5.1f} fps  ok {self.ok}"
        tail += f"  infeasible {self.infeasible}" if self.infeasible else ""
        tail += f"  failed {self.failed}" if self.failed else ""
        if self.total:
            frac = min(1.0, self.done / self.total)
            bar = "#" * int(_WIDTH * frac) + "-" * (_WIDTH - int(_WIDTH * frac))
            left = (self.total - self.done) / rate if rate > 0 and self.done < self.total else 0.0
            line = f"[{bar}] {100 * frac:3.0f}%" + tail + (f"  ETA {left:4.0f} s" if not final else "")
        else:
            line = "tracking" + tail
        if self.tty:
            print("\r" + line.ljust(100)[:118], end="\n" if final else "", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)
