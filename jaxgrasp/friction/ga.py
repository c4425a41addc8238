"""A genetic algorithm for the frictional two-, three- and four-finger problem (``problem``), with
a coordinate-wise polish; one compiled program per (k, bucket, static config).

The GA is the project's GA (``jaxgrasp.ga``) on a genome of k sorted point indices: the same
counter-based uniforms (``ga.rng.uniform_stream``, stream t for generation t), the same
``feasible`` roulette (``ga.operators.selection_weights`` and ``roulette``) on a fitness of
the same order (``objective``'s: a feasible grasp's eps_1, minus travel_weight x its
matched travel from a reference grasp when tracking, else PAPER_PENALTY times its number of
violated constraints), the paper's elitism (the worst of a generation <- the best
so far), single-point crossover of genome i with i + m/2, and every gene redrawn with the
mutation rate; it stops after ``stall_generations`` without a gain above ``gain_tol`` or at
``max_generations``. Two differences, both for k genes on a frictional problem: genes are
drawn uniformly among the graspable points only (eps_1 does not follow |m| as the paper's
objective does: no moment sampling), and crossover cuts in [1, k).

``islands`` independent populations run side by side (vmapped), each from its own
sub-seed (``ga.rng.fold_seed``).

The polish then improves, in two steps, the best so far of every population and the
``polish_starts`` best distinct genomes of its final generation. (1) A coordinate-wise
local search: a sweep tries every finger at every point within ``polish_window`` boundary
points of where it is (0: anywhere on the boundary), the others held, and takes the best
move while it raises the fitness. (2) ``completion`` moves from the ``completion_starts``
best distinct results: each finger in turn held within ``completion_window`` points of its
place and the others anywhere, the best such grasp found by the proof's branch and bound
(``completion.best_completion``: a large neighbourhood, searched exactly). The answer is
the best polished grasp, ties to the smallest sorted index tuple (as ``exhaustive``).
"""
from __future__ import annotations

import dataclasses
import functools
import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import trace_cache
from ..boundary import Boundary
from ..ga.operators import roulette, selection_weights
from ..ga.config import GAStructure
from ..ga.rng import check_keys, fold_seed, seed_words, uniform_stream
from ..objective import PAPER_PENALTY, is_feasible_fitness
from .completion import completion_sweeps as completion_polish
from .exhaustive import sphere_directions, support_table
from ..problem import GraspProblem
from .problem import (matched_cost, point_table, problem_arguments, separated, traced_tolerances,
                      travel_table)
from .quality import l1_of_edges
from .wrenches import edges_of_fields, gather_fields



#: The defaults that depend on the fingers (measured on the 200 shapes at mu = 0.5:
#: docs/performance.md): two fingers have a rugged landscape of thin closure bands, where
#: diversity, many polish starts and a wide exact completion pay and cost little (one free
#: finger a move); three fingers miss in other basins, which four islands and a second,
#: wider completion reach; four fingers keep the three-finger values of before (39 of 40
#: shapes at the proven optimum; three's new ones cost 3x the time a frame).
PER_FINGERS = {2: {"islands": 4, "polish_starts": 16, "completion_window": 64, "completion_starts": 12,
                   "completion_boxes": 0},
               3: {"islands": 4, "polish_starts": 1, "completion_window": 32, "completion_starts": 2,
                   "completion_boxes": 48},
               4: {"islands": 1, "polish_starts": 4, "completion_window": 16, "completion_starts": 1,
                   "completion_boxes": 16}}


