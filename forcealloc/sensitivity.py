r"""How the optimal forces change with the stance: implicit differentiation of the KKT system.

For a method whose answer is the optimum of the shared convex statement (docs/conventions.md:
equilibrium, a friction model, normal bounds, torque limits; the objective ½GᵀQG + pᵀG, or the
friction margin of the LP) — ``MethodSpec.differentiable`` says which — the optimum G*(θ) is a
function of the stance's parameters θ: the load W (6), the contact positions (n, 3), the
friction coefficients μ (n) and the normal bounds fz_min, fz_max (n).  At an optimum where

* the active constraints are linearly independent (LICQ),
* every active inequality has a positive multiplier (strict complementarity), and
* the Hessian of the Lagrangian is positive definite on the tangent space of the active
  constraints (second-order sufficiency),

the active set stays the same near θ and the KKT conditions of the active set

    ∇_G L(G, ν; θ) = 0,   g_act(G; θ) = 0,      L = f(G; θ) + νᵀ g_act(G; θ)

define G*(θ), ν*(θ) implicitly; differentiating them gives one linear solve,

    [ ∇²_GG L   J_actᵀ ] [ ∂G/∂θ ]      [ ∂²L/∂G∂θ ]
    [ J_act     0      ] [ ∂ν/∂θ ]  = − [ ∂g_act/∂θ ],

(the implicit-function theorem for nonlinear programs: A. V. Fiacco, *Introduction to
Sensitivity and Stability Analysis in Nonlinear Programming*, 1983, Thm. 3.2.2), and the
optimal value's gradient is ∂L/∂θ at (G*, ν*) (the envelope theorem).  The statement is written
once in CasADi symbols over G and θ, so every derivative in the system is exact (automatic
differentiation), and the exact friction cone's active rows ‖(t₁·f, t₂·f)‖ − μ n·f = 0 bring
their curvature into ∇²L.

A foot that carries no force sits at the apex of its friction cone, where the cone is not
smooth: it stays unloaded near θ (three equality rows f = 0) when its multiplier lies strictly
inside the dual cone, which is checked.  Where the conditions fail the derivative does not
exist (the active set changes at θ: a one-sided derivative would be a guess) and
:func:`sensitivity` raises :class:`NotDifferentiable` saying which row: a weakly active row
(slack and multiplier both ≈ 0), active rows that depend on each other, an unloaded foot
about to take load.  For the LP the optimum need not be unique; the derivative of the optimal
margin always exists where the multipliers are unique, the forces' only where the optimum is
a non-degenerate vertex — otherwise ``Sensitivity.forces_derivatives`` is None and says why.

Multipliers are recovered from the optimum itself (least squares on the active rows'
stationarity, its residual checked), so any solver's answer can be differentiated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import ForceAllocError, NotApplicable, ProblemError
from .friction_models import FrictionModel, friction_model

__all__ = ["sensitivity", "Sensitivity", "NotDifferentiable", "PARAMETERS",
           "required_mu_gradient", "RequiredMuGradient", "walkable_mu_gradient",
           "cycle_sensitivity", "CycleSensitivity", "Program", "symbols", "shared_forces",
           "reduced_load", "bound_rows", "quadratic_expression", "shared_program"]

#: Parameters one can differentiate with respect to, and their shapes (n contacts): the load
#: (6,), positions (n, 3), μ (n,), the normal bounds (n,) — prescribed tangential forces
#: (n, 2), ``Stance.tangential``, which the level-ground closed forms read, and the previous
#: sample's forces (n, 3), ``Stance.previous``, which the methods with a continuity term read
#: (derivatives are zero for the methods that do not read them).
PARAMETERS = ("load", "positions", "mu", "fz_min", "fz_max", "tangential", "previous")


class NotDifferentiable(ForceAllocError):
    """The optimum is not differentiable at this stance: its active set changes here."""


@dataclass
class Sensitivity:
    """Derivatives of a method's optimum at one stance (:func:`sensitivity`).

    ``derivatives[name]`` has shape ``forces.shape + parameter.shape``: ∂G_ij/∂θ_… (zero rows
    for fixed contacts, whose forces are imposed); ``value_gradient[name]`` is the optimal
    value's gradient (the objective of the Solution: ½GᵀQG + pᵀG, or the LP's margin [N]).
    ``active`` lists the active inequality rows (family, contact name, multiplier)."""

    method: str
    forces: np.ndarray
    objective: float
    derivatives: dict[str, np.ndarray] | None
    value_gradient: dict[str, np.ndarray]
    active: list[tuple[str, str, float]] = field(default_factory=list)
    note: str = ""

    def __getitem__(self, name: str) -> np.ndarray:
        if self.derivatives is None:
            raise NotDifferentiable(self.note)
        return self.derivatives[name]

    def __repr__(self) -> str:
        what = "forces and value" if self.derivatives is not None else "value only"
        return (f"Sensitivity({self.method}, {what}, wrt {sorted(self.value_gradient)}, "
                f"{len(self.active)} active rows)")


def _wrt(wrt) -> tuple[str, ...]:
    if isinstance(wrt, str):
        wrt = (wrt,)
    wrt = tuple(wrt)
    bad = [w for w in wrt if w not in PARAMETERS]
    if bad or not wrt:
        raise ProblemError(f"sensitivity: wrt must name some of {', '.join(PARAMETERS)}; got "
                           f"{bad or wrt!r}")
    return wrt


@dataclass
class Program:
    """A method's optimisation problem at one stance in CasADi symbols, for implicit
    differentiation (:func:`sensitivity`).

    ``x``: the variables — the free contacts' forces G_free (3m, physical units, in
    ``stance.free`` order) first, then, for ``value`` "margin" or "threshold", one more (the
    margin s [N] or the threshold λ); ``f``: the objective; ``eq``: rows = 0; ``rows``: rows
    ≤ 0, each with ``kinds[j] = (family, contact name, "linear" | "cone")``; all functions of
    ``x`` and the parameter symbols ``theta`` (:func:`symbols`, vector ``theta_vec``).
    ``value``: "objective" (the optimal value is f), "margin" (it is s = −f) or
    "threshold" (λ = f).  ``apex``: the :class:`~forcealloc.FrictionModel` (or its name)
    whose apex an unloaded foot may sit at — its rows are then replaced by
    f = 0, valid while its multiplier lies strictly inside the dual cone (checked) — or None
    (no such special case: the active rows must satisfy LICQ as they are)."""

    x: Any
    f: Any
    eq: Any
    rows: Any
    kinds: list
    free: list
    theta: dict
    theta_vec: Any
    value: str = "objective"
    apex: "FrictionModel | str | None" = None
    #: {parameter: why} — parameters with respect to which the answer has no derivative here
    #: (e.g. a discrete choice that a change of the load switches); asking for one raises
    not_wrt: dict = field(default_factory=dict)

    @property
    def m(self) -> int:
        """Number of free contacts."""
        return len(self.free)

    @property
    def margin(self) -> bool:
        """True for the friction-margin LP (the value is s = −f)."""
        return self.value == "margin"

    @property
    def threshold(self) -> bool:
        """True for the friction-threshold program (the value is λ = f)."""
        return self.value == "threshold"


def shared_forces(stance, G, theta):
    """Every contact's force as a CasADi column (free ones the slices of ``G``, fixed ones
    constants) and the equilibrium rows A(P) G + W (6) of θ = ``theta`` — docs/conventions.md."""
    import casadi as ca

    F = stance.fixed_forces()
    forces, k = [], 0
    for i in range(stance.n):
        if i in stance.free:
            forces.append(G[3 * k:3 * k + 3])
            k += 1
        else:
            forces.append(ca.DM(F[i]))
    W, P = theta["load"], theta["positions"]
    tot_f = sum(forces[1:], forces[0]) + W[:3]
    tot_m = W[3:]
    for i in range(stance.n):
        tot_m = tot_m + ca.cross(P[i, :].T, forces[i])
    return forces, ca.vertcat(tot_f, tot_m)


def reduced_load(stance, theta):
    """W̃(θ) = W + Σ_fixed (F_j, p_j × F_j) (6): the load the free contacts carry, fixed
    contacts moved into it (Chen eq. 14; ``Stance.reduced_load`` in numbers)."""
    import casadi as ca

    F = stance.fixed_forces()
    W, P = theta["load"], theta["positions"]
    Wf, Wm = W[:3], W[3:]
    for j in range(stance.n):
        if j not in stance.free:
            Wf = Wf + ca.DM(F[j])
            Wm = Wm + ca.cross(P[j, :].T, ca.DM(F[j]))
    return ca.vertcat(Wf, Wm)


def bound_rows(stance, forces, theta, enforces, normal=None):
    """The normal-bound and torque-limit rows (≤ 0) of the free contacts, with their kinds:
    fz_min − n·f, n·f − fz_max (finite bounds), ±τ_j − τ_max,j (finite limits).  ``normal``:
    a function (i, f) → the normal force expression (default n_i·f)."""
    import casadi as ca

    lo, hi = theta["fz_min"], theta["fz_max"]
    rows, kinds = [], []
    for i in stance.free:
        c = stance.contacts[i]
        f = forces[i]
        fn = normal(i, f) if normal else ca.dot(ca.DM(stance.frames[i][:, 2]), f)
        name = c.name or f"c{i}"
        if "normal_min" in enforces and math.isfinite(c.fz_min):
            rows.append(lo[i] - fn)
            kinds.append(("normal_min", name, "linear"))
        if "normal_max" in enforces and math.isfinite(c.fz_max):
            rows.append(fn - hi[i])
            kinds.append(("normal_max", name, "linear"))
        if "torque" in enforces and c.torque_map is not None and c.tau_max is not None:
            for j in range(c.torque_map.shape[0]):
                if math.isfinite(c.tau_max[j]):
                    tau = ca.dot(ca.DM(c.torque_map[j]), f)
                    for v in (tau - c.tau_max[j], -tau - c.tau_max[j]):
                        rows.append(v)
                        kinds.append(("torque", name, "linear"))
    return rows, kinds


def quadratic_expression(stance, forces, theta, options):
    """½GᵀQG + pᵀG + ½w_c‖G − G_prev‖² (:mod:`forcealloc.objective`, options Q, p, w_c) of
    every contact's force ``forces`` (:func:`shared_forces`), G_prev = θ["previous"]."""
    import casadi as ca

    from .objective import OPTIONS, quadratic_objective

    Q, p, w_c = quadratic_objective(stance, {k: v for k, v in options.items() if k in OPTIONS})
    Gall = ca.vertcat(*forces)
    out = 0.5 * ca.dot(Gall, ca.mtimes(ca.DM(Q), Gall)) + ca.dot(ca.DM(p), Gall)
    if w_c:
        d = Gall - ca.reshape(theta["previous"].T, -1, 1)
        out = out + 0.5 * w_c * ca.dot(d, d)
    return out


