r"""``compact_dual_lp`` — Cheng & Orin's compact-dual LP of the friction-margin problem.

Reference: F.-T. Cheng, D. E. Orin, "Efficient algorithm for optimal force distribution —
the compact-dual LP method", IEEE T-RA 6(2) (1990) 178–187 (Chen et al. 2000, ref. [6]).

Mathematics
-----------
The primal is ``lp_pyramid``'s LP (Klein & Kittivatcharapong): over the free contacts' G
(3m) and the margin s,

    maximise s   s.t.  A G = b  (6 rows, Chen eq. 1 with fixed contacts in b),
                       D G + s·e_f ≤ d  (pyramid rows ±t_k·f − (μ/√2) n·f + s ≤ 0, normal
                                         bounds, torque limits; e_f marks the pyramid rows),
                       s ≥ 0.

*Compact* step (Cheng & Orin §III; Chen eqs. 20–24): the equalities are eliminated by row
reduction to the general solution G = G0 + N x (:func:`forcealloc.linalg.row_reduce`,
x ∈ ℝ^(3m−r), r = rank A).  With y = (x, s) the reduced inequality LP is

    (P)  maximise wᵀy   s.t.  B y ≤ c,    B = [D N  e_f; 0  −1],  c = [d − D G0; 0],  w = e_s.

*Dual* step: its LP dual, stated explicitly and solved here, is

    (D)  minimise cᵀu   s.t.  Bᵀu = w,  u ≥ 0,

with one variable per inequality and only dim y = 3m − r + 1 equality rows — the "compact"
dual, whose size does not grow with the number of equilibrium equations.  The primal is
recovered from the multipliers of (D)'s equality rows: by Lagrangian duality with
L = cᵀu − yᵀ(Bᵀu − w) − λᵀu, the multiplier of ``Bᵀu = w`` is y itself (CVXPY reports
−y for an equality in a minimisation), so G = G0 + N x and s are read off the dual
solution.  Strong duality gives s* = cᵀu*: both are reported, and the recovered forces go
through the same equilibrium / pyramid / bound / torque verification as every method.

Status mapping by LP duality: (D) optimal → (P) optimal; (D) unbounded → (P) infeasible;
(D) infeasible → (P) unbounded *or* infeasible, decided by a feasibility check of B y ≤ c.

Deviations from Cheng & Orin: they solve (D) with a revised simplex tailored to its
structure; here (D) is a declarative CVXPY LP (HiGHS by default).  Their elimination picks
pivots by the problem's structure; here complete pivoting (same solution set).  The objective
is the pyramid margin of ``lp_pyramid`` (docs/conventions.md), not their general linear cost.

Fast path (``solve_cycle``): for up to five free feet, Cheng & Orin's own method — (D) by a
revised simplex method, compiled, the basis (dim y × dim y, 7 × 7 for four feet) kept as its
inverse (:mod:`forcealloc.conic.simplex`; the equalities eliminated per stance by a
Householder QR, an orthonormal Z in place of their structural pivots — the same solution set);
y are its simplex multipliers, and optimal answers are certified by LP duality (primal and
dual feasible, zero gap), infeasible ones by the ray along which (D) is unbounded.  From six
feet a primal–dual interior-point method (the structured IPM of ``lp_pyramid``'s fast path,
:mod:`forcealloc.conic.dispatch`) solves (P) and (D) together — its iterates carry the dual u of every row;
it returns the centre of the optimal face where the optimum is not unique, the simplex a
vertex: the margin is the same.  ``extras["dual_objective"]`` is cᵀu at the multipliers
(= s* to the gap).

``Solution.extras["sizes"]`` gives (variables, equality rows, inequality rows) of the full
primal, the reduced primal and the compact dual; ``extras["dual_objective"]`` = cᵀu* [N].
Options: ``solver_options``.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from forcealloc._lazy import lazy_module

from forcealloc.linalg import row_reduce
from forcealloc.friction_models import INSCRIBED_PYRAMID
from forcealloc.registry import MethodSpec, RawResult, register
from forcealloc.statement import Statement

from forcealloc import declarative as C
from forcealloc.conic import dispatch

cp = lazy_module("cvxpy")        # imported when a problem is first built

NAME = "compact_dual_lp"
#: lp_pyramid's problem: the shared statement with the inscribed pyramid and the margin
#: objective (forcealloc.statement) — solved here through its compact dual.
STATEMENT = Statement(INSCRIBED_PYRAMID, "margin")
SOLVERS = ("HIGHS", "CLARABEL", "SCS")

class _CompactDual:
    """DPP statement of the compact dual (D) for one (K, dim y): min cᵀu s.t. Bᵀu = w, u ≥ 0."""

    def __init__(self, K: int, ny: int):
        self.B = cp.Parameter((K, ny), name="B")
        self.c = cp.Parameter(K, name="c")
        self.u = cp.Variable(K, name="u", nonneg=True)
        w = np.zeros(ny)
        w[-1] = 1.0
        self.eq = self.B.T @ self.u == w
        self.problem = cp.Problem(cp.Minimize(self.c @ self.u), [self.eq])
        self.lock = threading.Lock()


_PROBLEMS = C.ProblemCache(NAME, _CompactDual)


def reduced_primal(stance, sigma):
    """(B, c, G0, N, rank, inconsistency, sizes) of the reduced primal (P), scaled by σ."""
    shape = STATEMENT.shape(stance)                       # rows as written: s is in newtons
    data = C.conic_data(stance, shape)
    rr = row_reduce(data.E, data.e)
    m3 = data.E.shape[1]
    e_f = np.array([k == "friction" for k in data.kinds], dtype=float)
    B = np.vstack([np.column_stack([data.C @ rr.N, e_f]),
                   np.concatenate([np.zeros(rr.dim), [-1.0]])])
    c = np.concatenate([data.d - data.C @ rr.G0, [0.0]])
    K = len(data.d)
    sizes = {
        "primal": {"variables": m3 + 1, "equalities": data.E.shape[0], "inequalities": K + 1},
        "reduced_primal": {"variables": rr.dim + 1, "equalities": 0, "inequalities": K + 1},
        "dual": {"variables": K + 1, "equalities": rr.dim + 1, "inequalities": K + 1},
    }
    return B, c, rr, sizes


def _primal_feasible(B, c) -> bool:
    from scipy.optimize import linprog

    res = linprog(np.zeros(B.shape[1]), A_ub=B, b_ub=c, bounds=(None, None), method="highs")
    return res.status == 0


def solve(stance, solver, options):
    """The compact dual of one stance's margin LP, its primal recovered from the multipliers."""
    name = C.cvxpy_solver_name(solver, "HIGHS", SOLVERS)
    sigma = stance.scale()
    B, c, rr, sizes = reduced_primal(stance, sigma)
    extras = {"sizes": sizes, "rank": rr.rank}
    if rr.inconsistency > 0:
        return RawResult(None, "infeasible", math.nan, name, message=(
            "the equilibrium equations have no solution (rank-deficient contact geometry, "
            f"inconsistency {rr.inconsistency * sigma:.3g}): add or spread the contacts"), extras=extras,
            certified="exact (inconsistent equilibrium equations)")
    dual = _PROBLEMS.get(B.shape)
    with dual.lock:
        dual.B.value, dual.c.value = B, c
        _, extras["solver_time"] = C.run(dual.problem, name, options.get("solver_options"),
                                         "the compact dual")
        status = dual.problem.status
        extras["dual_status"] = status
        if status == cp.OPTIMAL:
            y = -np.asarray(dual.eq.dual_value, dtype=float).reshape(-1)
            extras["dual_objective"] = float(dual.problem.value) * sigma
            extras["multipliers"] = np.asarray(dual.u.value, dtype=float).copy()
    if status == cp.OPTIMAL:
        x, s = y[:-1], y[-1]
        G = rr.G0 + rr.N @ x
        forces = stance.fixed_forces()
        forces[stance.free] = G.reshape(-1, 3) * sigma
        return RawResult(forces, "optimal", float(s) * sigma, name, extras["solver_time"], extras=extras)
    if status == cp.UNBOUNDED:
        return RawResult(None, "infeasible", math.nan, name, extras["solver_time"], extras=extras)
    if status == cp.INFEASIBLE:
        if _primal_feasible(B, c):
            return RawResult(None, "unbounded", math.nan, name, extras["solver_time"], extras=extras,
                             message="the dual is infeasible and the primal feasible: the margin "
                                     "is unbounded (internal forces can grow without limit; bound fz_max)")
        return RawResult(None, "infeasible", math.nan, name, extras["solver_time"], extras=extras)
    return RawResult(None, C.CVXPY_STATUS.get(status, "error"), math.nan, name,
                     extras["solver_time"], extras=extras, message=f"dual LP status {status}")


def batch(stance_batch, options):
    """Fast path: (P) and (D) of every stance at once by the primal–dual interior-point method
    of ``lp_pyramid``'s fast path (module docstring, "Fast path")."""
    out = STATEMENT.solve_batch(stance_batch, options)
    if stance_batch.B:                                   # one structure: the same sizes for all
        s0 = stance_batch.stances[0]
        _, _, rr, sizes = reduced_primal(s0, s0.scale())
        out.extras["sizes"] = np.array([sizes] * stance_batch.B, dtype=object)
        out.extras["rank"] = np.full(stance_batch.B, rr.rank)
    return out


SPEC = register(MethodSpec(
    statement=STATEMENT,
    name=NAME, kind="LP", backend="cvxpy",
    reference="Cheng & Orin 1990 (compact-dual LP); Chen et al. 2000 eqs. (20)-(24)",
    friction="pyramid", solve=solve, default_solver="HIGHS", solvers=SOLVERS,
    options={"solver_options": "dict of solver options"},
    batch=batch, batch_solver=dispatch.SOLVER, batch_options=(),
    summary="lp_pyramid's LP, equalities eliminated (G = G0 + N x), solved as its compact dual",
))
