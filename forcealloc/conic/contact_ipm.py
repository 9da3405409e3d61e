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

The kernels are split by concern: :mod:`.contact_algebra` (products with G and A, the cone
algebra and the Nesterov–Todd scaling), :mod:`.contact_newton` (the per-contact blocks, the
6 × 6 Schur complement, the KKT solve with refinement, the search direction); this module
holds the problem and result types, the iteration (start, Mehrotra steps, termination and
Farkas tests), the packing of lanes and the driver :func:`solve`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .contact_algebra import (LANES, _JIT, _apply, _aty, _ax, _gtz, _gx, _interior,
                              _jdiv, _jprod, _max_step, _scaling, _shift)
from .contact_newton import _chol6, _chol6_solve, _direction, _factor, _residuals

__all__ = ["ContactQP", "ContactResult", "solve", "OPTIMAL", "INFEASIBLE", "UNKNOWN", "LANES"]

OPTIMAL, INFEASIBLE, UNKNOWN = 0, 1, 2

#: Most iterative-refinement steps per Newton solve (corrector and start) …
REFINE = 4
#: … taken once some running lane's gap sᵀz is below this (earlier steps do not need them) …
REFINE_GAP = 1e-5
#: The step taken, as a fraction of the step to the cone's boundary: 0.99 (CVXOPT, Clarabel)
#: for the QPs and SOCPs — nearer the boundary, the iterates of infeasible pyramid QPs break
#: down before their Farkas test holds (4 of 40 random stances left unknown instead of none) —
#: and 0.999 (ECOS's cap) for the margin LP: measured on 1000 random stances, its iterations
#: 10.0 → 8.7 at 4 feet and 13.3 → 12.4 at 16, no stance lost.
STEP, STEP_MARGIN = 0.99, 0.999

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
def _spend_budget(act, before, it, max_iter, iters):
    """A lane's budget is ``max_iter`` steps over all calls: stop the lanes that spent it."""
    for l in range(act.shape[0]):
        if act[l] and before[l] + it >= max_iter:
            iters[l], act[l] = it, False


@njit(**_JIT)
def _farkas_if_in_sight(pos, AA, b, y, gz, t_sign, nrm, yc, rho6, tmp, far, act):
    """The cleaned Farkas certificate (``far``), computed only once some running lane has
    bᵀy + hᵀz < 0 or hᵀz < 0: a certificate in sight."""
    far[0, :] = 0.0
    for l in range(act.shape[0]):
        hz = nrm[4, l]
        for k in range(6):
            hz -= b[k, l] * y[k, l]
        if act[l] and (nrm[4, l] < 0.0 or hz < 0.0):
            _farkas_clean(pos, AA, b, y, gz, t_sign, nrm, yc, rho6, tmp, far)
            return


@njit(**_JIT)
def _park(act, live, iters, it, stop_below):
    """True (and the running lanes marked ``live``) once fewer than ``stop_below`` run."""
    running = 0
    for l in range(act.shape[0]):
        running += act[l]
    if running >= stop_below:
        return False
    for l in range(act.shape[0]):
        if act[l]:
            live[l], iters[l] = True, it
    return True


@njit(**_JIT)
def _negate(src, dst):
    """dst ← −src, (r, LANES) arrays."""
    for r in range(src.shape[0]):
        for l in range(src.shape[1]):
            dst[r, l] = -src[r, l]


@njit(**_JIT)
def _smallest_gap(nrm, act):
    """The smallest mean gap (row 3 of ``nrm``) of the running lanes (inf when none)."""
    small = np.inf
    for l in range(act.shape[0]):
        if act[l]:
            small = min(small, nrm[3, l])
    return small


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
        _spend_budget(act, before, it, max_iter, iters)
        _residuals(P, q, pos, b, V, h, contact, e, n_pair, c_t, t_sign, x, y, s, z, rx, req, rz, gz, tmp,
                   nrm)
        _farkas_if_in_sight(pos, AA, b, y, gz, t_sign, nrm, yc, rho6, tmp, far, act)
        if not _terminate(nrm, far, yc, y, tol, tol_inf, bn, hn, cn, it, act, status, iters):
            break
        if stop_below > 0 and _park(act, live, iters, it, stop_below):
            break
        _scaling(s, z, n_lin, n_soc, w, wi, w0, w1, eta, lam, tr)
        ok[:] = True
        _factor(P, V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, reg, pos, margin, D, Dinv, cc,
                delta, M6, av, den, cu, ok)
        _negate(rz, tr)
        _apply(tr, wbz, n_lin, n_soc, w, wi, w0, w1, eta, True)          # W⁻¹ b_z, b_z = −r_z
        _negate(req, ry)
        _negate(lam, t)                    # predictor (affine): t = λ ⧵ (−λ∘λ) = −λ
        _direction(V, contact, e, n_pair, n_lin, n_soc, w, wi, w0, w1, eta, pos, P, Dinv, cc,
                   M6, av, den, margin, rx, ry, t, wbz, 0, dxa, dya, ds_a, dz_a, wsn)
        a2[:] = 1.0
        _max_step(lam, ds_a, dz_a, n_lin, n_soc, a2)
        _corrector_rhs(lam, ds_a, dz_a, a2, nrm[3], nu, n_lin, n_soc, rs, tr, tr2)
        _jdiv(lam, rs, t, n_lin, n_soc)
        # refinement is needed only at the end game, where the weights 1/wᵣ² spread widely
        refine = REFINE if _smallest_gap(nrm, act) < REFINE_GAP else 0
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
