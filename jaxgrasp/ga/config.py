"""The GA's configuration: what it is asked to do, split into what compiles and what is traced.

``GAConfig`` is a frozen dataclass of the GA's parameters with the measured best variant as
defaults, and ``GAConfig.paper()`` the paper's GA. Its structure (``GAStructure``:
generation size, encoding, selection, elitism, polish, gene sampling) is static: each
structure compiles once. Its rates, limits, separation and travel weight (``GAParams``) are
traced arrays, so configs that differ only in them share one compiled program, and
``solve_batch(..., params=...)`` takes them per frame (a sweep in one program).

This module imports no JAX: it is what configuration files and result writers read.
"""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

# (the objectives and slide tolerances the command line offers: defined where it reads them without NumPy)
from ..choices import DEFAULT_SLIDE_TOLERANCE_PX, MAX_SLIDE_TOLERANCE_MM, OBJECTIVES
from ..problem import DEFAULT_NORMAL_TOLERANCE_DEG, DEFAULT_SLIDE_TOLERANCE_MM, FRICTIONLESS_FINGERS, GraspProblem
from ..toml_tables import check_table_keys, dataclass_from_table, read_toml  # (read_toml importable here, as before)

if TYPE_CHECKING:  # annotations only: importing this module must not start JAX
    import jax

ENCODINGS = ("positions", "bitstring")
SELECTIONS = ("paper", "feasible", "zero")
ELITISMS = ("paper", "gordy")
POLISHES = ("none", "single", "pairs", "triples")
GENE_SAMPLINGS = ("uniform", "moment")
# (DEFAULT_NORMAL_TOLERANCE_DEG, DEFAULT_SLIDE_TOLERANCE_MM: the problem's defaults, ``jaxgrasp.problem``)

#: ``stop_reason`` codes of a solve result, and their names (in records).
STOP_RUNNING, STOP_STALL, STOP_MAX_GENERATIONS = 0, 1, 2
#: A frame solved by the exact solver (``certified``): its grasp is the proven optimum.
STOP_PROVEN = 3
STOP_REASONS = {STOP_RUNNING: "running", STOP_STALL: "stall", STOP_MAX_GENERATIONS: "max_generations",
                STOP_PROVEN: "proven"}


#: The tables a config file may have.
CONFIG_TABLES = ("ga", "problem", "track")


def config_tables(data: dict, source: str) -> tuple[dict, dict | None, dict]:
    """A config file's tables: (``[ga]``, ``[problem]`` or None, ``[track]``); a file of
    no tables holds GA keys at the top level.

    >>> config_tables({"mutation_rate": 0.2}, "f.toml")
    ({'mutation_rate': 0.2}, None, {})

    Raises:
      ValueError: a table other than CONFIG_TABLES, or top-level keys beside the tables.
    """
    if not set(CONFIG_TABLES) & set(data):
        return data, None, {}
    other = sorted(set(data) - set(CONFIG_TABLES))
    if other:
        raise ValueError(f"config {source}: unknown table(s) or key(s) {other} beside [ga], [problem] and [track]")
    return data.get("ga", {}), data.get("problem"), data.get("track", {})


