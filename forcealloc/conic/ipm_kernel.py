r"""The batched interior-point method of :mod:`.ipm`, compiled (numba) one problem at a time.

Same algorithm, same formulas, same termination and certificates as the numpy loop of
:func:`.ipm.solve_batch` (read its docstring for the mathematics): Mehrotra
predictor–corrector, Nesterov–Todd scaling of the linear rows and Q³ blocks, the Newton
system reduced to M = P + Gᵀ W⁻² G (k × k, Cholesky with Clarabel-style static
regularisation), one refinement step on the combined direction, step 0.99 × the step to the
boundary, and per problem: optimal when the scaled residuals and sᵀz are ≤ ``tol``,
infeasible on a Farkas certificate, unknown otherwise.

In named steps: :func:`_start` (initial point), :func:`_residuals` (and the termination
tests), :func:`_scaling` (Nesterov–Todd), :func:`_normal_matrix` (M = P + Gᵀ W⁻² G,
regularised and factored), :func:`_direction` (the Newton direction, called once for the
predictor and once, refined, for the corrector), then the step.

Why a second implementation: with numpy the batch advances in lock-step and pays ~100
array operations per iteration on (B, rows, k) arrays; compiled, each problem is a few
thousand floating-point operations per iteration in cache.  The numpy loop stays the
reference (the tests run both on the same problems and compare); this kernel is used when
numba is importable (``forcealloc`` depends on it), else the numpy loop runs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

OPTIMAL, INFEASIBLE, UNKNOWN = 0, 1, 2

#: Reassociation and contraction only (SIMD reductions, fused multiply-add); no "nnan" /
#: "ninf" — the step to the boundary is +inf when unbounded and the iterates are checked
#: for finiteness, so IEEE infinities and NaNs must keep their meaning.
_FM = {"reassoc", "contract"}
#: numpy's error model: a division by zero gives ±inf / NaN, which the iteration turns into
#: UNKNOWN (the caller's fallback), never a ZeroDivisionError out of the kernel — e.g. a cone
#: λ whose λ₀² − ‖λ₁‖² rounds to exactly 0 (seen with one compilation of this module and
#: not another: reassociation changes that rounding).
_JIT = {"cache": True, "fastmath": _FM, "error_model": "numpy"}


@njit(**_JIT)
def _apply(v, out, n_lin, n_soc, w, w0, w1, eta, inverse):
    """out = W v (or W⁻¹ v) for one problem (module docstring of ._ipm)."""
    for i in range(n_lin):
        out[i] = v[i] / w[i] if inverse else v[i] * w[i]
    for j in range(n_soc):
        o = n_lin + 3 * j
        v0, v1, v2 = v[o], v[o + 1], v[o + 2]
        a, b = w1[j, 0], w1[j, 1]
        dot = a * v1 + b * v2
        sg = -1.0 if inverse else 1.0
        f = 1.0 / eta[j] if inverse else eta[j]
        g = dot / (1.0 + w0[j])
        out[o] = f * (w0[j] * v0 + sg * dot)
        out[o + 1] = f * (v1 + sg * v0 * a + a * g)
        out[o + 2] = f * (v2 + sg * v0 * b + b * g)


@njit(**_JIT)
def _wi_g(G, x, tmp, out, n_lin, n_soc, w, w0, w1, eta):
    """out = W⁻¹ (G x) (tmp: work vector of the rows)."""
    n, k = G.shape
    for r in range(n):
        acc = 0.0
        for i in range(k):
            acc += G[r, i] * x[i]
        tmp[r] = acc
    _apply(tmp, out, n_lin, n_soc, w, w0, w1, eta, True)


@njit(**_JIT)
def _max_step(x, d, n_lin, n_soc):
    """Largest α ≥ 0 with x + α d ∈ K (inf when unbounded), x interior."""
    best = math.inf
    for i in range(n_lin):
        if d[i] < 0.0:
            a = -x[i] / d[i]
            if a < best:
                best = a
    for j in range(n_soc):
        o = n_lin + 3 * j
        x0, x1, x2 = x[o], x[o + 1], x[o + 2]
        d0, d1, d2 = d[o], d[o + 1], d[o + 2]
        a = d0 * d0 - d1 * d1 - d2 * d2
        b = 2.0 * (x0 * d0 - x1 * d1 - x2 * d2)
        c = x0 * x0 - x1 * x1 - x2 * x2
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            den = -b + math.sqrt(disc)
            if den > 0.0 and (a < 0.0 or b < 0.0):
                t = 2.0 * c / den
                if t < best:
                    best = t
        if d0 < 0.0:
            t = -x0 / d0
            if t < best:
                best = t
    return best


@njit(**_JIT)
def _jprod(x, y, out, n_lin, n_soc):
    for i in range(n_lin):
        out[i] = x[i] * y[i]
    for j in range(n_soc):
        o = n_lin + 3 * j
        out[o] = x[o] * y[o] + x[o + 1] * y[o + 1] + x[o + 2] * y[o + 2]
        out[o + 1] = x[o] * y[o + 1] + y[o] * x[o + 1]
        out[o + 2] = x[o] * y[o + 2] + y[o] * x[o + 2]


@njit(**_JIT)
def _jdiv(lam, v, out, n_lin, n_soc):
    """out with lam ∘ out = v."""
    for i in range(n_lin):
        out[i] = v[i] / lam[i]
    for j in range(n_soc):
        o = n_lin + 3 * j
        l0, l1, l2 = lam[o], lam[o + 1], lam[o + 2]
        det = l0 * l0 - l1 * l1 - l2 * l2
        u0 = (l0 * v[o] - l1 * v[o + 1] - l2 * v[o + 2]) / det
        out[o] = u0
        out[o + 1] = (v[o + 1] - u0 * l1) / l0
        out[o + 2] = (v[o + 2] - u0 * l2) / l0


@njit(**_JIT)
def _interior(x, n_lin, n_soc):
    for i in range(n_lin):
        if not (x[i] > 0.0) or not math.isfinite(x[i]):
            return False
    for j in range(n_soc):
        o = n_lin + 3 * j
        if not (x[o] > 0.0) or not (x[o] * x[o] - x[o + 1] * x[o + 1] - x[o + 2] * x[o + 2] > 0.0):
            return False
        if not (math.isfinite(x[o]) and math.isfinite(x[o + 1]) and math.isfinite(x[o + 2])):
            return False
    return True


@njit(**_JIT)
def _shift(x, n_lin, n_soc):
    t = -math.inf
    norm = 1.0
    for i in range(n_lin + 3 * n_soc):
        if abs(x[i]) > norm:
            norm = abs(x[i])
    for i in range(n_lin):
        if -x[i] > t:
            t = -x[i]
    for j in range(n_soc):
        o = n_lin + 3 * j
        v = math.sqrt(x[o + 1] ** 2 + x[o + 2] ** 2) - x[o]
        if v > t:
            t = v
    if t >= -1e-8 * norm:
        for i in range(n_lin):
            x[i] += 1.0 + t
        for j in range(n_soc):
            x[n_lin + 3 * j] += 1.0 + t


@njit(**_JIT)
def _chol(M, k):
    """In-place lower Cholesky factor; False when M is not (numerically) positive definite."""
    for j in range(k):
        s = M[j, j]
        for p in range(j):
            s -= M[j, p] * M[j, p]
        if not (s > 0.0):
            return False
        d = math.sqrt(s)
        M[j, j] = d
        for i in range(j + 1, k):
            s = M[i, j]
            for p in range(j):
                s -= M[i, p] * M[j, p]
            M[i, j] = s / d
    return True


@njit(**_JIT)
def _chol_solve(L, b, x, k):
    for i in range(k):
        s = b[i]
        for p in range(i):
            s -= L[i, p] * x[p]
        x[i] = s / L[i, i]
    for i in range(k - 1, -1, -1):
        s = x[i]
        for p in range(i + 1, k):
            s -= L[p, i] * x[p]
        x[i] = s / L[i, i]


@njit(**_JIT)
def _start(P, c, G, h, n_lin, n_soc, M, rhs, u, s, z):
    """Starting point (CVXOPT): min ½uᵀPu + cᵀu + ½‖Gu − h‖², s = h − Gu, z = −s, both shifted
    into the cone; False when that fails (the problem is then UNKNOWN)."""
    n, k = G.shape
    for i in range(k):
        for j in range(k):
            acc = P[i, j]
            for r in range(n):
                acc += G[r, i] * G[r, j]
            M[i, j] = acc
        acc = -c[i]
        for r in range(n):
            acc += G[r, i] * h[r]
        rhs[i] = acc
    if not _chol(M, k):
        return False
    _chol_solve(M, rhs, u, k)
    for r in range(n):
        acc = h[r]
        for i in range(k):
            acc -= G[r, i] * u[i]
        s[r] = acc
        z[r] = -acc
    _shift(s, n_lin, n_soc)
    _shift(z, n_lin, n_soc)
    return _interior(s, n_lin, n_soc) and _interior(z, n_lin, n_soc)


@njit(**_JIT)
def _residuals(P, c, G, Gt, h, u, s, z, rx, rz, Gtz):
    """rx = Pu + c + Gᵀz, rz = Gu + s − h, Gtz = Gᵀz; returns (‖rz‖∞, ‖rx‖∞, sᵀz, hᵀz, ‖Gᵀz‖∞)."""
    n, k = G.shape
    for i in range(k):
        acc = c[i]
        g = 0.0
        for r in range(n):
            g += Gt[i, r] * z[r]
        for j in range(k):
            acc += P[i, j] * u[j]
        Gtz[i] = g
        rx[i] = acc + g
    gap = 0.0
    hz = 0.0
    pres = 0.0
    for r in range(n):
        acc = s[r] - h[r]
        for i in range(k):
            acc += G[r, i] * u[i]
        rz[r] = acc
        pres = max(pres, abs(acc))
        gap += s[r] * z[r]
        hz += h[r] * z[r]
    dres = 0.0
    gtz = 0.0
    for i in range(k):
        dres = max(dres, abs(rx[i]))
        gtz = max(gtz, abs(Gtz[i]))
    return pres, dres, gap, hz, gtz


@njit(**_JIT)
def _scaling(s, z, n_lin, n_soc, w, w0, w1, eta, lam, tmp):
    """Nesterov–Todd scaling at (s, z) into (w; w̄₀, w̄₁, η) and λ = W z."""
    for i in range(n_lin):
        w[i] = math.sqrt(s[i] / z[i])
        lam[i] = math.sqrt(s[i] * z[i])
    for j in range(n_soc):
        o = n_lin + 3 * j
        js = s[o] ** 2 - s[o + 1] ** 2 - s[o + 2] ** 2
        jz = z[o] ** 2 - z[o + 1] ** 2 - z[o + 2] ** 2
        rs_ = math.sqrt(js)
        rz_ = math.sqrt(jz)
        sb0, sb1, sb2 = s[o] / rs_, s[o + 1] / rs_, s[o + 2] / rs_
        zb0, zb1, zb2 = z[o] / rz_, z[o + 1] / rz_, z[o + 2] / rz_
        gamma = math.sqrt(0.5 * (1.0 + sb0 * zb0 + sb1 * zb1 + sb2 * zb2))
        w0[j] = (sb0 + zb0) / (2.0 * gamma)
        w1[j, 0] = (sb1 - zb1) / (2.0 * gamma)
        w1[j, 1] = (sb2 - zb2) / (2.0 * gamma)
        eta[j] = (js / jz) ** 0.25
    _apply(z, tmp, n_lin, n_soc, w, w0, w1, eta, False)
    for j in range(n_soc):
        o = n_lin + 3 * j
        lam[o], lam[o + 1], lam[o + 2] = tmp[o], tmp[o + 1], tmp[o + 2]


@njit(**_JIT)
def _normal_matrix(P, G, n_lin, n_soc, w, w0, w1, eta, reg, M):
    """M = P + Gᵀ W⁻² G (+ static regularisation), factored in place (lower Cholesky);
    False when it is not positive definite."""
    k = G.shape[1]
    for i in range(k):
        for j in range(i + 1):
            M[i, j] = P[i, j]
    for r in range(n_lin):
        f = 1.0 / (w[r] * w[r])
        for i in range(k):
            gi = G[r, i] * f
            for j in range(i + 1):
                M[i, j] += gi * G[r, j]
    for jb in range(n_soc):
        o = n_lin + 3 * jb
        ie2 = 1.0 / (eta[jb] * eta[jb])
        for i in range(k):
            ai = G[o, i] * w0[jb] - G[o + 1, i] * w1[jb, 0] - G[o + 2, i] * w1[jb, 1]
            for j in range(i + 1):
                aj = G[o, j] * w0[jb] - G[o + 1, j] * w1[jb, 0] - G[o + 2, j] * w1[jb, 1]
                jg = G[o, i] * G[o, j] - G[o + 1, i] * G[o + 1, j] - G[o + 2, i] * G[o + 2, j]
                M[i, j] += ie2 * (2.0 * ai * aj - jg)
    dmax = 1.0
    for i in range(k):
        dmax = max(dmax, M[i, i])
    for i in range(k):
        M[i, i] += reg * dmax
        for j in range(i):
            M[j, i] = M[i, j]
    return _chol(M, k)


@njit(**_JIT)
def _minus_gtv(Gt, v, rhs):
    """rhs −= Gᵀ v (Gt = Gᵀ, k × n), each entry accumulated in row order."""
    k, n = Gt.shape
    for i in range(k):
        acc = rhs[i]
        for r in range(n):
            acc -= Gt[i, r] * v[r]
        rhs[i] = acc


@njit(**_JIT)
def _direction(M, P, G, Gt, rx, t, wbz, n_lin, n_soc, w, w0, w1, eta, refine,
               rhs, du, ds, dz, cu, tmp, tmp2):
    """The Newton direction for the complementarity right-hand side λ∘t (scaled):
    du = M⁻¹(−rx − Gᵀ W⁻¹(t − W⁻¹b_z)), dz̃ = W⁻¹ G du + t − W⁻¹b_z, ds̃ = t − dz̃; with
    ``refine`` one step of iterative refinement of the first block (M is the regularised
    factor, so this also corrects the regularisation)."""
    n, k = G.shape
    for r in range(n):
        tmp[r] = t[r] - wbz[r]
    _apply(tmp, tmp2, n_lin, n_soc, w, w0, w1, eta, True)
    for i in range(k):
        rhs[i] = -rx[i]
    _minus_gtv(Gt, tmp2, rhs)
    _chol_solve(M, rhs, du, k)
    _wi_g(G, du, tmp, tmp2, n_lin, n_soc, w, w0, w1, eta)       # tmp2 = W⁻¹ G du
    for r in range(n):
        dz[r] = tmp2[r] + t[r] - wbz[r]
        ds[r] = t[r] - dz[r]
    if refine:
        # r1 = −rx − P du − Gᵀ W⁻¹ dz̃ (the other blocks hold exactly)
        _apply(dz, tmp2, n_lin, n_soc, w, w0, w1, eta, True)
        for i in range(k):
            acc = -rx[i]
            for j in range(k):
                acc -= P[i, j] * du[j]
            rhs[i] = acc
        _minus_gtv(Gt, tmp2, rhs)
        _chol_solve(M, rhs, cu, k)
        _wi_g(G, cu, tmp, tmp2, n_lin, n_soc, w, w0, w1, eta)    # tmp2 = W⁻¹ G cu
        for i in range(k):
            du[i] += cu[i]
        for r in range(n):
            ds[r] -= tmp2[r]
            dz[r] += tmp2[r]


@njit(**_JIT)
def _solve_one(P, c, G, Gt, h, n_lin, n_soc, tol, tol_inf, max_iter, reg, u, s, z):
    """One problem: returns (status, iterations); u, s, z hold the last iterate."""
    n, k = G.shape
    nu = n_lin + n_soc
    M = np.empty((k, k))
    rhs = np.empty(k)
    if not _start(P, c, G, h, n_lin, n_soc, M, rhs, u, s, z):
        return UNKNOWN, 0
    hn = 1.0
    for r in range(n):
        hn = max(hn, 1.0 + abs(h[r]))
    cn = 1.0
    for i in range(k):
        cn = max(cn, 1.0 + abs(c[i]))
    rx, rz, Gtz = np.empty(k), np.empty(n), np.empty(k)
    w, w0 = np.empty(max(n_lin, 1)), np.empty(max(n_soc, 1))
    w1, eta = np.empty((max(n_soc, 1), 2)), np.empty(max(n_soc, 1))
    lam, wbz, tmp, tmp2, t, rs = (np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                                  np.empty(n), np.empty(n))
    du, du_a, cu = np.empty(k), np.empty(k), np.empty(k)
    ds_a, dz_a, ds_t, dz_t = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    e = np.zeros(n)
    for i in range(n_lin):
        e[i] = 1.0
    for j in range(n_soc):
        e[n_lin + 3 * j] = 1.0
    for it in range(max_iter):
        pres, dres, gap, hz, gtz = _residuals(P, c, G, Gt, h, u, s, z, rx, rz, Gtz)
        if pres / hn <= tol and dres / cn <= tol and gap <= tol:
            return OPTIMAL, it
        if hz < 0.0 and gtz <= tol_inf * -hz:
            return INFEASIBLE, it
        gap_mean = gap / nu
        _scaling(s, z, n_lin, n_soc, w, w0, w1, eta, lam, tmp)
        if not _normal_matrix(P, G, n_lin, n_soc, w, w0, w1, eta, reg, M):
            return UNKNOWN, it
        for r in range(n):
            tmp[r] = -rz[r]
        _apply(tmp, wbz, n_lin, n_soc, w, w0, w1, eta, True)        # W⁻¹ b_z, b_z = −r_z
        # predictor (affine): t = λ ⧵ (−λ∘λ) = −λ
        for r in range(n):
            t[r] = -lam[r]
        _direction(M, P, G, Gt, rx, t, wbz, n_lin, n_soc, w, w0, w1, eta, False,
                   rhs, du_a, ds_a, dz_a, cu, tmp, tmp2)
        a_aff = min(1.0, _max_step(lam, ds_a, n_lin, n_soc), _max_step(lam, dz_a, n_lin, n_soc))
        centering = max(0.0, min(1.0, 1.0 - a_aff)) ** 3
        # corrector: r_s = −λ∘λ − Δs̃_aff∘Δz̃_aff + σ μ e
        _jprod(lam, lam, tmp, n_lin, n_soc)
        _jprod(ds_a, dz_a, tmp2, n_lin, n_soc)
        for r in range(n):
            rs[r] = -tmp[r] - tmp2[r] + centering * gap_mean * e[r]
        _jdiv(lam, rs, t, n_lin, n_soc)
        _direction(M, P, G, Gt, rx, t, wbz, n_lin, n_soc, w, w0, w1, eta, True,
                   rhs, du, ds_t, dz_t, cu, tmp, tmp2)
        amax = min(_max_step(lam, ds_t, n_lin, n_soc), _max_step(lam, dz_t, n_lin, n_soc))
        alpha = min(1.0, 0.99 * amax) if math.isfinite(amax) else 1.0
        _apply(ds_t, tmp, n_lin, n_soc, w, w0, w1, eta, False)
        _apply(dz_t, tmp2, n_lin, n_soc, w, w0, w1, eta, True)
        for r in range(n):
            s[r] += alpha * tmp[r]
            z[r] += alpha * tmp2[r]
        for i in range(k):
            u[i] += alpha * du[i]
            if not math.isfinite(u[i]):
                return UNKNOWN, it + 1
        if not (_interior(s, n_lin, n_soc) and _interior(z, n_lin, n_soc)):
            return UNKNOWN, it + 1
    return UNKNOWN, max_iter


@njit(**_JIT)
def solve_all(P, c, G, h, n_lin, n_soc, tol, tol_inf, max_iter, reg, U, S, Z, status, iters):
    """Run :func:`_solve_one` on every problem of the batch (outputs in U, S, Z, status, iters)."""
    for b in range(G.shape[0]):
        st, it = _solve_one(P[b], c[b], G[b], np.ascontiguousarray(G[b].T), h[b], n_lin, n_soc, tol,
                            tol_inf, max_iter, reg, U[b], S[b], Z[b])
        status[b] = st
        iters[b] = it
