r"""``min_torque`` — minimum joint torques inside the exact friction cone (CasADi).

Reference: X. Chen, K. Watanabe, K. Kiguchi, K. Izumi, "Optimal force distribution for the
legs of a quadruped robot", Machine Intelligence & Robotic Control 1(2) (1999/2000),
eq. (16) (the objective Σ τᵢᵀ qᵢ τᵢ) with the constraint families of eqs. (1)–(4).

Mathematics
-----------
Over G = [f_1; …; f_m] (free contacts; fixed ones moved into the load, Chen eq. 14), with
τᵢ = Tᵢ fᵢ the joint torques of leg i (Tᵢ = Jᵢᵀ Rᵢ, Chen eq. 31; ``Contact.torque_map``):

    minimise    Σᵢ τᵢᵀ qᵢ τᵢ = Σᵢ fᵢᵀ (Tᵢᵀ qᵢ Tᵢ) fᵢ                  (Chen eq. 16)
    subject to  A G + W̃ = 0                                          (Chen eq. 1)
                ‖(t1ᵢ·fᵢ, t2ᵢ·fᵢ)‖ ≤ μᵢ nᵢ·fᵢ                          (Chen eq. 2, exact cone)
                fz_minᵢ ≤ nᵢ·fᵢ ≤ fz_maxᵢ,  −τ_max ≤ Tᵢ fᵢ ≤ τ_max      (Chen eqs. 4, 3)

The problem is the SOCP of ``socp_cone`` with Chen's torque weighting as its Q (block
diagonal over the legs), so "minimum torque" and "minimum force" are two rows of one table.

Statement and solvers: in CasADi the cone is written as the smooth pair μ²(n·f)² − ‖f_t‖²
≥ 0, n·f ≥ max(fz_min, 0) — the same set — and solved by IPOPT (tol 1e-11), or CasADi's
``sqpmethod``.  The batched path (``solve_cycle``) is the structured interior-point method of
:mod:`forcealloc.conic.contact_ipm` on the cone form itself (per-stance blocks TᵢᵀqᵢTᵢ), with
its Farkas certificates; the tests hold the two to each other and to CVXPY.  The blocks are
divided by their largest norm over the stance (the same minimiser, O(1) numbers), and the
problem is solved in σ-scaled forces.  ``Solution.objective`` is Σ τᵢᵀ qᵢ τᵢ in (N·m)².

Deviations: Chen's eq. (16) is f(G) = pᵀG + ½ GᵀQG with pᵀ = [τ̂₁ᵀJ₁ᵀ … τ̂ₙᵀJₙᵀ], τ̂ᵢ the
joint torques due to leg i's own weight and inertia; the torque maps here carry no leg
dynamics (a stance's load is the body's), so τ̂ᵢ = 0 and the linear term is dropped — with
leg masses it would shift each leg's optimum towards cancelling its own gravity torque, and
``qp_pyramid``/``socp_cone``'s ``p`` option states such a term.  The ½ is dropped too (the
same minimiser; ``Solution.objective`` is Σ τᵢᵀ qᵢ τᵢ).  Where a leg's Tᵢ is singular (a leg at a kinematic singularity) the objective
does not fix that leg's force along the null direction and the minimiser need not be
unique; a stance with a free contact without a torque map raises NotApplicable.

Options: ``q`` (joint weights: a scalar, (k,) diagonal or (k, k) PSD matrix for every leg of
k joints; default 1), ``solver_options`` (dict, passed to nlpsol).
"""

from __future__ import annotations

import numpy as np

from forcealloc.errors import NotApplicable, ProblemError
from forcealloc.stance import real_array
from forcealloc.registry import MethodSpec, register

from . import _casadi as K
from forcealloc.conic import dispatch
from ._casadi_method import CasadiMethod

NAME = "min_torque"
SOLVERS = ("IPOPT", "SQPMETHOD")
STATEMENT = K.Statement(friction="cone", objective="torque", equilibrium="exact")


def _q(options, k: int) -> np.ndarray:
    """The (k, k) joint weight matrix of a leg with k joints."""
    q = real_array(options.get("q", 1.0), "option q", what=NAME)
    if q.ndim == 0:
        q = q * np.eye(k)
    elif q.shape == (k,):
        q = np.diag(q)
    elif q.shape != (k, k):
        raise ProblemError(f"{NAME}: option q must be a scalar, ({k},) or ({k}, {k}) for legs "
                           f"of {k} joints, got shape {q.shape}")
    if not np.all(np.isfinite(q)) or not np.allclose(q, q.T):
        raise ProblemError(f"{NAME}: option q must be finite and symmetric")
    if np.linalg.eigvalsh(0.5 * (q + q.T)).min() < -1e-12 * max(1.0, np.abs(q).max()):
        raise ProblemError(f"{NAME}: option q must be positive semidefinite")
    return 0.5 * (q + q.T)


def torque_maps(batch) -> list[list[np.ndarray]]:
    """Per stance, the torque maps Tᵢ (kᵢ, 3) of its free contacts (NotApplicable without)."""
    maps = getattr(batch.stances, "torque_maps", None)
    if maps is not None:
        T = maps()
        if T is None:
            raise NotApplicable(f"{NAME} minimises joint torques τᵢ = Tᵢ fᵢ and the batch has no "
                                "torque_map; pass torque_map to from_arrays, or use socp_cone")
        return [[T[r, i] for i in batch.free_index[r]] for r in range(batch.B)]
    out = []
    for r, s in enumerate(batch.stances):
        row = []
        for i in batch.free_index[r]:
            c = s.contacts[i]
            if c.torque_map is None:
                raise NotApplicable(f"{NAME} minimises joint torques τᵢ = Tᵢ fᵢ; contact "
                                    f"{s.names[i]} has no torque_map (give every foot one, as "
                                    "fa.robots do, or use socp_cone)")
            row.append(np.asarray(c.torque_map, dtype=float))
        out.append(row)
    return out