@dataclasses.dataclass(frozen=True)
class GAConfig:
    """GA parameters. The defaults are the measured best variant (docs/performance.md, "GA"): the
    paper's numbers (section 4) except a mutation rate of 0.30, with the ``feasible``
    roulette, genes redrawn in proportion to |m|^2, and a final polish by two- and
    three-finger moves (``triples``). ``GAConfig.paper()`` is the paper's GA.

    Attributes:
      generation_size: m, the population size (even, >= 4). Static: changing it recompiles.
      crossover_rate: probability that a pair (i, i + m/2) crosses, in [0, 1].
      mutation_rate: probability that a gene is redrawn, in [0, 1]. For ``bitstring`` it
        applies per bit scaled by 4 / N (the expected number of redrawn genes per genome
        equals that of ``positions``); the paper's literal per-bit rate would redraw ~27
        bits of a 226-point string every generation and never keep four fingers.
      max_generations: the most iterations (> 0).
      stall_generations: stop after this many iterations without a gain (> 0).
      gain_tol: the smallest gain that resets the stall counter (GA.M: 1e-4).
      elitism: ``paper`` (worst of each new generation <- previous best) or ``gordy``
        (every 50 iterations the best replaces the last genome).
      encoding: ``positions`` (four integer indices) or ``bitstring`` (one bit a point).
      selection: ``paper``: roulette on (f - min f) ** (1 + ln(t) / 100) with the -1e20
        penalties, as in GA.M (every feasible genome then weighs the same in float);
        ``feasible``: the same roulette over the feasible genomes only, shifted by the
        smallest feasible value, which keeps the pressure among feasible grasps;
        ``zero``: GA.M's roulette with 0 instead of -1e20 for infeasible genomes.
      min_separation_mm: the smallest distance between two fingertips (0 in the paper).
      polish: ``none``, ``single``, ``pairs`` or ``triples``: after the GA stops, move one
        finger, two, or two and three (two of the three among the TRIPLE_TOP largest |m|)
        at a time to their best placement while the key improves (see ``polish``).
      gene_sampling: ``uniform`` (GA.M: a redrawn gene is uniform over the N points) or
        ``moment`` (proportional to m_i^2: the objective sums |m_i|, so the points with
        large moments are where optima lie; every point keeps a non-zero chance).
      travel_weight: beyond the paper, when tracking: a feasible grasp's fitness is its
        value minus travel_weight x the fingers' total travel (mm) from the previous
        frame's grasp (fingers matched to minimise travel). 0 (the paper) by default.
      objective: the value maximised among feasible grasps: ``paper`` (eq. 2) or
        ``epsilon`` (the Ferrari-Canny quality). Static.
      normal_tolerance_deg, slide_tolerance_mm: beyond the paper, robust closure: a grasp
        is feasible only if it stays in form closure when every contact normal turns by up
        to ``normal_tolerance_deg`` and every contact slides by up to
        ``slide_tolerance_mm`` along the boundary (``closure.robust_of_contacts``): the
        perception error a grasp planned on a camera frame meets on the real object. Both
        0 (the paper): the exact test alone. The tolerances are traced; whether there is
        one at all is static.
    """

    generation_size: int = 60
    crossover_rate: float = 0.80
    mutation_rate: float = 0.30
    max_generations: int = 5000
    stall_generations: int = 1000
    gain_tol: float = 1e-4
    elitism: str = "paper"
    encoding: str = "positions"
    selection: str = "feasible"
    min_separation_mm: float = 0.0
    travel_weight: float = 0.0
    polish: str = "triples"
    gene_sampling: str = "moment"
    objective: str = "paper"
    normal_tolerance_deg: float = DEFAULT_NORMAL_TOLERANCE_DEG
    slide_tolerance_mm: float = DEFAULT_SLIDE_TOLERANCE_MM

    def __post_init__(self):
        m = self.generation_size
        if not isinstance(m, int) or isinstance(m, bool) or m < 4 or m % 2:
            raise ValueError(f"generation_size must be an even integer >= 4, got {m!r}")
        for name in ("crossover_rate", "mutation_rate"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
        for name in ("max_generations", "stall_generations"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if not isinstance(self.gain_tol, (int, float)) or self.gain_tol < 0:
            raise ValueError(f"gain_tol must be >= 0, got {self.gain_tol!r}")
        v = self.travel_weight
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"travel_weight must be a finite number >= 0, got {v!r}")
        for name in ("min_separation_mm", "normal_tolerance_deg", "slide_tolerance_mm"):
            v = getattr(self, name)
            # (a config is written as JSON: no NumPy scalars)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{name} must be a Python int or float, got {v!r}")
        for name, allowed in (("elitism", ELITISMS), ("encoding", ENCODINGS), ("selection", SELECTIONS),
                              ("polish", POLISHES), ("gene_sampling", GENE_SAMPLINGS), ("objective", OBJECTIVES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"unknown {name} {getattr(self, name)!r}; choose one of {allowed}")
        self.problem  # the problem fields' ranges: GraspProblem's checks, one definition

    @classmethod
    def paper(cls) -> "GAConfig":
        """The paper's GA: 60, 0.80, 0.12, 5000, 1000, GA.M's roulette with the -1e20
        penalties, the paper's elitism, no polish, the exact closure test without margin. The genome is four positions, the
        same search space as the paper's bit string and the better encoding
        (docs/performance.md, "Encodings"); ``GAConfig.paper().replace(encoding="bitstring")``
        is the literal string."""
        return cls(mutation_rate=0.12, selection="paper", elitism="paper", encoding="positions", polish="none",
                   gene_sampling="uniform", objective="paper", normal_tolerance_deg=0.0, slide_tolerance_mm=0.0)

    @classmethod
    def from_toml(cls, path) -> "GAConfig":
        """Read a config from a TOML file (``config_tables``: keys under ``[ga]`` with a
        ``[problem]`` table over them, or GA keys at the top level); ``load_config`` also
        reads its ``[track]`` table.

        Raises:
          ValueError: a missing or unreadable file, invalid TOML, unknown keys or values
            out of range (the message names the file).
        """
        ga, problem, _ = config_tables(read_toml(path), str(path))
        return cls.from_dict(ga, source=str(path)).with_problem_table(problem, ga, str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> "GAConfig":
        """A config from a dict of ``GAConfig`` fields (a ``[ga]`` table).

        Raises:
          ValueError: unknown keys, or values of the wrong type or out of range (the
            message starts with ``source``).
        """
        return dataclass_from_table(cls, data, source, "GA")

    def with_problem_table(self, table: dict | None, ga_table: dict, source: str) -> "GAConfig":
        """This config (read from ``ga_table``) with a config file's ``[problem]`` table over
        its problem: the keys the table names replace the config's, the others stay as
        ``[ga]`` (or the defaults) set them. None: no such table.

        >>> GAConfig.paper().with_problem_table({"min_separation_mm": 4}, {}, "f.toml").problem == (
        ...     GraspProblem.paper().replace(min_separation_mm=4))
        True

        Raises:
          ValueError: a key in both tables, an unknown key or a bad value, or a problem this
            GA does not plan (each message starts with ``source``).
        """
        if table is None:
            return self
        both = sorted(set(table) & set(ga_table))
        if both:
            raise ValueError(f"{source}: {both} in both [ga] and [problem]: give each once (in [problem])")
        check_table_keys(GraspProblem, table, source, "problem")
        try:  # (the values are checked on the merged problem)
            problem = self.problem.replace(**table)
        except (TypeError, ValueError) as err:  # (the table with [ga]'s problem fields)
            raise ValueError(f"{source}: {err}") from None
        if problem.fingers != FRICTIONLESS_FINGERS or not problem.frictionless:
            raise ValueError(f"{source}: [problem] asks for {problem.fingers} fingers with friction "
                             f"{problem.friction:g}; a config file's GA plans four frictionless fingers (on "
                             f"the command line: --fingers, --friction; in a sweep: fingers, friction; in "
                             f"Python: {problem.solvers()})")
        return self.with_problem(problem)

    def replace(self, **changes) -> "GAConfig":
        """A copy with some fields changed (validated like a new config)."""
        return dataclasses.replace(self, **changes)

    def structure(self) -> "GAStructure":
        """The static part: what a change of recompiles."""
        return GAStructure(self.generation_size, self.encoding, self.selection, self.elitism, self.polish,
                           self.gene_sampling, self.objective, self.robust)

    def slide_at_scale(self, mm_per_px, slide_px: float = DEFAULT_SLIDE_TOLERANCE_PX) -> "GAConfig":
        """The config with its slide tolerance given in pixels of a camera frame
        (``GraspProblem.slide_at_scale``): ``slide_px`` x the frame's mm per pixel (the
        larger of two scales), so that a frame at 0.1 mm a pixel is planned with the
        camera's error (0.05 mm), not 0.5 mm (five pixels).

        >>> GAConfig().slide_at_scale(0.1).slide_tolerance_mm
        0.05
        >>> GAConfig().slide_at_scale((1.0, 2.0), slide_px=0.25).slide_tolerance_mm
        0.5

        Raises:
          ValueError: the slide in mm exceeds MAX_SLIDE_TOLERANCE_MM.
        """
        return self.replace(slide_tolerance_mm=self.problem.slide_at_scale(mm_per_px, slide_px).slide_tolerance_mm)

    @property
    def problem(self) -> GraspProblem:
        """The grasp problem this config's fields describe: four frictionless fingers, its
        objective, tolerances and separation (what a solver given no ``problem=`` solves).

        >>> GAConfig().problem == GraspProblem(), GAConfig.paper().problem == GraspProblem.paper()
        (True, True)
        """
        return GraspProblem(FRICTIONLESS_FINGERS, 0.0, self.objective, self.normal_tolerance_deg,
                            self.slide_tolerance_mm, self.min_separation_mm)

    def with_problem(self, problem: GraspProblem, where: str = "GAConfig.with_problem") -> "GAConfig":
        """This config solving ``problem``: its objective, tolerances and separation
        replaced by the problem's (the GA's own parameters kept).

        >>> GAConfig.paper().with_problem(GraspProblem()) == GAConfig.paper().replace(
        ...     normal_tolerance_deg=3.0, slide_tolerance_mm=0.5)
        True

        Raises:
          TypeError: ``problem`` is not a ``GraspProblem``.
          ValueError: a problem of fewer fingers or with friction (the four-finger GA does
            not solve it; the message names what does).
        """
        if not isinstance(problem, GraspProblem):
            raise TypeError(f"{where}: problem must be a GraspProblem, got {type(problem).__name__}")
        problem.require(where, (FRICTIONLESS_FINGERS,), False)
        return self.replace(objective=problem.objective, normal_tolerance_deg=problem.normal_tolerance_deg,
                            slide_tolerance_mm=problem.slide_tolerance_mm, min_separation_mm=problem.min_separation_mm)

    @property
    def robust(self) -> bool:
        """Whether feasibility includes the robust closure margin (a tolerance is set)."""
        return self.problem.robust

    def params(self) -> "GAParams":
        """The traced part, as 0-d numpy arrays: they go to the device with the call (a
        ``jnp.asarray`` each would compile a small program on the first call)."""
        f32 = np.float32
        return GAParams(
            crossover_rate=np.asarray(self.crossover_rate, f32),
            mutation_rate=np.asarray(self.mutation_rate, f32),
            max_generations=np.asarray(self.max_generations, np.int32),
            stall_generations=np.asarray(self.stall_generations, np.int32),
            gain_tol=np.asarray(self.gain_tol, f32),
            min_separation_mm=np.asarray(self.min_separation_mm, f32),
            travel_weight=np.asarray(self.travel_weight, f32),
            normal_tolerance=np.asarray(math.radians(self.normal_tolerance_deg), f32),
            slide_tolerance_mm=np.asarray(self.slide_tolerance_mm, f32),
        )


class GAStructure(NamedTuple):
    """The static (compile-time) part of a config; the defaults are ``GAConfig()``'s."""

    generation_size: int = 60
    encoding: str = "positions"
    selection: str = "feasible"
    elitism: str = "paper"
    polish: str = "triples"
    gene_sampling: str = "moment"
    objective: str = "paper"
    robust: bool = True
    # some point of the frames may not be a contact (Boundary.graspable): the fitness gathers
    # the mask (u5 of objective.terms_of_contacts). False, set by solve_batch and track where
    # every point of their frames is graspable, skips that gather: u5 is 0 there, the answer
    # the same and each generation cheaper
    masked: bool = True


class GAParams(NamedTuple):
    """The traced part of a config: scalars, or arrays with a leading batch axis."""

    crossover_rate: jax.Array
    mutation_rate: jax.Array
    max_generations: jax.Array
    stall_generations: jax.Array
    gain_tol: jax.Array
    min_separation_mm: jax.Array
    travel_weight: jax.Array
    normal_tolerance: jax.Array  # rad
    slide_tolerance_mm: jax.Array
