r"""``jung_baek_opt`` — Jung & Baek's optimised normal forces with a continuity bound.

Reference: K. S. Jung, Y. S. Baek (2000), §4.2, eqs. (7)–(12).

Mathematics
-----------
Level ground only; tangential forces f_t,i as in ``pseudo_inverse``.  Starting from the
target-vector solution f⁺ of eqs. (5)–(6) (``jung_baek_target``), eq. (7) adds a
perturbation in the null space of the vertical subsystem,

    f_z = f⁺ + Δf,                                                      (7)

and Δf solves the QP

    minimise   Σ_i (f⁺_i + Δf_i − f⁻_i)² + (μ_i (f⁺_i + Δf_i) − ‖f_t,i‖)²        (8)
    subject to A Δf = 0                                                  (9)
               ‖f_t,i‖ ≤ μ_i (f⁺_i + Δf_i)                                (10)  no slip
               fz_min,i ≤ f⁺_i + Δf_i ≤ fz_max,i                          (11)
               |f⁺_i + Δf_i − f⁻_i| ≤ ε                                   (12)  continuity

where f⁻ are the previous sample's normal forces (``Stance.previous[:, 2]``).  The first
term of (8) smooths the forces, the second pulls each foot's friction force μ f_z towards
its driving force.  Units: ε is in **newtons per sample** (the largest change of a normal
force from one sample to the next), or — ``epsilon_weight`` — a fraction of the stance's
weight |F_z| per sample, a unit a reader can judge (ε = 0.3 W: a foot's normal force may
change by 30 % of the robot's weight between samples).  The paper's "ε = 0.3–0.5" is quoted
without units and sample time; read as a fraction of the weight it is the
``epsilon_weight`` of the sensitivity study, not a default.  ``epsilon=None`` (default)
drops (12).  ε acts as a switch: below the largest normal-force jump the cycle needs (a
lift-off or touch-down hands a foot's load to the others within one sample) every μ fails;
above it the bound is inactive and the answer is the one without ε.

Deviations: (10) uses the tangential magnitude ‖f_t‖ (the paper's |f_x|; its legs drive
along x only) so that "no slip" is the exact Coulomb cone.  Without ``Stance.previous``
there is no previous sample: f⁻ := f⁺, so (8) then penalises the perturbation itself and
(12) bounds |Δf| ≤ ε.  The paper solves the problem with ADS (SQP + feasible directions);
here it is a convex QP (CVXPY, Clarabel by default), DPP-compiled once per shape and solved
in load-scaled units.  When (10)–(12) cannot all hold the stance is ``infeasible`` — the
method never reports a slipping distribution as optimal.  ``objective`` = Φ of (8) [N²].

Fast path (``solve_cycle``): every inequality of (10)–(12) bounds one Δfᵢ and (8) is
separable, so the QP is ½xᵀDx + gᵀx, A x = 0, l ≤ x ≤ u with D diagonal — solved exactly by
a compiled primal–dual active-set method hot-started from the previous sample's active set,
with an interior-point method for the infeasibility proof (:mod:`._jb_kernel`); a chained
cycle is one call, in cycle order.  Its answers are KKT points to 1e-9 (scaled), what the
declarative path reaches only with tightened solver tolerances (Clarabel's defaults leave
~1e-8 of the forces per sample, which the chain adds up to ~1e-5 over a cycle).

Options: ``alpha``, ``normalize`` (as ``jung_baek_target``), ``epsilon`` [N/sample] or
``epsilon_weight`` [fraction of |F_z| per sample], ``solver_options``.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from forcealloc._lazy import lazy_module

from forcealloc.errors import ProblemError
from forcealloc.registry import MethodSpec, RawResult, register

from forcealloc import declarative as C
from . import _level
from ._level import horizontal_check, target_normals

cp = lazy_module("cvxpy")        # imported when a problem is first built

NAME = "jung_baek_opt"
SOLVERS = ("CLARABEL", "OSQP", "SCS")



class _Problem:
    """DPP statement of (8)–(12) in Δf/σ for one shape (m, finite bounds, has ε).

    Scaled so that no coefficient grows with μ (μ = 10⁶ is a valid input): (8) is divided by
    1 + max μᵢ², which leaves its minimiser unchanged, and (10) by μᵢ:
    Δfᵢ ≥ ‖f_t,i‖/μᵢ − f⁺ᵢ."""

    def __init__(self, m, lo, hi, has_eps):
        self.lock = threading.Lock()
        self.df = df = cp.Variable(m, name="delta_f")
        self.A = cp.Parameter((3, m), name="A")
        self.c1 = cp.Parameter(m, name="fplus_minus_fprev")
        self.w1 = cp.Parameter(nonneg=True, name="smoothing_weight")
        self.w2 = cp.Parameter(m, nonneg=True, name="mu_weight")
        self.c2 = cp.Parameter(m, name="mu_fplus_minus_ft_weighted")
        self.slip = cp.Parameter(m, name="no_slip_margin")
        cons = [self.A @ df == 0, df + self.slip >= 0]
        lo_idx = [i for i, v in enumerate(lo) if v]
        hi_idx = [i for i, v in enumerate(hi) if v]
        self.lo = cp.Parameter(len(lo_idx), name="lo") if lo_idx else None
        self.hi = cp.Parameter(len(hi_idx), name="hi") if hi_idx else None
        if lo_idx:
            cons.append(df[lo_idx] >= self.lo)
        if hi_idx:
            cons.append(df[hi_idx] <= self.hi)
        self.eps = cp.Parameter(nonneg=True, name="epsilon") if has_eps else None
        if has_eps:
            cons += [df + self.c1 <= self.eps, df + self.c1 >= -self.eps]
        # DPP: a parameter may only multiply parameter-free expressions, so w1 (df + c1) is
        # written w1 df + (w1 c1) — otherwise CVXPY recompiles the problem at every solve
        self.w1c1 = cp.Parameter(m, name="weighted_fplus_minus_fprev")
        obj = (cp.sum_squares(self.w1 * df + self.w1c1)
               + cp.sum_squares(cp.multiply(self.w2, df) + self.c2))
        self.problem = cp.Problem(cp.Minimize(obj), cons)


_PROBLEMS = C.ProblemCache(NAME, _Problem)


def _get(key):
    return _PROBLEMS.get(key)


def _nonneg(value, name: str, unit: str):
    """A number ≥ 0 (inf allowed, meaning no bound → None) for option ``name``."""
    if isinstance(value, bool):
        raise ProblemError(f"{name} must be a number ({unit}) >= 0 or None, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"{name} must be a number ({unit}) >= 0 or None, got {value!r}") from exc
    if math.isnan(value) or value < 0:
        raise ProblemError(f"{name} ({unit}, eq. 12) must be >= 0, got {value}")
    return None if math.isinf(value) else value


def parse_epsilon(options, stance=None):
    """The continuity bound of eq. (12) in newtons per sample ≥ 0, or None (no bound): the
    ``epsilon`` option [N/sample], or ``epsilon_weight`` × the stance's weight |F_z| (a
    fraction of the load per sample; the two are exclusive)."""
    eps = options.get("epsilon", None)
    frac = options.get("epsilon_weight", None)
    if frac is not None and eps is not None:
        raise ProblemError("give epsilon [N per sample] or epsilon_weight [fraction of the weight "
                           "per sample], not both")
    if frac is not None:
        frac = _nonneg(frac, "epsilon_weight", "fraction of the weight per sample")
        if frac is None:
            return None
        return frac * (abs(float(stance.load.force[2])) if stance is not None else 1.0)
    return None if eps is None else _nonneg(eps, "epsilon", "newtons per sample")


def _data(stance, options):
    """Everything (8)–(12) needs for this stance, in σ-scaled units (a dict), or the
    infeasible RawResult of unbalanced prescribed tangential forces."""
    eps = parse_epsilon(options, stance)
    ft, source, A, w, fplus, p, F_act = target_normals(stance, options)
    bad = horizontal_check(stance, ft, source)
    if bad is not None:
        return bad
    free = stance.free
    contacts = [stance.contacts[i] for i in free]
    fprev = (np.asarray(stance.previous)[free, 2] if stance.previous is not None else fplus)
    mu = stance.mu[free]
    ftn = np.hypot(ft[:, 0], ft[:, 1])
    sigma = stance.scale()
    lo = tuple(math.isfinite(c.fz_min) for c in contacts)
    hi = tuple(math.isfinite(c.fz_max) for c in contacts)
    lo_v = (np.array([c.fz_min for c in contacts if math.isfinite(c.fz_min)])
            - fplus[list(np.flatnonzero(lo))]) / sigma
    hi_v = (np.array([c.fz_max for c in contacts if math.isfinite(c.fz_max)])
            - fplus[list(np.flatnonzero(hi))]) / sigma
    return dict(eps=eps, ft=ft, source=source, A=A, fplus=fplus, p=p, F_act=F_act, fprev=fprev,
                mu=mu, ftn=ftn, sigma=sigma, lo=lo, hi=hi, lo_v=lo_v, hi_v=hi_v,
                c1=(fplus - fprev) / sigma, slip=(fplus - ftn / mu) / sigma)


def solve(stance, solver, options):
    """Eqs. (7)–(12) for one stance (module docstring)."""
    name = C.cvxpy_solver_name(solver, "CLARABEL", SOLVERS)
    d = _data(stance, options)
    if isinstance(d, RawResult):
        return d
    eps, sigma, mu, fplus, fprev, ftn = d["eps"], d["sigma"], d["mu"], d["fplus"], d["fprev"], d["ftn"]
    prob = _get((len(mu), d["lo"], d["hi"], eps is not None))
    extras = {"tangential": d["source"], "target_solution": fplus, "target": d["p"],
              "F_act": d["F_act"]}
    k = 1.0 / math.hypot(1.0, float(np.max(mu)))           # (8) / (1 + max μ²), no overflow
    with prob.lock:
        prob.A.value = d["A"]
        prob.c1.value = d["c1"]
        prob.w1.value = k
        prob.w1c1.value = k * d["c1"]
        prob.w2.value = k * mu
        prob.c2.value = k * (mu * fplus - ftn) / sigma
        prob.slip.value = d["slip"]
        if prob.lo is not None:
            prob.lo.value = d["lo_v"]
        if prob.hi is not None:
            prob.hi.value = d["hi_v"]
        if prob.eps is not None:
            prob.eps.value = eps / sigma
        status, t_solver = C.run(prob.problem, name, options.get("solver_options"), "the Jung–Baek QP")
        df = None if prob.df.value is None else np.asarray(prob.df.value, dtype=float) * sigma
    if status not in ("optimal", "inaccurate") or df is None:
        msg = ""
        if status == "infeasible":
            msg = ("no normal forces satisfy no-slip (10), the bounds (11)"
                   + (" and the continuity bound (12) — loosen epsilon" if eps is not None else ""))
        return RawResult(None, status, math.nan, name, t_solver, message=msg, extras=extras)
    fz = fplus + df
    with np.errstate(over="ignore"):              # Φ overflows to inf at μ ~ 1e160 and beyond
        phi = float(np.sum((fz - fprev) ** 2) + np.sum((mu * fz - ftn) ** 2))
    extras["delta_f"] = df
    return RawResult(_level.assemble(stance, d["ft"], fz), status, phi, name, t_solver, extras=extras)


def confirm_infeasible(stance, options):
    """Are (9)–(12) infeasible?  Decided on their own feasible set (in Δf/σ, the rows of
    :class:`_Problem`) by :func:`forcealloc.conic.certify.decide`: a verified point or a
    verified Farkas certificate — never the QP solver's word alone."""
    from forcealloc.conic.certify import decide
    from forcealloc.conic.polish import ConicData
    from forcealloc.solution import FEASIBILITY_RTOL

    d = _data(stance, options)
    if isinstance(d, RawResult):
        return "infeasible"
    m = len(d["mu"])
    eye = np.eye(m)
    rows, rhs, kinds = [-eye], [d["slip"]], ["friction"] * m
    lo_i, hi_i = np.flatnonzero(d["lo"]), np.flatnonzero(d["hi"])
    if lo_i.size:
        rows.append(-eye[lo_i]), rhs.append(-d["lo_v"]), kinds.extend(["normal_min"] * lo_i.size)
    if hi_i.size:
        rows.append(eye[hi_i]), rhs.append(d["hi_v"]), kinds.extend(["normal_max"] * hi_i.size)
    if d["eps"] is not None:
        e = d["eps"] / d["sigma"]
        rows += [eye, -eye]
        rhs += [e - d["c1"], e + d["c1"]]
        kinds += ["continuity"] * (2 * m)
    data = ConicData(H=np.zeros((m, m)), q=np.zeros(m), E=d["A"], e=np.zeros(3),
                     C=np.vstack(rows), d=np.concatenate(rhs), kinds=kinds)
    return decide(data, tol=FEASIBILITY_RTOL).status


