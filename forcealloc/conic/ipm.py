r"""A batched primal-dual interior-point method for many small cone QPs at once (numpy).

The fast path of :func:`forcealloc.solve_cycle` (and :func:`forcealloc.required_friction`)
solves every sample of a gait cycle that has the same *structure* (number of free contacts,
which bounds and torque limits are finite) as one batch: B independent problems

    minimise    ½ uᵀP u + cᵀu
    subject to  G u + s = h,     s ∈ K = ℝ₊^n_lin × (Q³)^n_soc                      (P)

with u ∈ ℝ^k, P ⪰ 0, Q³ = {(s₀, s₁, s₂): s₀ ≥ ‖(s₁, s₂)‖} the three-dimensional
second-order cone (one per contact for the exact friction cone).  Equality constraints are
eliminated before (x = x₀ + Z u, see :mod:`.dispatch`), so (P) has none, and every iteration
only factors a k × k matrix per problem, k = 3m − 6 (+1 for the LP margin).  All B problems
advance in lock-step with vectorised numpy: the Python overhead is paid once per iteration
for the whole batch, not once per stance.  This is the structure-exploiting approach of
S. Boyd, B. Wegbreit, "Fast computation of optimal contact forces", IEEE T-RO 23(6) (2007),
applied across stances instead of inside one.

Algorithm
---------
The Mehrotra predictor–corrector method with Nesterov–Todd scaling of CVXOPT's ``coneqp``
(L. Vandenberghe, "The CVXOPT linear and quadratic cone program solvers", 2010, §§ 7–8),
with one step of iterative refinement of the combined direction:

* scaling W (symmetric, a cone automorphism) with W z = W⁻¹ s = λ;
  linear rows w = √(s/z); a Q³ block W = η [w̄₀, w̄₁ᵀ; w̄₁, I + w̄₁w̄₁ᵀ/(1 + w̄₀)] with
  η = (J(s)/J(z))^¼,
  w̄ = (s̄ + J z̄)/(2γ), s̄ = s/√J(s), z̄ = z/√J(z), γ = √((1 + s̄ᵀz̄)/2), J = diag(1, −1, −1);
* Newton system, with the scaled directions Δs̃ = W⁻¹Δs, Δz̃ = WΔz and t = λ ⧵ r_s
  (⧵ the inverse of the Jordan product ∘):

      (P + G̃ᵀG̃) Δu = r_x − G̃ᵀ(t − W⁻¹ r_z),   G̃ = W⁻¹G,
      Δz̃ = G̃ Δu + t − W⁻¹ r_z,   Δs̃ = t − Δz̃;

* affine step (r_s = −λ∘λ), centring σ = (1 − α_aff)³ (``centering``), combined step with
  the second-order correction r_s = −λ∘λ − Δs̃_aff∘Δz̃_aff + σ μ e (μ = sᵀz/ν: ``gap_mean``),
  step 0.99 × the step to the boundary.

Termination per problem (scaled units, see :mod:`.dispatch`):

* **optimal** — ‖G u + s − h‖∞ ≤ tol (1 + ‖h‖∞), ‖P u + c + Gᵀz‖∞ ≤ tol (1 + ‖c‖∞) and
  sᵀz ≤ tol;
* **infeasible** — a Farkas certificate: z ∈ K (the dual cone is K itself), hᵀz < 0 and
  ‖Gᵀz‖∞ ≤ tol_inf · (−hᵀz) — then no feasible u has ‖u‖ < 1/tol_inf, the certificate
  Clarabel and ECOS use;
* anything else after ``max_iter`` iterations (unboundedness, numerical trouble) is
  **unknown**, and the caller solves that problem on the declarative path instead.

A converged problem stops moving (its step is zeroed) while the others continue.

Two implementations of exactly this algorithm: the lock-step numpy loop here (the
reference; every operation vectorised over the batch) and the numba kernel of
:mod:`.ipm_kernel` (one problem at a time, in cache), which :func:`solve_batch` uses when
numba is importable.  The tests run both on the same problems: same statuses, same
iteration counts, same iterates to round-off.  The polish is shared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BatchConeQP", "IPMResult", "solve_batch", "OPTIMAL", "INFEASIBLE", "UNKNOWN"]

OPTIMAL, INFEASIBLE, UNKNOWN = 0, 1, 2


@dataclass
class BatchConeQP:
    """B problems (P) of one structure: ``P`` (B, k, k), ``c`` (B, k), ``G`` (B, n_lin + 3 n_soc,
    k), ``h`` (B, n_lin + 3 n_soc); the first ``n_lin`` rows are linear, then ``n_soc`` Q³
    blocks."""

    P: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    n_lin: int
    n_soc: int

    @property
    def B(self) -> int:
        """Number of problems in the batch."""
        return self.G.shape[0]


@dataclass
class IPMResult:
    """What :func:`solve_batch` returns: the last iterates, statuses, iteration counts and
    whether each optimum was polished."""

    u: np.ndarray          # (B, k)
    s: np.ndarray          # (B, l + 3q)
    z: np.ndarray          # (B, l + 3q)  multipliers of G u ≤_K h
    status: np.ndarray     # (B,) OPTIMAL / INFEASIBLE / UNKNOWN
    iterations: np.ndarray  # (B,)
    polished: np.ndarray   # (B,) the optimum was polished (see :func:`_polish`)


# --- cone algebra (vectors are (B, n_lin + 3 n_soc): linear part, then the Q³ blocks) ------
def _split(v, n_lin, n_soc):
    return v[:, :n_lin], v[:, n_lin:].reshape(v.shape[0], n_soc, 3)


def _join(a, b):
    return np.concatenate([a, b.reshape(b.shape[0], -1)], axis=1)


def _jdet(x):
    """J(x) = x₀² − ‖x₁‖² of (…, 3) blocks."""
    return x[..., 0] ** 2 - x[..., 1] ** 2 - x[..., 2] ** 2


def _jprod(x, y, n_lin, n_soc):
    """Jordan product x ∘ y."""
    xl, xc = _split(x, n_lin, n_soc)
    yl, yc = _split(y, n_lin, n_soc)
    out = np.empty_like(xc)
    out[..., 0] = xc[..., 0] * yc[..., 0] + xc[..., 1] * yc[..., 1] + xc[..., 2] * yc[..., 2]
    out[..., 1:] = xc[..., :1] * yc[..., 1:] + yc[..., :1] * xc[..., 1:]
    return _join(xl * yl, out)


def _jdiv(lam, v, n_lin, n_soc):
    """u with lam ∘ u = v (lam in the interior of K)."""
    ll, lc = _split(lam, n_lin, n_soc)
    vl, vc = _split(v, n_lin, n_soc)
    det = _jdet(lc)
    out = np.empty_like(vc)
    u0 = (lc[..., 0] * vc[..., 0] - lc[..., 1] * vc[..., 1] - lc[..., 2] * vc[..., 2]) / det
    out[..., 0] = u0
    out[..., 1:] = (vc[..., 1:] - u0[..., None] * lc[..., 1:]) / lc[..., :1]
    return _join(vl / ll, out)


def _max_step(x, d, n_lin, n_soc):
    """(B,) largest α ≥ 0 with x + α d ∈ K (inf when unbounded), x in the interior."""
    xl, xc = _split(x, n_lin, n_soc)
    dl, dc = _split(d, n_lin, n_soc)
    with np.errstate(divide="ignore", invalid="ignore"):
        # linear rows: x + αd ≥ 0 ⇔ α ≤ 1 / max(−d/x) (x > 0); no infinities in the big array
        rmax = np.max(-dl / xl, axis=1, initial=0.0)
        lin = np.where(rmax > 0, 1.0 / np.where(rmax > 0, rmax, 1.0), np.inf)
        a = _jdet(dc)
        b = 2.0 * (xc[..., 0] * dc[..., 0] - xc[..., 1] * dc[..., 1] - xc[..., 2] * dc[..., 2])
        c = _jdet(xc)
        disc = b * b - 4.0 * a * c
        root = np.sqrt(np.maximum(disc, 0.0))
        den = -b + root
        hit = (disc >= 0) & (den > 0) & ((a < 0) | (b < 0))
        cone = np.where(hit, 2.0 * c / np.where(den > 0, den, 1.0), np.inf)
        cone = np.minimum(cone, np.where(dc[..., 0] < 0, -xc[..., 0] / dc[..., 0], np.inf))
    out = np.full(x.shape[0], np.inf)
    if n_lin:
        out = np.minimum(out, lin)
    if n_soc:
        out = np.minimum(out, cone.min(axis=1))
    return out


def _max_step2(x, d1, d2, n_lin, n_soc):
    """(B,) largest α with x + α d1 and x + α d2 both in K (one vectorised pass)."""
    n = x.shape[0]
    a = _max_step(np.concatenate([x, x]), np.concatenate([d1, d2]), n_lin, n_soc)
    return np.minimum(a[:n], a[n:])


def _shift_into_cone(x, n_lin, n_soc):
    """x + (1 + t) e when x is not safely inside K (t = −the smallest 'eigenvalue')."""
    xl, xc = _split(x, n_lin, n_soc)
    t = np.full(x.shape[0], -np.inf)
    if n_lin:
        t = np.maximum(t, (-xl).max(axis=1))
    if n_soc:
        t = np.maximum(t, (np.linalg.norm(xc[..., 1:], axis=-1) - xc[..., 0]).max(axis=1))
    norm = np.maximum(np.abs(x).max(axis=1), 1.0)
    shift = np.where(t >= -1e-8 * norm, 1.0 + t, 0.0)
    xl = xl + shift[:, None]
    xc = xc.copy()
    xc[..., 0] += shift[:, None]
    return _join(xl, xc)


def _identity(B, n_lin, n_soc):
    e = np.zeros((B, n_lin + 3 * n_soc))
    e[:, :n_lin] = 1.0
    e[:, n_lin::3] = 1.0
    return e


class _Scaling:
    """Nesterov–Todd scaling at (s, z): apply W, W⁻¹ to vectors / matrices; λ = W z.

    A Q³ block is applied from (η, w̄) without forming its 3 × 3 matrix:
    W v = η (w̄₀v₀ + w̄₁·v₁,  v₁ + v₀w̄₁ + w̄₁(w̄₁·v₁)/(1 + w̄₀)), and W⁻¹ the same with
    −w̄₁ and 1/η."""

    def __init__(self, s, z, n_lin, n_soc):
        self.n_lin, self.n_soc = n_lin, n_soc
        sl, sc = _split(s, n_lin, n_soc)
        zl, zc = _split(z, n_lin, n_soc)
        self.w = np.sqrt(sl / zl)
        lam_l = np.sqrt(sl * zl)
        if n_soc:
            js, jz = _jdet(sc), _jdet(zc)
            sb = sc / np.sqrt(js)[..., None]
            zb = zc / np.sqrt(jz)[..., None]
            gamma = np.sqrt(0.5 * (1.0 + sb[..., 0] * zb[..., 0] + sb[..., 1] * zb[..., 1]
                                   + sb[..., 2] * zb[..., 2]))
            wb = (sb + zb * np.array([1.0, -1.0, -1.0])) / (2.0 * gamma[..., None])
            self.eta = (js / jz) ** 0.25
            self.w0, self.w1 = wb[..., 0], wb[..., 1:]
            self.w1_1w0 = self.w1 / (1.0 + self.w0)[..., None]
            lam_c = self._cone(zc[..., 0], zc[..., 1:], False, ())
        else:
            lam_c = np.zeros((s.shape[0], 0, 3))
        self.lam = _join(lam_l, lam_c)

    def _cone(self, v0, v1, inverse, tail):
        """W or W⁻¹ of Q³ blocks with components v0 (B, q, *tail), v1 (B, q, 2, *tail)."""
        ex = (slice(None), slice(None)) + (None,) * len(tail)
        w0, eta = self.w0[ex], self.eta[ex]
        w1 = self.w1[(slice(None), slice(None), slice(None)) + (None,) * len(tail)]
        w1b = self.w1_1w0[(slice(None), slice(None), slice(None)) + (None,) * len(tail)]
        sign = -1.0 if inverse else 1.0
        dot = w1[:, :, 0] * v1[:, :, 0] + w1[:, :, 1] * v1[:, :, 1]   # (no slow size-2 reduction)
        out0 = w0 * v0 + sign * dot
        out1 = v1 + sign * v0[:, :, None] * w1 + w1b * dot[:, :, None]
        f = 1.0 / eta if inverse else eta
        out = np.empty(v0.shape[:2] + (3,) + tuple(tail))
        out[:, :, 0] = f * out0
        out[:, :, 1:] = f[:, :, None] * out1
        return out

    def apply(self, v, inverse=False):
        vl, vc = _split(v, self.n_lin, self.n_soc)
        out_l = vl / self.w if inverse else vl * self.w
        if not self.n_soc:
            return out_l
        return _join(out_l, self._cone(vc[..., 0], vc[..., 1:], inverse, ()))

    def gram(self, G, JG):
        """Gᵀ W⁻² G of (B, l + 3q, k): Σ g gᵀ/w² over the linear rows, and per Q³ block
        (1/η²)(2 aaᵀ − Gᵀ J G) with a = Gᵀ J w̄ (W̄⁻² = 2(Jw̄)(Jw̄)ᵀ − J for J(w̄) = 1)."""
        n_lin = self.n_lin
        Gl = G[:, :n_lin, :]
        out = np.swapaxes(Gl, 1, 2) @ (Gl / (self.w ** 2)[..., None])
        if self.n_soc:
            B, _, k = G.shape
            Gc = G[:, n_lin:, :].reshape(B, self.n_soc, 3, k)
            w1 = self.w1[..., None]
            a = Gc[:, :, 0] * self.w0[..., None] - Gc[:, :, 1] * w1[:, :, 0] - Gc[:, :, 2] * w1[:, :, 1]
            ie2 = 1.0 / self.eta ** 2
            out = out + 2.0 * np.einsum("bq,bqi,bqj->bij", ie2, a, a) - np.einsum("bq,bqij->bij", ie2, JG)
        return out


def _interior(x, n_lin, n_soc):
    """(B,) x strictly inside K and finite."""
    xl, xc = _split(x, n_lin, n_soc)
    ok = np.all(np.isfinite(x), axis=1)
    if n_lin:
        ok &= np.all(xl > 0, axis=1)
    if n_soc:
        ok &= np.all((xc[..., 0] > 0) & (_jdet(xc) > 0), axis=1)
    return ok


def _kernel():
    """The compiled kernel (:mod:`.ipm_kernel`), or None without numba."""
    try:
        from . import ipm_kernel
    except ImportError:  # pragma: no cover - numba is a dependency
        return None
    return ipm_kernel


def solve_batch(prob: BatchConeQP, *, tol: float = 1e-9, tol_inf: float = 1e-9,
                max_iter: int = 60, polish: bool = True, reg: float = 1e-13,
                compiled: bool | None = None) -> IPMResult:
    """Solve every problem of the batch (module docstring).

    ``compiled``: run the numba kernel of :mod:`.ipm_kernel` (same algorithm, one problem at
    a time) instead of the lock-step numpy loop; default: when numba is importable."""
    kern = _kernel() if compiled in (None, True) else None
    if compiled and kern is None:  # pragma: no cover
        raise ImportError("compiled=True needs numba")
    if kern is not None:
        res = _solve_compiled(kern, prob, tol, tol_inf, max_iter, reg)
    else:
        res = _solve_lockstep(prob, tol, tol_inf, max_iter, reg)
    if polish and np.any(res.status == OPTIMAL):
        _polish(prob, res)
    return res


def _solve_compiled(kern, prob: BatchConeQP, tol, tol_inf, max_iter, reg) -> IPMResult:
    """The numba kernel of :mod:`.ipm_kernel`, one problem at a time."""
    B, m, k = prob.G.shape
    U, S, Z = np.zeros((B, k)), np.zeros((B, m)), np.zeros((B, m))
    status, iters = np.full(B, UNKNOWN, dtype=np.int64), np.zeros(B, dtype=np.int64)
    c64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    kern.solve_all(c64(prob.P), c64(prob.c), c64(prob.G), c64(prob.h), prob.n_lin, prob.n_soc,
                   tol, tol_inf, max_iter, reg, U, S, Z, status, iters)
    return IPMResult(u=U, s=S, z=Z, status=status, iterations=iters,
                     polished=np.zeros(B, dtype=bool))


def _start(prob: BatchConeQP):
    """CVXOPT's starting point: min ½uᵀPu + cᵀu + ½‖Gu − h‖², s = h − Gu, z = −s, shifted into
    the cone; and per Q³ block g₀g₀ᵀ − g₁g₁ᵀ − g₂g₂ᵀ = Gᵀ J G of its three rows (constant),
    for M = P + Gᵀ W⁻² G without forming W⁻¹G (module docstring)."""
    n_lin, n_soc = prob.n_lin, prob.n_soc
    B, m, k = prob.G.shape
    Gt_all = np.swapaxes(prob.G, 1, 2)
    try:
        u_all = np.linalg.solve(prob.P + Gt_all @ prob.G,
                                ((Gt_all @ prob.h[..., None])[..., 0] - prob.c)[..., None])[..., 0]
    except np.linalg.LinAlgError:
        u_all = np.zeros((B, k))
    s0 = prob.h - (prob.G @ u_all[..., None])[..., 0]
    s_all = _shift_into_cone(s0, n_lin, n_soc)
    z_all = _shift_into_cone(-s0, n_lin, n_soc)
    Gc_all = prob.G[:, n_lin:, :].reshape(B, n_soc, 3, k)
    JG_all = (np.einsum("bqi,bqj->bqij", Gc_all[:, :, 0], Gc_all[:, :, 0])
              - np.einsum("bqri,bqrj->bqij", Gc_all[:, :, 1:], Gc_all[:, :, 1:])) if n_soc else None
    return u_all, s_all, z_all, JG_all


def _solve_lockstep(prob: BatchConeQP, tol, tol_inf, max_iter, reg) -> IPMResult:
    """The numpy loop: every problem still iterating takes its step together."""
    n_lin, n_soc = prob.n_lin, prob.n_soc
    B, m, k = prob.G.shape
    u_all, s_all, z_all, JG_all = _start(prob)
    status = np.full(B, UNKNOWN)
    iters = np.zeros(B, dtype=int)
    idx = np.flatnonzero(np.all(np.isfinite(u_all), axis=1) & _interior(s_all, n_lin, n_soc)
                         & _interior(z_all, n_lin, n_soc))                 # the problems still iterating
    for it in range(max_iter):
        if idx.size == 0:
            break
        if idx.size == B:                            # no fancy-index copies while all iterate
            P, c, G, h, u, s, z = prob.P, prob.c, prob.G, prob.h, u_all, s_all, z_all
            JG = JG_all
        else:
            P, c, G, h = prob.P[idx], prob.c[idx], prob.G[idx], prob.h[idx]
            u, s, z = u_all[idx], s_all[idx], z_all[idx]
            JG = JG_all[idx] if n_soc else None
        Gt = np.swapaxes(G, 1, 2)
        Gtz = (Gt @ z[..., None])[..., 0]
        rx = (P @ u[..., None])[..., 0] + c + Gtz
        rz = (G @ u[..., None])[..., 0] + s - h
        gap = np.sum(s * z, axis=1)
        pres = np.abs(rz).max(axis=1) / (1.0 + np.abs(h).max(axis=1))
        dres = np.abs(rx).max(axis=1) / (1.0 + np.abs(c).max(axis=1))
        done = (pres <= tol) & (dres <= tol) & (gap <= tol)
        hz = np.sum(h * z, axis=1)
        cert = ~done & (hz < 0) & (np.abs(Gtz).max(axis=1) <= tol_inf * -hz)
        status[idx[done]] = OPTIMAL
        status[idx[cert]] = INFEASIBLE
        go = ~(done | cert)                          # s, z are interior (checked after each step)
        if not go.all():
            idx, P, c, G, Gt, h = idx[go], P[go], c[go], G[go], Gt[go], h[go]
            JG = JG[go] if n_soc else None
            u, s, z, rx, rz, gap = u[go], s[go], z[go], rx[go], rz[go], gap[go]
        if idx.size == 0:
            break
        iters[idx] = it + 1
        u_new, s_new, z_new, ok = _step(P, G, Gt, JG, u, s, z, rx, rz, gap / (n_lin + n_soc),
                                        reg, n_lin, n_soc)
        ok &= np.all(np.isfinite(u_new), axis=1) & _interior(s_new, n_lin, n_soc) & _interior(z_new, n_lin, n_soc)
        keep = idx[ok]
        u_all[keep], s_all[keep], z_all[keep] = u_new[ok], s_new[ok], z_new[ok]
        idx = keep                                   # numerical breakdown: stays UNKNOWN
    return IPMResult(u=u_all, s=s_all, z=z_all, status=status, iterations=iters,
                     polished=np.zeros(B, dtype=bool))


def _step(P, G, Gt, JG, u, s, z, rx, rz, gap_mean, reg, n_lin, n_soc):
    """One Mehrotra predictor–corrector step of the problems still iterating (module
    docstring): the new (u, s, z) and whether their Newton matrix was usable."""
    k = u.shape[1]
    e = _identity(u.shape[0], n_lin, n_soc)
    with np.errstate(all="ignore"):
        W = _Scaling(s, z, n_lin, n_soc)
        lam = W.lam
        M = P + W.gram(G, JG)                      # P + Gᵀ W⁻² G
        Wi_bz = W.apply(-rz, inverse=True)       # W⁻¹ b_z with b_z = −r_z
        ok = np.all(np.isfinite(M), axis=(1, 2))
        M[~ok] = np.eye(k)
        # static regularisation (as Clarabel's): M is nearly singular near a degenerate
        # optimum (LPs with a face of optima); the refinement step corrects the direction
        diag = np.einsum("bii->bi", M)
        diag += (reg * np.maximum(1.0, diag.max(axis=1)))[:, None]
        try:
            Minv = np.linalg.inv(M)
        except np.linalg.LinAlgError:           # an exactly singular M: drop those problems
            ok &= np.array([np.linalg.matrix_rank(Mi) == k for Mi in M])
            M[~ok] = np.eye(k)
            Minv = np.linalg.inv(M)

        def GsT(v):                                # (W⁻¹G)ᵀ v = Gᵀ (W⁻¹ v)
            return (Gt @ W.apply(v, inverse=True)[..., None])[..., 0]

        def Gs_(v):                                # (W⁻¹G) v = W⁻¹ (G v)
            return W.apply((G @ v[..., None])[..., 0], inverse=True)

        def kkt(bx, wbz, t):
            du = (Minv @ (bx - GsT(t - wbz))[..., None])[..., 0]
            dz_ = Gs_(du) + t - wbz
            return du, t - dz_, dz_

        def direction(t, refine=True):
            """Newton direction for complementarity right-hand side λ∘t, with one step of
            iterative refinement (M is ill-conditioned near the optimum)."""
            du, ds_, dz_ = kkt(-rx, Wi_bz, t)
            if not refine:
                return du, ds_, dz_
            # only the first block has a residual: the other two hold by construction
            r1 = -rx - (P @ du[..., None])[..., 0] - GsT(dz_)
            cu = (Minv @ r1[..., None])[..., 0]
            cz = Gs_(cu)
            return du + cu, ds_ - cz, dz_ + cz

        du_a, ds_a, dz_a = direction(-lam, refine=False)              # t = λ ⧵ (−λ∘λ) = −λ
        a_aff = np.minimum(1.0, _max_step2(lam, ds_a, dz_a, n_lin, n_soc))
        centering = np.clip(1.0 - a_aff, 0.0, 1.0) ** 3
        rs = -_jprod(lam, lam, n_lin, n_soc) - _jprod(ds_a, dz_a, n_lin, n_soc) + (centering * gap_mean)[:, None] * e
        du, ds_t, dz_t = direction(_jdiv(lam, rs, n_lin, n_soc))
        amax = _max_step2(lam, ds_t, dz_t, n_lin, n_soc)
        alpha = np.where(np.isfinite(amax), np.minimum(1.0, 0.99 * amax), 1.0)
        u_new = u + alpha[:, None] * du
        s_new = s + alpha[:, None] * W.apply(ds_t)
        z_new = z + alpha[:, None] * W.apply(dz_t, inverse=True)
    return u_new, s_new, z_new, ok


def _cone_violation(x, n_lin, n_soc):
    """(B,) how far x is outside K (0 inside)."""
    xl, xc = _split(x, n_lin, n_soc)
    v = np.zeros(x.shape[0])
    if n_lin:
        v = np.maximum(v, (-xl).max(axis=1))
    if n_soc:
        v = np.maximum(v, (np.linalg.norm(xc[..., 1:], axis=-1) - xc[..., 0]).max(axis=1))
    return v


def _polish(prob: BatchConeQP, res: IPMResult, *, steps: int = 3, tol: float = 1e-13,
            passes: int = 3) -> None:
    """Newton's method on the complementarity system of (P) restricted to the active set
    guessed at the IPM's optimum (linear rows with z > s, cones with z₀ > 10⁻⁴ s₀; the
    other multipliers are set to 0):

        P u + c + G_Aᵀ z_A = 0,     (h_A − G_A u) ∘ z_A = 0,

    Jacobian [[P, G_Aᵀ], [−Arw(z_A) G_A, Arw(s_A)]] (Arw the arrow matrix of the Jordan
    product, built for the selected rows only), padded to the largest active set of the
    batch — quadratic convergence where complementarity is strict.  A polished point
    replaces the IPM point only when it is certified on the *whole* problem: s = h − Gu and
    z in K to ``tol``, stationarity to ``tol`` and sᵀz ≤ ``tol`` — for a strongly convex
    objective the forces are then within √(2 sᵀz / λ_min(P)) of *the* optimum.  (The IPM
    point itself stops at sᵀz ≈ 1e-10, i.e. up to ~1e-5 of the largest force where a
    constraint is weakly active.)  Where a weakly active constraint makes the first guess
    wrong, up to ``passes`` guesses are tried, each dropping the rows (blocks) whose
    multiplier left the dual cone and adding those the polished point violates — as the
    per-stance :func:`.polish.polish` does.  Newton's matrix carries a proximal term
    ρI (:data:`PROX` × max |P|) in its P block: where P is singular along directions the
    active rows leave free (a non-unique minimiser: ``min_torque`` on a leg at a
    singularity) the matrix stays invertible and the point stays near the IPM's; the
    residuals and the certificate use P itself."""
    n_lin, n_soc = prob.n_lin, prob.n_soc
    idx = np.flatnonzero(res.status == OPTIMAL)
    z0, s0 = res.z[idx], res.s[idx]
    act = np.zeros(z0.shape, dtype=bool)
    act[:, :n_lin] = z0[:, :n_lin] > s0[:, :n_lin]
    if n_soc:
        act[:, n_lin:] = np.repeat(z0[:, n_lin::3] > 1e-4 * s0[:, n_lin::3], 3, axis=1)
    for _ in range(passes):
        if idx.size == 0:
            return
        u, z, s, good = _newton_polish(prob.P[idx], prob.c[idx], prob.G[idx], prob.h[idx],
                                       act, res.u[idx].copy(), res.z[idx].copy(), n_lin, n_soc, steps, tol)
        sel = idx[good]
        res.u[sel], res.z[sel], res.s[sel] = u[good], z[good], s[good]
        res.polished[sel] = True
        bad = ~good & np.all(np.isfinite(u), axis=1) & np.all(np.isfinite(z), axis=1)
        if not bad.any():
            return
        # next guess: drop what went out of the dual cone, add what the point violates
        a, zz, ss = act[bad], z[bad], s[bad]
        a[:, :n_lin] = (a[:, :n_lin] & (zz[:, :n_lin] >= -tol)) | (ss[:, :n_lin] < -tol)
        if n_soc:
            zc, sc = zz[:, n_lin:].reshape(len(zz), n_soc, 3), ss[:, n_lin:].reshape(len(ss), n_soc, 3)
            z_out = np.linalg.norm(zc[..., 1:], axis=-1) - zc[..., 0] > tol
            s_out = np.linalg.norm(sc[..., 1:], axis=-1) - sc[..., 0] > tol
            blk = (a[:, n_lin::3] & ~z_out) | s_out
            a[:, n_lin:] = np.repeat(blk, 3, axis=1)
        if np.array_equal(a, act[bad]):
            return
        idx, act = idx[bad], a


#: The polish's proximal term, relative to the largest entry of P (:func:`_newton_polish`).
PROX = 1e-10


def _newton_polish(P, c, G, h, act, u, z, n_lin, n_soc, steps, tol):
    """The Newton iterations and the certificate of :func:`_polish` for one active-set guess;
    returns (u, z, s, certified)."""
    Bn, n = G.shape[:2]
    k = P.shape[1]
    z = np.where(act, z, 0.0)
    na = int(act.sum(axis=1).max()) if Bn else 0
    order = np.argsort(~act, axis=1, kind="stable")[:, :na]           # active rows first
    valid = np.take_along_axis(act, order, axis=1)
    GA = np.take_along_axis(G, order[..., None], axis=1) * valid[..., None]
    GAt = np.swapaxes(GA, 1, 2)
    eye = np.eye(na)
    # Arw(x) restricted to the selected rows, without forming the full (n, n) matrix: a linear
    # row has x_i on the diagonal; a cone row has its block's x₀ on the diagonal and couples
    # to the other rows of its block through the head row (Arw = [[x₀, x₁ᵀ], [x₁, x₀ I]])
    cone = order >= n_lin
    blk = np.where(cone, (order - n_lin) // 3, -1)
    head = np.where(cone, n_lin + 3 * np.maximum(blk, 0), order)
    is_head = cone & ((order - n_lin) % 3 == 0)
    same = (cone[:, :, None] & cone[:, None, :] & (blk[:, :, None] == blk[:, None, :])
            & ~np.eye(na, dtype=bool) & valid[:, :, None] & valid[:, None, :])
    from_j = same & is_head[:, :, None]          # row i is the head: entry x_j
    from_i = same & is_head[:, None, :]          # column j is the head: entry x_i
    diag_mask = valid[:, :, None] & np.eye(na, dtype=bool)

    def arrow_sel(x):
        xs = np.take_along_axis(x, order, axis=1)
        xd = np.take_along_axis(x, head, axis=1)
        A = np.where(from_j, xs[:, None, :], 0.0) + np.where(from_i, xs[:, :, None], 0.0)
        return A + np.where(diag_mask, xd[:, :, None], 0.0)

    # a proximal term ρI in the Newton matrix only (the residuals keep P): a singular P whose
    # null space the active rows do not fix (a non-unique minimiser) leaves the matrix
    # invertible, and the point converges to a minimiser near the IPM's; ρ ≪ P's other
    # eigenvalues keeps the steps Newton's elsewhere.  The certificate below is unchanged.
    scale = np.abs(P).max(axis=(1, 2)) if Bn else np.zeros(0)
    prox = (PROX * np.where(scale > 0, scale, 1.0))[:, None, None] * np.eye(k)
    alive = np.ones(Bn, dtype=bool)
    with np.errstate(all="ignore"):
        zA = np.take_along_axis(z, order, axis=1) * valid
        for _ in range(steps):
            sfull = h - (G @ u[..., None])[..., 0]
            zfull = np.zeros_like(sfull)
            np.put_along_axis(zfull, order, zA, axis=1)     # zA is 0 on the padding rows
            rx = (P @ u[..., None])[..., 0] + c + (GAt @ zA[..., None])[..., 0]
            rc = np.take_along_axis(_jprod(sfull, zfull, n_lin, n_soc), order, axis=1) * valid
            Kk = np.zeros((Bn, k + na, k + na))
            Kk[:, :k, :k] = P + prox
            Kk[:, :k, k:] = GAt
            Kk[:, k:, :k] = -arrow_sel(zfull) @ GA
            Kk[:, k:, k:] = arrow_sel(sfull) + np.where(valid, 0.0, 1.0)[:, :, None] * eye
            fine = np.all(np.isfinite(Kk), axis=(1, 2))
            Kk[~fine] = np.eye(k + na)
            rhs = -np.concatenate([rx, rc], axis=1)[..., None]
            try:
                step = np.linalg.solve(Kk, rhs)[..., 0]
            except np.linalg.LinAlgError:          # exactly singular somewhere: those stop
                step = np.zeros((Bn, k + na))
                for i in range(Bn):
                    try:
                        step[i] = np.linalg.solve(Kk[i], rhs[i])[:, 0]
                    except np.linalg.LinAlgError:
                        fine[i] = False
            step[~fine] = 0.0
            alive &= fine
            u = u + step[:, :k]
            zA = (zA + step[:, k:]) * valid
        z = np.zeros_like(z)
        np.put_along_axis(z, order, zA, axis=1)
        s = h - (G @ u[..., None])[..., 0]
        rx = (P @ u[..., None])[..., 0] + c + (np.swapaxes(G, 1, 2) @ z[..., None])[..., 0]
        good = (alive & np.all(np.isfinite(u), axis=1) & np.all(np.isfinite(z), axis=1)
                & (_cone_violation(s, n_lin, n_soc) <= tol) & (_cone_violation(z, n_lin, n_soc) <= tol)
                & (np.abs(rx).max(axis=1) <= tol) & (np.abs(np.sum(s * z, axis=1)) <= tol))
    return u, z, s, good
