r"""The KKT pieces of the shared quadratic statement in closed form, for a whole cycle at once.

:func:`forcealloc.sensitivity` writes a method's problem in CasADi symbols and differentiates
it automatically — exact, general, and ≈ 4 ms per stance (building the expression graphs).
For the shared statement with a quadratic objective (``qp_pyramid``, ``socp_cone``:
``MethodSpec.differentiable == "quadratic"``) every derivative the KKT system needs is short
enough to write by hand, over the free contacts' forces G = (f_1, …, f_m) and
θ = (W, P, μ, fz_min, fz_max, tangential, previous) (:data:`~forcealloc.sensitivity.PARAMETERS`):

* equilibrium  Σ fᵢ + W_f = 0,  Σ pᵢ × fᵢ + W_m = 0 (fixed contacts' forces constant):
  ∂/∂fᵢ = [I; [pᵢ]×],  ∂/∂W = I₆,  ∂/∂pᵢ = [0; −[fᵢ]×];  in ∇_G L the moment multiplier
  ν_m gives ν_m × pᵢ, so ∂²L/∂fᵢ∂pᵢ = [ν_m]×;
* pyramid faces  ±t_k·fᵢ − c μᵢ n·fᵢ ≤ 0 (c = 1/√2 inscribed, 1 outer):
  ∂/∂μᵢ = −c n·fᵢ,  ∂²L/∂fᵢ∂μᵢ = −c ν n;
* the exact cone  φᵢ = ‖Tfᵢ‖ − μᵢ n·fᵢ ≤ 0, T = [t₁ᵀ; t₂ᵀ], u = Tf/‖Tf‖:
  ∇φ = Tᵀu − μ n,  ∇²φ = Tᵀ(I − uuᵀ)T/‖Tf‖,  ∂φ/∂μ = −n·f,  ∂²L/∂f∂μ = −κ n;
* normal bounds  fz_min − n·f ≤ 0, n·f − fz_max ≤ 0 (∂/∂bound = ±1); torque limits
  ±τ_j·f − τ_max,j ≤ 0 (no θ);
* the default objective ½‖G‖²: ∇ = G_free, ∇² = I (a given Q or p goes through
  :func:`forcealloc.sensitivity`).

:func:`vectorised` writes these pieces for every sample of a cycle at once, as (T, L, …)
arrays over the legs (the stance arrays of ``CycleSolution.stance_arrays``): the candidate
rows of every slot, the active ones gathered first (padded rows and multipliers carry an
identity and a zero right-hand side), multipliers from the normal equations, the checks of
the implicit-function theorem (equalities, stationarity, LICQ by the smallest singular value,
strict complementarity, an unloaded foot's multiplier strictly inside the dual cone), and
one batched LAPACK solve of the KKT systems.  A sample whose checks fail or come within
:data:`MARGIN` of their tolerances is not decided here: :func:`forcealloc.sensitivity`
decides it, so refusals are the same and worded the same.  The tests hold this path to
:func:`forcealloc.sensitivity` sample by sample.
"""

from __future__ import annotations

import numpy as np

from ..friction_models import friction_model

__all__ = ["vectorised", "take"]


def _skew(v):
    """[v]× of (..., 3) vectors: (..., 3, 3) with [v]× w = v × w."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return out


# --- every sample at once ---------------------------------------------------------------

#: Margins of the vectorised checks: a sample whose active set or conditions are within these
#: factors of :func:`forcealloc.sensitivity`'s tolerances is handed to it, which decides (and
#: words any refusal) as for one stance.
MARGIN = 10.0


def take(A, idx):
    """The samples ``idx`` of a cycle's stance arrays (``CycleSolution.stance_arrays``)."""
    from ..cycle import _StanceArrays

    where = np.full(len(A.scale), -1)
    where[idx] = np.arange(len(idx))
    keep = where[A.tq_sample] >= 0
    return _StanceArrays(A.frames[idx], A.positions[idx], A.mu[idx], A.fz_min[idx], A.fz_max[idx],
                         A.wrench[idx], A.scale[idx], A.fixed[idx], where[A.tq_sample[keep]],
                         A.tq_leg[keep], A.tq_T[keep], A.tq_tau[keep])


