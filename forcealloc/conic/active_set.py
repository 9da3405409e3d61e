r"""A compiled dual active-set method (Goldfarb–Idnani) for the contact QPs with linear rows.

For the stances of a batch whose friction model is the pyramid (every row linear), the QP of
:mod:`.contact_ipm` (σ-scaled forces g over the m free contacts)

    minimise    ½ Σᵢ gᵢᵀPᵢgᵢ + Σᵢ qᵢᵀgᵢ
    subject to  A g = b                    (6 equilibrium rows)
                V_r · g_{i(r)} ≤ h_r        (pyramid, normal bounds, torque limits)

is solved exactly by the dual method of D. Goldfarb, A. Idnani, "A numerically stable dual
method for solving strictly convex quadratic programs", Math. Programming 27 (1983) 1–33 —
the method of ``quadprog``.  Starting from the unconstrained minimiser −P⁻¹q (every Pᵢ ≻ 0),
it adds the equality rows, then the most violated inequality at a time, keeping the
multipliers of the active rows dual feasible (≥ 0) and dropping a row whose multiplier would
turn negative; each step is a primal step z = J₂J₂ᵀcₚ along the null space of the active
rows and a dual step r = R⁻¹J₁ᵀcₚ, with the factorisation Jᵀ N_active = [R; 0],
J = L⁻ᵀ Q (L the Cholesky factor of P, Q orthogonal) updated by Givens rotations as rows
enter and leave.  A stance needs as many steps as it has active rows (plus drops): for the
four-foot stances of a gait, 6 equality steps and a few inequality ones — no iterations to a
tolerance, and the answer is a vertex of the KKT system, exact to round-off.

What it reports, per stance:

* **optimal** — only when the KKT conditions hold, recomputed from the data at the end
  (:func:`_kkt`): ‖A g − b‖∞, the largest row violation, the stationarity residual
  ‖P g + q + Aᵀy + Vᵀz‖∞ and Σ z_r·slack_r all ≤ ``tol`` (scaled, with 1 + the data's norm),
  z ≥ 0;
* **infeasible** — when a violated row can be neither added nor reached by dropping others
  (the Goldfarb–Idnani test).  This is a solver's verdict, not a certificate: the caller
  hands such stances to the interior-point method, whose Farkas certificate proves it;
* **unknown** — a step count cap, a singular P block, or a failed KKT check: the caller
  hands the stance on too.

Conventions inside: a constraint is cᵀx ≥ d (a row V·g ≤ h is c = −V, d = −h; an equality
row whose slack is positive when it enters is flipped, its multiplier sign restored after),
multipliers u with P g + q = Σ u_j c_j at the optimum.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["solve", "OPTIMAL", "INFEASIBLE", "UNKNOWN"]

OPTIMAL, INFEASIBLE, UNKNOWN = 0, 1, 2

_JIT = {"cache": True, "error_model": "numpy"}


@njit(inline="always", **_JIT)
def _row(k, m, pos, V, contact, n_pair, n_eq, c):
    """Constraint k as a dense normal c (n) in the cᵀx ≥ d form: k < 6 an equality row of A,
    then the inequality rows (pairs ± first)."""
    c[:] = 0.0
    if k < n_eq:
        for i in range(m):
            px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
            o = 3 * i
            if k < 3:
                c[o + k] = 1.0
            elif k == 3:            # (p × f)_x = y f_z − z f_y
                c[o + 1], c[o + 2] = -pz, py
            elif k == 4:            # (p × f)_y = z f_x − x f_z
                c[o], c[o + 2] = pz, -px
            else:                   # (p × f)_z = x f_y − y f_x
                c[o], c[o + 1] = -py, px
        return
    r = k - n_eq
    sign = -1.0
    if r < n_pair:
        pass
    elif r < 2 * n_pair:
        r -= n_pair
        sign = 1.0
    i = contact[r]
    for a in range(3):
        c[3 * i + a] = sign * V[r, a]


@njit(inline="always", **_JIT)
def _slack(k, m, pos, V, contact, n_pair, n_eq, b, h, x):
    """cₖᵀx − dₖ of constraint k at x (≥ 0 when it holds)."""
    if k < n_eq:
        acc = 0.0
        for i in range(m):
            px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
            fx, fy, fz = x[3 * i], x[3 * i + 1], x[3 * i + 2]
            if k < 3:
                acc += x[3 * i + k]
            elif k == 3:
                acc += py * fz - pz * fy
            elif k == 4:
                acc += pz * fx - px * fz
            else:
                acc += px * fy - py * fx
        return acc - b[k]
    r = k - n_eq
    if r < n_pair:
        i = contact[r]
        return h[r] - (V[r, 0] * x[3 * i] + V[r, 1] * x[3 * i + 1] + V[r, 2] * x[3 * i + 2])
    if r < 2 * n_pair:
        rr = r - n_pair
        i = contact[rr]
        return h[r] + (V[rr, 0] * x[3 * i] + V[rr, 1] * x[3 * i + 1] + V[rr, 2] * x[3 * i + 2])
    i = contact[r]
    return h[r] - (V[r, 0] * x[3 * i] + V[r, 1] * x[3 * i + 1] + V[r, 2] * x[3 * i + 2])


@njit(inline="always", **_JIT)
def _givens(a, b):
    """(c, s, r) with [c s; −s c] [a; b] = [r; 0]."""
    r = math.sqrt(a * a + b * b)          # the data are σ-scaled: no overflow
    if r == 0.0:
        return 1.0, 0.0, 0.0
    return a / r, b / r, r


@njit(inline="always", **_JIT)
def _rotate_cols(J, j, c, s):
    """Columns j, j + 1 of J ← (c J_j + s J_{j+1}, −s J_j + c J_{j+1})."""
    for r in range(J.shape[0]):
        a, b = J[r, j], J[r, j + 1]
        J[r, j] = c * a + s * b
        J[r, j + 1] = -s * a + c * b


@njit(**_JIT)
def _kkt(m, P, q, pos, b, V, h, contact, n_pair, n_eq, x, y, z, tol):
    """The KKT conditions of the module docstring at (x, y, z) (z over the inequality rows,
    in the row order of :func:`_row`)."""
    n = 3 * m
    R = V.shape[0]
    n_ineq = R
    bn, hn, qn = 1.0, 1.0, 1.0
    for k in range(6):
        bn = max(bn, 1.0 + abs(b[k]))
    for r in range(R):
        hn = max(hn, 1.0 + abs(h[r]))
    for j in range(n):
        qn = max(qn, 1.0 + abs(q[j]))
    # stationarity: P x + q + Aᵀy + Σ z_r v_r = 0 with v_r the row of V·g ≤ h
    g = np.empty(n)
    for i in range(m):
        for a in range(3):
            acc = q[3 * i + a]
            for bb in range(3):
                acc += P[i, a, bb] * x[3 * i + bb]
            g[3 * i + a] = acc
    c = np.empty(n)
    for k in range(n_eq):
        _row(k, m, pos, V, contact, n_pair, n_eq, c)
        for j in range(n):
            g[j] += y[k] * c[j]
    for k in range(n_ineq):
        if z[k] < -tol:
            return False
        if z[k] != 0.0:
            _row(n_eq + k, m, pos, V, contact, n_pair, n_eq, c)
            for j in range(n):
                g[j] -= z[k] * c[j]              # c = −v
    for j in range(n):
        if abs(g[j]) > tol * qn:
            return False
    for k in range(n_eq):
        if abs(_slack(k, m, pos, V, contact, n_pair, n_eq, b, h, x)) > tol * bn:
            return False
    for k in range(n_ineq):
        s = _slack(n_eq + k, m, pos, V, contact, n_pair, n_eq, b, h, x)
        if s < -tol * hn or z[k] * abs(s) > tol * hn:
            return False
    return True


@njit(**_JIT)
def _start(m, P, q, J, x):
    """J = L⁻ᵀ block by block (Pᵢ = LᵢLᵢᵀ) and the unconstrained minimiser x = −P⁻¹q = −JJᵀq;
    False when a block is not positive definite."""
    n = 3 * m
    J[:, :] = 0.0
    L = np.zeros((3, 3))
    for i in range(m):
        for a in range(3):
            for bb in range(a + 1):
                acc = P[i, a, bb]
                for k in range(bb):
                    acc -= L[a, k] * L[bb, k]
                if a == bb:
                    if not acc > 0.0:
                        return False
                    L[a, a] = math.sqrt(acc)
                else:
                    L[a, bb] = acc / L[bb, bb]
        for col in range(3):                     # L⁻¹ by forward substitution, stored as L⁻ᵀ
            for a in range(3):
                acc = 1.0 if a == col else 0.0
                for k in range(a):
                    acc -= L[a, k] * J[3 * i + col, 3 * i + k]
                J[3 * i + col, 3 * i + a] = acc / L[a, a]
    tmp = np.empty(n)
    for j in range(n):
        acc = 0.0
        for r in range(n):
            acc += J[r, j] * q[r]
        tmp[j] = acc
    for r in range(n):
        acc = 0.0
        for j in range(n):
            acc += J[r, j] * tmp[j]
        x[r] = -acc
    return True


@njit(**_JIT)
def _next_row(m, pos, V, contact, n_pair, n_eq, b, h, x, nq, active, flip, viol_tol):
    """The row to add next: an equality not yet in (its sign flipped so that it is violated),
    else the most violated inequality (slack per unit normal), −1 when every row holds."""
    if nq < n_eq:
        sp = _slack(nq, m, pos, V, contact, n_pair, n_eq, b, h, x)
        flip[nq] = -1.0 if sp > 0.0 else 1.0
        return nq
    p, worst = -1, -viol_tol
    for k in range(n_eq, n_eq + V.shape[0]):
        if active[k]:
            continue
        s = _slack(k, m, pos, V, contact, n_pair, n_eq, b, h, x)
        if s < worst:
            r = k - n_eq
            r = r - n_pair if n_pair <= r < 2 * n_pair else r
            nrm = math.sqrt(V[r, 0] ** 2 + V[r, 1] ** 2 + V[r, 2] ** 2)
            s_n = s / nrm if nrm > 0.0 else s
            if s_n < worst:
                worst, p = s_n, k
    return p


@njit(**_JIT)
def _directions(J, R, cp, nq, d, zdir, rdir):
    """d = Jᵀcₚ, the primal step z = J₂d₂ and the dual step r = R⁻¹d₁; returns ‖z‖∞."""
    n = J.shape[0]
    for j in range(n):
        acc = 0.0
        for r in range(n):
            acc += J[r, j] * cp[r]
        d[j] = acc
    zn = 0.0
    for r in range(n):
        acc = 0.0
        for j in range(nq, n):
            acc += J[r, j] * d[j]
        zdir[r] = acc
        zn = max(zn, abs(acc))
    for j in range(nq - 1, -1, -1):
        acc = d[j]
        for k in range(j + 1, nq):
            acc -= R[j, k] * rdir[k]
        rdir[j] = acc / R[j, j]
    return zn


@njit(**_JIT)
def _add(J, R, d, nq) -> bool:
    """Row p enters: Givens rotations zero d[nq+1:] (rotating J's columns alike) and d[:nq+1]
    becomes R's new column; False when the row depends on the active ones."""
    n = J.shape[0]
    for j in range(n - 1, nq, -1):
        cg, sg, rr = _givens(d[j - 1], d[j])
        d[j - 1], d[j] = rr, 0.0
        if sg != 0.0 or cg != 1.0:                    # (c = −1 flips a column's sign)
            _rotate_cols(J, j - 1, cg, sg)
    if abs(d[nq]) <= 1e-14:
        return False
    for j in range(nq + 1):
        R[j, nq] = d[j]
    return True


@njit(**_JIT)
def _drop(J, R, act, u, active, l, nq):
    """Active row l leaves: its column of R goes, Givens rotations restore the triangle
    (rotating J's columns alike)."""
    n = J.shape[0]
    active[act[l]] = False
    for j in range(l, nq - 1):
        act[j] = act[j + 1]
        u[j] = u[j + 1]
        for r in range(n):
            R[r, j] = R[r, j + 1]
    for r in range(n):
        R[r, nq - 1] = 0.0
    for j in range(l, nq - 1):
        cg, sg, rr = _givens(R[j, j], R[j + 1, j])
        if sg == 0.0 and cg == 1.0:
            continue
        for k in range(j, nq - 1):
            a1, a2 = R[j, k], R[j + 1, k]
            R[j, k] = cg * a1 + sg * a2
            R[j + 1, k] = -sg * a1 + cg * a2
        _rotate_cols(J, j, cg, sg)


@njit(**_JIT)
def _step_lengths(cp, zdir, zn, rdir, u, act, nq, n_eq, sp):
    """(t1, l, t2): the largest dual step keeping the active inequalities' multipliers ≥ 0
    (row l limits it) and the primal step that makes row p hold."""
    t1, l = math.inf, -1
    for j in range(nq):
        if act[j] >= n_eq and rdir[j] > 0.0:
            t = u[j] / rdir[j]
            if t < t1:
                t1, l = t, j
    t2 = math.inf
    if zn > 1e-12:
        zc = 0.0
        for r in range(cp.shape[0]):
            zc += zdir[r] * cp[r]
        if zc > 0.0:
            t2 = -sp / zc
    return t1, l, t2


@njit(**_JIT)
def _solve_one(m, P, q, pos, b, V, h, contact, n_pair, tol, max_steps, x, y, z):
    """Goldfarb–Idnani for one stance (module docstring), in the named steps above: returns
    (status, steps); x the forces, y the equality multipliers, z those of the inequality
    rows."""
    n = 3 * m
    n_eq = 6
    n_con = n_eq + V.shape[0]
    J, R = np.zeros((n, n)), np.zeros((n, n))
    if not _start(m, P, q, J, x):
        return UNKNOWN, 0
    act = np.empty(n, dtype=np.int64)
    flip = np.ones(n_con)
    u = np.zeros(n + 1)
    active = np.zeros(n_con, dtype=np.bool_)
    cp, d, zdir, rdir = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    nq = steps = 0
    scale = 1.0
    for k in range(6):
        scale = max(scale, abs(b[k]))
    for r in range(V.shape[0]):
        scale = max(scale, abs(h[r]))
    while True:
        p = _next_row(m, pos, V, contact, n_pair, n_eq, b, h, x, nq, active, flip, 1e-13 * scale)
        if p < 0:
            break                                         # every row holds: optimal
        u_p = 0.0
        while True:                                       # add row p (dropping others)
            steps += 1
            if steps > max_steps:
                return UNKNOWN, steps
            _row(p, m, pos, V, contact, n_pair, n_eq, cp)
            for j in range(n):
                cp[j] *= flip[p]
            sp = flip[p] * _slack(p, m, pos, V, contact, n_pair, n_eq, b, h, x)
            zn = _directions(J, R, cp, nq, d, zdir, rdir)
            t1, l, t2 = _step_lengths(cp, zdir, zn, rdir, u, act, nq, n_eq, sp)
            if t1 == math.inf and t2 == math.inf:
                return INFEASIBLE, steps
            t = min(t1, t2)
            if t2 < math.inf:
                for r in range(n):
                    x[r] += t * zdir[r]
            for j in range(nq):
                u[j] -= t * rdir[j]
            u_p += t
            if t2 <= t1:                                  # full step: p enters
                if not _add(J, R, d, nq):
                    return UNKNOWN, steps                 # dependent row (degenerate)
                act[nq], u[nq] = p, u_p
                active[p] = True
                nq += 1
                break
            _drop(J, R, act, u, active, l, nq)            # partial step: act[l] leaves
            nq -= 1
    # multipliers in the caller's conventions: A g = b with y (P g + q + Aᵀy + Vᵀz = 0), z ≥ 0
    y[:] = 0.0
    z[:] = 0.0
    for j in range(nq):
        k = act[j]
        if k < n_eq:
            y[k] = -flip[k] * u[j]
        else:
            z[k - n_eq] = u[j]
    if not _kkt(m, P, q, pos, b, V, h, contact, n_pair, n_eq, x, y, z, tol):
        return UNKNOWN, steps
    return OPTIMAL, steps


@njit(**_JIT)
def _equality_only(m, P, q, pos, b, x, y):
    """The minimiser with the equality rows alone, x = x₀ − P⁻¹Aᵀy, x₀ = −P⁻¹q, from the
    6 × 6 system (A P⁻¹ Aᵀ) y = A x₀ − b summed over the contacts (O(m)); False when a block
    or that system is not positive definite."""
    M = np.zeros((6, 6))
    rhs = np.zeros(6)
    Pinv = np.empty((m, 3, 3))
    for i in range(m):
        a, b_, c = P[i, 0, 0], P[i, 0, 1], P[i, 0, 2]
        d, e, f = P[i, 1, 1], P[i, 1, 2], P[i, 2, 2]
        A_, B_, C_ = d * f - e * e, c * e - b_ * f, b_ * e - c * d
        det = a * A_ + b_ * B_ + c * C_
        if not (a > 0.0 and a * d - b_ * b_ > 0.0 and det > 0.0):
            return False
        Pinv[i, 0, 0], Pinv[i, 0, 1], Pinv[i, 0, 2] = A_ / det, B_ / det, C_ / det
        Pinv[i, 1, 0], Pinv[i, 1, 1], Pinv[i, 1, 2] = B_ / det, (a * f - c * c) / det, (c * b_ - a * e) / det
        Pinv[i, 2, 0], Pinv[i, 2, 1], Pinv[i, 2, 2] = C_ / det, (b_ * c - a * e) / det, (a * d - b_ * b_) / det
    Ai = np.zeros((6, 3))
    Ai[0, 0] = Ai[1, 1] = Ai[2, 2] = 1.0
    W = np.empty((6, 3))
    for i in range(m):
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        Ai[3, 1], Ai[3, 2] = -pz, py
        Ai[4, 0], Ai[4, 2] = pz, -px
        Ai[5, 0], Ai[5, 1] = -py, px
        for r in range(6):                                    # W = Aᵢ Pᵢ⁻¹
            for a in range(3):
                W[r, a] = Ai[r, 0] * Pinv[i, 0, a] + Ai[r, 1] * Pinv[i, 1, a] + Ai[r, 2] * Pinv[i, 2, a]
        for a in range(3):                                    # x₀ᵢ = −Pᵢ⁻¹qᵢ
            x[3 * i + a] = -(Pinv[i, a, 0] * q[3 * i] + Pinv[i, a, 1] * q[3 * i + 1]
                             + Pinv[i, a, 2] * q[3 * i + 2])
        for r in range(6):
            rhs[r] += Ai[r, 0] * x[3 * i] + Ai[r, 1] * x[3 * i + 1] + Ai[r, 2] * x[3 * i + 2]
            for c2 in range(r + 1):
                M[r, c2] += W[r, 0] * Ai[c2, 0] + W[r, 1] * Ai[c2, 1] + W[r, 2] * Ai[c2, 2]
    for r in range(6):
        rhs[r] -= b[r]
    for r in range(6):                                        # Cholesky of M (lower part)
        for c2 in range(r + 1):
            acc = M[r, c2]
            for k in range(c2):
                acc -= M[r, k] * M[c2, k]
            if r == c2:
                if not acc > 1e-14 * max(1.0, M[0, 0]):
                    return False
                M[r, r] = math.sqrt(acc)
            else:
                M[r, c2] = acc / M[c2, c2]
    for r in range(6):
        acc = rhs[r]
        for k in range(r):
            acc -= M[r, k] * y[k]
        y[r] = acc / M[r, r]
    for r in range(5, -1, -1):
        acc = y[r]
        for k in range(r + 1, 6):
            acc -= M[k, r] * y[k]
        y[r] = acc / M[r, r]
    for i in range(m):                                        # x = x₀ − Pᵢ⁻¹Aᵢᵀy
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        w0 = y[0] + y[4] * pz - y[5] * py
        w1 = y[1] + y[5] * px - y[3] * pz
        w2 = y[2] + y[3] * py - y[4] * px
        for a in range(3):
            x[3 * i + a] -= Pinv[i, a, 0] * w0 + Pinv[i, a, 1] * w1 + Pinv[i, a, 2] * w2
    return True


@njit(**_JIT)
def _solve_all(P, q, pos, b, V, h, contact, n_pair, tol, max_steps, X, Y, Z, status, steps):
    B, m = pos.shape[0], pos.shape[1]
    shared = P.shape[0] == 1
    n_eq = 6
    for s in range(B):
        Ps, qs = P[0] if shared else P[s], q[s].ravel()
        # first the equality rows alone (O(m)): the optimum itself when every row holds there
        if _equality_only(m, Ps, qs, pos[s], b[s], X[s], Y[s]):
            hn = 1.0
            for r in range(h.shape[1]):
                hn = max(hn, 1.0 + abs(h[s, r]))
            holds = True
            for k in range(V.shape[1]):
                if _slack(n_eq + k, m, pos[s], V[s], contact, n_pair, n_eq, b[s], h[s], X[s]) < 0.0:
                    holds = False
                    break
            if holds:
                Z[s, :] = 0.0
                if _kkt(m, Ps, qs, pos[s], b[s], V[s], h[s], contact, n_pair, n_eq, X[s], Y[s], Z[s],
                        tol):
                    status[s], steps[s] = OPTIMAL, 0
                    continue
        st, it = _solve_one(m, Ps, qs, pos[s], b[s], V[s], h[s], contact, n_pair, tol, max_steps,
                            X[s], Y[s], Z[s])
        status[s] = st
        steps[s] = it


def solve(prob, *, tol: float = 1e-9, max_steps: int | None = None):
    """Solve every stance of a :class:`.contact_ipm.ContactQP` without a margin and without
    cones (module docstring): (g (B, m, 3), y (B, 6), z (B, rows), status (B,), steps (B,)),
    z in the row order of ``prob`` (± pairs first, as :mod:`.contact_ipm` reads them)."""
    if prob.margin or prob.n_soc:
        raise ValueError("the active-set method takes QPs with linear rows only")
    B, m = prob.positions.shape[:2]
    V, h = prob.rows()
    R = V.shape[1]
    n_pair = int(prob.n_pair)
    X, Y = np.zeros((B, 3 * m)), np.zeros((B, 6))
    Z = np.zeros((B, R))
    status, steps = np.full(B, UNKNOWN, dtype=np.int64), np.zeros(B, dtype=np.int64)
    f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    # the − row of pair k is −V[k] (the kernel reads V[k] for both, as contact_ipm does)
    _solve_all(f64(prob.P), f64(prob.q), f64(prob.positions), f64(prob.b), f64(V), f64(h),
               np.ascontiguousarray(prob.contact, dtype=np.int64), n_pair, tol,
               int(max_steps if max_steps is not None else 4 * R + 24),
               X, Y, Z, status, steps)
    return X.reshape(B, m, 3), Y, Z, status, steps