# --- fast path: the compiled active-set solver of :mod:`._jb_kernel` --------------------------
SOLVER = "forcealloc-active-set"
#: KKT tolerance of the compiled solver, in the scaled units of :class:`_Problem` (x = Δf/σ).
KKT_TOL = 1e-9


def _previous_normals(grp):
    """(B, m) each stance's own f⁻ (``Stance.previous[:, 2]`` of its free contacts; NaN where
    it has none, i.e. f⁻ = f⁺)."""
    from forcealloc.arrays import ArrayStances

    out = np.full((grp.B, grp.m), np.nan)
    if isinstance(grp.stances, ArrayStances):           # array batches carry no previous
        return out
    for r, s in enumerate(grp.stances):
        if s.previous is not None:
            out[r] = np.asarray(s.previous)[grp.free_index[r], 2]
    return out


def _weights(grp, options):
    """The per-stance data of (8)–(12) over a group, as :func:`_data` computes it per stance."""
    eps = parse_epsilon(options)
    ft, source, A, _w, fplus, p, F_act, hres = _level.batch_target_normals(grp, options)
    mu, sigma = grp.mu, grp.sigma
    ftn = np.hypot(ft[..., 0], ft[..., 1])
    k = 1.0 / np.hypot(1.0, mu.max(axis=1))
    if eps is None:
        eps_n = np.full(grp.B, np.inf)
    elif options.get("epsilon_weight") is not None:     # a fraction of the stance's |F_z|:
        Wz = grp.load[:, 2].copy()                       # W̃ = W + A_fixed G_fixed → W_z
        np.subtract.at(Wz, grp.fixed_rows, grp.fixed_values[:, 2])
        eps_n = eps * np.abs(Wz)
    else:
        eps_n = np.full(grp.B, eps)
    s = sigma[:, None]
    return dict(
        ft=ft, source=source, A=A, fplus=fplus, p=p, F_act=F_act, mu=mu, ftn=ftn,
        balanced=hres <= 1e-9 * sigma, w1=k, w2=k[:, None] * mu,
        c2=k[:, None] * (mu * fplus - ftn) / s, slip=(fplus - ftn / mu) / s,
        lo=np.where(grp.lo, (grp.fz_min - fplus) / s, -np.inf),
        hi=np.where(grp.hi, (grp.fz_max - fplus) / s, np.inf), eps=eps_n / sigma)


