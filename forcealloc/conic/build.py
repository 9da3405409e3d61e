r"""The one constraint builder: every constraint family of a stance, per contact, over a batch.

All forces are non-dimensional, g = G_free / σ with σ = :meth:`~forcealloc.Stance.scale`, and
only the *free* contacts carry variables (fixed ones are in the load W̃ = W + A_fixed G_fixed,
Chen eq. 14).  The families (``docs/conventions.md``):

=============  ==========================================================================
equilibrium    A g = b,  A = Chen's grasp matrix of the free contacts (6 × 3m), b = −W̃/σ
friction       cone:     (a μᵢ nᵢ·gᵢ, c t1ᵢ·gᵢ, c t2ᵢ·gᵢ) ∈ Q³
               pyramid:  ±c t_kᵢ·gᵢ − a (μᵢ/√2) nᵢ·gᵢ ≤ 0,  k = 1, 2
normal_min     −nᵢ·gᵢ ≤ −fz_minᵢ/σ                 (finite bounds only)
normal_max     nᵢ·gᵢ ≤ fz_maxᵢ/σ                   (finite bounds only)
torque         ±T_kᵢ gᵢ ≤ τ_kᵢ/σ                   (finite limits only)
=============  ==========================================================================

The coefficients a, c (default 1) scale the friction model without ill-conditioning:
:func:`forcealloc.required_friction` tests the friction scale λ with a = λ/(1 + λ),
c = 1/(1 + λ), which stays O(1) from λ = 0 (no friction) to λ = ∞ (f_n ≥ 0 only).  Each
contact's friction rows are divided by c + aμᵢ (cone) or c + aμᵢ/√2 (pyramid) — the same
constraint, with O(1) coefficients whatever μ (10⁻⁶ or 10³⁰⁰).

Null spaces of the equalities, two ways for two jobs: :func:`nullspace` (complete QR, batched,
for full-rank grasp matrices: the fast path) and :func:`nullspace_svd` (one system of any rank:
certificates and required friction on collinear feet).  The row reduction of
:func:`forcealloc.linalg.row_reduce` is not a third: it is the papers' own elimination
(Chen eqs. 20–24, Cheng & Orin), part of the definition of the methods that use it.

Every inequality row acts on one contact's force, so a row is a 3-vector (:class:`Rows`):
the linear rows come first (V g ≤ h), then the second-order-cone blocks of three rows
(h − V g ∈ Q³, h = 0).  That is exactly the form ``G u + s = h, s ∈ ℝ₊^l × (Q³)^q`` of the
batched interior-point method (:mod:`.ipm`) once the equalities are eliminated,
g = g₀ + Z u (:func:`nullspace`, :func:`reduce`), and, written densely with the
equalities, the per-stance :class:`~.polish.ConicData` (:func:`to_conic`) that the polish
and the certificates of :mod:`.certify` work on.  The declarative CVXPY problems state the
same families from the same :class:`~forcealloc.batch.StanceBatch` numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .polish import ConicData

__all__ = ["Rows", "equilibrium", "friction_coefficients", "inequality_rows", "nullspace",
           "nullspace_svd", "reduce", "to_conic", "FAMILIES"]

SQRT2 = math.sqrt(2.0)
#: The constraint families besides equilibrium, in row order.
FAMILIES = ("friction", "normal_min", "normal_max", "torque")


@dataclass
class Rows:
    """Inequality rows of a batch, each acting on one free contact's force.

    ``V[b, r] · g_{contact[r]} ≤ h[b, r]`` for the first ``n_lin`` rows; then ``n_soc``
    blocks of three rows with ``h − V g ∈ Q³``.  ``kinds[r]`` names the family of row r.
    """

    V: np.ndarray            # (B, R, 3)
    contact: np.ndarray      # (R,) free-contact index of each row
    h: np.ndarray            # (B, R)
    kinds: tuple[str, ...]   # (R,)
    n_lin: int
    n_soc: int

    @property
    def R(self) -> int:
        """Number of rows."""
        return self.V.shape[1]

    def dense(self, m: int) -> np.ndarray:
        """(B, R, 3m) the rows over all free-contact force components."""
        B, R = self.h.shape
        out = np.zeros((B, R, m, 3))
        out[:, np.arange(R), self.contact] = self.V
        return out.reshape(B, R, 3 * m)


def equilibrium(batch) -> tuple[np.ndarray, np.ndarray]:
    """(A (B, 6, 3m), b (B, 6)): A g = b with g = G_free/σ and b = −W̃/σ."""
    return batch.grasp(), -batch.load / batch.sigma[:, None]


def _coef(value, shape) -> np.ndarray | float:
    if value is None:
        return 1.0
    return np.broadcast_to(np.asarray(value, dtype=float), shape)


def friction_coefficients(batch, friction: str, *, normal_coef=None, tangent_coef=None,
                          normalize: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(kn, kt), each (B, m): the friction model of every contact as
    ``kt ‖(t1·g, t2·g)‖ ≤ kn n·g`` (cone) or ``kt |t_k·g| ≤ kn n·g`` (pyramid), i.e.
    kn = a μ (a μ/√2 for the pyramid) and kt = c, both divided by kt + kn when ``normalize``
    (the same constraint, O(1) coefficients for any μ)."""
    B, m = batch.B, batch.m
    a = _coef(normal_coef, (B, m))
    c = _coef(tangent_coef, (B, m))
    kn = a * batch.mu / (SQRT2 if friction == "pyramid" else 1.0)
    kt = np.broadcast_to(c, (B, m)).astype(float)
    if normalize:
        s = 1.0 / (kt + kn)
        kn, kt = kn * s, kt * s
    return np.asarray(kn, dtype=float), np.asarray(kt, dtype=float)