def vectorised(A, support, forces, friction, enforces, act_tol, strict_tol, step=0.0,
               wrt=("load", "positions", "mu", "fz_min", "fz_max")):
    """Derivatives of every sample at once (module docstring), leg-indexed over θ = (load,
    positions, μ, fz_min, fz_max), from the samples' stance arrays ``A`` (as solved: the
    blended legs fixed): (D {name: (T, L, 3) + leg shape}, V {name: (T,) + leg shape},
    done (T,) bool, valid step {name: (T,) + leg shape}).  Samples not ``done`` — a check
    failed or came within :data:`MARGIN` of its tolerance, or a parameter of ``wrt`` cannot
    move by ``MARGIN`` × ``step`` without changing the active set — are left to the
    per-sample path."""
    T, L = support.shape
    sigma = A.scale
    Fo = np.nan_to_num(np.asarray(forces, dtype=float))                  # (T, L, 3)
    free = support & ~A.fixed
    model = friction_model(friction)
    rows = _Rows(A, Fo, free, model, enforces)
    act_f, act_b, apex, near = _activity(rows, Fo, free, act_tol, sigma)
    th = _Theta(L)
    Jall, Gall = _stack(A, support, free, Fo, rows, th)
    use = np.concatenate([np.ones((T, 6), bool), np.repeat(apex, 3, axis=1),
                          act_f.reshape(T, th.L * rows.nf), act_b.reshape(T, th.L * rows.nb)],
                         axis=1)
    r_b = use.sum(axis=1)
    rmax = int(r_b.max())
    order = np.argsort(~use, axis=1, kind="stable")[:, :rmax]           # used rows first, in order
    pad = np.arange(rmax)[None, :] >= r_b[:, None]
    J = np.take_along_axis(Jall, order[:, :, None], axis=1)
    J[pad] = 0.0
    Gt = np.take_along_axis(Gall, order[:, :, None], axis=1)
    Gt[pad] = 0.0
    grad = np.where(np.repeat(free, 3, axis=1), Fo.reshape(T, th.m3), 0.0)   # Q = I, p = 0
    ev = A.wrench + np.concatenate([Fo.sum(axis=1), np.cross(A.positions, Fo).sum(axis=1)], axis=1)
    bad = near | (np.abs(ev).max(axis=1) > 1e-6 * sigma / MARGIN)   # borderline: per sample
    bad |= r_b > 3 * free.sum(axis=1)                      # more active rows than unknowns
    nu, scale = _multipliers(J, grad, pad, r_b, bad)
    # apex rooms: −ν of the foot's three rows strictly inside the dual cone (with margin)
    pos_in = np.cumsum(use, axis=1) - 1                    # position of each used row in J
    for l in range(L):
        hit = apex[:, l]
        if not hit.any():
            continue
        k = np.flatnonzero(hit)
        at = pos_in[k, 6 + 3 * l][:, None] + np.arange(3)[None, :]
        y = np.einsum("tab,ta->tb", rows.R[k, l], -np.take_along_axis(nu[k], at, axis=1))
        room = model.dual_room(y[:, 0], y[:, 1], y[:, 2], rows.mu[k, l])
        bad[k] |= ~(room > MARGIN * strict_tol * scale[k])
    # strict complementarity of the active inequality rows
    is_ineq = np.take_along_axis(np.concatenate([np.zeros((T, th.base_f), bool),
                                                 np.ones((T, th.L * (rows.nf + rows.nb)), bool)],
                                                axis=1), order, axis=1) & ~pad
    bad |= np.any(is_ineq & ~(nu > MARGIN * strict_tol * scale[:, None]), axis=1)
    good = ~bad
    dG, Lt, good, dnu = _kkt(rows, th, free, J, Gt, nu, pad, order, good)
    radius = _valid_step(rows, th, free, apex, use, order, pad, is_ineq, nu, dnu, Jall, Gall, dG)
    o_pos, o_mu, o_lo, o_hi = th.o_pos, th.o_mu, th.o_lo, th.o_hi
    R = {"load": radius[:, :6], "positions": radius[:, o_pos:o_mu].reshape(T, L, 3),
         "mu": radius[:, o_mu:o_lo], "fz_min": radius[:, o_lo:o_hi], "fz_max": radius[:, o_hi:]}
    if step > 0:                       # a kink within the step (with margin): per sample decides
        for name in wrt:
            if name in R:
                good &= np.all(R[name].reshape(T, -1) >= MARGIN * step, axis=1)
    D = {"load": dG[..., :6], "positions": dG[..., o_pos:o_mu].reshape(T, L, 3, L, 3),
         "mu": dG[..., o_mu:o_lo], "fz_min": dG[..., o_lo:o_hi], "fz_max": dG[..., o_hi:]}
    V = {"load": Lt[:, :6], "positions": Lt[:, o_pos:o_mu].reshape(T, L, 3), "mu": Lt[:, o_mu:o_lo],
         "fz_min": Lt[:, o_lo:o_hi], "fz_max": Lt[:, o_hi:]}
    # an unloaded foot at fz_min = 0: its ∂/∂fz_min column is one-sided (NaN), as fa.sensitivity
    lo = A.fz_min
    kinked = apex & np.isfinite(lo) & (np.abs(np.where(np.isfinite(lo), lo, 0.0)) <= act_tol * sigma[:, None])
    if kinked.any():
        k, l = np.nonzero(kinked)
        D["fz_min"][k, :, :, l] = np.nan
        V["fz_min"][k, l] = np.nan
    for name in D:                     # legs not in contact carry nothing; no θ of theirs moves
        D[name][~support] = 0.0
    return D, V, good, R


