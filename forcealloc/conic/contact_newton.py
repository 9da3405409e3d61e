r"""The structured interior-point method's Newton system (:mod:`.contact_ipm`), compiled: per
contact the 3 × 3 block Dᵢ = Pᵢ + Σ_r (rows of contact i, scaled), its inverse, and the 6 × 6
Schur complement M = Σᵢ Aᵢ Dᵢ⁻¹ Aᵢᵀ (Cholesky), the KKT solve with iterative refinement,
and the residuals and search direction of one Mehrotra step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .contact_algebra import LANES, REFINED, _JIT, _add_wrench, _apply, _aty, _ax, _gtz, _gx

# --- the structured Newton system ---------------------------------------------------------
@njit(**_JIT)
def _chol6(M, ok):
    """In-place lower Cholesky factor of 6 × 6 matrices; ok &= positive definite (lanes
    innermost, so every loop is a SIMD loop)."""
    for j in range(6):
        for p in range(j):
            for l in range(LANES):
                M[j, j, l] -= M[j, p, l] * M[j, p, l]
        for l in range(LANES):
            d = M[j, j, l]
            ok[l] &= d > 0.0
            M[j, j, l] = np.sqrt(d if d > 0.0 else 1.0)
        for i in range(j + 1, 6):
            for p in range(j):
                for l in range(LANES):
                    M[i, j, l] -= M[i, p, l] * M[j, p, l]
            for l in range(LANES):
                M[i, j, l] /= M[j, j, l]


@njit(**_JIT)
def _chol6_solve(L, b, x):
    """x = (L Lᵀ)⁻¹ b."""
    for i in range(6):
        for l in range(LANES):
            x[i, l] = b[i, l]
        for p in range(i):
            for l in range(LANES):
                x[i, l] -= L[i, p, l] * x[p, l]
        for l in range(LANES):
            x[i, l] /= L[i, i, l]
    for i in range(5, -1, -1):
        for p in range(i + 1, 6):
            for l in range(LANES):
                x[i, l] -= L[p, i, l] * x[p, l]
        for l in range(LANES):
            x[i, l] /= L[i, i, l]


@njit(inline="always", **_JIT)
def _rank1(D, i, V, r, f, l):
    """Dᵢ += f VᵣVᵣᵀ (lower triangle) in lane l."""
    v0, v1, v2 = V[r, 0, l] * f, V[r, 1, l] * f, V[r, 2, l] * f
    D[i, 0, 0, l] += v0 * V[r, 0, l]
    D[i, 1, 0, l] += v1 * V[r, 0, l]
    D[i, 1, 1, l] += v1 * V[r, 1, l]
    D[i, 2, 0, l] += v2 * V[r, 0, l]
    D[i, 2, 1, l] += v2 * V[r, 1, l]
    D[i, 2, 2, l] += v2 * V[r, 2, l]


@njit(**_JIT)
def _factor(P, V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, reg, pos, margin, D, Dinv, cc,
            delta, M6, av, den, cu, ok):
    """The blocks Dᵢ = Pᵢ + Σ_r VᵣVᵣᵀ/wᵣ² + Σ_j Vⱼᵀ Wⱼ⁻² Vⱼ, regularised by δᵢ and inverted
    through their Cholesky factors; the t-coupling cᵢ; M₆ = Σ Aᵢ Dᵢ⁻¹ Aᵢᵀ; with the margin
    a = A D⁻¹ c, den = β (residual form) and M₆ + a aᵀ/β in place of M₆; its Cholesky factor
    (module docstring).  ok &= every factor exists."""
    _blocks(P, V, contact, e, n_pair, n_lin, n_soc, wi, w0, w1, eta, D, cc)
    M6[:] = 0.0
    av[:] = 0.0
    den[:] = 0.0                              # β accumulates here
    for i in range(D.shape[0]):
        for l in range(LANES):
            x00, x01, x02, x11, x12, x22, dl = _invert_block(D, Dinv, i, l, reg, ok)
            delta[i, l] = dl
            px, py, pz = pos[i, 0, l], pos[i, 1, l], pos[i, 2, l]
            _add_block_m6(M6, l, px, py, pz, x00, x01, x02, x11, x12, x22)
            if margin:
                c0, c1, c2 = cc[i, 0, l], cc[i, 1, l], cc[i, 2, l]
                u0 = x00 * c0 + x01 * c1 + x02 * c2
                u1 = x01 * c0 + x11 * c1 + x12 * c2
                u2 = x02 * c0 + x12 * c1 + x22 * c2
                _add_wrench(av, l, px, py, pz, u0, u1, u2)
                cu[i, 0, l], cu[i, 1, l], cu[i, 2, l] = u0, u1, u2
                # β's share of the regularisation and of Pᵢ (see _beta_rows)
                pu0 = P[i, 0, 0, l] * u0 + P[i, 0, 1, l] * u1 + P[i, 0, 2, l] * u2
                pu1 = P[i, 1, 0, l] * u0 + P[i, 1, 1, l] * u1 + P[i, 1, 2, l] * u2
                pu2 = P[i, 2, 0, l] * u0 + P[i, 2, 1, l] * u1 + P[i, 2, 2, l] * u2
                den[l] += u0 * pu0 + u1 * pu1 + u2 * pu2 + dl * (u0 * u0 + u1 * u1 + u2 * u2)
    if margin:
        _beta_rows(V, contact, e, n_pair, n_lin, wi, cu, den)
        # t first (the 7 × 7 system in (Δy, Δt) is quasi-definite): S = M₆ + a aᵀ/β is the
        # operator of Δy with t eliminated, well conditioned where M₆ alone is not
        for l in range(LANES):
            ok[l] &= den[l] > 0.0
            rb = 1.0 / den[l]
            for p in range(6):
                for k in range(p + 1):
                    M6[p, k, l] += av[p, l] * av[k, l] * rb
    for l in range(LANES):
        dm = max(1.0, M6[0, 0, l], M6[1, 1, l], M6[2, 2, l], M6[3, 3, l], M6[4, 4, l],
                 M6[5, 5, l])
        for k in range(6):
            M6[k, k, l] += 1e-14 * dm
    _chol6(M6, ok)


@njit(**_JIT)
def _blocks(P, V, contact, e, n_pair, n_lin, n_soc, wi, w0, w1, eta, D, cc):
    """Dᵢ = Pᵢ + Σ_r VᵣVᵣᵀ/wᵣ² + Σ_j Vⱼᵀ Wⱼ⁻² Vⱼ (lower triangle) and the t-coupling cᵢ."""
    m = D.shape[0]
    for i in range(m):
        for a in range(3):
            for b in range(3):
                for l in range(LANES):
                    D[i, a, b, l] = P[i, a, b, l]
    cc[:] = 0.0
    for k in range(n_pair):                   # ± pairs: one rank-one term, both weights
        i = contact[k]
        for l in range(LANES):
            _rank1(D, i, V, k, wi[k, l] * wi[k, l] + wi[n_pair + k, l] * wi[n_pair + k, l], l)
    for r in range(2 * n_pair, n_lin):
        i, er = contact[r], e[r]
        if i >= 0:
            for l in range(LANES):
                _rank1(D, i, V, r, wi[r, l] * wi[r, l], l)
            if er != 0.0:                     # rows with the margin t only
                for l in range(LANES):
                    f = er * wi[r, l] * wi[r, l]
                    cc[i, 0, l] += f * V[r, 0, l]
                    cc[i, 1, l] += f * V[r, 1, l]
                    cc[i, 2, l] += f * V[r, 2, l]
    for j in range(n_soc):
        o = n_lin + 3 * j
        i = contact[o]
        for l in range(LANES):
            ie2 = 1.0 / (eta[j, l] * eta[j, l])
            ww0, wa, wb = w0[j, l], w1[j, 0, l], w1[j, 1, l]
            for a in range(3):
                aa = V[o, a, l] * ww0 - V[o + 1, a, l] * wa - V[o + 2, a, l] * wb
                for b in range(a + 1):
                    ab = V[o, b, l] * ww0 - V[o + 1, b, l] * wa - V[o + 2, b, l] * wb
                    jg = (V[o, a, l] * V[o, b, l] - V[o + 1, a, l] * V[o + 1, b, l]
                          - V[o + 2, a, l] * V[o + 2, b, l])
                    D[i, a, b, l] += ie2 * (2.0 * aa * ab - jg)


@njit(**_JIT)
def _invert_block(D, Dinv, i, l, reg, ok):
    """Dᵢ + δᵢI (δᵢ = reg · max(1, diag)) written back symmetric and inverted as
    Dᵢ⁻¹ = Lᵢ⁻ᵀLᵢ⁻¹ from its Cholesky factor — backward stable where the adjugate loses every
    digit (LP end game: cond Dᵢ ≈ 1e10, cofactors cancel); returns the inverse's six entries
    and δᵢ; ok[l] &= the factor exists."""
    a00 = D[i, 0, 0, l]
    a11 = D[i, 1, 1, l]
    a22 = D[i, 2, 2, l]
    dl = reg * max(1.0, a00, a11, a22)
    a00 += dl
    a11 += dl
    a22 += dl
    a10, a20, a21 = D[i, 1, 0, l], D[i, 2, 0, l], D[i, 2, 1, l]
    D[i, 0, 0, l], D[i, 1, 1, l], D[i, 2, 2, l] = a00, a11, a22
    D[i, 0, 1, l], D[i, 0, 2, l], D[i, 1, 2, l] = a10, a20, a21
    d1 = a11 - a10 * a10 / a00
    ok[l] &= a00 > 0.0 and d1 > 0.0
    l00 = np.sqrt(a00)
    r0 = 1.0 / l00
    l10, l20 = a10 * r0, a20 * r0
    l11 = np.sqrt(d1)
    r1 = 1.0 / l11
    l21 = (a21 - l20 * l10) * r1
    d2 = a22 - l20 * l20 - l21 * l21
    ok[l] &= d2 > 0.0
    r2 = 1.0 / np.sqrt(d2)
    i10 = -l10 * r0 * r1
    i21 = -l21 * r1 * r2
    i20 = (l10 * l21 - l11 * l20) * r0 * r1 * r2
    x00 = r0 * r0 + i10 * i10 + i20 * i20
    x01 = i10 * r1 + i20 * i21
    x02 = i20 * r2
    x11 = r1 * r1 + i21 * i21
    x12 = i21 * r2
    x22 = r2 * r2
    Dinv[i, 0, 0, l], Dinv[i, 0, 1, l], Dinv[i, 0, 2, l] = x00, x01, x02
    Dinv[i, 1, 0, l], Dinv[i, 1, 1, l], Dinv[i, 1, 2, l] = x01, x11, x12
    Dinv[i, 2, 0, l], Dinv[i, 2, 1, l], Dinv[i, 2, 2, l] = x02, x12, x22
    return x00, x01, x02, x11, x12, x22, dl


@njit(**_JIT)
def _add_block_m6(M6, l, px, py, pz, x00, x01, x02, x11, x12, x22):
    """M₆ += Aᵢ X Aᵢᵀ (lower triangle) for the block inverse X at pᵢ: with Y = [p]ₓ X (rows),
    [X, Yᵀ; Y, Y [p]ₓᵀ]."""
    y00 = -pz * x01 + py * x02
    y01 = -pz * x11 + py * x12
    y02 = -pz * x12 + py * x22
    y10 = pz * x00 - px * x02
    y11 = pz * x01 - px * x12
    y12 = pz * x02 - px * x22
    y20 = -py * x00 + px * x01
    y21 = -py * x01 + px * x11
    y22 = -py * x02 + px * x12
    M6[0, 0, l] += x00
    M6[1, 0, l] += x01
    M6[1, 1, l] += x11
    M6[2, 0, l] += x02
    M6[2, 1, l] += x12
    M6[2, 2, l] += x22
    M6[3, 0, l] += y00
    M6[3, 1, l] += y01
    M6[3, 2, l] += y02
    M6[4, 0, l] += y10
    M6[4, 1, l] += y11
    M6[4, 2, l] += y12
    M6[5, 0, l] += y20
    M6[5, 1, l] += y21
    M6[5, 2, l] += y22
    M6[3, 3, l] += -pz * y01 + py * y02
    M6[4, 3, l] += -pz * y11 + py * y12
    M6[4, 4, l] += pz * y10 - px * y12
    M6[5, 3, l] += -pz * y21 + py * y22
    M6[5, 4, l] += pz * y20 - px * y22
    M6[5, 5, l] += -py * y20 + px * y21


@njit(**_JIT)
def _beta_rows(V, contact, e, n_pair, n_lin, wi, cu, den):
    """The rows' share of β = D_tt − cᵀD⁻¹c in its residual form Σ_r ωᵣ(eᵣ − Vᵣ·uᵢ₍ᵣ₎)² +
    Σᵢ uᵢᵀ(Pᵢ + δᵢI)uᵢ, uᵢ = Dᵢ⁻¹cᵢ (the same number, as Dᵢuᵢ = cᵢ): a sum of squares, where
    the difference loses every digit once active rows weigh 1e20 × the inactive ones (LP end
    game); the blocks' share is added by :func:`_factor`."""
    for k in range(n_pair):                   # ± pairs (no t): one residual, both weights
        i = contact[k]
        for l in range(LANES):
            res = V[k, 0, l] * cu[i, 0, l] + V[k, 1, l] * cu[i, 1, l] + V[k, 2, l] * cu[i, 2, l]
            den[l] += res * res * (wi[k, l] * wi[k, l] + wi[n_pair + k, l] * wi[n_pair + k, l])
    for r in range(2 * n_pair, n_lin):
        i, er = contact[r], e[r]
        if i >= 0:
            for l in range(LANES):
                res = er - (V[r, 0, l] * cu[i, 0, l] + V[r, 1, l] * cu[i, 1, l]
                            + V[r, 2, l] * cu[i, 2, l])
                den[l] += res * res * (wi[r, l] * wi[r, l])
        else:
            for l in range(LANES):
                den[l] += er * er * (wi[r, l] * wi[r, l])


