r"""``chen_reduced_qp`` — Chen et al.'s global-ratio QP, reduced by row reduction.

Reference: X. Chen, K. Watanabe, K. Kiguchi, K. Izumi, "Optimal force distribution for the
legs of a quadruped robot", Machine Intelligence & Robotic Control 2(1) (2000), eqs. (6)–(28).

Mathematics
-----------
Level ground only.  Fixed contacts (Chen's δ(t)-blended leg, eq. 12) are moved into the
load, W̃ = W + A_j f_j (eqs. 13–15).  With the global ratios k_x = F̃_x/F̃_z, k_y = F̃_y/F̃_z
one tangential axis a (the one of larger |k|, or ``axis=``) is tied to the normal forces and
the other, b, is kept inside a reduced friction band:

    f_ai = k f_zi                         (6)/(9),   k = k_a
    |f_bi| ≤ μ*_i f_zi,  μ*_i = √(μ_i² − k²)  (7)/(10) and (8)

which keeps every foot inside its exact cone: f_a² + f_b² ≤ (k² + μ*²) f_z² = μ² f_z².  The
equalities — equilibrium Ã G̃ + W̃ = 0 (eq. 15) and the m ratio rows — have rank m + 5 (one
ratio row is implied by the force balance: Chen's "only eight independent equations",
eq. 11).  Row reduction (eqs. 20–24, :func:`forcealloc.linalg.row_reduce`) gives

    Ĝ = Ĝ0 + N x,       x ∈ ℝ^(2m−5)                             (24)

and the QP of eqs. (16)–(19) becomes, in x,

    minimise  ½ xᵀ(NᵀQN)x + (Nᵀ(QĜ0 + p))ᵀx + const     (25), (27): a0 = ½NᵀQN, a1 = pᵀN + Ĝ0ᵀQN
    subject to (BN) x ≤ C − BĜ0                          (26): B stacks ±e_b − μ* e_z,
                                                              −e_z (f_z ≥ fz_min, eq. 4),
                                                              ±J_iᵀR_i (torque limits, eq. 3)

With three free feet dim x = 1 and the optimum is the vertex −a1/(2a0) clipped to the
interval [b1, b2] of eq. (28) — closed form, no solver.  With four free feet (dim x = 3) the
small reduced QP is solved declaratively (CVXPY) and polished to its active-set KKT point; the
fast path solves those QPs batched (the dense IPM of forcealloc.conic.ipm, same polish).

Deviations: (i) eq. (7)/(10) are printed one-sided (f_y ≤ μ* f_z); the two-sided band
|f_b| ≤ μ* f_z is what keeps the foot in its cone, and is used.  (ii) k is taken from the
load of the *free* feet W̃, which equals the body's ratio whenever the fixed leg's force is
itself at the global ratio (Chen's δ(t) f_j(t_k⁻)), and keeps the equalities consistent when it
is not.  (iii) Complete pivoting chooses the basic variables (Chen takes the first eight
columns); same solution set.  (iv) Normal-force upper bounds fz_max, when finite, are added to
(26).  (v) Chen's p and Q from leg Jacobians (eq. 16) are accepted as the general ``Q``/``p``
options; defaults Q = I, p = 0 as in his examples (§4.1).  (vi) μ ≤ |k| makes μ* imaginary:
the stance is ``infeasible`` with that reason.  Solved in load-scaled units.

Options: ``axis`` ("x" | "y"), ``Q``, ``p``, ``w_c`` (as ``qp_pyramid``), ``closed_form``
(None = when dim x = 1; False = always the generic QP), ``solver``/``solver_options`` for
the generic QP.  ``extras``: axis, k, mu_star, dim, interval (dim 1), x, sizes.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from forcealloc._lazy import lazy_module

from forcealloc.batch import group
from forcealloc.conic.build import inequality_rows
from forcealloc.errors import NotApplicable, ProblemError
from forcealloc.linalg import row_reduce
from forcealloc.registry import MethodSpec, RawResult, register
from forcealloc.stance import grasp_matrix

from forcealloc import declarative as C
from forcealloc.conic.polish import ConicData, polish

cp = lazy_module("cvxpy")        # imported when a problem is first built

NAME = "chen_reduced_qp"
SOLVERS = ("CLARABEL", "OSQP", "SCS")

class _ReducedQP:
    """DPP statement of the reduced QP (25)–(26) in x for one (dim, rows)."""

    def __init__(self, dim: int, rows: int):
        self.x = cp.Variable(dim, name="x")
        self.L = cp.Parameter((dim, dim), name="L")
        self.g = cp.Parameter(dim, name="g")
        self.M = cp.Parameter((rows, dim), name="BN")
        self.r = cp.Parameter(rows, name="C_minus_BG0")
        self.problem = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(self.L @ self.x) + self.g @ self.x),
                                  [self.M @ self.x <= self.r])
        self.lock = threading.Lock()


_PROBLEMS = C.ProblemCache(NAME, _ReducedQP)


def parse_axis(options):
    """The ``axis`` option: None, "x" or "y"."""
    axis = options.get("axis")
    if axis is not None and not (isinstance(axis, str) and axis in ("x", "y")):
        raise ProblemError(f"{NAME}: axis must be 'x', 'y' or None, got {axis!r:.60}")
    return axis


def reduced_problem(stance, options):
    """Everything of eqs. (6)–(28) for this stance, in σ-scaled units (a dict)."""
    Q, p, w_c = C.quadratic_objective(stance, options)
    sigma = stance.scale()
    L, q = C.scaled_quadratic(stance, sigma, Q, p, w_c)
    free = stance.free
    m = len(free)
    Wt = stance.reduced_load() / sigma
    out = {"Q": Q, "p": p, "w_c": w_c, "sigma": sigma}
    if not Wt[2] < -1e-12:
        out["infeasible"] = ("the free feet carry no downward load (F̃_z >= 0): the global ratio "
                             "k = F̃_a/F̃_z is undefined and f_z >= 0 cannot hold")
        return out
    kx, ky = Wt[0] / Wt[2], Wt[1] / Wt[2]
    axis = parse_axis(options)
    if axis is None:
        axis = "y" if abs(ky) >= abs(kx) else "x"
    a, b = (0, 1) if axis == "x" else (1, 0)
    k = kx if axis == "x" else ky
    mu = stance.mu[free]
    out.update(axis=axis, k=k, k_x=kx, k_y=ky)
    if np.any(mu <= abs(k)):
        bad = [stance.names[free[i]] for i in np.flatnonzero(mu <= abs(k))]
        out["infeasible"] = (f"mu <= |k_{axis}| = {abs(k):.4g} at {', '.join(bad)}: the global ratio "
                             "alone exceeds the friction (mu* = sqrt(mu^2 - k^2) is imaginary)")
        return out
    mus = mu * np.sqrt(1.0 - (k / mu) ** 2)          # √(μ² − k²) without overflow at huge μ
    out["mu_star"] = mus
    n3 = 3 * m

    def equalities():                      # do not depend on μ: once per stance and μ variant
        ratio = np.zeros((m, n3))
        for i in range(m):
            ratio[i, 3 * i + a] = 1.0
            ratio[i, 3 * i + 2] = -k
        E = np.vstack([grasp_matrix(stance.positions[free]), ratio])
        return E, row_reduce(E, np.concatenate([-Wt, np.zeros(m)]))

    E, rr = stance.memo((NAME, "equalities", axis), equalities)
    out["rr"] = rr
    if rr.inconsistency > 0:
        out["infeasible"] = ("the equilibrium and global-ratio equations have no common solution "
                             f"(inconsistency {rr.inconsistency * sigma:.3g}); the contacts are "
                             "degenerate (collinear or coincident)")
        return out
    # inequalities (26): the band ±f_b − μ* f_z ≤ 0 (divided by 1 + μ*: O(1) for any μ), then
    # the bounds and torque limits of the one constraint builder
    rows, rhs = [], []
    eb, ez = np.eye(3)[b], np.eye(3)[2]
    for i in range(m):
        s = 1.0 / (1.0 + mus[i])
        for v in ((eb - mus[i] * ez) * s, (-eb - mus[i] * ez) * s):
            r = np.zeros(n3)
            r[3 * i:3 * i + 3] = v
            rows.append(r)
            rhs.append(0.0)
    built = inequality_rows(group([stance])[0], None)
    rows += list(built.dense(m)[0])
    rhs += list(built.h[0])
    B = np.array(rows).reshape(-1, n3)
    Cv = np.array(rhs)
    H = L.T @ L
    out.update(
        B=B, C=Cv, H=H, q=q, L=L,
        BN=B @ rr.N, r=Cv - B @ rr.G0,
        Hr=rr.N.T @ H @ rr.N, gr=rr.N.T @ (H @ rr.G0 + q),
        sizes={"forces": n3, "equalities": E.shape[0], "rank": rr.rank, "reduced": rr.dim,
               "inequalities": len(Cv)},
    )
    return out


#: Bounds of eq. (28) that cross by less than this (relative, scaled units) are one point
#: met by two constraints at once (e.g. Chen's case I at x = 0), not an empty interval.
INTERVAL_RTOL = 1e-12


def interval(BN: np.ndarray, r: np.ndarray) -> tuple[float, float]:
    """[b1, b2] of eq. (28): the x with BN x ≤ r for a single variable x (empty if b1 > b2).
    Bounds crossing by round-off only (``INTERVAL_RTOL``) collapse to their midpoint."""
    col = BN[:, 0]
    tol = 1e-13 * max(1.0, float(np.max(np.abs(col)))) if col.size else 0.0
    lo, hi = -math.inf, math.inf
    for c, v in zip(col, r):
        if c > tol:
            hi = min(hi, v / c)
        elif c < -tol:
            lo = max(lo, v / c)
        elif v < -1e-12:
            return math.inf, -math.inf  # 0·x ≤ v < 0: no x at all
    if lo > hi and lo - hi <= INTERVAL_RTOL * max(1.0, abs(lo), abs(hi)):
        lo = hi = 0.5 * (lo + hi)
    return lo, hi


def solve(stance, solver, options):
    """Chen's reduced QP of one stance: closed form when dim x = 1, the small QP otherwise."""
    from forcealloc._args import optional_boolean

    t0 = time.perf_counter()
    if solver is not None:
        C.cvxpy_solver_name(solver, "CLARABEL", SOLVERS)  # reject unknown names even if unused
    parse_axis(options)                                    # every option checked up front
    optional_boolean(options.get("closed_form", None), "closed_form", NAME)
    red = reduced_problem(stance, options)
    extras = {k: red[k] for k in ("axis", "k", "mu_star", "sizes") if k in red}
    name = "closed-form"
    if "infeasible" in red:
        return RawResult(None, "infeasible", math.nan, name, message=red["infeasible"], extras=extras,
                         certified="exact (global ratio / equalities)")
    rr, sigma = red["rr"], red["sigma"]
    dim = rr.dim
    from forcealloc._args import optional_boolean

    closed = optional_boolean(options.get("closed_form", None), "closed_form", NAME)
    if closed is True and dim != 1:
        raise NotApplicable(f"closed_form=True needs exactly one free variable; this stance has {dim} "
                            "(three free feet give one)")
    use_closed = dim == 1 and closed is not False
    solve_time = math.nan
    if dim == 0:
        x = np.zeros(0)
        if np.any(red["r"] < -1e-9):
            return RawResult(None, "infeasible", math.nan, name, extras=extras, message=(
                "the equalities fix the forces completely and they violate the inequalities (26)"),
                certified="exact (no freedom left)")
    elif use_closed:
        b1, b2 = interval(red["BN"], red["r"])
        extras["interval"] = (b1 * sigma, b2 * sigma)
        if b1 > b2:
            return RawResult(None, "infeasible", math.nan, name, extras=extras, message=(
                f"the constraints (26) leave an empty interval [b1, b2] = [{b1 * sigma:.4g}, "
                f"{b2 * sigma:.4g}] N for the design variable (eq. 28)"),
                certified="exact (empty interval, eq. 28)")
        a0, a1 = 0.5 * float(red["Hr"][0, 0]), float(red["gr"][0])
        if a0 > 1e-14:
            xv = -a1 / (2.0 * a0)
        elif a1 > 0:
            xv = -math.inf
        elif a1 < 0:
            xv = math.inf
        else:
            xv = 0.0
        xs = min(max(xv, b1), b2)
        if not math.isfinite(xs):
            return RawResult(None, "unbounded", math.nan, name, extras=extras,
                             message="the reduced objective is linear and the interval open on its descent side")
        x = np.array([xs])
        extras["vertex"] = xv * sigma
        solve_time = time.perf_counter() - t0
    else:
        name = C.cvxpy_solver_name(solver, "CLARABEL", SOLVERS)
        qp = _PROBLEMS.get((dim, len(red["r"])))
        lam, V = np.linalg.eigh(red["Hr"])
        with qp.lock:
            qp.L.value = np.sqrt(np.clip(lam, 0, None))[:, None] * V.T
            qp.g.value = red["gr"]
            qp.M.value = red["BN"]
            qp.r.value = red["r"]
            status, solve_time = C.run(qp.problem, name, options.get("solver_options"), "the reduced QP")
            x = None if qp.x.value is None else np.asarray(qp.x.value, dtype=float).copy()
        if status not in ("optimal", "inaccurate") or x is None:
            return RawResult(None, status, math.nan, name, solve_time, extras=extras)
        if status == "optimal":
            data = ConicData(H=red["Hr"], q=red["gr"], E=np.zeros((0, dim)), e=np.zeros(0),
                             C=red["BN"], d=red["r"])
            x, extras["polished"] = polish(data, x)
        if status != "optimal":
            G = rr.G0 + rr.N @ x
            forces = stance.fixed_forces()
            forces[stance.free] = G.reshape(-1, 3) * sigma
            return RawResult(forces, status, math.nan, name, solve_time, extras=extras)
    G = rr.G0 + rr.N @ x
    forces = stance.fixed_forces()
    forces[stance.free] = G.reshape(-1, 3) * sigma
    extras["x"] = x * sigma
    obj = C.physical_quadratic(stance, forces, red["Q"], red["p"], red["w_c"])
    return RawResult(forces, "optimal", obj, name, solve_time, extras=extras)


