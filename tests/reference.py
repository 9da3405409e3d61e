"""Independent second statements of the convex methods, written without CVXPY.

Each builds the problem matrices by hand from the stance, in physical units (no scaling),
and calls the solver's own API: Clarabel for the SOCP and the QP, HiGHS (highspy) for the
LP.  A KKT certificate for the QP and LP checks optimality from the primal point alone.
They share no code with ``forcealloc.formulations``: only the Stance's plain data.
"""

from __future__ import annotations

import math

import clarabel
import highspy
import numpy as np
import scipy.sparse as sp
from scipy.optimize import lsq_linear



def _frames(stance):
    # re-derive the contact frames from docs/conventions.md instead of calling the library
    out = []
    for c in stance.contacts:
        n = np.asarray(c.normal) / np.linalg.norm(c.normal)
        ref = np.array([1.0, 0, 0]) if abs(n[0]) < math.cos(math.radians(25)) else np.array([0, 1.0, 0])
        t1 = ref - ref.dot(n) * n
        t1 /= np.linalg.norm(t1)
        out.append((t1, np.cross(n, t1), n))
    return out


def _A(stance):
    n = stance.n
    A = np.zeros((6, 3 * n))
    for i, c in enumerate(stance.contacts):
        x, y, z = c.position
        A[:3, 3 * i:3 * i + 3] = np.eye(3)
        A[3:, 3 * i:3 * i + 3] = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
    return A


def linear_constraints(stance, friction):
    """(E, e, C, d): equilibrium E x = e and inequalities C x ≤ d over x = G (3n)."""
    n = stance.n
    E = _A(stance)
    e = -np.concatenate([stance.load.force, stance.load.moment])
    rows, rhs = [], []

    def row(i, v):
        r = np.zeros(3 * n)
        r[3 * i:3 * i + 3] = v
        return r

    for i, (c, (t1, t2, nn)) in enumerate(zip(stance.contacts, _frames(stance))):
        if stance.fixed and i in stance.fixed:
            E = np.vstack([E, np.eye(3 * n)[3 * i:3 * i + 3]])
            e = np.concatenate([e, stance.fixed[i]])
            continue
        if friction == "pyramid":
            k = c.mu / math.sqrt(2)
            for t in (t1, -t1, t2, -t2):
                rows.append(row(i, t - k * nn)); rhs.append(0.0)
        if math.isfinite(c.fz_min):
            rows.append(row(i, -nn)); rhs.append(-c.fz_min)
        if math.isfinite(c.fz_max):
            rows.append(row(i, nn)); rhs.append(c.fz_max)
        if c.torque_map is not None and c.tau_max is not None:
            for Tk, tk in zip(c.torque_map, c.tau_max):
                if math.isfinite(tk):
                    rows.append(row(i, Tk)); rhs.append(tk)
                    rows.append(row(i, -Tk)); rhs.append(tk)
    C = np.array(rows).reshape(-1, 3 * n)
    return E, e, C, np.array(rhs)


def clarabel_qp(stance, friction, Q=None, p=None):
    """min ½xᵀQx + pᵀx s.t. equilibrium, bounds, torque, and cone/pyramid: Clarabel API."""
    n3 = 3 * stance.n
    Q = np.eye(n3) if Q is None else Q
    p = np.zeros(n3) if p is None else p
    E, e, C, d = linear_constraints(stance, friction)
    blocks = [E, C]
    b = [e, d]
    cones = [clarabel.ZeroConeT(len(e))]
    if len(d):
        cones.append(clarabel.NonnegativeConeT(len(d)))
    if friction == "cone":
        for i, (c, (t1, t2, nn)) in enumerate(zip(stance.contacts, _frames(stance))):
            if stance.fixed and i in stance.fixed:
                continue
            M = np.zeros((3, n3))
            M[0, 3 * i:3 * i + 3] = c.mu * nn
            M[1, 3 * i:3 * i + 3] = t1
            M[2, 3 * i:3 * i + 3] = t2
            blocks.append(-M)
            b.append(np.zeros(3))
            cones.append(clarabel.SecondOrderConeT(3))
    Acl = sp.csc_matrix(np.vstack(blocks))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-11
    settings.max_iter = 500
    solver = clarabel.DefaultSolver(sp.csc_matrix(np.triu(Q)), p, Acl, np.concatenate(b), cones, settings)
    sol = solver.solve()
    status = str(sol.status)
    x = np.array(sol.x)
    if "Solved" in status and "Almost" not in status:
        return "optimal", x.reshape(-1, 3), 0.5 * x @ Q @ x + p @ x
    if "Infeasible" in status:
        return "infeasible", None, math.nan
    return status, None, math.nan


