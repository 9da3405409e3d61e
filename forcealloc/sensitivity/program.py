"""The statement being differentiated, in CasADi symbols: the parameters θ, a method's
:class:`Program` and the shared statement's rows (:func:`shared_program`).

θ = (load W (6), positions (n, 3), μ (n), fz_min, fz_max (n), tangential (n, 2), previous
(n, 3)) — :data:`PARAMETERS`, :func:`symbols`.  A method's problem at one stance is a
:class:`Program`: variables, objective, equality rows and rows ≤ 0 as CasADi expressions of
the variables and θ, so every derivative the implicit-function theorem needs is exact
(:mod:`forcealloc.sensitivity`, module docstring).  The shared statement's friction rows come
from the friction model itself (:meth:`forcealloc.FrictionModel.symbolic`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np

from ..errors import ForceAllocError, NotApplicable, ProblemError
from ..friction_models import FrictionModel, friction_model

__all__ = ['NotDifferentiable', 'PARAMETERS', 'Program', 'symbols', 'shared_forces', 'reduced_load', 'bound_rows', 'quadratic_expression', 'shared_program']


#: Parameters one can differentiate with respect to, and their shapes (n contacts): the load
#: (6,), positions (n, 3), μ (n,), the normal bounds (n,) — prescribed tangential forces
#: (n, 2), ``Stance.tangential``, which the level-ground closed forms read, and the previous
#: sample's forces (n, 3), ``Stance.previous``, which the methods with a continuity term read
#: (derivatives are zero for the methods that do not read them).
PARAMETERS = ("load", "positions", "mu", "fz_min", "fz_max", "tangential", "previous")


class NotDifferentiable(ForceAllocError):
    """The optimum is not differentiable at this stance: its active set changes here."""


def _wrt(wrt) -> tuple[str, ...]:
    if isinstance(wrt, str):
        wrt = (wrt,)
    if not isinstance(wrt, Iterable):
        raise ProblemError(f"sensitivity: wrt must be a name or a list of names among "
                           f"{', '.join(PARAMETERS)}, got {wrt!r:.60}")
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

    from ..objective import OPTIONS, quadratic_objective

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
