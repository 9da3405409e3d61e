r"""Shared machinery of the CasADi formulations (``balance_qp``, ``smooth_cone``, ``min_torque``).

One statement per method, for a fixed number m of *slots* (the free contacts of a stance,
or — for a gait cycle chained sample to sample — one slot per leg):

* variables  x = G/σ  (3m; forces of the free contacts over the stance's force scale σ =
  :meth:`Stance.scale`, so the solvers see O(1) numbers at any load);
* parameters P, one column per stance (positions, contact frames R = [t1 t2 n], μ, the
  reduced load w = W̃/σ with W̃ = W + A_fixed G_fixed (Chen eq. 14), method weights, torque
  rows), packed from a :class:`~forcealloc.batch.StanceBatch` by :func:`pack`;
* the constraint rows, per slot i: the friction rows of the method (see ``FRICTION``), the
  normal-force row nᵢ·xᵢ, one row Tₖ xᵢ per finite torque limit, then (exact equilibrium)
  the six rows A x; their bounds are numbers, not structure: a slot that is not in contact
  (a swinging leg of a padded cycle) has x fixed at 0 and every row free.

The symbolic expressions are CasADi SX; the QPs go to ``casadi.conic`` (qpOASES by default,
DAQP, OSQP, qrqp) and the NLPs to ``casadi.nlpsol`` (IPOPT by default).  A whole batch is one
call of the solver's ``Function.map`` (``mapaccum`` for a chained cycle), which returns the
multipliers too: a batch answer is reported ``optimal`` only when the KKT conditions hold at
it (stationarity and complementarity checked here, feasibility by
:func:`forcealloc.batch.verify`), else the sample is handed to the per-stance path, where the
solver's own return status is read.

The compiled functions are cached per (method statement, slots, torque rows, solver, solver
options) — ``fa.cache_info()`` reports them.
"""

from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

import casadi as ca

from forcealloc._locks import CASADI, STDOUT
from forcealloc.errors import ProblemError, SolverError
from forcealloc.friction_models import FrictionModel, friction_model

__all__ = ["Statement", "friction_rows", "Compiled", "compiled", "pack", "bounds", "solve_one", "certify", "kkt_ok",
           "codegen_function", "write_c", "PLUGINS"]

#: forcealloc solver name → CasADi plugin, and whether it is a QP (conic) or NLP (nlpsol).
PLUGINS = {"QPOASES": ("qpoases", "conic"), "DAQP": ("daqp", "conic"), "OSQP": ("osqp", "conic"),
           "QRQP": ("qrqp", "conic"), "IPOPT": ("ipopt", "nlpsol"),
           "SQPMETHOD": ("sqpmethod", "nlpsol")}

def friction_rows(st: "Statement") -> int:
    """Friction rows per slot, from the statement's friction model
    (:meth:`forcealloc.FrictionModel.casadi`): the outer pyramid's four faces
    ±t_k·x − μ n·x ≤ 0; the smooth cone μ n·x − sqrt(‖t·x‖² + ε/σ²) ≥ 0; the exact cone
    written μ²(n·x)² − ‖t·x‖² ≥ 0 (with n·x ≥ 0 from the normal row); none when the friction
    is a penalty in the objective (``barrier``)."""
    return 0 if st.barrier else st.friction.casadi_rows

#: Default solver settings: silent, and tight enough for the 1e-6 σ truthfulness check.
DEFAULT_OPTIONS = {
    "qpoases": {"printLevel": "none", "error_on_fail": False},
    "daqp": {"error_on_fail": False},
    "osqp": {"error_on_fail": False, "osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                                              "max_iter": 200000, "polish": True}},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
             "error_on_fail": False},
    "ipopt": {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
              "ipopt.tol": 1e-11, "ipopt.constr_viol_tol": 1e-11, "ipopt.max_iter": 500,
              "error_on_fail": False},
    "sqpmethod": {"qpsol": "qrqp", "print_header": False, "print_iteration": False,
                  "print_status": False, "print_time": False, "error_on_fail": False,
                  # capped: on an infeasible stance qrqp's default 1000 iterations per
                  # subproblem made one map call 10-30 ms per stance; converging stances
                  # take < 10 SQP iterations (measured on 1000 random ones)
                  "qpsol_options": {"print_iter": False, "print_header": False,
                                    "print_info": False, "error_on_fail": False, "max_iter": 50},
                  "tol_pr": 1e-12, "tol_du": 1e-12, "max_iter": 25},
}