def confirm_infeasible(stance, options):
    """Is the reduced problem (26) infeasible?  The equalities and the global ratio are exact
    linear algebra (:func:`reduced_problem`); the inequalities BN x ≤ C − BĜ0 are decided by
    :func:`forcealloc.conic.certify.decide` (a verified point or a verified certificate)."""
    from forcealloc.conic.certify import decide
    from forcealloc.solution import FEASIBILITY_RTOL

    red = reduced_problem(stance, options)
    if "infeasible" in red:
        return "infeasible"
    dim = red["rr"].dim
    data = ConicData(H=np.zeros((dim, dim)), q=np.zeros(dim), E=np.zeros((0, dim)), e=np.zeros(0),
                     C=red["BN"], d=red["r"], kinds=["friction"] * len(red["r"]))
    return decide(data, tol=FEASIBILITY_RTOL).status


def batch(stance_batch, options):
    """Fast path: the closed form of eq. (28) for a whole batch of level stances with three
    free feet (dim x = 1), compiled one stance at a time (:mod:`._chen_kernel`): the same
    Gauss–Jordan elimination with complete pivoting as the declarative path, but the
    direction N of the line of solutions is normalised (same line, so the same forces);
    ``extras`` therefore omit x, the interval and the vertex, which are in N's units.  Four
    or more free feet (dim x ≥ 2): :func:`_batch_reduced`.  Degenerate contacts and a reduced
    objective that is not strictly convex are handed to the declarative path."""
    from forcealloc.batch import BatchResult

    b = stance_batch
    B, m = b.B, b.m
    out = BatchResult.empty(b, "closed-form")
    from forcealloc._args import optional_boolean

    closed = optional_boolean(options.get("closed_form", None), "closed_form", NAME)
    if b.level and (m > 3 or closed is False):
        return _batch_reduced(b, options)
    if not b.level or m != 3:
        return out
    axis = parse_axis(options)
    from . import _chen_kernel as K
    from forcealloc.objective import batch_physical_quadratic, free_quadratic

    Hf, qv = free_quadratic(b, options)
    sig = b.sigma[:, None]
    G = np.zeros((B, 9))
    k = np.zeros(B)
    use_y = np.zeros(B, dtype=np.bool_)
    mus = np.zeros((B, m))
    code = np.full(B, K.FALLBACK, dtype=np.int64)
    f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    rows = inequality_rows(b, None)               # bounds and torque limits: the one builder
    K.closed_form_all(f64(b.positions), f64(b.load / sig), f64(b.mu), f64(rows.V),
                      rows.contact.astype(np.int64), f64(rows.h),
                      -1 if axis is None else int(axis == "y"), f64(Hf), f64(qv),
                      G, k, use_y, mus, code)
    free_forces = (G * sig).reshape(B, m, 3)
    good = code == K.OPTIMAL
    out.status[good] = "optimal"
    out.status[(code == K.NO_LOAD) | (code == K.SLIP) | (code == K.EMPTY)] = "infeasible"
    out.forces[good] = free_forces[good]
    out.objective[good] = batch_physical_quadratic(b, free_forces, options)[good]
    def message(r):
        if code[r] == K.NO_LOAD:
            return ("the free feet carry no downward load (F̃_z >= 0): the global ratio "
                    "k = F̃_a/F̃_z is undefined and f_z >= 0 cannot hold")
        if code[r] == K.SLIP:
            return (f"mu <= |k| = {abs(k[r]):.4g} at some feet: the global ratio alone "
                    "exceeds the friction (mu* = sqrt(mu^2 - k^2) is imaginary)")
        return "the constraints (26) leave an empty interval [b1, b2] for the design variable (eq. 28)"

    out.message = message
    out.extras = {"axis": np.where(use_y, "y", "x").astype(object), "k": k, "mu_star": mus,
                  "dim": np.full(B, 1)}
    out.certified = "exact algebra (eqs. 6–15, 28: the closed form's interval is empty)"
    return out


