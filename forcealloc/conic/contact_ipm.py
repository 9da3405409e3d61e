r"""A compiled interior-point method that keeps the contact forces as variables: O(m) per step.

The fast path of :func:`forcealloc.solve_cycle` for ``lp_pyramid``, ``qp_pyramid`` and
``socp_cone`` solves, for every stance of a batch (σ-scaled forces g = G_free/σ over the m free
contacts, rows of :mod:`.build`),

    minimise    ½ Σᵢ gᵢᵀPᵢgᵢ + Σᵢ qᵢᵀgᵢ + c_t t
    subject to  A g = b                                   (6 equilibrium rows, Chen eq. 1)
                V_r · g_{i(r)} + e_r t + s_r = h_r,   s ∈ K = ℝ₊^l × (Q³)^q              (C)

with one optional scalar t (the friction margin of ``lp_pyramid``: c_t = −1, e_r = 1 on the
pyramid rows, plus the row −t ≤ 0).  Every inequality row acts on *one* contact's force and
the objective is block diagonal (3 × 3 per contact), so the Hessian of the barrier
Lagrangian, H = P + Gᵀ W⁻² G, is block diagonal: Dᵢ (3 × 3) per contact, plus an arrow
(cᵢ, D_tt) for t.  This is the structure of S. Boyd, B. Wegbreit, "Fast computation of optimal
contact forces", IEEE T-RO 23(6) (2007) § III: the Newton step

    [ D   c    Aᵀ ] [Δg]   [r_g]
    [ cᵀ  D_tt 0  ] [Δt] = [r_t]
    [ A   0    0  ] [Δy]   [r_y]

is solved by block elimination, Δg = D⁻¹(r_g − c Δt − AᵀΔy), leaving the 6 × 6 Schur
complement M₆ = Σᵢ Aᵢ Dᵢ⁻¹ Aᵢᵀ (Aᵢ = [I; [pᵢ]ₓ]) and, with the margin, one scalar, eliminated
*first* (the 7 × 7 system in (Δy, Δt) is quasi-definite, so any pivot order is stable):

    a = A D⁻¹ c,  β = D_tt − cᵀD⁻¹c,  ρ_y = A D⁻¹ r_g − r_y,  ρ_t = r_t − cᵀD⁻¹ r_g,
    (M₆ + a aᵀ/β) Δy = ρ_y − a ρ_t/β,   Δt = (ρ_t + aᵀΔy)/β.

A step costs O(m) (≈ 40 m + 100 flops for the factorisations) where eliminating the
equalities first (a dense null-space basis, :mod:`.ipm`) costs O(m³).

Numerics that the LP's end game needs (each measured to matter on random stances, where row
weights 1/wᵣ² spread over 1e22): Dᵢ⁻¹ from the Cholesky factor (the adjugate loses every
digit at cond Dᵢ ≈ 1e10); β in its residual form Σᵣ (eᵣ − Vᵣ·uᵢ₍ᵣ₎)²/wᵣ² + Σᵢ uᵢᵀ(Pᵢ + δᵢI)uᵢ,
uᵢ = Dᵢ⁻¹cᵢ, a sum of squares where D_tt − cᵀD⁻¹c is a difference of numbers 1e20 apart;
and iterative refinement (up to ``REFINE`` steps) on the three block rows of the Newton
system with z kept (:func:`_direction`) — refining the normal equations stalls at a residual
≈ ε · max 1/wᵣ² · ‖Δx‖, which is exactly the next dual residual.

Algorithm: the same Mehrotra predictor–corrector with Nesterov–Todd scaling as :mod:`.ipm`
(CVXOPT ``coneqp``, L. Vandenberghe 2010 §§ 7–8), with the equalities kept: static
regularisation δᵢ = ``reg`` × max(1, max diag Dᵢ) of each block, removed again by the
refinement; step 0.99 × the step to the boundary (0.999 for the LP: ``STEP``,
``STEP_MARGIN``).  Start (CVXOPT): minimise ½gᵀPg + qᵀg + ½‖Gx − h‖² subject to A g = b
(the same block solve with W = I), s = h − Gx, z = −s, both shifted into the cone.

Layout: the problems of a batch advance ``LANES`` at a time, the lane index last in every
array so that each inner loop is one SIMD loop; the kernel packs each group from the
problem-first arrays itself (reading the rows in the order ``take``, so the builder's rows
are never copied) and unpacks its answers.  A finished lane keeps its iterates; a group
refines while any of its lanes needs it.  A group runs while at least half its lanes do;
then its stragglers are suspended — an IPM's state is (x, y, s, z), everything else is
recomputed every iteration — and resumed in full groups packed from the stragglers of
several, until one group's worth is left, which runs to the end: a group no longer runs all
its lanes to its slowest one (24 % of the lane-iterations of 16-foot LPs were spent on
finished lanes; measured 13–17 % less kernel time at 4 and 16 feet).

Termination per problem:

* **optimal** — ‖A g − b‖∞ ≤ tol (1 + ‖b‖∞), ‖G x + s − h‖∞ ≤ tol (1 + ‖h‖∞),
  ‖P g + q + Gᵀz + Aᵀy‖∞ ≤ tol (1 + ‖q‖∞) and sᵀz ≤ tol;
* **infeasible** — a Farkas certificate (y, z ∈ K*): bᵀy + hᵀz < 0 and, r = Aᵀy + Gᵀz,
  ‖r‖∞ ≤ tol_inf (−bᵀy − hᵀz).  For any feasible x, 0 ≤ zᵀs = hᵀz − zᵀGx = hᵀz + bᵀy − rᵀx,
  so ‖x‖₁ ≥ (−bᵀy − hᵀz)/‖r‖∞ ≥ 1/tol_inf: no feasible force within 10⁸ σ (tol_inf = 1e-8,
  Clarabel's ``eps_infeas``; the iterates of an infeasible problem diverge along (y, z) by
  ≈ 10³ per step and break down near 10⁻⁸ — a stricter test would leave them unknown); the
  test is also tried with y replaced by argmin ‖Aᵀy + Gᵀz‖ (A Aᵀ y = −A Gᵀz, A Aᵀ factored
  once): z carries the certificate long before the diverging y does;
* **unknown** otherwise (no convergence in ``max_iter``, a block or M₆ not positive definite —
  collinear feet make M₆ singular —, non-finite iterates): the caller solves that stance on
  the declarative path.

At the default tolerance 1e-11 the forces are within ~1e-9 σ of the optimum where the
solution is strictly complementary; where a row is weakly active or a friction cone is
active on its boundary they converge only as √(sᵀz) (≈ 1e-6 σ) — the fast path polishes those
stances (:mod:`forcealloc.conic.dispatch`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["ContactQP", "ContactResult", "solve", "OPTIMAL", "INFEASIBLE", "UNKNOWN", "LANES"]

OPTIMAL, INFEASIBLE, UNKNOWN = 0, 1, 2

#: Problems advanced together, one per SIMD lane (every loop's innermost index).  Measured
#: per stance at 4 / 8 feet (QP): 8 lanes 20.6 / 40.1 µs, 16: 19.5 / 38.5, 32: 14.7 / 26.4,
#: 64: 11.6 / 21.4, 128: 13.0 / 24.0 — longer loops amortise their overhead until the
#: group's arrays leave the caches (and a group waits for its slowest lane).
LANES = 64

#: Most iterative-refinement steps per Newton solve (corrector and start) …
REFINE = 4
#: … taken once some running lane's gap sᵀz is below this (earlier steps do not need them) …
REFINE_GAP = 1e-5
#: … until every block row's residual is below this, relative to its right-hand side (1e-14
#: took the same IPM iterations on 1000 random LPs at 4 and 16 feet, its extra refinement
#: steps ≈ 15–30 % of the kernel's time).
REFINED = 1e-13

#: The step taken, as a fraction of the step to the cone's boundary: 0.99 (CVXOPT, Clarabel)
#: for the QPs and SOCPs — nearer the boundary, the iterates of infeasible pyramid QPs break
#: down before their Farkas test holds (4 of 40 random stances left unknown instead of none) —
#: and 0.999 (ECOS's cap) for the margin LP: measured on 1000 random stances, its iterations
#: 10.0 → 8.7 at 4 feet and 13.3 → 12.4 at 16, no stance lost.
STEP, STEP_MARGIN = 0.99, 0.999

#: Reassociation and contraction only (fused multiply-add, SIMD); IEEE infinities and NaNs
#: keep their meaning (a failed lane's NaNs stay in that lane), and float errors are numpy's
#: (a division by zero is inf, not an exception).
_JIT = {"cache": True, "fastmath": {"reassoc", "contract"}, "error_model": "numpy"}


@dataclass
class ContactQP:
    """B problems (C) of one structure (module docstring).

    ``P`` (B or 1, m, 3, 3) objective blocks, ``q`` (B, m, 3), ``positions`` (B, m, 3) (the
    grasp matrix A), ``b`` (B, 6), ``V`` (B, R, 3) and ``h`` (B, R) the rows, ``contact``
    (R,) the contact of each row (−1: a row on t alone), ``e`` (R,) the coefficient of t in
    each row (zeros without a margin), ``n_lin`` linear rows then ``n_soc`` Q³ blocks, ``c_t``
    the cost of t and ``margin`` whether t exists.

    ``take`` (R,), optional: the rows reordered without copying them — row r of the problem
    is row ``take[r]`` of ``V`` / ``h`` (which then hold the builder's rows, (B, R', …)), a
    zero row where ``take[r] < 0``.  :func:`solve` reads them through ``take`` while it packs
    its lanes; :meth:`rows` materialises them for other solvers."""

    P: np.ndarray
    q: np.ndarray
    positions: np.ndarray
    b: np.ndarray
    V: np.ndarray
    h: np.ndarray
    contact: np.ndarray
    e: np.ndarray
    n_lin: int
    n_soc: int
    c_t: float = 0.0
    margin: bool = False
    n_pair: int = 0
    take: np.ndarray | None = None

    @property
    def B(self) -> int:
        """Number of problems."""
        return self.b.shape[0]

    @property
    def R(self) -> int:
        """Number of rows of each problem."""
        return len(self.contact)

    def subset(self, idx) -> ContactQP:
        """The problems ``idx`` of the batch (same structure, same ``take``)."""
        def sel(a):
            return a if a.shape[0] == 1 and self.B != 1 else a[idx]
        return ContactQP(P=sel(self.P), q=sel(self.q), positions=self.positions[idx],
                         b=self.b[idx], V=sel(self.V), h=sel(self.h), contact=self.contact,
                         e=self.e, n_lin=self.n_lin, n_soc=self.n_soc, c_t=self.c_t,
                         margin=self.margin, n_pair=self.n_pair, take=self.take)

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(V (B, R, 3), h (B, R)): the problem's rows in its order (``take`` applied)."""
        if self.take is None:
            return self.V, self.h
        if getattr(self, "_rows", None) is None:
            k = np.asarray(self.take)
            src = np.maximum(k, 0)
            zero = k < 0
            V = self.V[:, src]
            h = self.h[:, src]
            V[:, zero] = 0.0
            h[:, zero] = 0.0
            self._rows = (V, h)
        return self._rows