def _valid_step(rows: "_Rows", th: "_Theta", free, apex, use, order, pad, is_ineq, nu, dnu,
                Jall, Gall, dG):
    """(T, n_θ) first-order step in each parameter to the next change of the active set, as
    :func:`forcealloc.sensitivity.kkt._valid_step`: inactive rows' slack over their rate
    |J_r ∂G/∂θ + ∂r/∂θ|, active rows' multiplier over |∂ν/∂θ| (an apex foot's friction rows
    left out)."""
    T, L = free.shape
    rv = np.concatenate([np.zeros((T, th.base_f)), rows.rv_f.reshape(T, L * rows.nf),
                         rows.rv_b.reshape(T, L * rows.nb)], axis=1)
    apex_rows = np.concatenate([np.zeros((T, th.base_f), bool),
                                np.repeat(apex, rows.nf, axis=1),
                                np.zeros((T, L * rows.nb), bool)], axis=1)
    inactive = ~use & np.isfinite(rv) & ~apex_rows
    inactive[:, :th.base_f] = False           # equalities and apex slots: not inequality rows
    dGf = dG.reshape(T, th.m3, th.n_th)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rate = np.abs(np.einsum("trx,txc->trc", Jall, dGf) + Gall)
        slack = np.where(inactive, np.maximum(-rv, 0.0), np.inf)[..., None]
        r_in = np.where(inactive[..., None] & (rate > 0), slack / rate, np.inf)
        dm = np.abs(dnu)
        r_act = np.where((is_ineq & ~pad)[..., None] & (dm > 0), nu[..., None] / dm, np.inf)
    out = np.minimum(np.nan_to_num(r_in, nan=np.inf, posinf=np.inf).min(axis=1, initial=np.inf),
                     np.nan_to_num(r_act, nan=np.inf, posinf=np.inf).min(axis=1, initial=np.inf))
    return out


class _Theta:
    """Where things sit for L legs: θ = (load 6, positions 3L, μ L, fz_min L, fz_max L) and the
    candidate rows (6 equalities, 3 per apex slot, then nf·L friction and nb·L other rows)."""

    def __init__(self, L: int):
        self.L = L
        self.m3 = 3 * L
        self.n_th = 6 + 6 * L
        self.o_pos, self.o_mu, self.o_lo, self.o_hi = 6, 6 + 3 * L, 6 + 4 * L, 6 + 5 * L
        self.base_f = 6 + 3 * L


