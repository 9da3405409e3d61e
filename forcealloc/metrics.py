"""Per-cycle metrics and the formulation-comparison table (SPEC §6).

Definitions (one gait cycle, one method; "solved" = samples whose status is ``optimal``)
---------------------------------------------------------------------------------------
``required_mu``
    max over solved samples and feet of ‖f_t‖/f_n — the ground friction these forces need.
``walkable_mu``
    the smallest ground μ (one value for every foot) at which the method returns
    ``optimal`` at *every* sample of the cycle.  For methods that take μ (they enforce
    friction: LP, QP, SOCP, Chen, ``jung_baek_opt``) it is found by bisection on μ, re-solving
    the whole cycle (continuity schemes included) at each step, down to μ = 1e-4 (a cycle
    walkable there is reported as walkable at 1e-4); for methods whose forces
    ignore μ (pseudo-inverse, target vector, analytical) it equals ``required_mu`` when every
    sample is solved.  NaN when no μ up to 16 × the cycle's works.
``min_normal``
    smallest normal force over solved samples and feet [N] (negative = a foot pulls).
``violations``
    number of (sample, foot, family) violations of the exact cone at the cycle's μ, the
    normal-force bounds and the torque limits, over solved samples.
``max_jump``
    largest ‖f_k − f_{k−1}‖ of a foot in contact at both samples [N].
``switch_jump``
    largest force step at a contact switch [N]: ‖f‖ at a touch-down sample, ‖f‖ at the last
    sample before a lift-off (the force that vanishes).  A GaitCycle is periodic, so the first
    sample follows the last.
``effort``
    mean over solved samples of ½‖G‖² [N²], the internal-force effort that Chen's and the
    QP methods minimise — the one yardstick every method can be measured by.
``objective_gap``
    mean over the samples a method solved of (its effort − the least effort any compared method
    reached at that sample)/that least effort: 0 for a method that is the best wherever it
    solves.  (The methods optimise different objectives; their own ``objective`` values are
    not comparable with each other, so the common effort yardstick is used.)
``time_*``
    median / p95 / max of the solver-reported time per stance (compute time for closed forms)
    and median / p95 / max of the wall time per ``solve`` call [s].
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Iterable, Mapping

import numpy as np

from .cycle import CycleSolution, solve_cycle
from . import _args
from .errors import ProblemError
from .gaits import GaitCycle
from .registry import get_method, method_names

__all__ = ["cycle_metrics", "walkable_mu", "compare", "effort_per_sample"]

#: Walkable μ below this is reported as this bound (the bisection stops there).
MU_FLOOR = 1e-4


def effort_per_sample(cs: CycleSolution) -> np.ndarray:
    """(T,) ½‖G‖² per sample (NaN where not solved)."""
    out = np.full(len(cs), np.nan)
    for k, s in enumerate(cs.solutions):
        if s.status == "optimal":
            out[k] = 0.5 * float(np.sum(s.forces ** 2))
    return out


def cycle_metrics(cs: CycleSolution, *, periodic: bool = True) -> dict[str, Any]:
    """The per-cycle metrics of the module docstring (all but walkable_mu / objective_gap)."""
    ok = cs.status == "optimal"
    F = cs.forces
    sup = cs.support
    r = cs.friction_ratio
    req = float(np.nanmax(r[ok])) if ok.any() and np.any(np.isfinite(r[ok])) else math.nan
    if ok.any() and np.any(np.isnan(r[ok][sup[ok]])):
        req = math.nan
    normals = []
    viol = 0
    for k, s in enumerate(cs.solutions):
        if s.status == "optimal":
            normals.append(np.min(s.normal_forces))
            viol += int(s.extras.get("physical_violations", {}).get("count", 0))
    T = len(cs)
    max_jump, switch = 0.0, 0.0
    pairs = range(T) if periodic else range(1, T)
    for k in pairs:
        j = k - 1  # -1 wraps to the last sample
        if not (ok[k] and ok[j]):
            continue
        both = sup[k] & sup[j]
        if both.any():
            max_jump = max(max_jump, float(np.max(np.linalg.norm(F[k, both] - F[j, both], axis=1))))
        down = sup[k] & ~sup[j]
        up = ~sup[k] & sup[j]
        if down.any():
            switch = max(switch, float(np.max(np.linalg.norm(F[k, down], axis=1))))
        if up.any():
            switch = max(switch, float(np.max(np.linalg.norm(F[j, up], axis=1))))
    st = np.asarray(cs.solve_time, dtype=float)
    wt = np.asarray(cs.wall_time, dtype=float)
    eff = effort_per_sample(cs)

    def q(a, p):
        a = a[np.isfinite(a)]
        return float(np.percentile(a, p)) if a.size else math.nan

    return {
        "method": cs.method,
        "samples": T,
        "solved": int(ok.sum()),
        "required_mu": req,
        "min_normal": float(min(normals)) if normals else math.nan,
        "violations": viol,
        "max_jump": max_jump if ok.sum() > 1 else math.nan,
        "switch_jump": switch,
        "effort": float(np.nanmean(eff)) if ok.any() else math.nan,
        "time_median": q(st, 50), "time_p95": q(st, 95), "time_max": q(st, 100),
        "wall_median": q(wt, 50), "wall_p95": q(wt, 95), "wall_max": q(wt, 100),
    }


def _with_mu(cycle, mu: float):
    if isinstance(cycle, GaitCycle):
        return cycle.with_mu(mu)
    return [s.with_mu(mu) for s in cycle]


def _cycle_mu(cycle) -> float:
    stances = cycle.stances if isinstance(cycle, GaitCycle) else list(cycle)
    return float(max(np.max(s.mu) for s in stances))


def _all_optimal(cycle, method, solver, options) -> bool:
    return solve_cycle(cycle, method, solver, stop_on_failure=True, **options).ok


def walkable_mu(cycle, method: str, *, solver: str | None = None, rtol: float = 1e-3,
                solution: CycleSolution | None = None, **options) -> float:
    """Smallest ground μ at which ``method`` solves every sample of ``cycle`` (module doc)."""
    spec = get_method(method)
    solver = _args.solver_name(solver, "walkable_mu")
    rtol = _args.number(rtol, "rtol", "walkable_mu", lo=0.0, hi=0.5, lo_open=True)
    if solution is not None and not (isinstance(solution, CycleSolution) and solution.method == spec.name):
        raise ProblemError(f"walkable_mu: solution must be the CycleSolution of {spec.name!r} on this "
                           f"cycle (from fa.solve_cycle), or None; got {type(solution).__name__}")
    spec.check_options(options)
    if "friction" not in spec.enforces or spec.friction == "none":
        cs = solution if solution is not None else solve_cycle(cycle, method, solver, **options)
        return cycle_metrics(cs)["required_mu"] if cs.ok else math.nan
    mu0 = _cycle_mu(cycle)
    hi = mu0
    while not _all_optimal(_with_mu(cycle, hi), method, solver, options):
        hi *= 2.0
        if hi > 16 * mu0:
            return math.nan
    lo = 0.0
    # below MU_FLOOR the ground is frictionless for every practical purpose: stop there
    while hi - lo > rtol * hi and hi > MU_FLOOR:
        mid = 0.5 * (lo + hi)
        if _all_optimal(_with_mu(cycle, mid), method, solver, options):
            hi = mid
        else:
            lo = mid
    return hi


def compare(cycle, methods: Iterable[str] | None = None, *, solver: str | None = None,
            method_options: Mapping[str, Mapping[str, Any]] | None = None, walkable: bool = True,
            rtol: float = 1e-3, return_solutions: bool = False):
    """The comparison table: one row per method over one gait cycle (module docstring).

    Parameters
    ----------
    cycle:
        A :class:`~forcealloc.GaitCycle` or a sequence of stances.
    methods:
        Registry names (default: every method applicable to the cycle — level-ground-only
        methods are skipped on tilted stances).
    method_options:
        {method: options} passed to that method (e.g. ``{"jung_baek_opt": {"epsilon": 20}}``).
    walkable:
        Compute ``walkable_mu`` (a bisection of whole-cycle solves per μ-taking method).
    """
    import pandas as pd

    stances = cycle.stances if isinstance(cycle, GaitCycle) else list(cycle)
    level = all(s.is_level for s in stances)
    if methods is None:
        methods = [m for m in method_names() if level or not get_method(m).level_ground_only]
    if isinstance(methods, str) or not isinstance(methods, Iterable):
        raise ProblemError(f"compare: methods must be a list of registry names or None, got {methods!r:.60}")
    methods = list(methods)
    if not methods:
        raise ProblemError("compare: methods is empty; name at least one method, or pass None for "
                           "every method that applies")
    for m in methods:
        get_method(m)
    solver = _args.solver_name(solver, "compare")
    walkable = _args.boolean(walkable, "walkable", "compare")
    return_solutions = _args.boolean(return_solutions, "return_solutions", "compare")
    rtol = _args.number(rtol, "rtol", "compare", lo=0.0, hi=0.5, lo_open=True)
    if method_options is not None and (not isinstance(method_options, Mapping) or not all(
            isinstance(v, Mapping) for v in method_options.values())):
        raise ProblemError("compare: method_options must be a dict {method: {option: value}}, "
                           f"got {method_options!r:.60}")
    method_options = dict(method_options or {})
    unknown = set(method_options) - set(methods)
    if unknown:
        raise ProblemError(f"method_options for methods not compared: {sorted(unknown)}")
    rows, sols, efforts = [], {}, {}
    for m in methods:
        opts = dict(method_options.get(m, {}))
        cs = solve_cycle(cycle, m, solver, **opts)
        sols[m] = cs
        row = cycle_metrics(cs, periodic=isinstance(cycle, GaitCycle))
        spec = get_method(m)
        row["kind"] = spec.kind
        row["walkable_mu"] = (walkable_mu(cycle, m, solver=solver, rtol=rtol, solution=cs, **opts)
                              if walkable else math.nan)
        efforts[m] = effort_per_sample(cs)
        rows.append(row)
    E = np.array([efforts[m] for m in methods])
    with warnings.catch_warnings():   # samples no method solved are all-NaN columns
        warnings.simplefilter("ignore", RuntimeWarning)
        best = np.nanmin(np.where(np.isfinite(E), E, np.nan), axis=0) if len(E) else None
    for row, e in zip(rows, E):
        solved = np.isfinite(e)
        row["objective_gap"] = (float(np.mean((e[solved] - best[solved]) / np.maximum(best[solved], 1e-300)))
                                if solved.any() else math.nan)
    cols = ["method", "kind", "samples", "solved", "required_mu", "walkable_mu", "min_normal",
            "violations", "max_jump", "switch_jump", "effort", "objective_gap", "time_median",
            "time_p95", "time_max", "wall_median", "wall_p95", "wall_max"]
    df = pd.DataFrame(rows)[cols]
    return (df, sols) if return_solutions else df
