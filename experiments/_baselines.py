"""Baselines for the GA benchmark: the paper's objective in numpy, PyGAD / DEAP GAs, and evosax.

The objective is written here from docs/design.md alone (not from jaxgrasp/objective.py), in
vectorised float64 numpy, so it doubles as an independent cross-check of the JAX kernels
(tests/test_baselines.py). For contacts i = 1..4 at p_i with inward unit normal a_i and
moment m_i = (p_i - c) x a_i (the boundary's stored ``moments``):

    f = (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01) + (u1 + u2 + u3 + u4) * -1e20

    u1 = 1 unless the four indices (mod N) are distinct and every pair of contacts is at
         least ``min_separation_mm`` apart,
    u2 = 1 if all four contacts are collinear (every triple's |cross product| is at most
         1e-6 times the largest squared pairwise distance: the polygon has zero area),
    u3 = 1 unless both a cw (m < 0) and a ccw (m > 0) moment exist,
    u4 = 1 unless in exact form closure: W = [w_1..w_4] (3x4), w_i = (a_x, a_y, m_i / rho),
         c_i = (-1)^(i+1) det(W without column i), closure iff every |c_i| > 1e-5 and all
         c_i share a sign. The 3x3 determinants are taken with ``numpy.linalg.det``.

The GA baselines are configured as close to the paper (GA.M 1.1x as docs/design.md reads it)
as each library allows: generation size 60, four integer genes in [0, N), single-point
crossover with probability 0.8, random-resetting mutation of every gene with probability
0.12, roulette-wheel selection, elitism of one genome, at most 5000 generations, stop after
1000 generations without a gain. The population is evaluated in one numpy call per
generation. What differs from GA.M, library by library:

* PyGAD 3.9 (``parent_selection_type="rws"``): its roulette shifts negative fitness by the
  minimum (f - min f) before normalising, which is GA.M's shift without GA.M's exponent
  1 + ln(t)/100. Its crossover (``crossover_probability``) is PyGAD's own: for each child
  the genomes whose uniform draw falls below 0.8 are candidates and two of them are mated
  at a cut in [0, 4) (a cut at 0 copies the second parent), instead of pairing genome i
  with i + m/2. ``keep_elitism=1`` carries the best genome of a generation into the next
  (59 children + 1 elite) instead of replacing the worst child with the previous best.
  ``stop_criteria="saturate_1000"`` stops after 1000 generations whose best fitness is
  exactly unchanged (GA.M: a gain of at most 1e-4). The zero-penalty variant, whose
  fitness can be all zero, uses a callable selection that calls PyGAD's own
  ``roulette_wheel_selection`` and draws uniformly only when every fitness is zero (PyGAD
  raises ZeroDivisionError there).
* DEAP 1.4: a hand loop over DEAP's toolbox (``tools.cxOnePoint``, ``tools.mutUniformInt``
  with ``indpb=0.12`` applied to every genome, ``tools.selRoulette``) that follows GA.M
  step by step: pairs (i, i + m/2), the paper's elitism (the worst genome of a new
  generation is replaced by the previous best), the gain rule with 1e-4. ``selRoulette``
  needs non-negative fitness, so selection reads a second fitness attribute holding
  f - min f (GA.M's shift, without its exponent), uniform when all are zero.

evosax (``run_evosax``, the ``bench`` extra, 0.3.x): the JAX-native peer, the library a
user who knows JAX would try first. Its ``SimpleGA`` runs as it ships, on the project's own
JAX objective kernel instead of the numpy one above, with the whole run of a frame one
jitted ``lax.fori_loop`` over ``ask`` / ``tell``:

* genome: four real numbers in units of boundary points, mapped to contacts by
  ``floor(x) mod N`` (the boundary is closed, so a gene that walks off one end comes in at
  the other); the first generation is uniform on [0, N), as GA.M's. This is the mapping
  most natural to a real-valued GA whose mutation adds N(0, std^2) to every gene: a step
  of std points along the boundary. ``std`` is constant (SimpleGA's default schedule),
  ``EVOSAX_STD`` = 10 points, the best mean value / optimum of a sweep of 2, 3, 5, 7, 10,
  15 and 20 points on five shapes of ``synthetic_suite(0)`` that the benchmark does not use
  (20, 50, 90, 120, 170; 4 seeds each, 1300 generations): 0.898, 0.895, 0.911, 0.893,
  0.927, 0.906, 0.903. evosax's default, 1 point, is worse (0.86 on the benchmark's quick
  shapes, where 10 points gives 0.94);
* fitness: ``jaxgrasp.ga.fitness.evaluate`` with ``GAConfig.paper()``'s structure and
  parameters, i.e. the fitness the project's GA maximises (``objective.fitness``: a
  feasible grasp's value, else -1e20 x its number of violations), negated because evosax
  minimises. SimpleGA's selection is truncation by rank (parents drawn uniformly from the
  better half after an argsort) and its archive keeps the minimum, so the 1e20 scale costs
  no precision: the order is the exact lexicographic one (fewer violations, then the
  larger value) and feasible grasps keep their pressure, unlike roulette on f - min f.
  Only this fitness (``penalty="paper"``) is offered;
* generation size 60; ``crossover_rate=0.8`` (SimpleGA's crossover is uniform: each gene
  comes from the second parent with that probability); no elitism (SimpleGA has none:
  every child is mutated), the best genome ever evaluated is its archive's ``best_solution``;
* generations: fixed, no stall rule (SimpleGA has none): the benchmark gives each frame
  exactly the generations jaxgrasp's ``GAConfig.paper()`` GA evaluated on the same shape
  and seed (its stall stop), so both evaluate the same number of genomes; the first,
  random generation counts as one.

Its time is the median of ``repeats`` calls after a first one that compiles (the program
compiles once per bucket: the boundary and the generation count are traced).

Penalties: ``penalty="paper"`` uses f as above. With -1e20 in the population,
f - min f is (k_max - k) * 1e20 for a genome with k violations, and every feasible value
(~1e3..1e4) is below half an ulp of 1e20 in float64: roulette keeps no pressure among
feasible grasps (docs/design.md's pitfall). ``penalty="zero"`` sets the fitness of infeasible
genomes to 0 instead (feasible ones keep their value, which may be negative for a 1-3
moment split), so f - min f ranks feasible grasps by value.
"""
from __future__ import annotations

