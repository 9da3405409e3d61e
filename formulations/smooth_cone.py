r"""``smooth_cone`` — minimum-norm forces inside OCS2's smooth friction cone (an NLP, CasADi).

References: the OCS2 legged-robot example (``ocs2_legged_robot``: ``FrictionConeConstraint``
and its relaxed-barrier soft constraint; configuration ``task.info``), after J.-P. Sleiman,
F. Farshidian, M. V. Minniti, M. Hutter, "A unified MPC framework for whole-body dynamic
locomotion and manipulation", IEEE RA-L 6(3) (2021); the relaxed log barrier of
J. Hauser, A. Saccon, "A barrier function method for the optimization of trajectory
functionals with constraints", CDC 2006.

Mathematics
-----------
Over G = [f_1; …; f_m] (free contacts; fixed ones moved into the load, Chen eq. 14):

    minimise    ½ ‖G‖²
    subject to  A G + W̃ = 0                                        (Chen eq. 1, exact)
                hᵢ = μᵢ nᵢ·fᵢ − sqrt((t1ᵢ·fᵢ)² + (t2ᵢ·fᵢ)² + ε) ≥ 0    (OCS2's smooth cone)
                fz_minᵢ ≤ nᵢ·fᵢ ≤ fz_maxᵢ,  −τ_max ≤ Tᵢ fᵢ ≤ τ_max

ε [N²] (option ``epsilon``, default 25 as OCS2's ``regularization``) makes the cone smooth at
its apex; the set {h ≥ 0} lies strictly inside the Coulomb cone (‖f_t‖ < μ f_n) and
demands f_n ≥ √ε/μ of every free foot — the price of smoothness, visible in the comparison
table as a larger ``min_normal`` and a larger walkable μ than ``socp_cone``.

``barrier=True``: the cone as OCS2 enforces it in its MPC, a *relaxed log barrier* in the
objective instead of the constraint,

    + μ_b Σᵢ B(hᵢ),  B(h) = −ln h (h > δ),  ½((h − 2δ)/δ)² − ½ − ln δ (h ≤ δ)

(options ``barrier_mu`` μ_b, default 0.1, and ``barrier_delta`` δ [N], default 5, OCS2's
values): C², defined for every h, so a stance whose cone cannot hold still gets forces; the
cone is then *not* enforced (the truthfulness check skips friction, the physical notes and
``violations`` report any slip).  Equilibrium stays exact either way.

Deviations: OCS2 adds a gripper force (0 there, 0 here) and writes the cone in the contact
frame of its terrain model; here each contact's frame R = [t1 t2 n] (docs/conventions.md).
Solved in σ-scaled forces (ε/σ² in those units).  IPOPT (tol 1e-11) by default; CasADi's
``sqpmethod`` (with qrqp) is the other solver — the batched path's (``solve_cycle``: one
``Function.map`` call, every row's KKT conditions checked) and the one
:func:`forcealloc.codegen` compiles.

Options: ``epsilon`` (> 0, N²), ``barrier`` (bool), ``barrier_mu`` (> 0), ``barrier_delta``
(> 0, N), ``solver_options`` (dict, passed to nlpsol).
"""

from __future__ import annotations

import math

import numpy as np

from forcealloc.errors import ProblemError
from forcealloc.registry import MethodSpec, register

from . import _casadi as K
from ._casadi_method import CasadiMethod

NAME = "smooth_cone"
SOLVERS = ("IPOPT", "SQPMETHOD")
HARD = K.Statement(friction="smooth", objective="min_norm", equilibrium="exact")
BARRIER = K.Statement(friction="barrier", objective="min_norm", equilibrium="exact")
DEFAULTS = {"epsilon": 25.0, "barrier_mu": 0.1, "barrier_delta": 5.0}


def weights(options) -> dict:
    """The checked epsilon / barrier options."""
    out = {}
    for name, default in DEFAULTS.items():
        v = options.get(name, default)
        try:
            v = float(v)
        except (TypeError, ValueError):
            v = math.nan
        if not (math.isfinite(v) and v > 0):
            raise ProblemError(f"{NAME}: option {name} must be a finite number > 0, got "
                               f"{options.get(name)!r:.60}")
        out[name] = v
    barrier = options.get("barrier", False)
    if not isinstance(barrier, (bool, np.bool_)):
        raise ProblemError(f"{NAME}: option barrier must be True or False, got {barrier!r:.60}")
    return out