@dataclass
class ContactResult:
    """What :func:`solve` returns: the last iterates and, per problem, status and iterations."""

    g: np.ndarray           # (B, m, 3)
    t: np.ndarray           # (B,)
    y: np.ndarray           # (B, 6) multipliers of A g = b
    s: np.ndarray           # (B, R)
    z: np.ndarray           # (B, R) multipliers of the rows
    status: np.ndarray      # (B,) OPTIMAL / INFEASIBLE / UNKNOWN
    iterations: np.ndarray  # (B,)
    resumed: np.ndarray | None = None   # (B,) suspended as a straggler and resumed


# Every array below carries the lane index last: x[k, l] is entry k of problem l of a group.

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
    M6[:] = 0.0
    av[:] = 0.0
    den[:] = 0.0                              # β accumulates here
    for i in range(m):
        for l in range(LANES):
            a00 = D[i, 0, 0, l]
            a11 = D[i, 1, 1, l]
            a22 = D[i, 2, 2, l]
            dl = reg * max(1.0, a00, a11, a22)
            delta[i, l] = dl
            a00 += dl
            a11 += dl
            a22 += dl
            a10, a20, a21 = D[i, 1, 0, l], D[i, 2, 0, l], D[i, 2, 1, l]
            D[i, 0, 0, l], D[i, 1, 1, l], D[i, 2, 2, l] = a00, a11, a22
            D[i, 0, 1, l], D[i, 0, 2, l], D[i, 1, 2, l] = a10, a20, a21
            # Dᵢ⁻¹ = Lᵢ⁻ᵀLᵢ⁻¹ from the Cholesky factor: backward stable where the adjugate
            # loses every digit (LP end game: cond Dᵢ ≈ 1e10, cofactors cancel)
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
            px, py, pz = pos[i, 0, l], pos[i, 1, l], pos[i, 2, l]
            # Y = [p]ₓ X (rows), M₆ += [X, Yᵀ; Y, Y [p]ₓᵀ]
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
            if margin:
                c0, c1, c2 = cc[i, 0, l], cc[i, 1, l], cc[i, 2, l]
                u0 = x00 * c0 + x01 * c1 + x02 * c2
                u1 = x01 * c0 + x11 * c1 + x12 * c2
                u2 = x02 * c0 + x12 * c1 + x22 * c2
                _add_wrench(av, l, px, py, pz, u0, u1, u2)
                cu[i, 0, l], cu[i, 1, l], cu[i, 2, l] = u0, u1, u2
                # β's share of the regularisation and of Pᵢ (see below)
                pu0 = P[i, 0, 0, l] * u0 + P[i, 0, 1, l] * u1 + P[i, 0, 2, l] * u2
                pu1 = P[i, 1, 0, l] * u0 + P[i, 1, 1, l] * u1 + P[i, 1, 2, l] * u2
                pu2 = P[i, 2, 0, l] * u0 + P[i, 2, 1, l] * u1 + P[i, 2, 2, l] * u2
                den[l] += u0 * pu0 + u1 * pu1 + u2 * pu2 + dl * (u0 * u0 + u1 * u1 + u2 * u2)
    if margin:
        # β = D_tt − cᵀD⁻¹c in its residual form Σ_r ωᵣ(eᵣ − Vᵣ·uᵢ₍ᵣ₎)² + Σᵢ uᵢᵀ(Pᵢ + δᵢI)uᵢ,
        # uᵢ = Dᵢ⁻¹cᵢ (the same number, as Dᵢuᵢ = cᵢ): a sum of squares, where the difference
        # loses every digit once active rows weigh 1e20 × the inactive ones (LP end game)
        for k in range(n_pair):               # ± pairs (no t): one residual, both weights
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
    if margin:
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