@njit(**_JIT)
def _kkt(pos, Dinv, cc, M6, av, den, margin, rg, ry, dx, dy, u, rho, w6, tmp):
    """Solve the Newton system (module docstring) for r_g, r_t = rg[3m], r_y with the factors
    of :func:`_factor`: dx = (Δg, Δt), dy = Δy."""
    m = pos.shape[0]
    for i in range(m):
        for l in range(LANES):
            r0, r1, r2 = rg[3 * i, l], rg[3 * i + 1, l], rg[3 * i + 2, l]
            for a in range(3):
                u[3 * i + a, l] = Dinv[i, a, 0, l] * r0 + Dinv[i, a, 1, l] * r1 + Dinv[i, a, 2, l] * r2
    _ax(pos, u, m, rho)
    for k in range(6):
        for l in range(LANES):
            rho[k, l] -= ry[k, l]
    if margin:
        # ρ_t = r_t − cᵀD⁻¹r_g;  S Δy = ρ_y − a ρ_t/β;  Δt = (ρ_t + aᵀΔy)/β
        for l in range(LANES):
            acc = rg[3 * m, l]
            for i in range(m):
                acc -= (cc[i, 0, l] * u[3 * i, l] + cc[i, 1, l] * u[3 * i + 1, l]
                        + cc[i, 2, l] * u[3 * i + 2, l])
            w6[0, l] = acc
            f = acc / den[l]
            for k in range(6):
                rho[k, l] -= av[k, l] * f
        _chol6_solve(M6, rho, dy)
        for l in range(LANES):
            acc = w6[0, l]
            for k in range(6):
                acc += av[k, l] * dy[k, l]
            dx[3 * m, l] = acc / den[l]
    else:
        _chol6_solve(M6, rho, dy)
        for l in range(LANES):
            dx[3 * m, l] = 0.0
    _aty(pos, dy, m, tmp)
    for i in range(m):
        for l in range(LANES):
            dt = dx[3 * m, l]
            v0 = rg[3 * i, l] - cc[i, 0, l] * dt - tmp[3 * i, l]
            v1 = rg[3 * i + 1, l] - cc[i, 1, l] * dt - tmp[3 * i + 1, l]
            v2 = rg[3 * i + 2, l] - cc[i, 2, l] * dt - tmp[3 * i + 2, l]
            for a in range(3):
                dx[3 * i + a, l] = Dinv[i, a, 0, l] * v0 + Dinv[i, a, 1, l] * v1 + Dinv[i, a, 2, l] * v2


