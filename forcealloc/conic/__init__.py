"""The conic problem a stance poses, built once, and the solvers the core runs on it.

Every force-distribution method constrains the forces of the free contacts with the same
families (``docs/conventions.md``): equilibrium ``A g = b``, a friction model
(:mod:`forcealloc.friction_models`: the exact cone, a polyhedral pyramid, …), normal-force
bounds and torque limits.  This package states them once, per contact, over a
:class:`~forcealloc.batch.StanceBatch`, and solves them:

* :mod:`.dispatch` — the fast path's one entry point, ``solve_batch(batch, friction,
  objective, options)``: picks the solver below that can certify the batch, with its
  thresholds as explicit :class:`.dispatch.Settings`;
* :mod:`.build` — the constraint rows (one small vector per row, acting on one contact's
  force, written by the friction model itself), the equilibrium system, its null space, the
  reduced problems of the batched interior-point method and the dense per-stance
  :class:`.polish.ConicData`;
* :mod:`.active_set` — the compiled Goldfarb–Idnani dual active-set method (QPs with linear
  rows), after the closed-form equality-constrained minimiser;
* :mod:`.simplex` — Cheng & Orin's compact-dual margin LP by a compiled revised simplex;
* :mod:`.contact_ipm` — the structured interior-point method that keeps the forces as
  variables (a 6 × 6 Schur complement per Newton step, O(m) per iteration);
* :mod:`.ipm` / :mod:`.ipm_kernel` — a batched primal–dual interior-point method for many
  small dense cone QPs (numpy reference loop and a compiled numba kernel);
* :mod:`.polish` — the active-set Newton polish of one interior-point solution;
* :mod:`.certify` — a second solver (Clarabel, called directly) and independent checks of
  optimality and of Farkas infeasibility certificates in the full, unreduced variables.

The declarative CVXPY statement (:mod:`forcealloc.declarative`) reads its parameter values
from :mod:`.build` too, so every path states the same problem.
"""

from __future__ import annotations

__all__ = ["dispatch", "build", "active_set", "simplex", "contact_ipm", "ipm", "ipm_kernel",
           "polish", "certify"]
