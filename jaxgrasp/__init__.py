"""jaxgrasp: vision-based regrasp planning for deforming 2D objects, in JAX.

The reference implementation of Dutta, Obinata and Terachi (2007): four frictionless
fingertip contacts in exact form closure, chosen by a genetic algorithm that runs as one
jit-compiled program over genomes and frames.

    import jax, jaxgrasp as jg
    b = jg.Boundary.from_points(points_mm)
    r = jg.solve(b, jg.GAConfig(), jax.random.key(0))

The layers, in the direction of their imports (docs/design.md):

    boundary -> contacts -> closure -> objective -> ga -> regrasp, exact -> pipeline -> cli
    vision, datasets (frames and files -> Boundary); results, annotate, plot (output)

Names are imported on first use, so ``import jaxgrasp`` is cheap and the I/O layers that
need no JAX (``jaxgrasp.results``, ``jaxgrasp.ga.config``) do not start it.
"""
from __future__ import annotations

from .lazy import lazy_attributes

__version__ = "0.2.0"

#: The public API: each name and the module it lives in.
_EXPORTS = {
    **dict.fromkeys(["Boundary", "bucket_for", "pad_boundaries", "self_crossing", "BUCKET_MULTIPLE", "MAX_BUCKET"],
                     "boundary"),
    **dict.fromkeys(["Contacts", "BoundaryScalars", "gather_contacts"], "contacts"),
    **dict.fromkeys(["FORM_CLOSURE_TOL", "form_closure", "accessibility_closure", "epsilon_quality",
                     "contact_wrenches", "closure_cofactors", "cofactors_of_contacts", "closure_of_cofactors",
                     "epsilon_of_contacts", "accessibility_of_arcs", "Tolerance", "robust_margin",
                     "Robustness", "robust_of_contacts", "wrench_perturbation", "point_reach", "contact_reach",
                     "margin_of_contacts"], "closure"),
    **dict.fromkeys(["FRICTION_CLOSURE_TOL", "force_closure", "ferrari_canny_l1", "ferrari_canny_linf", "gws_volume",
                     "friction_margin", "friction_margin_of_points", "friction_wrenches", "edge_wrenches",
                     "force_closure_of_wrenches", "ferrari_canny_l1_of_wrenches", "ferrari_canny_linf_of_wrenches",
                     "gws_volume_of_wrenches", "friction_optimum", "FrictionOptimum", "friction_ga",
                     "FrictionGAConfig", "FrictionGAResult"], "friction"),
    **dict.fromkeys(["track_friction", "plan_frame", "FrictionGrasp", "FrictionTrack"], "friction.track"),
    **dict.fromkeys(["ObjectiveTerms", "paper_objective", "paper_terms", "terms_of_contacts", "fitness",
                     "penalized"], "objective"),
    **dict.fromkeys(["GraspProblem"], "problem"),
    **dict.fromkeys(["GAConfig", "GAParams", "GAStructure", "GAState", "SolveResult", "solve", "solve_batch",
                     "polish", "STOP_REASONS", "use_cpu_cores"], "ga"),
    **dict.fromkeys(["TrackConfig", "TrackCarry", "TrackResult", "map_contacts", "track"], "regrasp"),
    **dict.fromkeys(["ExhaustiveResult", "exhaustive", "exhaustive_batch", "warm_incumbents"], "exact"),
    **dict.fromkeys(["RefineConfig", "RefineResult", "refine_frames"], "refine"),
    **dict.fromkeys(["SyntheticSuite", "synthetic_suite"], "shapes"),
    **dict.fromkeys(["load_config"], "configs"),
}
#: Subpackages and modules reachable as attributes (``jg.vision``, ``jg.datasets``, ...).
_MODULES = ("boundary", "contacts", "closure", "objective", "problem", "ga", "regrasp", "refine", "exact", "shapes", "vision",
            "datasets", "friction",
            "configs", "results", "annotate", "render", "pipeline", "progress", "demo", "plot", "cli")

__all__ = sorted(_EXPORTS) + ["__version__"]


__getattr__, __dir__ = lazy_attributes(__name__, globals(), _EXPORTS, _MODULES)
