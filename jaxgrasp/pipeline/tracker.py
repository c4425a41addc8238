"""The track step of a run: per chunk, one ``regrasp.track`` call for each bucket its
recordings need, with each recording's bucket and carry, and the timings, kept from chunk
to chunk."""
from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
import warnings
from typing import Iterator, Sequence

import jax
import numpy as np

from ..boundary import BUCKET_MULTIPLE, MAX_BUCKET, Boundary, bucket_for, pad_boundaries
from ..certified import Certificate, ProofTooLarge, check_provable, solver_for, track_exact
from ..choices import MAX_EXHAUSTIVE_BUCKET
from ..friction.track import FrictionGrasp, frame_step, grasp_stack, hold_or_move, mapped_grasp, plan_frame, \
    travel_between
from ..regrasp import TrackCarry, TrackConfig, TrackResult, compile_track, initial_carry, track
from ..vision import SegmentParams
from .options import PipelineWarning, TrackOptions
from .ahead import AheadCompiler, growth_horizon, growth_rate, nears, next_bucket, padded_need
from .chunk import ChunkFrame, ChunkResult
from .recording import RecordingRun, segment_gray

#: The recent frames a recording's growth rate is fitted to (``ahead.growth_rate``).
GROWTH_WINDOW = 256

#: What the compile line says it takes (measured: docs/performance.md, "Compilation").
COMPILE_HINT = "about 5-15 s on a 2-core CPU"


