r"""Compiled (numba) closed form of ``chen_reduced_qp`` for three free feet, one stance at a time.

The mathematics is that of :mod:`.chen_reduced_qp` (eqs. 6–28), in σ-scaled units:

* k = F̃_a/F̃_z on the axis a of larger |k| (or the one asked for), μ*ᵢ = √(μᵢ² − k²);
* equalities E G = e: the six equilibrium rows and f_aᵢ = k f_zᵢ.  Chen's eq. (11): the
  force row along a is implied, so the other eight rows E₈ have full rank; Gauss–Jordan
  elimination with complete pivoting (eqs. 20–24, as :func:`forcealloc.linalg.row_reduce`)
  gives the line of solutions G = G₀ + x N (N normalised) — the same line as the
  declarative path's, so the same forces;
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
def _one(P, Wt, mu, lo_on, lo_v, hi_on, hi_v, T, trow, tmax, axis, Hf, qv, G, mus,
         E, e, E8, e8, R, G0, BN, rv):
    """One stance; fills G (9,) and mus (3,); returns (status, k, use_y).  The remaining
    arguments are work arrays (allocated once per batch)."""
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
        mus[i] = mu[i] * math.sqrt(max(1.0 - (k / mu[i]) ** 2, 0.0))   # no overflow at huge μ
    if slip:
        return SLIP, k, use_y
    E[:] = 0.0
    e[:] = 0.0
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
    rr = 0
    for r in range(9):
        if r != a:
            E8[rr] = E[r]
            e8[rr] = e[r]
            rr += 1
    # Gauss–Jordan elimination of [E₈ | e₈] with complete pivoting (Chen eqs. 20–24, as
    # forcealloc.linalg.row_reduce): eight pivots, one free variable f; then
    # G0 = basic values with x_f = 0 and N = (−Â column of f; 1 at f), normalised
    scale = 0.0
    for i in range(8):
        R[i, :9] = E8[i]
        R[i, 9] = e8[i]
        for j in range(9):
            scale = max(scale, abs(E8[i, j]))
    ptol = 1e-10 * max(scale, 1.0) * 9
    used = np.zeros(9, dtype=np.bool_)
    piv = np.empty(8, dtype=np.int64)
    for r in range(8):
        best, bi, bj = -1.0, -1, -1
        for i in range(r, 8):
            for j in range(9):
                if not used[j] and abs(R[i, j]) > best:
                    best, bi, bj = abs(R[i, j]), i, j
        if not best > ptol:
            return FALLBACK, k, use_y
        if bi != r:
            for j in range(10):
                R[r, j], R[bi, j] = R[bi, j], R[r, j]
        pv = R[r, bj]
        for j in range(10):
            R[r, j] /= pv
        for i in range(8):
            if i != r:
                f = R[i, bj]
                if f != 0.0:
                    for j in range(10):
                        R[i, j] -= f * R[r, j]
        used[bj] = True
        piv[r] = bj
    free = 0
    for j in range(9):
        if not used[j]:
            free = j
    N = G                                   # the output buffer holds N until G is written
    for i in range(9):
        G0[i] = 0.0
        N[i] = 0.0
    N[free] = 1.0
    for r in range(8):
        G0[piv[r]] = R[r, 9]
        N[piv[r]] = -R[r, free]
    nn = 0.0
    for i in range(9):
        nn += N[i] * N[i]
    nn = math.sqrt(nn)
    for i in range(9):
        N[i] /= nn
    emax = 1.0
    for i in range(9):
        for j in range(9):
            emax = max(emax, abs(E[i, j]))
    tol = 1e-10 * emax * 9
    res = 0.0
    for r in range(9):
        acc = -e[r]
        for p in range(9):
            acc += E[r, p] * G0[p]
        res = max(res, abs(acc))
    emx = 1.0
    for i in range(9):
        emx = max(emx, abs(e[i]))
    if not res <= 1e3 * tol * emx:
        return FALLBACK, k, use_y
    # inequalities (26) along G0 + x N: pairs (BN, r) with BN x ≤ r
    n = 0
    for i in range(3):
        nb, nz = N[3 * i + b], N[3 * i + 2]
        gb, gz = G0[3 * i + b], G0[3 * i + 2]
        s = 1.0 / (1.0 + mus[i])                    # the band rows / (1 + μ*): O(1) for any μ
        BN[n], rv[n] = (nb - mus[i] * nz) * s, -(gb - mus[i] * gz) * s
        BN[n + 1], rv[n + 1] = (-nb - mus[i] * nz) * s, -(-gb - mus[i] * gz) * s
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
    bmx = 1.0
    for j in range(n):
        bmx = max(bmx, abs(BN[j]))
    ctol = 1e-13 * bmx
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
        G[i] = G0[i] + xs * N[i]            # N aliases G: element i is read before it is written
    return OPTIMAL, k, use_y


@njit(cache=True)
def closed_form_all(P, Wt, mu, lo_on, lo_v, hi_on, hi_v, T, trow, tmax, axis, Hf, qv,
                    G, k, use_y, mus, status):
    E, e = np.empty((9, 9)), np.empty(9)
    E8, e8 = np.empty((8, 9)), np.empty(8)
    R, G0 = np.empty((8, 10)), np.empty(9)
    BN, rv = np.empty(12 + 2 * len(trow)), np.empty(12 + 2 * len(trow))
    for s in range(P.shape[0]):
        st, kk, uy = _one(P[s], Wt[s], mu[s], lo_on, lo_v[s], hi_on, hi_v[s], T[s], trow,
                          tmax[s], axis, Hf, qv[s], G[s], mus[s], E, e, E8, e8, R, G0, BN, rv)
        status[s], k[s], use_y[s] = st, kk, uy
