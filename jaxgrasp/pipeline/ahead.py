"""Programs compiled ahead, in the background: a recording whose object nears the size of
its bucket has the next bucket's program compiled while its chunks go on, so that the chunk
that outgrows the bucket does not wait for a compile (issue 26, item 3)."""
from __future__ import annotations

import math
import threading
import time
from typing import Callable, Hashable, Sequence

import numpy as np

from ..boundary import MAX_BUCKET, bucket_for

#: A recording whose boundary fills more than this share of its bucket has the next
#: bucket's program compiled ahead (a new bucket leaves room for 25% more points, so an
#: object that grows reaches this share chunks before it outgrows the bucket).
AHEAD_SHARE = 0.85


def next_bucket(bucket: int) -> int:
    """The bucket a recording outgrowing ``bucket`` by a point moves to (room for 25% more,
    as ``ChunkTracker``'s first bucket), within MAX_BUCKET.

    >>> next_bucket(128), next_bucket(384)
    (192, 512)
    """
    return min(bucket_for(int(math.ceil((bucket + 1) * 1.25))), MAX_BUCKET)


#: ... or whose boundary, growing as over its last chunk, outgrows the bucket within this
#: many seconds of tracking (about twice a program's compile on a 2-core CPU).
AHEAD_SECONDS = 30.0


def nears(need: int, bucket: int, growth: float = 0.0, chunk_seconds: float = 0.0) -> bool:
    """Whether a boundary of ``need`` points nears ``bucket`` (and a larger one exists):
    past AHEAD_SHARE of it, or outgrowing it within AHEAD_SECONDS at ``growth`` points a
    chunk of ``chunk_seconds``.

    >>> nears(100, 128), nears(110, 128), nears(1900, MAX_BUCKET)
    (False, True, False)
    >>> nears(150, 256, growth=2, chunk_seconds=2.0), nears(150, 256, growth=10, chunk_seconds=0.5)
    (False, True)
    """
    if bucket >= MAX_BUCKET:
        return False
    soon = growth > 0 and (bucket - need) / growth * chunk_seconds < AHEAD_SECONDS
    return need > AHEAD_SHARE * bucket or soon


def growth_rate(frames: Sequence[int], counts: Sequence[int], z: float = 2.0) -> float:
    """A lower bound on the points a frame a boundary grows by: the least-squares slope of
    ``counts`` over the frame numbers ``frames``, less ``z`` standard errors (0 when that is
    not positive, or from fewer than 4 frames), so that a still object's noise pads nothing.

    >>> growth_rate(range(8), [100, 102, 104, 106, 108, 110, 112, 114])
    2.0
    >>> growth_rate(range(8), [100, 103, 99, 101, 102, 98, 101, 100]), growth_rate([0, 1], [100, 140])
    (0.0, 0.0)
    """
    t, n = np.asarray(frames, float), np.asarray(counts, float)
    if len(t) < 4 or np.ptp(t) == 0:
        return 0.0
    tc = t - t.mean()
    sxx = float(tc @ tc)
    slope = float(tc @ (n - n.mean())) / sxx
    resid = n - n.mean() - slope * tc
    se = math.sqrt(float(resid @ resid) / (len(t) - 2) / sxx)
    return max(0.0, slope - z * se)


#: The frames ahead a growing object of a recording of unknown length (a camera) is padded
#: for, before the run has timed a compile and a frame (two compiles of the default GA's
#: tracking on a 2-core CPU: 2 x ~9 s at ~15 ms a frame).
AHEAD_FRAMES = 1024
#: ... and once it has: this many of its own compiles' worth of frames (a compile in the
#: background, beside the frames, takes longer than one that stops them).
AHEAD_COMPILES = 2.0


def growth_horizon(frames_left: int | None, compile_seconds: float | None = None,
                   frame_seconds: float | None = None) -> float:
    """The frames a new bucket must hold a growing object for: the rest of its recording
    when that is known (a compile ahead, in the background, slows the frames beside it 5-10x
    on a 2-core CPU, while a larger bucket costs a GA frame 1.0-1.25x: docs/performance.md,
    "Padding a growing object ahead"); else AHEAD_COMPILES compiles' worth of frames at the
    run's measured ``compile_seconds`` and ``frame_seconds``, so that the next bucket's
    compile can finish in the background in time; never fewer than AHEAD_FRAMES (a run's
    compiles may have been cache loads, and the next bucket's program a full compile).

    >>> growth_horizon(None), growth_horizon(3000), growth_horizon(None, 9.0, 0.015), growth_horizon(None, 1.0, 0.015)
    (1024, 3000, 1200.0, 1024)
    """
    if frames_left is not None:
        return frames_left
    measured = compile_seconds is not None and frame_seconds is not None and frame_seconds > 0
    return max(AHEAD_FRAMES, AHEAD_COMPILES * compile_seconds / frame_seconds) if measured else AHEAD_FRAMES


#: A boundary is padded for its growth to at most this many times its points (an object
#: entering the frame grows fast at first: its linear growth is not its future).
AHEAD_MAX_GROWTH = 4.0


def padded_need(need: int, rate: float, horizon: float) -> int:
    """The points a bucket needs to hold a boundary of ``need`` points growing ``rate``
    points a frame for ``horizon`` frames, at most AHEAD_MAX_GROWTH times ``need``.

    >>> padded_need(127, 0.5, 352), padded_need(127, 0.0, 1024), padded_need(50, 30.0, 1000)
    (303, 127, 200)
    """
    grown = need + math.ceil(max(rate, 0.0) * max(horizon, 0.0))
    return int(min(grown, math.ceil(need * AHEAD_MAX_GROWTH)))


class AheadCompiler:
    """Compiles in daemon threads, one a program, each started at most once a run.

    A program is named by a key (what the tracker's ``compiled`` set holds) and a label
    (its ``compile_seconds_by_program`` name). The caller that needs it :meth:`wait`s: at
    once when the thread is done, else for the rest of its compile. A compile ahead that
    fails is the caller's to do again (the error is kept in ``errors``).
    """

    def __init__(self) -> None:
        self.running: dict[Hashable, threading.Thread] = {}
        self.done: set = set()
        self.seconds: dict[str, float] = {}  # label -> seconds of the thread's compile
        self.errors: list[str] = []

    def start(self, key: Hashable, label: str, compile_fn: Callable[[], object]) -> bool:
        """Run ``compile_fn`` in a thread unless ``key`` was started before; True if started."""
        if key in self.running or key in self.done:
            return False

        def work() -> None:
            t0 = time.perf_counter()
            try:
                compile_fn()
            except Exception as err:  # noqa: BLE001 (the chunk that needs it compiles it, and raises)
                self.errors.append(f"{label}: {type(err).__name__}: {err}")
            else:
                self.done.add(key)
            finally:
                self.seconds[label] = self.seconds.get(label, 0.0) + time.perf_counter() - t0

        thread = threading.Thread(target=work, name=f"jaxgrasp compile ahead: {label}", daemon=True)
        self.running[key] = thread
        thread.start()
        return True

    def wait_all(self) -> None:
        """Wait for every compile still running (a run's end: a daemon thread left inside
        XLA when the interpreter exits can abort the process)."""
        for key in list(self.running):
            self.wait(key)

    def wait(self, key: Hashable) -> bool:
        """Wait for ``key``'s thread, if one runs; True when its program is compiled."""
        thread = self.running.pop(key, None)
        while thread is not None and thread.is_alive():
            thread.join(0.1)  # (short joins: a signal's handler runs between them)
        return key in self.done