@njit(**_JIT)
def _grasp_gram(pos, AA, ok):
    """A Aᵀ = Σᵢ [I, [pᵢ]ₓᵀ; [pᵢ]ₓ, [pᵢ]ₓ[pᵢ]ₓᵀ] (lower triangle), Cholesky-factored; ok &= it
    is positive definite (feet not collinear)."""
    AA[:] = 0.0
    for i in range(pos.shape[0]):
        for l in range(LANES):
            px, py, pz = pos[i, 0, l], pos[i, 1, l], pos[i, 2, l]
            AA[0, 0, l] += 1.0
            AA[1, 1, l] += 1.0
            AA[2, 2, l] += 1.0
            AA[4, 0, l] += pz
            AA[5, 0, l] -= py
            AA[3, 1, l] -= pz
            AA[5, 1, l] += px
            AA[3, 2, l] += py
            AA[4, 2, l] -= px
            AA[3, 3, l] += py * py + pz * pz
            AA[4, 3, l] -= px * py
            AA[4, 4, l] += px * px + pz * pz
            AA[5, 3, l] -= px * pz
            AA[5, 4, l] -= py * pz
            AA[5, 5, l] += px * px + py * py
    _chol6(AA, ok)


@njit(**_JIT)
def _scales(q, b, h, c_t, bn, hn, cn):
    """The scales of the stopping tests: 1 + ‖b‖∞, 1 + ‖h‖∞, 1 + max(‖q‖∞, |c_t|)."""
    for l in range(LANES):
        hn[l], bn[l], cn[l] = 1.0, 1.0, 1.0 + abs(c_t)
        for r in range(h.shape[0]):
            hn[l] = max(hn[l], 1.0 + abs(h[r, l]))
        for k in range(6):
            bn[l] = max(bn[l], 1.0 + abs(b[k, l]))
        for i in range(q.shape[0]):
            for a in range(3):
                cn[l] = max(cn[l], 1.0 + abs(q[i, a, l]))