import dataclasses
import functools
import random
import time
from typing import NamedTuple

import numpy as np

PAPER_EPS = 0.01
PAPER_PENALTY = -1e20
FORM_CLOSURE_TOL = 1e-5
COLLINEAR_RTOL = 1e-6
PENALTIES = ("paper", "zero")

#: The paper's GA (section 4 / GA.M), as the baselines use it.
PAPER_GA = dict(generation_size=60, crossover_rate=0.8, mutation_rate=0.12,
                max_generations=5000, stall_generations=1000, gain_tol=1e-4)

_PAIRS = np.array([(i, j) for i in range(4) for j in range(i + 1, 4)]).T  # (2, 6)
_TRIPLES = np.array([(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]).T  # (3, 4)
_COFACTOR_COLUMNS = np.array([[j for j in range(4) if j != i] for i in range(4)])  # (4, 3)
_COFACTOR_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])  # (-1)^(i+1), i = 1..4


# ---------------------------------------------------------------------- the objective
@dataclasses.dataclass(frozen=True)
class NumpyBoundary:
    """The fields of one boundary that the objective reads, as float64 numpy arrays.

    Attributes:
      points: (N, 2) mm.
      normals: (N, 2) inward unit normals.
      moments: (N,) m_i = (p_i - c) x a_i, mm.
      centroid: (2,) area centroid, mm.
      rho: the largest distance from the centroid to the boundary, mm.
      count: N.
    """

    points: np.ndarray
    normals: np.ndarray
    moments: np.ndarray
    centroid: np.ndarray
    rho: float
    count: int

    @classmethod
    def from_boundary(cls, boundary) -> "NumpyBoundary":
        """From one (unbatched) ``jaxgrasp.Boundary``: its first ``count`` slots."""
        n = int(boundary.count)
        f64 = lambda a: np.asarray(a, np.float64)
        return cls(
            points=f64(boundary.points)[:n],
            normals=f64(boundary.normals)[:n],
            moments=f64(boundary.moments)[:n],
            centroid=f64(boundary.centroid),
            rho=float(boundary.rho),
            count=n,
        )

    def recomputed_moments(self) -> np.ndarray:
        """m_i = (p_i - c) x a_i from points, normals and centroid (float64)."""
        rel = self.points - self.centroid
        return rel[:, 0] * self.normals[:, 1] - rel[:, 1] * self.normals[:, 0]