def _run(parts, Tn, L, options, chained):
    """Solve the samples with :func:`._jb_kernel.chain` (in cycle order when ``chained``):
    ``parts`` = [(group, rows (B,) sample of each stance, legs (B, m) leg of each free
    contact, leg of each fixed contact or None)] over Tn samples of L legs; one BatchResult per group, or None when a group is
    for the reference path (not level, too few feet)."""
    from forcealloc.batch import FALLBACK, BatchResult

    from . import _jb_kernel as K

    free = np.zeros((Tn, L), dtype=bool)
    per_leg = {n: np.zeros((Tn, L)) for n in ("fplus", "w2", "c2", "slip", "Ax", "Ay")}
    lo, hi = np.full((Tn, L), -np.inf), np.full((Tn, L), np.inf)
    fixed_fz, prev0 = np.full((Tn, L), np.nan), np.full((Tn, L), np.nan)
    w1, eps, sigma = np.ones(Tn), np.full(Tn, np.inf), np.ones(Tn)
    balanced = np.ones(Tn, dtype=bool)
    data = []
    for grp, idx, legs, fixed_legs in parts:
        r = idx[:, None]
        if not grp.level or grp.m < SPEC.min_contacts:   # the reference path raises / decides
            return None
        d = _weights(grp, options)
        data.append((grp, idx, legs, d))
        free[r, legs] = True
        for n in ("fplus", "w2", "c2", "slip"):
            per_leg[n][r, legs] = d[n]
        per_leg["Ax"][r, legs], per_leg["Ay"][r, legs] = d["A"][:, 1], d["A"][:, 2]
        lo[r, legs], hi[r, legs] = d["lo"], d["hi"]
        prev0[r, legs] = _previous_normals(grp)
        w1[idx], eps[idx], sigma[idx], balanced[idx] = d["w1"], d["eps"], grp.sigma, d["balanced"]
        if fixed_legs is not None and len(grp.fixed_rows):   # handed on as f⁻ in a chain
            fixed_fz[idx[grp.fixed_rows], fixed_legs] = grp.fixed_values[:, 2]
    fz, prev = np.full((Tn, L), np.nan), np.full((Tn, L), np.nan)
    status = np.zeros(Tn, dtype=np.int64)
    K.chain(free, per_leg["fplus"], fixed_fz, w1, per_leg["w2"], per_leg["c2"], per_leg["slip"],
            lo, hi, eps, sigma, per_leg["Ax"], per_leg["Ay"], balanced, prev0, chained, KKT_TOL,
            fz, prev, status)
    names = {K.OPTIMAL: "optimal", K.INFEASIBLE: "infeasible", K.UNKNOWN: FALLBACK}
    out = []
    for grp, idx, legs, d in data:
        r = idx[:, None]
        res = BatchResult.empty(grp, SOLVER)
        res.status[:] = [names[int(c)] for c in status[idx]]
        ok = res.status == "optimal"
        fz_g, fprev = fz[r, legs], prev[r, legs]
        forces = _level.batch_assemble(grp, d["ft"], fz_g)
        res.forces[ok] = forces[ok]
        with np.errstate(over="ignore", invalid="ignore"):
            phi = np.sum((fz_g - fprev) ** 2, axis=1) + np.sum((d["mu"] * fz_g - d["ftn"]) ** 2, axis=1)
        res.objective[ok] = phi[ok]
        hres_bad = ~d["balanced"]
        source = d["source"]
        res.message = (lambda row, bad=hres_bad, src=source: _level.unbalanced_message(src, math.nan)
                       if bad[row] else _infeasible_message(options))
        res.certified = (f"{SOLVER} (an empty box of (10)-(12), a Farkas certificate of the "
                         "interior-point method, or unbalanced tangential forces)")
        res.extras = {"tangential": np.full(grp.B, source, dtype=object), "target_solution": d["fplus"],
                      "target": d["p"], "F_act": d["F_act"], "delta_f": fz_g - d["fplus"]}
        out.append(res)
    return out