@njit(**_JIT)
def _farkas_clean(pos, AA, b, y, gz, t_sign, nrm, yc, rho6, tmp, far):
    """y' = argmin ‖Aᵀy' + Gᵀz‖ (A Aᵀ y' = −A Gᵀz) and far[:, l] = (bᵀy' + hᵀz,
    ‖Aᵀy' + Gᵀz‖∞): diverging iterates carry their certificate in z long before y."""
    m = pos.shape[0]
    _ax(pos, gz, m, rho6)
    for k in range(6):
        for l in range(LANES):
            rho6[k, l] = -rho6[k, l]
    _chol6_solve(AA, rho6, yc)
    _aty(pos, yc, m, tmp)
    for l in range(LANES):
        hz = nrm[4, l]
        by = 0.0
        for k in range(6):
            hz -= b[k, l] * y[k, l]
            by += b[k, l] * yc[k, l]
        gt = gz[3 * m, l]
        big = max(-gt, 0.0) if t_sign else abs(gt)
        for k in range(3 * m):
            big = max(big, abs(gz[k, l] + tmp[k, l]))
        far[0, l], far[1, l] = by + hz, big


@njit(**_JIT)
def _terminate(nrm, far, yc, y, tol, tol_inf, bn, hn, cn, it, act, status, iters):
    """Mark the lanes that are optimal or proved infeasible (module docstring); True while
    some lane is still running."""
    busy = False
    for l in range(LANES):
        if not act[l]:
            continue
        if (nrm[0, l] <= tol * bn[l] and nrm[1, l] <= tol * hn[l]
                and nrm[2, l] <= tol * cn[l] and nrm[3, l] <= tol):
            status[l], iters[l], act[l] = OPTIMAL, it, False
        elif nrm[4, l] < 0.0 and nrm[5, l] <= tol_inf * -nrm[4, l]:
            status[l], iters[l], act[l] = INFEASIBLE, it, False
        elif far[0, l] < 0.0 and far[1, l] <= tol_inf * -far[0, l]:
            status[l], iters[l], act[l] = INFEASIBLE, it, False
            for k in range(6):
                y[k, l] = yc[k, l]
        else:
            busy = True
    return busy