@dataclasses.dataclass(frozen=True)
class FrictionGAConfig:
    """The frictional GA's parameters (the measured defaults: docs/performance.md,
    "The frictional GA at the proof").

    Attributes:
      generation_size: m, even, >= 4 (static).
      crossover_rate, mutation_rate: in [0, 1] (traced).
      max_generations, stall_generations: > 0 (traced).
      gain_tol: the smallest gain that resets the stall counter (traced).
      islands: independent populations run side by side (vmapped; static, > 0): the
        answer is the best of their polished grasps. None: PER_FINGERS[k]'s.
      polish_starts: how many of the final generation's best distinct genomes are polished,
        besides the best so far (static, >= 0). None: PER_FINGERS[k]'s.
      polish_window: a polish move places a finger within this many boundary points of
        its place (static; 0: anywhere on the boundary).
      polish_sweeps: the most polish sweeps (static, > 0).
      completion_sweeps: then, from the best polished grasp, at most this many sweeps of
        ``completion`` moves: each finger in turn held within ``completion_window`` points
        around its place, the others anywhere, by branch and bound (static, >= 0; 0: none).
      completion_window: see ``completion_sweeps`` (static, 1 .. 64). None: PER_FINGERS[k]'s.
      completion_boxes: a completion move evaluates at most this many boxes, the highest
        bounds first (static, >= 0; 0: all the bound leaves, the exact best of the move).
        None: PER_FINGERS[k]'s.
      completion_starts: the completion polishes this many of the best distinct polished
        grasps (static, > 0). None: PER_FINGERS[k]'s.
      travel_weight: when tracking (``friction_ga``'s ``reference``), a feasible grasp's
        fitness is its eps_1 minus travel_weight x the fingers' matched travel (mm) from
        the previous grasp, as the four-finger GA's ``GAConfig.travel_weight`` (traced,
        finite, >= 0; 0, the default: eps_1 alone, and no reference is read).
    """

    generation_size: int = 60
    crossover_rate: float = 0.8
    mutation_rate: float = 0.3
    max_generations: int = 60
    stall_generations: int = 60
    gain_tol: float = 1e-6
    islands: int | None = None
    polish_starts: int | None = None
    polish_window: int = 0
    polish_sweeps: int = 32
    completion_sweeps: int = 3
    completion_window: int | None = None
    completion_starts: int | None = None
    completion_boxes: int | None = None
    travel_weight: float = 0.0

    def __post_init__(self):
        m = self.generation_size
        if isinstance(m, bool) or not isinstance(m, int) or m < 4 or m % 2:
            raise ValueError(f"generation_size must be an even integer >= 4, got {m!r}")
        for name in ("crossover_rate", "mutation_rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
        for name in ("max_generations", "stall_generations", "polish_sweeps", "islands", "completion_starts"):
            v = getattr(self, name)
            if v is None and name in PER_FINGERS[2]:
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        w = self.completion_window
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or not 1 <= w <= 64):
            raise ValueError(f"completion_window must be an integer in [1, 64], got {w!r}")
        for name in ("polish_starts", "polish_window", "completion_sweeps", "completion_boxes"):
            v = getattr(self, name)
            if v is None and name in PER_FINGERS[2]:
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if not isinstance(self.gain_tol, (int, float)) or not self.gain_tol >= 0:
            raise ValueError(f"gain_tol must be >= 0, got {self.gain_tol!r}")
        w = self.travel_weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (np.isfinite(w) and w >= 0):
            raise ValueError(f"travel_weight must be a finite number >= 0, got {w!r}")

    def replace(self, **changes) -> "FrictionGAConfig":
        """A copy with some fields changed (validated like a new config)."""
        return dataclasses.replace(self, **changes)

    def for_fingers(self, k: int) -> "FrictionGAConfig":
        """The config with every None field set to PER_FINGERS[k]'s value."""
        return self.replace(**{name: v for name, v in PER_FINGERS[k].items() if getattr(self, name) is None})