def highs_margin_lp(stance):
    """max s s.t. equilibrium, (μ/√2) n·f − |t_k·f| ≥ s, s ≥ 0, bounds, torque: highspy API."""
    n3 = 3 * stance.n
    E, e, C, d = linear_constraints(stance, "none")
    # pyramid rows with the margin: t·f − k n·f + s ≤ 0
    P = []
    for i, (c, (t1, t2, nn)) in enumerate(zip(stance.contacts, _frames(stance))):
        if stance.fixed and i in stance.fixed:
            continue
        k = c.mu / math.sqrt(2)
        for t in (t1, -t1, t2, -t2):
            r = np.zeros(n3 + 1)
            r[3 * i:3 * i + 3] = t - k * nn
            r[-1] = 1.0
            P.append(r)
    P = np.array(P)
    Cs = np.hstack([C, np.zeros((len(C), 1))]) if len(C) else np.zeros((0, n3 + 1))
    Es = np.hstack([E, np.zeros((len(E), 1))])
    A = np.vstack([Es, Cs, P])
    lower = np.concatenate([e, np.full(len(Cs) + len(P), -highspy.kHighsInf)])
    upper = np.concatenate([e, d, np.zeros(len(P))])
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    lp = highspy.HighsLp()
    lp.num_col_ = n3 + 1
    lp.num_row_ = A.shape[0]
    lp.col_cost_ = np.concatenate([np.zeros(n3), [-1.0]])
    lp.col_lower_ = np.concatenate([np.full(n3, -highspy.kHighsInf), [0.0]])
    lp.col_upper_ = np.full(n3 + 1, highspy.kHighsInf)
    lp.row_lower_ = lower
    lp.row_upper_ = upper
    Ac = sp.csc_matrix(A)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = Ac.indptr
    lp.a_matrix_.index_ = Ac.indices
    lp.a_matrix_.value_ = Ac.data
    h.passModel(lp)
    h.run()
    ms = h.getModelStatus()
    if ms == highspy.HighsModelStatus.kOptimal:
        x = np.array(h.getSolution().col_value)
        return "optimal", x[:-1].reshape(-1, 3), x[-1]
    if ms == highspy.HighsModelStatus.kInfeasible:
        return "infeasible", None, math.nan
    if ms in (highspy.HighsModelStatus.kUnbounded, highspy.HighsModelStatus.kUnboundedOrInfeasible):
        return "unbounded", None, math.nan
    return str(ms), None, math.nan


def kkt_residual(stance, forces, friction, Q=None, p=None, tol=1e-7):
    """Stationarity residual of min ½xᵀQx + pᵀx (pyramid or cone constraints) at x.

    Finds multipliers λ (free, equalities) and ν ≥ 0 (active inequalities and active cone
    boundaries) minimising ‖Qx + p + Eᵀλ + Σ ν ∇g_act‖ by bounded least squares; returns that
    norm relative to ‖Qx + p‖.  Small ⇔ x is a KKT point (x itself must be feasible).
    """
    n3 = 3 * stance.n
    Q = np.eye(n3) if Q is None else Q
    p = np.zeros(n3) if p is None else p
    x = np.asarray(forces).reshape(-1)
    E, e, C, d = linear_constraints(stance, friction)
    scale = max(1.0, np.max(np.abs(x)))
    active = (C @ x - d) > -tol * scale if len(C) else np.zeros(0, bool)
    Ca = C[active]
    g = Q @ x + p
    cols = [Ca.T]
    if friction == "cone":  # gradients of the active cones φ = ‖(t1·f, t2·f)‖ − μ n·f
        for i, (c, (t1, t2, nn)) in enumerate(zip(stance.contacts, _frames(stance))):
            if stance.fixed and i in stance.fixed:
                continue
            f = x[3 * i:3 * i + 3]
            ft = np.array([t1 @ f, t2 @ f])
            if np.linalg.norm(ft) - c.mu * nn @ f > -tol * scale and np.linalg.norm(ft) > tol * scale:
                grad = np.zeros(n3)
                grad[3 * i:3 * i + 3] = (ft[0] * t1 + ft[1] * t2) / np.linalg.norm(ft) - c.mu * nn
                cols.append(grad[:, None])
    Ca = np.hstack(cols).T
    M = np.hstack([E.T, Ca.T])
    lb = np.concatenate([np.full(len(E), -np.inf), np.zeros(len(Ca))])
    ub = np.full(M.shape[1], np.inf)
    res = lsq_linear(M, -g, bounds=(lb, ub), lsmr_tol="auto", tol=1e-14, max_iter=10_000)
    return float(np.linalg.norm(M @ res.x + g) / max(1.0, np.linalg.norm(g)))


