"""The declarative CVXPY statement of the shared problem: one parametrised problem per *shape*.

The LP, QP and SOCP methods — and any plugin method that solves the shared statement — state
the same constraint families over the free contacts of a stance (fixed contacts are moved
into the load, Chen eq. 14):

    equilibrium      A_f g = b                    (A_f: Chen's A of the free contacts,
                                                   b = −(W + A_fixed G_fixed)/σ)
    friction         the friction model's own CVXPY rows (:meth:`forcealloc.FrictionModel.cvxpy`):
                     cone     ‖(t1ᵢ·gᵢ, t2ᵢ·gᵢ)‖ ≤ μᵢ nᵢ·gᵢ
                     pyramid  ±t_kᵢ·gᵢ ≤ (μᵢ/√2) nᵢ·gᵢ − s      (s = 0 unless maximised)
                     any polyhedral model  d_k·(t1ᵢ·gᵢ, t2ᵢ·gᵢ) ≤ (μᵢ/δ) nᵢ·gᵢ − s
    normal bounds    fz_minᵢ/σ ≤ nᵢ·gᵢ ≤ fz_maxᵢ/σ   (finite bounds only)
    torque limits    |Tᵢ gᵢ| ≤ tau_maxᵢ/σ           (finite limits only)

in the non-dimensional forces g = G/σ, σ = :meth:`Stance.scale` (so solvers see O(1) data
from milli-newtons to mega-newtons).  Every number that changes from stance to stance is a
``cp.Parameter`` and every expression is DPP, so a problem is canonicalised once per
:class:`Shape` and re-solved with new parameter values afterwards.  Products that
would not be DPP are folded into single parameters (μᵢ nᵢ, the factor L of Q, ...).

The objective is one of
    ``quad``      ½‖L g‖² + qᵀg   with LᵀL = Q + w_c I and q = (p + Q_free,fixed G_fixed − w_c G_prev)/σ
                  (the physical objective ½GᵀQG + pᵀG + ½w_c‖G − G_prev‖², divided by σ²,
                  up to a constant)
    ``margin``    maximise s ≥ 0  (Klein & Kittivatcharapong's friction margin)
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Iterator, Mapping

import numpy as np

from forcealloc._lazy import lazy_module
from forcealloc._locks import STDOUT
from forcealloc.errors import ProblemError, SolverError
from forcealloc.friction_models import FrictionModel, friction_model
from forcealloc.objective import physical_quadratic, quadratic_objective, scaled_quadratic
from forcealloc.registry import RawResult
from forcealloc.stance import Stance

from forcealloc.conic.polish import ConicData, polish

cp = lazy_module("cvxpy")        # imported when a problem is first built (import-time budget)

__all__ = ["Shape", "ParametricProblem", "ProblemCache", "get_problem", "cache_info", "clear_cache",
           "solve_parametric", "solve_quadratic", "conic_data", "quadratic_objective",
           "CVXPY_STATUS"]


#: CVXPY status → forcealloc status.
#: (CVXPY's status constants spelled out, so that this table needs no CVXPY import;
#: tests/test_imports.py checks them against ``cvxpy.settings``.)
CVXPY_STATUS = {
    "optimal": "optimal",
    "optimal_inaccurate": "inaccurate",
    "infeasible": "infeasible",
    "infeasible_inaccurate": "inaccurate",
    "unbounded": "unbounded",
    "unbounded_inaccurate": "inaccurate",
    "user_limit": "inaccurate",
    "solver_error": "error",
}

def _osqp_polish_key() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return "polishing" if int(version("osqp").split(".")[0]) >= 1 else "polish"
    except (PackageNotFoundError, ValueError):  # pragma: no cover
        return "polish"


_OSQP_POLISH = _osqp_polish_key()

#: Tight defaults so that first-order solvers reach the 1e-6 agreement the tests demand.
DEFAULT_SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "OSQP": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 200_000, _OSQP_POLISH: True},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000},
    "CLARABEL": {},
    "HIGHS": {},
}

#: Settings tried, in order, when a solve with default settings ends in a numerical failure
#: (not a status): Clarabel's equilibration can stall on problems whose equalities pin the
#: forces down completely (e.g. two free feet and a fixed one), without it they certify.
RETRY_OPTIONS: dict[str, list[dict[str, Any]]] = {
    "CLARABEL": [{"equilibrate_enable": False}, {"equilibrate_enable": False, "max_iter": 1000,
                                                 "static_regularization_constant": 1e-7}],
}


@dataclass(frozen=True)
class Shape:
    """Everything that changes the *structure* of the problem (not its numbers)."""

    m: int                              # free contacts
    lo: tuple[bool, ...]                # contact has a finite fz_min
    hi: tuple[bool, ...]                # contact has a finite fz_max
    torque_rows: tuple[int, ...]        # finite torque-limit rows per contact
    friction: FrictionModel             # forcealloc.friction_models (NO_FRICTION for none)
    objective: str                      # "quad" | "margin"

    @classmethod
    def of(cls, stance: Stance, friction: "FrictionModel | str | None", objective: str) -> "Shape":
        """The shape of a stance's problem: the structure key of its packed batch data
        (:attr:`forcealloc.Stance._batch_data` — free contacts, finite bounds, finite torque
        rows), so the CVXPY problem and every other path agree on the structure."""
        (m, lo, hi, rows, _level, _tang), _, _ = stance._batch_data
        counts = tuple(int(np.sum(np.asarray(rows, dtype=int) == j)) for j in range(m))
        return cls(m=m, lo=tuple(lo), hi=tuple(hi), torque_rows=counts,
                   friction=friction_model(friction),
                   objective=objective)


class ParametricProblem:
    """A DPP CVXPY problem for one :class:`Shape`; ``update`` then ``solve`` per stance."""

    def __init__(self, shape: Shape):
        self.shape = shape
        self.lock = threading.Lock()
        m = shape.m
        self.G = G = cp.Variable(3 * m, name="g")
        f = cp.reshape(G, (m, 3), order="C")
        self.A = cp.Parameter((6, 3 * m), name="A")
        self.b = cp.Parameter(6, name="b")
        self.N = cp.Parameter((m, 3), name="normals")
        cons = [self.A @ G == self.b]
        fn = cp.sum(cp.multiply(self.N, f), axis=1)
        model = shape.friction
        if model.constrains:
            self.T1 = cp.Parameter((m, 3), name="t1")
            self.T2 = cp.Parameter((m, 3), name="t2")
            self.MuN = cp.Parameter((m, 3), name="mu_n")
            ft1 = cp.sum(cp.multiply(self.T1, f), axis=1)
            ft2 = cp.sum(cp.multiply(self.T2, f), axis=1)
            mfn = cp.sum(cp.multiply(self.MuN, f), axis=1)
        if shape.objective == "margin":
            self.s = cp.Variable(name="s")
            if not model.constrains:
                raise ProblemError("the friction-margin objective needs a friction model")
            cons += model.cvxpy(ft1, ft2, mfn, margin=self.s) + [self.s >= 0]
        elif model.constrains:
            cons += model.cvxpy(ft1, ft2, mfn)
        lo_idx = [i for i, v in enumerate(shape.lo) if v]
        hi_idx = [i for i, v in enumerate(shape.hi) if v]
        self.lo = cp.Parameter(len(lo_idx), name="fz_min") if lo_idx else None
        self.hi = cp.Parameter(len(hi_idx), name="fz_max") if hi_idx else None
        if lo_idx:
            cons.append(fn[lo_idx] >= self.lo)
        if hi_idx:
            cons.append(fn[hi_idx] <= self.hi)
        K = sum(shape.torque_rows)
        if K:
            rows = np.repeat(np.arange(m), shape.torque_rows)
            self.Tq = cp.Parameter((K, 3), name="torque_map")
            self.tmax = cp.Parameter(K, nonneg=True, name="tau_max")
            tau = cp.sum(cp.multiply(self.Tq, f[rows, :]), axis=1)
            cons += [tau <= self.tmax, -tau <= self.tmax]
        if shape.objective == "quad":
            self.L = cp.Parameter((3 * m, 3 * m), name="L")
            self.q = cp.Parameter(3 * m, name="q")
            obj = cp.Minimize(0.5 * cp.sum_squares(self.L @ G) + self.q @ G)
        else:
            obj = cp.Maximize(self.s)
        self.problem = cp.Problem(obj, cons)
        if not self.problem.is_dcp(dpp=True):  # pragma: no cover - a programming error
            raise AssertionError("forcealloc problem is not DPP")

    # ----------------------------------------------------------------------------------
    def update(self, stance: Stance, *, sigma: float,
               L: np.ndarray | None = None, q: np.ndarray | None = None) -> None:
        """Write the stance's numbers (σ-scaled) into the parameters — read from the stance's
        :class:`~forcealloc.batch.StanceBatch` and the one constraint builder
        (:mod:`forcealloc.conic.build`), the numbers every other path states too."""
        from forcealloc.batch import group
        from forcealloc.conic.build import equilibrium, friction_coefficients

        shape = self.shape
        b = group([stance])[0]
        A, rhs = equilibrium(b)
        self.A.value, self.b.value = A[0], rhs[0]
        R = b.frames[0]                                     # (m, 3, 3), columns t1 t2 n
        self.N.value = R[:, :, 2]
        if shape.friction.constrains:
            # the margin LP measures its margin in force units on the rows as written
            kn, kt = friction_coefficients(b, shape.friction, normalize=shape.objective != "margin")
            self.T1.value = kt[0][:, None] * R[:, :, 0]
            self.T2.value = kt[0][:, None] * R[:, :, 1]
            self.MuN.value = kn[0][:, None] * R[:, :, 2]
        if self.lo is not None:
            self.lo.value = b.fz_min[0, b.lo] / b.sigma[0]
        if self.hi is not None:
            self.hi.value = b.fz_max[0, b.hi] / b.sigma[0]
        if sum(shape.torque_rows):
            self.Tq.value = b.torque_map[0]
            self.tmax.value = b.tau_max[0] / b.sigma[0]
        if shape.objective == "quad":
            self.L.value = L
            self.q.value = q

    def solve(self, solver: str, solver_options: Mapping[str, Any] | None = None) -> float:
        """Solve with the current parameter values, from scratch (``warm_start=False``).

        The compiled problem (CVXPY's DPP canonicalisation) is re-used, but never a solver's
        state from an earlier call: a warm-started simplex or first-order method would
        return a different optimal vertex (the LP's optimum need not be unique) or stop at
        a different point depending on what was solved before, and CVXPY merges new options
        into a cached solver's old settings.  Identical calls give identical answers."""
        opts = dict(DEFAULT_SOLVER_OPTIONS.get(solver, {}))
        opts.update(solver_options or {})
        with quiet():
            return self.problem.solve(solver=solver, warm_start=False, **opts)


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence CVXPY's "solution may be inaccurate" warning and overflow warnings while it
    evaluates a diverged point: forcealloc reports statuses itself."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


# --- cache ----------------------------------------------------------------------------
class ProblemCache:
    """Compiled (DPP) CVXPY problems keyed by their structure: built once by ``build(*key)``,
    re-used afterwards, least recently used evicted beyond ``maxsize``; thread-safe; counts
    builds and hits.  Every method's problems live in one of these (``fa.cache_info()`` sums
    them); a cached problem carries a ``lock`` held while its parameters are written and
    solved, and no solver state between calls (:meth:`ParametricProblem.solve`)."""

    caches: list["ProblemCache"] = []

    def __init__(self, name: str, build, maxsize: int = 256):
        self.name, self.build, self.maxsize = name, build, maxsize
        self._items: "OrderedDict[Any, Any]" = OrderedDict()
        self._lock = threading.Lock()
        self.builds = self.hits = 0
        ProblemCache.caches.append(self)

    def get(self, key: Any) -> Any:
        """The problem of ``key``, built on first use."""
        with self._lock:
            prob = self._items.get(key)
            if prob is not None:
                self.hits += 1
                self._items.move_to_end(key)
                return prob
        prob = self.build(*key) if isinstance(key, tuple) else self.build(key)
        with self._lock:
            prob = self._items.setdefault(key, prob)       # another thread may have won
            self.builds += 1
            self._items.move_to_end(key)
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)
        return prob

    def info(self) -> dict[str, int]:
        """{"builds", "hits", "size"} of this cache."""
        with self._lock:
            return {"builds": self.builds, "hits": self.hits, "size": len(self._items)}

    def clear(self) -> None:
        """Forget every problem (and the counters)."""
        with self._lock:
            self._items.clear()
            self.builds = self.hits = 0


_PROBLEMS = ProblemCache("lp/qp/socp", lambda shape: ParametricProblem(shape))


def get_problem(shape: Shape) -> ParametricProblem:
    """The cached problem of ``shape`` (built on first use)."""
    return _PROBLEMS.get(shape)


def cache_info() -> dict[str, Any]:
    """{"builds", "hits", "size"} summed over every method's cache, and ``per_cache``."""
    per = {c.name: c.info() for c in ProblemCache.caches}
    out: dict[str, Any] = {k: sum(v[k] for v in per.values()) for k in ("builds", "hits", "size")}
    out["per_cache"] = per
    return out


def clear_cache() -> None:
    """Forget every cached problem (the counters too)."""
    for c in ProblemCache.caches:
        c.clear()


# --- the same problem as plain arrays (for polishing) -------------------------------------
def conic_data(stance: Stance, shape: Shape, *, L: np.ndarray | None = None,
               q: np.ndarray | None = None) -> ConicData:
    """The parametric problem of ``shape`` at this stance as numpy arrays (σ-scaled units),
    from the one constraint builder (:mod:`forcealloc.conic.build`): same families, same
    free contacts, same σ as :class:`ParametricProblem` (``ConicData.kinds`` names the family
    of each inequality row).  ``L``/``q`` default to a zero objective."""
    from forcealloc.batch import group
    from forcealloc.conic.build import equilibrium, inequality_rows, to_conic

    b = group([stance])[0]
    A, rhs = equilibrium(b)
    rows = inequality_rows(b, shape.friction, normalize=shape.objective != "margin")
    return to_conic(rows, A, rhs, 0, H=None if L is None else L.T @ L, q=q)


# --- one solve ------------------------------------------------------------------------
def solve_parametric(stance: Stance, shape: Shape, solver: str,
                     solver_options: Mapping[str, Any] | None = None, *,
                     L: np.ndarray | None = None, q: np.ndarray | None = None,
                     sigma: float | None = None,
                     polish_result: bool = True) -> tuple[str, np.ndarray | None, dict]:
    """Update and solve the cached problem of ``shape``.

    Returns ``(status, forces (n, 3) or None, extras)`` with forces in newtons (fixed
    contacts included) and extras holding ``s`` (margin, N), the solver's own time, the
    CVXPY status and whether the optimum was polished (:mod:`forcealloc.conic.polish`, ``quad`` only).
    """
    sigma = stance.scale() if sigma is None else sigma
    prob = get_problem(shape)
    with prob.lock:
        prob.update(stance, sigma=sigma, L=L, q=q)
        attempts = [solver_options]
        if solver in RETRY_OPTIONS and not solver_options:
            attempts += RETRY_OPTIONS[solver]
        for k, opts in enumerate(attempts):
            failure = None
            try:
                prob.solve(solver, opts)
                cvx_status = prob.problem.status
            except cp.error.SolverError as exc:
                cvx_status, failure = cp.SOLVER_ERROR, exc
            except (TypeError, ValueError, KeyError) as exc:
                if opts:                      # the user's settings, rejected by the solver
                    raise ProblemError(f"solver_options {opts!r} were rejected by {solver}: "
                                       f"{type(exc).__name__}: {exc}") from exc
                raise SolverError(f"{solver} raised {type(exc).__name__}: {exc}") from exc
            except Exception as exc:  # backend bug: wrap, never leak
                raise SolverError(f"{solver} raised {type(exc).__name__}: {exc}") from exc
            status = CVXPY_STATUS.get(cvx_status, "error")
            if status in ("optimal", "infeasible", "unbounded"):
                break
        if status == "error" and failure is not None:
            raise SolverError(f"{solver} failed ({failure}); tried settings {attempts}") from failure
        stats = prob.problem.solver_stats
        extras: dict[str, Any] = {
            "retries": k,
            "cvxpy_status": cvx_status,
            "solver_time": float(stats.solve_time) if stats and stats.solve_time is not None else math.nan,
            "iterations": stats.num_iters if stats else None,
        }
        forces = None
        if status in ("optimal", "inaccurate") and prob.G.value is not None:
            g = np.array(prob.G.value, dtype=float)
            if status == "optimal" and polish_result and shape.objective == "quad":
                data = conic_data(stance, shape, L=L, q=q)
                g, extras["polished"] = polish(data, g)
            forces = stance.fixed_forces()
            forces[stance.free] = g.reshape(-1, 3) * sigma
            if shape.objective == "margin":
                extras["s"] = float(prob.s.value) * sigma
    return status, forces, extras


_HIGHS_BANNER_SHOWN = False


def _swallow_highs_banner() -> None:
    """HiGHS prints a copyright banner to the C-level stdout the first time a ``Highs`` object
    is made in a process; make that first one here with stdout pointed at /dev/null so it does
    not land in the middle of tables and progress bars (once, under :data:`forcealloc._locks.STDOUT`:
    the file descriptor is process-wide, and qpOASES's banner is silenced the same way)."""
    global _HIGHS_BANNER_SHOWN
    if _HIGHS_BANNER_SHOWN:
        return
    with STDOUT:
        if _HIGHS_BANNER_SHOWN:
            return
        _swallow()
        _HIGHS_BANNER_SHOWN = True


def _swallow() -> None:
    try:
        import os
        import sys

        import highspy

        sys.stdout.flush()
        saved = os.dup(1)
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
    except Exception:  # pragma: no cover - cosmetic only
        pass


@functools.lru_cache(maxsize=1)
def installed_solvers() -> frozenset[str]:
    """CVXPY's installed solvers, as it found them when imported (the list its own solving
    chain consults): ``cp.installed_solvers()`` probes every solver's import again on each
    call (≈ 4 ms, as long as the solve itself — and 2 s the first time where its MPAX probe
    imports jax)."""
    from forcealloc._lazy import import_cvxpy

    import_cvxpy()                       # its solver probe without jax, once
    try:
        from cvxpy.reductions.solvers.defines import INSTALLED_SOLVERS
    except ImportError:                  # pragma: no cover - a CVXPY without the constant
        return frozenset(cp.installed_solvers())
    return frozenset(INSTALLED_SOLVERS)


def cvxpy_solver_name(solver: str | None, default: str, allowed: tuple[str, ...]) -> str:
    """Normalise and check a solver name against the method's list and what is installed."""
    name = (solver or default).upper()
    if name == "HIGHS":
        _swallow_highs_banner()
    if name not in allowed:
        raise ProblemError(f"solver {solver!r} is not supported by this method; "
                           f"choose one of: {', '.join(allowed)}")
    if name not in installed_solvers():
        raise SolverError(f"solver {name} is not installed (installed: "
                          f"{', '.join(sorted(installed_solvers()))}); pip install it or pick another")
    return name


def run(problem: cp.Problem, solver: str, solver_options: Mapping[str, Any] | None = None,
        what: str = "") -> tuple[str, float]:
    """Solve a (small, method-specific) CVXPY problem with forcealloc's defaults; return
    (forcealloc status, solver-reported time).  Backend exceptions become SolverError."""
    opts = {**DEFAULT_SOLVER_OPTIONS.get(solver, {}), **(solver_options or {})}
    try:
        with quiet():
            problem.solve(solver=solver, warm_start=False, **opts)   # see ParametricProblem.solve
    except cp.error.SolverError as exc:
        raise SolverError(f"{solver} failed{' on ' + what if what else ''}: {exc}") from exc
    except (TypeError, ValueError, KeyError) as exc:
        if solver_options:                    # the user's settings, rejected by the solver
            raise ProblemError(f"solver_options {dict(solver_options)!r} were rejected by {solver}: "
                               f"{type(exc).__name__}: {exc}") from exc
        raise SolverError(f"{solver} raised {type(exc).__name__}: {exc}") from exc
    except Exception as exc:
        raise SolverError(f"{solver} raised {type(exc).__name__}: {exc}") from exc
    stats = problem.solver_stats
    t = float(stats.solve_time) if stats and stats.solve_time is not None else math.nan
    return CVXPY_STATUS.get(problem.status, "error"), t


def solve_quadratic(stance: Stance, solver: str | None, options: Mapping[str, Any], *,
                    friction: FrictionModel | str, solvers: tuple[str, ...],
                    default: str = "CLARABEL") -> RawResult:
    """The whole per-stance solve of the shared quadratic statement with friction model
    ``friction`` (a :class:`~forcealloc.FrictionModel` or its name; the QP and SOCP methods,
    or a plugin's): parse the objective's options Q, p, w_c; scale; solve the cached problem
    of this shape with ``solver`` (default ``default``, one of ``solvers``); report the physical
    objective.  Returns the method's :class:`~forcealloc.registry.RawResult`."""
    Q, p, w_c = quadratic_objective(stance, options)
    sigma = stance.scale()
    L, q = scaled_quadratic(stance, sigma, Q, p, w_c)
    name = cvxpy_solver_name(solver, default, solvers)
    shape = Shape.of(stance, friction, "quad")
    status, forces, extras = solve_parametric(stance, shape, name, options.get("solver_options"),
                                              L=L, q=q, sigma=sigma)
    obj = physical_quadratic(stance, forces, Q, p, w_c) if forces is not None else math.nan
    return raw(status, forces, obj, name, extras)


def raw(status: str, forces: np.ndarray | None, objective: float, solver: str, extras: dict,
        message: str = "") -> RawResult:
    """A :class:`~forcealloc.registry.RawResult` with the solver's time taken from ``extras``."""
    return RawResult(forces=forces, status=status, objective=objective, solver=solver,
                     solve_time=extras.get("solver_time", math.nan), message=message,
                     extras=extras)


from forcealloc.registry import register_caches  # noqa: E402  (the core asks, never imports us)

register_caches(cache_info, clear_cache)
