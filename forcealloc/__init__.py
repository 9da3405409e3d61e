"""forcealloc — optimal foot-force distribution for legged robots.

Every classical force-distribution method, written declaratively over one shared stance
description and measured against the others::

    import forcealloc as fa
    s = fa.Stance(contacts=[fa.Contact((0.3, 0.2, -0.25), mu=0.6), ...],
                  load=fa.Wrench(force=(0, 0, -250)))
    sol = fa.solve(s, method="socp_cone")
    sol.forces, sol.status, sol.required_mu

Conventions (frames, units, signs, statuses, tolerances): ``docs/conventions.md``.  The core never imports a
formulation at import time; ``forcealloc.formulations`` is loaded on first use.
"""

from __future__ import annotations

from .errors import (ForceAllocError, MethodNotFound, NoSolutionFound, NotApplicable,
                     ProblemError, SolverError)
from .friction import FrictionRequirement, required_friction
from .friction_models import (EXACT_CONE, INSCRIBED_PYRAMID, NO_FRICTION, OUTER_PYRAMID, SMOOTH_CONE,
                              ExactCone, FrictionModel, NoFriction, Polyhedral, SmoothCone,
                              friction_model, friction_models, register_friction_model,
                              unregister_friction_model)
from .registry import (MethodSpec, cache_info, clear_caches, get_method, method_names, methods,
                       register, unregister)
from .solution import Solution
from .solve import solve
from .statement import Objective, Statement
from .stance import Contact, Stance, Wrench, contact_frame, grasp_matrix
from .gaits import GaitCycle
from .batch import StanceBatch
from .cycle import CycleSolution, solve_cycle
from .metrics import compare, cycle_metrics, walkable_mu
from .sweep import sweep
from .codegen import codegen
from .sensitivity import (CycleSensitivity, NotDifferentiable, RequiredMuGradient, Sensitivity,
                          cycle_sensitivity, required_mu_gradient, sensitivity, walkable_mu_gradient)
from . import examples, gaits, plot, robots  # noqa: E402

__version__ = "0.1.0.dev0"

__all__ = [
    "Statement", "Objective",
    "Contact", "Stance", "Wrench", "Solution", "FrictionRequirement",
    "solve", "required_friction", "methods", "method_names", "get_method", "register",
    "MethodSpec", "contact_frame", "grasp_matrix", "cache_info", "clear_caches",
    "ForceAllocError", "ProblemError", "MethodNotFound", "NotApplicable", "SolverError",
    "NoSolutionFound", "__version__", "GaitCycle", "CycleSolution", "solve_cycle", "gaits",
    "robots", "examples", "compare", "cycle_metrics", "walkable_mu", "sweep", "StanceBatch",
    "codegen", "plot", "sensitivity", "Sensitivity", "NotDifferentiable", "required_mu_gradient",
    "cycle_sensitivity", "CycleSensitivity",
    "RequiredMuGradient", "walkable_mu_gradient", "unregister",
    "FrictionModel", "Polyhedral", "ExactCone", "SmoothCone", "NoFriction", "EXACT_CONE",
    "INSCRIBED_PYRAMID", "OUTER_PYRAMID", "SMOOTH_CONE", "NO_FRICTION", "friction_model",
    "friction_models", "register_friction_model", "unregister_friction_model",
]