@njit(**_JIT)
def _residuals(P, q, pos, b, V, h, contact, e, n_pair, c_t, t_sign, x, y, s, z, rx, req, rz, gz, tmp,
               nrm):
    """rx = P g + q + Gᵀz + Aᵀy (t: c_t + eᵀz), req = A g − b, rz = G x + s − h; nrm[:, l] =
    (‖req‖∞, ‖rz‖∞, ‖rx‖∞, sᵀz, bᵀy + hᵀz, ‖Gᵀz + Aᵀy‖∞).  With ``t_sign`` (a row −t ≤ 0)
    a positive t-entry of Gᵀz + Aᵀy does not count: raising that row's multiplier cancels it
    and leaves bᵀy + hᵀz and z ∈ K as they are, so the Farkas test need not wait for it."""
    m = pos.shape[0]
    n = V.shape[0]
    _gtz(V, contact, e, n_pair, z, m, gz)
    _aty(pos, y, m, tmp)
    nrm[:] = 0.0
    for l in range(LANES):
        rx[3 * m, l] = c_t + gz[3 * m, l]
        nrm[2, l] = abs(rx[3 * m, l])
        nrm[5, l] = max(-gz[3 * m, l], 0.0) if t_sign else abs(gz[3 * m, l])
    for i in range(m):
        for a in range(3):
            k = 3 * i + a
            for l in range(LANES):
                g = gz[k, l] + tmp[k, l]
                acc = (q[i, a, l] + g + P[i, a, 0, l] * x[3 * i, l]
                       + P[i, a, 1, l] * x[3 * i + 1, l] + P[i, a, 2, l] * x[3 * i + 2, l])
                rx[k, l] = acc
                nrm[2, l] = max(nrm[2, l], abs(acc))
                nrm[5, l] = max(nrm[5, l], abs(g))
    _ax(pos, x, m, req)
    for k in range(6):
        for l in range(LANES):
            req[k, l] -= b[k, l]
            nrm[0, l] = max(nrm[0, l], abs(req[k, l]))
            nrm[4, l] += b[k, l] * y[k, l]
    _gx(V, contact, e, n_pair, x, m, rz)
    for r in range(n):
        for l in range(LANES):
            v = rz[r, l] + s[r, l] - h[r, l]
            rz[r, l] = v
            nrm[1, l] = max(nrm[1, l], abs(v))
            nrm[3, l] += s[r, l] * z[r, l]
            nrm[4, l] += h[r, l] * z[r, l]