class ChunkTracker:
    """The track step: per chunk, one ``regrasp.track`` call for each bucket the recordings
    need (recordings of one bucket batched together), with each recording's bucket and
    carry kept from chunk to chunk.

    Every recording has its own bucket, the one it gets tracked alone: a small object is
    not padded to a large one's (a frame costs what it costs alone), and its records are
    the same whatever it is tracked with.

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
        self.buckets: list[int | None] = [opts.bucket] * n_recordings
        # per recording, host (numpy) arrays with a leading axis of 1, cheap to edit between chunks
        self.carries: list[TrackCarry | None] = [None] * n_recordings
        self.compiled: set = set()
        self.noticed = False  # the compile notice was printed
        self.ga_seconds = 0.0
        self.compile_by_program: dict[str, float] = {}  # "<solver> bucket <B>": seconds
        self.compiling: tuple[str, float] | None = None  # (program, start) of a compile under way
        self.chunks = self.padded_slots = 0
        self.ahead = AheadCompiler()  # the next bucket's programs, while the chunks go on
        self.from_ahead: list[str] = []  # the programs a chunk found compiled ahead
        # each recording's (frame number, points) of its last GROWTH_WINDOW ok frames: its growth rate
        self.counts: list[list[tuple[int, int]]] = [[] for _ in range(n_recordings)]
        self.ahead_buckets: list[int | None] = [None] * n_recordings  # the bucket compiled ahead for each
        self.frame_seconds: float | None = None  # the last chunk's seconds a recording's frame (the growth horizon's)

    @property
    def bucket(self) -> int | None:
        """The largest bucket of the run's recordings (None before the first boundary)."""
        known = [b for b in self.buckets if b is not None]
        return max(known) if known else None

    def track(self, runs: Sequence[RecordingRun], chunks: Sequence[list[ChunkFrame]],
              frames_left: Sequence[int | None] | None = None) -> ChunkResult | None:
        """Track the ok frames of one chunk of every recording.

        Args:
          runs: the recordings' runs (for the resume step).
          chunks: each recording's chunk (:meth:`RecordingRun.read_chunk`).
          frames_left: per recording, the frames after this chunk (None: not known): no
            program is compiled ahead for a recording that ends before it could use it.

        Returns:
          The :class:`ChunkResult` (rows of recordings without an ok frame zero), or None
          when no frame is ok.
        """
        oks = [[item.boundary.boundary for item in chunk if item.kind == "ok"] for chunk in chunks]
        if not any(oks):
            return None
        numbers = [[item.number for item in chunk if item.kind == "ok"] for chunk in chunks]
        needs = [max((int(b.count) for b in ok), default=0) for ok in oks]
        left = list(frames_left) if frames_left is not None else [None] * len(chunks)
        for si, ok in enumerate(oks):
            self.counts[si] = (self.counts[si] + [(n, int(b.count)) for n, b in zip(numbers[si], ok)])[-GROWTH_WINDOW:]
        rates = [growth_rate(*zip(*c)) if c else 0.0 for c in self.counts]
        groups: dict[int, list[int]] = {}  # bucket -> the recordings tracked at it, in order
        for si, ok in enumerate(oks):
            if ok:
                self._fit_bucket(si, needs[si], rates[si], left[si])
                groups.setdefault(self.buckets[si], []).append(si)
        parts = [(members, self._track_group(bucket, [oks[si] for si in members], [numbers[si] for si in members],
                                             [runs[si] for si in members], members, [left[si] for si in members],
                                             [needs[si] for si in members], [rates[si] for si in members]))
                 for bucket, members in sorted(groups.items())]
        # a recording's frame takes the chunk's calls' time over its frames (all groups run in turn)
        self.frame_seconds = sum(float(part.frame_seconds.sum()) for _, part in parts) / max(len(ok) for ok in oks)
        self.chunks += 1
        return _merge(parts, self.shape)

    def _track_group(self, bucket: int, oks: list[list[Boundary]], numbers: list[list[int]],
                     runs: list[RecordingRun], members: list[int], left: list[int | None], needs: list[int],
                     rates: list[float]) -> ChunkResult:
        """One call for the recordings ``members`` of one bucket (their ok boundaries and
        those frames' numbers); their carries move on. A frame's key is folded with its
        number in its recording: the same in a resumed run, or after a failed frame."""
        n_frames = self.shape[1]
        frames = self._stack(oks, bucket)
        numbers = np.asarray([n + [n[-1]] * (n_frames - len(n)) for n in numbers], np.int32)  # padding: dropped
        fresh = _to_host(initial_carry(frames, self.opts.grasp_problem.fingers))
        rows = [self.carries[si] if self.carries[si] is not None else _select(fresh, j) for j, si in enumerate(members)]
        carry = self.seed_resumed(_concat(rows), runs, bucket)
        lengths = np.asarray([len(ok) for ok in oks], np.int32)
        had_grasp = np.asarray(carry.have_prev).copy()
        self.padded_slots += len(members) * n_frames - int(lengths.sum())
        check_provable(solver_for(self.opts.solver, bucket, self.opts.auto_max_points), bucket,
                       self.opts.grasp_problem.fingers, max(needs))
        if self.opts.frictional:
            part, carry = self._friction(bucket, frames, numbers, lengths, carry, had_grasp)
        elif solver_for(self.opts.solver, bucket) == "exact":
            part, carry = self._prove(bucket, frames, lengths, carry, had_grasp)
        else:
            part, carry = self._ga(bucket, frames, numbers, lengths, carry, had_grasp)
        wall = float(part.frame_seconds.sum())  # the frames' time, without a compile
        for j, si in enumerate(members):
            self.carries[si] = _select(carry, j)
        growth = [rate * n_frames for rate in rates]  # points a chunk, a lower bound
        near = [j for j, need in enumerate(needs) if nears(need, bucket, growth[j], wall)
                and _may_outgrow(bucket - need, growth[j], left[j], n_frames)
                and (self.ahead_buckets[members[j]] or 0) <= bucket]  # (one compile ahead a bucket)
        if near:
            nxt = self._ahead_target(bucket, [needs[j] for j in near], [rates[j] for j in near], [left[j] for j in near])
            if self._compile_ahead(bucket, nxt, near, [oks[j] for j in near], numbers, lengths, carry):
                for j in near:
                    self.ahead_buckets[members[j]] = nxt
        return part

    def _ahead_target(self, bucket: int, needs: list[int], rates: list[float], left: list[int | None]) -> int:
        """The bucket compiled ahead for recordings of ``bucket`` nearing its size: the one
        each would be padded to on outgrowing it (at least ``ahead.next_bucket``), within
        what the room to grow may take them to."""
        padded = [self._padded_bucket(need, rate, frames) for need, rate, frames in zip(needs, rates, left)]
        return min(max([next_bucket(bucket)] + padded), self._largest(max(needs)))

    def _compile_ahead(self, bucket: int, nxt: int, near: list[int], oks: list[list[Boundary]], numbers: np.ndarray,
                       lengths: np.ndarray, carry: TrackCarry) -> bool:
        """The recordings ``near`` of this call (their ok boundaries ``oks``), whose boundaries
        near the bucket's size: compile the program of the bucket ``nxt`` for them in the
        background (``ahead.AheadCompiler``), on arguments made as a chunk's are (arrays of
        another kind would miss the compiled program). True when that program is compiled
        or compiling."""
        if nxt <= bucket:
            return False  # (at the largest bucket already)
        try:
            check_provable(solver_for(self.opts.solver, nxt, self.opts.auto_max_points), nxt,
                           self.opts.grasp_problem.fingers)
        except ProofTooLarge:
            return False  # no program to compile: a chunk that needs that bucket is refused
        rows = np.asarray(near)
        grown = self._stack(oks, nxt)
        grown_carry = jax.tree_util.tree_map(lambda x: np.asarray(x)[rows], carry)
        grown_carry = grown_carry._replace(boundary=grown_carry.boundary.repad(nxt))
        if self.opts.frictional:
            solver = solver_for(self.opts.solver, nxt, self.opts.auto_max_points)
            key, compile_fn = ("friction", solver, nxt), self._friction_warmup(grown, solver)
        elif solver_for(self.opts.solver, nxt) == "exact":
            key, compile_fn = ("exact", nxt), self._proof_warmup(grown)
        else:
            key = ("ga", len(near), self.shape[1], nxt)
            compile_fn = self._ga_warmup(grown, numbers[rows], lengths[rows], grown_carry)
        if key not in self.compiled:  # (else another recording's program already)
            self.ahead.start(key, f"{key[0]} bucket {nxt}", compile_fn)
        return True

    def _stack(self, oks: list[list[Boundary]], bucket: int) -> Boundary:
        """The (len(oks), T) batch at ``bucket``: each recording's ok boundaries, filled up
        to T with its last one (the fill is padding: ``lengths`` drops it)."""
        n_frames = self.shape[1]
        return pad_boundaries([b for ok in oks for b in ok + [ok[-1]] * (n_frames - len(ok))], bucket=bucket,
                              shape=(len(oks), n_frames))

    def _ga(self, bucket: int, frames: Boundary, numbers: np.ndarray, lengths: np.ndarray, carry: TrackCarry,
            had_grasp: np.ndarray) -> tuple[ChunkResult, TrackCarry]:
        """The GA's track call; a frame's time is its share of the call by its generations."""
        # one program a bucket: the GA always gathers the graspable mask (the answer is the same)
        self._compile(frames, numbers, lengths, carry)
        t0 = time.perf_counter()
        out = track(frames, self.opts.config, self.key, warm=self.opts.warm, tracking=self.tracking,
                    refine=self.opts.refine, lengths=lengths, carry=carry, frame_numbers=numbers,
                    streams=np.zeros(len(lengths), np.int32), graspable_mask=True)
        jax.block_until_ready(out)
        wall = time.perf_counter() - t0
        self.ga_seconds += wall
        tracked = jax.tree_util.tree_map(np.asarray, out._replace(carry=None))
        seconds = frame_seconds(tracked.grasp.generations, lengths, wall)
        return ChunkResult(tracked, seconds, had_grasp, ["ga"] * len(lengths)), _to_host(out.carry)

    def _prove(self, bucket: int, frames: Boundary, lengths: np.ndarray, carry: TrackCarry, had_grasp: np.ndarray
               ) -> tuple[ChunkResult, TrackCarry]:
        """The track call with the exact solver: every frame's proven optimum, each proof
        warm-started from the previous frame's (``certified.track_exact``); a frame's time
        is its own proof's. A bucket's programs are compiled first, on a cold and a warm proof
        of the first recording's first frame, timed as compile (not as a frame's)."""
        self._compile_once(("exact", bucket), f"exact bucket {bucket}",
                           f"compiling the proofs of a {bucket}-point bucket ({COMPILE_HINT})",
                           self._proof_warmup(frames))
        t0 = time.perf_counter()
        tracked, certs = track_exact(frames, self.opts.config, warm=self.opts.warm, lengths=lengths, carry=carry,
                                     mapping=self.tracking.mapping)
        self.ga_seconds += time.perf_counter() - t0
        seconds = np.array([[0.0 if c is None else c.seconds for c in row] for row in certs])
        part = ChunkResult(jax.tree_util.tree_map(np.asarray, tracked._replace(carry=None)), seconds, had_grasp,
                           ["exact"] * len(lengths), certs)
        return part, _to_host(tracked.carry)

    def _friction(self, bucket: int, frames: Boundary, numbers: np.ndarray, lengths: np.ndarray, carry: TrackCarry,
                  had_grasp: np.ndarray) -> tuple[ChunkResult, TrackCarry]:
        """The frictional problem, frame by frame (``friction.track.plan_frame``): the GA
        warm-started from the carried grasp mapped onto the frame, or the proof; a frame's
        time is its own solve's. A bucket's program is compiled first, on the first frame,
        timed as compile."""
        problem, solver = self.opts.problem, solver_for(self.opts.solver, bucket, self.opts.auto_max_points)
        host = jax.tree_util.tree_map(np.asarray, frames)
        self._compile_once(("friction", solver, bucket), f"friction {solver} bucket {bucket}",
                           f"compiling the frictional {'proof' if solver == 'exact' else 'GA'} of {problem.fingers} "
                           f"fingers for a {bucket}-point bucket ({COMPILE_HINT})", self._friction_warmup(host, solver))
        n_seq, n_frames, k = len(lengths), self.shape[1], problem.fingers
        boundary = {name: np.array(v) for name, v in carry.boundary._asdict().items()}
        indices, points, have = np.array(carry.indices), np.array(carry.points), np.array(carry.have_prev)
        grid: list[list[FrictionGrasp | None]] = [[None] * n_frames for _ in range(n_seq)]
        seconds, total = np.zeros((n_seq, n_frames)), np.zeros((n_seq, n_frames))
        travel, mapped = np.zeros((n_seq, n_frames, k)), np.zeros((n_seq, n_frames, k), np.int32)
        previous, warm = np.zeros((n_seq, n_frames), bool), np.zeros((n_seq, n_frames), bool)
        certs = [[None] * n_frames for _ in range(n_seq)] if solver == "exact" else None
        for si in range(n_seq):
            for t in range(int(lengths[si])):
                b = Boundary(**{name: v[si, t] for name, v in host._asdict().items()})
                previous[si, t] = have[si]
                prev = (Boundary(**{name: v[si] for name, v in boundary.items()}), indices[si]) if have[si] else None
                step = frame_step(b, problem, jax.random.fold_in(self.key, int(numbers[si, t])), prev, solver=solver,
                                  config=self.opts.friction_config, warm=self.opts.warm, hold=self.opts.hold,
                                  mapping=self.tracking.mapping, map_always=True)
                if step.mapped is not None:
                    mapped[si, t] = step.mapped
                warm[si, t], seconds[si, t], g = step.warm, step.seconds, step.grasp
                if certs is not None:  # the proof's (of the optimum, a held grasp or not): every k-tuple covered
                    p = step.planned
                    certs[si][t] = Certificate(p.epsilon, -1, math.comb(int(b.count), k), float("nan"), float("nan"),
                                               p.boxes_evaluated, p.boxes, step.solve_seconds)
                grid[si][t] = g
                if g.indices.min() < 0:
                    continue  # nothing feasible (proven): the next frame starts from the grasp before
                if have[si]:
                    travel[si, t], total[si, t] = travel_between(g.points, points[si])
                for name, v in boundary.items():
                    v[si] = getattr(b, name)
                indices[si], points[si], have[si] = g.indices, g.points, True
        self.ga_seconds += float(seconds.sum())
        valid = np.arange(n_frames)[None, :] < lengths[:, None]
        tracked = TrackResult(grasp_stack(grid, k), travel, total, mapped, valid, None, np.zeros_like(valid))
        part = ChunkResult(tracked, seconds, had_grasp, [solver] * n_seq, certs, previous=previous, warm=warm)
        return part, TrackCarry(Boundary(**boundary), indices, points, have)

    def _friction_warmup(self, frames: Boundary, solver: str):
        """A frictional solve of the first recording's first frame, warm (what compiles a
        bucket's program: warm and cold frames share it)."""
        b = Boundary(**{name: np.asarray(v)[0, 0] for name, v in frames._asdict().items()})
        b = b._replace(graspable=np.ones_like(b.graspable))  # (a frame without k graspable points solves nothing)
        first = np.arange(self.opts.problem.fingers, dtype=np.int32)
        start = first if solver == "ga" else None

        def run():
            mapped_grasp(b, first, b, self.tracking.mapping)
            planned, _ = plan_frame(b, self.opts.problem, self.key, solver=solver, config=self.opts.friction_config,
                                    warm_start=start)
            if self.opts.hold is not None:  # (its feasibility test compiles too)
                hold_or_move(b, self.opts.problem, planned, first, self.opts.hold)
        return run

    def _largest(self, need: int) -> int:
        """The largest bucket the room to grow may take a boundary of ``need`` points to."""
        if self.opts.solver == "exact" and self.opts.grasp_problem.fingers == 4 and need <= MAX_EXHAUSTIVE_BUCKET:
            return MAX_EXHAUSTIVE_BUCKET  # (not past what the proof takes)
        return MAX_BUCKET

    def _padded_bucket(self, need: int, rate: float, frames_left: int | None) -> int:
        """The bucket for ``need`` points growing ``rate`` points a frame: room for 25% more,
        or for what it grows to over ``ahead.growth_horizon`` when that is more (a bucket it
        outgrows sooner than its successor can be compiled in the background would stop the
        stream for that compile), within ``_largest``; the growth's share never moves a
        recording of ``--solver auto`` from the proof to the GA."""
        compiles = [v for k, v in self.compile_by_program.items() if k != "ahead, waited for at the end"]
        compiles += list(self.ahead.seconds.values())
        horizon = growth_horizon(frames_left, max(compiles) if compiles else None, self.frame_seconds)
        largest = self._largest(need)
        roomy = max(bucket_for(need), min(bucket_for(int(math.ceil(need * 1.25))), largest))
        padded = max(roomy, min(bucket_for(padded_need(need, rate, horizon)), largest))
        solver = solver_for(self.opts.solver, roomy, self.opts.auto_max_points)
        while padded > roomy and solver_for(self.opts.solver, padded, self.opts.auto_max_points) != solver:
            padded -= BUCKET_MULTIPLE
        return padded

    def _fit_bucket(self, si: int, need: int, rate: float = 0.0, frames_left: int | None = None) -> None:
        """Recording ``si``'s bucket for ``need`` points growing ``rate`` points a frame, with
        ``frames_left`` frames after this chunk (None: not known): ``_padded_bucket``, or on
        outgrowing its bucket the one compiled ahead for it when that holds ``need``; the
        carried boundary follows it."""
        old = self.buckets[si]
        if old is None:
            self.buckets[si] = self._padded_bucket(need, rate, frames_left)
        elif need > old:
            ahead = self.ahead_buckets[si]
            if ahead is not None and old < ahead <= self._largest(need) and need <= ahead:
                roomy = ahead  # (its program was compiled ahead)
            else:
                roomy = self._padded_bucket(need, rate, frames_left)
            self.buckets[si] = roomy
            if not self.opts.quiet:
                warnings.warn(f"a boundary of {need} points exceeds the bucket {old}: re-padding to {roomy} "
                              "(one more compilation)", PipelineWarning, stacklevel=4)
            if self.carries[si] is not None:
                carry = self.carries[si]
                self.carries[si] = carry._replace(boundary=carry.boundary.repad(roomy))

    def seed_resumed(self, carry: TrackCarry, runs: Sequence[RecordingRun], bucket: int) -> TrackCarry:
        """The resume step: the carry of each recording resumed after an ok frame takes that
        frame, segmented again, and its recorded grasp (a warm start from where the last run
        stopped).

        Args:
          carry: the host carry of the recordings ``runs``, before the chunk (one row each).
          runs: recordings that each track a frame in this chunk.
          bucket: their bucket.

        Returns:
          The carry, seeded where a resumed recording had no grasp yet.
        """
        fields = {k: np.array(v) for k, v in carry.boundary._asdict().items()}
        indices, points, have = np.array(carry.indices), np.array(carry.points), np.array(carry.have_prev)
        changed = False
        for si, run in enumerate(runs):
            if run.last_ok_gray is None:
                continue
            record, gray = run.last_ok_record, run.last_ok_gray
            run.last_ok_gray = None
            if have[si] or not (self.opts.warm or self.opts.frictional):  # (frictional: travel and --hold read it)
                continue
            fb = segment_gray(gray, self.opts, self.params, index=int(record["frame"]))
            count = int(fb.boundary.count) if fb.ok else None
            if count is None or count != record.get("points") or count > bucket:
                continue  # the frame no longer gives the recorded boundary: start cold
            seeded = fb.boundary.to_host().repad(bucket)
            for name, value in fields.items():
                value[si] = getattr(seeded, name)
            grasp = np.asarray(record["indices"], np.int32)
            indices[si] = grasp
            points[si] = np.asarray(fb.boundary.points)[grasp]
            have[si] = True
            changed = True
        return TrackCarry(Boundary(**fields), indices, points, have) if changed else carry

    def close(self) -> None:
        """The end of a run: wait for the programs still compiling ahead (booked as compile
        time, "ahead, waited for at the end")."""
        if self.ahead.running:
            with self.compile_timer("ahead, waited for at the end"):
                self.ahead.wait_all()

    def _compile(self, frames: Boundary, numbers: np.ndarray, lengths: np.ndarray, carry: TrackCarry) -> None:
        """Compile a new shape's program without running it, so that its time is not the
        GA's (or wait for the compile ahead of it to finish)."""
        n_seq, n_frames, bucket = frames.points.shape[:3]
        self._compile_once(("ga", n_seq, n_frames, bucket), f"ga bucket {bucket}",
                           f"compiling the GA for chunks of {n_frames} frame{'s' * (n_frames > 1)}"
                           f"{f' x {n_seq} recordings' if n_seq > 1 else ''} of a {bucket}-point bucket "
                           f"({COMPILE_HINT})", self._ga_warmup(frames, numbers, lengths, carry))

    def _compile_once(self, key: tuple, program: str, notice: str, warmup) -> None:
        """Compile the programs of ``key`` once a run: wait for the compile ahead of it, or
        run ``warmup``; booked as ``program``'s compile time, with ``notice`` said once a
        run, and only when a compile takes long enough to be noticed (not a cached one)."""
        if key in self.compiled:
            return
        with self.compile_timer(program), late_notice(None if self.opts.quiet or self.noticed else notice) as said:
            if self.ahead.wait(key):
                self.from_ahead.append(program)
            else:
                warmup()
        self.noticed = self.noticed or said.is_set()
        self.compiled.add(key)

    def _ga_warmup(self, frames: Boundary, numbers: np.ndarray, lengths: np.ndarray, carry: TrackCarry):
        """The compile of the track call of this shape, without running it (``compile_track``)."""
        def run():
            compile_track(frames, self.opts.config, self.key, warm=self.opts.warm, tracking=self.tracking,
                          refine=self.opts.refine, lengths=lengths, carry=carry, frame_numbers=numbers,
                          streams=np.zeros(len(lengths), np.int32), graspable_mask=True)
        return run

    def _proof_warmup(self, frames: Boundary):
        """A cold and a warm proof of the first recording's first frame (what compiles a
        bucket's proof programs)."""
        twice = jax.tree_util.tree_map(lambda x: np.repeat(np.asarray(x)[:1, :1], 2, axis=1), frames)
        return lambda: track_exact(twice, self.opts.config, warm=self.opts.warm, mapping=self.tracking.mapping)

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
                    compiled_ahead_seconds=dict(self.ahead.seconds), programs_from_ahead=list(self.from_ahead),
                    ga_seconds=self.ga_seconds, chunks=self.chunks, chunk_frames=self.shape[1],
                    bucket=self.bucket, buckets=list(self.buckets), padded_slots=self.padded_slots)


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