class FrictionGAResult(NamedTuple):
    """One frame's answer.

    Fields:
      indices: (k,) int32 sorted point indices of the best grasp found.
      epsilon: () float32 its Ferrari-Canny L1 quality (0 when not feasible).
      feasible: () bool.
      fitness: () float32 (``objective.fitness``' order: eps_1, minus the travel cost with
        a ``travel_weight`` and a reference, or the penalty).
      generations: () int32 generations run (the most of the islands).
      polish_sweeps: () int32 coordinate sweeps plus completion moves of the polish start
        that gave the answer.
    """

    indices: jax.Array
    epsilon: jax.Array
    feasible: jax.Array
    fitness: jax.Array
    generations: jax.Array
    polish_sweeps: jax.Array


class Feasibility(NamedTuple):
    """What a feasible grasp must meet besides closure: ``min_sep2``, the squared separation
    (mm^2), and ``reach`` (bucket,), the points' ``problem.PointTable.reach`` of a robust
    problem (None: exact closure, a static choice); and what its fitness pays: ``travel``
    (bucket, k), the weighted travel costs of ``problem.travel_table`` (None: eps_1 alone)."""

    min_sep2: jax.Array
    reach: jax.Array | None = None
    travel: jax.Array | None = None


def grasp_fitness(boundary: Boundary, genomes, mu, feas: Feasibility) -> tuple[jax.Array, jax.Array]:
    """(eps_1, fitness) of genomes (..., k) of indices in [0, count): the fitness is eps_1
    when feasible (minus ``problem.matched_cost`` of ``feas.travel`` when given), else
    PAPER_PENALTY x the violations (not in force closure, robust force closure with
    ``feas.reach``; two contacts on one point or closer than the separation; a contact on a
    point not graspable)."""
    closed, eps = l1_of_edges(edges_of_fields(gather_fields(boundary, genomes), mu))
    if feas.reach is not None:  # robust: friction_margin = eps_1 - the contacts' largest reach > 0
        closed = closed & (eps > jnp.max(feas.reach[genomes], axis=-1))
    k = genomes.shape[-1]
    p, g = boundary.points[genomes], boundary.graspable[genomes]
    apart, on_object = jnp.ones(genomes.shape[:-1], bool), g[..., 0]
    for a, b in itertools.combinations(range(k), 2):
        d2 = jnp.square(p[..., a, 0] - p[..., b, 0]) + jnp.square(p[..., a, 1] - p[..., b, 1])
        apart = apart & (genomes[..., a] != genomes[..., b]) & (d2 >= feas.min_sep2)
    for c in range(1, k):
        on_object = on_object & g[..., c]
    violations = (~closed).astype(jnp.int32) + (~apart).astype(jnp.int32) + (~on_object).astype(jnp.int32)
    value = eps if feas.travel is None else eps - matched_cost([[feas.travel[genomes[..., c], j] for j in range(k)]
                                                                for c in range(k)])
    return eps, jnp.where(violations == 0, value, PAPER_PENALTY * violations.astype(jnp.float32))


#: The compare-exchange networks that sort k = 2, 3, 4 columns (4: the optimal five).
SORTING_NETWORKS = {2: ((0, 1),), 3: ((0, 1), (1, 2), (0, 1)), 4: ((0, 1), (2, 3), (0, 2), (1, 3), (1, 2))}


def sort_rows(rows) -> jax.Array:
    """Rows (..., k), k in {2, 3, 4}, sorted by a compare-exchange network (XLA's sort is a
    comparator loop on the CPU, several times slower for rows this short)."""
    cols = [rows[..., c] for c in range(rows.shape[-1])]
    for a, b in SORTING_NETWORKS[len(cols)]:
        cols[a], cols[b] = jnp.minimum(cols[a], cols[b]), jnp.maximum(cols[a], cols[b])
    return jnp.stack(cols, -1)


def _first(mask) -> jax.Array:
    """The first True of a 1-d mask (0 when none)."""
    return jnp.argmax(mask)