def shared_program(stance, friction: str, objective: str, enforces, options) -> Program:
    """The shared statement (docs/conventions.md) as a :class:`Program`: equilibrium, the
    friction model's rows, normal bounds and torque limits; ``objective`` "quadratic"
    (½GᵀQG + pᵀG, options Q, p), "margin" (max s with every friction row tightened by s) or
    "threshold" (min λ with every μᵢ scaled by λ)."""
    import casadi as ca

    theta, theta_vec = symbols(stance.n)
    free = list(stance.free)
    margin, threshold = objective == "margin", objective == "threshold"
    G = ca.SX.sym("G", 3 * len(free))
    s = ca.SX.sym("s") if (margin or threshold) else None
    x = ca.vertcat(G, s) if s is not None else G
    mu = s * theta["mu"] if threshold else theta["mu"]
    forces, eq = shared_forces(stance, G, theta)
    rows, kinds = [], []                                # g ≤ 0, with (family, contact)
    R = stance.frames
    model = friction_model(friction)
    fric = "friction" in enforces and model.constrains
    for i in free:
        name = stance.contacts[i].name or f"c{i}"
        f = forces[i]
        t1, t2, nn = (ca.DM(R[i][:, a]) for a in range(3))
        fn, ft1, ft2 = ca.dot(nn, f), ca.dot(t1, f), ca.dot(t2, f)
        for v, shape in (model.symbolic(ft1, ft2, fn, mu[i]) if fric else ()):
            if margin and shape != "linear":
                raise NotApplicable(f"sensitivity: the friction margin is defined on linear "
                                    f"friction rows, not {model.name!r}'s")
            rows.append(v + s if margin else v)
            kinds.append(("friction", name, shape))
    more, more_kinds = bound_rows(stance, forces, theta, enforces)
    rows += more
    kinds += more_kinds
    if margin:
        rows.append(-s)
        kinds.append(("margin", "", "linear"))
        f_obj = -s
    elif threshold:
        f_obj = s
    else:
        f_obj = quadratic_expression(stance, forces, theta, options)
    return Program(x=x, f=f_obj, eq=eq, rows=ca.vertcat(*rows) if rows else ca.SX(0, 1),
                   kinds=kinds, free=free, theta=theta, theta_vec=theta_vec,
                   value="margin" if margin else ("threshold" if threshold else "objective"),
                   apex=model if fric else None)


