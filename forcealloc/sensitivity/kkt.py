"""One stance: the KKT system of the active set at a method's answer, and its solve
(:func:`sensitivity`; the mathematics in :mod:`forcealloc.sensitivity`).

The active set and its multipliers are recovered from the answer itself (least squares on
stationarity, its residual checked); the conditions of the implicit-function theorem — LICQ,
strict complementarity, an unloaded foot's multiplier strictly inside the friction model's
dual cone (:meth:`forcealloc.FrictionModel.dual_room`) — are checked before one linear solve
gives every derivative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .. import _args
from ..errors import NotApplicable, ProblemError
from ..friction_models import friction_model
from ..solution import Solution
from ..stance import _Frozen, freeze_arrays
from ..statement import Statement
from .program import PARAMETERS, NotDifferentiable, Program, _split, _theta0, _wrt, symbols

__all__ = ['sensitivity', 'Sensitivity']


@dataclass(frozen=True)
class Sensitivity(_Frozen):
    """Derivatives of a method's optimum at one stance (:func:`sensitivity`).

    ``derivatives[name]`` has shape ``forces.shape + parameter.shape``: ∂G_ij/∂θ_… (zero rows
    for fixed contacts, whose forces are imposed); ``value_gradient[name]`` is the optimal
    value's gradient (the objective of the Solution: ½GᵀQG + pᵀG, or the LP's margin [N]).
    ``active`` lists the active inequality rows (family, contact name, multiplier).
    ``valid_step[name]`` (the parameter's shape, its own units: N, N·m, m, 1) is how far each
    parameter may move, alone and to first order, before the active set changes — an inactive
    row reaching its bound or an active row's multiplier reaching zero (inf where none
    approaches; NaN where the forces have no derivative): the derivative describes the optimum
    within that step and no further."""

    method: str
    forces: np.ndarray
    objective: float
    derivatives: dict[str, np.ndarray] | None
    value_gradient: dict[str, np.ndarray]
    active: list[tuple[str, str, float]] = field(default_factory=list)
    note: str = ""
    valid_step: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)

    def __getitem__(self, name: str) -> np.ndarray:
        if self.derivatives is None:
            raise NotDifferentiable(self.note)
        return self.derivatives[name]

    def __repr__(self) -> str:
        what = "forces and value" if self.derivatives is not None else "value only"
        return (f"Sensitivity({self.method}, {what}, wrt {sorted(self.value_gradient)}, "
                f"{len(self.active)} active rows)")


def sensitivity(stance, method: str = "socp_cone", *, wrt: Sequence[str] | str = PARAMETERS,
                solution=None, act_tol: float = 1e-7, strict_tol: float = 1e-7,
                step: float = 1e-6, **options: Any) -> Sensitivity:
    """Derivatives of ``method``'s optimal forces (and optimal value) at ``stance`` with
    respect to ``wrt`` (module docstring).

    Parameters
    ----------
    stance:
        A :class:`~forcealloc.Stance`.
    method:
        A method whose ``MethodSpec.differentiable`` is ``"quadratic"`` or ``"margin"``.
    wrt:
        Some of :data:`PARAMETERS`.
    solution:
        The method's :class:`~forcealloc.Solution` at this stance, if already solved (else
        it is solved — by the method's fast path where it has one: exact KKT points).
    act_tol, strict_tol:
        A row is active when its slack is below ``act_tol`` σ; an active row's multiplier
        must exceed ``strict_tol`` (scaled) — else :class:`NotDifferentiable`.
    step:
        The perturbation the derivative must describe, in each parameter's own units (N, N·m,
        m, 1; default 1e-6): where moving some requested parameter by less than ``step``
        changes the active set (``Sensitivity.valid_step``, first order), the derivative is a
        kink's one side and :class:`NotDifferentiable` is raised naming the parameter and the
        row.  ``step=0`` asks for the local derivative only (valid_step is still reported).
        Use the step of a finite-difference check here to compare with it.
    **options:
        The method's options (for "quadratic" methods ``Q``, ``p``, ``w_c``; for "program"
        and "formula" methods all of theirs; ``solver_options`` everywhere — it changes the
        accuracy of the answer differentiated, not the problem).

    Examples
    --------
    >>> import forcealloc as fa
    >>> s = fa.examples.chen_crawl("II", samples=4).stances[1]      # three legs, μ = 0.05
    >>> d = fa.sensitivity(s, "socp_cone", wrt="load")
    >>> d["load"].shape                       # forces (n, 3) × load (6,)
    (3, 3, 6)
    >>> d.active                              # leg 4 on its cone: the curvature is in d
    [('friction', 'leg 4', 3.39...)]
    >>> round(float(d["load"][0, 2, 2]), 4)   # ∂f_z of leg 1 / ∂F_z: it takes 37.5 % of the weight
    -0.375
    """
    from ..registry import get_method

    spec = get_method(method)
    kind = getattr(spec, "differentiable", "")
    if not kind:
        from ..registry import methods

        ok = [r.name for r in methods().itertuples() if getattr(get_method(r.name), "differentiable", "")]
        raise NotApplicable(f"sensitivity: {spec.name!r} has no derivative here yet; available for "
                            f"{', '.join(ok)}")
    wrt = _wrt(wrt)
    act_tol = _args.number(act_tol, "act_tol", "sensitivity", lo=0.0, lo_open=True)
    strict_tol = _args.number(strict_tol, "strict_tol", "sensitivity", lo=0.0, lo_open=True)
    step = _args.number(step, "step", "sensitivity", lo=0.0)
    if solution is not None and not isinstance(solution, Solution):
        raise ProblemError(f"sensitivity: solution must be the method's fa.Solution at this stance "
                           f"(from fa.solve), or None; got {type(solution).__name__}")
    from ..objective import OPTIONS

    allowed = (set(OPTIONS) if kind == "quadratic" else set() if kind == "margin"
               else set(spec.options)) | {"solver_options"}      # accuracy, not the problem
    unknown = set(options) - allowed
    if unknown:
        raise ProblemError(f"sensitivity: options {sorted(unknown)} are not differentiated "
                           f"({', '.join(sorted(allowed)) or 'none'} are)")
    sol = solution if solution is not None else _answer(stance, method, options)
    if sol.status != "optimal":
        raise NotDifferentiable(f"sensitivity: {spec.name} is {sol.status} at this stance: there is "
                                "no optimum to differentiate")
    if kind == "formula":
        return _differentiate_formula(stance, spec, sol, wrt, options)
    if kind == "program":
        st = spec.symbolic(stance, options)
    else:
        st = Statement.of(spec, options).program(stance, options)
    return _differentiate(st, stance, spec, sol, wrt, act_tol, strict_tol, step)


def _answer(stance, method, options):
    """The method's answer at one stance, from its fast path where it has one (its answers are
    KKT points to ~1e-12, which the active-set detection needs; a declarative solver at its
    default accuracy may leave an active row 1e-7 σ open) — else :func:`forcealloc.solve`."""
    from ..cycle import solve_cycle

    return solve_cycle([stance], method, continuity="none", **options).solutions[0]


def _differentiate_formula(stance, spec, sol, wrt, options) -> Sensitivity:
    """A closed form's derivatives: the method's own formula in symbols (``spec.symbolic``),
    checked to give the method's answer at θ, differentiated exactly."""
    import casadi as ca

    theta, vec = symbols(stance.n)
    forces, objective, *note = spec.symbolic(stance, theta, options)
    th0 = _theta0(stance)
    f = ca.Function("formula", [vec], [forces, ca.jacobian(forces, vec), objective,
                                           ca.gradient(objective, vec)])
    F0, J, _, g = (np.asarray(a) for a in f(th0))
    scale = max(1.0, float(np.abs(sol.forces).max()))
    if np.abs(F0.reshape(-1) - np.asarray(sol.forces).reshape(-1)).max() > 1e-7 * scale:
        raise NotDifferentiable(f"sensitivity: {spec.name}'s symbolic form does not reproduce its "
                                "answer here (rank-deficient contact geometry?)")
    if not np.all(np.isfinite(J)):
        raise NotDifferentiable(f"sensitivity: {spec.name}'s formula is not differentiable here "
                                "(a foot with no tangential force, collinear feet)")
    n = stance.n
    note = note[0] if note else ""
    if not np.all(np.isfinite(g)):
        note = (note + "; " if note else "") + (f"{spec.name}'s objective is not differentiable here (e.g. a ratio √(k_x²+k_y²) "
                "at k = 0): its gradient is NaN; the forces' derivatives stand")
        g = np.full(g.shape, np.nan)
    return Sensitivity(method=spec.name, forces=np.asarray(sol.forces), objective=float(sol.objective),
                       derivatives=_split(stance, J, (n, 3), wrt),
                       value_gradient=_split(stance, g.reshape(-1), (), wrt), note=note)