class Terms(NamedTuple):
    """The exact parts of the paper's objective, arrays of shape (...)."""

    value: np.ndarray  # float64, (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01)
    violations: np.ndarray  # int64, u1 + u2 + u3 + u4
    form_closure: np.ndarray  # bool, u4 == 0
    u: np.ndarray  # (..., 4) bool, u1..u4


def paper_terms_np(nb: NumpyBoundary, indices, *, min_separation_mm: float = 0.0,
                   tol: float = FORM_CLOSURE_TOL, collinear_rtol: float = COLLINEAR_RTOL) -> Terms:
    """The paper's objective terms of quadruples ``indices`` (..., 4) on ``nb``."""
    idx = np.asarray(indices)
    lead = idx.shape[:-1]
    idx = np.mod(idx.reshape(-1, 4).astype(np.int64), nb.count)
    p = nb.points[idx]  # (n, 4, 2)
    a = nb.normals[idx]
    m = nb.moments[idx]  # (n, 4)

    n_cw = np.count_nonzero(m < 0, axis=1)
    n_ccw = np.count_nonzero(m > 0, axis=1)
    value = np.abs(m).sum(axis=1) / (n_cw - n_ccw + PAPER_EPS)

    # u1: four distinct contacts (indices, and distance >= min separation)
    i, j = _PAIRS
    d2 = np.sum((p[:, i] - p[:, j]) ** 2, axis=-1)  # (n, 6)
    same = idx[:, i] == idx[:, j]
    u1 = np.any(same | (d2 < float(min_separation_mm) ** 2), axis=1)

    # u2: zero-area contact polygon: every triple collinear, relative to the spread
    t0, t1, t2 = _TRIPLES
    e1 = p[:, t1] - p[:, t0]
    e2 = p[:, t2] - p[:, t0]
    cross = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]  # (n, 4)
    u2 = np.all(np.abs(cross) <= collinear_rtol * d2.max(axis=1, keepdims=True), axis=1)

    # u3: both rotation senses
    u3 = (n_cw == 0) | (n_ccw == 0)

    # u4: exact form closure from the signed 3x3 minors of W
    w = np.stack([a[..., 0], a[..., 1], m / nb.rho], axis=1)  # (n, 3, 4)
    minors = np.moveaxis(w[:, :, _COFACTOR_COLUMNS], 1, 2)  # (n, 4, 3, 3): W without column i
    c = np.linalg.det(minors) * _COFACTOR_SIGNS
    closed = np.all(c > tol, axis=1) | np.all(c < -tol, axis=1)
    u4 = ~closed

    u = np.stack([u1, u2, u3, u4], axis=1)
    violations = u.sum(axis=1).astype(np.int64)
    return Terms(value.reshape(lead), violations.reshape(lead), closed.reshape(lead), u.reshape(lead + (4,)))


