r"""Active-set Newton polishing of an interior-point solution.

An interior-point method stops at a duality gap ε; for a strongly convex objective its
forces are then only accurate to about √ε where a friction *cone* is active (the boundary is
curved), i.e. 1e-5–1e-6 of the largest force with Clarabel's defaults.  Polishing recovers
machine-precision forces the same way OSQP's ``polish`` does for QPs, extended to cones:

1. guess the active set from the IPM point g₀: linear inequalities C g ≤ d with small
   slack, and cones ‖Tᵢ g‖ ≤ cᵢᵀg on their boundary (a cone at its apex, gᵢ ≈ 0, is
   treated as the three equalities gᵢ = 0);
2. solve the KKT conditions of

       min ½ gᵀHg + qᵀg   s.t.  E g = e,  C_a g = d_a,  φᵢ(g) = ‖Tᵢ g‖ − cᵢᵀg = 0

   by Newton's method from g₀ (a least-squares KKT step, so redundant constraints are
   harmless), with multipliers initialised by least squares;
3. accept the polished point only if it converged, every multiplier of an inequality has
   the right sign (ν ≥ 0, κ ≥ 0 — the KKT certificate of optimality), every inactive
   constraint still holds and the objective did not increase; otherwise keep g₀.

All data are in the problem's scaled units.  The accepted point satisfies the KKT conditions
of the original problem to ~1e-12, so it is *the* optimum, independent of the solver.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ConicData", "polish"]


@dataclass
class ConicData:
    """min ½gᵀHg + qᵀg  s.t.  E g = e,  C g ≤ d,  ‖T_k g‖ ≤ c_kᵀ g  (k over cones)."""

    H: np.ndarray
    q: np.ndarray
    E: np.ndarray
    e: np.ndarray
    C: np.ndarray
    d: np.ndarray
    cones: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    cone_blocks: list[np.ndarray] = field(default_factory=list)  # variable indices of cone k
    kinds: list[str] = field(default_factory=list)  # family of each row of C

    def objective(self, g: np.ndarray) -> float:
        """½gᵀHg + qᵀg."""
        return float(0.5 * g @ self.H @ g + self.q @ g)

    def max_violation(self, g: np.ndarray) -> float:
        """Largest violation of any constraint at g (0 when feasible)."""
        v = [float(np.max(np.abs(self.E @ g - self.e), initial=0.0))]
        if len(self.d):
            v.append(np.max(self.C @ g - self.d))
        for T, c in self.cones:
            v.append(np.linalg.norm(T @ g) - c @ g)
        return float(max(0.0, *v))


def _kkt(data: ConicData, g, act_lin, act_cone, apex):
    N = len(g)
    rows = [data.E]
    rhs = [data.E @ g - data.e]
    if act_lin.size:
        rows.append(data.C[act_lin])
        rhs.append(data.C[act_lin] @ g - data.d[act_lin])
    for k in apex:
        idx = data.cone_blocks[k]
        J = np.zeros((len(idx), N))
        J[np.arange(len(idx)), idx] = 1.0
        rows.append(J)
        rhs.append(g[idx])
    grads, hess = [], []
    for k in act_cone:
        T, c = data.cones[k]
        t = T @ g
        nt = np.linalg.norm(t)
        u = t / nt
        grads.append(T.T @ u - c)
        hess.append(T.T @ ((np.eye(len(t)) - np.outer(u, u)) / nt) @ T)
        rhs.append(np.array([nt - c @ g]))
    if grads:
        rows.append(np.array(grads))
    J = np.vstack(rows)
    return J, np.concatenate(rhs), hess


def polish(data: ConicData, g0: np.ndarray, *, act_tol: float = 1e-6, max_newton: int = 12,
           tol: float = 1e-13, passes: int = 3) -> tuple[np.ndarray, bool]:
    """Polish ``g0``; returns ``(g, polished)`` where ``polished`` says whether it was accepted."""
    g0 = np.asarray(g0, dtype=float)
    scale = max(1.0, float(np.max(np.abs(g0))))
    a_tol = act_tol * scale
    slack = data.d - data.C @ g0 if len(data.d) else np.zeros(0)
    act_lin = set(np.flatnonzero(slack < a_tol).tolist())
    act_cone, apex = set(), set()
    for k, (T, c) in enumerate(data.cones):
        gi = g0[data.cone_blocks[k]]
        if np.linalg.norm(gi) < a_tol:
            apex.add(k)
        elif c @ g0 - np.linalg.norm(T @ g0) < a_tol:
            act_cone.add(k)
    f0 = data.objective(g0)
    for _ in range(passes):
        g, mult = _newton(data, g0, np.array(sorted(act_lin), dtype=int),
                                  sorted(act_cone), sorted(apex), max_newton, tol * scale)
        if g is None:
            return g0, False
        nu, kappa = mult
        lin_sorted, cone_sorted = sorted(act_lin), sorted(act_cone)
        neg_lin = [i for i, v in zip(lin_sorted, nu) if v < -1e-9 * scale]
        neg_cone = [k for k, v in zip(cone_sorted, kappa) if v < -1e-9 * scale]
        viol_lin = set(np.flatnonzero(data.C @ g - data.d > 1e-11 * scale).tolist()) - act_lin if len(data.d) else set()
        viol_cone = {k for k, (T, c) in enumerate(data.cones)
                     if k not in act_cone and k not in apex
                     and np.linalg.norm(T @ g) - c @ g > 1e-11 * scale}
        if not (neg_lin or neg_cone or viol_lin or viol_cone):
            if data.objective(g) <= f0 + 1e-9 * max(1.0, abs(f0)) and data.max_violation(g) <= 1e-10 * scale:
                return g, True
            return g0, False
        act_lin = (act_lin - set(neg_lin)) | viol_lin
        act_cone = (act_cone - set(neg_cone)) | viol_cone
    return g0, False


def _newton(data: ConicData, g0, act_lin, act_cone, apex, max_newton, tol):
    g = g0.copy()
    N = len(g)
    mult = None
    for it in range(max_newton + 1):
        J, r_c, hess = _kkt(data, g, act_lin, act_cone, apex)
        grad = data.H @ g + data.q
        if mult is None:  # least-squares multipliers at the starting point
            mult = np.linalg.lstsq(J.T, -grad, rcond=None)[0]
        r_g = grad + J.T @ mult
        if np.max(np.abs(r_g)) < tol and np.max(np.abs(r_c), initial=0.0) < tol:
            break
        if it == max_newton:
            return None, (None, None)
        ncone = len(act_cone)
        Hl = data.H.copy()
        if ncone:
            kap = mult[len(mult) - ncone:]
            for k_val, Hk in zip(kap, hess):
                Hl = Hl + k_val * Hk
        m = J.shape[0]
        K = np.block([[Hl, J.T], [J, np.zeros((m, m))]])
        step = np.linalg.lstsq(K, -np.concatenate([r_g, r_c]), rcond=None)[0]
        g = g + step[:N]
        mult = mult + step[N:]
        if not np.all(np.isfinite(g)):
            return None, (None, None)
    n_eq = data.E.shape[0]
    n_lin = len(act_lin)
    n_apex = sum(len(data.cone_blocks[k]) for k in apex)
    nu = mult[n_eq:n_eq + n_lin]
    kappa = mult[n_eq + n_lin + n_apex:]
    return g, (nu, kappa)
