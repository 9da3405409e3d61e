r"""The quadratic objective of the QP-family methods: parsing, checks and scaling, once.

``qp_pyramid``, ``socp_cone`` and ``chen_reduced_qp`` minimise, over all 3n force components
G = [f_1; …; f_n] (Chen eq. 16),

    ½ GᵀQG + pᵀG + ½ w_c ‖G − G_prev‖²

with the options ``Q`` (scalar, (3n,) diagonal or (3n, 3n) symmetric PSD; default I), ``p``
((3n,) or scalar; default 0) and ``w_c`` (≥ 0, the continuity weight against
``Stance.previous``; default 0).  The solvers see it over the free contacts' σ-scaled forces
g = G_free/σ (:func:`scaled_quadratic`), as ½‖L g‖² + qᵀg up to a constant, with
LᵀL = Q_ff + w_c I and q = (p_f + Q_f,fixed G_fixed − w_c G_prev,f)/σ.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from ._args import number
from .errors import ProblemError
from .stance import Stance, real_array

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from .batch import StanceBatch

__all__ = ["OPTIONS", "quadratic_objective", "physical_quadratic", "scaled_quadratic",
           "free_quadratic", "batch_physical_quadratic"]

#: The objective options and what they mean (for MethodSpec.options).
OPTIONS = {"Q": "objective Hessian (default I)", "p": "linear term (default 0)",
           "w_c": "continuity weight against Stance.previous (default 0)"}


def _array(value: Any, name: str) -> np.ndarray:
    a = real_array(value, name, what="objective")
    if not np.all(np.isfinite(a)):
        raise ProblemError(f"{name} must be finite (it has NaN or inf)")
    return a


def _square(value: Any, n3: int, name: str) -> np.ndarray:
    a = _array(value, name)
    if a.ndim == 0:
        a = float(a) * np.eye(n3)
    elif a.shape == (n3,):
        a = np.diag(a)
    if a.shape != (n3, n3):
        raise ProblemError(f"{name} must be a scalar, ({n3},) diagonal or ({n3}, {n3}) matrix, "
                           f"got shape {a.shape}")
    return a


def quadratic_objective(stance: Stance,
                        options: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, float]:
    """Parse the ``Q``, ``p``, ``w_c`` options into (Q, p, w_c) over all 3n components
    (module docstring); bad values raise :class:`~forcealloc.ProblemError` naming them."""
    n3 = 3 * stance.n
    Q = _square(options.get("Q", 1.0), n3, "Q")
    if not np.allclose(Q, Q.T, rtol=1e-10, atol=1e-12 * max(1.0, np.max(np.abs(Q)))):
        raise ProblemError("Q must be symmetric; pass (Q + Q.T) / 2")
    Q = 0.5 * (Q + Q.T)
    p = _array(options.get("p", np.zeros(n3)), "p")
    if p.ndim == 0:
        p = np.full(n3, float(p))
    if p.shape != (n3,):
        raise ProblemError(f"p must be a scalar or a ({n3},) vector (3 components per contact), "
                           f"got shape {p.shape}")
    w_c = number(options.get("w_c", 0.0), "w_c (continuity weight)", lo=0.0)
    if w_c > 0 and stance.previous is None:
        raise ProblemError("w_c > 0 needs Stance.previous (the previous sample's (n, 3) forces); "
                           "pass previous=... or set w_c=0")
    return Q, p, w_c


def physical_quadratic(stance: Stance, forces: np.ndarray, Q: np.ndarray, p: np.ndarray,
                       w_c: float) -> float:
    """½GᵀQG + pᵀG + ½w_c‖G − G_prev‖² of (n, 3) forces."""
    G = np.asarray(forces, dtype=float).reshape(-1)
    val = 0.5 * G @ Q @ G + p @ G
    if w_c:
        d = G - stance.previous.reshape(-1)
        val += 0.5 * w_c * d @ d
    return float(val)


def _check_psd(H: np.ndarray) -> np.ndarray:
    lam, V = np.linalg.eigh(H)
    if lam.size and lam.min() < -1e-9 * max(1.0, abs(lam.max())):
        raise ProblemError(f"Q must be positive semidefinite (smallest eigenvalue {lam.min():.3g})")
    return np.sqrt(np.clip(lam, 0.0, None))[:, None] * V.T


def scaled_quadratic(stance: Stance, sigma: float, Q: np.ndarray, p: np.ndarray,
                     w_c: float) -> tuple[np.ndarray, np.ndarray]:
    """(L, q) of the scaled objective over the free contacts (module docstring)."""
    free = stance.free
    cols = np.array([3 * i + k for i in free for k in range(3)], dtype=int)
    fixed_idx = np.array([3 * i + k for i in (stance.fixed or {}) for k in range(3)], dtype=int)
    Qf = Q[np.ix_(cols, cols)] + w_c * np.eye(len(cols))
    q = p[cols].copy()
    if fixed_idx.size:
        q += Q[np.ix_(cols, fixed_idx)] @ stance.fixed_forces().reshape(-1)[fixed_idx]
    if w_c:
        q -= w_c * stance.previous.reshape(-1)[cols]
    return _check_psd(Qf), q / sigma


def free_quadratic(batch: StanceBatch,
                   options: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(H (3m, 3m), q (B, 3m)) of ½gᵀHg + qᵀg over a batch's free contacts (σ-scaled), for
    the ``Q``/``p`` options (no ``w_c``: continuity chains samples and is never batched).
    The default Q = I, p = 0 couples nothing, so any batch will do; a given ``Q``/``p``
    needs a ``uniform`` batch (``solve_cycle`` groups by contacts then)."""
    if "Q" not in options and "p" not in options:
        return np.eye(3 * batch.m), np.zeros((batch.B, 3 * batch.m))
    Q, p, _ = quadratic_objective(batch.stances[0], {k: options[k] for k in ("Q", "p") if k in options})
    free = list(batch.free)
    cols = np.array([3 * i + k for i in free for k in range(3)], dtype=int)
    fixed = [i for i in range(batch.n) if i not in batch.free]
    fcols = np.array([3 * i + k for i in fixed for k in range(3)], dtype=int)
    Hf = Q[np.ix_(cols, cols)]
    _check_psd(Hf)
    q = np.broadcast_to(p[cols], (batch.B, len(cols))).copy()
    if fcols.size:
        q += batch.fixed_forces.reshape(batch.B, -1)[:, fcols] @ Q[np.ix_(cols, fcols)].T
    return Hf, q / batch.sigma[:, None]


def batch_physical_quadratic(batch: StanceBatch, free_forces: np.ndarray,
                             options: Mapping[str, Any]) -> np.ndarray:
    """(B,) ½GᵀQG + pᵀG over *all* contacts (fixed ones included) of a batch's (B, m, 3) free
    forces, as the declarative path reports it; ½‖G‖² = ½(‖G_free‖² + ‖G_fixed‖²) for the
    default Q = I, p = 0."""
    B = batch.B
    if "Q" not in options and "p" not in options:
        return 0.5 * (np.sum(free_forces.reshape(B, -1) ** 2, axis=1) + batch.fixed_sq)
    Q, p, _ = quadratic_objective(batch.stances[0], {k: options[k] for k in ("Q", "p") if k in options})
    G = batch.full_forces(free_forces).reshape(B, -1)
    return 0.5 * np.einsum("bi,ij,bj->b", G, Q, G) + G @ p