def paper_objective_np(nb: NumpyBoundary, indices, **kwargs) -> np.ndarray:
    """The paper's f = value + violations * -1e20 (float64), shape (...)."""
    t = paper_terms_np(nb, indices, **kwargs)
    return t.value + t.violations * PAPER_PENALTY


def fitness_np(nb: NumpyBoundary, indices, penalty: str = "paper", **kwargs) -> np.ndarray:
    """GA fitness: the paper's f (``paper``) or the feasible value with 0 for infeasible
    genomes (``zero``)."""
    if penalty not in PENALTIES:
        raise ValueError(f"penalty must be one of {PENALTIES}, got {penalty!r}")
    t = paper_terms_np(nb, indices, **kwargs)
    if penalty == "paper":
        return t.value + t.violations * PAPER_PENALTY
    return np.where(t.violations == 0, t.value, 0.0)


# ---------------------------------------------------------------------- GA results
@dataclasses.dataclass
class BaselineResult:
    """One baseline run on one frame."""

    library: str
    penalty: str
    indices: list  # the best genome, sorted, mod N
    objective: float  # the paper's f of the best genome
    value: float
    violations: int
    generations: int  # generations evaluated, the first (random) one included
    seconds: float
    stop_reason: str  # "stall" or "max_generations" (evosax: "fixed_generations")
    first_call_s: float | None = None  # evosax: the first call, compilation included

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _result(library, nb, penalty, genome, generations, seconds, stop_reason, **extra) -> BaselineResult:
    g = np.sort(np.mod(np.asarray(genome, np.int64), nb.count))
    t = paper_terms_np(nb, g[None])
    return BaselineResult(library, penalty, g.tolist(), float(t.value[0] + t.violations[0] * PAPER_PENALTY),
                          float(t.value[0]), int(t.violations[0]), int(generations), float(seconds), stop_reason,
                          **extra)


# ---------------------------------------------------------------------- PyGAD
def run_pygad(nb: NumpyBoundary, seed: int, penalty: str = "paper", *, generation_size=60,
              crossover_rate=0.8, mutation_rate=0.12, max_generations=5000,
              stall_generations=1000) -> BaselineResult:
    """PyGAD's GA on one frame, configured as close to the paper as PyGAD allows."""
    import pygad

    n = nb.count

    def fitness_func(ga, solutions, solution_idx):
        return fitness_np(nb, np.asarray(solutions, np.int64), penalty)

    def selection(fitness, num_parents, ga):
        f = np.asarray(fitness, np.float64)
        if np.all(f == 0):  # PyGAD's roulette divides by zero here
            picks = ga.numpy_random_generator.randint(0, f.shape[0], size=num_parents)
            return ga.population[picks].copy(), picks
        return ga.roulette_wheel_selection(f, num_parents)

    ga = pygad.GA(
        num_generations=max_generations - 1,  # + the initial population: max_generations evaluated
        num_parents_mating=generation_size,
        sol_per_pop=generation_size,
        num_genes=4,
        fitness_func=fitness_func,
        fitness_batch_size=generation_size,
        gene_type=int,
        gene_space=range(n),
        init_range_low=0,
        init_range_high=n,
        parent_selection_type="rws" if penalty == "paper" else selection,
        keep_elitism=1,
        crossover_type="single_point",
        crossover_probability=crossover_rate,
        mutation_type="random",
        mutation_probability=mutation_rate,
        stop_criteria=f"saturate_{stall_generations}",
        random_seed=seed,
        save_best_solutions=False,
        save_solutions=False,
        suppress_warnings=True,
    )
    t0 = time.perf_counter()
    ga.run()
    seconds = time.perf_counter() - t0
    solution, _, _ = ga.best_solution(pop_fitness=ga.last_generation_fitness)
    gens = ga.generations_completed + 1
    reason = "max_generations" if gens >= max_generations else "stall"
    return _result("pygad", nb, penalty, solution, gens, seconds, reason)


