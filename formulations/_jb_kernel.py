r"""Compiled (numba) solver of ``jung_baek_opt``'s QP, one sample after the other along a cycle.

The problem of :mod:`.jung_baek_opt` (eqs. 8–12) in x = Δf/σ is, per stance,

    minimise   ½ xᵀ D x + gᵀx        D = diag(w₁² + w₂ᵢ²) ≻ 0,  g = w₁² c₁ + w₂ ∘ c₂
    subject to A x = 0               (eq. 9, A the 3 × m vertical grasp matrix)
               l ≤ x ≤ u             (eqs. 10–12: no-slip, normal bounds, continuity)

— a strictly convex *separable* QP with three equality rows and box bounds only (every
inequality of (10)–(12) bounds one Δfᵢ).  Its KKT conditions are

    D x + g + Aᵀλ − ν_l + ν_u = 0,   A x = 0,   l ≤ x ≤ u,
    ν_l, ν_u ≥ 0,   ν_l ∘ (x − l) = 0,   ν_u ∘ (u − x) = 0.

Solver (per sample), in named steps:

* :func:`_pdas` — the primal–dual active-set method (M. Hintermüller, K. Ito, K. Kunisch,
  SIAM J. Optim. 13(3), 2002) for box constraints: with a working set (each xᵢ free, at lᵢ
  or at uᵢ) the KKT system is solved exactly — x_F = −D_F⁻¹(g_F + A_Fᵀλ) with the 3 × 3
  system (A_F D_F⁻¹ A_Fᵀ) λ = A_act x_act − A_F D_F⁻¹ g_F —, then free variables outside
  their box enter the working set and bound variables whose multiplier has the wrong sign
  leave it.  It starts from the previous sample's working set (consecutive samples of a gait
  differ little: mostly 0–1 changes).
* :func:`_ipm` — when the active-set iteration does not settle, the interior-point method of
  :mod:`forcealloc.conic.ipm_kernel` on the same problem with the equalities eliminated
  (x = Z u, Z an orthonormal null-space basis of A from the SVD): it either proves the box
  and A x = 0 disjoint (a Farkas certificate, ``infeasible``) or its last iterate (near the optimum; it may stall short
  of its tolerance next to a degenerate one) names the working set from which
  :func:`_pdas` finishes exactly.
* :func:`_certified` — an answer is ``optimal`` only when the KKT conditions above hold to
  ``tol`` (scaled units) with the multipliers of the final system; anything else is
  ``unknown`` and the cycle goes on the declarative path from that sample.

:func:`chain` runs the samples in cycle order, each with the previous sample's normal forces
as f⁻ — with the bookkeeping of ``solve_cycle``'s sequential path (module doc of
:mod:`forcealloc.cycle`): the first sample gets as f⁻ its own answer without continuity
(no ε, f⁻ = f⁺), a failed sample hands on the forces of the one before it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from forcealloc.conic import ipm_kernel as _ipmk

OPTIMAL, INFEASIBLE, UNKNOWN = 0, 1, 2
FREE, AT_LOWER, AT_UPPER = 0, 1, 2


@njit(cache=True)
def _system(D, g, A, lo, hi, state, x, lam):
    """Solve the KKT system of the working set ``state`` into x, λ; False when its
    equality rows cannot be met (A_F D_F⁻¹ A_Fᵀ singular and the right-hand side outside its
    range)."""
    m = D.size
    M = np.zeros((3, 3))
    r = np.zeros(3)
    for i in range(m):
        if state[i] == FREE:
            for a in range(3):
                r[a] -= A[a, i] * g[i] / D[i]
                for b in range(3):
                    M[a, b] += A[a, i] * A[b, i] / D[i]
        else:
            x[i] = lo[i] if state[i] == AT_LOWER else hi[i]
            for a in range(3):
                r[a] += A[a, i] * x[i]
    # λ = M⁺ r through the eigen-decomposition (M ⪰ 0; rank < 3 when fewer than three free
    # feet, or collinear ones)
    e, V = np.linalg.eigh(M)
    emax = max(e[2], 1e-300)
    for a in range(3):
        lam[a] = 0.0
    for j in range(3):
        if e[j] > 1e-12 * emax:
            proj = V[0, j] * r[0] + V[1, j] * r[1] + V[2, j] * r[2]
            for a in range(3):
                lam[a] += V[a, j] * proj / e[j]
    for i in range(m):
        if state[i] == FREE:
            x[i] = -(g[i] + A[0, i] * lam[0] + A[1, i] * lam[1] + A[2, i] * lam[2]) / D[i]
    res = 0.0
    scale = 1.0
    for a in range(3):
        acc = 0.0
        for i in range(m):
            acc += A[a, i] * x[i]
            scale = max(scale, abs(A[a, i] * x[i]))
        res = max(res, abs(acc))
    return res <= 1e-11 * scale


@njit(cache=True)
def _certified(D, g, A, lo, hi, state, x, lam, tol):
    """The KKT conditions of the module docstring at (x, λ) with the working set's multipliers
    ν = D x + g + Aᵀλ (≥ 0 at a lower bound, ≤ 0 at an upper one, 0 where free)."""
    m = D.size
    for a in range(3):
        acc = 0.0
        for i in range(m):
            acc += A[a, i] * x[i]
        if abs(acc) > tol:
            return False
    for i in range(m):
        if not math.isfinite(x[i]) or x[i] < lo[i] - tol or x[i] > hi[i] + tol:
            return False
        rho = D[i] * x[i] + g[i] + A[0, i] * lam[0] + A[1, i] * lam[1] + A[2, i] * lam[2]
        if state[i] == FREE and abs(rho) > tol:
            return False
        pinned = hi[i] - lo[i] <= tol           # lᵢ = uᵢ: a multiplier of either sign
        if state[i] == AT_LOWER and rho < -tol and not pinned:
            return False
        if state[i] == AT_UPPER and rho > tol and not pinned:
            return False
    return True


@njit(cache=True)
def _pdas(D, g, A, lo, hi, state, x, lam, tol, max_iter):
    """The primal–dual active-set iteration from ``state`` (updated in place); True when it
    stops at a certified KKT point."""
    m = D.size
    for _ in range(max_iter):
        if not _system(D, g, A, lo, hi, state, x, lam):
            return False
        changed = False
        for i in range(m):
            if hi[i] - lo[i] <= tol:            # pinned: at its bound whatever the multiplier
                changed |= state[i] != AT_LOWER
                state[i] = AT_LOWER
                continue
            rho = D[i] * x[i] + g[i] + A[0, i] * lam[0] + A[1, i] * lam[1] + A[2, i] * lam[2]
            if state[i] == FREE:
                if x[i] < lo[i] - tol:
                    state[i] = AT_LOWER
                    changed = True
                elif x[i] > hi[i] + tol:
                    state[i] = AT_UPPER
                    changed = True
            elif state[i] == AT_LOWER and rho < -tol:
                state[i] = FREE
                changed = True
            elif state[i] == AT_UPPER and rho > tol:
                state[i] = FREE
                changed = True
        if not changed:
            return _certified(D, g, A, lo, hi, state, x, lam, tol)
    return False


@njit(cache=True)
def _ipm(D, g, A, lo, hi, state, x, lam, tol):
    """The interior-point method on x = Z u (module docstring): INFEASIBLE on its Farkas
    certificate, else the working set of its optimum in ``state`` and OPTIMAL / UNKNOWN from
    :func:`_pdas` started there."""
    m = D.size
    _, sv, Vt = np.linalg.svd(A)
    rank = 0
    for j in range(sv.size):
        if sv[j] > 1e-10 * max(sv[0], 1e-300):
            rank += 1
    k = m - rank
    if k == 0:                                   # x = 0 is the only point with A x = 0
        for i in range(m):
            x[i] = 0.0
            state[i] = FREE                      # x = 0 with zero multipliers, if in the box
            if lo[i] > tol or hi[i] < -tol:
                return INFEASIBLE
        return UNKNOWN
    Z = np.ascontiguousarray(Vt[rank:, :].T)     # (m, k)
    n = 0
    for i in range(m):
        n += math.isfinite(lo[i]) + math.isfinite(hi[i])
    G = np.zeros((n, k))
    h = np.zeros(n)
    row_var = np.zeros(n, dtype=np.int64)
    row_up = np.zeros(n, dtype=np.bool_)
    r = 0
    for i in range(m):
        if math.isfinite(lo[i]):                 # −xᵢ ≤ −lᵢ
            for j in range(k):
                G[r, j] = -Z[i, j]
            h[r], row_var[r] = -lo[i], i
            r += 1
        if math.isfinite(hi[i]):                 # xᵢ ≤ uᵢ
            for j in range(k):
                G[r, j] = Z[i, j]
            h[r], row_var[r], row_up[r] = hi[i], i, True
            r += 1
    P = np.zeros((k, k))
    c = np.zeros(k)
    for a in range(k):
        for i in range(m):
            c[a] += Z[i, a] * g[i]
            for b in range(k):
                P[a, b] += Z[i, a] * D[i] * Z[i, b]
    u, s, z = np.zeros(k), np.zeros(n), np.zeros(n)
    st, _ = _ipmk._solve_one(P, c, G, np.ascontiguousarray(G.T), h, n, 0, 1e-10, 1e-9, 60, 1e-13,
                             u, s, z)
    if st == _ipmk.INFEASIBLE:
        return INFEASIBLE
    for a in range(k):
        if not math.isfinite(u[a]):
            return UNKNOWN
    # the working set of the last iterate — also when the method stalled short of its
    # tolerance next to a degenerate optimum: the active-set step certifies it or not
    for i in range(m):
        state[i] = FREE
    for r in range(n):
        if z[r] > s[r]:
            state[row_var[r]] = AT_UPPER if row_up[r] else AT_LOWER
    return UNKNOWN


@njit(cache=True)
def solve_one(D, g, A, lo, hi, state, x, lam, tol):
    """One sample: OPTIMAL (x, λ certified), INFEASIBLE (an empty box or a Farkas certificate)
    or UNKNOWN; ``state`` is the working set to start from and, after, the final one."""
    m = D.size
    for i in range(m):
        if lo[i] > hi[i] + tol:                  # (10)–(12) contradict each other on one foot
            return INFEASIBLE
    if _pdas(D, g, A, lo, hi, state, x, lam, tol, 2 * m + 4):
        return OPTIMAL
    st = _ipm(D, g, A, lo, hi, state, x, lam, tol)
    if st == INFEASIBLE:
        return INFEASIBLE
    if _pdas(D, g, A, lo, hi, state, x, lam, tol, 2 * m + 4):
        return OPTIMAL
    return UNKNOWN


@njit(cache=True)
def chain(free, fplus, fixed_fz, w1, w2, c2, slip, lo, hi, eps, sigma, Ax, Ay, balanced, prev0,
          chained, tol, fz_out, prev_out, status):
    """Every sample of a cycle, in order (module docstring).

    Per sample k and leg j (padded over the legs): ``free[k, j]`` leg j is a free contact,
    ``fixed_fz[k, j]`` the imposed normal force of a fixed contact (NaN elsewhere);
    ``fplus``, ``w2``, ``c2``, ``slip``, ``lo``, ``hi`` (±inf: no bound), ``Ax``/``Ay`` the
    x, y rows of A, per free leg; ``w1``, ``eps`` (inf: no (12)), ``sigma``, ``balanced``
    per sample; ``prev0[k, j]`` a stance's own f⁻ (NaN: f⁻ = f⁺), used by the first sample
    of a chain and by every sample when ``chained`` is False.  Out: ``fz_out`` normal forces
    of every contact (NaN unless optimal), ``prev_out`` the f⁻ each sample used, ``status``
    (the first UNKNOWN ends a chain: the rest stays UNKNOWN)."""
    T, L = free.shape
    state = np.zeros(L, dtype=np.int64)
    leg_prev = np.zeros(L)
    lam = np.zeros(3)
    for k in range(T):
        status[k] = UNKNOWN
    for k in range(T):
        legs = np.flatnonzero(free[k])
        m = legs.size
        D, g, A = np.empty(m), np.empty(m), np.empty((3, m))
        lo_k, hi_k, x, st_k = np.empty(m), np.empty(m), np.empty(m), np.empty(m, dtype=np.int64)
        for a in range(m):
            j = legs[a]
            D[a] = w1[k] * w1[k] + w2[k, j] * w2[k, j]
            A[0, a], A[1, a], A[2, a] = 1.0, Ax[k, j], Ay[k, j]
            st_k[a] = state[j]
        if not balanced[k]:
            status[k] = INFEASIBLE
        else:
            own = not chained or k == 0
            for a in range(m):          # f⁻ of this solve: the stance's own, or the chain's
                j = legs[a]
                p = prev0[k, j] if own else leg_prev[j]
                prev_out[k, j] = fplus[k, j] if own and math.isnan(p) else p
            if chained and k == 0:      # the first sample's f⁻: its own answer without (12)
                for a in range(m):
                    j = legs[a]
                    c1 = (fplus[k, j] - prev_out[k, j]) / sigma[k]
                    g[a] = w1[k] * w1[k] * c1 + w2[k, j] * c2[k, j]
                    lo_k[a] = max(-slip[k, j], lo[k, j])
                    hi_k[a] = hi[k, j]
                st0 = solve_one(D, g, A, lo_k, hi_k, st_k, x, lam, tol)
                if st0 == UNKNOWN:
                    return
                for a in range(m):
                    j = legs[a]
                    prev_out[k, j] = fplus[k, j] + sigma[k] * x[a] if st0 == OPTIMAL else 0.0
            for a in range(m):
                j = legs[a]
                c1 = (fplus[k, j] - prev_out[k, j]) / sigma[k]
                g[a] = w1[k] * w1[k] * c1 + w2[k, j] * c2[k, j]
                lo_k[a] = max(-slip[k, j], lo[k, j], -eps[k] - c1)
                hi_k[a] = min(hi[k, j], eps[k] - c1)
            status[k] = solve_one(D, g, A, lo_k, hi_k, st_k, x, lam, tol)
            if status[k] == UNKNOWN:
                return
            if status[k] == OPTIMAL:
                for a in range(m):
                    j = legs[a]
                    fz_out[k, j] = fplus[k, j] + sigma[k] * x[a]
                    state[j] = st_k[a]
                for j in range(L):
                    if not math.isnan(fixed_fz[k, j]):
                        fz_out[k, j] = fixed_fz[k, j]
        # what the next sample reads as f⁻ (solve_cycle's sequential bookkeeping)
        if status[k] == OPTIMAL:
            for j in range(L):
                leg_prev[j] = 0.0 if math.isnan(fz_out[k, j]) else fz_out[k, j]
        else:
            for j in range(L):
                leg_prev[j] = 0.0
                if k > 0 and not math.isnan(fz_out[k - 1, j]):
                    leg_prev[j] = fz_out[k - 1, j]
