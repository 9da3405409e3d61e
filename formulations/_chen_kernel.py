r"""Compiled (numba) closed form of ``chen_reduced_qp`` for three free feet, one stance at a time.

The mathematics is that of :mod:`.chen_reduced_qp` (eqs. 6–28), in σ-scaled units:

* k = F̃_a/F̃_z on the axis a of larger |k| (or the one asked for), μ*ᵢ = √(μᵢ² − k²);
* equalities E G = e: the six equilibrium rows and f_aᵢ = k f_zᵢ.  Chen's eq. (11): the
  force row along a is implied, so the other eight rows E₈ have full rank; Gauss–Jordan
  elimination with complete pivoting (eqs. 20–24, as :func:`forcealloc.linalg.row_reduce`)
  gives the line of solutions G = G₀ + x N (N normalised) — the same line as the
  declarative path's, so the same forces;
* inequalities (26) along the line give the interval [b1, b2] of eq. (28) — the band rows
  ±f_b − μ* f_z ≤ 0 here, the bound and torque rows from the one constraint builder
  (:mod:`forcealloc.conic.build`, passed in as per-contact row vectors); the minimiser of
  ½GᵀH G + qᵀG on the line, −(Nᵀ(HG₀ + q))/(NᵀHN), clipped to it.

In named steps, one stance at a time: :func:`_ratio` (k, μ*), :func:`_equalities` (E G = e),
:func:`_line` (Gauss–Jordan → G₀, N), :func:`_interval` (eq. 28), :func:`_vertex`.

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
def _ratio(Wt, mu, axis, mus):
    """(status, k, use_y, a): the global ratio k = F̃_a/F̃_z on the axis a (eq. 6/9) and the
    band μ*ᵢ = √(μᵢ² − k²) (eq. 8) into ``mus``; NO_LOAD / SLIP when undefined."""
    if not Wt[2] < -1e-12:
        return NO_LOAD, 0.0, False, 0
    kx, ky = Wt[0] / Wt[2], Wt[1] / Wt[2]
    use_y = abs(ky) >= abs(kx) if axis < 0 else axis == 1
    k = ky if use_y else kx
    slip = False
    for i in range(3):
        if mu[i] <= abs(k):
            slip = True
        mus[i] = mu[i] * math.sqrt(max(1.0 - (k / mu[i]) ** 2, 0.0))   # no overflow at huge μ
    return (SLIP if slip else OPTIMAL), k, use_y, (1 if use_y else 0)


@njit(cache=True)
def _equalities(P, Wt, k, a, E, e, E8, e8):
    """E G = e: equilibrium (6 rows) and f_aᵢ = k f_zᵢ (3 rows); E₈, e₈ without the implied
    force row along a (Chen's eq. 11: eight independent equations)."""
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


@njit(cache=True)
def _line(E, e, E8, e8, R, G0, N):
    """Gauss–Jordan elimination of [E₈ | e₈] with complete pivoting (Chen eqs. 20–24, as
    :func:`forcealloc.linalg.row_reduce`): eight pivots, one free variable; G₀ = the basic
    values with the free one at 0, N = (−Â column of the free one; 1 there), normalised.
    False when E₈ is degenerate or G₀ misses a row of E G = e (then: the declarative path)."""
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
            return False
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
    return res <= 1e3 * tol * emx


@njit(cache=True)
def _interval(G0, N, mus, b, V, rc, h, BN, rv):
    """(lo, hi, empty) of eq. (28): the x with BN x ≤ r along G₀ + x N, for the band rows
    (±f_b − μ* f_z ≤ 0, divided by 1 + μ*: O(1) for any μ) and the builder's rows V (R, 3)
    on contacts rc (R,) with right-hand sides h (R,)."""
    n = 0
    for i in range(3):
        nb, nz = N[3 * i + b], N[3 * i + 2]
        gb, gz = G0[3 * i + b], G0[3 * i + 2]
        s = 1.0 / (1.0 + mus[i])
        BN[n], rv[n] = (nb - mus[i] * nz) * s, -(gb - mus[i] * gz) * s
        BN[n + 1], rv[n + 1] = (-nb - mus[i] * nz) * s, -(-gb - mus[i] * gz) * s
        n += 2
    for r in range(V.shape[0]):
        c = 3 * rc[r]
        BN[n] = V[r, 0] * N[c] + V[r, 1] * N[c + 1] + V[r, 2] * N[c + 2]
        rv[n] = h[r] - (V[r, 0] * G0[c] + V[r, 1] * G0[c + 1] + V[r, 2] * G0[c + 2])
        n += 1
    bmx = 1.0
    for j in range(n):
        bmx = max(bmx, abs(BN[j]))
    ctol = 1e-13 * bmx
    lo, hi = -math.inf, math.inf
    empty = False
    for j in range(n):
        if BN[j] > ctol:
            hi = min(hi, rv[j] / BN[j])
        elif BN[j] < -ctol:
            lo = max(lo, rv[j] / BN[j])
        elif rv[j] < -1e-12:
            empty = True
    if lo > hi and lo - hi <= 1e-12 * max(1.0, abs(lo), abs(hi)):   # INTERVAL_RTOL: one point
        lo = hi = 0.5 * (lo + hi)
    return lo, hi, empty or lo > hi


@njit(cache=True)
def _vertex(Hf, qv, G0, N):
    """(NᵀHN, Nᵀ(HG₀ + q)): the reduced objective a0 x² + a1 x (eq. 27), up to ½."""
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
    return Hr, gr


@njit(cache=True)
def _one(P, Wt, mu, V, rc, h, axis, Hf, qv, G, mus, E, e, E8, e8, R, G0, N, BN, rv):
    """One stance; fills G (9,) and mus (3,); returns (status, k, use_y).  The remaining
    arguments are work arrays (allocated once per batch)."""
    st, k, use_y, a = _ratio(Wt, mu, axis, mus)
    if st != OPTIMAL:
        return st, k, use_y
    _equalities(P, Wt, k, a, E, e, E8, e8)
    if not _line(E, e, E8, e8, R, G0, N):
        return FALLBACK, k, use_y
    lo, hi, empty = _interval(G0, N, mus, 1 - a, V, rc, h, BN, rv)
    Hr, gr = _vertex(Hf, qv, G0, N)
    if not Hr > 2e-14:
        return FALLBACK, k, use_y
    if empty:
        return EMPTY, k, use_y
    xs = min(max(-gr / Hr, lo), hi)
    if not math.isfinite(xs):
        return FALLBACK, k, use_y
    for i in range(9):
        G[i] = G0[i] + xs * N[i]
    return OPTIMAL, k, use_y


@njit(cache=True)
def closed_form_all(P, Wt, mu, V, rc, h, axis, Hf, qv, G, k, use_y, mus, status):
    """:func:`_one` for every stance of the batch (rows V (B, R, 3), rc (R,), h (B, R))."""
    E, e = np.empty((9, 9)), np.empty(9)
    E8, e8 = np.empty((8, 9)), np.empty(8)
    R, G0, N = np.empty((8, 10)), np.empty(9), np.empty(9)
    BN, rv = np.empty(6 + V.shape[1]), np.empty(6 + V.shape[1])
    for s in range(P.shape[0]):
        st, kk, uy = _one(P[s], Wt[s], mu[s], V[s], rc, h[s], axis, Hf, qv[s], G[s], mus[s],
                          E, e, E8, e8, R, G0, N, BN, rv)
        status[s], k[s], use_y[s] = st, kk, uy