def blocks(batch, options, normalise: bool = True) -> np.ndarray:
    """(B, m, 3, 3) Tᵢᵀ qᵢ Tᵢ per stance and free contact (over the stance's largest block
    norm when ``normalise``)."""
    maps = torque_maps(batch)
    ks = {T.shape[0] for row in maps for T in row}
    qs = {k: _q(options, k) for k in ks}
    if len(ks) == 1:                                   # one joint count: one einsum
        k = ks.pop()
        T = np.array(maps, dtype=float).reshape(batch.B, batch.m, k, 3)
        H = np.einsum("bmki,kl,bmlj->bmij", T, qs[k], T)
    else:
        H = np.array([[T.T @ qs[T.shape[0]] @ T for T in row] for row in maps])
    H = H.reshape(batch.B, batch.m, 3, 3)
    return normalised(H) if normalise else H


def normalised(H: np.ndarray) -> np.ndarray:
    """(B, m, 3, 3) blocks over each stance's largest block norm (the same minimiser)."""
    top = np.linalg.norm(H, ord=2, axis=(2, 3)).max(axis=1)
    return H / np.where(top > 0, top, 1.0)[:, None, None, None]


def torque_objective(H: np.ndarray, free_forces: np.ndarray) -> np.ndarray:
    """(B,) Σᵢ fᵢᵀ Hᵢ fᵢ of (B, m, 3) forces with unnormalised blocks H."""
    return np.einsum("bmi,bmij,bmj->b", free_forces, H, free_forces)


def _weights(options) -> dict:
    return {}


METHOD = CasadiMethod(NAME, STATEMENT, SOLVERS, "IPOPT", _weights, hessian=blocks)


#: A free foot whose force IPOPT leaves below this fraction of σ is at the cone's apex.
APEX = 1e-4
#: The apex re-solve is kept when its objective is within APEX_SLACK · |Δ|/σ (relative) of
#: the first answer's, Δ the forces it zeroed (the first answer's own cone violation).
APEX_SLACK = 100.0


def solve(stance, solver, options):
    """The minimum-torque problem of one stance through CasADi (module docstring).

    The squared cone μ²f_n² − ‖f_t‖² ≥ 0 loses its gradient at the apex f = 0, where IPOPT
    stops ~√tol short (10⁻³ N tangential on an unloaded foot at σ = 250 N): a foot left within
    ``APEX`` σ of zero (with fz_min ≤ 0) is fixed at zero and the stance solved again; the
    second answer is kept when it is optimal and no more than ``APEX_SLACK`` |Δ|/σ (relative)
    above the first, which was that much outside the cone (the tests hold both paths to the
    cone SOCP in CVXPY)."""
    from forcealloc.batch import group

    b = group([stance])[0]
    H = blocks(b, options, normalise=False)
    raw = METHOD.solve(stance, solver, options)

    def objective(r):
        F = np.asarray(r.forces)[b.free_index[0]][None]
        return float(torque_objective(H, F)[0])

    if raw.forces is None:
        return raw
    raw.objective = objective(raw)
    F = np.asarray(raw.forces)[b.free_index[0]]
    zero = (np.linalg.norm(F, axis=1) <= APEX * b.sigma[0]) & (b.fz_min[0] <= 0)
    if zero.any() and not zero.all():
        again = METHOD.solve(stance, solver, options, zero=zero)
        if again.status == "optimal" and again.forces is not None:
            again.objective = objective(again)
            # the first answer leaves the cone by up to |Δ| (the zeroed forces) and may be a
            # hair better for it: accept what costs no more than that first-order slack
            slack = APEX_SLACK * np.linalg.norm(F[zero]) / b.sigma[0]
            if again.objective <= raw.objective * (1 + slack) + 1e-12:
                again.extras["apex"] = [stance.names[i] for i in np.asarray(b.free_index[0])[zero]]
                return again
    return raw


def batch(stance_batch, options):
    """The batch on the structured IPM (cone form, per-stance contact blocks); the stances it
    hands back (an ill-conditioned TᵀqT, an uncertified polish) go to the per-stance path."""
    H = blocks(stance_batch, options, normalise=False)
    res = dispatch.solve_batch(stance_batch, "cone", "quad", {}, blocks=normalised(H))
    ok = res.status == "optimal"
    res.objective[ok] = torque_objective(H, res.forces)[ok]
    return res


def codegen(contacts, directory, name, options):
    """C source for ``contacts`` legs of three joints (:func:`forcealloc.codegen`): the
    squared-cone NLP by CasADi's ``sqpmethod`` over ``qrqp``, torque maps as an input."""
    return METHOD.codegen(contacts, directory, name, options, "SQPMETHOD", q=_q(options, 3))


SPEC = register(MethodSpec(
    name=NAME, kind="SOCP", backend="casadi",
    reference="Chen et al. 2000 eq. (16) with eqs. (1)-(4)",
    friction="cone", solve=solve, default_solver="IPOPT", solvers=SOLVERS,
    options={"q": "joint weights: scalar, (k,) or (k, k) (default 1)",
             "solver_options": "dict of CasADi nlpsol options"},
    batch=batch, batch_solver=dispatch.SOLVER, batch_options=("q",),
    codegen=codegen,
    differentiable="program", symbolic=METHOD.program,
    summary="min Σ τᵢᵀ qᵢ τᵢ (τᵢ = Tᵢ fᵢ) inside the exact friction cone",
))
