"""The formulations: one module per method, each registering itself on import.

Shipped as ``forcealloc.formulations`` (the repository folder is ``formulations/``; a PyPI
project called ``formulations`` exists, so this is never a top-level import package).
Importing this package imports every method module; the core imports it lazily.
"""

from . import (  # noqa: F401  (registration side effects, in the order of docs/conventions.md)
    pseudo_inverse,
    jung_baek_target,
    jung_baek_opt,
    lp_pyramid,
    compact_dual_lp,
    qp_pyramid,
    socp_cone,
    chen_reduced_qp,
    analytical_equal_ratio,
    balance_qp,
    smooth_cone,
    min_torque,
)

__all__ = ["pseudo_inverse", "jung_baek_target", "jung_baek_opt", "lp_pyramid",
           "compact_dual_lp", "qp_pyramid", "socp_cone", "chen_reduced_qp",
           "analytical_equal_ratio", "balance_qp", "smooth_cone", "min_torque"]