def inequality_rows(batch, friction: str | None, *, normal_coef=None, tangent_coef=None,
                    normalize: bool = True) -> Rows:
    """The friction (``"cone"``, ``"pyramid"`` or None), bound and torque rows of the batch
    (module docstring); ``normal_coef`` a and ``tangent_coef`` c broadcast to (B, m).
    ``normalize=False`` keeps the friction rows unscaled — for the friction-margin LP, whose
    margin is measured in force units on the rows as written."""
    B, m = batch.B, batch.m
    sig = batch.sigma[:, None]
    R = batch.frames
    t1, t2, nrm = R[..., 0], R[..., 1], R[..., 2]             # (B, m, 3)
    vecs, who, rhs, kinds = [], [], [], []
    ar = np.arange(m)

    def add(v, rows, h, kind):
        vecs.append(v)
        who.append(rows)
        rhs.append(h)
        kinds.extend([kind] * len(rows))

    if friction in ("cone", "pyramid"):
        kn, kt = friction_coefficients(batch, friction, normal_coef=normal_coef,
                                       tangent_coef=tangent_coef, normalize=normalize)
    if friction == "pyramid":
        kmu = kn[..., None] * nrm
        ct1, ct2 = kt[..., None] * t1, kt[..., None] * t2
        for v in (ct1 - kmu, -ct1 - kmu, ct2 - kmu, -ct2 - kmu):
            add(v, ar, np.zeros((B, m)), "friction")
    elif friction not in (None, "cone", "none"):
        raise ValueError(f"friction must be 'cone', 'pyramid' or None, got {friction!r}")
    if batch.lo.any():
        add(-nrm[:, batch.lo], ar[batch.lo], (-batch.fz_min / sig)[:, batch.lo], "normal_min")
    if batch.hi.any():
        add(nrm[:, batch.hi], ar[batch.hi], (batch.fz_max / sig)[:, batch.hi], "normal_max")
    if batch.torque_row.size:
        tm = batch.tau_max / sig
        add(batch.torque_map, batch.torque_row, tm, "torque")
        add(-batch.torque_map, batch.torque_row, tm, "torque")
    n_lin = len(kinds)
    n_soc = 0
    if friction == "cone":
        C = np.empty((B, m, 3, 3))
        C[:, :, 0] = -kn[..., None] * nrm                         # s₀ = kn n·g
        C[:, :, 1] = -kt[..., None] * t1
        C[:, :, 2] = -kt[..., None] * t2
        add(C.reshape(B, 3 * m, 3), np.repeat(ar, 3), np.zeros((B, 3 * m)), "friction")
        n_soc = m
    if vecs:
        V = np.concatenate(vecs, axis=1)
        h = np.concatenate(rhs, axis=1)
        contact = np.concatenate(who).astype(int)
    else:
        V, h, contact = np.zeros((B, 0, 3)), np.zeros((B, 0)), np.zeros(0, dtype=int)
    return Rows(V=V, contact=contact, h=h, kinds=tuple(kinds), n_lin=n_lin, n_soc=n_soc)


