r"""The one constraint builder: every constraint family of a stance, per contact, over a batch.

All forces are non-dimensional, g = G_free / σ with σ = :meth:`~forcealloc.Stance.scale`, and
only the *free* contacts carry variables (fixed ones are in the load W̃ = W + A_fixed G_fixed,
Chen eq. 14).  The families (``docs/conventions.md``):

=============  ==========================================================================
equilibrium    A g = b,  A = Chen's grasp matrix of the free contacts (6 × 3m), b = −W̃/σ
friction       the contact's friction model (:mod:`forcealloc.friction_models`):
               cone:     (a μᵢ nᵢ·gᵢ, c t1ᵢ·gᵢ, c t2ᵢ·gᵢ) ∈ Q³
               pyramids: c d_k·(t1ᵢ·gᵢ, t2ᵢ·gᵢ) − a (μᵢ/δ) nᵢ·gᵢ ≤ 0 (inscribed: ±t1, ±t2,
               δ = √2; outer: δ = 1; any polyhedral model: its faces d_k)
normal_min     −nᵢ·gᵢ ≤ −fz_minᵢ/σ                 (finite bounds only)
normal_max     nᵢ·gᵢ ≤ fz_maxᵢ/σ                   (finite bounds only)
torque         ±T_kᵢ gᵢ ≤ τ_kᵢ/σ                   (finite limits only)
=============  ==========================================================================

The coefficients a, c (default 1) scale the friction model without ill-conditioning:
:func:`forcealloc.required_friction` tests the friction scale λ with a = λ/(1 + λ),
c = 1/(1 + λ), which stays O(1) from λ = 0 (no friction) to λ = ∞ (f_n ≥ 0 only).  Each
contact's friction rows are divided by c + aμᵢ (cone) or c + aμᵢ/δ (polyhedral) — the same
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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ProblemError
from ..friction_models import friction_model
from .polish import ConicData

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from ..batch import StanceBatch
    from ..friction_models import FrictionModel

__all__ = ["Rows", "equilibrium", "friction_coefficients", "inequality_rows", "nullspace",
           "nullspace_svd", "reduce", "to_conic", "FAMILIES"]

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


def equilibrium(batch: StanceBatch) -> tuple[np.ndarray, np.ndarray]:
    """(A (B, 6, 3m), b (B, 6)): A g = b with g = G_free/σ and b = −W̃/σ."""
    return batch.grasp(), equilibrium_rhs(batch)


def equilibrium_rhs(batch: StanceBatch) -> np.ndarray:
    """b (B, 6) of :func:`equilibrium` alone (the structured IPM builds A from the positions)."""
    return -batch.load / batch.sigma[:, None]


def _coef(value, shape) -> np.ndarray | float:
    if value is None:
        return 1.0
    return np.broadcast_to(np.asarray(value, dtype=float), shape)


def friction_coefficients(batch: StanceBatch, friction: FrictionModel | str | None, *,
                          normal_coef: ArrayLike | None = None,
                          tangent_coef: ArrayLike | None = None,
                          normalize: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(kn, kt), each (B, m): the friction model of every contact as its rows
    ``kt · (tangential part) ≤ kn n·g`` (:mod:`forcealloc.friction_models`), i.e.
    kn = a κ(μ) (κ = μ for the cone, μ/δ for a polyhedral model) and kt = c, both divided by
    kt + kn when ``normalize`` (the same constraint, O(1) coefficients for any μ)."""
    model = friction_model(friction)
    B, m = batch.B, batch.m
    a = _coef(normal_coef, (B, m))
    c = _coef(tangent_coef, (B, m))
    kn = a * model.normal_coefficient(batch.mu)
    kt = np.broadcast_to(c, (B, m)).astype(float)
    if normalize:
        s = 1.0 / (kt + kn)
        kn, kt = kn * s, kt * s
    return np.asarray(kn, dtype=float), np.asarray(kt, dtype=float)


def inequality_rows(batch: StanceBatch, friction: FrictionModel | str | None, *,
                    normal_coef: ArrayLike | None = None, tangent_coef: ArrayLike | None = None,
                    normalize: bool = True) -> Rows:
    """The friction rows of the model ``friction`` (a :class:`~forcealloc.FrictionModel`,
    its registry name, or None for none), then the bound and torque rows of the batch
    (module docstring); ``normal_coef`` a and ``tangent_coef`` c broadcast to (B, m).
    ``normalize=False`` keeps the friction rows unscaled — for the friction-margin LP, whose
    margin is measured in force units on the rows as written."""
    model = friction_model(friction)
    if model.constrains and not model.conic:
        raise ProblemError(f"friction model {model.name!r} is not conic: the constraint builder "
                           "cannot state it (use its CasADi statement)")
    B, m = batch.B, batch.m
    sig = batch.sigma[:, None]
    R = batch.frames
    t1, t2, nrm = R[..., 0], R[..., 1], R[..., 2]             # (B, m, 3)
    ar = np.arange(m)
    lo, hi, K = ar[batch.lo], ar[batch.hi], batch.torque_row.size
    n_fl = model.linear_rows * m
    n_rows = n_fl + lo.size + hi.size + 2 * K + 3 * model.cone_blocks * m
    # every family written in place into one (B, R, 3) array (the concatenation of the pieces
    # was most of this function's time at 16 feet: measured)
    V = np.empty((B, n_rows, 3))
    h = np.zeros((B, n_rows))
    who, kinds = [], []
    o = 0
    if model.conic:
        kn, kt = friction_coefficients(batch, model, normal_coef=normal_coef,
                                       tangent_coef=tangent_coef, normalize=normalize)
        n_lin_total = n_rows - 3 * model.cone_blocks * m
        model.write_rows(V[:, :n_fl], V[:, n_lin_total:].reshape(B, m * model.cone_blocks, 3, 3),
                         kn, kt, t1, t2, nrm)
        who += [ar] * model.linear_rows
        kinds += ["friction"] * n_fl
        o = n_fl
    if lo.size:
        np.negative(nrm if lo.size == m else nrm[:, lo], out=V[:, o:o + lo.size])
        h[:, o:o + lo.size] = (-batch.fz_min / sig)[:, lo]
        who.append(lo)
        kinds += ["normal_min"] * lo.size
        o += lo.size
    if hi.size:
        V[:, o:o + hi.size] = nrm if hi.size == m else nrm[:, hi]
        h[:, o:o + hi.size] = (batch.fz_max / sig)[:, hi]
        who.append(hi)
        kinds += ["normal_max"] * hi.size
        o += hi.size
    if K:
        tm = batch.tau_max / sig
        V[:, o:o + K] = batch.torque_map
        np.negative(batch.torque_map, out=V[:, o + K:o + 2 * K])
        h[:, o:o + K] = tm
        h[:, o + K:o + 2 * K] = tm
        who += [batch.torque_row, batch.torque_row]
        kinds += ["torque"] * (2 * K)
        o += 2 * K
    n_lin = o
    n_soc = model.cone_blocks * m
    if n_soc:
        who.append(np.repeat(ar, 3))
        kinds += ["friction"] * (3 * m)
    contact = np.concatenate(who).astype(int) if who else np.zeros(0, dtype=int)
    return Rows(V=V, contact=contact, h=h, kinds=tuple(kinds), n_lin=n_lin, n_soc=n_soc)


def nullspace(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def nullspace_svd(A: np.ndarray, b: np.ndarray, *,
                  rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray, int, float]:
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