def _differentiate(st: Program, stance, spec, sol, wrt, act_tol, strict_tol,
                   step: float = 0.0) -> Sensitivity:
    import casadi as ca

    refused = [w for w in wrt if w in st.not_wrt]
    if refused:
        raise NotDifferentiable(f"sensitivity: no derivative with respect to {refused[0]!r} here: "
                                f"{st.not_wrt[refused[0]]}")
    theta = st.theta_vec
    th0 = _theta0(stance)
    G0 = np.asarray(sol.forces)[st.free].reshape(-1)
    x0 = np.concatenate([G0, [sol.objective]]) if (st.margin or st.threshold) else G0
    rows_f = ca.Function("rows", [st.x, theta], [st.rows, ca.jacobian(st.rows, st.x),
                                                 ca.jacobian(st.rows, theta)])
    eq_f = ca.Function("eq", [st.x, theta], [st.eq, ca.jacobian(st.eq, st.x)])
    gr_f = ca.Function("grad", [st.x, theta], [ca.gradient(st.f, st.x)])
    rv, Jr, Jrt = (np.asarray(a) for a in rows_f(x0, th0))
    ev, Je = (np.asarray(a) for a in eq_f(x0, th0))
    grad = np.asarray(gr_f(x0, th0)).reshape(-1)
    point = _kkt_point(stance, st.free, st.kinds, st.apex, sol.objective if st.threshold else 1.0,
                       np.asarray(sol.forces), rv.reshape(-1), Jr, ev.reshape(-1), Je, grad,
                       act_tol, strict_tol, spec.name)
    # the KKT system of the active set and its θ-derivatives (exact, CasADi)
    nu_s = ca.SX.sym("nu", point.J.shape[0])
    parts = [st.eq] + [st.x[3 * k:3 * k + 3] for k, _ in point.apex]
    if point.active.size:
        parts.append(st.rows[list(point.active)])
    g_act = ca.vertcat(*parts)
    L = st.f + ca.dot(nu_s, g_act)
    gx = ca.gradient(L, st.x)
    kkt = ca.Function("kkt", [st.x, theta, nu_s],
                      [ca.hessian(L, st.x)[0], ca.jacobian(gx, theta), ca.jacobian(g_act, theta),
                       ca.gradient(L, theta)])
    H, Lxt, Gt, Lt = (np.asarray(a) for a in kkt(x0, th0, point.nu))
    if not all(np.all(np.isfinite(a)) for a in (H, Lxt, Gt, Lt)):
        raise NotDifferentiable(f"sensitivity: {spec.name}'s problem is not smooth at this answer "
                                "(a norm at zero: a foot with no tangential force?)")
    J = point.J
    K = np.block([[H, J.T], [J, np.zeros((J.shape[0], J.shape[0]))]])
    rhs = -np.vstack([Lxt, Gt])                         # −[∂²L/∂x∂θ; ∂g_act/∂θ]
    # the optimal value's gradient ∂L/∂θ; the LP's value is the margin s = −f
    value_grad = -Lt.reshape(-1) if st.margin else Lt.reshape(-1)
    dx = None
    radius = np.full(theta.shape[0], np.nan)
    svk = np.linalg.svd(K, compute_uv=False)
    if svk[-1] > 1e-12 * svk[0]:
        full = np.linalg.solve(K, rhs)
        dx = full[:len(x0)]
        radius, why = _valid_step(rv.reshape(-1), Jr, Jrt, point, st.kinds, stance, dx,
                                  full[len(x0):])
        _refuse_short_steps(stance, radius, why, st.kinds, wrt, step)
    elif not st.margin:
        raise NotDifferentiable("sensitivity: " + _NOT_UNIQUE)
    return _result(stance, spec.name, sol, st.free, st.kinds, point, dx, value_grad, wrt, act_tol,
                   valid_step=_split(stance, radius, (), wrt))