def sensitivity(stance, method: str = "socp_cone", *, wrt: Sequence[str] | str = PARAMETERS,
                solution=None, act_tol: float = 1e-7, strict_tol: float = 1e-7,
                **options: Any) -> Sensitivity:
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
    from .registry import get_method

    spec = get_method(method)
    kind = getattr(spec, "differentiable", "")
    if not kind:
        from .registry import methods

        ok = [r.name for r in methods().itertuples() if getattr(get_method(r.name), "differentiable", "")]
        raise NotApplicable(f"sensitivity: {spec.name!r} has no derivative here yet; available for "
                            f"{', '.join(ok)}")
    wrt = _wrt(wrt)
    from .objective import OPTIONS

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
        st = shared_program(stance, spec.friction, kind, spec.enforced(options), options)
    return _differentiate(st, stance, spec, sol, wrt, act_tol, strict_tol)


def _answer(stance, method, options):
    """The method's answer at one stance, from its fast path where it has one (its answers are
    KKT points to ~1e-12, which the active-set detection needs; a declarative solver at its
    default accuracy may leave an active row 1e-7 σ open) — else :func:`forcealloc.solve`."""
    from .cycle import solve_cycle

    return solve_cycle([stance], method, continuity="none", **options).solutions[0]


def symbols(n: int):
    """The parameter symbols θ of :data:`PARAMETERS` for n contacts and their vector
    (positions and tangential forces row-major): what :class:`Program` expressions read."""
    import casadi as ca

    theta = {"load": ca.SX.sym("W", 6), "positions": ca.SX.sym("P", n, 3),
             "mu": ca.SX.sym("mu", n), "fz_min": ca.SX.sym("lo", n), "fz_max": ca.SX.sym("hi", n),
             "tangential": ca.SX.sym("T", n, 2), "previous": ca.SX.sym("Gp", n, 3)}
    vec = ca.vertcat(*[ca.reshape(theta[k].T, -1, 1) if k in ("positions", "tangential", "previous")
                       else theta[k] for k in PARAMETERS])
    return theta, vec


