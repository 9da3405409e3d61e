r"""Level-ground decompositions shared by the Jung–Baek family and the equal-ratio method.

On level ground (every normal +z) the six equilibrium equations of Chen's eq. (1) split into

* the **horizontal subsystem** (F_x, F_y, M_z), in the tangential forces only:

      Σ f_xi = −F̃_x,   Σ f_yi = −F̃_y,   Σ (x_i f_yi − y_i f_xi) = −M̃_z;

* the **vertical subsystem** (F_z, M_x, M_y) — Jung & Baek's eq. (3), ``A f_z = w`` — in the
  normal forces, once the tangential forces are known:

      A = [1 … 1; x_1 … x_n; y_1 … y_n],
      w = [−F̃_z;  M̃_y + Σ z_i f_xi;  −M̃_x + Σ z_i f_yi],

  from (p × f)_x = y f_z − z f_y and (p × f)_y = z f_x − x f_z.  W̃ = W + A_fixed G_fixed is
  the load of the free contacts (fixed ones moved into the load).  Jung & Baek write w as
  [W f_T g_T] with the transfer legs' forces inside f_T, g_T; here those legs' reactions
  are part of the load W, so the same rows come out with the signs of docs/conventions.md.
"""

from __future__ import annotations

import math

import numpy as np

from forcealloc import linalg
from forcealloc.registry import RawResult
from forcealloc.stance import Stance

__all__ = ["horizontal_min_norm", "tangential_forces", "vertical_system", "assemble",
           "horizontal_check", "unbalanced_message", "pseudo_inverse_normals", "pinv_batch",
           "parse_alpha", "parse_normalize", "target_normals", "batch_target_normals",
           "symbolic_forces"]


def horizontal_min_norm(stance: Stance) -> np.ndarray:
    """(m, 2) minimum-norm tangential forces of the free contacts balancing (F̃_x, F̃_y, M̃_z)."""
    return linalg.horizontal_min_norm(stance.positions[stance.free], stance.reduced_load())


def tangential_forces(stance: Stance) -> tuple[np.ndarray, str]:
    """(m, 2) tangential forces of the free contacts and where they came from."""
    if stance.tangential is not None:
        return np.asarray(stance.tangential)[stance.free], "prescribed"
    return horizontal_min_norm(stance), "min-norm"


def horizontal_residual(stance: Stance, ft: np.ndarray) -> float:
    """‖H f_t + (F̃_x, F̃_y, M̃_z)‖∞ of (m, 2) tangential forces."""
    Wt = stance.reduced_load()
    H = linalg.horizontal_matrix(stance.positions[stance.free])
    return float(np.max(np.abs(H @ ft.reshape(-1) + np.array([Wt[0], Wt[1], Wt[5]]))))


