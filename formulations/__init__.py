"""The formulations: one module per method, each registering itself on import.

Shipped as ``forcealloc.formulations`` (the repository folder is ``formulations/``; a PyPI
project called ``formulations`` exists, so this is never a top-level import package).
Importing this package imports every method module; the core imports it lazily.
"""

from . import lp_pyramid, qp_pyramid, socp_cone  # noqa: F401  (registration side effects)

__all__ = ["lp_pyramid", "qp_pyramid", "socp_cone"]
