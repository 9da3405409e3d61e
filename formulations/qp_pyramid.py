r"""``qp_pyramid`` — minimum-effort forces inside the inscribed friction pyramid (a QP).

References: M. A. Nahon, J. Angeles, "Real-time force optimization in parallel kinematic
chains under inequality constraints", IEEE T-RA 8(4) (1992); X. Chen et al. (2000),
eqs. (5), (16)–(19).

Mathematics
-----------
Over G = [f_1; …; f_n]:

    minimise    ½ GᵀQG + pᵀG + ½ w_c ‖G − G_prev‖²                    (Chen eq. 16/17)
    subject to  A G + W = 0                                            (Chen eq. 1/18)
                |t_kᵢ·fᵢ| ≤ (μᵢ/√2) nᵢ·fᵢ,  k = 1, 2                   (Chen eq. 5, μ' = √2μ/2)
                fz_minᵢ ≤ nᵢ·fᵢ ≤ fz_maxᵢ                              (Chen eq. 4)
                −τ_max,ᵢ ≤ Tᵢ fᵢ ≤ τ_max,ᵢ                             (Chen eq. 3/19)

with fixed contacts moved into the load.  The pyramid is the *inscribed* one (its corners
touch the cone), so every feasible point is inside the exact cone and the optimum is ≥ the
``socp_cone`` optimum.  Deviation from Chen eq. (5): written with |·| so the pyramid is
two-sided (the text's f_xi ≤ μ' f_zi drops the lower faces).  Solved in σ-scaled forces.

Options: ``Q``, ``p``, ``w_c``, ``solver_options`` as for ``socp_cone``.
"""

from __future__ import annotations

from forcealloc.conic import dispatch
from forcealloc.friction_models import INSCRIBED_PYRAMID
from forcealloc.registry import MethodSpec, register
from forcealloc.statement import Statement

NAME = "qp_pyramid"
SOLVERS = ("CLARABEL", "OSQP", "SCS")


#: The shared problem with the inscribed pyramid and the quadratic objective (forcealloc.statement).
STATEMENT = Statement(INSCRIBED_PYRAMID)


def solve(stance, solver, options):
    """The pyramid QP of one stance (module docstring), through CVXPY."""
    return STATEMENT.solve_stance(stance, solver, options, solvers=SOLVERS)


def batch(stance_batch, options):
    """Fast path: the same problem for a whole batch (:mod:`forcealloc.conic.dispatch`)."""
    return STATEMENT.solve_batch(stance_batch, options)


SPEC = register(MethodSpec(
    statement=STATEMENT,
    name=NAME, kind="QP", backend="cvxpy",
    reference="Nahon & Angeles 1992; Chen et al. 2000 eqs. (5), (16)-(19)",
    friction="pyramid", solve=solve, default_solver="CLARABEL", solvers=SOLVERS,
    options={"Q": "objective Hessian (default I)", "p": "linear term (default 0)",
             "w_c": "continuity weight against Stance.previous (default 0)",
             "solver_options": "dict of solver options"},
    batch=batch, batch_solver=dispatch.SOLVER, batch_options=("Q", "p"),
    previous="chained", chain_options=("w_c",), batch_couples=("Q", "p"),
    summary="min ½GᵀQG + pᵀG (+ ½w_c‖G − G_prev‖²) inside the inscribed friction pyramid",
))