def _values(stance) -> dict[str, np.ndarray]:
    c = stance.contacts
    return {"load": stance.wrench, "positions": stance.positions, "mu": stance.mu,
            "fz_min": np.array([x.fz_min if math.isfinite(x.fz_min) else 0.0 for x in c]),
            "fz_max": np.array([x.fz_max if math.isfinite(x.fz_max) else 0.0 for x in c]),
            "tangential": (np.zeros((stance.n, 2)) if stance.tangential is None
                           else np.asarray(stance.tangential, dtype=float)),
            "previous": (np.zeros((stance.n, 3)) if stance.previous is None
                         else np.asarray(stance.previous, dtype=float))}


def _theta0(stance) -> np.ndarray:
    """θ at the stance as the vector of :func:`symbols`."""
    vals = _values(stance)
    return np.concatenate([np.asarray(vals[k]).reshape(-1) for k in PARAMETERS])


def _split(stance, flat_rows: np.ndarray, lead: tuple, wrt) -> dict[str, np.ndarray]:
    """Columns of a Jacobian over θ (:func:`symbols` order) → {name: lead + θ.shape}."""
    vals = _values(stance)
    out, o = {}, 0
    for k in PARAMETERS:
        shape = np.shape(vals[k])
        size = int(np.prod(shape))
        if k in wrt:
            out[k] = flat_rows[..., o:o + size].reshape(lead + shape)
        o += size
    return out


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