@njit(**_JIT)
def _direction(V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, pos, P, Dinv, cc, M6, av, den,
               margin, rx, ry, t, wbz, refine, dx, dy, ds, dz, ws):
    """The Newton direction for the scaled complementarity right-hand side t, u = t − W⁻¹b_z:

        P Δx + AᵀΔy + GᵀW⁻¹Δz̃ = −r_x,   A Δx = −r_eq,   W⁻¹GΔx − Δz̃ = −u,   Δs̃ = t − Δz̃,

    solved through its normal equations [H Aᵀ; A 0] (:func:`_kkt`), then up to ``refine``
    steps of iterative refinement on these three block rows as written.  Refining the normal
    equations instead would stall: their residual cannot be computed below ≈ ε ωₘₐₓ ‖Δx‖
    (row weights ω = 1/w² reach 1e11 at the end), and it is exactly the new dual residual."""
    m = pos.shape[0]
    n = n_lin + 3 * n_soc
    N = 3 * m + 1
    tr, tr2, gz, rhs = ws[0], ws[1], ws[2], ws[3]
    ex, ey, cx, cy, u, rho, w6, tmp, ez, cz = (ws[4], ws[5], ws[6], ws[7], ws[8], ws[9], ws[10],
                                               ws[11], ws[12], ws[13])
    for r in range(n):
        for l in range(LANES):
            tr[r, l] = t[r, l] - wbz[r, l]
    _apply(tr, tr2, n_lin, n_soc, w, wi, w0, w1, eta, True)
    _gtz(V, contact, e, n_pair, tr2, m, gz)
    for k in range(N):
        for l in range(LANES):
            rhs[k, l] = -rx[k, l] - gz[k, l]
    _kkt(pos, Dinv, cc, M6, av, den, margin, rhs, ry, dx, dy, u, rho, w6, tmp)
    _gx(V, contact, e, n_pair, dx, m, cz)
    _apply(cz, tr2, n_lin, n_soc, w, wi, w0, w1, eta, True)
    for r in range(n):
        for l in range(LANES):
            dz[r, l] = tr2[r, l] + tr[r, l]
    for it in range(refine):
        # residuals of the three block rows
        _apply(dz, tr2, n_lin, n_soc, w, wi, w0, w1, eta, True)
        _gtz(V, contact, e, n_pair, tr2, m, gz)
        _aty(pos, dy, m, tmp)
        need = False
        for l in range(LANES):
            v = -rx[3 * m, l] - gz[3 * m, l]
            ex[3 * m, l] = v if margin else 0.0
            big = abs(v) if margin else 0.0
            scale = 1.0 + abs(rx[3 * m, l])
            for i in range(m):
                for a in range(3):
                    k = 3 * i + a
                    v = (-rx[k, l] - gz[k, l] - tmp[k, l]
                         - (P[i, a, 0, l] * dx[3 * i, l] + P[i, a, 1, l] * dx[3 * i + 1, l]
                            + P[i, a, 2, l] * dx[3 * i + 2, l]))
                    ex[k, l] = v
                    big = max(big, abs(v))
                    scale = max(scale, 1.0 + abs(rx[k, l]))
            need |= big > REFINED * scale
        _ax(pos, dx, m, cy)
        for k in range(6):
            for l in range(LANES):
                v = ry[k, l] - cy[k, l]
                ey[k, l] = v
                need |= abs(v) > REFINED * (1.0 + abs(ry[k, l]))
        _gx(V, contact, e, n_pair, dx, m, cz)
        _apply(cz, tr2, n_lin, n_soc, w, wi, w0, w1, eta, True)
        for r in range(n):
            for l in range(LANES):
                v = dz[r, l] - tr[r, l] - tr2[r, l]
                ez[r, l] = v
                need |= abs(v) > REFINED * (1.0 + abs(tr[r, l]))
        if not need:
            break
        # the same system with right-hand side (ex, ey, ez)
        _apply(ez, tr2, n_lin, n_soc, w, wi, w0, w1, eta, True)
        _gtz(V, contact, e, n_pair, tr2, m, gz)
        for k in range(N):
            for l in range(LANES):
                rhs[k, l] = ex[k, l] + gz[k, l]
        _kkt(pos, Dinv, cc, M6, av, den, margin, rhs, ey, cx, cy, u, rho, w6, tmp)
        _gx(V, contact, e, n_pair, cx, m, cz)
        _apply(cz, tr2, n_lin, n_soc, w, wi, w0, w1, eta, True)
        for r in range(n):
            for l in range(LANES):
                dz[r, l] += tr2[r, l] - ez[r, l]
        for k in range(N):
            for l in range(LANES):
                dx[k, l] += cx[k, l]
        for k in range(6):
            for l in range(LANES):
                dy[k, l] += cy[k, l]
    for r in range(n):
        for l in range(LANES):
            ds[r, l] = t[r, l] - dz[r, l]