def _valid_step(rv, Jr, Jrt, point: "_Point", kinds, stance, dx, dnu):
    """(nθ,) first-order distance in each parameter to the next change of the active set, and
    (nθ,) the row that changes there: an inactive row's slack −r over its rate |dr/dθ| (r =
    the row, dr/dθ = J_r ∂x/∂θ + ∂r/∂θ), an active row's multiplier over |dν/dθ|.  The friction
    rows of an unloaded foot (held at its apex) are not counted: its stability is the
    strict-interior check of its multiplier."""
    nth = dx.shape[1]
    apex_names = {stance.names[i] for _, i in point.apex}
    rest = np.array([j for j in range(rv.size) if j not in set(point.active.tolist())
                     and not (kinds[j][0] == "friction" and kinds[j][1] in apex_names)], dtype=int)
    cand, who = [np.full((1, nth), np.inf)], [None]
    with np.errstate(divide="ignore", invalid="ignore"):
        if rest.size:
            rate = np.abs(Jr[rest] @ dx + Jrt[rest])
            cand.append(np.where(rate > 0, np.maximum(-rv[rest], 0.0)[:, None] / rate, np.inf))
            who += [("reaches its bound", j) for j in rest]
        if point.active.size:
            dm = np.abs(dnu[dnu.shape[0] - point.active.size:])
            cand.append(np.where(dm > 0, point.mult[:, None] / dm, np.inf))
            who += [("loses its multiplier", j) for j in point.active]
    C = np.nan_to_num(np.vstack(cand), nan=np.inf, posinf=np.inf)
    arg = np.argmin(C, axis=0)
    return C[arg, np.arange(nth)], [who[a] for a in arg]