@dataclass(frozen=True)
class Statement:
    """What a method solves (the structure, not the numbers).

    friction: a :class:`~forcealloc.FrictionModel` (or its registry name) whose CasADi rows
    are stated; objective: ``"balance"`` (‖A x + w‖²_S + α‖x − x_prev‖² + ε‖x‖²),
    ``"min_norm"`` (½‖x‖²) or ``"torque"`` (Σ xᵢᵀ Hᵢ xᵢ, Hᵢ = Tᵢᵀ qᵢ Tᵢ); equilibrium:
    ``"exact"`` (rows A x = −w) or ``"soft"`` (in the objective); ``barrier``: the friction
    model is not stated as rows but as OCS2's relaxed log barrier in the objective (the
    smooth cone's)."""

    friction: FrictionModel
    objective: str
    equilibrium: str
    barrier: bool = False

    def __post_init__(self):
        object.__setattr__(self, "friction", friction_model(self.friction))


# ---------------------------------------------------------------------------- parameters

def _layout(m: int, K: int) -> dict[str, tuple[int, int]]:
    """Offsets of the parameter vector's blocks (name → (start, length))."""
    sizes = [("p", 3 * m), ("R", 9 * m), ("mu", m), ("H", 9 * m), ("w", 6), ("S", 6),
             ("alpha", 1), ("eps", 1), ("eps_s", 1), ("sigma", 1), ("bar_mu", 1),
             ("bar_delta", 1), ("T", 3 * K)]
    out, k = {}, 0
    for name, n in sizes:
        out[name] = (k, n)
        k += n
    out["size"] = (k, 0)
    return out


def pack(batch, weights: Mapping[str, Any], H: np.ndarray | None = None) -> np.ndarray:
    """(n_P, B) parameter columns of a :class:`~forcealloc.batch.StanceBatch` (module docstring);
    ``weights``: S (6,), alpha (scalar or (B,): 0 where a stance has no G_prev), eps,
    epsilon [N²], barrier_mu, barrier_delta [N] as the
    method needs them; ``H``: (B, m, 3, 3) per-contact Hessian blocks (``"torque"``)."""
    B, m = batch.B, batch.m
    K = len(batch.torque_row)
    lay = _layout(m, K)
    X = np.zeros((lay["size"][0], B))
    sigma = batch.sigma

    def put(name, values):
        s, n = lay[name]
        X[s:s + n] = np.asarray(values, dtype=float).reshape(B, n).T

    put("p", batch.positions)
    put("R", batch.frames)
    put("mu", batch.mu)
    if H is not None:
        put("H", H)
    put("w", batch.load / sigma[:, None])
    put("S", np.broadcast_to(np.asarray(weights.get("S", np.ones(6)), dtype=float), (B, 6)))
    put("alpha", np.broadcast_to(np.asarray(weights.get("alpha", 0.0), dtype=float), (B,)))
    put("eps", np.full(B, float(weights.get("eps", 0.0))))
    put("eps_s", float(weights.get("epsilon", 0.0)) / sigma ** 2)
    put("sigma", sigma)
    put("bar_mu", np.full(B, float(weights.get("barrier_mu", 0.0))))
    put("bar_delta", np.full(B, float(weights.get("barrier_delta", 1.0))))
    if K:
        put("T", batch.torque_map)
    return X


def bounds(batch, st: Statement, active: np.ndarray | None = None):
    """(lbx, ubx, lbg, ubg), each (·, B), of the batch's problems: free slots unbounded,
    ``active`` False slots (legs not in contact) fixed at 0 with every row free."""
    B, m = batch.B, batch.m
    K = len(batch.torque_row)
    nf = friction_rows(st)
    act = np.ones((B, m), dtype=bool) if active is None else active
    inf = math.inf
    lbx = np.where(np.repeat(act, 3, axis=1), -inf, 0.0).T
    ubx = -lbx
    sig = batch.sigma[:, None]
    rows_lo, rows_hi = [], []
    if nf:
        lo_f, hi_f = st.friction.casadi_bounds
        rows_lo.append(np.where(act[:, :, None], lo_f, -inf) * np.ones((B, m, nf)))
        rows_hi.append(np.where(act[:, :, None], hi_f, inf) * np.ones((B, m, nf)))
    lo_n = batch.fz_min / sig
    if nf and st.friction.casadi_nonneg_normal:
        lo_n = np.maximum(lo_n, 0.0)           # the squared cone needs n·x ≥ 0 stated
    rows_lo.append(np.where(act, lo_n, -inf)[:, :, None])
    rows_hi.append(np.where(act, batch.fz_max / sig, inf)[:, :, None])
    lbg = [np.concatenate(rows_lo, axis=2).reshape(B, -1)]
    ubg = [np.concatenate(rows_hi, axis=2).reshape(B, -1)]
    if K:
        on = act[:, batch.torque_row]
        lbg.append(np.where(on, -batch.tau_max / sig, -inf))
        ubg.append(np.where(on, batch.tau_max / sig, inf))
    if st.equilibrium == "exact":
        w = -batch.load / sig
        lbg.append(w)
        ubg.append(w)
    return lbx, ubx, np.concatenate(lbg, axis=1).T, np.concatenate(ubg, axis=1).T