def vertical_system(stance: Stance, ft: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jung–Baek eq. (3): (A (3, m), w (3,)) with A f_z = w for the free contacts."""
    free = stance.free
    P = stance.positions[free]
    Wt = stance.reduced_load()
    A = np.vstack([np.ones(len(free)), P[:, 0], P[:, 1]])
    w = np.array([-Wt[2], Wt[4] + P[:, 2] @ ft[:, 0], -Wt[3] + P[:, 2] @ ft[:, 1]])
    return A, w


def assemble(stance: Stance, ft: np.ndarray, fz: np.ndarray) -> np.ndarray:
    """(n, 3) forces: fixed ones as imposed, free ones (f_x, f_y, f_z)."""
    forces = stance.fixed_forces()
    forces[stance.free, :2] = ft
    forces[stance.free, 2] = fz
    return forces



# --- the Jung–Baek normal forces, shared by pseudo_inverse, jung_baek_target and jung_baek_opt ---
def unbalanced_message(source, residual):
    """Why prescribed tangential forces that leave (F_x, F_y, M_z) unbalanced are infeasible."""
    return (f"the {source} tangential forces leave the horizontal load (F_x, F_y, M_z) unbalanced "
            f"by {residual:.3g}; normal forces cannot fix that — prescribe balanced tangential "
            "forces or omit Stance.tangential")


def horizontal_check(stance, ft, source):
    """None, or the infeasible RawResult when prescribed tangential forces are unbalanced."""
    res = horizontal_residual(stance, ft)
    tol = 1e-9 * stance.scale()
    if res > tol:
        return RawResult(None, "infeasible", math.nan, "closed-form",
                         message=unbalanced_message(source, res),
                         certified="exact (unbalanced tangential forces)")
    return None


def pseudo_inverse_normals(stance):
    """(ft (m,2), source, A, w, A⁺, f_z = A⁺w) of the free contacts."""
    ft, source = tangential_forces(stance)
    A, w = vertical_system(stance, ft)
    Ap = np.linalg.pinv(A)
    return ft, source, A, w, Ap, Ap @ w


def parse_alpha(options):
    """The ``alpha`` option of eq. (6): a number in [0, 1] (default 0.5)."""
    from forcealloc._args import number

    return number(options.get("alpha", 0.5), "alpha (weight of the actuator forces, eq. 6)",
                  lo=0.0, hi=1.0)


def parse_normalize(options) -> bool:
    """The ``normalize`` option of the target vector: True or False (default True)."""
    from forcealloc._args import boolean

    return boolean(options.get("normalize", True), "normalize", "jung_baek_target")


def target_normals(stance, options):
    """(ft, source, A, w, f_z, p, F_act) of the target-vector solution, eqs. (5)-(6)."""
    alpha = parse_alpha(options)
    ft, source, A, w, Ap, fz_pi = pseudo_inverse_normals(stance)
    F_act = np.hypot(ft[:, 0], ft[:, 1])
    if parse_normalize(options):
        na = float(np.linalg.norm(F_act))
        F_act = F_act * (float(np.linalg.norm(fz_pi)) / na) if na > 0 else F_act
    p = alpha * F_act + (1.0 - alpha) * fz_pi
    fz = fz_pi + (np.eye(len(fz_pi)) - Ap @ A) @ p
    return ft, source, A, w, fz, p, F_act


def pinv_batch(batch):
    """(ft, source, A, w, A⁺, f_z = A⁺w, horizontal residual) over a level StanceBatch."""
    ft, source = batch_tangential(batch)
    A, w = batch_vertical_system(batch, ft)
    Ap = batch_pinv(A)
    fz = (Ap @ w[..., None])[..., 0]
    return ft, source, A, w, Ap, fz, batch_horizontal_residual(batch, ft)


def batch_target_normals(batch, options):
    """:func:`target_normals` over a level StanceBatch: (ft, source, A, w, f_z, p, F_act,
    horizontal residual), eqs. (5)-(6) for every stance at once."""
    alpha = parse_alpha(options)
    ft, source, A, w, Ap, fz_pi, hres = pinv_batch(batch)
    F_act = np.hypot(ft[..., 0], ft[..., 1])
    if parse_normalize(options):
        na = np.linalg.norm(F_act, axis=1)
        scale = np.where(na > 0, np.linalg.norm(fz_pi, axis=1) / np.where(na > 0, na, 1.0), 1.0)
        F_act = F_act * scale[:, None]
    p = alpha * F_act + (1.0 - alpha) * fz_pi
    proj = np.eye(batch.m) - Ap @ A
    fz = fz_pi + (proj @ p[..., None])[..., 0]
    return ft, source, A, w, fz, p, F_act, hres


# --- the same decompositions over a StanceBatch (fast path) -------------------------------
def batch_tangential(batch):
    """((B, m, 2) tangential forces, source) of a level StanceBatch: prescribed, or the
    minimum-norm split of (F̃_x, F̃_y, M̃_z) — H⁺ by ``numpy.linalg.pinv`` as per stance."""
    if batch.tangential is not None:
        return batch.tangential, "prescribed"
    P = batch.positions
    B, m = P.shape[:2]
    H = np.zeros((B, 3, 2 * m))
    H[:, 0, 0::2] = 1.0
    H[:, 1, 1::2] = 1.0
    H[:, 2, 0::2] = -P[..., 1]
    H[:, 2, 1::2] = P[..., 0]
    W = batch.load
    rhs = -np.stack([W[:, 0], W[:, 1], W[:, 5]], axis=1)
    ft = (batch_pinv(H) @ rhs[..., None])[..., 0]
    return ft.reshape(B, m, 2), "min-norm"


def batch_horizontal_residual(batch, ft):
    """(B,) ‖H f_t + (F̃_x, F̃_y, M̃_z)‖∞."""
    P, W = batch.positions, batch.load
    r = np.stack([ft[..., 0].sum(1) + W[:, 0], ft[..., 1].sum(1) + W[:, 1],
                  np.sum(P[..., 0] * ft[..., 1] - P[..., 1] * ft[..., 0], axis=1) + W[:, 5]], axis=1)
    return np.abs(r).max(axis=1)


def batch_vertical_system(batch, ft):
    """Jung–Baek eq. (3) over the batch: A (B, 3, m), w (B, 3)."""
    P, W = batch.positions, batch.load
    B, m = P.shape[:2]
    A = np.stack([np.ones((B, m)), P[..., 0], P[..., 1]], axis=1)
    w = np.stack([-W[:, 2], W[:, 4] + np.sum(P[..., 2] * ft[..., 0], axis=1),
                  -W[:, 3] + np.sum(P[..., 2] * ft[..., 1], axis=1)], axis=1)
    return A, w


def batch_assemble(batch, ft, fz):
    """(B, m, 3) free-contact forces from (B, m, 2) tangential and (B, m) normal forces."""
    return np.concatenate([ft, fz[..., None]], axis=2)


def _inv3(G):
    """(inverse, determinant) of a batch of 3 × 3 matrices by the adjugate (LAPACK's per-matrix
    call dominates at this size)."""
    a, b, c = G[:, 0, 0], G[:, 0, 1], G[:, 0, 2]
    d, e, f = G[:, 1, 0], G[:, 1, 1], G[:, 1, 2]
    g, h, i = G[:, 2, 0], G[:, 2, 1], G[:, 2, 2]
    A_, B_, C_ = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A_ + b * B_ + c * C_
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 1.0 / det
    inv = np.empty_like(G)
    inv[:, 0, 0], inv[:, 0, 1], inv[:, 0, 2] = A_ * r, (c * h - b * i) * r, (b * f - c * e) * r
    inv[:, 1, 0], inv[:, 1, 1], inv[:, 1, 2] = B_ * r, (a * i - c * g) * r, (c * d - a * f) * r
    inv[:, 2, 0], inv[:, 2, 1], inv[:, 2, 2] = C_ * r, (b * g - a * h) * r, (a * e - b * d) * r
    return inv, det


def _gram_inverse(G):
    """(inverse, invertible) of a batch of Gram matrices AAᵀ / AᵀA: invertible when the
    determinant of G / max|G| exceeds 1e-10 (the inverse is garbage elsewhere)."""
    r = G.shape[1]
    scale = np.maximum(np.abs(G).max(axis=(1, 2)), 1e-300)
    if r == 3:
        Gi, det = _inv3(G)
        return Gi, det / scale ** 3 > 1e-10
    ok = np.linalg.det(G / scale[:, None, None]) > 1e-10
    return np.linalg.inv(np.where(ok[:, None, None], G, np.eye(r))), ok


def batch_pinv(A):
    """Batched Moore–Penrose inverse of (B, r, c): Aᵀ(AAᵀ)⁻¹ (r ≤ c) or (AᵀA)⁻¹Aᵀ (r > c)
    where A has full rank — a small LU instead of numpy's per-matrix SVD — and
    ``numpy.linalg.pinv`` for the rank-deficient rest (collinear feet), so the result is
    ``pinv(A)`` either way."""
    A = np.asarray(A, dtype=float)
    wide = A.shape[1] <= A.shape[2]
    At = np.swapaxes(A, 1, 2)
    G = A @ At if wide else At @ A
    Gi, ok = _gram_inverse(G)
    X = At @ Gi if wide else Gi @ At
    if not ok.all():
        X[~ok] = np.linalg.pinv(A[~ok])
    return X


def batch_lstsq(A, b, clearly_inconsistent):
    """(x, residual ‖A x − b‖∞) per row with x = pinv(A) b, as ``numpy.linalg.lstsq`` gives.

    Full-rank rows use :func:`batch_pinv`'s LU.  Rank-deficient rows (the equal-ratio
    system of a level body with F_y = 0 has two proportional rows) first get the ridge
    solution (AᵀA + εI) x = Aᵀb, ε = 10⁻¹³‖AᵀA‖: its residual exceeds the least-squares one
    by O(ε) only, so a row whose ridge residual exceeds ``clearly_inconsistent`` (B,) has no
    exact solution whatever its least-squares x, and keeps the ridge answer; the others get
    numpy's exact pinv."""
    A = np.asarray(A, dtype=float)
    Bn, r, c = A.shape
    At = np.swapaxes(A, 1, 2)
    wide = r <= c
    G = A @ At if wide else At @ A
    Gi, ok = _gram_inverse(G)
    X = At @ Gi if wide else Gi @ At
    x = (X @ b[..., None])[..., 0]
    if not ok.all():
        bad = np.flatnonzero(~ok)
        AtA = At[bad] @ A[bad]
        eps = 1e-13 * np.maximum(np.abs(AtA).max(axis=(1, 2)), 1e-300)
        ridge = np.linalg.solve(AtA + eps[:, None, None] * np.eye(c),
                                (At[bad] @ b[bad][..., None]))[..., 0]
        x[bad] = ridge
        res = np.abs((A[bad] @ ridge[..., None])[..., 0] - b[bad]).max(axis=1)
        exact = bad[~(res > clearly_inconsistent[bad])]
        if exact.size:
            x[exact] = (np.linalg.pinv(A[exact]) @ b[exact][..., None])[..., 0]
    return x, np.abs((A @ x[..., None])[..., 0] - b).max(axis=1)