def _differentiate(st: Program, stance, spec, sol, wrt, act_tol, strict_tol) -> Sensitivity:
    import casadi as ca

    refused = [w for w in wrt if w in st.not_wrt]
    if refused:
        raise NotDifferentiable(f"sensitivity: no derivative with respect to {refused[0]!r} here: "
                                f"{st.not_wrt[refused[0]]}")
    theta = st.theta_vec
    th0 = _theta0(stance)
    G0 = np.asarray(sol.forces)[st.free].reshape(-1)
    x0 = np.concatenate([G0, [sol.objective]]) if (st.margin or st.threshold) else G0
    rows_f = ca.Function("rows", [st.x, theta], [st.rows, ca.jacobian(st.rows, st.x)])
    eq_f = ca.Function("eq", [st.x, theta], [st.eq, ca.jacobian(st.eq, st.x)])
    gr_f = ca.Function("grad", [st.x, theta], [ca.gradient(st.f, st.x)])
    rv, Jr = (np.asarray(a) for a in rows_f(x0, th0))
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
    svk = np.linalg.svd(K, compute_uv=False)
    if svk[-1] > 1e-12 * svk[0]:
        dx = np.linalg.solve(K, rhs)[:len(x0)]
    elif not st.margin:
        raise NotDifferentiable("sensitivity: " + _NOT_UNIQUE)
    return _result(stance, spec.name, sol, st.free, st.kinds, point, dx, value_grad, wrt, act_tol)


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


def _result(stance, method, sol, free, kinds, point, dx, value_grad, wrt, act_tol) -> Sensitivity:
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
                       derivatives=derivs, value_gradient=out_val, active=act_list, note=note)


# --- a whole cycle -------------------------------------------------------------------------

@dataclass
class CycleSensitivity:
    """Derivatives of every sample of a solved cycle (:func:`cycle_sensitivity`), leg-indexed.

    ``derivatives[name]`` has shape (T, L, 3) + the parameter's leg shape — load (6,),
    positions (L, 3), μ, fz_min, fz_max (L,), tangential (L, 2), previous (L, 3): ∂ of sample
    k's force at leg l with respect to sample k's own parameters (legs not in contact: 0;
    samples without a derivative: NaN).  ``value_gradient[name]``: (T,) + leg shape.
    ``status[k]``: "ok", or why sample k has none (its solve failed, or
    :class:`NotDifferentiable`'s message); ``backend``: "batch" (closed-form KKT pieces,
    one batched solve) or "per-sample" (:func:`sensitivity` at each sample).  In a chained
    cycle the previous sample's forces are a parameter ("previous"): these are the partial
    derivatives, which :func:`required_mu_gradient` chains."""

    method: str
    legs: tuple
    derivatives: dict[str, np.ndarray]
    value_gradient: dict[str, np.ndarray]
    status: np.ndarray
    backend: str
    #: samples the batch backend handed to the per-sample path (a check failed or came close)
    per_sample: list = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.derivatives[name]

    @property
    def ok(self) -> np.ndarray:
        """(T,) True where the sample has derivatives."""
        return self.status == "ok"

    def __repr__(self) -> str:
        return (f"CycleSensitivity({self.method}, {len(self.status)} samples, {int(self.ok.sum())} "
                f"differentiable, wrt {sorted(self.derivatives)}, backend {self.backend})")


