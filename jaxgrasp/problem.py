"""The grasp problem: what a grasp is asked to be, apart from the solver that finds it.

A ``GraspProblem`` says how many fingertips touch the object (k = 2, 3 or 4 point contacts),
their Coulomb friction coefficient mu (0: the paper's frictionless contacts), what is
maximised among the feasible grasps (the objective), the robust tolerances a feasible grasp
must survive, and the smallest distance between two fingertips. Which points may be
contacts is the frame's data (``Boundary.graspable``: e.g. not where the object leaves the
camera's frame), so it travels with the boundary, not with the problem.

The solvers take the problem and keep their own parameters apart: ``GAConfig`` (the
four-finger GA: ``solve``, ``solve_batch``, ``track``), ``exhaustive`` and certified
tracking for k = 4 and mu = 0; ``friction_optimum`` and ``friction_ga`` for k = 2, 3, 4 with
mu > 0. A ``GAConfig`` still carries the fields of a frictionless four-finger problem (its
``problem``), so that every config file, sweep and call written before the problem type
means what it meant; a ``problem=`` given to a solver replaces them.

Defaults that depend on (k, mu), resolved when the problem is made:
- the objective: the paper's (eq. 2) for four frictionless fingers, the Ferrari-Canny
  epsilon otherwise. Eq. 2 rewards the moments of four frictionless normals, a quantity
  with no meaning for friction cones; epsilon (the largest disturbance wrench every
  direction resists, per unit of contact force) is the field's measure for any k and mu
  (GraspIt!, Dex-Net) and needs no choice of weights.
- the robust tolerances: ``DEFAULT_NORMAL_TOLERANCE_DEG`` and ``DEFAULT_SLIDE_TOLERANCE_MM``
  for four frictionless fingers (the camera's measured error); 0 for frictional problems
  (exact force closure: the field's definition). A frictional problem with tolerances asks
  *robust* force closure: ``friction_margin`` > 0 under them, which the frictional solvers
  test exactly as they test closure (``friction.problem``); ``jaxgrasp track --friction``
  plans with the camera's tolerances by default.

This module imports no JAX: configuration files and result writers read it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .choices import DEFAULT_SLIDE_TOLERANCE_PX, MAX_SLIDE_TOLERANCE_MM, OBJECTIVES
from .toml_tables import dataclass_from_table

__all__ = ["DEFAULT_NORMAL_TOLERANCE_DEG", "DEFAULT_SLIDE_TOLERANCE_MM", "FINGERS", "FRICTIONLESS_FINGERS",
           "GraspProblem", "problem_of"]

#: The default robust closure tolerances of four frictionless fingers: a contact's normal
#: may be off by this many degrees and its position by this many mm along the boundary
#: (chosen from the measured error of the sub-pixel boundary model: docs/performance.md,
#: "Grasps on the real object").
DEFAULT_NORMAL_TOLERANCE_DEG = 3.0
DEFAULT_SLIDE_TOLERANCE_MM = 0.5
#: The numbers of fingers a problem may have.
FINGERS = (2, 3, 4)
#: Frictionless point contacts reach planar form closure with four fingers and no fewer.
FRICTIONLESS_FINGERS = 4


@dataclasses.dataclass(frozen=True)
class GraspProblem:
    """What a feasible grasp is and what is maximised among them.

    Attributes:
      fingers: k, the point contacts of a grasp: 2, 3 or 4.
      friction: mu, the Coulomb friction coefficient of every contact (>= 0; 0 is the
        paper's frictionless contact, which needs k = 4).
      objective: ``"paper"`` (eq. 2, four frictionless fingers only) or ``"epsilon"`` (the
        Ferrari-Canny L1 quality). None: ``"paper"`` for k = 4, mu = 0, else ``"epsilon"``.
      normal_tolerance_deg, slide_tolerance_mm: robust closure: a feasible grasp stays
        closed when every contact normal turns by up to ``normal_tolerance_deg`` (in
        [0, 90)) and every contact slides by up to ``slide_tolerance_mm`` (in [0,
        MAX_SLIDE_TOLERANCE_MM]) along the boundary; both 0: the exact test. None: the
        module's defaults for four frictionless fingers, 0 for a frictional problem.
      min_separation_mm: the smallest distance between two fingertips (>= 0).

    >>> p = GraspProblem()
    >>> p.fingers, p.friction, p.objective, p.normal_tolerance_deg, p.slide_tolerance_mm, p.min_separation_mm
    (4, 0.0, 'paper', 3.0, 0.5, 0.0)
    >>> GraspProblem(fingers=2, friction=0.5).objective, GraspProblem.paper().robust
    ('epsilon', False)
    """

    fingers: int = FRICTIONLESS_FINGERS
    friction: float = 0.0
    objective: str | None = None
    normal_tolerance_deg: float | None = None
    slide_tolerance_mm: float | None = None
    min_separation_mm: float = 0.0

    def __post_init__(self):
        k = self.fingers
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or int(k) not in FINGERS:
            raise ValueError(f"fingers must be one of {FINGERS}, got {k!r}")
        mu = _number("friction", self.friction)
        if mu < 0:
            raise ValueError(f"friction must be a finite number >= 0, got {self.friction!r}")
        if mu == 0 and int(k) != FRICTIONLESS_FINGERS:
            raise ValueError(f"{int(k)} frictionless fingers never hold a planar object (form closure needs "
                             f"{FRICTIONLESS_FINGERS}): give friction > 0 or fingers=4")
        frictionless = mu == 0
        objective = self.objective
        if objective is None:
            objective = "paper" if frictionless else "epsilon"
        if objective not in OBJECTIVES:
            raise ValueError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
        if objective == "paper" and not frictionless:
            raise ValueError("the paper's objective (eq. 2) is defined for four frictionless fingers; a problem "
                             "with friction maximises objective='epsilon'")
        normal = self.normal_tolerance_deg
        normal = (DEFAULT_NORMAL_TOLERANCE_DEG if frictionless else 0.0) if normal is None else normal
        slide = self.slide_tolerance_mm
        slide = (DEFAULT_SLIDE_TOLERANCE_MM if frictionless else 0.0) if slide is None else slide
        if not 0 <= _number("normal_tolerance_deg", normal) < 90:
            raise ValueError(f"normal_tolerance_deg must be in [0, 90), got {normal!r}")
        if not 0 <= _number("slide_tolerance_mm", slide) <= MAX_SLIDE_TOLERANCE_MM:
            raise ValueError(f"slide_tolerance_mm must be in [0, {MAX_SLIDE_TOLERANCE_MM}], got {slide!r}")
        if _number("min_separation_mm", self.min_separation_mm) < 0:
            raise ValueError(f"min_separation_mm must be a finite number >= 0, got {self.min_separation_mm!r}")
        for name, value in (("fingers", int(k)), ("friction", mu), ("objective", objective),
                            ("normal_tolerance_deg", float(normal)), ("slide_tolerance_mm", float(slide)),
                            ("min_separation_mm", float(self.min_separation_mm))):
            object.__setattr__(self, name, value)  # the resolved defaults (a frozen dataclass)

    @classmethod
    def paper(cls) -> "GraspProblem":
        """The paper's problem: four frictionless fingers, eq. 2, the exact closure test."""
        return cls(objective="paper", normal_tolerance_deg=0.0, slide_tolerance_mm=0.0)

    @classmethod
    def from_dict(cls, data: dict, source: str = "problem") -> "GraspProblem":
        """A problem from a dict of its fields (a ``[problem]`` table).

        Raises:
          ValueError: unknown keys or bad values (the message starts with ``source``).
        """
        return dataclass_from_table(cls, data, source, "problem")

    def replace(self, **changes) -> "GraspProblem":
        """A copy with some fields changed; the defaults that depend on (k, mu) are
        resolved again where a change of ``fingers`` or ``friction`` leaves them unnamed
        and they hold the old problem's default (a value equal to the default, given or
        not, counts as the default: name it to keep it).

        >>> GraspProblem().replace(fingers=3, friction=0.3).objective
        'epsilon'
        """
        if {"fingers", "friction"} & set(changes):
            for name in ("objective", "normal_tolerance_deg", "slide_tolerance_mm"):
                if name not in changes and getattr(self, name) == getattr(GraspProblem(self.fingers, self.friction),
                                                                          name):
                    changes[name] = None  # it was the default: take the new problem's
        return dataclasses.replace(self, **changes)

    @property
    def frictionless(self) -> bool:
        """mu = 0: the paper's contacts."""
        return self.friction == 0

    @property
    def robust(self) -> bool:
        """Whether feasibility includes the robust closure margin (a tolerance is set)."""
        return self.normal_tolerance_deg > 0 or self.slide_tolerance_mm > 0

    def fields(self) -> dict:
        """The fields as a dict (``from_dict`` reads it back)."""
        return dataclasses.asdict(self)

    def slide_at_scale(self, mm_per_px, slide_px: float = DEFAULT_SLIDE_TOLERANCE_PX) -> "GraspProblem":
        """The problem with its slide tolerance given in pixels of a camera frame:
        ``slide_px`` x the frame's mm per pixel (the larger of two scales). (A frictional
        problem then asks robust force closure under it.)

        >>> GraspProblem().slide_at_scale(0.1).slide_tolerance_mm
        0.05

        Raises:
          ValueError: the slide in mm exceeds MAX_SLIDE_TOLERANCE_MM.
        """
        scale = max(float(v) for v in np.atleast_1d(np.asarray(mm_per_px, np.float64)))
        slide_mm = round(float(slide_px) * scale, 12)
        if slide_mm > MAX_SLIDE_TOLERANCE_MM:
            raise ValueError(f"a slide tolerance of {slide_px} px at {scale} mm per pixel is {slide_mm} mm, more "
                             f"than the largest {MAX_SLIDE_TOLERANCE_MM} mm a boundary's turn rate covers; "
                             f"give a smaller slide tolerance in pixels")
        return self.replace(slide_tolerance_mm=slide_mm)

    def closure_terms(self) -> str:
        """What this problem calls closure, in the words of an infeasible record's reason.

        >>> GraspProblem().closure_terms(), GraspProblem.paper().replace(min_separation_mm=4).closure_terms()
        ('robust form closure', 'form closure with contacts at least 4 mm apart')
        >>> GraspProblem(fingers=3, friction=0.5).closure_terms()
        'force closure with friction 0.5'
        """
        if self.frictionless:
            terms = "robust form closure" if self.robust else "form closure"
        else:
            terms = ("robust force closure" if self.robust else "force closure") + f" with friction {self.friction:g}"
        if self.min_separation_mm > 0:
            terms += f" with contacts at least {self.min_separation_mm:g} mm apart"
        return terms

    def feasibility_key(self) -> tuple:
        """What the optimum depends on: (objective, separation, normal and slide tolerances),
        then (fingers, friction) where they are not the paper's (so that the keys of every
        frictionless four-finger problem are what they were before friction)."""
        key = (self.objective, float(self.min_separation_mm), float(self.normal_tolerance_deg),
               float(self.slide_tolerance_mm))
        if self.fingers == FRICTIONLESS_FINGERS and self.frictionless:
            return key
        return key + (self.fingers, float(self.friction))

    def solvers(self) -> str:
        """Which solvers take this problem, in words (for messages).

        >>> GraspProblem(fingers=4, friction=0.5).solvers().split(",")[0]
        'jaxgrasp.friction_ga(boundary'
        """
        if self.frictionless:
            return ("jaxgrasp.solve, solve_batch and track plan it (the GA), jaxgrasp.exhaustive and track_exact "
                    "prove it")
        return ("jaxgrasp.friction_ga(boundary, problem, key) plans it, jaxgrasp.friction_optimum(boundary, problem) "
                "proves it")

    def require(self, where: str, fingers: tuple[int, ...], frictional: bool) -> None:
        """Refuse a problem the solver ``where`` does not solve: its fingers not among
        ``fingers``, or friction where the solver has none (or none where it needs it).

        Raises:
          ValueError: naming the problem and what solves it (``solvers``).
        """
        if self.fingers not in fingers or self.frictionless == frictional:
            counts = " or ".join(map(str, fingers)) if len(fingers) < 3 else \
                f"{', '.join(map(str, fingers[:-1]))} or {fingers[-1]}"
            raise ValueError(f"{where} solves {counts} "
                             f"{'frictional' if frictional else 'frictionless'} fingers, not "
                             f"{self.fingers} with friction {self.friction:g}: {self.solvers()}")


def problem_of(where: str, value) -> GraspProblem:
    """The ``GraspProblem`` of ``value``: a problem itself, or what a config (``GAConfig``)
    carries as its ``problem``.

    Raises:
      TypeError: ``value`` is neither.
    """
    if isinstance(value, GraspProblem):
        return value
    problem = getattr(value, "problem", None)
    if isinstance(problem, GraspProblem):
        return problem
    raise TypeError(f"{where}: expected a GraspProblem (or a GAConfig, whose .problem it reads), "
                    f"got {type(value).__name__}")


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v