class _Rows:
    """The candidate inequality rows of every (sample, leg) at the solved forces ``Fo``: the
    friction model's block (``nf`` rows per leg: gradient, value, ∂/∂μ, ∂grad/∂μ, Hessian),
    then the bounds and torque rows (``nb`` per leg: gradient, value); a row not enforced, not
    finite or of a leg not free has value −inf."""

    def __init__(self, A, Fo, free, model, enforces):
        T, L = free.shape
        R = np.nan_to_num(A.frames)
        t1, t2, nn = R[..., 0], R[..., 1], R[..., 2]                       # (T, L, 3)
        self.R, self.mu = R, np.nan_to_num(A.mu)
        fn = np.einsum("tla,tla->tl", nn, Fo)
        f1, f2 = np.einsum("tla,tla->tl", t1, Fo), np.einsum("tla,tla->tl", t2, Fo)
        self.fric = "friction" in enforces and model.conic
        self.curved = self.fric and model.cone_blocks > 0
        kmax = 0
        if "torque" in enforces and A.tq_sample.size:
            cnt = np.zeros((T, L), dtype=int)
            np.add.at(cnt, (A.tq_sample, A.tq_leg), 1)
            kmax = int(cnt.max())
        self.nb = nb = 2 + 2 * kmax
        if self.fric:
            grad_f, rv_f, dmu_f, mix_f, hess = model.gradients(t1, t2, nn, f1, f2, fn, self.mu)
        else:
            grad_f, rv_f = np.zeros((T, L, 0, 3)), np.full((T, L, 0), -np.inf)
            dmu_f, mix_f, hess = (np.zeros((T, L, 0)), np.zeros((T, L, 0, 3)),
                                  np.zeros((T, L, 0, 3, 3)))
        self.nf = grad_f.shape[2]
        grad_b = np.zeros((T, L, nb, 3))
        rv_b = np.full((T, L, nb), -np.inf)
        lo, hi = A.fz_min, A.fz_max
        if "normal_min" in enforces:
            ok = np.isfinite(lo)
            grad_b[:, :, 0] = -nn
            rv_b[:, :, 0] = np.where(ok, np.where(ok, lo, 0.0) - fn, -np.inf)
        if "normal_max" in enforces:
            ok = np.isfinite(hi)
            grad_b[:, :, 1] = nn
            rv_b[:, :, 1] = np.where(ok, fn - np.where(ok, hi, 0.0), -np.inf)
        if kmax:
            # the rows of one (sample, leg) are contiguous and in the contact's order: j counts them
            k, l = A.tq_sample, A.tq_leg
            key = k * L + l
            first = np.r_[0, np.flatnonzero(np.diff(key)) + 1]
            j = np.arange(key.size) - np.repeat(first, np.diff(np.r_[first, key.size]))
            g = A.tq_T
            tau = np.einsum("ra,ra->r", g, Fo[k, l])
            grad_b[k, l, 2 + 2 * j], grad_b[k, l, 3 + 2 * j] = g, -g
            rv_b[k, l, 2 + 2 * j], rv_b[k, l, 3 + 2 * j] = tau - A.tq_tau, -tau - A.tq_tau
        self.grad_f, self.dmu_f, self.mix_f, self.hess = grad_f, dmu_f, mix_f, hess
        self.grad_b = grad_b
        self.rv_f = np.where(free[..., None], rv_f, -np.inf)
        self.rv_b = np.where(free[..., None], rv_b, -np.inf)


def _activity(rows: _Rows, Fo, free, act_tol, sigma):
    """(act_f, act_b, apex, near): the active rows, the apex feet (no force, a friction row
    active — held at f = 0 by three rows) and the samples with a borderline slack or force
    (within :data:`MARGIN` of the activity threshold on either side)."""
    T, L = free.shape
    rv_f, rv_b = rows.rv_f, rows.rv_b
    tol = act_tol * sigma[:, None, None]
    act_f, act_b = rv_f >= -tol, rv_b >= -tol
    near = (np.any((rv_f >= -MARGIN * tol) & (rv_f <= -tol / MARGIN), axis=(1, 2))
            | np.any((rv_b >= -MARGIN * tol) & (rv_b <= -tol / MARGIN), axis=(1, 2)))
    fnorm = np.linalg.norm(Fo, axis=2)
    apex = free & (fnorm <= act_tol * sigma[:, None]) & act_f.any(axis=2) if rows.fric else \
        np.zeros((T, L), bool)
    near |= np.any(free & (fnorm > act_tol * sigma[:, None]) & (fnorm <= MARGIN * act_tol * sigma[:, None])
                   & act_f.any(axis=2), axis=1)
    act_f &= ~apex[..., None]
    act_b &= ~apex[..., None]
    return act_f, act_b, apex, near


def _stack(A, support, free, Fo, rows: _Rows, th: _Theta):
    """Every candidate row's Jacobian in the forces (T, R, 3L) and in θ (T, R, 6 + 6L)."""
    T, L = free.shape
    nf, nb = rows.nf, rows.nb
    Rf, Rb = L * nf, L * nb
    Rall = th.base_f + Rf + Rb
    Jall = np.zeros((T, Rall, th.m3))
    Gall = np.zeros((T, Rall, th.n_th))
    sk = _skew(A.positions)
    fr = free[..., None, None]
    for l in range(L):
        Jall[:, 0:3, 3 * l:3 * l + 3] = np.where(fr[:, l], np.eye(3), 0.0)
        Jall[:, 3:6, 3 * l:3 * l + 3] = np.where(fr[:, l], sk[:, l], 0.0)
        for a in range(3):
            Jall[:, 6 + 3 * l + a, 3 * l + a] = 1.0
    Gall[:, :6, :6] = np.eye(6)
    skF = _skew(-Fo)                                    # −[F]× of every contact's force
    o_pos = th.o_pos
    for l in range(L):
        Gall[:, 3:6, o_pos + 3 * l:o_pos + 3 * l + 3] = np.where(support[:, l, None, None], skF[:, l], 0.0)
    base_f = th.base_f
    slot_f = np.repeat(np.arange(L), nf)
    slot_b = np.repeat(np.arange(L), nb)
    for r in range(Rf):
        l, j = slot_f[r], r % nf if nf else 0
        Jall[:, base_f + r, 3 * l:3 * l + 3] = rows.grad_f[:, l, j]
        Gall[:, base_f + r, th.o_mu + l] = rows.dmu_f[:, l, j]
    base_b = base_f + Rf
    for r in range(Rb):
        l, j = slot_b[r], r % nb
        Jall[:, base_b + r, 3 * l:3 * l + 3] = rows.grad_b[:, l, j]
        if j == 0:
            Gall[:, base_b + r, th.o_lo + l] = 1.0
        elif j == 1:
            Gall[:, base_b + r, th.o_hi + l] = -1.0
    return Jall, Gall


