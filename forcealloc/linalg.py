"""Row reduction: the general solution G = G0 + N x of a consistent linear system.

Chen et al. (2000, eqs. 20–24) and Cheng & Orin (1990) eliminate the equality constraints by
bringing [A | −W] to row-reduced echelon form, [I_r  Â_r] [G_b; G_r] + Ŵ_r = 0, so that the
basic variables G_b = −Ŵ_r − Â_r G_r are expressed by the free ones G_r:

    G = G0 + N x,    G0 = [−Ŵ_r; 0],   N = [−Â_r; I]   (rows permuted back to G's order).

:func:`row_reduce` does exactly that with *complete pivoting* (at every step the largest
remaining entry is the pivot), which is the numerically stable way to pick the basic
variables; the texts take the first columns as pivots, which yields the same solution set.
The rank is decided with a tolerance relative to the largest entry, so redundant equations
(Chen's nine-in-eight, eq. 11) are detected and dropped, and an inconsistent system is
reported instead of solved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RowReduction", "row_reduce", "horizontal_matrix", "horizontal_min_norm"]


@dataclass(frozen=True)
class RowReduction:
    """Result of :func:`row_reduce` for ``A G = b``.

    Attributes
    ----------
    G0:
        (k,) particular solution (free variables at 0).
    N:
        (k, k − rank) basis of the null space of A: every solution is G0 + N x.
    basic, free:
        Indices of the pivot (basic) and free variables.
    rank:
        Numerical rank of A.
    inconsistency:
        max |A G0 − b| over the rows found redundant: > 0 means no solution exists.
    """

    G0: np.ndarray
    N: np.ndarray
    basic: np.ndarray
    free: np.ndarray
    rank: int
    inconsistency: float

    @property
    def dim(self) -> int:
        """Number of free variables (dimension of the solution set)."""
        return self.N.shape[1]


def row_reduce(A: np.ndarray, b: np.ndarray, *, rtol: float = 1e-10) -> RowReduction:
    """RREF of ``[A | b]`` with complete pivoting; see the module docstring."""
    M = np.array(A, dtype=float, copy=True)
    rhs = np.array(b, dtype=float, copy=True).reshape(-1)
    rows, cols = M.shape
    if rhs.shape != (rows,):
        raise ValueError(f"b must have {rows} entries, got {rhs.shape}")
    scale = float(np.max(np.abs(M))) if M.size else 0.0
    tol = rtol * max(scale, 1.0) * max(rows, cols)
    pivots: list[int] = []
    r = 0
    avail = list(range(cols))
    while r < rows and avail:
        sub = np.abs(M[r:, avail])
        i, j = np.unravel_index(int(np.argmax(sub)), sub.shape)
        if sub[i, j] <= tol:
            break
        pr, pc = r + int(i), avail[int(j)]
        M[[r, pr]] = M[[pr, r]]
        rhs[[r, pr]] = rhs[[pr, r]]
        piv = M[r, pc]
        M[r] /= piv
        rhs[r] /= piv
        others = np.arange(rows) != r
        f = M[others, pc].copy()
        M[others] -= np.outer(f, M[r])
        rhs[others] -= f * rhs[r]
        pivots.append(pc)
        avail.remove(pc)
        r += 1
    rank = r
    free = np.array(sorted(avail), dtype=int)
    basic = np.array(pivots, dtype=int)
    G0 = np.zeros(cols)
    G0[basic] = rhs[:rank]
    N = np.zeros((cols, len(free)))
    for k, c in enumerate(free):
        N[c, k] = 1.0
        N[basic, k] = -M[:rank, c]
    inconsistency = float(np.max(np.abs(rhs[rank:]))) if rank < rows else 0.0
    rhs_scale = max(1.0, float(np.max(np.abs(b)))) if np.size(b) else 1.0
    if inconsistency <= 1e3 * tol * rhs_scale:
        inconsistency = 0.0
    return RowReduction(G0=G0, N=N, basic=basic, free=free, rank=rank, inconsistency=inconsistency)


def horizontal_matrix(positions: np.ndarray) -> np.ndarray:
    """(3, 2n) map from level-ground tangential forces [f_x1, f_y1, …] to (Σ f_x, Σ f_y,
    Σ x f_y − y f_x): the horizontal subsystem (F_x, F_y, M_z) of Chen's eq. (1); batched,
    (…, n, 3) positions → (…, 3, 2n)."""
    P = _points(positions)
    H = np.zeros(P.shape[:-2] + (3, 2 * P.shape[-2]))
    H[..., 0, 0::2] = 1.0
    H[..., 1, 1::2] = 1.0
    H[..., 2, 0::2] = -P[..., 1]
    H[..., 2, 1::2] = P[..., 0]
    return H


def _min_norm(H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """pinv(H) @ rhs over a batch: (…, r, c), (…, r) → (…, c).  A zero column of H (a leg
    not in contact) gets a zero entry (up to the SVD's round-off, which the callers clear):
    the pseudo-inverse of [H_s 0] is [pinv(H_s); 0]."""
    return (np.linalg.pinv(H) @ rhs[..., None])[..., 0]


def _points(positions) -> np.ndarray:
    """Positions as a float (…, n, 3) array (a flat [x1, y1, z1, …] as (n, 3))."""
    P = np.asarray(positions, dtype=float)
    return P.reshape(P.shape[:-2] + (-1, 3)) if P.ndim >= 2 else P.reshape(-1, 3)


def _feet(positions, wrench, support):
    P = _points(positions)
    W = np.asarray(wrench, dtype=float)
    on = np.ones(P.shape[:-1]) if support is None else np.asarray(support, dtype=float)
    return P, W, on


def horizontal_min_norm(positions: np.ndarray, wrench: np.ndarray,
                        support: np.ndarray | None = None) -> np.ndarray:
    """(n, 2) minimum-norm tangential forces balancing (F_x, F_y, M_z) of the load ``wrench``;
    batched: positions (…, n, 3), wrench (…, 6), ``support`` (…, n) bool (a foot not in
    contact gets zero) → (…, n, 2)."""
    P, W, on = _feet(positions, wrench, support)
    H = horizontal_matrix(P) * np.repeat(on, 2, axis=-1)[..., None, :]    # no column off-ground
    rhs = -np.stack([W[..., 0], W[..., 1], W[..., 5]], axis=-1)
    return _min_norm(H, rhs).reshape(P.shape[:-1] + (2,)) * on[..., None]


def driving_min_norm(positions: np.ndarray, wrench: np.ndarray,
                     support: np.ndarray | None = None) -> np.ndarray:
    """(n, 2) tangential forces along the body x axis only (f_y = 0): the minimum-norm f_x
    balancing (F_x, M_z) of the load — a pantograph that drives along x (Jung & Baek eq. 10's
    |f_x|).  F_y is left to the load: it is zero when every leg moves in a vertical x–z plane.
    Batched as :func:`horizontal_min_norm`."""
    P, W, on = _feet(positions, wrench, support)
    H = np.stack([on, -P[..., 1] * on], axis=-2)                 # (…, 2, n)
    out = np.zeros(P.shape[:-1] + (2,))
    out[..., 0] = _min_norm(H, -np.stack([W[..., 0], W[..., 5]], axis=-1)) * on
    return out
