r"""Cheng & Orin's compact-dual LP by a compiled revised simplex method, many stances at once.

The friction-margin LP of ``lp_pyramid`` / ``compact_dual_lp``, with the equalities eliminated
(g = g₀ + Z x, :func:`forcealloc.conic.build.nullspace`) and y = (x, s), is the reduced primal

    (P)  maximise wᵀy   s.t.  G y ≤ h          (w = e_s; the rows of :func:`.dispatch.build`)

whose LP dual is the *compact dual* of F.-T. Cheng, D. E. Orin, "Efficient algorithm for
optimal force distribution — the compact-dual LP method", IEEE T-RA 6(2) (1990):

    (D)  minimise hᵀz   s.t.  Gᵀz = w,  z ≥ 0,

an LP in standard form with only dim y = 3m − 5 equality rows (7 for four feet), whatever
the number of inequality rows.  As Cheng & Orin do, it is solved by the revised simplex
method on (D): the basis is a (dim y) × (dim y) matrix, kept as its explicit inverse and
updated by one elimination step per pivot.  Phase 1 starts from the artificial basis
(Gᵀz + a = w, rows with wᵢ < 0 negated) and minimises Σa; phase 2 minimises hᵀz.  Pricing
by the most negative reduced cost (Dantzig), switching to Bland's smallest-index rule after
a run of degenerate pivots (no cycling); ratio test with the smallest basis index on ties.

At the end the simplex multipliers y = B⁻ᵀh_B are the primal solution of (P) — the forces
g₀ + Z x and the margin s — and z the dual one.  Reported, per stance:

* **optimal** — certified by LP duality, recomputed at the end: G y ≤ h and Gᵀz = w, z ≥ 0
  within ``tol`` (scaled), and the duality gap |hᵀz − wᵀy| ≤ ``tol``: both are optimal;
* **infeasible** — (D) unbounded along a ray ρ ≥ 0 with Gᵀρ = 0, hᵀρ < 0 (checked): a Farkas
  certificate that no y has G y ≤ h;
* **unknown** — phase 1 leaves Σa > 0 ((D) infeasible: (P) unbounded or infeasible), a pivot
  cap, or a failed certificate: the caller hands the stance to the interior-point method.

Where the LP's optimum is not unique the simplex returns a vertex (as HiGHS does on the
declarative path), not the centre of the optimal face an interior-point method returns: the
margin is the same.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["solve", "OPTIMAL", "INFEASIBLE", "UNKNOWN"]

OPTIMAL, INFEASIBLE, UNKNOWN = 0, 1, 2

_JIT = {"cache": True, "error_model": "numpy"}

#: Degenerate pivots in a row before the pricing switches to Bland's rule.
BLAND_AFTER = 8


@njit(**_JIT)
def _price(M, cost, Binv, basis, is_basic, n_art, phase, piv_tol, bland, pi, red):
    """Simplex multipliers π = c_Bᵀ B⁻¹ and the entering column (−1: optimal for the phase)."""
    r, N = M.shape
    for a in range(r):
        acc = 0.0
        for i in range(r):
            j = basis[i]
            cj = (1.0 if j >= N else 0.0) if phase == 1 else (cost[j] if j < N else 0.0)
            acc += cj * Binv[i, a]
        pi[a] = acc
    q, best = -1, -piv_tol
    for j in range(N):
        if is_basic[j]:
            continue
        d = (0.0 if phase == 1 else cost[j])
        for a in range(r):
            d -= pi[a] * M[a, j]
        red[j] = d
        if d < best:
            q, best = j, d
            if bland:
                return q
    return q


@njit(**_JIT)
def _ratio(M, Binv, xB, basis, q, piv_tol, alpha):
    """α = B⁻¹M_q and the leaving row by the ratio test (−1: unbounded along q)."""
    r = M.shape[0]
    for i in range(r):
        acc = 0.0
        for a in range(r):
            acc += Binv[i, a] * M[a, q]
        alpha[i] = acc
    p, best = -1, np.inf
    for i in range(r):
        if alpha[i] > piv_tol:
            t = xB[i] / alpha[i]
            if t < best - 1e-15 or (abs(t - best) <= 1e-15 and p >= 0 and basis[i] < basis[p]):
                p, best = i, t
    return p


@njit(**_JIT)
def _pivot(Binv, xB, basis, is_basic, alpha, p, q, N):
    """Column q enters at row p: one elimination step on B⁻¹ and x_B."""
    r = Binv.shape[0]
    ap = alpha[p]
    for a in range(r):
        Binv[p, a] /= ap
    xB[p] /= ap
    for i in range(r):
        if i != p and alpha[i] != 0.0:
            f = alpha[i]
            for a in range(r):
                Binv[i, a] -= f * Binv[p, a]
            xB[i] -= f * xB[p]
    if basis[p] < N:
        is_basic[basis[p]] = False
    basis[p] = q
    is_basic[q] = True


@njit(**_JIT)
def _phase(M, cost, Binv, xB, basis, is_basic, phase, piv_tol, max_piv, pi, red, alpha):
    """Run one phase: (code, pivots) with code 0 optimal, 1 unbounded along column ``q`` (its
    α left in ``alpha``; returned as −(q + 2)), 2 pivot cap."""
    N = M.shape[1]
    degenerate = 0
    for it in range(max_piv):
        q = _price(M, cost, Binv, basis, is_basic, M.shape[0], phase, piv_tol,
                   degenerate >= BLAND_AFTER, pi, red)
        if q < 0:
            return 0, it
        p = _ratio(M, Binv, xB, basis, q, piv_tol, alpha)
        if p < 0:
            return -(q + 2), it
        degenerate = degenerate + 1 if xB[p] <= piv_tol else 0
        _pivot(Binv, xB, basis, is_basic, alpha, p, q, N)
    return 2, max_piv


@njit(**_JIT)
def _solve_one(G, h, w, tol, max_piv, y, z):
    """(D) for one stance: returns (status, pivots); y the primal (P) solution, z the dual."""
    R, r = G.shape
    N = R
    M = np.empty((r, N))
    sign = np.ones(r)
    for a in range(r):
        sign[a] = -1.0 if w[a] < 0.0 else 1.0
        for j in range(N):
            M[a, j] = sign[a] * G[j, a]
    scale = 1.0
    for j in range(N):
        scale = max(scale, abs(h[j]))
    piv_tol = 1e-11
    Binv = np.eye(r)
    xB = np.empty(r)
    basis = np.empty(r, dtype=np.int64)
    is_basic = np.zeros(N, dtype=np.bool_)
    for a in range(r):
        xB[a] = sign[a] * w[a]
        basis[a] = N + a                                  # the artificial of row a
    pi, red, alpha = np.empty(r), np.empty(N), np.empty(r)
    code, n1 = _phase(M, h, Binv, xB, basis, is_basic, 1, piv_tol, max_piv, pi, red, alpha)
    if code != 0:
        return UNKNOWN, n1
    infeas = 0.0
    for i in range(r):
        if basis[i] >= N:
            infeas += xB[i]
    if infeas > 1e-9:
        return UNKNOWN, n1                              # (D) infeasible: (P) unbounded or infeasible
    for i in range(r):                                  # drive artificials at zero out of the basis
        if basis[i] < N:
            continue
        for j in range(N):
            if is_basic[j]:
                continue
            acc = 0.0
            for a in range(r):
                acc += Binv[i, a] * M[a, j]
            if abs(acc) > 1e-9:
                for k in range(r):
                    s_ = 0.0
                    for a in range(r):
                        s_ += Binv[k, a] * M[a, j]
                    alpha[k] = s_
                _pivot(Binv, xB, basis, is_basic, alpha, i, j, N)
                break
    code, n2 = _phase(M, h, Binv, xB, basis, is_basic, 2, piv_tol, max_piv, pi, red, alpha)
    piv = n1 + n2
    if code < 0:                                        # (D) unbounded: a Farkas ray for (P)
        q = -code - 2
        rho = np.zeros(N)
        rho[q] = 1.0
        for i in range(r):
            if basis[i] < N:
                rho[basis[i]] = -alpha[i]
        return (INFEASIBLE if _farkas(G, h, rho, tol) else UNKNOWN), piv
    if code != 0:
        return UNKNOWN, piv
    z[:] = 0.0
    for i in range(r):
        if basis[i] < N:
            z[basis[i]] = xB[i]
        elif xB[i] > 1e-9:
            return UNKNOWN, piv
    for a in range(r):
        y[a] = sign[a] * pi[a]                          # π of the sign-adjusted rows
    return (OPTIMAL if _certified(G, h, w, y, z, tol, scale) else UNKNOWN), piv


@njit(**_JIT)
def _farkas(G, h, rho, tol):
    """ρ ≥ 0, Gᵀρ = 0, hᵀρ < 0 (scaled): no y has G y ≤ h."""
    R, r = G.shape
    hr, nr = 0.0, 0.0
    for j in range(R):
        if rho[j] < -1e-12:
            return False
        hr += h[j] * rho[j]
        nr = max(nr, abs(rho[j]))
    if not hr < -tol * max(1.0, nr):
        return False
    for a in range(r):
        acc = 0.0
        for j in range(R):
            acc += G[j, a] * rho[j]
        if abs(acc) > tol * max(1.0, nr) * 1e-3:
            return False
    return True


@njit(**_JIT)
def _certified(G, h, w, y, z, tol, scale):
    """LP duality at (y, z): primal and dual feasible, zero gap (module docstring)."""
    R, r = G.shape
    hz, wy = 0.0, 0.0
    for j in range(R):
        if z[j] < -tol:
            return False
        acc = 0.0
        for a in range(r):
            acc += G[j, a] * y[a]
        if acc > h[j] + tol * scale:
            return False
        hz += h[j] * z[j]
    for a in range(r):
        acc = 0.0
        for j in range(R):
            acc += G[j, a] * z[j]
        if abs(acc - w[a]) > tol:
            return False
        wy += w[a] * y[a]
    return abs(hz - wy) <= tol * max(1.0, abs(wy))


@njit(**_JIT)
def _nullspace(pos, b, Q, g0):
    """Householder QR of Aᵀ (3m × 6, A the grasp matrix at ``pos``): Q (3m × 3m) orthogonal
    with Q[:, 6:] a basis of null(A), and g₀ = Q₁R⁻ᵀb the minimum-norm solution of A g = b;
    False when A has rank < 6."""
    m = pos.shape[0]
    n = 3 * m
    At = np.zeros((n, 6))
    for i in range(m):
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        o = 3 * i
        At[o, 0] = At[o + 1, 1] = At[o + 2, 2] = 1.0
        At[o + 1, 3], At[o + 2, 3] = -pz, py
        At[o, 4], At[o + 2, 4] = pz, -px
        At[o, 5], At[o + 1, 5] = -py, px
    Q[:, :] = 0.0
    for i in range(n):
        Q[i, i] = 1.0
    v = np.empty(n)
    dmax = 0.0
    diag = np.empty(6)
    for c in range(6):
        nrm = 0.0
        for i in range(c, n):
            nrm += At[i, c] * At[i, c]
        nrm = np.sqrt(nrm)
        alpha = -nrm if At[c, c] >= 0.0 else nrm
        for i in range(n):
            v[i] = 0.0
        for i in range(c, n):
            v[i] = At[i, c]
        v[c] -= alpha
        vv = 0.0
        for i in range(c, n):
            vv += v[i] * v[i]
        diag[c] = abs(alpha)
        dmax = max(dmax, abs(alpha))
        if vv == 0.0:
            continue
        for j in range(c, 6):                       # At ← (I − 2vvᵀ/vᵀv) At
            acc = 0.0
            for i in range(c, n):
                acc += v[i] * At[i, j]
            f = 2.0 * acc / vv
            for i in range(c, n):
                At[i, j] -= f * v[i]
        for i in range(n):                          # Q ← Q (I − 2vvᵀ/vᵀv)
            acc = 0.0
            for k in range(c, n):
                acc += Q[i, k] * v[k]
            f = 2.0 * acc / vv
            for k in range(c, n):
                Q[i, k] -= f * v[k]
    for c in range(6):
        if diag[c] <= 1e-9 * dmax:
            return False
    yv = np.empty(6)                                # Rᵀ y = b (forward substitution)
    for c in range(6):
        acc = b[c]
        for k in range(c):
            acc -= At[k, c] * yv[k]
        yv[c] = acc / At[c, c]
    for i in range(n):
        acc = 0.0
        for c in range(6):
            acc += Q[i, c] * yv[c]
        g0[i] = acc
    return True


@njit(**_JIT)
def _reduce(pos, V, h, contact, e, Q, g0, G, hr):
    """The rows V_r·g_{i(r)} + e_r t ≤ h_r in y = (x, t), g = g₀ + Z x (Z = Q[:, 6:])."""
    n = Q.shape[0]
    k = n - 6
    for r in range(V.shape[0]):
        i = contact[r]
        acc = h[r]
        for j in range(k):
            G[r, j] = 0.0
        if i >= 0:
            for a in range(3):
                acc -= V[r, a] * g0[3 * i + a]
                for j in range(k):
                    G[r, j] += V[r, a] * Q[3 * i + a, 6 + j]
        G[r, k] = e[r]
        hr[r] = acc


@njit(**_JIT)
def _solve_all(pos, b, V, h, contact, e, tol, max_piv, X, T, Zd, status, pivots):
    B, m = pos.shape[0], pos.shape[1]
    n = 3 * m
    R = V.shape[1]
    Q, g0 = np.empty((n, n)), np.empty(n)
    G, hr = np.empty((R, n - 5)), np.empty(R)
    w = np.zeros(n - 5)
    w[n - 6] = 1.0
    y = np.empty(n - 5)
    for s in range(B):
        if not _nullspace(pos[s], b[s], Q, g0):
            status[s] = UNKNOWN
            continue
        _reduce(pos[s], V[s], h[s], contact, e, Q, g0, G, hr)
        st, piv = _solve_one(G, hr, w, tol, max_piv, y, Zd[s])
        status[s], pivots[s] = st, piv
        if st == OPTIMAL:
            for i in range(n):
                acc = g0[i]
                for j in range(n - 6):
                    acc += Q[i, 6 + j] * y[j]
                X[s, i] = acc
            T[s] = y[n - 6]


def solve(prob, *, tol: float = 1e-9, max_pivots: int | None = None):
    """Solve the margin LP of every stance of a :class:`.contact_ipm.ContactQP` (``margin``,
    linear rows only) by the compact dual (module docstring): (g (B, m, 3), t (B,),
    z (B, rows) the multipliers of the rows, status (B,), pivots (B,))."""
    if not prob.margin or prob.n_soc:
        raise ValueError("the compact-dual simplex takes the margin LP with linear rows only")
    B, m = prob.positions.shape[:2]
    V, h = prob.rows()
    R = V.shape[1]
    X, T, Zd = np.zeros((B, 3 * m)), np.zeros(B), np.zeros((B, R))
    status, pivots = np.full(B, UNKNOWN, dtype=np.int64), np.zeros(B, dtype=np.int64)
    f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    _solve_all(f64(prob.positions), f64(prob.b), f64(V), f64(h),
               np.ascontiguousarray(prob.contact, dtype=np.int64), f64(prob.e), tol,
               int(max_pivots or 4 * (R + 3 * m)), X, T, Zd, status, pivots)
    return X.reshape(B, m, 3), T, Zd, status, pivots
