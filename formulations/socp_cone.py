r"""``socp_cone`` — minimum-effort forces inside the exact Coulomb cone (an SOCP).

References: M. S. Lobo, L. Vandenberghe, S. Boyd, H. Lebret, "Applications of second-order
cone programming", Linear Algebra Appl. 284 (1998) — grasping-force optimisation as an
SOCP; S. Boyd, B. Wegbreit, "Fast computation of optimal contact forces", IEEE T-RO 23(6)
(2007).  Objective and constraint families as in Chen et al. (2000), eqs. (1)–(4), (16).

Mathematics
-----------
Over G = [f_1; …; f_n] (body frame, ground reaction on each foot):

    minimise    ½ GᵀQG + pᵀG + ½ w_c ‖G − G_prev‖²                    (Chen eq. 16)
    subject to  A G + W = 0                                            (Chen eq. 1)
                ‖(t1ᵢ·fᵢ, t2ᵢ·fᵢ)‖ ≤ μᵢ nᵢ·fᵢ                          (Chen eq. 2, exact cone)
                fz_minᵢ ≤ nᵢ·fᵢ ≤ fz_maxᵢ                              (Chen eq. 4, generalised)
                −τ_max,ᵢ ≤ Tᵢ fᵢ ≤ τ_max,ᵢ                             (Chen eq. 3, Tᵢ = Jᵢᵀ Rᵢ)

with fixed contacts (``Stance.fixed``) moved into the load (Chen eq. 14).  Defaults Q = I,
p = 0, w_c = 0: the minimum-norm ("minimum internal force") distribution.

Deviations: the friction cone is exact (no pyramid); Chen's p and Q of eq. (16) built from
leg Jacobians are accepted as the general ``Q``/``p`` options rather than computed here.
The problem is solved in forces scaled by σ (:meth:`Stance.scale`) and reported in newtons.

Options: ``Q`` (scalar, (3n,) or (3n, 3n) PSD), ``p`` ((3n,)), ``w_c`` (≥ 0, needs
``Stance.previous``), ``solver_options`` (dict passed to the solver).
"""

from __future__ import annotations

from forcealloc.conic import dispatch
from forcealloc.friction_models import EXACT_CONE
from forcealloc.registry import MethodSpec, register
from forcealloc.statement import Statement

NAME = "socp_cone"
SOLVERS = ("CLARABEL", "SCS")


#: The shared problem with the exact cone and the quadratic objective (forcealloc.statement).
STATEMENT = Statement(EXACT_CONE)


def solve(stance, solver, options):
    """The cone SOCP of one stance (module docstring), through CVXPY."""
    return STATEMENT.solve_stance(stance, solver, options, solvers=SOLVERS)


def batch(stance_batch, options):
    """Fast path: the same problem for a whole batch (:mod:`forcealloc.conic.dispatch`)."""
    return STATEMENT.solve_batch(stance_batch, options)


SPEC = register(MethodSpec(
    statement=STATEMENT,
    name=NAME, kind="SOCP", backend="cvxpy",
    reference="Lobo et al. 1998; Boyd & Wegbreit 2007; objective Chen et al. 2000 eq. (16)",
    friction="cone", solve=solve, default_solver="CLARABEL", solvers=SOLVERS,
    options={"Q": "objective Hessian (default I)", "p": "linear term (default 0)",
             "w_c": "continuity weight against Stance.previous (default 0)",
             "solver_options": "dict of solver options"},
    batch=batch, batch_solver=dispatch.SOLVER, batch_options=("Q", "p"),
    previous="chained", chain_options=("w_c",), batch_couples=("Q", "p"),
    summary="min ½GᵀQG + pᵀG (+ ½w_c‖G − G_prev‖²) inside the exact friction cone",
))
