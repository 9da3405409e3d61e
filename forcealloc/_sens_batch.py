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
* the objective ½GᵀQG + pᵀG: ∇ = Q_ff G + p_f + Q_f,fixed G_fixed, ∇² = Q_ff.

The active-set logic (which rows are active, apex feet, multipliers, the checks of the
implicit-function theorem) is the one :func:`forcealloc.sensitivity` runs
(:func:`~forcealloc.sensitivity._kkt_point`); the KKT systems of all samples are padded to
one size (padded unknowns carry an identity block and a zero right-hand side) and solved by
one batched LAPACK call.  The tests hold this to the CasADi path sample by sample.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SharedPieces"]


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class SharedPieces:
    """The shared quadratic statement at one stance and answer, numerically: rows g ≤ 0 with
    their kinds, gradients and θ-derivatives, the equalities, the objective's gradient, and
    :meth:`kkt` for the Hessian and mixed derivatives at given multipliers."""

    def __init__(self, stance, forces, friction: str, enforces, options):
        from .objective import quadratic_objective

        n = stance.n
        free = list(stance.free)
        m = len(free)
        self.n, self.m, self.free = n, m, free
        self.off = {"load": 0, "positions": 6, "mu": 6 + 3 * n, "fz_min": 6 + 4 * n,
                    "fz_max": 6 + 5 * n, "tangential": 6 + 6 * n, "previous": 6 + 8 * n}
        self.n_theta = 6 + 11 * n
        F = np.asarray(forces, dtype=float)
        G = F[free].reshape(-1)
        P, R = stance.positions, stance.frames
        # equalities
        Je = np.zeros((6, 3 * m))
        Ge = np.zeros((6, self.n_theta))
        Ge[:, :6] = np.eye(6)
        ev = stance.wrench + np.concatenate([F.sum(axis=0), np.cross(P, F).sum(axis=0)])
        sk = np.zeros((n, 3, 3))                        # −[f_i]× for every contact
        sk[:, 0, 1], sk[:, 0, 2], sk[:, 1, 2] = F[:, 2], -F[:, 1], F[:, 0]
        sk[:, 1, 0], sk[:, 2, 0], sk[:, 2, 1] = -F[:, 2], F[:, 1], -F[:, 0]
        o = self.off["positions"]
        Ge[3:, o:o + 3 * n] = sk.transpose(1, 0, 2).reshape(3, 3 * n)
        eye = np.eye(3)
        for k, i in enumerate(free):
            Je[:3, 3 * k:3 * k + 3] = eye
            Je[3:, 3 * k:3 * k + 3] = _skew(P[i])
        self.ev, self.Je, self.Ge = ev, Je, Ge
        # inequality rows: (kind, slot, gradient (3,), θ partials {col: value}, extra)
        rows, kinds, rv = [], [], []
        sq2 = math.sqrt(2.0)
        for k, i in enumerate(free):
            c = stance.contacts[i]
            name = c.name or f"c{i}"
            f = F[i]
            t1, t2, nn = R[i][:, 0], R[i][:, 1], R[i][:, 2]
            fn = float(nn @ f)
            mu_col = self.off["mu"] + i
            if "friction" in enforces and friction in ("pyramid", "outer_pyramid"):
                cf = 1.0 / sq2 if friction == "pyramid" else 1.0
                for a in (t1, -t1, t2, -t2):
                    g = a - cf * c.mu * nn
                    rows.append(("lin", k, g, {mu_col: -cf * fn}, -cf * nn))
                    rv.append(float(g @ f))
                    kinds.append(("friction", name, "linear"))
            elif "friction" in enforces and friction == "cone":
                tf = np.array([t1 @ f, t2 @ f])
                nt = float(np.hypot(*tf))
                T = np.vstack([t1, t2])
                if nt > 0:
                    u = tf / nt
                    g = T.T @ u - c.mu * nn
                    hess = T.T @ (np.eye(2) - np.outer(u, u)) @ T / nt
                else:                          # the apex: no gradient (handled as f = 0)
                    g, hess = np.full(3, np.nan), None
                rows.append(("cone", k, g, {mu_col: -fn}, (-nn, hess)))
                rv.append(nt - c.mu * fn)
                kinds.append(("friction", name, "cone"))
        for k, i in enumerate(free):
            c = stance.contacts[i]
            name = c.name or f"c{i}"
            f = F[i]
            nn = R[i][:, 2]
            fn = float(nn @ f)
            if "normal_min" in enforces and math.isfinite(c.fz_min):
                rows.append(("lin", k, -nn, {self.off["fz_min"] + i: 1.0}, None))
                rv.append(c.fz_min - fn)
                kinds.append(("normal_min", name, "linear"))
            if "normal_max" in enforces and math.isfinite(c.fz_max):
                rows.append(("lin", k, nn, {self.off["fz_max"] + i: -1.0}, None))
                rv.append(fn - c.fz_max)
                kinds.append(("normal_max", name, "linear"))
            if "torque" in enforces and c.torque_map is not None and c.tau_max is not None:
                for j in range(c.torque_map.shape[0]):
                    if math.isfinite(c.tau_max[j]):
                        tj = np.asarray(c.torque_map[j], dtype=float)
                        for sgn in (1.0, -1.0):
                            rows.append(("lin", k, sgn * tj, {}, None))
                            rv.append(float(sgn * tj @ f) - c.tau_max[j])
                            kinds.append(("torque", name, "linear"))
        self.rows, self.kinds, self.rv = rows, kinds, np.array(rv)
        Jr = np.zeros((len(rows), 3 * m))
        for r, (_, k, g, _, _) in enumerate(rows):
            Jr[r, 3 * k:3 * k + 3] = g
        self.Jr = Jr
        if "Q" in options or "p" in options:
            Q, p, _ = quadratic_objective(stance, {k: options[k] for k in ("Q", "p") if k in options})
            cols = np.array([3 * i + a for i in free for a in range(3)], dtype=int)
            self.Qff = Q[np.ix_(cols, cols)]
            self.grad = Q[cols] @ F.reshape(-1) + p[cols]
        else:                                           # the default Q = I, p = 0
            self.Qff, self.grad = np.eye(3 * m), G.copy()
        self.G = G

    def kkt(self, point):
        """(∇²L, ∂²L/∂G∂θ, ∂g_act/∂θ, ∂L/∂θ) at the multipliers of ``point`` (rows in its
        order: equalities, apex rows, active rows)."""
        m3 = 3 * self.m
        H = self.Qff.copy()
        Lxt = np.zeros((m3, self.n_theta))
        nu = point.nu
        nu_m = nu[3:6]
        for k, i in enumerate(self.free):
            c0 = self.off["positions"] + 3 * i
            Lxt[3 * k:3 * k + 3, c0:c0 + 3] += _skew(nu_m)
        n_apex = 3 * len(point.apex)
        Gt = [self.Ge, np.zeros((n_apex, self.n_theta))]
        for j, v in zip(point.active, point.mult):
            kind, k, _, partial, extra = self.rows[j]
            row = np.zeros(self.n_theta)
            for col, val in partial.items():
                row[col] = val
            Gt.append(row[None])
            if kind == "lin" and extra is not None:
                col = next(iter(partial))
                Lxt[3 * k:3 * k + 3, col] += v * extra
            elif kind == "cone":
                dmu, hess = extra
                H[3 * k:3 * k + 3, 3 * k:3 * k + 3] += v * hess
                col = next(iter(partial))
                Lxt[3 * k:3 * k + 3, col] += v * dmu
        Gt = np.vstack(Gt)
        return H, Lxt, Gt, nu @ Gt