def _infeasible_message(options):
    eps = options.get("epsilon", options.get("epsilon_weight"))
    return ("no normal forces satisfy no-slip (10), the bounds (11)"
            + (" and the continuity bound (12) — loosen epsilon" if eps is not None else ""))


def batch(stance_batch, options):
    """Fast path, samples solved on their own (``continuity="none"``): each with its stance's
    f⁻ (or f⁺), compiled (:mod:`._jb_kernel`); a stance's free contacts are its "legs"."""
    from forcealloc.batch import BatchResult

    g = stance_batch
    rows, legs = np.arange(g.B), np.tile(np.arange(g.m), (g.B, 1))
    res = _run([(g, rows, legs, None)], g.B, g.m, options, chained=False)
    return BatchResult.empty(g, SOLVER) if res is None else res[0]


def batch_chain(groups, support, contact_leg, options):
    """Fast path of a chained cycle: every sample in cycle order in one compiled call, each
    with the previous sample's normal forces as f⁻ (:mod:`._jb_kernel`)."""
    from forcealloc.batch import BatchResult

    parts = [(g, g.index, contact_leg[g.index[:, None], g.free_index],
              contact_leg[g.index[g.fixed_rows], g.fixed_contacts]) for g in groups]
    res = _run(parts, *support.shape, options, chained=True)
    return [BatchResult.empty(g, SOLVER) for g in groups] if res is None else res