def _multipliers(J, grad, pad, r_b, bad):
    """ν from (J Jᵀ) ν = −J ∇f (padded rows an identity), where LICQ holds (with a margin) and
    the stationarity residual is small; ``bad`` |= the samples where either fails.  Returns
    (ν (T, r), the gradient's scale (T,))."""
    T, rmax = pad.shape
    JJ = J @ J.transpose(0, 2, 1)
    JJ[pad] = 0.0
    idx = np.arange(rmax)
    JJ[:, idx, idx] += pad
    sv = np.linalg.svd(J, compute_uv=False)                # (T, min(rmax, 3L)), descending
    smin = np.take_along_axis(sv, np.clip(r_b - 1, 0, sv.shape[1] - 1)[:, None], axis=1)[:, 0]
    bad |= ~(smin > 1e-8 * sv[:, 0])                       # LICQ (with a margin)
    good = ~bad
    nu = np.zeros((T, rmax))
    if good.any():
        nu[good] = -np.linalg.solve(JJ[good], (J[good] @ grad[good][..., None]))[..., 0]
    res = np.abs(np.einsum("tr,trx->tx", nu, J) + grad).max(axis=1)
    scale = np.maximum(1.0, np.abs(grad).max(axis=1))
    bad |= ~(res <= 1e-6 * scale / MARGIN)
    return nu, scale


def _kkt(rows: _Rows, th: _Theta, free, J, Gt, nu, pad, order, good):
    """The KKT system, H = I + Σ κ ∇²φ with the mixed terms, in one batched solve of the
    ``good`` samples: (∂G/∂θ (T, L, 3, n_θ), ∂L/∂θ (T, n_θ), good & finite)."""
    T, L = free.shape
    m3, n_th, nf = th.m3, th.n_th, rows.nf
    rmax = pad.shape[1]
    idx = np.arange(rmax)
    fr = free[..., None, None]
    H = np.tile(np.eye(m3), (T, 1, 1))
    Lxt = np.zeros((T, m3, n_th))
    skn = _skew(nu[:, 3:6])
    for l in range(L):
        Lxt[:, 3 * l:3 * l + 3, th.o_pos + 3 * l:th.o_pos + 3 * l + 3] = np.where(fr[:, l], skn, 0.0)
    if nf:
        Rf = L * nf
        nu_all = np.zeros((T, th.base_f + Rf + L * rows.nb))
        np.put_along_axis(nu_all, order, np.where(pad, 0.0, nu), axis=1)
        nu_f = nu_all[:, th.base_f:th.base_f + Rf].reshape(T, L, nf)     # 0 where inactive
        mixed = np.einsum("tlj,tlja->tla", nu_f, rows.mix_f)
        for l in range(L):
            Lxt[:, 3 * l:3 * l + 3, th.o_mu + l] += mixed[:, l]
            if rows.curved:
                H[:, 3 * l:3 * l + 3, 3 * l:3 * l + 3] += np.einsum("tj,tjab->tab", nu_f[:, l],
                                                                    rows.hess[:, l])
    N = m3 + rmax
    K = np.zeros((T, N, N))
    K[:, :m3, :m3] = H
    K[:, :m3, m3:] = J.transpose(0, 2, 1)
    K[:, m3:, :m3] = J
    K[:, m3 + idx, m3 + idx] = pad                         # padded multipliers: identity
    rhs = -np.concatenate([Lxt, Gt], axis=1)
    dx = np.zeros((T, N, n_th))
    # with LICQ (checked) and ∇²L = I + Σ κ ∇²φ ≻ 0 (Q = I, κ ≥ 0, φ convex) K is nonsingular
    if good.any():
        dx[good] = np.linalg.solve(K[good], rhs[good])
        good &= np.isfinite(dx).all(axis=(1, 2))
    dG = dx[:, :m3].reshape(T, L, 3, n_th)
    Lt = np.einsum("tr,trc->tc", np.where(pad, 0.0, nu), Gt)
    return dG, Lt, good, dx[:, m3:]