# ---------------------------------------------------------------------- DEAP
def _deap_creator():
    from deap import base, creator

    if not hasattr(creator, "JGFitness"):
        creator.create("JGFitness", base.Fitness, weights=(1.0,))
        # ``weight`` holds f - min f for tools.selRoulette (it needs non-negative fitness)
        creator.create("JGIndividual", list, fitness=creator.JGFitness, weight=creator.JGFitness)
    return creator


def run_deap(nb: NumpyBoundary, seed: int, penalty: str = "paper", *, generation_size=60,
             crossover_rate=0.8, mutation_rate=0.12, max_generations=5000,
             stall_generations=1000, gain_tol=1e-4) -> BaselineResult:
    """GA.M step by step with DEAP's toolbox on one frame (see the module docstring)."""
    from deap import base, tools

    creator = _deap_creator()
    n = nb.count
    m = generation_size
    half = m // 2
    random.seed(seed)  # DEAP's operators draw from the global ``random`` module

    toolbox = base.Toolbox()
    toolbox.register("gene", random.randrange, n)
    toolbox.register("individual", tools.initRepeat, creator.JGIndividual, toolbox.gene, 4)
    toolbox.register("population", tools.initRepeat, list, toolbox.individual)
    toolbox.register("mate", tools.cxOnePoint)
    toolbox.register("mutate", tools.mutUniformInt, low=0, up=n - 1, indpb=mutation_rate)
    toolbox.register("select", tools.selRoulette, fit_attr="weight")
    toolbox.register("evaluate", lambda pop: fitness_np(nb, np.asarray(pop, np.int64), penalty))

    t0 = time.perf_counter()
    pop = toolbox.population(n=m)
    best, best_f = None, -np.inf
    stall = 0
    gen = 0
    while True:
        gen += 1
        f = toolbox.evaluate(pop)  # the whole generation in one numpy call
        if best is not None:  # the paper's elitism: worst of the new generation <- best
            w = int(np.argmin(f))
            pop[w] = toolbox.clone(best)
            f[w] = best_f
        for ind, v in zip(pop, f):
            ind.fitness.values = (float(v),)
        g = int(np.argmax(f))
        new_best = max(best_f, float(f[g]))
        gain = new_best - best_f
        if f[g] > best_f:
            best, best_f = toolbox.clone(pop[g]), float(f[g])
        stall = 0 if gain > gain_tol else stall + 1
        if stall > stall_generations or gen >= max_generations:
            break
        weights = f - f.min()
        if not (np.isfinite(weights.sum()) and weights.sum() > 0):
            weights = np.ones_like(f)
        for ind, v in zip(pop, weights):
            ind.weight.values = (float(v),)
        offspring = list(map(toolbox.clone, toolbox.select(pop, m)))
        for a, b in zip(offspring[:half], offspring[half:]):
            if random.random() < crossover_rate:
                toolbox.mate(a, b)
        for ind in offspring:
            toolbox.mutate(ind)
        pop = offspring
    seconds = time.perf_counter() - t0
    reason = "max_generations" if stall <= stall_generations else "stall"
    return _result("deap", nb, penalty, best, gen, seconds, reason)


# ---------------------------------------------------------------------- evosax
#: SimpleGA's mutation step, in boundary points (module docstring).
EVOSAX_STD = 10.0