def _refuse_short_steps(stance, radius, why, kinds, wrt, step: float) -> None:
    """NotDifferentiable when a requested parameter cannot move by ``step`` without changing
    the active set (the first such element, with the row that changes)."""
    if not step > 0:
        return
    names = np.empty(radius.shape, dtype=object)
    flat = _split(stance, np.arange(radius.size), (), wrt)
    for name, idx in flat.items():
        for pos, k in np.ndenumerate(idx):
            names[k] = f"{name}[{', '.join(map(str, pos))}]" if pos else name
    short = [k for k in range(radius.size) if names[k] is not None and radius[k] < step]
    if short:
        k = short[0]
        what, j = why[k]
        fam, who = kinds[j][0], kinds[j][1] or "the margin"
        raise NotDifferentiable(
            f"sensitivity: moving {names[k]} by {radius[k]:.3g} (less than step = {step:g}) "
            f"changes the active set — the {fam} row of {who} {what} — so the derivative "
            "would describe one side of a kink; pass a smaller step to get the local derivative "
            "(Sensitivity.valid_step says how far each parameter may move)")


_NOT_UNIQUE = ("the optimum is not unique here (the KKT matrix of the active set is singular): only "
               "the optimal value is differentiable")


@dataclass
class _Point:
    """The active set at an answer: ``active`` inequality rows, ``apex`` [(slot, contact)]
    feet held at f = 0, the active Jacobian ``J`` (equalities, apex rows, active rows), the
    multipliers ``nu`` (in that order) and the active rows' multipliers ``mult``."""

    active: np.ndarray
    apex: list
    J: np.ndarray
    nu: np.ndarray
    mult: np.ndarray


