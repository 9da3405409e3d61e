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
values), weighed against the force cost ½ r ‖G‖² with r = ``force_weight`` (default 10⁻³,
OCS2's input weight R = 10⁻³·I of the contact forces in its legged-robot task): the same
minimiser as ½‖G‖² + (μ_b / r) ΣB, which is what is solved and what ``Solution.objective``
reports (N²).  With r = 1 (the barrier against ½‖G‖² in N², this module's first reading) the
barrier is 1000× weaker relative to the forces and the optimum leaves the cone much further.
C², defined for every h, so a stance whose cone cannot hold still gets forces; the
cone is then *not* enforced (the truthfulness check skips friction, the physical notes and
``violations`` report any slip).  Only the cone moves into the objective: equilibrium stays
exact, and the normal-force bounds and torque limits stay hard constraints, as in the hard
variant (OCS2's MPC has no such rows in this problem; keeping them makes the two variants
differ in the friction model alone).

Deviations: OCS2 adds a gripper force (0 there, 0 here) and writes the cone in the contact
frame of its terrain model; here each contact's frame R = [t1 t2 n] (docs/conventions.md).
Solved in σ-scaled forces (ε/σ² in those units).  IPOPT (tol 1e-11) by default; CasADi's
``sqpmethod`` (with qrqp) is the other solver — the batched path's (``solve_cycle``: one
``Function.map`` call, every row's KKT conditions checked) and the one
:func:`forcealloc.codegen` compiles.

Options: ``epsilon`` (> 0, N²), ``barrier`` (bool), ``barrier_mu`` (> 0), ``barrier_delta``
(> 0, N), ``force_weight`` (> 0; the barrier's r), ``solver_options`` (dict, passed to nlpsol).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from forcealloc.batch import FALLBACK
from forcealloc.errors import ProblemError
from forcealloc.registry import MethodSpec, register
from forcealloc.stance import why_not_real

from . import _casadi as K
from ._casadi_method import CasadiMethod

NAME = "smooth_cone"
SOLVERS = ("IPOPT", "SQPMETHOD")
HARD = K.Statement(friction="smooth", objective="min_norm", equilibrium="exact")
BARRIER = K.Statement(friction="smooth", objective="min_norm", equilibrium="exact",
                      barrier=True)
DEFAULTS = {"epsilon": 25.0, "barrier_mu": 0.1, "barrier_delta": 5.0, "force_weight": 1e-3}


def weights(options) -> dict:
    """The checked epsilon / barrier options."""
    out = {}
    for name, default in DEFAULTS.items():
        v = options.get(name, default)
        v = float(v) if not why_not_real(v) else math.nan       # no booleans, text, complex
        if not (math.isfinite(v) and v > 0):
            raise ProblemError(f"{NAME}: option {name} must be a finite number > 0, got "
                               f"{options.get(name)!r:.60}")
        out[name] = v
    barrier = options.get("barrier", False)
    if not isinstance(barrier, (bool, np.bool_)):
        raise ProblemError(f"{NAME}: option barrier must be True or False, got {barrier!r:.60}")
    # ½ r ‖G‖² + μ_b ΣB and ½ ‖G‖² + (μ_b / r) ΣB have one minimiser: the statement keeps ½‖G‖²
    # and takes the barrier weight relative to the force cost (what every path reads)
    out["barrier_mu"] = out["barrier_mu"] / out["force_weight"]
    return out


def statement(options) -> K.Statement:
    """The hard cone, or its relaxed barrier with ``barrier=True``."""
    return BARRIER if options.get("barrier") else HARD


METHOD = CasadiMethod(NAME, HARD, SOLVERS, "IPOPT", weights, statement_of=statement,
                      batch_solver="SQPMETHOD")


def with_floor_note(message: str, mu_min: float, epsilon: float) -> str:
    """An infeasible stance's message with why a light robot's stance may have no smooth-cone
    distribution: the normal floor."""
    note = (f"the smooth cone demands f_n ≥ √ε/μ = {math.sqrt(epsilon) / mu_min:.3g} N of every "
            f"free foot (ε = {epsilon:g} N², OCS2's value for a 50 kg robot: lower option "
            "epsilon for a lighter one)")
    return (message or f"no force distribution satisfies the {NAME} constraints") + "; " + note


def solve(stance, solver, options):
    """The smooth-cone NLP of one stance (module docstring)."""
    import dataclasses

    raw = METHOD.solve(stance, solver, options)
    if raw.status == "infeasible" and not options.get("barrier"):
        raw = dataclasses.replace(raw, message=with_floor_note(
            raw.message, float(np.min(stance.mu[stance.free])), weights(options)["epsilon"]))
    return raw


def batch(stance_batch, options):
    """A batch in one CasADi ``Function.map`` call: ``sqpmethod`` (qrqp) on two threads — 30×
    faster than IPOPT on these 12-variable problems, the same KKT point (checked per row).
    A row without a KKT point is stated again in its cone form (:func:`confirm`): proved
    infeasible there, it is reported so; otherwise it goes to the per-stance IPOPT path."""
    res = METHOD.batch(stance_batch, options)
    rest = np.flatnonzero(res.status == FALLBACK)
    if rest.size and not options.get("barrier"):
        rest = rest[~_relaxation_infeasible(stance_batch.take(rest), weights(options)["epsilon"])]
        res.status[np.setdiff1d(np.flatnonzero(res.status == FALLBACK), rest)] = "infeasible"
    for r in rest:
        if confirm(stance_batch.stances[r], options) == "infeasible":
            res.status[r] = "infeasible"
    res.certified = ("a Farkas certificate of the exact cone with f_n ≥ √ε/μ (forcealloc-ipm), or "
                     "the cone form's infeasibility certificate (CVXPY, Clarabel)")
    if not options.get("barrier"):
        eps, before = weights(options)["epsilon"], res.message
        mu_min = stance_batch.mu.min(axis=1)

        def message(row: int) -> str:
            if res.status[row] != "infeasible":
                return before(row)
            return with_floor_note(before(row), float(mu_min[row]), eps)
        res.message = message
    return res


def _relaxation_infeasible(sub, epsilon: float) -> np.ndarray:
    """(b,) proved infeasible through a relaxation: the smooth cone lies inside the exact cone
    and demands f_n ≥ √ε/μ, so the exact-cone problem with those lower bounds contains it; the
    structured IPM's Farkas certificates of that SOCP (one batched call) prove the rows
    infeasible for the smooth cone too."""
    import dataclasses

    from forcealloc.conic import dispatch

    lifted = dataclasses.replace(sub, fz_min=np.maximum(sub.fz_min, math.sqrt(epsilon) / sub.mu),
                                 lo=np.ones(sub.m, dtype=bool))
    return dispatch.solve_batch(lifted, "cone", "quad", {}).status == "infeasible"


_FEAS: dict = {}
_FEAS_LOCK = threading.RLock()


def _feasibility(m: int, lo: tuple, hi: tuple, torque_row: tuple, smooth: bool):
    """The cached DPP feasibility problem of the cone form for one structure (free contacts,
    finite bounds, torque rows): (problem, parameters)."""
    key = (m, lo, hi, torque_row, smooth)
    if key not in _FEAS:
        from forcealloc._lazy import import_cvxpy

        cp = import_cvxpy()

        F = cp.Variable((m, 3))
        A, b = cp.Parameter((6, 3 * m)), cp.Parameter(6)
        T1, T2, MuN, N = (cp.Parameter((m, 3)) for _ in range(4))
        root = cp.Parameter(nonneg=True)
        lo_v, hi_v = cp.Parameter(m), cp.Parameter(m)
        K = len(torque_row)
        Tq, tau = cp.Parameter((max(K, 1), 3)), cp.Parameter(max(K, 1))
        cons = [A @ cp.reshape(F, (3 * m,), order="C") == b]
        fn = cp.sum(cp.multiply(N, F), axis=1)
        if smooth:
            t1 = cp.sum(cp.multiply(T1, F), axis=1)
            t2 = cp.sum(cp.multiply(T2, F), axis=1)
            mfn = cp.sum(cp.multiply(MuN, F), axis=1)
            cons.append(cp.SOC(mfn, cp.vstack([t1, t2, root * np.ones(m)]), axis=0))
        cons += [fn[i] >= lo_v[i] for i in range(m) if lo[i]]
        cons += [fn[i] <= hi_v[i] for i in range(m) if hi[i]]
        cons += [cp.abs(Tq[k] @ F[c]) <= tau[k] for k, c in enumerate(torque_row)]
        _FEAS[key] = (cp.Problem(cp.Minimize(0), cons),
                      dict(A=A, b=b, T1=T1, T2=T2, MuN=MuN, N=N, root=root, lo=lo_v, hi=hi_v,
                           Tq=Tq, tau=tau))
    return _FEAS[key]


def confirm(stance, options) -> str:
    """Infeasible when the relaxation's Farkas certificate proves it (:func:`_relaxation_infeasible`,
    as the batch path does); otherwise a second statement of the feasible set, in CVXPY with
    Clarabel: the smooth cone is the second-order cone ‖(t1·f, t2·f, √ε)‖ ≤ μ n·f (no friction constraint with ``barrier``),
    with equilibrium, normal bounds and torque limits (one cached DPP problem per shape)."""
    from forcealloc._lazy import import_cvxpy

    cp = import_cvxpy()

    from forcealloc.batch import group
    from forcealloc.declarative import quiet

    w = weights(options)
    b = group([stance])[0]
    if not options.get("barrier") and _relaxation_infeasible(b, w["epsilon"])[0]:
        return "infeasible"          # the certificate the batch path gives: one verdict for both
    sigma, m, K = b.sigma[0], b.m, len(b.torque_row)
    with _FEAS_LOCK:             # one cached problem: its parameters and status per call
        prob, par = _feasibility(m, tuple(b.lo), tuple(b.hi), tuple(int(r) for r in b.torque_row),
                                 not options.get("barrier"))
        R = b.frames[0]
        par["A"].value = b.grasp()[0]
        par["b"].value = -b.load[0] / sigma
        par["T1"].value, par["T2"].value, par["N"].value = R[:, :, 0], R[:, :, 1], R[:, :, 2]
        par["MuN"].value = b.mu[0][:, None] * R[:, :, 2]
        par["root"].value = math.sqrt(w["epsilon"]) / sigma
        par["lo"].value = np.where(b.lo, b.fz_min[0], 0.0) / sigma
        par["hi"].value = np.where(b.hi, b.fz_max[0], 0.0) / sigma
        par["Tq"].value = b.torque_map[0] if K else np.zeros((1, 3))
        par["tau"].value = b.tau_max[0] / sigma if K else np.ones(1)
        try:
            with quiet():      # "Solution may be inaccurate": the answer below is "unknown"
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
             "force_weight": "with barrier: the force cost's weight r, ½ r‖G‖² (default 1e-3, OCS2's R)",
             "solver_options": "dict of CasADi nlpsol options"},
    batch=batch, batch_solver="SQPMETHOD",
    batch_options=("epsilon", "barrier", "barrier_mu", "barrier_delta", "force_weight",
                   "solver_options"),
    soft_options={"barrier": ("friction",)}, confirm_infeasible=confirm,
    codegen=codegen,
    differentiable="program", symbolic=METHOD.program,
    summary="min ½‖G‖² inside the smooth cone μf_n ≥ sqrt(‖f_t‖² + ε) (or its relaxed barrier)",
))