@functools.cache
def evosax_program(generation_size: int = 60, std: float = EVOSAX_STD, masked: bool = False):
    """The jitted run of evosax's ``SimpleGA`` on one frame:
    ``run(boundary, key, generations, crossover_rate) -> (indices (4,), fitness ())``,
    ``fitness`` the project's GA fitness of the best genome (not negated). One program per
    (generation size, std, masked: whether some point is not graspable, u5, as
    ``GAStructure.masked``); the boundary, the generation count and the rate are traced."""
    import jax
    import jax.numpy as jnp
    import optax
    from evosax.algorithms import SimpleGA

    from jaxgrasp.contacts import ColumnTable, contact_columns
    from jaxgrasp.ga.config import GAConfig
    from jaxgrasp.ga.fitness import evaluate

    config = GAConfig.paper()
    structure = config.structure()._replace(generation_size=generation_size, masked=masked)
    params = config.params()
    m = generation_size
    es = SimpleGA(population_size=m, solution=jnp.zeros(4, jnp.float32),
                  std_schedule=optax.constant_schedule(float(std)))

    def indices(x, n):
        return jnp.mod(jnp.floor(x).astype(jnp.int32), n)  # in [0, n): in_range holds

    @jax.jit
    def run(boundary, key, generations, crossover_rate):
        n = boundary.count
        table = ColumnTable(contact_columns(boundary), 0)
        es_params = es.default_params.replace(crossover_rate=crossover_rate)

        def loss(x):  # evosax minimises: the negated GA fitness
            _, fit = evaluate(boundary, indices(x, n), params, structure, table, in_range=True)
            return -fit

        k_pop, k_init, k_loop = jax.random.split(key, 3)
        x0 = jax.random.uniform(k_pop, (m, 4), jnp.float32, 0.0, n.astype(jnp.float32))
        state = es.init(k_init, x0, loss(x0), es_params)

        def generation(_, carry):
            state, k = carry
            k, k_ask, k_tell = jax.random.split(k, 3)
            x, state = es.ask(k_ask, state, es_params)
            state, _ = es.tell(k_tell, x, loss(x), state, es_params)
            return state, k

        state, _ = jax.lax.fori_loop(1, generations, generation, (state, k_loop))
        return indices(state.best_solution, n), -state.best_fitness

    return run


def run_evosax(nb: NumpyBoundary, seed: int, penalty: str = "paper", *, boundary, generations=None,
               generation_size=60, crossover_rate=0.8, std: float = EVOSAX_STD, repeats: int = 3,
               max_generations=5000, **_ignored) -> BaselineResult:
    """evosax's ``SimpleGA`` on one frame for ``generations`` generations (default
    ``max_generations``), one jitted loop (module docstring).

    Args:
      nb: the frame in numpy (the result's terms are recomputed in float64, as the others').
      boundary: the same frame as a ``jaxgrasp.Boundary`` (the fitness is the JAX kernel).
      generations: generations evaluated, the first (random) one included.
      repeats: timed calls after the first (compiling) one: ``seconds`` is their median.
      **_ignored: the stall options of the other baselines (SimpleGA has no stall rule).
    """
    import jax

    if penalty != "paper":
        raise ValueError("run_evosax uses the project's GA fitness (penalty='paper') only, got "
                         f"{penalty!r}")
    gens = int(max_generations if generations is None else generations)
    if gens < 1:
        raise ValueError(f"generations must be >= 1, got {gens}")
    run = evosax_program(int(generation_size), float(std), not boundary.all_graspable())
    key = jax.random.key(seed)
    args = (boundary, key, np.int32(gens), np.float32(crossover_rate))
    t0 = time.perf_counter()
    idx, _ = jax.block_until_ready(run(*args))
    first = time.perf_counter() - t0
    times = []
    for _ in range(max(int(repeats), 0)):
        t0 = time.perf_counter()
        idx, _ = jax.block_until_ready(run(*args))
        times.append(time.perf_counter() - t0)
    seconds = float(np.median(times)) if times else first
    return _result("evosax", nb, penalty, np.asarray(idx), gens, seconds, "fixed_generations",
                   first_call_s=first)


BASELINES = {"pygad": run_pygad, "deap": run_deap, "evosax": run_evosax}
#: Baselines on the project's JAX kernel: they take the frame as ``boundary=`` and the
#: generations to run as ``generations=`` (the speedup targets against the fastest
#: numpy baseline leave them out).
JAX_BASELINES = ("evosax",)