def _kkt_point(stance, free, kinds, apex_model, lam, forces, rv, Jr, ev, Je, grad, act_tol,
               strict_tol, name) -> _Point:
    """The active set, its multipliers (least squares on stationarity ∇f + Jᵀν = 0) and the
    conditions of the implicit-function theorem, checked (module docstring): equalities hold,
    stationarity holds, LICQ, strict complementarity, an unloaded foot's multiplier strictly
    inside the dual cone.  ``rv`` (rows ≤ 0) and ``Jr`` over the program's variables."""
    sigma = stance.scale()
    if np.abs(ev).max(initial=0.0) > 1e-6 * sigma:
        raise NotDifferentiable("sensitivity: the answer does not satisfy the method's equality rows "
                                "(equilibrium) to 1e-6 σ")
    active = np.flatnonzero(rv >= -act_tol * sigma)
    # a foot with no force sits at the apex of its friction cone (or pyramid), where the rows
    # are not smooth (or outnumber its force): there it stays f = 0 — three equality rows —
    # when its multiplier lies strictly inside the dual cone (checked below)
    apex = []
    for k, i in enumerate(free if apex_model else ()):
        if np.linalg.norm(forces[i]) <= act_tol * sigma and any(
                kinds[j][0] == "friction" and kinds[j][1] == stance.names[i] for j in active):
            apex.append((k, i))
    apex_names = {stance.names[i] for _, i in apex}
    active = np.array([j for j in active if kinds[j][1] not in apex_names], dtype=int)
    nx = Je.shape[1]
    Ja = np.zeros((3 * len(apex), nx))
    for a, (k, _) in enumerate(apex):
        Ja[3 * a:3 * a + 3, 3 * k:3 * k + 3] = np.eye(3)
    J = np.vstack([Je, Ja, Jr[active]]) if active.size else np.vstack([Je, Ja])
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(grad))):
        raise NotDifferentiable(f"sensitivity: {name}'s problem is not smooth at this answer "
                                "(an active row or the objective has no gradient here)")
    nu, *_ = np.linalg.lstsq(J.T, -grad, rcond=None)
    res = np.abs(J.T @ nu + grad).max(initial=0.0)
    scale = max(1.0, np.abs(grad).max(initial=0.0))
    if res > 1e-6 * scale:
        raise NotDifferentiable(f"sensitivity: the answer is not a KKT point with its active rows "
                                f"(stationarity residual {res:.3g}); solve more accurately")
    sv = np.linalg.svd(J, compute_uv=False)
    if sv.size and sv[-1] <= 1e-10 * max(sv[0], 1e-300) and J.shape[0] <= J.shape[1]:
        raise NotDifferentiable("sensitivity: the active rows depend on each other (LICQ fails): "
                                "their multipliers, and the derivative, are not unique")
    if J.shape[0] > J.shape[1]:
        raise NotDifferentiable("sensitivity: more active rows than unknowns (a degenerate vertex): "
                                "the multipliers are not unique")
    n_e = Je.shape[0]
    for a, (k, i) in enumerate(apex):              # −ν ∈ int K*: the foot stays unloaded
        y = stance.frames[i].T @ (-nu[n_e + 3 * a:n_e + 3 * a + 3])
        room = float(friction_model(apex_model).dual_room(y[0], y[1], y[2], lam * stance.mu[i]))
        if not room > strict_tol * scale:
            raise NotDifferentiable(f"sensitivity: contact {stance.names[i]!r} carries no force and "
                                    "is about to take some (its multiplier is on the dual cone's "
                                    "boundary): the active set changes here")
    mult = nu[n_e + 3 * len(apex):]
    weak = [j for j, v in zip(active, mult) if v <= strict_tol * scale]
    if weak:
        fam, who, _ = kinds[weak[0]]
        raise NotDifferentiable(f"sensitivity: the {fam} row of {who or 'the margin'} is weakly "
                                "active (slack and multiplier both ~0): the active set changes here "
                                "and only one-sided derivatives exist")
    return _Point(active, apex, J, nu, mult)


def _result(stance, method, sol, free, kinds, point, dx, value_grad, wrt, act_tol, *,
            valid_step=None) -> Sensitivity:
    """The Sensitivity of one answer from the solved KKT system (``dx`` (nx, nθ) or None when
    the KKT matrix is singular — only the value then)."""
    sigma = stance.scale()
    note = "" if dx is not None else _NOT_UNIQUE
    out_val = _split(stance, value_grad, (), wrt)
    derivs = None
    if dx is not None:
        m = len(free)
        D = np.zeros((stance.n, 3, dx.shape[1]))
        D[free] = dx[:3 * m].reshape(m, 3, -1)
        derivs = _split(stance, D, (stance.n, 3), wrt)
    # an unloaded foot whose lower normal bound is 0 sits where raising the bound makes it
    # take load and lowering it changes nothing: that column is one-sided — NaN, said
    kinked = [i for _, i in point.apex if math.isfinite(stance.contacts[i].fz_min)
              and abs(stance.contacts[i].fz_min) <= act_tol * sigma]
    if kinked:
        for i in kinked:
            if derivs is not None and "fz_min" in derivs:
                derivs["fz_min"][..., i] = np.nan
            if "fz_min" in out_val:
                out_val["fz_min"][i] = np.nan
        note = (note + "; " if note else "") + (
            f"∂/∂fz_min of {', '.join(stance.names[i] for i in kinked)} is NaN: an unloaded foot "
            "with fz_min = 0 takes load when the bound rises and not when it falls (one-sided only)")
    act_list = [("apex", stance.names[i], math.nan) for _, i in point.apex]
    act_list += [(kinds[j][0], kinds[j][1], float(v)) for j, v in zip(point.active, point.mult)]
    return Sensitivity(method=method, forces=np.asarray(sol.forces), objective=float(sol.objective),
                       derivatives=derivs, value_gradient=out_val, active=act_list, note=note,
                       valid_step=valid_step or {})