def _batch_reduced(b, options):
    """Fast path of the generic reduced QP (four or more free feet, or ``closed_form=False``):
    eqs. (6)–(26) built per stance exactly as the declarative path does
    (:func:`reduced_problem`), the QPs in x of one (dim x, rows) shape solved together by the
    batched interior-point method of :mod:`forcealloc.conic.ipm` with its active-set polish
    (where the declarative path polishes Clarabel's point).  Stances the algebra proves
    infeasible are reported so; a Farkas certificate of (26) proves the rest infeasible;
    everything not polished and certified goes to the declarative path."""
    from forcealloc.batch import BatchResult
    from forcealloc.conic import ipm
    from forcealloc.objective import batch_physical_quadratic

    out = BatchResult.empty(b, "forcealloc-ipm")
    B, m = b.B, b.m
    reds = [reduced_problem(s, options) for s in b.stances]
    msgs: dict[int, str] = {}
    shapes: dict[tuple, list[int]] = {}
    for r, red in enumerate(reds):
        if "infeasible" in red:
            out.status[r] = "infeasible"
            msgs[r] = red["infeasible"]
        elif red["rr"].dim >= 1:
            shapes.setdefault((red["rr"].dim, len(red["r"])), []).append(r)
    free_forces = np.full((B, m, 3), np.nan)
    xs: list = [None] * B
    for (dim, rows), idx in shapes.items():
        prob = ipm.BatchConeQP(P=np.stack([reds[r]["Hr"] for r in idx]),
                               c=np.stack([reds[r]["gr"] for r in idx]),
                               G=np.stack([reds[r]["BN"] for r in idx]),
                               h=np.stack([reds[r]["r"] for r in idx]), n_lin=rows, n_soc=0)
        res = ipm.solve_batch(prob, polish=True)
        for j, r in enumerate(idx):
            if res.status[j] == ipm.OPTIMAL and res.polished[j]:
                rr = reds[r]["rr"]
                free_forces[r] = (rr.G0 + rr.N @ res.u[j]).reshape(m, 3) * reds[r]["sigma"]
                xs[r] = res.u[j] * reds[r]["sigma"]
                out.status[r] = "optimal"
            elif res.status[j] == ipm.INFEASIBLE:
                out.status[r] = "infeasible"
                msgs[r] = "no design variable x satisfies the inequalities (26) (Farkas certificate)"
    good = out.status == "optimal"
    out.forces[good] = free_forces[good]
    out.objective[good] = batch_physical_quadratic(b, free_forces, options)[good]
    out.message = lambda r: msgs.get(r, "")
    out.extras = {"axis": np.array([red.get("axis", "") for red in reds], dtype=object),
                  "k": np.array([red.get("k", np.nan) for red in reds]),
                  "dim": np.array([red["rr"].dim if "rr" in red else -1 for red in reds]),
                  "x": np.array(xs, dtype=object)}
    out.certified = "exact algebra (eqs. 6–15) or a Farkas certificate of (26) (forcealloc-ipm)"
    return out