@njit(**_JIT)
def _corrector_rhs(lam, ds_a, dz_a, a2, gap, nu, n_lin, n_soc, rs, tr, tr2):
    """r_s = −λ∘λ − Δs̃_aff∘Δz̃_aff + σ μ e with σ = (1 − α_aff)³, μ = sᵀz/ν (Mehrotra)."""
    _jprod(lam, lam, tr, n_lin, n_soc)
    _jprod(ds_a, dz_a, tr2, n_lin, n_soc)
    for r in range(n_lin + 3 * n_soc):
        for l in range(LANES):
            rs[r, l] = -tr[r, l] - tr2[r, l]
    for l in range(LANES):
        sm = max(0.0, min(1.0, 1.0 - a2[l])) ** 3 * gap[l] / nu
        for r in range(n_lin):
            rs[r, l] += sm
        for j in range(n_soc):
            rs[n_lin + 3 * j, l] += sm


@njit(**_JIT)
def _update(alpha, act, s, z, x, y, tr, tr2, dx, dy, step):
    """Take ``step`` × the step α to the boundary on the running lanes; a finished lane keeps
    its iterates (its direction may be NaN, and 0 × NaN is NaN)."""
    for l in range(LANES):
        al = min(1.0, step * alpha[l]) if alpha[l] < np.inf else 1.0
        alpha[l] = al if act[l] else 0.0
    for r in range(s.shape[0]):
        for l in range(LANES):
            s[r, l] += alpha[l] * tr[r, l] if act[l] else 0.0
            z[r, l] += alpha[l] * tr2[r, l] if act[l] else 0.0
    for k in range(x.shape[0]):
        for l in range(LANES):
            x[k, l] += alpha[l] * dx[k, l] if act[l] else 0.0
    for k in range(6):
        for l in range(LANES):
            y[k, l] += alpha[l] * dy[k, l] if act[l] else 0.0


@njit(**_JIT)
def _lost(x, s, z, n_lin, n_soc, it, act, status, iters):
    """Lanes whose iterates left the cone's interior or are not finite end UNKNOWN."""
    ok = np.ones(LANES, dtype=np.bool_)
    _interior(s, n_lin, n_soc, ok)
    _interior(z, n_lin, n_soc, ok)
    for l in range(LANES):
        fin = True
        for k in range(x.shape[0]):
            fin &= abs(x[k, l]) < np.inf
        if act[l] and not (ok[l] and fin):
            status[l], iters[l], act[l] = UNKNOWN, it + 1, False


@njit(**_JIT)
def _start(P, q, pos, b, V, h, contact, e, n_pair, n_lin, n_soc, c_t, margin, reg, w, wi, w0, w1, eta, D,
           Dinv, cc, delta, M6, av, den, cu, ok, rx, ry, t, wbz, x, y, s, z, ds_a, dz_a, tl,
           nl_, wsn):
    """CVXOPT's start: minimise ½gᵀPg + qᵀg + c_t t + ½‖Gx − h‖² s.t. A g = b (W = I), i.e. the
    Newton system with r_x = q − Gᵀh, r_y = b, t = 0; s = h − Gx, z = −s, shifted inside K."""
    m = pos.shape[0]
    n = n_lin + 3 * n_soc
    gz = wsn[2]
    _factor(P, V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, reg, pos, margin, D, Dinv, cc,
            delta, M6, av, den, cu, ok)
    _gtz(V, contact, e, n_pair, h, m, gz)
    for i in range(m):
        for a in range(3):
            for l in range(LANES):
                rx[3 * i + a, l] = q[i, a, l] - gz[3 * i + a, l]
    for l in range(LANES):
        rx[3 * m, l] = c_t - gz[3 * m, l]
    for k in range(6):
        for l in range(LANES):
            ry[k, l] = b[k, l]
    t[:] = 0.0
    wbz[:] = 0.0
    _direction(V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, pos, P, Dinv, cc, M6,
               av, den, margin, rx, ry, t, wbz, REFINE, x, y, ds_a, dz_a, wsn)
    _gx(V, contact, e, n_pair, x, m, s)
    for r in range(n):
        for l in range(LANES):
            s[r, l] = h[r, l] - s[r, l]
            z[r, l] = -s[r, l]
    _shift(s, n_lin, n_soc, tl, nl_)
    _shift(z, n_lin, n_soc, tl, nl_)
    _interior(s, n_lin, n_soc, ok)
    _interior(z, n_lin, n_soc, ok)


