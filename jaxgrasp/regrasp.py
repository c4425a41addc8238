"""Regrasp of deforming objects: warm-started tracking over frame sequences (section 3).

Frame t's GA starts from frame t-1's best grasp mapped onto the new boundary, plus
mutated copies of it and random genomes; frame 0 (and every frame with ``warm=False``,
the paper's Case I) starts from random genomes. One compiled program: ``lax.scan`` over
the frames, each step the GAs of all sequences vmapped and their polish one sequence
after the other; sequences of different lengths are padded (``lengths``): a padded frame
is computed (in lock step with the others) but changes nothing and is marked invalid.

Initial generation of a warm frame (generation size m):
  * 1 genome: the previous grasp mapped onto the new boundary;
  * ``n_mutants`` (default m/2 - 1) copies of it with every finger moved by a random
    offset of up to ``mutant_radius`` (default 5%) of the boundary's points, so that the
    neighbourhood where a slowly deforming object's optimum moves to is searched first;
  * the rest (m/2) random, as in a cold start, so that the GA can still find an optimum
    that jumped elsewhere (a new side grew, the previous optimum became infeasible).

Mapping a contact onto the new boundary: ``position`` takes the nearest new boundary
point (mm); ``arclength`` keeps the contact's fraction of the perimeter from point 0. Either
takes only points that may be contacts (``Boundary.graspable``), where the new boundary has
any.
"""
from __future__ import annotations

import dataclasses
import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .boundary import Boundary
from .checks import check_boundary, check_config, check_type
from .ga.config import POLISHES, GAConfig, GAParams, GAStructure, dataclass_from_table
from .ga.fitness import matched_travel
from .ga.loop import run_frame
from .ga.rng import check_keys, fold_seed, frame_seeds, seed_words, uniform_stream
from .ga.batch import COMPILER_OPTIONS, SolveResult, finalize_frames
from .refine import RefineConfig, refine_results
from .problem import GraspProblem
from . import trace_cache

MAPPINGS = ("position", "arclength")