def _may_outgrow(room: int, growth: float, frames_left: int | None, chunk_frames: int) -> bool:
    """Whether a recording with ``room`` points to spare in its bucket, growing ``growth``
    points a chunk, may outgrow it before its last frame (``frames_left``; None: unknown).

    >>> _may_outgrow(30, 10, 64, 32), _may_outgrow(30, 10, 128, 32), _may_outgrow(30, 0, None, 32)
    (False, True, True)
    """
    if frames_left is None:
        return True
    chunks_left = -(-frames_left // chunk_frames)
    return chunks_left >= 2 and (growth <= 0 or room / growth < chunks_left)


def _select(carry: TrackCarry, j: int) -> TrackCarry:
    """Row j of a host carry, keeping the leading axis."""
    return jax.tree_util.tree_map(lambda x: x[j:j + 1], carry)


def _concat(rows: list[TrackCarry]) -> TrackCarry:
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=0), *rows)


def _merge(parts: list[tuple[list[int], ChunkResult]], shape: tuple[int, int]) -> ChunkResult:
    """The calls' answers, one per bucket, as one ``ChunkResult`` over all S recordings
    (zero rows for a recording without an ok frame in the chunk)."""
    n_seq, n_frames = shape
    if len(parts) == 1 and parts[0][0] == list(range(n_seq)):
        return parts[0][1]
    first = parts[0][1]
    tracked = jax.tree_util.tree_map(lambda x: np.zeros((n_seq,) + x.shape[1:], x.dtype), first.tracked)
    seconds, had = np.zeros((n_seq, n_frames)), np.zeros(n_seq, bool)
    solvers, certs = ["ga"] * n_seq, [[None] * n_frames for _ in range(n_seq)]
    flags = None if first.previous is None else (np.zeros((n_seq, n_frames), bool), np.zeros((n_seq, n_frames), bool))
    for members, part in parts:
        rows = np.asarray(members)

        def put(whole, piece):
            whole[rows] = piece
            return whole
        tracked = jax.tree_util.tree_map(put, tracked, part.tracked)
        seconds[rows], had[rows] = part.frame_seconds, part.had_grasp
        if flags is not None:  # (a run's calls are all frictional or none)
            flags[0][rows], flags[1][rows] = part.previous, part.warm
        for j, si in enumerate(members):
            solvers[si] = part.solver[j]
            if part.certificates is not None:
                certs[si] = part.certificates[j]
    return ChunkResult(tracked, seconds, had, solvers,
                       certs if any(p.certificates is not None for _, p in parts) else None,
                       *(flags or (None, None)))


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
