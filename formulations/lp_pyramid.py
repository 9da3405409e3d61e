r"""``lp_pyramid`` — the largest uniform friction margin inside the pyramid (an LP).

Reference: C. A. Klein, S. Kittivatcharapong, "Optimal force distribution for the legs of a
walking machine with friction cone constraints", IEEE T-RA 6(1) (1990) — maximise the
margin by which every foot stays inside its (linearised) friction cone; constraint families
as in Chen et al. (2000) eqs. (1), (3), (4), (5).

Mathematics
-----------
Over G = [f_1; …; f_n] and the margin s [N]:

    maximise    s
    subject to  A G + W = 0                                            (Chen eq. 1)
                (μᵢ/√2) nᵢ·fᵢ − |t_kᵢ·fᵢ| ≥ s,  k = 1, 2               (pyramid, Chen eq. 5)
                s ≥ 0
                fz_minᵢ ≤ nᵢ·fᵢ ≤ fz_maxᵢ                              (Chen eq. 4)
                −τ_max,ᵢ ≤ Tᵢ fᵢ ≤ τ_max,ᵢ                             (Chen eq. 3)

The pyramid is a hard constraint (s ≥ 0): when no distribution avoids slipping the LP is
``infeasible``.  When internal forces can grow without bound (feet pushing against each
other on inclined surfaces with no fz_max) the LP is ``unbounded`` and says so.
``Solution.objective`` = s in newtons.  Deviation: Klein & Kittivatcharapong maximise the
margin relative to the cone; the margin here is in force units on the inscribed pyramid,
which keeps the problem an LP (docs/conventions.md, "Methods").  Solved in σ-scaled forces.

Options: ``solver_options``.
"""

from __future__ import annotations

from forcealloc.conic import dispatch
from forcealloc.friction_models import INSCRIBED_PYRAMID
from forcealloc.registry import MethodSpec, register
from forcealloc.statement import Statement

NAME = "lp_pyramid"
SOLVERS = ("HIGHS", "CLARABEL", "SCS")


#: The shared problem with the inscribed pyramid and the margin objective (forcealloc.statement).
STATEMENT = Statement(INSCRIBED_PYRAMID, "margin")


def solve(stance, solver, options):
    """The margin LP of one stance (module docstring), through CVXPY."""
    return STATEMENT.solve_stance(stance, solver, options, solvers=SOLVERS)


def batch(stance_batch, options):
    """Fast path: the same problem for a whole batch (:mod:`forcealloc.conic.dispatch`)."""
    return STATEMENT.solve_batch(stance_batch, options)


SPEC = register(MethodSpec(
    statement=STATEMENT,
    name=NAME, kind="LP", backend="cvxpy",
    reference="Klein & Kittivatcharapong 1990",
    friction="pyramid", solve=solve, default_solver="HIGHS", solvers=SOLVERS,
    options={"solver_options": "dict of solver options"},
    batch=batch, batch_solver=dispatch.SOLVER, batch_options=(),
    summary="maximise the smallest friction margin s >= 0 inside the inscribed pyramid",
))
