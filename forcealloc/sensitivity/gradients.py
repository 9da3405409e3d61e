"""Gradients of a cycle's friction numbers: required μ (the arg-max rule over samples and
feet, :func:`required_mu_gradient`) and walkable μ (the friction threshold of the active sample,
:func:`walkable_mu_gradient`), with respect to the stance parameters and, through the gait, to
the gait's own parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from ..errors import NotApplicable
from ..stance import _Frozen, freeze_arrays
from .cycle import _Solved, _stance_term
from .kkt import _differentiate, sensitivity
from .program import PARAMETERS, NotDifferentiable, _wrt, shared_program

__all__ = ['required_mu_gradient', 'RequiredMuGradient', 'walkable_mu_gradient']


def _ratio_gradient(stance, forces, i):
    """(ratio r = ‖f_t‖/f_n of contact i, ∂r/∂f_i (3,) in the body frame)."""
    R = stance.frames[i]
    loc = R.T @ forces[i]
    ft = math.hypot(loc[0], loc[1])
    fn = loc[2]
    if ft == 0.0:
        raise NotDifferentiable(f"sensitivity: contact {stance.names[i]!r} carries no tangential "
                                "force: its friction ratio ‖f_t‖/f_n is not differentiable there")
    dloc = np.array([loc[0] / (ft * fn), loc[1] / (ft * fn), -ft / fn ** 2])
    return ft / fn, R @ dloc


@dataclass
class RequiredMuGradient(_Frozen):
    """∂(required μ)/∂θ of a solved cycle (:func:`required_mu_gradient`): the cycle's largest
    friction ratio sits at ``sample``, contact ``contact``; ``stance`` gradients are with
    respect to that sample's parameters (θ of :data:`PARAMETERS`), ``gait`` ones (if asked) with
    respect to the gait's parameters."""

    method: str
    required_mu: float
    sample: int
    contact: str
    stance: dict[str, np.ndarray]
    gait: dict[str, float] = field(default_factory=dict)
    runner_up: float = math.nan
    gait_terms: list[dict[str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)


def required_mu_gradient(cycle, method: str = "socp_cone", *, wrt: Sequence[str] | str = PARAMETERS,
                         solution=None, gait=None, gait_params: Mapping[str, float] | None = None,
                         step: float = 1e-6, tie_rtol: float = 1e-9, on_tie: str = "raise",
                         **options) -> RequiredMuGradient:
    """Gradient of a cycle's required μ (its largest friction ratio ‖f_t‖/f_n over samples and
    loaded feet) by the arg-max rule: where one (sample, foot) attains the maximum, the
    maximum moves with that ratio, ∂μ_req/∂θ = ∂r/∂f · ∂f/∂θ of that sample
    (:func:`sensitivity`).  Where several attain it (within ``tie_rtol``) the maximum is
    differentiable only along parameters that move them alike: the stance gradients are then
    not defined (``stance`` is empty), and a gait parameter's derivative is reported when the
    tied ratios' derivatives agree (symmetric legs of a wave gait do) — else
    :class:`NotDifferentiable`.

    ``gait`` (a callable ``gait(**params) -> GaitCycle``) with ``gait_params`` (the point)
    gives the derivative with respect to each gait parameter by the chain rule through the
    active sample(s): their load and positions are differentiated by central differences of the
    gait generator (``step`` relative; the generators are smooth, closed-form functions of
    their parameters — no solver inside), then contracted with the stance gradients.
    ``on_tie="subgradient"``: where tied ratios move differently (a kink of the maximum, where
    minimax optima usually sit) ``gait`` is instead the minimum-norm element of the convex
    hull of their gradients (Clarke's subdifferential: its negative is the steepest descent
    direction, zero at a stationary kink) and ``gait_terms`` lists each tied ratio's.

    Examples
    --------
    >>> import forcealloc as fa
    >>> stances = fa.examples.random_sequence(20, seed=1)
    >>> g = fa.required_mu_gradient(stances, "socp_cone", wrt="load")
    >>> g.stance["load"].shape, g.required_mu > g.runner_up
    ((6,), True)
    """
    from ..cycle import solve_cycle

    wrt = _wrt(wrt)
    if gait is not None:
        wrt = tuple(sorted(set(wrt) | {"load", "positions", "tangential"}, key=PARAMETERS.index))
    cs = solution if solution is not None else solve_cycle(cycle, method, **options)
    r = cs.friction_ratio
    if not np.any(np.isfinite(r)):
        raise NotDifferentiable("required_mu_gradient: no sample of the cycle is solved")
    flat = np.where(np.isfinite(r), r, -np.inf)
    top = float(flat.max())
    tied = np.argwhere(flat >= top - tie_rtol * max(1.0, abs(top)))
    rest = np.where(flat >= top - tie_rtol * max(1.0, abs(top)), -np.inf, flat)
    solved = _Solved(cycle, cs, method, options)
    if gait is not None and solved.chained:
        wrt = tuple(sorted(set(wrt) | {"previous"}, key=PARAMETERS.index))
    terms = []
    for k, leg in tied:
        st = solved.stance(k)
        i = list(np.flatnonzero(cs.support[k])).index(leg)
        sens = sensitivity(st, method, wrt=wrt, solution=cs.solutions[k], **solved.options[k])
        _, dr = _ratio_gradient(st, sens.forces, i)
        grads = {name: np.tensordot(dr, sens[name][i], axes=(0, 0)) for name in wrt}
        terms.append((int(k), st, grads, int(leg), dr))
    k0, st0, grads0 = terms[0][:3]
    if len(terms) > 1 and gait is None:
        raise NotDifferentiable(f"required_mu_gradient: the largest friction ratio {top:.6g} is attained "
                                f"at {len(terms)} (sample, foot) pairs: it has no gradient with respect "
                                "to one sample's parameters (give gait= for the gait's)")
    out = RequiredMuGradient(method=cs.method, required_mu=top, sample=k0,
                             contact=st0.names[list(np.flatnonzero(cs.support[k0])).index(tied[0][1])],
                             stance=grads0 if len(terms) == 1 else {}, runner_up=float(rest.max()))
    if gait is not None:
        if solved.chained:
            fns = solved.chain_terms(terms, wrt)
        else:
            solved.refuse_blend([t[0] for t in terms])
            fns = [_stance_term(k, grads) for k, _, grads, _, _ in terms]
        out.gait, out.gait_terms = _gait_chain(gait, dict(gait_params or {}), fns, step, top,
                                               subgradient=on_tie == "subgradient")
    return out


def _min_norm_hull(terms: list[dict[str, float]]) -> dict[str, float]:
    """The minimum-norm point of the convex hull of gradient dicts: min ‖Σ λᵢgᵢ‖ over the
    simplex, by non-negative least squares with the constraint Σλ = 1 as a heavy row."""
    from scipy.optimize import nnls

    names = list(terms[0])
    Gm = np.array([[t[k] for t in terms] for k in names])           # (params, terms)
    rho = 1e3 * max(1.0, float(np.abs(Gm).max()))
    lam, _ = nnls(np.vstack([Gm, rho * np.ones((1, len(terms)))]),
                  np.concatenate([np.zeros(len(names)), [rho]]))
    lam = lam / lam.sum()
    v = Gm @ lam
    return {k: float(x) for k, x in zip(names, v)}


@dataclass
class _Threshold:
    """The answer of :func:`forcealloc.required_friction` in the shape ``_differentiate`` reads."""

    forces: np.ndarray
    objective: float


def walkable_mu_gradient(cycle, method: str = "socp_cone", *, gait=None,
                         gait_params: Mapping[str, float] | None = None, step: float = 1e-6,
                         tie_rtol: float = 1e-7, act_tol: float = 1e-5, strict_tol: float = 1e-7,
                         **options) -> RequiredMuGradient:
    """Gradient of a cycle's walkable μ for a convex method that takes μ (one whose samples are
    optimal exactly when they are feasible: ``MethodSpec.differentiable`` "quadratic" or
    "margin", exact equilibrium, no chained samples): the walkable μ is then the largest
    friction threshold over the samples, μ* = maxₖ λₖ* μ with λₖ* the optimal value of
    :func:`forcealloc.required_friction`'s program (min λ with every foot's μ scaled by λ, the
    method's friction model, bounds and torque limits).  The arg-max rule goes through the
    sample with the largest threshold, and λ*'s gradient is the envelope theorem on that
    program's KKT conditions (multipliers from its answer, checked; ``act_tol`` is looser than
    :func:`sensitivity`'s because the threshold's forces are certified to 1e-6).  Ties, gait
    parameters and ``step`` as in :func:`required_mu_gradient`.  ``stance["mu"]`` is empty: the
    ground's μ is what walkable μ replaces."""
    from ..friction import required_friction
    from ..gaits import GaitCycle
    from ..registry import get_method

    spec = get_method(method)
    kind = getattr(spec, "differentiable", "")
    if kind not in ("quadratic", "margin") or spec.equilibrium != "exact" or spec.uses_previous(options) \
            or not spec.friction.conic:
        raise NotApplicable(f"walkable_mu_gradient: {spec.name!r} is not a convex method whose walkable μ "
                            "is its samples' friction threshold (one that takes μ, with exact "
                            "equilibrium and unchained samples); for a method whose answer does not "
                            "depend on μ its walkable μ is its required μ: use required_mu_gradient")
    stances = list(cycle.stances) if isinstance(cycle, GaitCycle) else list(cycle)
    reqs = [required_friction(s, spec.friction) for s in stances]
    mus = np.array([r.mu if r.status == "optimal" else (np.inf if r.status == "infeasible" else np.nan)
                    for r in reqs])
    if not np.all(np.isfinite(mus)):
        raise NotDifferentiable("walkable_mu_gradient: some sample has no certified finite friction "
                                "threshold (no μ walks the cycle, or the bracket did not close)")
    top = float(mus.max())
    tied = np.flatnonzero(mus >= top * (1.0 - tie_rtol))
    runner = float(np.max(np.where(mus >= top * (1.0 - tie_rtol), -np.inf, mus)))
    wrt = ("load", "positions", "tangential")
    terms = []
    for k in tied:
        s, r = stances[k], reqs[k]
        # every foot's μ equal (walkable μ puts the ground's μ under every foot): λ* = μ*/μ
        s1 = s.with_mu(1.0)
        st = shared_program(s1, spec.friction, "threshold", spec.enforced(options), options)
        d = _differentiate(st, s1, spec, _Threshold(np.asarray(r.forces), r.mu), wrt, act_tol,
                           strict_tol)
        terms.append((int(k), s, d.value_gradient))
    if len(terms) > 1 and gait is None:
        raise NotDifferentiable(f"walkable_mu_gradient: {len(terms)} samples tie at the largest friction "
                                f"threshold {top:.6g}: give gait= for the gait parameters' derivative")
    k0, s0, g0 = terms[0]
    out = RequiredMuGradient(method=spec.name, required_mu=top, sample=k0, contact="",
                             stance=g0 if len(terms) == 1 else {}, runner_up=runner)
    if gait is not None:
        out.gait, out.gait_terms = _gait_chain(gait, dict(gait_params or {}),
                                               [_stance_term(k, g) for k, _, g in terms], step, top)
    return out


def _gait_chain(gait, params, fns, step, top, subgradient=False):
    """d(metric)/d(gait parameter) through the active sample(s): ``fns`` gives each tied
    term's derivative along a parameter from the cycles at p ± h (central differences of the
    generator).  Tied terms must agree — or, with ``subgradient``, the min-norm element of
    their hull is returned.  (derivatives, per-term derivatives when tied)."""
    out, per = {}, [dict() for _ in fns]
    kink = False
    for name, value in params.items():
        h = step * max(1.0, abs(float(value)))
        plus, minus = gait(**{**params, name: value + h}), gait(**{**params, name: value - h})
        vals = [fn(plus, minus, h) for fn in fns]
        for t, v in zip(per, vals):
            t[name] = v
        if max(vals) - min(vals) > 1e-6 * max(1e-9, max(abs(v) for v in vals)):
            if not subgradient:
                raise NotDifferentiable(f"{len(fns)} (sample, foot) pairs tie at the largest value "
                                        f"{top:.6g} and move differently with {name!r}: only one-sided "
                                        "derivatives exist (on_tie='subgradient' gives the "
                                        "steepest-descent direction)")
            kink = True
        out[name] = vals[0]
    return (_min_norm_hull(per) if kink else out), (per if len(fns) > 1 else [])