def program(stance, options):
    """Eqs. (7)–(12) in the forces, for :func:`forcealloc.sensitivity`: the tangential forces
    and the target f⁺ are the closed forms of ``jung_baek_target`` in θ
    (:func:`._level.symbolic_forces`), held by equality rows f_t,i = f_t,i(θ) with the vertical
    system A(θ) f_z = w(θ) (eq. 9: A Δf = 0); (8) with f⁻ = θ["previous"] (or f⁺(θ) without a
    previous sample); (10) ‖f_t,i(θ)‖ − μᵢ f_zi ≤ 0, (11), and (12) |f_zi − f⁻ᵢ| ≤ ε, where
    ``epsilon_weight`` makes ε = ε_w |F_z(θ)|."""
    import casadi as ca

    from forcealloc.sensitivity import Program, symbols

    theta, vec = symbols(stance.n)
    free = list(stance.free)
    m = len(free)
    parts = _level.symbolic_forces(stance, theta, options, target=True, parts_only=True)
    ftx, fty, fplus, A, w = parts["ftx"], parts["fty"], parts["fz"], parts["A"], parts["w"]
    G = ca.SX.sym("G", 3 * m)
    fz = G[2::3]
    fprev = (ca.vertcat(*[theta["previous"][i, 2] for i in free]) if stance.previous is not None
             else fplus)
    mu = ca.vertcat(*[theta["mu"][i] for i in free])
    ftn = ca.sqrt(ftx ** 2 + fty ** 2)
    eq = ca.vertcat(G[0::3] - ftx, G[1::3] - fty, ca.mtimes(A, fz) - w)
    rows, kinds = [], []
    frac, eps = options.get("epsilon_weight"), parse_epsilon(options, stance)
    for k, i in enumerate(free):
        c = stance.contacts[i]
        name = c.name or f"c{i}"
        rows.append(ftn[k] - mu[k] * fz[k])
        kinds.append(("friction", name, "linear"))
        if math.isfinite(c.fz_min):
            rows.append(theta["fz_min"][i] - fz[k])
            kinds.append(("normal_min", name, "linear"))
        if math.isfinite(c.fz_max):
            rows.append(fz[k] - theta["fz_max"][i])
            kinds.append(("normal_max", name, "linear"))
        if eps is not None:
            e = float(frac) * ca.fabs(theta["load"][2]) if frac is not None else eps
            rows += [fz[k] - fprev[k] - e, fprev[k] - fz[k] - e]
            kinds += [("continuity", name, "linear")] * 2
    f = ca.sumsqr(fz - fprev) + ca.sumsqr(mu * fz - ftn)
    return Program(x=G, f=f, eq=eq, rows=ca.vertcat(*rows), kinds=kinds, free=free, theta=theta,
                   theta_vec=vec)


SPEC = register(MethodSpec(
    name=NAME, kind="QP", backend="cvxpy",
    reference="Jung & Baek 2000 eqs. (7)-(12)", friction="cone", solve=solve,
    default_solver="CLARABEL", solvers=SOLVERS,
    options={"alpha": "weight of the actuator forces in the target (default 0.5)",
             "normalize": "scale F_act to the norm of A⁺w (default True)",
             "epsilon": "continuity bound (12) in N per sample (default None: none)",
             "epsilon_weight": "continuity bound (12) as a fraction of the weight |F_z| per "
                               "sample (default None: none)",
             "solver_options": "dict of solver options"},
    level_ground_only=True, min_contacts=3, enforces=("friction", "normal_min", "normal_max"),
    confirm_infeasible=confirm_infeasible, previous="always",
    batch=batch, batch_chain=batch_chain, batch_solver=SOLVER,
    batch_options=("alpha", "normalize", "epsilon", "epsilon_weight"),
    chain_options=("epsilon", "epsilon_weight"),
    differentiable="program", symbolic=program,
    summary="Δf in null(A) minimising (8) with no-slip (10), bounds (11), continuity (12)",
))