def program(stance, options):
    """Chen's problem (6)–(19) in the forces, for :func:`forcealloc.sensitivity`: the QP
    ½GᵀQG + pᵀG (+ ½w_c‖G − G_prev‖²) with equilibrium, the ratio rows f_ai = k f_zi
    (all but the last free foot's, which the force balance implies), the band
    ±f_bi − μ*ᵢ f_zi ≤ 0 with k = F̃_a/F̃_z and μ*ᵢ = √(μᵢ² − k²) functions of θ, the normal
    bounds and torque limits.  The tied axis is held: where |k_x| = |k_y| (and ``axis`` is
    not given) a change of the load switches it, so there is no derivative with respect to
    the load there (``Program.not_wrt``); the other parameters keep theirs."""
    import casadi as ca

    from forcealloc.sensitivity import (Program, bound_rows, quadratic_expression, reduced_load,
                                        shared_forces, symbols)

    theta, vec = symbols(stance.n)
    free = list(stance.free)
    G = ca.SX.sym("G", 3 * len(free))
    forces, eq = shared_forces(stance, G, theta)
    Wt = reduced_load(stance, theta)                              # F̃, M̃ as functions of θ
    W0 = stance.reduced_load()
    axis = parse_axis(options)
    not_wrt = {}
    if axis is None:
        kx, ky = abs(W0[0] / W0[2]), abs(W0[1] / W0[2])
        if abs(kx - ky) <= 1e-9 * max(kx, ky, 1e-300):
            not_wrt["load"] = (f"{NAME}'s tied axis (the larger |k|) switches where |k_x| = |k_y| "
                               "(a vertical load has k_x = k_y = 0); give axis= to hold it")
        axis = "y" if ky >= kx else "x"
    a, b = (0, 1) if axis == "x" else (1, 0)
    k = Wt[a] / Wt[2]
    ratio, rows, kinds = [], [], []
    for j, i in enumerate(free):
        f = forces[i]
        name = stance.contacts[i].name or f"c{i}"
        if j < len(free) - 1:
            ratio.append(f[a] - k * f[2])
        mus = ca.sqrt(theta["mu"][i] ** 2 - k ** 2)
        rows += [f[b] - mus * f[2], -f[b] - mus * f[2]]
        kinds += [("friction", name, "linear")] * 2
    more, more_kinds = bound_rows(stance, forces, theta, SPEC.enforced(options), normal=lambda i, f: f[2])
    return Program(x=G, f=quadratic_expression(stance, forces, theta, options),
                   eq=ca.vertcat(eq, *ratio), rows=ca.vertcat(*(rows + more)),
                   kinds=kinds + more_kinds, free=free, theta=theta, theta_vec=vec, not_wrt=not_wrt)


SPEC = register(MethodSpec(
    name=NAME, kind="reduced QP", backend="numpy+cvxpy",
    reference="Chen et al. 2000 eqs. (6)-(28)", friction="cone", solve=solve,
    default_solver="closed-form / CLARABEL", solvers=SOLVERS,
    options={"axis": "tangential axis tied to the global ratio ('x'|'y'; default: larger |k|)",
             "Q": "objective Hessian (default I)", "p": "linear term (default 0)",
             "w_c": "continuity weight against Stance.previous (default 0)",
             "closed_form": "None: closed form when dim x = 1; False: always the generic QP",
             "solver_options": "dict of solver options (generic QP)"},
    level_ground_only=True, min_contacts=3, confirm_infeasible=confirm_infeasible,
    batch=batch, batch_solver="closed-form", batch_options=("axis", "Q", "p", "closed_form"),
    previous="chained", chain_options=("w_c",), batch_couples=("Q", "p"),
    differentiable="program", symbolic=program,
    summary="f_a = k f_z on the larger-ratio axis, |f_b| <= mu* f_z; equalities eliminated, "
            "closed form when dim x = 1",
))
