"""``required_friction``: the least friction with which a stance can be held at all.

For a stance with friction coefficients μᵢ, find the smallest common scale λ ≥ 0 such that
some distribution G satisfies equilibrium, the normal bounds, the torque limits and

    cone      ‖(t1ᵢ·fᵢ, t2ᵢ·fᵢ)‖ ≤ λ μᵢ nᵢ·fᵢ        or
    pyramid   |t_kᵢ·fᵢ| ≤ λ (μᵢ/√2) nᵢ·fᵢ,

and that distribution (the minimum-norm one at λ).  The returned λ is always certified: it is
the friction the returned distribution itself needs (max over contacts of its tangential
need over μᵢ nᵢ·fᵢ), and that distribution is checked against every other constraint; a
solver failure during the bisection counts as "not feasible", so λ can only err upwards, by
at most the final bracket width.  The feasible set grows monotonically
with λ, so λ is found by bisection on a parametrised feasibility problem (each step a re-solve
of one compiled CVXPY problem).  The bracket comes from a frictionless solve: its forces'
own friction ratios bound λ from above; λ = 0 is tested first.  When even unlimited friction
cannot hold the stance the result is ``infeasible`` and says which family is to blame
(torque limits, or the geometry / normal bounds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ProblemError, SolverError
from .solution import FEASIBILITY_RTOL, violations
from .stance import Stance, grasp_matrix

__all__ = ["required_friction", "FrictionRequirement"]


@dataclass(frozen=True, eq=False)
class FrictionRequirement:
    """Result of :func:`required_friction`.

    Attributes
    ----------
    mu:
        λ · max μᵢ — the smallest ground friction coefficient that holds the stance when all
        contacts share one μ (NaN when infeasible for any friction).
    scale:
        λ, the factor on every contact's μ.
    mu_per_contact:
        (n,) λ μᵢ.
    forces:
        (n, 3) a distribution feasible at λ (the minimum-norm one), NaN when infeasible.
    status:
        ``"optimal"`` or ``"infeasible"``.
    cone:
        ``"exact"`` or ``"pyramid"``.
    message:
        Why, when infeasible.
    """

    mu: float
    scale: float
    mu_per_contact: np.ndarray
    forces: np.ndarray
    status: str
    cone: str
    message: str = ""
    iterations: int = 0
    stance: Stance | None = field(default=None, repr=False)

    def __float__(self) -> float:
        return float(self.mu)

    def explain(self) -> str:
        if self.status != "optimal":
            return self.message
        return (f"it needs friction mu >= {self.mu:.6g} ({self.cone} cone; "
                f"{self.scale:.4g} x the given mu)")


def _achieved_scale(stance: Stance, forces: np.ndarray, friction: str) -> float:
    """max over free contacts of (friction need)/(μᵢ): the λ this distribution really needs."""
    loc = stance.local_forces(forces)[stance.free]
    mus = stance.mu[stance.free]
    if friction == "cone":
        ft, coef = np.hypot(loc[:, 0], loc[:, 1]), mus
    else:
        ft, coef = np.max(np.abs(loc[:, :2]), axis=1), mus / math.sqrt(2.0)
    # a foot carrying less than the feasibility tolerance is unloaded (at the cone's apex):
    # the ratio of two numerical zeros is noise, not a friction need
    unloaded = np.linalg.norm(loc, axis=1) <= FEASIBILITY_RTOL * stance.scale()
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(unloaded, 0.0, np.where(loc[:, 2] > 0, ft / (coef * loc[:, 2]), np.inf))
    return float(np.max(r)) if r.size else 0.0


def _feasible(stance: Stance, shape, sigma, lam, L, q, friction):
    """(forces, λ they need) of a verified distribution feasible at scale λ, or None."""
    from forcealloc.formulations import _cvxpy as C

    try:
        status, forces, _ = C.solve_parametric(stance, shape, "CLARABEL", None, mu_scale=lam,
                                               L=L, q=q, sigma=sigma, polish_result=False)
    except SolverError:
        # a numerical failure right at the feasibility boundary: not a *verified* feasible
        # point, so the bisection treats it as infeasible (its upper end stays certified)
        return None
    if status != "optimal" or forces is None:
        return None
    viol = violations(stance, forces, friction="none", contacts=stance.free)
    tol = 10 * FEASIBILITY_RTOL * sigma
    if any(v > tol for k, v in viol.items() if k != "count"):
        return None
    if friction == "none":
        return forces, math.inf
    need = _achieved_scale(stance, forces, friction)
    if need > lam * (1 + 1e-5) + 1e-9:
        return None
    return forces, need


def required_friction(stance: Stance, cone: str = "exact", *, rtol: float = 1e-7,
                      max_iter: int = 200) -> FrictionRequirement:
    """The smallest friction (common scale λ on every μᵢ) with a feasible distribution.

    Parameters
    ----------
    stance:
        The stance; fixed contacts are imposed, normal bounds and torque limits honoured.
    cone:
        ``"exact"`` (Coulomb cone) or ``"pyramid"`` (inscribed pyramid, μ/√2 per axis).
    rtol:
        Relative width of the final bisection bracket.

    Returns
    -------
    FrictionRequirement
        ``.mu`` (float(result) too), ``.forces``, ``.status``.
    """
    if not isinstance(stance, Stance):
        raise ProblemError(f"required_friction() takes an fa.Stance, got {type(stance).__name__}")
    if cone not in ("exact", "pyramid"):
        raise ProblemError(f"cone must be 'exact' or 'pyramid', got {cone!r}")
    from forcealloc.formulations import _cvxpy as C

    friction = "cone" if cone == "exact" else "pyramid"
    sigma = stance.scale()
    m3 = 3 * len(stance.free)
    L, q = np.eye(m3), np.zeros(m3)
    nan = np.full((stance.n, 3), np.nan)
    mus = stance.mu

    def result(lam, forces, status="optimal", message="", it=0):
        return FrictionRequirement(mu=lam * float(np.max(mus)) if math.isfinite(lam) else math.nan,
                                   scale=lam, mu_per_contact=lam * mus,
                                   forces=forces, status=status, cone=cone, message=message,
                                   iterations=it, stance=stance)

    free_shape = C.Shape.of(stance, None, "quad")
    f0 = _feasible(stance, free_shape, sigma, 1.0, L, q, "none")
    if f0 is None:
        Af = grasp_matrix(stance.positions[stance.free])
        rank = int(np.linalg.matrix_rank(Af, tol=1e-9 * max(1.0, float(np.max(np.abs(Af))))))
        Wt = stance.reduced_load()
        g = np.linalg.lstsq(Af, -Wt, rcond=None)[0]
        if rank < 6 and np.max(np.abs(Af @ g + Wt)) > 1e-9 * sigma:
            return result(math.nan, nan, "infeasible", (
                f"infeasible for any friction: the contacts are collinear or too few (grasp matrix "
                f"rank {rank} < 6) and the load has a component they cannot balance (e.g. a moment "
                "about the line through the feet); add a contact off that line"))
        untorqued = stance.replace(contacts=tuple(c.replace(tau_max=None) for c in stance.contacts))
        why = ("the torque limits cannot deliver the load (it is feasible without them)"
               if _feasible(untorqued, C.Shape.of(untorqued, None, "quad"), sigma, 1.0, L, q, "none")
               is not None else
               "the contact geometry and normal bounds cannot carry the load (e.g. the load "
               "line falls outside the support polygon, or the contacts are too few or collinear)")
        return result(math.nan, nan, "infeasible", "infeasible for any friction: " + why)
    shape = C.Shape.of(stance, friction, "quad")
    it = 1
    zero = _feasible(stance, shape, sigma, 0.0, L, q, friction)
    it += 1
    if zero is not None and zero[1] <= 0.0:
        return result(0.0, zero[0], it=it)
    # upper bracket: what the frictionless distribution itself needs
    hi = _achieved_scale(stance, f0[0], friction)
    hi = hi * (1 + 1e-6) + 1e-12 if math.isfinite(hi) else 1.0
    best = _feasible(stance, shape, sigma, hi, L, q, friction)
    it += 1
    while best is None:
        hi *= 2.0
        if hi > 1e9 or it > max_iter:
            return result(math.nan, nan, "infeasible",
                          "no finite friction found to hold the stance (the friction cones "
                          "only admit it in the limit)", it)
        best = _feasible(stance, shape, sigma, hi, L, q, friction)
        it += 1
    g_best, need_best = best
    lo, hi = 0.0, min(hi, need_best)
    while hi - lo > rtol * hi and hi > 1e-10 and it < max_iter:
        mid = 0.5 * (lo + hi)
        got = _feasible(stance, shape, sigma, mid, L, q, friction)
        it += 1
        if got is None:
            lo = mid
        else:
            hi = mid
            if got[1] < need_best:  # the distribution's *own* need: a certified value
                g_best, need_best = got
    return result(need_best if need_best > 1e-10 else 0.0, g_best, it=it)