@njit(**_JIT)
def _solve_group(P, q, pos, b, V, h, contact, e, n_pair, n_lin, n_soc, c_t, margin, t_sign, tol,
                 tol_inf, max_iter, reg, x, y, s, z, status, iters, resume, before, stop_below,
                 live):
    """LANES problems (C) at once: x = (g, t), y, s, z hold the last iterates; status and
    iterations per lane (``before`` of them taken by an earlier call).  ``resume``: go on
    from the iterates given instead of the start (an IPM's state is (x, y, s, z): scaling,
    residuals and factors are recomputed every iteration).  ``stop_below`` > 0: return once
    fewer lanes than that are running, ``live`` marking them — the caller packs such
    stragglers of several groups into one and resumes them."""
    m = pos.shape[0]
    n = n_lin + 3 * n_soc
    N = 3 * m + 1
    nu = n_lin + n_soc
    L = LANES
    D, Dinv = np.empty((m, 3, 3, L)), np.empty((m, 3, 3, L))
    cc, cu, delta = np.empty((m, 3, L)), np.empty((m, 3, L)), np.empty((m, L))
    M6, av, AA = np.empty((6, 6, L)), np.empty((6, L)), np.empty((6, 6, L))
    rho6, yc, far = np.empty((6, L)), np.empty((6, L)), np.empty((2, L))
    ns = max(n_soc, 1)
    w, wi, w0 = np.ones((max(n_lin, 1), L)), np.ones((max(n_lin, 1), L)), np.ones((ns, L))
    w1, eta = np.zeros((ns, 2, L)), np.ones((ns, L))
    den, ok, act = np.empty(L), np.ones(L, dtype=np.bool_), np.ones(L, dtype=np.bool_)
    alpha, a2, tl, nl_ = np.empty(L), np.empty(L), np.empty(L), np.empty(L)
    hn, bn, cn = np.empty(L), np.empty(L), np.empty(L)
    nrm = np.empty((6, L))
    rx, dx, dxa = np.empty((N, L)), np.empty((N, L)), np.empty((N, L))
    req, ry, dy, dya = np.empty((6, L)), np.empty((6, L)), np.empty((6, L)), np.empty((6, L))
    rz, lam, wbz, t, rs = np.empty((n, L)), np.empty((n, L)), np.empty((n, L)), np.empty((n, L)), \
        np.empty((n, L))
    ds_a, dz_a, ds_t, dz_t = np.empty((n, L)), np.empty((n, L)), np.empty((n, L)), np.empty((n, L))
    wsn = (np.empty((n, L)), np.empty((n, L)), np.empty((N, L)), np.empty((N, L)),
           np.empty((N, L)), np.empty((6, L)), np.empty((N, L)), np.empty((6, L)), np.empty((N, L)),
           np.empty((6, L)), np.empty((6, L)), np.empty((N, L)), np.empty((n, L)),
           np.empty((n, L)))
    tr, tr2, gz, tmp = wsn[0], wsn[1], wsn[2], wsn[11]
    status[:] = UNKNOWN
    iters[:] = 0
    live[:] = False
    if not resume:
        _start(P, q, pos, b, V, h, contact, e, n_pair, n_lin, n_soc, c_t, margin, reg, w, wi, w0, w1,
               eta, D, Dinv, cc, delta, M6, av, den, cu, ok, rx, ry, t, wbz, x, y, s, z, ds_a,
               dz_a, tl, nl_, wsn)
    _grasp_gram(pos, AA, ok)
    _scales(q, b, h, c_t, bn, hn, cn)
    act[:] = ok
    it = 0
    while True:
        for l in range(L):                 # a lane's budget: max_iter steps over all calls
            if act[l] and before[l] + it >= max_iter:
                iters[l], act[l] = it, False
        _residuals(P, q, pos, b, V, h, contact, e, n_pair, c_t, t_sign, x, y, s, z, rx, req, rz, gz, tmp,
                   nrm)
        # (only once some running lane has bᵀy + hᵀz < 0 or hᵀz < 0: a certificate in sight)
        far[0, :] = 0.0
        for l in range(L):
            hz = nrm[4, l]
            for k in range(6):
                hz -= b[k, l] * y[k, l]
            if act[l] and (nrm[4, l] < 0.0 or hz < 0.0):
                _farkas_clean(pos, AA, b, y, gz, t_sign, nrm, yc, rho6, tmp, far)
                break
        if not _terminate(nrm, far, yc, y, tol, tol_inf, bn, hn, cn, it, act, status, iters):
            break
        if stop_below > 0:
            running = 0
            for l in range(L):
                running += act[l]
            if running < stop_below:
                for l in range(L):
                    if act[l]:
                        live[l], iters[l] = True, it
                break
        _scaling(s, z, n_lin, n_soc, w, wi, w0, w1, eta, lam, tr)
        ok[:] = True
        _factor(P, V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, reg, pos, margin, D, Dinv, cc,
                delta, M6, av, den, cu, ok)
        for r in range(n):
            for l in range(L):
                tr[r, l] = -rz[r, l]
        _apply(tr, wbz, n_lin, n_soc, w, wi, w0, w1, eta, True)          # W⁻¹ b_z, b_z = −r_z
        for k in range(6):
            for l in range(L):
                ry[k, l] = -req[k, l]
        # predictor (affine): t = λ ⧵ (−λ∘λ) = −λ
        for r in range(n):
            for l in range(L):
                t[r, l] = -lam[r, l]
        _direction(V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, pos, P, Dinv, cc,
                   M6, av, den, margin, rx, ry, t, wbz, 0, dxa, dya, ds_a, dz_a, wsn)
        a2[:] = 1.0
        _max_step(lam, ds_a, dz_a, n_lin, n_soc, a2)
        _corrector_rhs(lam, ds_a, dz_a, a2, nrm[3], nu, n_lin, n_soc, rs, tr, tr2)
        _jdiv(lam, rs, t, n_lin, n_soc)
        # refinement is needed only at the end game, where the weights 1/wᵣ² spread widely
        small = np.inf
        for l in range(L):
            if act[l]:
                small = min(small, nrm[3, l])
        refine = REFINE if small < REFINE_GAP else 0
        _direction(V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, pos, P, Dinv, cc,
                   M6, av, den, margin, rx, ry, t, wbz, refine, dx, dy, ds_t, dz_t, wsn)
        alpha[:] = np.inf
        _max_step(lam, ds_t, dz_t, n_lin, n_soc, alpha)
        for l in range(L):
            if not ok[l] and act[l]:
                status[l], iters[l], act[l] = UNKNOWN, it, False
        _apply(ds_t, tr, n_lin, n_soc, w, wi, w0, w1, eta, False)
        _apply(dz_t, tr2, n_lin, n_soc, w, wi, w0, w1, eta, True)
        _update(alpha, act, s, z, x, y, tr, tr2, dx, dy, STEP_MARGIN if margin else STEP)
        _lost(x, s, z, n_lin, n_soc, it, act, status, iters)
        it += 1
    for l in range(L):
        iters[l] += before[l]