_LEG_SHAPE = {"load": lambda L: (6,), "positions": lambda L: (L, 3), "mu": lambda L: (L,),
              "fz_min": lambda L: (L,), "fz_max": lambda L: (L,), "tangential": lambda L: (L, 2),
              "previous": lambda L: (L, 3)}


def cycle_sensitivity(cycle, method: str = "socp_cone", *, wrt: Sequence[str] | str = PARAMETERS,
                      solution=None, act_tol: float = 1e-7, strict_tol: float = 1e-7,
                      backend: str = "auto", **options) -> CycleSensitivity:
    """Derivatives of every sample of a cycle (a GaitCycle, a list of stances or a
    StanceBatch) — what :func:`sensitivity` gives one stance, for all of them in one call, at
    the stances :func:`forcealloc.solve_cycle` solved (Chen's δ blend, chained previous
    forces).

    ``backend="auto"``: for the methods whose answer is the shared quadratic statement
    (``differentiable == "quadratic"``: qp_pyramid, socp_cone; default objective) the KKT
    pieces are written in closed form (:mod:`forcealloc._sens_batch`) for every sample at
    once and solved in one batched call (benchmarks/results/GRADIENTS.md has the time per
    stance beside the symbolic path and central differences); a sample whose checks fail or
    come close to their tolerances is decided by the per-sample path instead
    (``per_sample`` lists them), so refusals are worded as :func:`sensitivity` words them.
    Other methods go through :func:`sensitivity` sample by sample ("per-sample").  Both give the same numbers (tested).  Deviation: the KKT
    systems are rebuilt from the answers rather than taken from the fast path's own
    factorisations, which live inside its compiled kernels and are not handed back.  The active-set rules and refusals are :func:`sensitivity`'s;
    a sample without a derivative says why in ``status`` instead of raising.

    Examples
    --------
    >>> import forcealloc as fa
    >>> cyc = fa.examples.jung_baek_wave(samples=24)
    >>> d = fa.cycle_sensitivity(cyc, "socp_cone", wrt=("load", "mu"))
    >>> d["load"].shape, d.backend               # (T, legs, 3, 6)
    ((24, 6, 3, 6), 'batch')
    >>> bool(d.ok.all())
    True
    """
    from . import _args
    from .cycle import solve_cycle
    from .registry import get_method

    wrt = _wrt(wrt)
    _args.choice(backend, "backend", ("auto", "batch", "per-sample"))
    spec = get_method(method)
    cs = solution if solution is not None else solve_cycle(cycle, method, **options)
    solved = _Solved(cycle, cs, method, options)
    Tn, L = cs.support.shape
    # the shared quadratic statement with its default objective, no continuity term chaining
    # the samples: what the vectorised KKT pieces cover
    can_batch = spec.differentiable == "quadratic" and set(options) <= {"solver_options"}
    if backend == "batch" and not can_batch:
        raise NotApplicable(f"cycle_sensitivity: the batch backend covers the shared quadratic statement "
                            f"with its default objective (qp_pyramid, socp_cone); {spec.name!r} with "
                            f"{sorted(options) or 'no options'} needs backend='per-sample'")
    use_batch = can_batch and backend != "per-sample"
    D = {w: np.full((Tn, L, 3) + _LEG_SHAPE[w](L), np.nan) for w in wrt}
    V = {w: np.full((Tn,) + _LEG_SHAPE[w](L), np.nan) for w in wrt}
    status = np.array(["" for _ in range(Tn)], dtype=object)
    done = np.zeros(Tn, dtype=bool)
    todo = np.flatnonzero(cs.status == "optimal")
    if use_batch and todo.size:
        # every sample's KKT system at once; what is not clear-cut goes through
        # fa.sensitivity below, which decides (and words a refusal) as for one stance
        from ._sens_batch import take, vectorised

        Dv, Vv, good = vectorised(take(cs.stance_arrays, todo), cs.support[todo], cs.forces[todo],
                                  spec.friction, spec.enforced(options), act_tol, strict_tol)
        for w in wrt:
            if w in Dv:
                D[w][todo[good]], V[w][todo[good]] = Dv[w][good], Vv[w][good]
            else:                                 # tangential, previous: not read by the method
                D[w][todo[good]], V[w][todo[good]] = 0.0, 0.0
        done[todo[good]] = True
        status[todo[good]] = "ok"
    handed, per = [], []
    for k in range(Tn):
        if done[k]:
            continue
        if cs.status[k] != "optimal":
            status[k] = f"the sample is {cs.status[k]}"
            continue
        if use_batch:
            handed.append(k)
        try:
            per.append((k, sensitivity(solved.stance(k), method, wrt=wrt, solution=cs.solutions[k],
                                       act_tol=act_tol, strict_tol=strict_tol, **solved.options[k])))
        except NotDifferentiable as exc:
            status[k] = str(exc)
    for k, sens in per:
        legs = np.flatnonzero(cs.support[k])
        for w in wrt:
            D[w][k] = 0.0
            V[w][k] = 0.0
            d, v = sens.derivatives[w], sens.value_gradient[w]
            if w == "load":
                D[w][k, legs] = d
                V[w][k] = v
            else:
                idx = (legs, np.arange(3), legs) + ((np.arange(d.shape[3]),) if d.ndim == 4 else ())
                D[w][k][np.ix_(*idx)] = d
                V[w][k][legs] = v
        status[k] = "ok"
    return CycleSensitivity(method=spec.name, legs=tuple(cs.legs), derivatives=D, value_gradient=V,
                            status=status, backend="batch" if use_batch else "per-sample",
                            per_sample=handed)