def nullspace(A: np.ndarray, b: np.ndarray):
    """(g₀ (B, 3m), Z (B, 3m, 3m − 6), full_rank (B,)) with A g₀ = b (minimum norm) and Z an
    orthonormal basis of null(A), by the complete QR factorisation Aᵀ = [Q₁ Q₂][R; 0]:
    g₀ = Q₁R⁻ᵀb, Z = Q₂.  ``full_rank`` is False where A has rank < 6 (collinear feet,
    fewer than three contacts); g₀ is meaningless there (use :func:`nullspace_svd`)."""
    Qf, Rf = np.linalg.qr(np.swapaxes(A, 1, 2), mode="complete")
    d = np.abs(np.einsum("bii->bi", Rf[:, :6, :]))
    full = d.min(axis=1) > 1e-9 * d.max(axis=1)
    R1 = np.where(full[:, None, None], Rf[:, :6, :], np.eye(6))
    y = np.linalg.solve(np.swapaxes(R1, 1, 2), b[..., None])
    g0 = (Qf[:, :, :6] @ y)[..., 0]
    return g0, Qf[:, :, 6:], full


def nullspace_svd(A: np.ndarray, b: np.ndarray, *, rtol: float = 1e-9):
    """(g₀, Z, rank, inconsistency) of one system A g = b of any rank, by the SVD: g₀ = A⁺b,
    Z an orthonormal basis of null(A) (singular values below ``rtol`` × the largest count as
    zero), inconsistency = ‖A g₀ − b‖∞ (> 0: no exact solution)."""
    U, S, Vt = np.linalg.svd(A)
    r = int(np.sum(S > rtol * S[0])) if S.size and S[0] > 0 else 0
    g0 = Vt[:r].T @ ((U[:, :r].T @ b) / S[:r])
    Z = Vt[r:].T
    return g0, Z, r, float(np.max(np.abs(A @ g0 - b), initial=0.0))


def reduce(rows: Rows, g0: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(G (B, R, k), h (B, R)) of the rows in the null-space coordinates g = g₀ + Z u:
    G = V Z, h = h − V g₀, one small matmul per contact (no (B, R, 3m) zero padding).
    ``g0`` (B or 1, 3m) and ``Z`` (B or 1, 3m, k) broadcast over the batch."""
    B, R = rows.h.shape
    k = Z.shape[-1]
    m = Z.shape[-2] // 3
    Zm = Z.reshape(Z.shape[0], m, 3, k)
    g0m = g0.reshape(g0.shape[0], m, 3)
    G = np.empty((B, R, k))
    h = rows.h.copy()
    for ci in range(m):
        sel = np.flatnonzero(rows.contact == ci)
        if sel.size:
            G[:, sel] = rows.V[:, sel] @ Zm[:, ci]
            h[:, sel] -= (rows.V[:, sel] @ g0m[:, ci, :, None])[..., 0]
    return G, h


def to_conic(rows: Rows, A: np.ndarray, b: np.ndarray, index: int = 0, *,
             H: np.ndarray | None = None, q: np.ndarray | None = None) -> ConicData:
    """The dense problem of stance ``index`` of the batch in all free-contact variables:
    min ½gᵀHg + qᵀg s.t. A g = b, linear rows, cones (default: a zero objective)."""
    N = A.shape[-1]
    m = N // 3
    D = rows.dense(m)[index]
    ia = index if A.shape[0] > 1 else 0         # A, b may be shared by the batch (1, ...)
    l = rows.n_lin
    cones, blocks = [], []
    for j in range(rows.n_soc):
        o = l + 3 * j
        cones.append((-D[o + 1:o + 3], -D[o]))            # ‖T g‖ ≤ cᵀg with h = 0
        ci = int(rows.contact[o])
        blocks.append(np.arange(3 * ci, 3 * ci + 3))
    return ConicData(H=np.zeros((N, N)) if H is None else H, q=np.zeros(N) if q is None else q,
                     E=A[ia], e=b[ia], C=D[:l], d=rows.h[index, :l], cones=cones,
                     cone_blocks=blocks, kinds=list(rows.kinds[:l]))
