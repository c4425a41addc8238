"""The track step of a run: one ``regrasp.track`` call per chunk over all recordings, with
the bucket, the carry and the timings kept from chunk to chunk."""
from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
import warnings
from typing import Iterator, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..boundary import MAX_BUCKET, Boundary, bucket_for, pad_boundaries
from ..certified import solver_for, track_exact
from ..regrasp import TrackCarry, TrackConfig, initial_carry, track
from ..vision import SegmentParams
from .options import PipelineWarning, TrackOptions
from .chunk import ChunkFrame, ChunkResult
from .recording import RecordingRun, segment_gray

#: What the compile line says it takes (measured: docs/performance.md, "Compilation").
COMPILE_HINT = "about 5-15 s on a 2-core CPU"


class ChunkTracker:
    """The track step: one ``regrasp.track`` call per chunk, over all recordings, with the
    bucket, the carry and the timings kept from chunk to chunk.

    Args:
      n_recordings: S.
      chunk_frames: T, the frames per recording in a call.
      opts: the run's options.
      tracking: the warm-frame policy (``regrasp.TrackConfig``).
      params: the segmentation settings (to segment a resumed recording's last frame again).
    """

    def __init__(self, n_recordings: int, chunk_frames: int, opts: TrackOptions, tracking: TrackConfig,
                 params: SegmentParams):
        self.shape = (n_recordings, chunk_frames)
        self.opts, self.tracking, self.params = opts, tracking, params
        self.key = jax.random.key(opts.seed)
        # every recording draws from stream 0 of the key, as when tracked alone: its answer
        # does not depend on the recordings batched with it (nor on a Ray task's share)
        self.streams = np.zeros(n_recordings, np.int32)
        self.bucket = opts.bucket
        self.carry: TrackCarry | None = None  # host (numpy) arrays, cheap to edit between chunks
        self.offset = 0
        self.compiled: set = set()
        self.noticed = False  # the compile notice was printed
        self.ga_seconds = 0.0
        self.compile_by_program: dict[str, float] = {}  # "<solver> bucket <B>": seconds
        self.compiling: tuple[str, float] | None = None  # (program, start) of a compile under way
        self.chunks = self.padded_slots = 0

    def track(self, runs: Sequence[RecordingRun], chunks: Sequence[list[ChunkFrame]]) -> ChunkResult | None:
        """Track the ok frames of one chunk of every recording.

        Args:
          runs: the recordings' runs (for the resume step).
          chunks: each recording's chunk (:meth:`RecordingRun.read_chunk`).

        Returns:
          The :class:`ChunkResult`, or None when no frame is ok.
        """
        oks = [[item.boundary.boundary for item in chunk if item.kind == "ok"] for chunk in chunks]
        if not any(oks):
            return None
        n_seq, n_frames = self.shape
        self._fit_bucket(max(int(b.count) for ok in oks for b in ok))
        frames = self._stack(oks)
        if self.carry is None:
            self.carry = _to_host(initial_carry(frames))
        self.carry = self.seed_resumed(self.carry, runs, [bool(ok) for ok in oks])
        lengths = np.asarray([len(ok) for ok in oks], np.int32)
        had_grasp = np.asarray(self.carry.have_prev).copy()
        # recordings with nothing to track in this chunk must not make frame 0 of the
        # others cold (track cold-starts frame 0 when a carry has no grasp): mark them,
        # and restore after (their carry does not change: length 0)
        idle = (lengths == 0) & ~had_grasp
        carry = self.carry._replace(have_prev=had_grasp | idle) if idle.any() else self.carry
        cold_first = self.opts.warm and not bool(np.all(carry.have_prev))
        if solver_for(self.opts.solver, self.bucket) == "exact":
            return self._prove(frames, lengths, carry, idle, had_grasp, cold_first)
        # one program a bucket: the GA always gathers the graspable mask (the answer is the same)
        self._compile((n_seq, n_frames, self.bucket), frames, lengths, carry)
        t0 = time.perf_counter()
        out = track(frames, self.opts.config, self.key, warm=self.opts.warm, tracking=self.tracking,
                    refine=self.opts.refine, lengths=lengths, carry=carry, frame_offset=self.offset,
                    streams=self.streams, graspable_mask=True)
        jax.block_until_ready(out)
        wall = time.perf_counter() - t0
        self.ga_seconds += wall
        self.chunks += 1
        self.offset += n_frames
        self.padded_slots += n_seq * n_frames - int(lengths.sum())
        tracked = jax.tree_util.tree_map(np.asarray, out._replace(carry=None))
        self.carry = _to_host(out.carry)
        if idle.any():
            self.carry = self.carry._replace(have_prev=np.where(idle, False, self.carry.have_prev))
        return ChunkResult(tracked, frame_seconds(tracked.grasp.generations, lengths, wall), had_grasp, cold_first)

    def _prove(self, frames: Boundary, lengths: np.ndarray, carry: TrackCarry, idle: np.ndarray,
               had_grasp: np.ndarray, cold_first: bool) -> ChunkResult:
        """The track step with the exact solver: every frame's proven optimum, each proof
        warm-started from the previous frame's (``certified.track_exact``); a frame's time
        is its own proof's. A bucket's programs are compiled first, on a cold and a warm proof
        of the chunk's first frame, timed as compile (not as a frame's)."""
        if ("exact", self.bucket) not in self.compiled:
            s = int(np.argmax(lengths > 0))  # the first recording with frames
            twice = jax.tree_util.tree_map(lambda x: jnp.repeat(x[s:s + 1, :1], 2, axis=1), frames)
            notice = f"compiling the proofs of a {self.bucket}-point bucket ({COMPILE_HINT})"
            with self.compile_timer(f"exact bucket {self.bucket}"), \
                    late_notice(None if self.opts.quiet or self.noticed else notice) as said:
                track_exact(twice, self.opts.config, warm=self.opts.warm, mapping=self.tracking.mapping)
            self.noticed = self.noticed or said.is_set()
            self.compiled.add(("exact", self.bucket))
        t0 = time.perf_counter()
        tracked, certs = track_exact(frames, self.opts.config, warm=self.opts.warm, lengths=lengths, carry=carry,
                                     mapping=self.tracking.mapping)
        wall = time.perf_counter() - t0
        seconds = np.array([[0.0 if c is None else c.seconds for c in row] for row in certs])
        self.ga_seconds += wall
        self.chunks += 1
        self.offset += self.shape[1]
        self.padded_slots += self.shape[0] * self.shape[1] - int(lengths.sum())
        self.carry = _to_host(tracked.carry)
        if idle.any():
            self.carry = self.carry._replace(have_prev=np.where(idle, False, self.carry.have_prev))
        return ChunkResult(tracked._replace(carry=None), seconds, had_grasp, cold_first, "exact", certs)

    def _fit_bucket(self, need: int) -> None:
        """A bucket for ``need`` points: with room for the object to grow (a new bucket
        recompiles), within MAX_BUCKET; a carried boundary follows a grown bucket."""
        roomy = max(bucket_for(need), min(bucket_for(int(math.ceil(need * 1.25))), MAX_BUCKET))
        if self.bucket is None:
            self.bucket = roomy
        elif need > self.bucket:
            old, self.bucket = self.bucket, roomy
            if not self.opts.quiet:
                warnings.warn(f"a boundary of {need} points exceeds the bucket {old}: re-padding to {self.bucket} "
                              "(one more compilation)", PipelineWarning, stacklevel=3)
            if self.carry is not None:
                self.carry = self.carry._replace(boundary=self.carry.boundary.repad(self.bucket))

    def _stack(self, oks: list[list[Boundary]]) -> Boundary:
        """The chunk's (S, T) batch: every recording's ok boundaries, filled up to T with
        its last one (or its carried one, or any ok one of the chunk)."""
        n_frames = self.shape[1]
        any_ok = next(ok[0] for ok in oks if ok)
        flat = []
        for si, ok in enumerate(oks):
            if ok:
                fill = ok[-1]
            elif self.carry is not None and bool(self.carry.have_prev[si]):
                fill = self.carry.boundary.select(si)
            else:
                fill = any_ok
            flat.extend(ok + [fill] * (n_frames - len(ok)))
        return pad_boundaries(flat, bucket=self.bucket, shape=self.shape)

    def seed_resumed(self, carry: TrackCarry, runs: Sequence[RecordingRun], tracks_now: list[bool]) -> TrackCarry:
        """The resume step: the carry of each recording resumed after an ok frame takes that
        frame, segmented again, and its recorded grasp (a warm start from where the last run
        stopped).

        Args:
          carry: the host carry before the chunk.
          runs: the recordings' runs.
          tracks_now: per recording, whether this chunk tracks a frame of it (otherwise its
            seed waits for a chunk that does).

        Returns:
          The carry, seeded where a resumed recording had no grasp yet.
        """
        fields = {k: np.array(v) for k, v in carry.boundary._asdict().items()}
        indices, points, have = np.array(carry.indices), np.array(carry.points), np.array(carry.have_prev)
        changed = False
        for si, run in enumerate(runs):
            if run.last_ok_gray is None or not tracks_now[si]:
                continue
            record, gray = run.last_ok_record, run.last_ok_gray
            run.last_ok_gray = None
            if have[si] or not self.opts.warm:
                continue
            fb = segment_gray(gray, self.opts, self.params, index=int(record["frame"]))
            count = int(fb.boundary.count) if fb.ok else None
            if count is None or count != record.get("points") or count > self.bucket:
                continue  # the frame no longer gives the recorded boundary: start cold
            seeded = fb.boundary.to_host().repad(self.bucket)
            for name, value in fields.items():
                value[si] = getattr(seeded, name)
            grasp = np.asarray(record["indices"], np.int32)
            indices[si] = grasp
            points[si] = np.asarray(fb.boundary.points)[grasp]
            have[si] = True
            changed = True
        return TrackCarry(Boundary(**fields), indices, points, have) if changed else carry

    def _compile(self, shape_key: tuple, frames: Boundary, lengths: np.ndarray, carry: TrackCarry) -> None:
        """Compile a new shape on a one-generation run, so that its time is not the GA's."""
        if shape_key in self.compiled:
            return
        n_seq, n_frames = self.shape
        notice = (f"compiling the GA for chunks of {n_frames} frame{'s' * (n_frames > 1)}"
                  f"{f' x {n_seq} recordings' if n_seq > 1 else ''} of a {self.bucket}-point bucket "
                  f"({COMPILE_HINT})")
        one_generation = self.tracking.replace(warm_max_generations=1, warm_stall_generations=1)
        # said once a run, and only when a compile takes long enough to be noticed (not a cached one)
        with self.compile_timer(f"ga bucket {self.bucket}"), \
                late_notice(None if self.opts.quiet or self.noticed else notice) as said:
            jax.block_until_ready(track(frames, self.opts.config.replace(max_generations=1, stall_generations=1),
                                        self.key, warm=self.opts.warm, tracking=one_generation,
                                        refine=self.opts.refine, lengths=lengths, carry=carry,
                                        frame_offset=self.offset, streams=self.streams, graspable_mask=True))
        self.noticed = self.noticed or said.is_set()
        self.compiled.add(shape_key)

    @contextlib.contextmanager
    def compile_timer(self, program: str) -> Iterator[None]:
        """Book the block's seconds as ``program``'s compile, also when it is interrupted (a
        summary written while it runs counts the seconds so far: ``stats``)."""
        t0 = time.perf_counter()
        self.compiling = (program, t0)
        try:
            yield
        finally:
            self.compiling = None
            self.compile_by_program[program] = self.compile_by_program.get(program, 0.0) + time.perf_counter() - t0

    @property
    def compile_seconds(self) -> float:
        """The compile seconds booked so far, all programs."""
        return sum(self.compile_by_program.values())

    def stats(self) -> dict:
        """The run's timings and shapes (summary.json); a compile under way counts its seconds so far."""
        by_program, compiling = dict(self.compile_by_program), self.compiling
        if compiling is not None:
            by_program[compiling[0]] = by_program.get(compiling[0], 0.0) + time.perf_counter() - compiling[1]
        return dict(compile_seconds=sum(by_program.values()), compile_seconds_by_program=by_program,
                    ga_seconds=self.ga_seconds, chunks=self.chunks,
                    chunk_frames=self.shape[1], bucket=self.bucket, padded_slots=self.padded_slots)