@njit(**_JIT)
def _pack(P, q, pos, b, V, h, take, idx, cnt, Pl, ql, pl, bl, Vl, hl, shared):
    """Lane l of the group ← problem idx[min(l, cnt − 1)] (lanes past cnt: copies, discarded)."""
    m, R = pos.shape[1], take.shape[0]
    for l in range(LANES):
        j = idx[min(l, cnt - 1)]
        jp = 0 if shared else j
        for i in range(m):
            for a in range(3):
                for c in range(3):
                    Pl[i, a, c, l] = P[jp, i, a, c]
                ql[i, a, l] = q[j, i, a]
                pl[i, a, l] = pos[j, i, a]
        for k in range(6):
            bl[k, l] = b[j, k]
        for r in range(R):
            k = take[r]
            if k >= 0:
                Vl[r, 0, l], Vl[r, 1, l], Vl[r, 2, l] = V[j, k, 0], V[j, k, 1], V[j, k, 2]
                hl[r, l] = h[j, k]
            else:
                Vl[r, 0, l], Vl[r, 1, l], Vl[r, 2, l] = 0.0, 0.0, 0.0
                hl[r, l] = 0.0


@njit(**_JIT)
def _move_state(idx, cnt, X, Y, S, Z, x, y, s, z, to_lanes):
    """(x, y, s, z) of problem idx[l] ↔ lane l (``to_lanes``: into the lanes; lanes past cnt
    get copies of the last problem's)."""
    N, R = X.shape[1], S.shape[1]
    for l in range(LANES if to_lanes else cnt):
        j = idx[min(l, cnt - 1)]
        for k in range(N):
            if to_lanes:
                x[k, l] = X[j, k]
            else:
                X[j, k] = x[k, l]
        for k in range(6):
            if to_lanes:
                y[k, l] = Y[j, k]
            else:
                Y[j, k] = y[k, l]
        for r in range(R):
            if to_lanes:
                s[r, l], z[r, l] = S[j, r], Z[j, r]
            else:
                S[j, r], Z[j, r] = s[r, l], z[r, l]