# --- required friction, independently: polygonal cones, HiGHS simplex, plain bisection -----
def _highs_lp(A_eq, b_eq, A_ub, b_ub):
    """Feasibility of {x : A_eq x = b_eq, A_ub x ≤ b_ub} by HiGHS: True/False/None.  Tried
    with the dual simplex, then with presolve off, then with HiGHS's interior point (IPX)."""
    n = A_eq.shape[1]
    A = np.vstack([A_eq, A_ub]) if len(A_ub) else A_eq
    lower = np.concatenate([b_eq, np.full(len(A_ub), -highspy.kHighsInf)])
    upper = np.concatenate([b_eq, b_ub]) if len(A_ub) else b_eq
    Ac = sp.csc_matrix(A)
    for options in ({"solver": "simplex"}, {"solver": "simplex", "presolve": "off"},
                    {"solver": "ipm"}):
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        for k, v in options.items():
            h.setOptionValue(k, v)
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n, A.shape[0]
        lp.col_cost_ = np.zeros(n)
        lp.col_lower_ = np.full(n, -highspy.kHighsInf)
        lp.col_upper_ = np.full(n, highspy.kHighsInf)
        lp.row_lower_, lp.row_upper_ = lower, upper
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = Ac.indptr, Ac.indices, Ac.data
        h.passModel(lp)
        h.run()
        ms = h.getModelStatus()
        if ms == highspy.HighsModelStatus.kOptimal:
            return True
        if ms in (highspy.HighsModelStatus.kInfeasible, highspy.HighsModelStatus.kUnboundedOrInfeasible):
            return False            # a zero objective cannot be unbounded
    return None


def polygon_feasible(stance, lam, *, cone="exact", sides=256, inner=False, slack=0.0):
    """Is the stance feasible with friction λ·μᵢ when every cone is replaced by a polygon?

    ``cone="exact"``: a regular polygon of ``sides`` facets, tangent to the circle (outer,
    contains the cone) or, with ``inner=True``, with its vertices on it (inside the cone);
    ``cone="pyramid"``: the inscribed pyramid itself (|t_k·f| ≤ λ μ/√2 n·f).  ``slack``
    [N] relaxes every inequality (friction, bounds, torque) by that much.  Built from the
    stance's plain numbers with this module's own frames and grasp matrix."""
    E, e, C, d = linear_constraints(stance, "none")
    rows, rhs = [], []
    for i, (c, (t1, t2, nn)) in enumerate(zip(stance.contacts, _frames(stance))):
        if stance.fixed and i in stance.fixed:
            continue
        if math.isinf(lam):             # unlimited friction: only n·f ≥ 0
            r = np.zeros(3 * stance.n)
            r[3 * i:3 * i + 3] = -nn
            rows.append(r)
            rhs.append(slack)
            continue
        if cone == "pyramid":
            dirs, k = [t1, -t1, t2, -t2], lam * c.mu / math.sqrt(2)
        else:
            ang = 2 * math.pi * (np.arange(sides) + 0.5) / sides
            dirs = [math.cos(a) * t1 + math.sin(a) * t2 for a in ang]
            k = lam * c.mu * (math.cos(math.pi / sides) if inner else 1.0)
        for v in dirs:
            r = np.zeros(3 * stance.n)
            r[3 * i:3 * i + 3] = (v - k * nn) / (1.0 + k)      # row scaled to O(1) for any λ
            rows.append(r)
            rhs.append(slack)          # (generous: the unscaled row relaxed by ≥ slack)
    A_ub = np.vstack([C, np.array(rows)]) if len(C) else np.array(rows)
    b_ub = np.concatenate([d + slack, np.array(rhs)])
    return _highs_lp(E, e, A_ub, b_ub)


def polygon_required_friction(stance, *, cone="exact", slack=0.0, inner=False, iters=60,
                              cap=1e7, sides=256):
    """λ* of :func:`polygon_feasible` by bisection (in log λ once bracketed); inf when
    infeasible at ``cap``; None when HiGHS does not decide somewhere."""
    feas = lambda lam: polygon_feasible(stance, lam, cone=cone, slack=slack, inner=inner,  # noqa: E731
                                        sides=sides)
    if feas(math.inf) is False:
        return math.inf
    f0 = feas(0.0)
    if f0 is None:
        return None
    if f0:
        return 0.0
    hi = 1.0
    while True:
        f = feas(hi)
        if f is None:
            return None
        if f:
            break
        hi *= 10.0
        if hi > cap:
            return math.inf
    lo = 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi) if lo == 0.0 or hi / lo > 2 else math.sqrt(lo * hi)
        if lo > 0 and hi / lo < 1 + 1e-10:
            break
        f = feas(mid)
        if f is None:
            return None
        lo, hi = (lo, mid) if f else (mid, hi)
    return hi
