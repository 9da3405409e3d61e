r"""Compiled (numba) closed form of ``chen_reduced_qp`` for three free feet, one stance at a time.

The mathematics is that of :mod:`.chen_reduced_qp` (eqs. 6–28), in σ-scaled units:

* k = F̃_a/F̃_z on the axis a of larger |k| (or the one asked for), μ*ᵢ = √(μᵢ² − k²);
* equalities E G = e: the six equilibrium rows and f_aᵢ = k f_zᵢ.  Chen's eq. (11): the
  force row along a is implied, so the other eight rows E₈ have full rank and the line of
  solutions is G = G₀ + x N with G₀ = E₈ᵀ(E₈E₈ᵀ)⁻¹e₈ and N spanning the null space (the
  largest column of the rank-1 projector I − E₈ᵀ(E₈E₈ᵀ)⁻¹E₈, normalised) — the same line
  as the row reduction's, so the same forces;
* inequalities (26) along the line give the interval [b1, b2] of eq. (28); the minimiser of
  ½GᵀH G + qᵀG on the line, −(Nᵀ(HG₀ + q))/(NᵀHN), clipped to it.

Status codes: 0 optimal, 1 no downward load, 2 μ ≤ |k|, 3 empty interval (the three
infeasible cases of the declarative path), 4 hand the stance to the declarative path
(degenerate feet, inconsistent equalities, a reduced objective that is not strictly convex).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

OPTIMAL, NO_LOAD, SLIP, EMPTY, FALLBACK = 0, 1, 2, 3, 4


@njit(cache=True)
def _one(P, Wt, mu, lo_on, lo_v, hi_on, hi_v, T, trow, tmax, axis, Hf, qv, G, mus):
    """One stance; fills G (9,) and mus (3,); returns (status, k, use_y)."""
    if not Wt[2] < -1e-12:
        return NO_LOAD, 0.0, False
    kx, ky = Wt[0] / Wt[2], Wt[1] / Wt[2]
    use_y = abs(ky) >= abs(kx) if axis < 0 else axis == 1
    k = ky if use_y else kx
    a = 1 if use_y else 0
    b = 1 - a
    slip = False
    for i in range(3):
        if mu[i] <= abs(k):
            slip = True
        mus[i] = math.sqrt(max(mu[i] * mu[i] - k * k, 0.0))
    if slip:
        return SLIP, k, use_y
    E = np.zeros((9, 9))
    e = np.zeros(9)
    for i in range(3):
        x, y, z = P[i, 0], P[i, 1], P[i, 2]
        c = 3 * i
        E[0, c], E[1, c + 1], E[2, c + 2] = 1.0, 1.0, 1.0
        E[3, c + 1], E[3, c + 2] = -z, y
        E[4, c], E[4, c + 2] = z, -x
        E[5, c], E[5, c + 1] = -y, x
        E[6 + i, c + a], E[6 + i, c + 2] = 1.0, -k
    for r in range(6):
        e[r] = -Wt[r]
    E8 = np.empty((8, 9))
    e8 = np.empty(8)
    rr = 0
    for r in range(9):
        if r != a:
            E8[rr] = E[r]
            e8[rr] = e[r]
            rr += 1
    # Cholesky of E₈E₈ᵀ (explicit loops: numba's @ goes through BLAS, ~1 µs per call here)
    L = np.empty((8, 8))
    for i in range(8):
        for j in range(i + 1):
            acc = 0.0
            for p in range(9):
                acc += E8[i, p] * E8[j, p]
            L[i, j] = acc
            L[j, i] = acc
    for j in range(8):
        s = L[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            return FALLBACK, k, use_y
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, 8):
            s = L[i, j]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s / d
    R = np.empty((8, 10))
    R[:, 0] = e8
    R[:, 1:] = E8
    for col in range(10):                   # solve L Lᵀ X = R in place
        for i in range(8):
            s = R[i, col]
            for p in range(i):
                s -= L[i, p] * R[p, col]
            R[i, col] = s / L[i, i]
        for i in range(7, -1, -1):
            s = R[i, col]
            for p in range(i + 1, 8):
                s -= L[p, i] * R[p, col]
            R[i, col] = s / L[i, i]
    G0 = np.zeros(9)
    Proj = np.zeros((9, 9))
    for i in range(9):
        acc = 0.0
        for p in range(8):
            acc += E8[p, i] * R[p, 0]
        G0[i] = acc
        for j in range(9):
            acc = 0.0
            for p in range(8):
                acc += E8[p, i] * R[p, 1 + j]
            Proj[i, j] = (1.0 if i == j else 0.0) - acc
    tr = 0.0
    jbest = 0
    for i in range(9):
        tr += Proj[i, i]
        if Proj[i, i] > Proj[jbest, jbest]:
            jbest = i
    if not abs(tr - 1.0) < 1e-8:
        return FALLBACK, k, use_y
    N = Proj[:, jbest].copy()
    N /= math.sqrt(np.sum(N * N))
    emax = max(np.max(np.abs(E)), 1.0)
    tol = 1e-10 * emax * 9
    res = 0.0
    for r in range(9):
        acc = -e[r]
        for p in range(9):
            acc += E[r, p] * G0[p]
        res = max(res, abs(acc))
    if not res <= 1e3 * tol * max(1.0, np.max(np.abs(e))):
        return FALLBACK, k, use_y
    # inequalities (26) along G0 + x N: pairs (BN, r) with BN x ≤ r
    nrow = 6 + 2 * len(trow) + 6
    BN = np.empty(nrow)
    rv = np.empty(nrow)
    n = 0
    for i in range(3):
        nb, nz = N[3 * i + b], N[3 * i + 2]
        gb, gz = G0[3 * i + b], G0[3 * i + 2]
        BN[n], rv[n] = nb - mus[i] * nz, -(gb - mus[i] * gz)
        BN[n + 1], rv[n + 1] = -nb - mus[i] * nz, -(-gb - mus[i] * gz)
        n += 2
    for i in range(3):
        if lo_on[i]:
            BN[n], rv[n] = -N[3 * i + 2], -lo_v[i] + G0[3 * i + 2]
            n += 1
    for i in range(3):
        if hi_on[i]:
            BN[n], rv[n] = N[3 * i + 2], hi_v[i] - G0[3 * i + 2]
            n += 1
    for t in range(len(trow)):
        c = 3 * trow[t]
        tN = T[t, 0] * N[c] + T[t, 1] * N[c + 1] + T[t, 2] * N[c + 2]
        tG = T[t, 0] * G0[c] + T[t, 1] * G0[c + 1] + T[t, 2] * G0[c + 2]
        BN[n], rv[n] = tN, tmax[t] - tG
        BN[n + 1], rv[n + 1] = -tN, tmax[t] + tG
        n += 2
    ctol = 1e-13 * max(1.0, np.max(np.abs(BN[:n])))
    lo, hi = -math.inf, math.inf
    empty0 = False
    for j in range(n):
        if BN[j] > ctol:
            hi = min(hi, rv[j] / BN[j])
        elif BN[j] < -ctol:
            lo = max(lo, rv[j] / BN[j])
        elif rv[j] < -1e-12:
            empty0 = True
    Hr = 0.0
    gr = 0.0
    for i in range(9):
        hn = 0.0
        hg = qv[i]
        for p in range(9):
            hn += Hf[i, p] * N[p]
            hg += Hf[i, p] * G0[p]
        Hr += N[i] * hn
        gr += N[i] * hg
    if not Hr > 2e-14:
        return FALLBACK, k, use_y
    if lo > hi and lo - hi <= 1e-12 * max(1.0, abs(lo), abs(hi)):   # INTERVAL_RTOL: one point
        lo = hi = 0.5 * (lo + hi)
    if lo > hi or empty0:
        return EMPTY, k, use_y
    xs = min(max(-gr / Hr, lo), hi)
    if not math.isfinite(xs):
        return FALLBACK, k, use_y
    for i in range(9):
        G[i] = G0[i] + xs * N[i]
    return OPTIMAL, k, use_y


@njit(cache=True)
def closed_form_all(P, Wt, mu, lo_on, lo_v, hi_on, hi_v, T, trow, tmax, axis, Hf, qv,
                    G, k, use_y, mus, status):
    for s in range(P.shape[0]):
        st, kk, uy = _one(P[s], Wt[s], mu[s], lo_on, lo_v[s], hi_on, hi_v[s], T[s], trow,
                          tmax[s], axis, Hf, qv[s], G[s], mus[s])
        status[s], k[s], use_y[s] = st, kk, uy
