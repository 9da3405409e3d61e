"""The conic problem a stance poses, built once, and the solvers the core runs on it.

Every force-distribution method constrains the forces of the free contacts with the same
families (``docs/conventions.md``): equilibrium ``A g = b``, a friction model (the exact
cone or the inscribed pyramid), normal-force bounds and torque limits.  This package states
them once, per contact, over a :class:`~forcealloc.batch.StanceBatch`:

* :mod:`.build` — the constraint rows (one small vector per row, acting on one contact's
  force), the equilibrium system, its null space, the reduced problems of the batched
  interior-point method and the dense per-stance :class:`.polish.ConicData`;
* :mod:`.ipm` / :mod:`.ipm_kernel` — a batched primal–dual interior-point method for many
  small cone QPs (numpy reference loop and a compiled numba kernel);
* :mod:`.polish` — the active-set Newton polish of one interior-point solution;
* :mod:`.certify` — a second solver (Clarabel, called directly) and independent checks of
  optimality and of Farkas infeasibility certificates in the full, unreduced variables.

The declarative CVXPY formulations in ``forcealloc.formulations`` read their parameter
values from :mod:`.build` too, so every path states the same problem.
"""

from __future__ import annotations

__all__ = ["build", "ipm", "polish", "certify"]