# --- the same decompositions in CasADi symbols (forcealloc.sensitivity) ---------------------
def symbolic_forces(stance, theta, options, target: bool, parts_only: bool = False):
    """(forces (3n,), objective) of the pseudo-inverse (``target=False``, objective ½‖f_z‖²)
    or target-vector (``target=True``, eqs. 5–6, objective ½‖f_z − p‖²) solution as CasADi
    expressions of θ = ``theta`` (load W (6), positions P (n, 3), prescribed tangential forces
    (n, 2)) — the formulas of
    :func:`pseudo_inverse_normals` / :func:`target_normals` with A⁺ = Aᵀ(AAᵀ)⁻¹ (full rank),
    for :func:`forcealloc.sensitivity`.  ``parts_only``: the pieces instead — {"ftx", "fty",
    "fz" (free feet), "A" (3, m) and "w" of the vertical system A f_z = w, "Wf", "Wm" (the
    reduced load's force and moment)}."""
    import casadi as ca

    from forcealloc.sensitivity import reduced_load

    P = theta["positions"]
    free, n = list(stance.free), stance.n
    F = stance.fixed_forces()
    Wt = reduced_load(stance, theta)
    Wf, Wm = Wt[:3], Wt[3:]
    m = len(free)
    x = ca.vertcat(*[P[i, 0] for i in free])
    y = ca.vertcat(*[P[i, 1] for i in free])
    z = ca.vertcat(*[P[i, 2] for i in free])
    if stance.tangential is not None:           # prescribed: the θ symbols "tangential"
        Ts = theta["tangential"]
        ftx = ca.vertcat(*[Ts[i, 0] for i in free])
        fty = ca.vertcat(*[Ts[i, 1] for i in free])
    else:                                   # minimum-norm split of (F̃_x, F̃_y, M̃_z): Hᵀ(HHᵀ)⁻¹
        H = ca.SX.zeros(3, 2 * m)
        for k in range(m):
            H[0, 2 * k], H[1, 2 * k + 1] = 1, 1
            H[2, 2 * k], H[2, 2 * k + 1] = -y[k], x[k]
        ft = ca.mtimes(H.T, ca.solve(ca.mtimes(H, H.T), -ca.vertcat(Wf[0], Wf[1], Wm[2])))
        ftx, fty = ft[0::2], ft[1::2]
    A = ca.vertcat(ca.DM.ones(1, m), x.T, y.T)
    w = ca.vertcat(-Wf[2], Wm[1] + ca.dot(z, ftx), -Wm[0] + ca.dot(z, fty))
    M = ca.mtimes(A, A.T)
    fz_pi = ca.mtimes(A.T, ca.solve(M, w))
    if target:
        alpha = parse_alpha(options)
        F_act = ca.sqrt(ftx ** 2 + fty ** 2)
        if parse_normalize(options):
            F_act = F_act * (ca.norm_2(fz_pi) / ca.norm_2(F_act))
        p = alpha * F_act + (1.0 - alpha) * fz_pi
        fz = fz_pi + p - ca.mtimes(A.T, ca.solve(M, ca.mtimes(A, p)))
        objective = 0.5 * ca.sumsqr(fz - p)
    else:
        fz = fz_pi
        objective = 0.5 * ca.sumsqr(fz)
    if parts_only:
        return {"ftx": ftx, "fty": fty, "fz": fz, "A": A, "w": w, "Wf": Wf, "Wm": Wm}
    parts, k = [], 0
    for j in range(n):
        if j in free:
            parts += [ftx[k], fty[k], fz[k]]
            k += 1
        else:
            parts += [ca.DM(F[j][a]) for a in range(3)]
    return ca.vertcat(*parts), objective