def _best_of(fit, genomes) -> tuple[jax.Array, jax.Array]:
    """The best fitness of rows (n, k) and its lexicographically smallest row."""
    top = jnp.max(fit)
    rows = jnp.where((fit == top)[:, None], genomes, jnp.iinfo(jnp.int32).max)
    for c in range(genomes.shape[1]):  # lexicographic minimum, column by column
        rows = jnp.where((rows[:, c] == jnp.min(rows[:, c]))[:, None], rows, jnp.iinfo(jnp.int32).max)
    return top, genomes[_first(rows[:, 0] < jnp.iinfo(jnp.int32).max)]


def draw_genes(u, graspable_list, n_graspable) -> jax.Array:
    """Uniforms in [0, 1) to point indices, uniform over the graspable points."""
    slot = jnp.minimum(jnp.floor(u * n_graspable).astype(jnp.int32), n_graspable - 1)
    return graspable_list[slot]


def crossover_k(u, genomes, rate) -> jax.Array:
    """Single-point crossover of genome i with i + m/2 with ``rate``, cut in [1, k)."""
    m, k = genomes.shape
    a, b = genomes[: m // 2], genomes[m // 2 :]
    cut = 1 + jnp.floor(u[1] * (k - 1)).astype(jnp.int32)
    swap = (u[0] < rate)[:, None] & (jnp.arange(k)[None, :] >= cut[:, None])
    return jnp.concatenate([jnp.where(swap, b, a), jnp.where(swap, a, b)])


def polish_moves(boundary: Boundary, grasp, fit, mu, feas, window: int, sweeps: int):
    """Coordinate-wise local search from one grasp (module docstring): returns (sorted
    grasp, fitness, sweeps run)."""
    k = grasp.shape[0]
    count = boundary.count
    if window == 0:  # every point of the bucket, those beyond count masked
        offsets, span = jnp.arange(boundary.points.shape[-2], dtype=jnp.int32), None
    else:
        offsets, span = jnp.arange(-window, window + 1, dtype=jnp.int32), window

    def trials(g):
        places = offsets if span is None else jnp.mod(g[:, None] + offsets[None, :], count)  # (k, n) or (n,)
        rows = []
        for c in range(k):
            col = places if span is None else places[c]
            rows.append(jnp.where(jnp.arange(k)[None, :] == c, col[:, None], g[None, :]))
        t = jnp.concatenate(rows)
        valid = jnp.all(t < count, axis=-1)
        return sort_rows(t), valid

    def cond(s):
        return s[3] & (s[2] < sweeps)

    def body(s):
        g, f, n, _ = s
        t, valid = trials(g)
        _, tf = grasp_fitness(boundary, jnp.where(valid[:, None], t, 0), mu, feas)
        tf = jnp.where(valid, tf, -jnp.inf)
        top, row = _best_of(tf, t)
        moved = top > f
        return jnp.where(moved, row, g), jnp.where(moved, top, f), n + 1, moved

    g, f, n, _ = jax.lax.while_loop(cond, body, (sort_rows(grasp), fit, jnp.int32(0), jnp.bool_(True)))
    return g, f, n


def run_island(boundary: Boundary, seed, mu, feas, rates, k: int, m: int, ok_list, n_ok, warm_start, warm):
    """One GA population run to its stop (module docstring): (its last generation (m, k),
    the best genome so far (k,), its fitness, generations run). With ``warm`` (traced),
    genome 0 of the first generation is ``warm_start`` (k,)."""
    (cross_rate, mut_rate, gain_tol), (max_gen, stall_gen) = rates
    structure = GAStructure(generation_size=m, selection="feasible")  # the roulette's variant
    slots = jnp.arange(m)
    genomes0 = draw_genes(uniform_stream(seed, 0, m * k).reshape(m, k), ok_list, n_ok)
    genomes0 = sort_rows(jnp.where((slots == 0)[:, None] & warm, warm_start[None], genomes0))
    state0 = (genomes0, genomes0[0], jnp.float32(-jnp.inf), jnp.int32(0), jnp.int32(0), jnp.bool_(True))

    def body(s):
        genomes, best_g, best_f, t, stall, _ = s
        t = t + 1
        _, fit = grasp_fitness(boundary, genomes, mu, feas)
        put = (slots == _first(fit == jnp.min(fit))) & (t > 1)  # elitism: the worst <- the best so far
        genomes = jnp.where(put[:, None], best_g[None], genomes)
        fit = jnp.where(put, best_f, fit)
        gen_f = jnp.max(fit)
        new_best_g = jnp.where(gen_f > best_f, genomes[_first(fit == gen_f)], best_g)
        stall = jnp.where(gen_f - best_f > gain_tol, 0, stall + 1)
        running = (stall <= stall_gen) & (t < max_gen)
        u = uniform_stream(seed, t, 2 * m + 2 * m * k)
        parents = genomes[roulette(u[:m], selection_weights(fit, t, structure))]
        children = crossover_k(u[m : 2 * m].reshape(2, m // 2), parents, cross_rate)
        u_mut = u[2 * m :].reshape(2, m, k)
        children = jnp.where(u_mut[0] < mut_rate, draw_genes(u_mut[1], ok_list, n_ok), children)
        return sort_rows(children), new_best_g, jnp.maximum(best_f, gen_f), t, stall, running

    last, best_g, best_f, t, _, _ = jax.lax.while_loop(lambda s: s[5], body, state0)
    return last, best_g, best_f, t


def polish_starts_of(boundary: Boundary, last, best_g, best_f, mu, feas, n: int, warm_start, warm):
    """The polish starts of one population: its best so far, the n best distinct genomes of
    its last generation (the children, unevaluated when the loop stopped), and with ``warm``
    the warm start itself (else the best so far again: one program for warm and cold, the
    same answer as without the slot)."""
    m = last.shape[0]
    _, fit = grasp_fitness(boundary, last, mu, feas)
    seeded = sort_rows(warm_start)
    _, seed_fit = grasp_fitness(boundary, seeded[None], mu, feas)
    starts, start_fit = [best_g], [best_f]
    taken = jnp.zeros((m,), bool)
    for _ in range(n):
        same = jnp.all(last == jnp.stack(starts)[:, None, :], axis=-1).any(0) | taken
        j = jnp.argmax(jnp.where(same, -jnp.inf, fit))
        taken = taken | (jnp.arange(m) == j)
        starts.append(last[j])
        start_fit.append(fit[j])
    starts.append(jnp.where(warm, seeded, best_g))
    start_fit.append(jnp.where(warm, seed_fit[0], best_f))
    return jnp.stack(starts), jnp.stack(start_fit)


@functools.partial(jax.jit, static_argnames=("k", "generation_size", "islands", "polish_starts", "polish_window",
                                             "polish_sweeps", "completion_sweeps", "completion_window",
                                             "completion_starts", "completion_boxes"))
def ga_program(boundary: Boundary, key, mu, min_separation_mm, rates, k: int, generation_size: int, islands: int,
               polish_starts: int, polish_window: int, polish_sweeps: int, completion_sweeps: int,
               completion_window: int, completion_starts: int, completion_boxes: int = 0, warm_start=None,
               warm=None, tolerances=None, travel=None) -> FrictionGAResult:
    """``friction_ga`` as one compiled program (no checks). ``rates``: (crossover, mutation,
    gain_tol) float32 and (max_generations, stall_generations) int32, a tuple. ``warm_start``
    (k,) int32 and ``warm`` () bool are data: warm and cold frames share the program.
    ``tolerances``: None (exact closure) or (normal_tolerance_deg, slide_tolerance_mm), traced
    (robust force closure: a program of its own). ``travel``: None, or (weight () float32,
    reference (k, 2) float32): a feasible grasp's fitness is then eps_1 minus weight x its
    matched travel (mm) from the reference (a program of its own; weight 0: no reference)."""
    warm_start = jnp.zeros((k,), jnp.int32) if warm_start is None else jnp.asarray(warm_start, jnp.int32)
    warm = jnp.bool_(False) if warm is None else jnp.asarray(warm, bool)
    seeds = jax.vmap(lambda r: fold_seed(seed_words(key), r))(jnp.arange(islands, dtype=jnp.int32))
    bucket = boundary.points.shape[-2]
    reach = None if tolerances is None else point_table(boundary, mu, tolerances).reach
    if travel is not None:
        travel = travel_table(boundary.points, jnp.asarray(travel[1], jnp.float32), jnp.asarray(travel[0], jnp.float32))
    feas = Feasibility(jnp.square(jnp.asarray(min_separation_mm, jnp.float32)), reach, travel)
    ok = (jnp.arange(bucket) < boundary.count) & boundary.graspable
    n_ok = jnp.sum(ok.astype(jnp.int32))
    ok_list = jnp.nonzero(ok, size=bucket, fill_value=0)[0].astype(jnp.int32)
    last, best_g, best_f, t = jax.vmap(
        lambda s: run_island(boundary, s, mu, feas, rates, k, generation_size, ok_list, n_ok, warm_start, warm)
    )(seeds)
    starts, start_fit = jax.vmap(lambda a, b, c: polish_starts_of(
        boundary, a, b, c, mu, feas, polish_starts, warm_start, warm))(last, best_g, best_f)
    starts, start_fit = starts.reshape(-1, k), start_fit.reshape(-1)
    grasps, fits, sweeps = jax.vmap(
        lambda g, f: polish_moves(boundary, g, f, mu, feas, polish_window, polish_sweeps))(starts, start_fit)
    if completion_sweeps:  # from the best completion_starts distinct polished grasps
        table = point_table(boundary, mu, tolerances)
        support = support_table(table, mu, sphere_directions())
        sep = separated(boundary, min_separation_mm)
        picks, taken = [], jnp.zeros(fits.shape, bool)
        for _ in range(min(completion_starts, fits.shape[0])):
            f = jnp.where(taken, -jnp.inf, fits)
            top, row = _best_of(f, grasps)
            j = _first((f == top) & jnp.all(grasps == row, axis=-1))
            taken = taken | jnp.all(grasps == row, axis=-1)
            picks.append(j)
        picks = jnp.stack(picks)
        # lax.map, not vmap: a vmapped box search runs every branch of its conds and every
        # start to the longest one's stop (k = 4: 3.7x the time a frame, the same answers)
        more_g, more_f, more = jax.lax.map(lambda gf: completion_polish(
            table, support, sep, mu, gf[0], gf[1], k, completion_sweeps, completion_window,
            completion_boxes or None, feas.travel), (grasps[picks], fits[picks]))
        grasps, fits, sweeps = more_g, more_f, sweeps[picks] + more
    top, answer = _best_of(fits, grasps)
    sweeps = sweeps[_first((fits == top) & jnp.all(grasps == answer, axis=-1))]
    eps, _ = grasp_fitness(boundary, answer[None], mu, feas)
    feasible = is_feasible_fitness(top)  # (with a travel weight a feasible fitness may be <= 0)
    return FrictionGAResult(answer, jnp.where(feasible, eps[0], 0.0), feasible, top, jnp.max(t), sweeps)


def friction_ga(boundary: Boundary, k, mu=None, key=None, config: FrictionGAConfig = FrictionGAConfig(),
                min_separation_mm: float | None = None, warm_start=None, reference=None) -> FrictionGAResult:
    """The GA's best grasp of k = 2, 3 or 4 contacts with Coulomb friction mu on one boundary
    (feasibility and value as ``exhaustive.friction_optimum``; method: module docstring).

    Called as ``friction_ga(boundary, problem, key[, config])`` with a ``GraspProblem``, or
    as ``friction_ga(boundary, k, mu, key[, config, min_separation_mm])``.

    Args:
      boundary: one ``Boundary``.
      k: 2, 3 or 4 fingers (static), or a ``GraspProblem`` of two, three or four frictional
        fingers (which says mu and the separation).
      mu: the friction coefficient, a finite number > 0 (traced).
      key: a ``jax.random.key``: the same key gives the same answer bit for bit.
      config: ``FrictionGAConfig``.
      min_separation_mm: the smallest distance between two contacts (unset: 0).
      warm_start: (k,) point indices of a grasp to start from (the previous frame's,
        mapped: ``regrasp.map_contacts``), or None. It is genome 0 of every population's
        first generation and a polish start of its own, so the answer is at least as good
        as the polished warm start; warm and cold calls share one compiled program.
      reference: (k, 2) contact points (mm) of the previous grasp, from which a config
        with a ``travel_weight`` counts the fingers' travel, or None (no travel cost). With
        a travel weight, calls with and without a reference share one compiled program.

    Returns:
      ``FrictionGAResult`` of device arrays.

    Raises:
      TypeError: ``boundary`` is not one ``Boundary``.
      ValueError: k not in {2, 3, 4}, mu not finite or <= 0, a bad separation or key, a
        warm start that is not k indices in [0, count), a reference that is not (k, 2)
        finite points, or fewer than k graspable points.
    """
    real = isinstance(mu, (int, float, np.integer, np.floating)) and not isinstance(mu, bool)
    if isinstance(k, GraspProblem) and mu is not None and not real and (key is None or isinstance(key, FrictionGAConfig)):
        mu, key, config = None, mu, config if key is None else key  # (boundary, problem, key[, config]): one place on
    args = problem_arguments("friction_ga", boundary, k, mu, min_separation_mm)
    k, mu, sep = args.k, args.mu, args.min_separation_mm
    if not isinstance(config, FrictionGAConfig):
        raise TypeError(f"friction_ga: config must be a FrictionGAConfig, got {type(config).__name__}")
    key = check_keys(key, 1, "friction_ga").reshape(())
    warm = warm_start is not None
    if warm:
        warm_start = np.asarray(warm_start)
        count = int(boundary.count)
        if (warm_start.shape != (k,) or not np.issubdtype(warm_start.dtype, np.integer)
                or warm_start.min() < 0 or warm_start.max() >= count):
            raise ValueError(f"friction_ga: warm_start must be {k} integer point indices in [0, {count}), "
                             f"got {warm_start.tolist()!r}")
    if reference is not None:
        reference = np.asarray(reference, np.float64)
        if reference.shape != (k, 2) or not np.all(np.isfinite(reference)):
            raise ValueError(f"friction_ga: reference must be the {k} contact points (k, 2) of the previous grasp, "
                             f"finite, got an array of shape {reference.shape}")
    config = config.for_fingers(k)
    f32, i32 = np.float32, np.int32
    travel = None
    if config.travel_weight > 0:  # (no reference: weight 0 in the same program)
        travel = (f32(config.travel_weight if reference is not None else 0.0),
                  np.zeros((k, 2), f32) if reference is None else reference.astype(f32))
    rates = ((f32(config.crossover_rate), f32(config.mutation_rate), f32(config.gain_tol)),
             (i32(config.max_generations), i32(config.stall_generations)))
    static = dict(k=k, generation_size=config.generation_size, islands=config.islands,
                  polish_starts=config.polish_starts, polish_window=config.polish_window,
                  polish_sweeps=config.polish_sweeps, completion_sweeps=config.completion_sweeps,
                  completion_window=config.completion_window, completion_starts=config.completion_starts,
                  completion_boxes=config.completion_boxes)
    data = dict(warm_start=np.asarray(warm_start if warm else np.zeros(k), np.int32), warm=np.bool_(warm),
                tolerances=traced_tolerances(args), travel=travel)
    return trace_cache.call(ga_program, "friction.ga", static, (boundary, key, f32(mu), f32(sep), rates), data)