@dataclasses.dataclass(frozen=True)
class TrackConfig:
    """How a sequence is tracked: the GA of its warm frames and how a previous grasp seeds
    them. The one warm-frame policy of the project: ``track`` and ``jaxgrasp track`` (the
    ``[track]`` table of a config file) both use it.

    A warm frame starts next to the previous optimum, so it needs less patience than a cold
    one; its GA is the cold frames' ``GAConfig`` with the ``warm_*`` fields applied
    (``warm_config``). None keeps the default.

    Attributes:
      warm_stall_generations: the warm frames' stall limit (default a tenth of the cold one).
      warm_max_generations: their generation limit (default the cold one).
      warm_mutation_rate: their mutation rate (default the cold one).
      warm_polish: their polish (default the cold one, except ``pairs`` for ``triples``:
        the three-finger search is the dearest part of a frame, and a warm frame inherits
        the previous frame's polished grasp).
      mapping: how the previous grasp is carried onto the new boundary: ``position`` (the
        nearest new point, mm) or ``arclength`` (the same fraction of the perimeter).
      n_mutants: mutated copies of the mapped grasp in a warm frame's first generation
        (default m/2 - 1).
      mutant_radius: the largest finger offset of a mutant, as a fraction of the points.
      cold_retry: a warm frame that ends without a feasible grasp is solved again as a cold
        frame (the cold GA from random genomes) and the better of the two kept: when the
        object deforms past what the previous grasp's neighbourhood can hold (a robust
        margin makes that frequent), the full search still finds a grasp where one exists.
    """

    warm_stall_generations: int | None = None
    warm_max_generations: int | None = None
    warm_mutation_rate: float | None = None
    warm_polish: str | None = None
    mapping: str = "position"
    n_mutants: int | None = None
    mutant_radius: float = 0.05
    cold_retry: bool = True

    def __post_init__(self):
        for name in ("warm_stall_generations", "warm_max_generations"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v <= 0):
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        rate = self.warm_mutation_rate
        if rate is not None and (not isinstance(rate, (int, float)) or not 0.0 <= float(rate) <= 1.0):
            raise ValueError(f"warm_mutation_rate must be in [0, 1], got {rate!r}")
        if self.warm_polish is not None and self.warm_polish not in POLISHES:
            raise ValueError(f"unknown warm_polish {self.warm_polish!r}; choose one of {POLISHES}")
        if self.mapping not in MAPPINGS:
            raise ValueError(f"unknown mapping {self.mapping!r}; choose one of {MAPPINGS}")
        n = self.n_mutants
        if n is not None and (not isinstance(n, int) or isinstance(n, bool) or n < 0):
            raise ValueError(f"n_mutants must be an integer >= 0, got {n!r}")
        r = self.mutant_radius
        if not isinstance(r, (int, float)) or not math.isfinite(r) or r < 0:
            raise ValueError(f"mutant_radius must be a finite number >= 0, got {r!r}")
        if not isinstance(self.cold_retry, bool):
            raise ValueError(f"cold_retry must be true or false, got {self.cold_retry!r}")

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> "TrackConfig":
        """A tracking config from a dict of its fields (a ``[track]`` table).

        Raises:
          ValueError: unknown keys, or values of the wrong type or out of range (the
            message starts with ``source``).
        """
        return dataclass_from_table(cls, data, source, "[track]")

    def replace(self, **changes) -> "TrackConfig":
        """A copy with some fields changed (validated like a new config)."""
        return dataclasses.replace(self, **changes)

    def warm_config(self, config: GAConfig) -> GAConfig:
        """The GA of warm frames for cold-frame ``config``.

        >>> TrackConfig().warm_config(GAConfig()).stall_generations, TrackConfig().warm_config(GAConfig()).polish
        (100, 'pairs')
        """
        polish = self.warm_polish
        if polish is None:
            polish = "pairs" if config.polish == "triples" else config.polish
        changes = dict(stall_generations=self.warm_stall_generations or max(1, config.stall_generations // 10),
                       polish=polish)
        if self.warm_max_generations is not None:
            changes["max_generations"] = self.warm_max_generations
        if self.warm_mutation_rate is not None:
            changes["mutation_rate"] = self.warm_mutation_rate
        return config.replace(**changes)

    def mutants(self, config: GAConfig) -> int:
        """The number of mutated copies of the mapped grasp for generation size m."""
        m = config.generation_size
        n = m // 2 - 1 if self.n_mutants is None else self.n_mutants
        if not 0 <= n <= m - 1:
            raise ValueError(f"n_mutants must be in [0, {m - 1}] for a generation of {m}, got {n}")
        return n


class TrackCarry(NamedTuple):
    """What one frame hands to the next (per sequence): pass ``TrackResult.carry`` back to
    ``track`` to continue a sequence chunk by chunk (long videos in bounded memory)."""

    boundary: Boundary  # the last valid frame's boundary
    indices: jax.Array  # (4,) its grasp
    points: jax.Array  # (4, 2) mm
    have_prev: jax.Array  # () bool: False before the first valid frame


class TrackResult(NamedTuple):
    """Per-frame results of tracking; every field has leading axes (S, T)."""

    grasp: SolveResult  # the frame's solve result (fields (S, T, ...))
    travel: jax.Array  # (S, T, 4) mm each finger moved from the previous frame's grasp
    total_travel: jax.Array  # (S, T) mm, sum of travel
    mapped_indices: jax.Array  # (S, T, 4) the previous grasp mapped onto this frame
    valid: jax.Array  # (S, T) bool, False for padded frames
    carry: TrackCarry  # per sequence (leading axis S): the state after the last frame
    retried: jax.Array  # (S, T) bool: a warm frame left infeasible and solved again cold


def map_contacts(prev: Boundary, indices, new: Boundary, mapping: str = "position") -> jax.Array:
    """Map contact ``indices`` (..., 4) of boundary ``prev`` onto boundary ``new``.

    Args:
      prev: the previous frame's boundary.
      indices: contacts on ``prev``.
      new: the new frame's boundary (same bucket not required).
      mapping: ``position`` (nearest point in mm) or ``arclength`` (same fraction of the
        perimeter from point 0).

    Returns:
      int32 indices (..., 4) on ``new``, each in [0, new.count): the nearest of its points
      that may be contacts (``Boundary.graspable``; of all its points if none may).

    >>> import jaxgrasp as jg
    >>> a = jg.Boundary.from_points([[0, 0], [10, 0], [10, 10], [0, 10]], window=1)
    >>> b = jg.Boundary.from_points([[0, 0], [5, 0], [10, 0], [10, 10], [0, 10]], window=1)
    >>> map_contacts(a, jnp.array([0, 1, 2, 3]), b).tolist()
    [0, 2, 3, 4]
    """
    if mapping not in MAPPINGS:
        raise ValueError(f"unknown mapping {mapping!r}; choose one of {MAPPINGS}")
    idx = jnp.mod(jnp.asarray(indices, jnp.int32), prev.count)
    valid = jnp.arange(new.points.shape[-2]) < new.count
    allowed = valid & new.graspable  # a warm start never seeds a contact off the object's boundary
    valid = jnp.where(jnp.any(allowed, axis=-1, keepdims=True), allowed, valid)
    if mapping == "position":
        p = prev.points[idx]  # (..., 4, 2)
        d2 = jnp.sum(jnp.square(p[..., None, :] - new.points), axis=-1)  # (..., 4, bucket)
    else:
        frac = prev.arclength[idx] / prev.perimeter
        new_frac = new.arclength / new.perimeter
        diff = jnp.abs(frac[..., None] - new_frac)
        d2 = jnp.minimum(diff, 1.0 - diff)
    return jnp.argmin(jnp.where(valid, d2, jnp.inf), axis=-1).astype(jnp.int32)


def warm_genomes(u, mapped, count, n_mutants: int, radius) -> jax.Array:
    """The seeded part of a warm generation: the mapped grasp and its mutants.

    Args:
      u: (n_mutants, 4) uniforms in [0, 1) (the mutants' finger offsets).
      mapped: (4,) the previous grasp on the new boundary.
      count: the new boundary's point count.
      n_mutants: how many mutated copies.
      radius: the largest finger offset, as a fraction of ``count``.

    Returns:
      (1 + n_mutants, 4) int32 indices.
    """
    reach = jnp.maximum(1, jnp.round(radius * count)).astype(jnp.int32)
    offsets = jnp.minimum(jnp.floor(u * (2 * reach + 1)).astype(jnp.int32), 2 * reach) - reach
    mutants = jnp.mod(mapped[None] + offsets, count)
    return jnp.concatenate([mapped[None], mutants]).astype(jnp.int32)


def _frame_ga(carry: TrackCarry, b: Boundary, t, seed, params: GAParams, structure: GAStructure, is_warm,
              mapping: str, n_mutants: int, radius, use_travel: bool):
    """The GA of one frame (one sequence) from the carried grasp: (final GA state, mapped
    previous grasp, the frame's params, travel reference or None). ``seed``: the
    sequence's seed words, folded with the frame index t."""
    frame_seed = fold_seed(seed, t)
    seed_ga, seed_init = fold_seed(frame_seed, 0), fold_seed(frame_seed, 1)
    mapped = map_contacts(carry.boundary, carry.indices, b, mapping)
    is_warm = carry.have_prev & is_warm
    u = uniform_stream(seed_init, 0, 2 * (1 + n_mutants) * 4).reshape(2, 1 + n_mutants, 4)
    seeds = warm_genomes(u[0, 1:], mapped, b.count, n_mutants, radius)
    rand = jnp.minimum(jnp.floor(u[1] * b.count).astype(jnp.int32), b.count - 1)  # a cold frame's "seeds"
    init = jnp.where(is_warm, seeds, rand)
    reference = carry.points if use_travel else None
    if use_travel:
        params = params._replace(travel_weight=jnp.where(carry.have_prev, params.travel_weight, 0.0))
    state = run_frame(seed_ga, b, params, init, structure, reference)
    return state, mapped, params, reference


def _frame_update(carry: TrackCarry, b: Boundary, res: SolveResult, valid):
    """The carry after a frame and its finger travel from the previous grasp."""
    per_finger, total = matched_travel(res.points, carry.points)
    per_finger = jnp.where(carry.have_prev, per_finger, 0.0)
    total = jnp.where(carry.have_prev, total, 0.0)
    new_carry = jax.tree_util.tree_map(
        lambda new, old: jnp.where(valid, new, old),
        TrackCarry(b, res.indices, res.points, jnp.bool_(True)),
        carry,
    )
    return new_carry, per_finger, total


def _frames_step(carry: TrackCarry, frames: Boundary, t, lengths, seeds, params: GAParams, structure: GAStructure,
                 is_warm, mapping: str, n_mutants: int, radius, use_travel: bool, refine: RefineConfig | None,
                 retry: tuple | None = None, cold_retry: bool = True, force_cold=None, numbers=None):
    """Frame t of every sequence (leading axis S): the GAs vmapped over the sequences, then
    their finalize and polish (``ga.finalize_frames``, as in ``solve_batch``). ``retry``:
    (cold params, cold structure) to solve again, cold, the warm frames left infeasible
    (``cold_retry``) and the frames of ``force_cold`` ((S,) traced bools: a chunk's frame 0
    of a sequence without a carried grasp), whose warm attempt then stops after one
    generation and is dropped: a chunk that starts cold and one that starts warm run one
    program, and a sequence's frame 0 is cold or warm by its own carry alone."""
    numbers = jnp.broadcast_to(t, (frames.points.shape[0],)) if numbers is None else numbers
    ga = partial(_frame_ga, mapping=mapping, n_mutants=n_mutants, radius=radius, use_travel=use_travel)
    valid = t < lengths
    retried = jnp.zeros_like(valid)
    if retry is None:
        run = jax.vmap(lambda c, b, s, n: ga(c, b, n, seed=s, params=params, structure=structure, is_warm=is_warm))
        state, mapped, p, ref = run(carry, frames, seeds, numbers)
        res = finalize_frames(frames, state, p, structure, references=ref)
    else:
        res, mapped, p, retried = _warm_then_cold(carry, frames, seeds, numbers, valid, ga, params, structure, *retry,
                                                  cold_retry, force_cold)
    if refine is not None:  # the warm params serve the retried frames too: a retry changes no tolerance
        res = refine_results(frames, res, p, structure, refine)
    carry, per_finger, total = jax.vmap(_frame_update)(carry, frames, res, valid)
    return carry, (res, per_finger, total, mapped, valid, retried)


def _warm_then_cold(carry, frames, seeds, numbers, valid, ga, warm_params: GAParams, warm: GAStructure,
                    cold_params: GAParams, cold: GAStructure, cold_retry: bool, forced):
    """A frame's two attempts: the warm GA, then, for the sequences whose warm frame is left
    infeasible (``cold_retry``) or that start cold (``forced``, (S,) bools), the cold GA, the
    better of the two kept. The attempts are one scan of two steps over one GA (the warm and
    the cold GA differ only in traced params and the polish, which ``run_frame`` does not
    use): the program holds the GA once, and the second step runs only when a sequence
    needs it. Returns (the result, the warm attempt's mapped grasp and params, retried)."""
    if warm._replace(polish=cold.polish) != cold:
        raise ValueError(f"the warm and cold GAs must differ only in their polish to share one GA: {warm}, {cold}")
    budgets = (jnp.where(forced, jnp.int32(1), warm_params.max_generations),
               jnp.broadcast_to(cold_params.max_generations, forced.shape))

    def failed_of(res):  # the warm frames left infeasible, to solve again
        return valid & carry.have_prev & (res.violations > 0) if cold_retry else jnp.zeros_like(valid)

    @jax.jit  # traced once: for its output's shapes, then called (the same trace) inside the scan
    def attempt(k, carry, frames, seeds, numbers, warm_params, cold_params, budgets):
        """Attempt k (0 warm, 1 cold) of every sequence, finalized with its own polish."""
        params = jax.tree_util.tree_map(lambda w, c: jnp.where(k == 0, w, c), warm_params, cold_params)
        budget = jnp.where(k == 0, budgets[0], budgets[1])
        run = jax.vmap(lambda c, b, s, n, g: ga(c, b, n, seed=s, params=params._replace(max_generations=g),
                                                structure=warm, is_warm=k == 0))
        state, mapped, p, ref = run(carry, frames, seeds, numbers, budget)
        res = jax.lax.cond(k == 0, lambda: finalize_frames(frames, state, p, warm, references=ref),
                           lambda: finalize_frames(frames, state, p, cold, references=ref))
        return res, mapped, p

    operands = (carry, frames, seeds, numbers, warm_params, cold_params, budgets)
    shapes = jax.eval_shape(attempt, jnp.int32(0), *operands)

    def step(need, k):
        out = jax.lax.cond((k == 0) | need, lambda k: attempt(k, *operands), lambda k: jax.tree_util.tree_map(
            lambda x: jnp.zeros(x.shape, x.dtype), shapes), k)
        return jnp.where(k == 0, jnp.any(failed_of(out[0]) | forced), need), out

    _, (res_k, mapped_k, p_k) = jax.lax.scan(step, jnp.bool_(False), jnp.arange(2, dtype=jnp.int32))
    take = lambda tree, k: jax.tree_util.tree_map(lambda x: x[k], tree)  # noqa: E731
    res, cold_res = take(res_k, 0), take(res_k, 1)
    failed = failed_of(res)
    better = forced | (failed & (cold_res.objective > res.objective))
    spent = res.generations + cold_res.generations  # the frame's cost: both searches

    def pick(new, old):
        return jnp.where(better.reshape(better.shape + (1,) * (jnp.ndim(old) - 1)), new, old)

    out = jax.tree_util.tree_map(pick, cold_res, res)
    generations = jnp.where(forced, cold_res.generations, jnp.where(failed, spent, res.generations))
    p = take(p_k, 0)._replace(max_generations=warm_params.max_generations)
    return out._replace(generations=generations), take(mapped_k, 0), p, failed & ~forced


@partial(jax.jit, static_argnames=("cold", "warm", "mapping", "n_mutants", "use_travel", "refine", "cold_retry"),
         compiler_options=COMPILER_OPTIONS)
def _track_jit(frames, lengths, keys, carry, numbers, cold_params, warm_params, radius, cold, warm,
               mapping, n_mutants, use_travel, refine=None, cold_retry=False, streams=None):
    """All sequences: ``lax.scan`` over the frames (time-major), every frame with the warm
    GA, frame 0 of a sequence without a carried grasp solved cold instead (traced: one
    program for the chunks that start cold and warm), or every frame cold when ``warm`` is
    None (Case I); ``cold_retry``: warm frames left infeasible are solved again cold.
    ``numbers``: (S, T) the index each frame's key is folded with."""
    n_seq, n_frames = frames.points.shape[:2]
    if streams is None or keys.ndim:
        seeds = frame_seeds(keys, n_seq)
    else:  # one key: each sequence's stream is the index it was given, not its place
        seeds = jax.vmap(lambda i: fold_seed(seed_words(keys), i))(streams)
    common = dict(mapping=mapping, n_mutants=n_mutants, radius=radius, use_travel=use_travel, refine=refine)
    by_time = jax.tree_util.tree_map(lambda x: jnp.moveaxis(x, 1, 0), frames)  # (T, S, ...)
    local = jnp.arange(n_frames, dtype=jnp.int32)
    xs = (by_time, local, jnp.moveaxis(numbers, 1, 0))

    if warm is None:
        def cold_body(c, xs):
            b, t, n = xs
            return _frames_step(c, b, t, lengths, seeds, cold_params, cold, False, **common, numbers=n)

        carry, outs = jax.lax.scan(cold_body, carry, xs)
    else:
        cold_first = ~carry.have_prev  # (S,): no grasp to start from

        def warm_body(c, xs):
            b, t, n = xs
            return _frames_step(c, b, t, lengths, seeds, warm_params, warm, True, **common,
                                retry=(cold_params, cold), cold_retry=cold_retry, force_cold=cold_first & (t == 0),
                                numbers=n)

        carry, outs = jax.lax.scan(warm_body, carry, xs)
    res, per_finger, total, mapped, valid, retried = jax.tree_util.tree_map(lambda x: jnp.moveaxis(x, 0, 1), outs)
    return TrackResult(res, per_finger, total, mapped, valid, carry, retried)


def _on_host(x) -> bool:
    if isinstance(x, jax.core.Tracer):
        return False
    return not isinstance(x, jax.Array) or all(d.platform == "cpu" for d in x.devices())


#: The track program's name in the trace cache.
TRACK_PROGRAM = "regrasp.track"


def initial_carry(frames: Boundary, fingers: int = 4) -> TrackCarry:
    """The carry before any frame: no previous grasp of ``fingers`` contacts (frames has
    leading axes (S, T)): host arrays when ``frames`` are (numpy, or on the CPU), else as
    ``frames`` (traced, or on an accelerator)."""
    n_seq = frames.points.shape[0]
    # numpy on the host: eager slices of device arrays would compile a program each
    xp = np if all(_on_host(x) for x in jax.tree_util.tree_leaves(frames)) else jnp
    b0 = jax.tree_util.tree_map(lambda x: xp.asarray(x)[:, 0], frames)
    return TrackCarry(
        b0,
        xp.zeros((n_seq, fingers), np.int32),
        xp.zeros((n_seq, fingers, 2), frames.points.dtype),
        xp.zeros((n_seq,), bool),
    )


def track(
    frames: Boundary,
    config: GAConfig | None = None,
    key=None,
    *,
    warm: bool = True,
    tracking: TrackConfig | None = None,
    refine: RefineConfig | None = None,
    lengths=None,
    carry: TrackCarry | None = None,
    frame_offset: int = 0,
    frame_numbers=None,
    streams=None,
    graspable_mask: bool | None = None,
    problem: GraspProblem | None = None,
) -> TrackResult:
    """Track the optimal grasp through frame sequences.

    Args:
      frames: a ``Boundary`` batch with leading axes (S, T) (S sequences of T frames, one
        bucket) or (T,) for one sequence (e.g. ``SyntheticSuite.sequence_boundaries()``).
      config: the GA of cold frames (frame 0, and every frame when ``warm=False``).
      key: a jax.random key (split over sequences) or S keys.
      warm: Case II of the paper (True) or Case I (False: every frame from scratch).
      tracking: the warm-frame policy (``TrackConfig()`` by default): the GA of warm frames
        (``tracking.warm_config(config)``), the mapping and the mutants. Frame 0 of a sequence
        without a carried grasp is solved with ``config``, the other frames with the warm
        GA: a sequence's answer does not depend on the carries of the others.
      refine: a ``refine.RefineConfig``: every frame's grasp is then refined along the
        boundary (``refine.refine_results``) before it passes to the next frame.
      lengths: (S,) number of valid frames per sequence (default: all T).
      carry: ``TrackResult.carry`` of the previous chunk, to continue the sequences (its
        boundaries must share this chunk's bucket).
      frame_offset: the index of this chunk's first frame (keys are folded with the frame
        index, so a sequence tracked in chunks gives the same answer as in one piece).
      frame_numbers: (S, T) ints >= 0, instead of ``frame_offset``: the index each frame's
        key is folded with (default ``frame_offset + t``). The pipeline passes the frames'
        numbers in their recording, so that a frame's numbers are its own: the same after
        a failed frame before it, or in a run resumed at any frame.
      streams: (S,) ints, with one ``key``: the index each sequence's key is folded with
        (default 0..S-1, its place in the batch). Equal indices draw equal numbers wherever
        the sequences sit: the pipeline gives every recording 0, what it gets tracked alone.
      graspable_mask: whether the GA gathers ``Boundary.graspable`` (u5) every generation:
        None (default) or False only where some point of the frames is not graspable, True always
        (one compiled program whatever the frames hold; the answer is the same).
      problem: the ``GraspProblem`` of every frame (four frictionless fingers), replacing
        the config's objective, tolerances and separation; None: the config's own.

    Returns:
      ``TrackResult`` with leading axes (S, T) (a single sequence keeps S = 1).
    """
    return trace_cache.call(_track_jit, TRACK_PROGRAM, *_track_arguments(
        frames, config, key, warm=warm, tracking=tracking, refine=refine, lengths=lengths, carry=carry,
        frame_offset=frame_offset, frame_numbers=frame_numbers, streams=streams, graspable_mask=graspable_mask,
        problem=problem), compiler_options=COMPILER_OPTIONS)


def forget_compiled_track() -> None:
    """Drop this process's compiled tracking programs: the next ``track`` traces and compiles
    again, as a first run does (other programs stay compiled, unlike ``jax.clear_caches()``;
    a persistent compilation cache, when on, still answers, and so do the programs
    ``trace_cache`` loaded, when it is enabled: the command's, not the library's default)."""
    _track_jit.clear_cache()


def compile_track(*args, **kwargs) -> None:
    """Compile the program ``track(*args, **kwargs)`` runs, without running it: a later
    ``track`` call with arguments of the same shapes and settings starts at once (the
    pipeline compiles a chunk's program this way, also ahead of need in the background)."""
    trace_cache.precompile(_track_jit, TRACK_PROGRAM, *_track_arguments(*args, **kwargs),
                           compiler_options=COMPILER_OPTIONS)


def _track_arguments(frames, config=None, key=None, *, warm=True, tracking=None, refine=None, lengths=None,
                     carry=None, frame_offset=0, frame_numbers=None, streams=None, graspable_mask=None,
                     problem=None) -> tuple[dict, tuple, dict]:
    """``track``'s checks (its arguments, its defaults), and the static arguments, arrays
    and keywords of its program."""
    check_boundary("track", frames, (3, 4), name="frames", hint="pad_boundaries(..., shape=(S, T)) builds one")
    config = GAConfig() if config is None else config
    tracking = TrackConfig() if tracking is None else tracking
    check_config("track", "config", config, GAConfig)
    if problem is not None:
        config = config.with_problem(problem, "track")
    check_config("track", "tracking", tracking, TrackConfig)
    if refine is not None:
        check_config("track", "refine", refine, RefineConfig)
    if carry is not None:
        check_type("track", "carry", carry, TrackCarry, hint="a previous chunk's TrackResult.carry")
    warm_config = tracking.warm_config(config)
    if frames.points.ndim == 3:
        frames = jax.tree_util.tree_map(lambda x: x[None], frames)
    n_seq, n_frames = frames.points.shape[:2]
    if key is None:
        raise ValueError("track needs a key: pass jax.random.key(seed)")
    keys = check_keys(key, n_seq, "track")
    if lengths is None:  # (numpy: an eager jnp call would compile a program)
        lengths = np.full((n_seq,), n_frames, np.int32)
    lengths = np.asarray(lengths, np.int32)
    if lengths.shape != (n_seq,):
        raise ValueError(f"lengths must have shape ({n_seq},), got {lengths.shape}")
    n_mutants = tracking.mutants(config)
    use_travel = config.travel_weight > 0 or warm_config.travel_weight > 0
    if carry is None:
        carry = initial_carry(frames)
    # every point graspable: the generations skip gathering the mask (unless asked to)
    masked = bool(graspable_mask) or not frames.all_graspable()
    if streams is not None:
        streams = np.asarray(streams)
        if streams.shape != (n_seq,) or not np.issubdtype(streams.dtype, np.integer) or (streams < 0).any():
            raise ValueError(f"streams must be {n_seq} integers >= 0 (one a sequence), got {streams!r}")
        streams = jnp.asarray(streams, jnp.int32)
    if frame_numbers is None:
        numbers = np.broadcast_to(np.int32(frame_offset) + np.arange(n_frames, dtype=np.int32), (n_seq, n_frames))
    else:
        numbers = np.asarray(frame_numbers)
        if numbers.shape != (n_seq, n_frames) or not np.issubdtype(numbers.dtype, np.integer) or (numbers < 0).any():
            raise ValueError(f"frame_numbers must be ({n_seq}, {n_frames}) integers >= 0 (one a frame), "
                             f"got shape {numbers.shape} of {numbers.dtype}")
        if frame_offset:
            raise ValueError("pass frame_numbers or frame_offset, not both")
        numbers = numbers.astype(np.int32)
    static = dict(cold=config.structure()._replace(masked=masked),
                  warm=warm_config.structure()._replace(masked=masked) if warm else None, mapping=tracking.mapping,
                  n_mutants=n_mutants, use_travel=use_travel, refine=refine, cold_retry=tracking.cold_retry)
    args = (frames, lengths, keys, carry, numbers, config.params(), warm_config.params(),
            np.float32(tracking.mutant_radius))
    return static, args, dict(streams=streams)