def statement(options) -> K.Statement:
    """The hard cone, or its relaxed barrier with ``barrier=True``."""
    return BARRIER if options.get("barrier") else HARD


METHOD = CasadiMethod(NAME, HARD, SOLVERS, "IPOPT", weights, statement_of=statement,
                      batch_solver="SQPMETHOD")


def solve(stance, solver, options):
    """The smooth-cone NLP of one stance (module docstring)."""
    return METHOD.solve(stance, solver, options)


def batch(stance_batch, options):
    """A batch in one CasADi ``Function.map`` call: ``sqpmethod`` (qrqp) on two threads — 30×
    faster than IPOPT on these 12-variable problems, the same KKT point (checked per row;
    rows that fail go to the per-stance IPOPT path)."""
    return METHOD.batch(stance_batch, options)


def confirm(stance, options) -> str:
    """A second statement of the feasible set, in CVXPY with Clarabel: the smooth cone is the
    second-order cone ‖(t1·f, t2·f, √ε)‖ ≤ μ n·f (no friction constraint with ``barrier``),
    with equilibrium, normal bounds and torque limits."""
    import cvxpy as cp

    w = weights(options)
    free = stance.free
    sigma = stance.scale()
    m = len(free)
    F = cp.Variable((m, 3))
    A = stance.grasp_matrix()
    cols = np.concatenate([np.arange(3 * i, 3 * i + 3) for i in free])
    cons = [A[:, cols] @ cp.reshape(F, (3 * m,), order="C") == -stance.reduced_load() / sigma]
    root = math.sqrt(w["epsilon"]) / sigma
    for j, i in enumerate(free):
        c = stance.contacts[i]
        R = c.frame
        fn = R[:, 2] @ F[j]
        if not options.get("barrier"):
            cons.append(cp.SOC(c.mu * fn, cp.hstack([R[:, 0] @ F[j], R[:, 1] @ F[j], root])))
        if math.isfinite(c.fz_min):
            cons.append(fn >= c.fz_min / sigma)
        if math.isfinite(c.fz_max):
            cons.append(fn <= c.fz_max / sigma)
        if c.torque_map is not None and c.tau_max is not None:
            lim = np.asarray(c.tau_max, dtype=float) * np.ones(len(c.torque_map))
            fin = np.isfinite(lim)
            if fin.any():
                cons.append(cp.abs(c.torque_map[fin] @ F[j]) <= lim[fin] / sigma)
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        prob.solve(solver="CLARABEL")
    except cp.SolverError:
        return "unknown"
    if prob.status == cp.INFEASIBLE:
        return "infeasible"
    return "feasible" if prob.status == cp.OPTIMAL else "unknown"


def codegen(contacts, directory, name, options):
    """C source for ``contacts`` free contacts (:func:`forcealloc.codegen`), solved by
    CasADi's ``sqpmethod`` over ``qrqp``."""
    return METHOD.codegen(contacts, directory, name, options, "SQPMETHOD")

SPEC = register(MethodSpec(
    name=NAME, kind="NLP", backend="casadi",
    reference="OCS2 legged robot (FrictionConeConstraint, relaxed barrier); Sleiman et al. 2021",
    friction="cone", solve=solve, default_solver="IPOPT", solvers=SOLVERS,
    options={"epsilon": "smoothing ε of the cone [N²] (default 25)",
             "barrier": "relaxed log barrier instead of the hard cone (default False)",
             "barrier_mu": "barrier weight μ_b (default 0.1)",
             "barrier_delta": "barrier relaxation δ [N] (default 5)",
             "solver_options": "dict of CasADi nlpsol options"},
    batch=batch, batch_solver="SQPMETHOD",
    batch_options=("epsilon", "barrier", "barrier_mu", "barrier_delta", "solver_options"),
    soft_options={"barrier": ("friction",)}, confirm_infeasible=confirm,
    codegen=codegen,
    summary="min ½‖G‖² inside the smooth cone μf_n ≥ sqrt(‖f_t‖² + ε) (or its relaxed barrier)",
))
