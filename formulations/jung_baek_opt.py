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
force from one sample to the next); the paper's "ε = 0.3–0.5" is quoted without units and
sample time, so it is not reused as a number.  ``epsilon=None`` (default) drops (12).

Deviations: (10) uses the tangential magnitude ‖f_t‖ (the paper's |f_x|; its legs drive
along x only) so that "no slip" is the exact Coulomb cone.  Without ``Stance.previous``
there is no previous sample: f⁻ := f⁺, so (8) then penalises the perturbation itself and
(12) bounds |Δf| ≤ ε.  The paper solves the problem with ADS (SQP + feasible directions);
here it is a convex QP (CVXPY, Clarabel by default), DPP-compiled once per shape and solved
in load-scaled units.  When (10)–(12) cannot all hold the stance is ``infeasible`` — the
method never reports a slipping distribution as optimal.  ``objective`` = Φ of (8) [N²].

Options: ``alpha``, ``normalize`` (as ``jung_baek_target``), ``epsilon`` [N/sample],
``solver_options``.
"""

from __future__ import annotations

import math
import threading

import numpy as np

import cvxpy as cp

from forcealloc.errors import ProblemError
from forcealloc.registry import MethodSpec, RawResult, register

from . import _cvxpy as C
from . import _level
from .jung_baek_target import target_normals
from .pseudo_inverse import horizontal_check

NAME = "jung_baek_opt"
SOLVERS = ("CLARABEL", "OSQP", "SCS")

_CACHE: dict[tuple, "_Problem"] = {}
_LOCK = threading.Lock()


class _Problem:
    """DPP statement of (8)–(12) in Δf/σ for one shape (m, finite bounds, has ε)."""

    def __init__(self, m, lo, hi, has_eps):
        self.lock = threading.Lock()
        self.df = df = cp.Variable(m, name="delta_f")
        self.A = cp.Parameter((3, m), name="A")
        self.c1 = cp.Parameter(m, name="fplus_minus_fprev")
        self.mu = cp.Parameter(m, nonneg=True, name="mu")
        self.c2 = cp.Parameter(m, name="mu_fplus_minus_ft")
        cons = [self.A @ df == 0, cp.multiply(self.mu, df) + self.c2 >= 0]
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
        obj = cp.sum_squares(df + self.c1) + cp.sum_squares(cp.multiply(self.mu, df) + self.c2)
        self.problem = cp.Problem(cp.Minimize(obj), cons)


def _get(key):
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = _Problem(*key)
        return _CACHE[key]


def parse_epsilon(options):
    eps = options.get("epsilon", None)
    if eps is None:
        return None
    try:
        eps = float(eps)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"epsilon must be a number of newtons >= 0 or None, got {eps!r}") from exc
    if math.isnan(eps) or eps < 0:
        raise ProblemError(f"epsilon (N per sample, eq. 12) must be >= 0, got {eps}")
    return None if math.isinf(eps) else eps


def solve(stance, solver, options):
    name = C.cvxpy_solver_name(solver, "CLARABEL", SOLVERS)
    eps = parse_epsilon(options)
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
    prob = _get((len(free), lo, hi, eps is not None))
    extras = {"tangential": source, "target_solution": fplus, "target": p, "F_act": F_act}
    with prob.lock:
        prob.A.value = A
        prob.c1.value = (fplus - fprev) / sigma
        prob.mu.value = mu
        prob.c2.value = (mu * fplus - ftn) / sigma
        if prob.lo is not None:
            prob.lo.value = (np.array([c.fz_min for c in contacts if math.isfinite(c.fz_min)])
                             - fplus[list(np.flatnonzero(lo))]) / sigma
        if prob.hi is not None:
            prob.hi.value = (np.array([c.fz_max for c in contacts if math.isfinite(c.fz_max)])
                             - fplus[list(np.flatnonzero(hi))]) / sigma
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
    phi = float(np.sum((fz - fprev) ** 2) + np.sum((mu * fz - ftn) ** 2))
    extras["delta_f"] = df
    return RawResult(_level.assemble(stance, ft, fz), status, phi, name, t_solver, extras=extras)


SPEC = register(MethodSpec(
    name=NAME, kind="QP", backend="cvxpy",
    reference="Jung & Baek 2000 eqs. (7)-(12)", friction="cone", solve=solve,
    default_solver="CLARABEL", solvers=SOLVERS,
    options={"alpha": "weight of the actuator forces in the target (default 0.5)",
             "normalize": "scale F_act to the norm of A⁺w (default True)",
             "epsilon": "continuity bound (12) in N per sample (default None: none)",
             "solver_options": "dict of solver options"},
    level_ground_only=True, min_contacts=3, enforces=("friction", "normal_min", "normal_max"),
    summary="Δf in null(A) minimising (8) with no-slip (10), bounds (11), continuity (12)",
))
