r"""The structured interior-point method's vector algebra (:mod:`.contact_ipm`), compiled:
products with the constraint rows G (one 3-vector per row, acting on one contact's force) and
the grasp matrix A, and the Nesterov–Todd scaling and Jordan algebra of ℝ₊ × Q³ — every
loop's innermost index a lane (one problem per SIMD lane, ``LANES`` problems per group).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Problems advanced together, one per SIMD lane (every loop's innermost index).  Measured
#: per stance at 4 / 8 feet (QP): 8 lanes 20.6 / 40.1 µs, 16: 19.5 / 38.5, 32: 14.7 / 26.4,
#: 64: 11.6 / 21.4, 128: 13.0 / 24.0 — longer loops amortise their overhead until the
#: group's arrays leave the caches (and a group waits for its slowest lane).
LANES = 64

#: … until every block row's residual is below this, relative to its right-hand side (1e-14
#: took the same IPM iterations on 1000 random LPs at 4 and 16 feet, its extra refinement
#: steps ≈ 15–30 % of the kernel's time).
REFINED = 1e-13

#: Reassociation and contraction only (fused multiply-add, SIMD); IEEE infinities and NaNs
#: keep their meaning (a failed lane's NaNs stay in that lane), and float errors are numpy's
#: (a division by zero is inf, not an exception).
_JIT = {"cache": True, "fastmath": {"reassoc", "contract"}, "error_model": "numpy"}



# --- products with G, A and the cone algebra ---------------------------------------------
@njit(**_JIT)
def _gx(V, contact, e, n_pair, x, m, out):
    """out = G x, x = (g, t) (3m + 1); rows k and n_pair + k (k < n_pair) are ± one row."""
    for k in range(n_pair):
        i = contact[k]
        for l in range(LANES):
            v = V[k, 0, l] * x[3 * i, l] + V[k, 1, l] * x[3 * i + 1, l] + V[k, 2, l] * x[3 * i + 2, l]
            out[k, l] = v
            out[n_pair + k, l] = -v
    for r in range(2 * n_pair, V.shape[0]):
        i, er = contact[r], e[r]
        if i >= 0:
            for l in range(LANES):
                out[r, l] = (er * x[3 * m, l] + V[r, 0, l] * x[3 * i, l]
                             + V[r, 1, l] * x[3 * i + 1, l] + V[r, 2, l] * x[3 * i + 2, l])
        else:
            for l in range(LANES):
                out[r, l] = er * x[3 * m, l]


@njit(**_JIT)
def _gtz(V, contact, e, n_pair, z, m, out):
    """out = Gᵀ z (3m + 1)."""
    out[:] = 0.0
    for k in range(n_pair):
        i = contact[k]
        for l in range(LANES):
            w = z[k, l] - z[n_pair + k, l]
            out[3 * i, l] += V[k, 0, l] * w
            out[3 * i + 1, l] += V[k, 1, l] * w
            out[3 * i + 2, l] += V[k, 2, l] * w
    for r in range(2 * n_pair, V.shape[0]):
        i, er = contact[r], e[r]
        if i >= 0:
            for l in range(LANES):
                out[3 * i, l] += V[r, 0, l] * z[r, l]
                out[3 * i + 1, l] += V[r, 1, l] * z[r, l]
                out[3 * i + 2, l] += V[r, 2, l] * z[r, l]
        if er != 0.0:
            for l in range(LANES):
                out[3 * m, l] += er * z[r, l]


@njit(inline="always", **_JIT)
def _add_wrench(out, l, px, py, pz, fx, fy, fz):
    """out[:, l] += (f, p × f): the wrench of force f at point p."""
    out[0, l] += fx
    out[1, l] += fy
    out[2, l] += fz
    out[3, l] += py * fz - pz * fy
    out[4, l] += pz * fx - px * fz
    out[5, l] += px * fy - py * fx


@njit(**_JIT)
def _ax(pos, x, m, out):
    """out = A g = (Σ gᵢ, Σ pᵢ × gᵢ)."""
    out[:] = 0.0
    for i in range(m):
        for l in range(LANES):
            _add_wrench(out, l, pos[i, 0, l], pos[i, 1, l], pos[i, 2, l],
                        x[3 * i, l], x[3 * i + 1, l], x[3 * i + 2, l])


@njit(**_JIT)
def _aty(pos, y, m, out):
    """out (3m) = Aᵀ y: per contact y_f + y_m × pᵢ."""
    for i in range(m):
        for l in range(LANES):
            px, py, pz = pos[i, 0, l], pos[i, 1, l], pos[i, 2, l]
            out[3 * i, l] = y[0, l] + y[4, l] * pz - y[5, l] * py
            out[3 * i + 1, l] = y[1, l] + y[5, l] * px - y[3, l] * pz
            out[3 * i + 2, l] = y[2, l] + y[3, l] * py - y[4, l] * px


@njit(**_JIT)
def _apply(v, out, n_lin, n_soc, w, wi, w0, w1, eta, inverse):
    """out = W v, or W⁻¹ v (Nesterov–Todd scaling, :mod:`.ipm`)."""
    if inverse:
        for r in range(n_lin):
            for l in range(LANES):
                out[r, l] = v[r, l] * wi[r, l]
    else:
        for r in range(n_lin):
            for l in range(LANES):
                out[r, l] = v[r, l] * w[r, l]
    sg = -1.0 if inverse else 1.0
    for j in range(n_soc):
        o = n_lin + 3 * j
        for l in range(LANES):
            v0, v1, v2 = v[o, l], v[o + 1, l], v[o + 2, l]
            a, b = w1[j, 0, l], w1[j, 1, l]
            dot = a * v1 + b * v2
            f = 1.0 / eta[j, l] if inverse else eta[j, l]
            g = dot / (1.0 + w0[j, l])
            out[o, l] = f * (w0[j, l] * v0 + sg * dot)
            out[o + 1, l] = f * (v1 + sg * v0 * a + a * g)
            out[o + 2, l] = f * (v2 + sg * v0 * b + b * g)


@njit(**_JIT)
def _scaling(s, z, n_lin, n_soc, w, wi, w0, w1, eta, lam, tmp):
    """Nesterov–Todd scaling at (s, z) into (w; w̄₀, w̄₁, η) and λ = W z."""
    for r in range(n_lin):
        for l in range(LANES):
            lr = np.sqrt(s[r, l] * z[r, l])
            lam[r, l] = lr
            w[r, l] = lr / z[r, l]
            wi[r, l] = z[r, l] / lr
    for j in range(n_soc):
        o = n_lin + 3 * j
        for l in range(LANES):
            js = s[o, l] ** 2 - s[o + 1, l] ** 2 - s[o + 2, l] ** 2
            jz = z[o, l] ** 2 - z[o + 1, l] ** 2 - z[o + 2, l] ** 2
            rs_, rz_ = np.sqrt(js), np.sqrt(jz)
            sb0, sb1, sb2 = s[o, l] / rs_, s[o + 1, l] / rs_, s[o + 2, l] / rs_
            zb0, zb1, zb2 = z[o, l] / rz_, z[o + 1, l] / rz_, z[o + 2, l] / rz_
            gamma = np.sqrt(0.5 * (1.0 + sb0 * zb0 + sb1 * zb1 + sb2 * zb2))
            w0[j, l] = (sb0 + zb0) / (2.0 * gamma)
            w1[j, 0, l] = (sb1 - zb1) / (2.0 * gamma)
            w1[j, 1, l] = (sb2 - zb2) / (2.0 * gamma)
            eta[j, l] = np.sqrt(np.sqrt(js / jz))
    if n_soc:
        _apply(z, tmp, n_lin, n_soc, w, wi, w0, w1, eta, False)
        for r in range(n_lin, n_lin + 3 * n_soc):
            for l in range(LANES):
                lam[r, l] = tmp[r, l]


@njit(**_JIT)
def _jprod(x, y, out, n_lin, n_soc):
    """out = x ∘ y (Jordan product)."""
    for r in range(n_lin):
        for l in range(LANES):
            out[r, l] = x[r, l] * y[r, l]
    for j in range(n_soc):
        o = n_lin + 3 * j
        for l in range(LANES):
            out[o, l] = x[o, l] * y[o, l] + x[o + 1, l] * y[o + 1, l] + x[o + 2, l] * y[o + 2, l]
            out[o + 1, l] = x[o, l] * y[o + 1, l] + y[o, l] * x[o + 1, l]
            out[o + 2, l] = x[o, l] * y[o + 2, l] + y[o, l] * x[o + 2, l]


@njit(**_JIT)
def _jdiv(lam, v, out, n_lin, n_soc):
    """out with lam ∘ out = v."""
    for r in range(n_lin):
        for l in range(LANES):
            out[r, l] = v[r, l] / lam[r, l]
    for j in range(n_soc):
        o = n_lin + 3 * j
        for l in range(LANES):
            l0, l1, l2 = lam[o, l], lam[o + 1, l], lam[o + 2, l]
            u0 = (l0 * v[o, l] - l1 * v[o + 1, l] - l2 * v[o + 2, l]) / (l0 * l0 - l1 * l1 - l2 * l2)
            out[o, l] = u0
            out[o + 1, l] = (v[o + 1, l] - u0 * l1) / l0
            out[o + 2, l] = (v[o + 2, l] - u0 * l2) / l0


@njit(**_JIT)
def _max_step(x, d, e, n_lin, n_soc, out):
    """out = min(out, largest α ≥ 0 with x + α d ∈ K and x + α e ∈ K) per lane (x interior;
    inf: unbounded).  On a linear row α ≤ xᵣ/max(−dᵣ, −eᵣ): one division for both."""
    worst = np.zeros(LANES)              # max over the linear rows of max(−dᵣ, −eᵣ)/xᵣ
    for r in range(n_lin):
        for l in range(LANES):
            worst[l] = max(worst[l], -min(d[r, l], e[r, l]) / x[r, l])
    for l in range(LANES):
        if worst[l] > 0.0:
            out[l] = min(out[l], 1.0 / worst[l])
    for j in range(n_soc):
        o = n_lin + 3 * j
        for l in range(LANES):
            x0, x1, x2 = x[o, l], x[o + 1, l], x[o + 2, l]
            c = x0 * x0 - x1 * x1 - x2 * x2
            for dd in (d, e):
                d0, d1, d2 = dd[o, l], dd[o + 1, l], dd[o + 2, l]
                a = d0 * d0 - d1 * d1 - d2 * d2
                b = 2.0 * (x0 * d0 - x1 * d1 - x2 * d2)
                disc = b * b - 4.0 * a * c
                den = -b + np.sqrt(max(disc, 0.0))
                t = 2.0 * c / den if (disc >= 0.0 and den > 0.0 and (a < 0.0 or b < 0.0)) else np.inf
                t2 = -x0 / d0 if d0 < 0.0 else np.inf
                out[l] = min(out[l], t, t2)


@njit(**_JIT)
def _interior(x, n_lin, n_soc, ok):
    """ok &= x is finite and in the interior of K, per lane."""
    for r in range(n_lin):
        for l in range(LANES):
            ok[l] &= x[r, l] > 0.0 and x[r, l] < np.inf
    for j in range(n_soc):
        o = n_lin + 3 * j
        for l in range(LANES):
            x0, x1, x2 = x[o, l], x[o + 1, l], x[o + 2, l]
            ok[l] &= x0 > 0.0 and x0 * x0 - x1 * x1 - x2 * x2 > 0.0 and x0 < np.inf \
                and abs(x1) < np.inf and abs(x2) < np.inf


@njit(**_JIT)
def _shift(x, n_lin, n_soc, t, norm):
    """Shift x into the interior of K where it is not (CVXOPT's start): x₀ += 1 + t with t
    the largest violation, per lane."""
    n = n_lin + 3 * n_soc
    t[:] = -np.inf
    norm[:] = 1.0
    for r in range(n):
        for l in range(LANES):
            norm[l] = max(norm[l], abs(x[r, l]))
    for r in range(n_lin):
        for l in range(LANES):
            t[l] = max(t[l], -x[r, l])
    for j in range(n_soc):
        o = n_lin + 3 * j
        for l in range(LANES):
            t[l] = max(t[l], np.sqrt(x[o + 1, l] ** 2 + x[o + 2, l] ** 2) - x[o, l])
    for l in range(LANES):
        t[l] = 1.0 + t[l] if t[l] >= -1e-8 * norm[l] else 0.0
    for r in range(n_lin):
        for l in range(LANES):
            x[r, l] += t[l]
    for j in range(n_soc):
        for l in range(LANES):
            x[n_lin + 3 * j, l] += t[l]