#: A compile still running after this many seconds is announced (a cached one takes less).
NOTICE_AFTER_SECONDS = 1.0


@contextlib.contextmanager
def late_notice(message: str | None, after: float = NOTICE_AFTER_SECONDS, file=None) -> Iterator[threading.Event]:
    """Print ``message`` on stderr (or ``file``) if the block still runs ``after`` seconds
    in (a timer thread: the block may be a compile that holds the main thread).

    Args:
      message: the line; None prints nothing.
      after: seconds before it is printed.
      file: where (default ``sys.stderr`` at the time).

    Yields:
      An event, set once the line was printed.
    """
    said = threading.Event()
    if message is None:
        yield said
        return

    def say():
        print(message, file=file or sys.stderr, flush=True)
        said.set()

    timer = threading.Timer(after, say)
    timer.daemon = True
    timer.start()
    try:
        yield said
    finally:
        timer.cancel()
        if timer.is_alive():  # printing right now: let the line finish before the block's next one
            timer.join(1.0)


def _to_host(carry: TrackCarry) -> TrackCarry:
    return jax.tree_util.tree_map(np.asarray, carry)


def frame_seconds(generations: np.ndarray, lengths: np.ndarray, wall: float) -> np.ndarray:
    """(S, T) the call's time split over its frames by their generations (padded frames get
    none), so that the frames' seconds add up to the call's.

    >>> frame_seconds(np.array([[3, 1], [4, 9]]), np.array([2, 1]), 1.6).round(2).tolist()
    [[0.6, 0.2], [0.8, 0.0]]
    """
    gens = generations.astype(np.float64)
    real = np.arange(gens.shape[1])[None, :] < lengths[:, None]
    gens = np.where(real, gens, 0.0)
    return wall * gens / max(float(gens.sum()), 1.0)