# --- a cycle's required friction: the arg-max rule ----------------------------------------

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
class RequiredMuGradient:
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
    from .cycle import solve_cycle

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


def _dtheta(plus, minus, k, h) -> dict[str, np.ndarray]:
    """Central differences of sample k's load, positions and prescribed tangential forces
    between two gait cycles (the generator at p ± h)."""
    sp, sm = plus.stances[k], minus.stances[k]
    out = {"load": (sp.wrench - sm.wrench) / (2 * h),
           "positions": (sp.positions - sm.positions) / (2 * h)}
    if sp.tangential is not None:
        out["tangential"] = (np.asarray(sp.tangential) - np.asarray(sm.tangential)) / (2 * h)
    return out


def _contract(grads, dth) -> float | np.ndarray:
    """Σ over θ of (gradient · dθ): the gradient's leading axes kept."""
    total = 0.0
    for name, d in dth.items():
        if name in grads:
            g = np.asarray(grads[name])
            total = total + np.tensordot(g, d, axes=d.ndim)
    return total


def _stance_term(k, grads):
    """A tied ratio's derivative along a gait parameter: its stance gradient · dθ_k."""
    return lambda plus, minus, h: float(_contract(grads, _dtheta(plus, minus, k, h)))


class _Solved:
    """The stances of a solved cycle as :func:`forcealloc.solve_cycle` solved them: Chen's
    δ blend's imposed force as a fixed contact, and — for a chained cycle — ``Stance.previous``
    by solve_cycle's chain rule (the first sample reads its own answer without the continuity
    options; a later one the previous sample's forces, legs not in contact zero)."""

    def __init__(self, cycle, cs, method, options):
        from .cycle import _as_cycle
        from .registry import get_method

        self.spec = get_method(method)
        self.cs, self.method, self.base = cs, method, dict(options)
        self._raw = _as_cycle(cycle)[0]              # indexable; an array batch stays lazy
        self._memo: dict[int, Any] = {}
        self._first = None
        self.blend = dict(cs.extras.get("blend", {}))
        self.chained = "previous" in cs.continuity
        self.options = [dict(options)] * len(cs.status)

    def _blended(self, k):
        s = self._raw[k]
        if k in self.blend:
            leg, f = self.blend[k]
            if np.all(np.isfinite(f)):
                on = list(np.flatnonzero(self.cs.support[k]))
                s = s.replace(fixed={on.index(list(self.cs.legs).index(leg)): np.asarray(f)})
        return s

    @property
    def first(self):
        """(stance 0, its unchained options, its unchained answer) of a chained cycle."""
        if self._first is None and self.chained:
            from .solve import solve

            s0, unchained = self._blended(0), self.spec.unchained(self.base)
            self._first = (s0, unchained, solve(s0, self.method, **unchained))
        return self._first

    def stance(self, k):
        """Sample k as it was solved (made on first use)."""
        if k not in self._memo:
            s, cs = self._blended(k), self.cs
            if self.chained:
                if k == 0:
                    f0 = self.first[2]
                    prev = np.nan_to_num(f0.forces) if f0.status == "optimal" else np.zeros((s.n, 3))
                else:
                    j = k - 1 if cs.status[k - 1] == "optimal" else k - 2
                    on = np.flatnonzero(cs.support[k])
                    prev = np.nan_to_num(cs.forces[j][on]) if j >= 0 else np.zeros((len(on), 3))
                s = s.replace(previous=prev)
            self._memo[k] = s
        return self._memo[k]

    @property
    def stances(self):
        """Every sample as it was solved."""
        return [self.stance(k) for k in range(len(self.cs.status))]

    def refuse_blend(self, samples):
        hit = sorted(set(samples) & set(self.blend))
        if hit:
            raise NotApplicable(f"gait derivative: sample {hit[0]} carries Chen's δ blend, whose imposed "
                                "force is the answer at another stance (the blend target): the chain "
                                "rule through it is not implemented here; solve the cycle with "
                                "continuity='none' (or 'previous') to differentiate it")

    def chain_terms(self, terms, wrt):
        """Derivative functions of the tied ratios of a chained cycle: forward-mode through the
        chain, dG_k = ∂G_k/∂θ_k · dθ_k + ∂G_k/∂G_prev · dG_{k−1} (module docstring), from
        the first sample (itself chained to its own unchained answer)."""
        kmax = max(t[0] for t in terms)
        self.refuse_blend(range(kmax + 1))
        cs = self.cs
        bad = [k for k in range(kmax + 1) if cs.status[k] != "optimal"]
        if bad:
            raise NotDifferentiable(f"gait derivative: sample {bad[0]} of the chain is {cs.status[bad[0]]}: "
                                    "the chain from it to the arg-max has no derivative")
        names = tuple(sorted(set(wrt) | {"load", "positions", "tangential", "previous"},
                             key=PARAMETERS.index))
        s0, opt0, sol0 = self.first
        sens0 = sensitivity(s0, self.method, wrt=names, solution=sol0, **opt0)
        sens = [sensitivity(self.stance(k), self.method, wrt=names, solution=cs.solutions[k],
                            **self.options[k]) for k in range(kmax + 1)]
        L = cs.support.shape[1]
        memo = {}

        def forward(plus, minus, h):
            key = (id(plus), id(minus))
            if key in memo:
                return memo[key]
            dG, last = [], None
            for k in range(kmax + 1):
                dth = _dtheta(plus, minus, k, h)
                on = np.flatnonzero(cs.support[k])
                if k == 0:
                    dprev = np.asarray(_contract(sens0.derivatives, dth))
                else:                                   # every sample up to kmax is optimal
                    dprev = last[on]
                d = np.asarray(_contract(sens[k].derivatives, dth)) + np.tensordot(
                    sens[k]["previous"], dprev, axes=2)
                full = np.zeros((L, 3))
                full[on] = d
                dG.append(full)
                last = full
            memo.clear()
            memo[key] = dG
            return dG

        return [(lambda plus, minus, h, k=k, leg=leg, dr=dr: float(dr @ forward(plus, minus, h)[k][leg]))
                for k, _, _, leg, dr in terms]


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


# --- walkable μ: the friction threshold of the active sample ------------------------------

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
    from .friction import required_friction
    from .gaits import GaitCycle
    from .registry import get_method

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