# ---------------------------------------------------------------------------- expressions

def _expressions(st: Statement, m: int, torque_row: tuple[int, ...]):
    """SX (x, P, xp, f, g): variables, parameters, previous forces, objective, rows."""
    K = len(torque_row)
    lay = _layout(m, K)
    x = ca.SX.sym("x", 3 * m)
    P = ca.SX.sym("P", lay["size"][0])
    xp = ca.SX.sym("x_prev", 3 * m)

    def blk(name):
        s, n = lay[name]
        return P[s:s + n]

    p, R, mu, H, w, S = blk("p"), blk("R"), blk("mu"), blk("H"), blk("w"), blk("S")
    alpha, eps, eps_s = blk("alpha"), blk("eps"), blk("eps_s")
    sigma, bar_mu, bar_delta, T = blk("sigma"), blk("bar_mu"), blk("bar_delta"), blk("T")
    rows, force, moment = [], 0, 0
    local = []
    for i in range(m):
        f = x[3 * i:3 * i + 3]
        Ri = ca.reshape(R[9 * i:9 * i + 9], 3, 3).T          # row-major (3, 3): columns t1 t2 n
        t1, t2, fn = (ca.dot(Ri[:, c], f) for c in range(3))
        local.append((t1, t2, fn))
        pi = p[3 * i:3 * i + 3]
        force = force + f
        moment = moment + ca.cross(pi, f)
        if not st.barrier:
            rows += [e for e, _, _ in st.friction.casadi(t1, t2, fn, mu[i], eps_s)]
        rows.append(fn)
    for k, c in enumerate(torque_row):
        rows.append(ca.dot(T[3 * k:3 * k + 3], x[3 * c:3 * c + 3]))
    Ax = ca.vertcat(force, moment)
    if st.equilibrium == "exact":
        rows += [Ax[j] for j in range(6)]
    if st.objective == "balance":
        r = Ax + w
        obj = ca.sum1(S * r ** 2) + alpha * ca.sumsqr(x - xp) + eps * ca.sumsqr(x)
    elif st.objective == "min_norm":
        obj = 0.5 * ca.sumsqr(x)
        if st.barrier:
            # OCS2's relaxed log barrier on h = μ f_n − sqrt(‖f_t‖² + ε) in newtons, over σ²
            for i, (t1, t2, fn) in enumerate(local):
                h = sigma * (mu[i] * fn - ca.sqrt(t1 ** 2 + t2 ** 2 + eps_s))
                quad = 0.5 * ((h - 2 * bar_delta) / bar_delta) ** 2 - 0.5 - ca.log(bar_delta)
                obj += bar_mu * ca.if_else(h > bar_delta, -ca.log(h), quad) / sigma ** 2
    elif st.objective == "torque":
        obj = 0
        for i in range(m):
            Hi = ca.reshape(H[9 * i:9 * i + 9], 3, 3).T
            f = x[3 * i:3 * i + 3]
            obj += ca.dot(f, ca.mtimes(Hi, f))
    else:  # pragma: no cover - statements are fixed by the method modules
        raise ValueError(st.objective)
    return x, P, xp, obj, ca.vertcat(*rows)


# ---------------------------------------------------------------------------- compiled functions

_CACHE: dict[tuple, Any] = {}
_LOCK = threading.RLock()
_STATS = {"builds": 0, "hits": 0}


