"""Planar grasps of k point contacts with Coulomb friction: the friction-cone edge wrenches,
force closure, the Ferrari-Canny L1 and L-infinity qualities, the grasp wrench space volume
and the robust margin. Batched, jit- and vmap-safe, float32; conventions of
``jaxgrasp.closure`` (w = (f, (p - c) x f / rho), inward unit normals).

Each kernel on a boundary takes ``(boundary, indices (..., k), mu, ...)``; each has a twin
``*_of_wrenches`` on a (..., k, e, 3) array of edge wrenches (``edge_wrenches`` builds it
from raw points and normals). With k = 4 and mu = 0, ``force_closure`` and
``ferrari_canny_l1`` are ``closure.form_closure`` and ``closure.epsilon_quality``.

Solvers of two, three and four frictional fingers (``problem``: graspable, separated, in force
closure; by eps_1): ``friction_optimum`` (the proven optimum, ``exhaustive``) and
``friction_ga`` (the GA with a coordinate polish and ``completion`` moves, ``ga``).
"""
from __future__ import annotations

from .completion import best_completion, completion_sweeps
from .exhaustive import FrictionOptimum, friction_optimum
from .ga import FrictionGAConfig, FrictionGAResult, friction_ga
from .margin import friction_margin, friction_margin_of_points, friction_reach
from .quality import (DEGENERATE_TOL, FRICTION_CLOSURE_TOL, ferrari_canny_l1, ferrari_canny_l1_of_wrenches,
                      ferrari_canny_linf, ferrari_canny_linf_of_wrenches, force_closure, force_closure_of_wrenches)
from .volume import gws_volume, gws_volume_of_wrenches
from .wrenches import EdgeSet, edge_wrenches, friction_wrenches

__all__ = ["DEGENERATE_TOL", "FRICTION_CLOSURE_TOL", "EdgeSet", "FrictionGAConfig", "FrictionGAResult",
           "FrictionOptimum", "best_completion", "completion_sweeps", "edge_wrenches", "ferrari_canny_l1",
           "ferrari_canny_l1_of_wrenches", "ferrari_canny_linf", "ferrari_canny_linf_of_wrenches", "force_closure",
           "force_closure_of_wrenches", "friction_ga", "friction_margin", "friction_margin_of_points",
           "friction_optimum", "friction_reach", "friction_wrenches", "gws_volume", "gws_volume_of_wrenches"]