@njit(**_JIT)
def _solve_all(P, q, pos, b, V, h, take, contact, e, n_pair, n_lin, n_soc, c_t, margin, t_sign, tol,
               tol_inf, max_iter, reg, X, Y, S, Z, status, iters, resumed):
    """Every problem, LANES at a time — inputs and outputs problem-first (B, …), ``P`` (1, …)
    when shared, row r of a problem row ``take[r]`` of V, h (< 0: a zero row).  A group's data
    is packed lane-last here, one group at a time (numpy's transposes of the whole batch
    cost ≈ 10 µs per 16-foot stance, measured).  A group runs while at least half its lanes
    do; its stragglers are suspended and packed with those of other groups into full groups
    that resume them (a group otherwise runs to its slowest lane: 24 % of the lane-iterations
    of 16-foot LPs were spent on finished lanes, measured), until one group's worth is
    left, which runs to the end."""
    B, m = pos.shape[0], pos.shape[1]
    R = take.shape[0]
    N = 3 * m + 1
    L = LANES
    Pl, ql, pl = np.empty((m, 3, 3, L)), np.empty((m, 3, L)), np.empty((m, 3, L))
    bl, Vl, hl = np.empty((6, L)), np.empty((R, 3, L)), np.empty((R, L))
    x, y, s, z = np.zeros((N, L)), np.zeros((6, L)), np.zeros((R, L)), np.zeros((R, L))
    st, it = np.empty(L, dtype=np.int64), np.empty(L, dtype=np.int64)
    live, before = np.zeros(L, dtype=np.bool_), np.zeros(L, dtype=np.int64)
    shared = P.shape[0] == 1
    queue = np.arange(B)
    resume = False
    done = np.zeros(B, dtype=np.int64)            # iterations taken before a suspension
    while queue.size:
        nq = queue.size
        later = np.empty(nq, dtype=np.int64)
        n_later = 0
        stop_below = L // 2 if nq > L else 0
        for g0 in range(0, nq, L):
            idx = queue[g0:g0 + L]
            cnt = idx.size
            _pack(P, q, pos, b, V, h, take, idx, cnt, Pl, ql, pl, bl, Vl, hl, shared)
            if resume:
                _move_state(idx, cnt, X, Y, S, Z, x, y, s, z, True)
            for l in range(L):
                before[l] = done[idx[min(l, cnt - 1)]] if resume else 0
            _solve_group(Pl, ql, pl, bl, Vl, hl, contact, e, n_pair, n_lin, n_soc, c_t, margin,
                         t_sign, tol, tol_inf, max_iter, reg, x, y, s, z, st, it, resume, before,
                         stop_below, live)
            _move_state(idx, cnt, X, Y, S, Z, x, y, s, z, False)
            for l in range(cnt):
                j = idx[l]
                status[j], iters[j] = st[l], it[l]
                if live[l]:
                    done[j] = it[l]
                    resumed[j] = True
                    later[n_later] = j
                    n_later += 1
        queue = later[:n_later]
        resume = True


def solve(prob: ContactQP, *, tol: float = 1e-11, tol_inf: float = 1e-8, max_iter: int = 60,
          reg: float = 1e-11) -> ContactResult:
    """Solve every problem of the batch (module docstring): ``tol`` the optimality tolerance,
    ``tol_inf`` the Farkas test's, ``reg`` the relative static regularisation δᵢ of the 3 × 3
    blocks (the fast path uses 1e-14 where P ≻ 0, 1e-11 for the LP)."""
    B, m = prob.positions.shape[:2]
    R = prob.R
    if prob.margin and prob.n_soc:
        raise ValueError("contact_ipm: a margin t is supported on linear rows only (n_soc = 0)")
    if B == 0:
        z = np.zeros((0, R))
        return ContactResult(np.zeros((0, m, 3)), np.zeros(0), np.zeros((0, 6)), z, z,
                             np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                             np.zeros(0, dtype=bool))
    take = (np.arange(R) if prob.take is None else np.asarray(prob.take)).astype(np.int64)
    contact = np.ascontiguousarray(prob.contact, dtype=np.int64)
    e = np.ascontiguousarray(prob.e, dtype=float)
    h = np.asarray(prob.h, dtype=float)
    # a row −t ≤ 0 (t alone, negative coefficient, h = 0 in every problem)
    t_rows = np.flatnonzero((contact < 0)[:prob.n_lin] & (e[:prob.n_lin] < 0))
    t_sign = bool(prob.margin and any(take[r] < 0 or not np.any(h[:, take[r]]) for r in t_rows))
    P = np.ascontiguousarray(prob.P, dtype=float)     # (1, …): one block set for every problem
    if P.shape[0] not in (1, B):
        raise ValueError(f"contact_ipm: P has {P.shape[0]} problems' blocks, expected 1 or {B}")
    X = np.empty((B, 3 * m + 1))
    Y = np.empty((B, 6))
    S = np.empty((B, R))
    Z = np.empty((B, R))
    status = np.full(B, UNKNOWN, dtype=np.int64)
    iters = np.zeros(B, dtype=np.int64)
    resumed = np.zeros(B, dtype=bool)

    def f64(a):                          # (B, …) contiguous; a (1, …) array broadcast
        a = np.asarray(a, dtype=float)
        return np.ascontiguousarray(np.broadcast_to(a, (B,) + a.shape[1:]))

    _solve_all(P, f64(prob.q), f64(prob.positions), f64(prob.b), f64(prob.V), f64(h), take,
               contact, e, int(prob.n_pair), int(prob.n_lin), int(prob.n_soc), float(prob.c_t),
               bool(prob.margin), t_sign, float(tol), float(tol_inf), int(max_iter), float(reg),
               X, Y, S, Z, status, iters, resumed)
    return ContactResult(g=X[:, :3 * m].reshape(B, m, 3), t=X[:, 3 * m], y=Y, s=S, z=Z,
                         status=status, iterations=iters, resumed=resumed)