def _freeze(v):
    if isinstance(v, Mapping):
        return tuple(sorted((k, _freeze(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def _cached(key, build):
    with _LOCK:
        if key in _CACHE:
            _STATS["hits"] += 1
            return _CACHE[key]
    f = build()
    with _LOCK:
        _STATS["builds"] += 1
        _CACHE[key] = f
    return f


def cache_info() -> dict[str, Any]:
    """{"backend": "casadi", "builds", "hits", "size"}."""
    with _LOCK:
        return {"backend": "casadi", **_STATS, "size": len(_CACHE)}


def clear_cache() -> None:
    """Forget every compiled CasADi function."""
    with _LOCK:
        _CACHE.clear()
        _STATS.update(builds=0, hits=0)


def plugin(solver: str | None, default: str, allowed: tuple[str, ...]) -> tuple[str, str, str]:
    """(forcealloc name, CasADi plugin, "conic" | "nlpsol") of a solver name (case-insensitive)."""
    name = (solver or default).upper()
    if name not in allowed:
        raise SolverError(f"solver {solver!r} is not available for this method; choose one of "
                          f"{', '.join(allowed)}")
    plug, kind = PLUGINS[name]
    has = ca.has_conic if kind == "conic" else ca.has_nlpsol
    if not has(plug):
        raise SolverError(f"the CasADi plugin {plug!r} is not installed with this casadi "
                          f"{ca.__version__}; choose one of {', '.join(allowed)}")
    return name, plug, kind


def _merge(base: Mapping, extra: Mapping) -> dict:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def _plugin_options(plug: str, solver_options: Mapping[str, Any]) -> dict:
    return _merge(DEFAULT_OPTIONS.get(plug, {}), solver_options)


#: CasADi plugins whose interface starts a call from the previous call of the same memory:
#: qpOASES hot-starts from the last active set once a memory has been used (CasADi's
#: ``QpoasesInterface::solve`` calls ``hotstart`` after the first call) and OSQP from its last
#: iterate, so the same stance gave answers 1e-15–1e-11 apart depending on what was solved
#: before.  Each call of these gets a new instance (:meth:`Compiled.fresh`): a cold start,
#: bit for bit the same answer on repeat (≈ 0.4 ms more per qpOASES stance, measured).
STATEFUL = frozenset({"qpoases", "osqp"})


class Compiled:
    """The CasADi functions of one statement at one size: the solver (conic or nlpsol, one
    per call for a :data:`STATEFUL` plugin: :meth:`fresh`), the SX evaluation of its data
    (``data``: P, x_prev → H, g, A for a QP), and a ``kkt`` SX function (x, P, x_prev, λ_g,
    λ_x → stationarity residual, rows).  Calls of the solvers hold
    :data:`forcealloc._locks.CASADI`."""

    def __init__(self, st: Statement, m: int, torque_row: tuple[int, ...], plug: str, kind: str,
                 solver_options: Mapping[str, Any]):
        self.st, self.m, self.kind, self.plug, self.K = st, m, kind, plug, len(torque_row)
        x, P, xp, f, g = _expressions(st, m, torque_row)
        self.n_g = g.shape[0]
        opts = _plugin_options(plug, solver_options)
        lam_g = ca.SX.sym("lam_g", self.n_g)
        lam_x = ca.SX.sym("lam_x", 3 * m)
        lag_grad = ca.gradient(f + ca.dot(lam_g, g), x) + lam_x
        cse = {"cse": True}                   # common subexpressions: A appears in every row
        self.kkt = ca.Function("kkt", [x, P, xp, lam_g, lam_x], [lag_grad, g], cse)
        self.objective = ca.Function("objective", [x, P, xp], [f], cse)
        if kind == "conic":
            Hs, gs = ca.hessian(f, x)
            A = ca.jacobian(g, x)
            g0 = ca.substitute(gs, x, ca.DM.zeros(3 * m))
            A0 = ca.substitute(A, x, ca.DM.zeros(3 * m))
            H0 = ca.substitute(Hs, x, ca.DM.zeros(3 * m))
            self.data = ca.Function("data", [P, xp], [H0, g0, A0], cse)
            shape = {"h": H0.sparsity(), "a": A0.sparsity()}
            self._make = lambda: ca.conic("qp", plug, shape, opts)
        else:
            problem = {"x": x, "p": ca.vertcat(P, xp), "f": f, "g": g}
            self._make = lambda: ca.nlpsol("nlp", plug, problem, opts)
        self.stateful = plug in STATEFUL
        with quiet(self):                     # qpOASES prints its banner when made
            self.solver = self._make()        # a rejected setting raises here, at build time
        self._maps: dict[tuple, Any] = {}

    def fresh(self):
        """The solver for one call: the compiled one, or a new instance of a
        :data:`STATEFUL` plugin (its banner silenced)."""
        if not self.stateful:
            return self.solver
        with quiet(self):
            return self._make()

    def _wrapped(self):
        """MX function (P, x_prev, lbx, ubx, lbg, ubg) → (x, λ_g, λ_x, ∇ₓL, g(x), f(x)): the
        solve and what its KKT check and objective need, in one call."""
        solver = self.fresh()
        m3 = 3 * self.m
        P = ca.MX.sym("P", self.kkt.size1_in(1))
        xp = ca.MX.sym("xp", m3)
        lbx, ubx = ca.MX.sym("lbx", m3), ca.MX.sym("ubx", m3)
        lbg, ubg = ca.MX.sym("lbg", self.n_g), ca.MX.sym("ubg", self.n_g)
        if self.kind == "conic":
            H, g, A = self.data(P, xp)
            r = solver(h=H, g=g, a=A, lbx=lbx, ubx=ubx, lba=lbg, uba=ubg)
            lam = r["lam_a"]
        else:
            r = solver(x0=ca.DM.zeros(m3), p=ca.vertcat(P, xp), lbx=lbx, ubx=ubx,
                            lbg=lbg, ubg=ubg)
            lam = r["lam_g"]
        stat, rows = self.kkt(r["x"], P, xp, lam, r["lam_x"])
        obj = self.objective(r["x"], P, xp)
        return ca.Function("one", [P, xp, lbx, ubx, lbg, ubg],
                           [r["x"], lam, r["lam_x"], stat, rows, obj])

    def mapped(self, B: int):
        """The solver over B stances in one call (``Function.map``, two threads); built anew
        for each call of a :data:`STATEFUL` plugin (its instances then start every batch
        cold, and one batch gives the same answers on repeat)."""
        return self._kept(("map", B), lambda: self._wrapped().map(B, "thread", 2))

    def _kept(self, key: tuple, build):
        """``build()``, cached under ``key`` — except for a :data:`STATEFUL` plugin, whose
        maps hold solver instances that must start cold: those are built for each call."""
        if self.stateful:
            return build()
        if key not in self._maps:
            self._maps[key] = build()
        return self._maps[key]

    def chained(self, B: int):
        """B stances in order (``Function.mapaccum``), the state the last one's leg forces in
        newtons: (G_0, P, lbx, ubx, lbg, ubg, G_fixed, active) → (G_k, then the outputs of
        :meth:`_wrapped`), with x_prev = active · G_{k−1} / σ_k and G_k = σ_k x_k + G_fixed,k."""
        def build():
            one = self._wrapped()
            m3 = 3 * self.m
            s_sigma = _layout(self.m, self.K)["sigma"][0]
            state = ca.MX.sym("state", m3)
            P = ca.MX.sym("P", self.kkt.size1_in(1))
            lbx, ubx = ca.MX.sym("lbx", m3), ca.MX.sym("ubx", m3)
            lbg, ubg = ca.MX.sym("lbg", self.n_g), ca.MX.sym("ubg", self.n_g)
            xfix, act = ca.MX.sym("xfix", m3), ca.MX.sym("act", m3)
            sigma = P[s_sigma]
            out = one(P, act * state / sigma, lbx, ubx, lbg, ubg)
            step = ca.Function("step", [state, P, lbx, ubx, lbg, ubg, xfix, act],
                               [sigma * out[0] + xfix, *out])
            return step.mapaccum("chain", B)

        return self._kept(("chain", B), build)


def compiled(st: Statement, m: int, torque_row, solver: str, default: str, allowed,
             solver_options: Mapping[str, Any] | None = None) -> tuple[Compiled, str]:
    """The cached :class:`Compiled` of a statement (and the forcealloc solver name)."""
    name, plug, kind = plugin(solver, default, allowed)
    so = dict(solver_options or {})
    key = (st, int(m), tuple(int(r) for r in torque_row), plug, _freeze(so))
    try:
        with CASADI:
            return _cached(key, lambda: Compiled(st, m, tuple(key[2]), plug, kind, so)), name
    except RuntimeError as exc:      # a CasADi plugin rejecting a setting
        raise ProblemError(f"solver_options rejected by CasADi {plug}: {exc}") from None


# ---------------------------------------------------------------------------- checks

#: KKT tolerances of a batch answer (σ-scaled units: forces and multipliers O(1)).
KKT_TOL = 1e-6


def kkt_ok(stationarity: np.ndarray, lam: np.ndarray, val: np.ndarray, lb: np.ndarray,
           ub: np.ndarray, scale: np.ndarray, tol: float = KKT_TOL) -> np.ndarray:
    """(B,) the KKT conditions hold: the point is feasible (lb − tol·scale ≤ val ≤ ub +
    tol·scale), ‖∇ₓL‖∞ ≤ tol·scale, and every multiplier has the sign of an active bound and
    vanishes with its slack (|λ|·slack ≤ tol·scale², CasADi's convention: λ > 0 at an upper
    bound, λ < 0 at a lower one).  Arrays are (·, B)."""
    with np.errstate(invalid="ignore"):
        ok = np.all(np.abs(stationarity) <= tol * scale, axis=0)
        ok &= np.all(~(val < lb - tol * scale) & ~(val > ub + tol * scale), axis=0)
        up = np.where(lam > 0, lam * np.where(np.isfinite(ub), ub - val, np.inf), 0.0)
        lo = np.where(lam < 0, -lam * np.where(np.isfinite(lb), val - lb, np.inf), 0.0)
        ok &= np.all(np.nan_to_num(np.maximum(up, lo), nan=np.inf) <= tol * scale ** 2, axis=0)
    return ok & np.all(np.isfinite(stationarity), axis=0)


# ---------------------------------------------------------------------------- solving

NLP_STATUS = {"Solve_Succeeded": "optimal", "Infeasible_Problem_Detected": "infeasible",
              "Solved_To_Acceptable_Level": "inaccurate", "Maximum_Iterations_Exceeded": "inaccurate",
              "Restoration_Failed": "inaccurate", "Search_Direction_Becomes_Too_Small": "inaccurate",
              "Diverging_Iterates": "unbounded",
              "SOLVER_RET_SUCCESS": "optimal", "SOLVER_RET_INFEASIBLE": "infeasible",
              "SOLVER_RET_LIMITED": "inaccurate"}


def status_of(stats: Mapping[str, Any], kind: str) -> tuple[str, str]:
    """(forcealloc status, the solver's own word) from a CasADi solver's ``stats()``."""
    word = str(stats.get("return_status", stats.get("unified_return_status", "")))
    if stats.get("success"):
        return "optimal", word
    if kind == "nlpsol" and word in NLP_STATUS:
        return NLP_STATUS[word], word
    low = word.lower()
    if "infeas" in low:
        return "infeasible", word
    if "unbound" in low:
        return "unbounded", word
    return ("inaccurate" if word else "error"), word


class _Mute:
    """``sys.stdout`` for the length of a qpOASES call: what the calling thread and CasADi's
    own worker threads (a map's, seen by Python as dummy threads) write is dropped — that is
    the banner — and every other thread's writes go to the stream it stands in for, so a
    thread printing meanwhile loses nothing."""

    def __init__(self, stream, owner: int):
        self._stream, self._owner = stream, owner

    def write(self, text: str) -> int:
        if (threading.get_ident() == self._owner
                or isinstance(threading.current_thread(), threading._DummyThread)):
            return len(text)
        return self._stream.write(text)

    def flush(self) -> None:
        self._stream.flush()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


@contextlib.contextmanager
def quiet(c: "Compiled"):
    """Silence qpOASES's licence banner during a call of ``c``'s solver.  qpOASES, as built
    into the casadi wheels, prints it whenever it makes an instance (a conic's memory, each
    thread of a map) whatever ``printLevel`` says, through CasADi's print hook, which writes
    to Python's ``sys.stdout`` (nothing reaches file descriptor 1: checked).  For the call
    ``sys.stdout`` is a :class:`_Mute` of itself, under :data:`forcealloc._locks.STDOUT`, and
    is put back afterwards; other plugins print nothing and are called as they are."""
    if c.plug != "qpoases":
        yield
        return
    import sys

    with STDOUT:
        before = sys.stdout
        if before is None:                 # no stdout (pythonw): CasADi's hook prints nothing
            yield
            return
        sys.stdout = _Mute(before, threading.get_ident())
        try:
            yield
        finally:
            sys.stdout = before


def solve_one(c: Compiled, P: np.ndarray, xp: np.ndarray, lbx, ubx, lbg, ubg, solver=None):
    """One stance through the solver itself (its ``stats()`` give the status):
    (x (3m,), status, solver word, λ_g, λ_x).  ``solver``: the instance to call
    (:meth:`Compiled.fresh`, default a fresh one)."""
    with CASADI:
        solver = c.fresh() if solver is None else solver
        try:
            with quiet(c):
                if c.kind == "conic":
                    H, g, A = c.data(P, xp)
                    r = solver(h=H, g=g, a=A, lbx=lbx, ubx=ubx, lba=lbg, uba=ubg)
                    lam = r["lam_a"]
                else:
                    r = solver(x0=np.zeros(3 * c.m), p=np.concatenate([P, xp]), lbx=lbx,
                               ubx=ubx, lbg=lbg, ubg=ubg)
                    lam = r["lam_g"]
        except RuntimeError as exc:       # the plugin threw instead of returning a status
            word = next((ln.strip() for ln in str(exc).splitlines() if ln.strip()), "RuntimeError")
            nan = np.full(3 * c.m, np.nan)
            return nan, "error", f"raised: {word[:200]}", np.full(c.n_g, np.nan), nan
        status, word = status_of(solver.stats(), c.kind)
    return (np.asarray(r["x"]).ravel(), status, word, np.asarray(lam).ravel(),
            np.asarray(r["lam_x"]).ravel())


def certify(stat, rows, X, LG, LX, lbx, ubx, lbg, ubg) -> np.ndarray:
    """(B,) the KKT conditions hold at the batch answers X with multipliers LG, LX, given the
    stationarity residuals ``stat`` and row values ``rows`` there (arrays (·, B), as the
    mapped functions return them)."""
    scale = np.maximum(1.0, np.abs(X).max(axis=0))
    return (kkt_ok(stat, LG, rows, lbg, ubg, scale)
            & kkt_ok(np.zeros((1, X.shape[1])), LX, X, lbx, ubx, scale))


from forcealloc.registry import register_caches  # noqa: E402  (the core asks, never imports us)

register_caches(cache_info, clear_cache)


# ---------------------------------------------------------------------------- code generation

#: Inputs of a generated function, in order: (name, size per contact or total, unit/meaning).
CODEGEN_INPUTS = (("positions", 3, "contact positions p_i [m], (n, 3) row-major"),
                  ("frames", 9, "contact frames R_i = [t1 t2 n] (columns), (n, 3, 3) row-major"),
                  ("mu", 1, "friction coefficients (n,)"),
                  ("fz_min", 1, "normal-force lower bounds [N] (n,), -inf for none"),
                  ("fz_max", 1, "normal-force upper bounds [N] (n,), inf for none"),
                  ("load", 0, "load wrench W = (F, M) on the body [N, N·m] (6,)"),
                  ("G_prev", 3, "previous forces [N] (n, 3) (balance_qp's α term)"),
                  ("has_prev", 0, "1 when G_prev is given, 0 when not (1,)"),
                  ("torque_map", 9, "torque maps T_i (n, 3, 3) row-major (min_torque's objective)"))


def codegen_function(st: Statement, n: int, weights: Mapping[str, Any], name: str,
                     solver: str, q: np.ndarray | None = None):
    """A CasADi Function of :data:`CODEGEN_INPUTS` → (forces (3n,) [N], kkt (1,)) for n free
    contacts, solved by a code-generable solver (``qrqp`` / ``sqpmethod``): the same statement,
    σ-scaling and bounds as the Python paths, everything computed from the inputs."""
    plug, kind = PLUGINS[solver]
    c = Compiled(st, n, (), plug, kind, {})
    ins = [ca.MX.sym(nm, (k * n) if k else (6 if nm == "load" else 1)) for nm, k, _ in CODEGEN_INPUTS]
    pos, R, mu, lo, hi, W, Gp, has, Tm = ins
    # σ = Stance.scale(): max(‖F‖∞, ‖M‖∞/ℓ, finite |fz_min|), ℓ = max(max ‖pᵢ‖, 1e-3)
    ell = ca.fmax(ca.mmax(ca.sqrt(ca.sum1(ca.reshape(pos, 3, n) ** 2))), 1e-3)
    sig = ca.fmax(ca.mmax(ca.fabs(W[:3])), ca.mmax(ca.fabs(W[3:])) / ell)
    sig = ca.fmax(sig, ca.mmax(ca.if_else(ca.fabs(lo) < 1e300, ca.fabs(lo), 0)))
    sig = ca.if_else(sig > 0, sig, 1)
    lay = _layout(n, 0)
    parts = {"p": pos, "R": R, "mu": mu, "w": W / sig,
             "S": ca.DM(np.asarray(weights.get("S", np.ones(6)), dtype=float)),
             "alpha": float(weights.get("alpha", 0.0)) * has,
             "eps": ca.DM(float(weights.get("eps", 0.0))),
             "eps_s": float(weights.get("epsilon", 0.0)) / sig ** 2, "sigma": sig,
             "bar_mu": ca.DM(float(weights.get("barrier_mu", 0.0))),
             "bar_delta": ca.DM(float(weights.get("barrier_delta", 1.0)))}
    if st.objective == "torque":
        qm = ca.DM(np.eye(3) if q is None else q)
        blocks = []
        for i in range(n):
            Ti = ca.reshape(Tm[9 * i:9 * i + 9], 3, 3).T
            blocks.append(ca.reshape((ca.mtimes([Ti.T, qm, Ti])).T, 9, 1))
        Hs = ca.vertcat(*blocks)
        top = ca.fmax(ca.mmax(ca.fabs(Hs)), 1e-300)
        parts["H"] = Hs / top
    else:
        parts["H"] = ca.DM.zeros(9 * n)
    order = [k for k in lay if k not in ("size", "T")]
    P = ca.vertcat(*[parts[k] for k in order])
    assert P.shape[0] == lay["size"][0]
    xp = Gp / sig
    nf = friction_rows(st)
    lo_f, hi_f = st.friction.casadi_bounds
    nonneg = nf and st.friction.casadi_nonneg_normal
    inf = ca.inf
    lbg, ubg = [], []
    for i in range(n):
        if nf:
            lbg += [lo_f] * nf
            ubg += [hi_f] * nf
        lbg.append(ca.fmax(lo[i] / sig, 0.0) if nonneg else lo[i] / sig)
        ubg.append(hi[i] / sig)
    if st.equilibrium == "exact":
        lbg += [-W[j] / sig for j in range(6)]
        ubg += [-W[j] / sig for j in range(6)]
    lbg, ubg = ca.vertcat(*lbg), ca.vertcat(*ubg)
    lbx, ubx = -inf * ca.DM.ones(3 * n), inf * ca.DM.ones(3 * n)
    if kind == "conic":
        H, g, A = c.data(P, xp)
        r = c.solver(h=H, g=g, a=A, lbx=lbx, ubx=ubx, lba=lbg, uba=ubg)
        lam = r["lam_a"]
    else:
        r = c.solver(x0=ca.DM.zeros(3 * n), p=ca.vertcat(P, xp), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        lam = r["lam_g"]
    stat, rows = c.kkt(r["x"], P, xp, lam, r["lam_x"])
    viol = ca.fmax(0, ca.fmax(ca.mmax(lbg - rows), ca.mmax(rows - ubg)))     # σ units
    return ca.Function(name, ins, [r["x"] * sig, ca.mmax(ca.fabs(stat)), viol],
                       [nm for nm, _, _ in CODEGEN_INPUTS], ["forces", "kkt", "violation"])


#: Return codes of a generated ``<name>_solve`` (docs/conventions.md, "Generated C code").
CODEGEN_RETURN = {0: "success: the KKT residual and the constraint violation are below "
                     "CODEGEN_TOL (σ units) and every force is finite",
                  1: "an input is NaN, or infinite where only fz_min = -inf / fz_max = +inf may be",
                  2: "not converged: the KKT residual is above CODEGEN_TOL or a force is not finite",
                  3: "a constraint is violated by more than CODEGEN_TOL at the answer (infeasible, "
                     "or stopped short)"}
#: Tolerance of those checks, in σ-scaled units (forces over the stance's force scale), the
#: truthfulness check's 1e-6 σ.
CODEGEN_TOL = 1e-6


def write_c(f, directory, name: str):
    """Generate ``<directory>/<name>.c`` (+ ``.h``) for f and a plain entry point
    ``int <name>_solve(inputs..., double* forces, double* kkt)`` with static work arrays
    (one call at a time; a 1 kHz loop calls it as it is), which checks its inputs and its
    answer and returns a :data:`CODEGEN_RETURN` code.  Returns the path of the source."""
    from pathlib import Path

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": "double"})
    cg.add(f)
    cg.generate(str(d) + "/")
    src = d / f"{name}.c"
    args = ", ".join(f"const double* {nm}" for nm, _, _ in CODEGEN_INPUTS)
    n_in, n_out = f.n_in(), f.n_out()
    checks = []
    for i, (nm, _, _) in enumerate(CODEGEN_INPUTS):
        bad = {"fz_min": "x != x || x == INFINITY", "fz_max": "x != x || x == -INFINITY"}.get(
            nm, "x != x || x == INFINITY || x == -INFINITY")
        checks.append(f"  for (i = 0; i < {f.nnz_in(i)}; ++i) {{ x = {nm}[i]; if ({bad}) return 1; }}")
    wrapper = f"""

/* ---- forcealloc entry point: {name}_solve(...) -------------------------------------------
   Inputs (CODEGEN_INPUTS of forcealloc.formulations._casadi):
{chr(10).join(f"     {nm:11s} {doc}" for nm, _, doc in CODEGEN_INPUTS)}
   Outputs: forces (n, 3) [N] of the contacts, kkt = max |stationarity residual| (σ units).
   Returns (CODEGEN_RETURN):
{chr(10).join(f"     {k}  {doc}" for k, doc in CODEGEN_RETURN.items())}
     100 + k  the generated solver's own failure code k
   Uses static work arrays: not re-entrant. */
#include <math.h>
static casadi_int {name}_iw[{max(1, f.sz_iw())}];
static casadi_real {name}_w[{max(1, f.sz_w())}];
int {name}_solve({args}, double* forces, double* kkt) {{
  casadi_int i;
  casadi_real x, violation = 0;
  int rc;
{chr(10).join(checks)}
  {{
    const casadi_real* arg[{max(n_in, f.sz_arg())}] = {{{", ".join(nm for nm, _, _ in CODEGEN_INPUTS)}}};
    casadi_real* res[{max(n_out, f.sz_res())}] = {{forces, kkt, &violation}};
    rc = {name}(arg, res, {name}_iw, {name}_w, 0);
  }}
  if (rc != 0) return 100 + rc;
  for (i = 0; i < {f.nnz_out(0)}; ++i) {{
    if (forces[i] != forces[i] || forces[i] == INFINITY || forces[i] == -INFINITY) return 2;
  }}
  if (!(kkt[0] <= {CODEGEN_TOL!r})) return 2;
  if (!(violation <= {CODEGEN_TOL!r})) return 3;
  return 0;
}}
"""
    with open(src, "a") as fh:
        fh.write(wrapper)
    header = d / f"{name}.h"
    if header.exists():
        with open(header, "a") as fh:
            fh.write(f"\nint {name}_solve({args}, double* forces, double* kkt);\n")
    return src
