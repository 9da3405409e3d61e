r"""Fast path of ``lp_pyramid``, ``qp_pyramid`` and ``socp_cone``: a whole batch at once.

The declarative CVXPY statement in :mod:`._cvxpy` stays the single source of truth; this
module writes *the same problem* — same variables g = G/σ over the free contacts, same
constraint families, same σ — for a :class:`~forcealloc.batch.StanceBatch` of B stances as
stacked arrays, and solves them with the batched interior-point method of :mod:`._ipm`.

Reduction (Cheng & Orin 1990; Chen et al. 2000 eqs. 20–24, with an orthonormal basis):
the equalities A g = b (A: 6 × 3m grasp matrix of the free contacts, b = −W̃/σ) are
eliminated with the complete QR factorisation Aᵀ = [Q₁ Q₂] [R; 0],

    g = g₀ + Z u,    g₀ = Q₁ R⁻ᵀ b (minimum norm),   Z = Q₂ (orthonormal null-space basis),

so each problem keeps k = 3m − 6 variables (+1 for the LP margin) and only inequalities:

* ``pyramid`` (per contact i, k = 1, 2):  ±t_kᵢ·gᵢ − (μᵢ/√2) nᵢ·gᵢ (+ s) ≤ 0
* ``cone``:  (μᵢ nᵢ·gᵢ, t1ᵢ·gᵢ, t2ᵢ·gᵢ) ∈ Q³
* bounds  −nᵢ·gᵢ ≤ −fz_minᵢ/σ,  nᵢ·gᵢ ≤ fz_maxᵢ/σ (finite ones);  torque  ±T_k gᵢ ≤ τ_k/σ;
* objective ``quad``: ½ gᵀQ_ff g + qᵀg, q = (p_f + Q_f,fixed G_fixed)/σ  (Q, p options as in
  :func:`forcealloc.objective.quadratic_objective`); ``margin``: maximise s ≥ 0.

Stances whose free contacts do not span the six equilibrium equations (rank A < 6:
collinear feet, fewer than three contacts), every sample the IPM neither solves to its
tolerance nor proves infeasible, and (for the QP/SOCP) every optimum whose active-set polish
is not certified, come back as ``fallback`` and are solved on the declarative
path by ``solve_cycle`` — so the statuses are the declarative ones by construction where the
fast path is unsure.  Continuity against ``Stance.previous`` (``w_c``) couples consecutive
samples and is never batched.
"""

from __future__ import annotations

import math

import numpy as np

from forcealloc.batch import BatchResult, StanceBatch

from forcealloc.conic import ipm as _ipm
from forcealloc.conic.build import equilibrium, inequality_rows, nullspace, reduce
from forcealloc.objective import batch_physical_quadratic, free_quadratic

SOLVER = "forcealloc-ipm"
SQRT2 = math.sqrt(2.0)


def build(batch: StanceBatch, friction: str, objective: str, options) -> dict:
    """The reduced cone QPs of the batch (module docstring) and what maps u back to forces:
    the constraint rows of :mod:`forcealloc.conic.build` (the builder every path shares), the
    equalities eliminated by its complete-QR null space."""
    A, b = equilibrium(batch)
    g0, Z, rank_ok = nullspace(A, b)
    margin = objective == "margin"
    # the margin LP measures its margin in force units on the rows as written: no row scaling
    rows = inequality_rows(batch, friction, normalize=not margin)
    Gred, hred = reduce(rows, g0, Z)
    nl, q = rows.n_lin, rows.n_soc
    lin_friction_rows = sum(1 for kd in rows.kinds[:nl] if kd == "friction")   # they come first
    B, k = batch.B, Z.shape[2]
    if margin:
        n_rows = Gred.shape[1] + 1
        Gu = np.zeros((B, n_rows, k + 1))
        Gu[:, :nl, :k] = Gred[:, :nl]
        Gu[:, :lin_friction_rows, k] = 1.0                    # pyramid rows: … + s ≤ 0
        Gu[:, nl, k] = -1.0                                   # −s ≤ 0
        Gu[:, nl + 1:, :k] = Gred[:, nl:]
        hu = np.zeros((B, n_rows))
        hu[:, :nl] = hred[:, :nl]
        hu[:, nl + 1:] = hred[:, nl:]
        P = np.zeros((B, k + 1, k + 1))
        c = np.zeros((B, k + 1))
        c[:, k] = -1.0
        nl += 1
    else:
        Gu, hu = Gred, hred
        Hf, qv = free_quadratic(batch, options)
        P = np.swapaxes(Z, 1, 2) @ Hf @ Z
        c = np.einsum("bik,bi->bk", Z, g0 @ Hf.T + qv)
    return {"prob": _ipm.BatchConeQP(P=P, c=c, G=Gu, h=hu, n_lin=nl, n_soc=q), "g0": g0, "Z": Z,
            "rank_ok": rank_ok, "k": k}


def solve_batch(batch: StanceBatch, friction: str, objective: str, options) -> BatchResult:
    """Solve the batch; rows the IPM cannot certify come back as ``fallback``."""
    B = batch.B
    out = BatchResult.empty(batch, SOLVER)
    if 3 * batch.m <= 6:                                     # no freedom left: the reference path
        return out
    status, forces, obj = out.status, out.forces, out.objective
    d = build(batch, friction, objective, options)
    res = _ipm.solve_batch(d["prob"], polish=objective == "quad")   # LP optima need not be unique
    k = d["k"]
    u = res.u[:, :k]
    g = d["g0"] + np.einsum("bik,bk->bi", d["Z"], u)
    free_forces = (g * batch.sigma[:, None]).reshape(B, batch.m, 3)
    opt = (res.status == _ipm.OPTIMAL) & d["rank_ok"]
    if objective == "quad":
        # an unpolished IPM point is only ~√gap accurate where a constraint is weakly active:
        # hand it to the declarative path rather than report forces 1e-5 off the optimum
        opt &= res.polished
    inf = (res.status == _ipm.INFEASIBLE) & d["rank_ok"]
    status[opt] = "optimal"
    status[inf] = "infeasible"
    forces[opt] = free_forces[opt]
    if objective == "margin":
        obj[opt] = res.u[opt, k] * batch.sigma[opt]
    else:
        obj[opt] = batch_physical_quadratic(batch, free_forces, options)[opt]
    out.extras = {"iterations": res.iterations, "polished": res.polished}
    out.certified = f"Farkas certificate ({SOLVER}, reduced problem)"
    return out
