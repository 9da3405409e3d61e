"""``solve_cycle``: one method over a whole gait cycle, with continuity schemes.

Continuity schemes (``continuity=``)
------------------------------------
``"delta"`` — Chen's δ(t) blend (eqs. 12–15).  For every touch-down of a leg j at t_j⁺ and
    the next lift-off of a leg k at t_k⁻, the three-leg stance at t_k⁻ (leg k lifted) is
    solved first with the same method; in (t_j⁺, t_k⁻) leg j's force is imposed as
    f_j = δ(t) f_j(t_k⁻), δ linear from 0 at touch-down to 1 at the next lift-off (a fixed
    contact, moved into the load), and the method distributes the rest.  Samples outside such
    windows are solved as they are.
``"previous"`` — each sample gets the previous sample's forces as ``Stance.previous`` (legs
    that were swinging carry zero force), for methods that read it (``MethodSpec.previous``:
    e.g. Jung & Baek's f⁻, a QP's continuity weight).  The first sample's "previous" is its
    own solution without the options that chain samples (``MethodSpec.chain_options``).
``"auto"`` (default) — ``"delta"`` when the cycle asks for it (``GaitCycle.blend``), plus
    ``"previous"`` when the method uses it with these options (``MethodSpec.uses_previous``).
``"none"``
    Every sample on its own.

Every sample is returned with its own status — nothing is dropped; forces of swinging legs
are NaN.

Backends (``backend=``)
-----------------------
``"cvxpy"`` — the reference: every sample through :func:`forcealloc.solve` (the declarative
    formulation, one compiled problem per shape).
``"fast"`` — the method's batch function (``MethodSpec.batch``): the samples are grouped by
    structure (:func:`forcealloc.batch.group`; an array batch from ``StanceBatch.from_arrays``
    is one group already) and each group is solved at once — numpy/numba closed forms, or the
    structured interior-point method of :mod:`forcealloc.conic.contact_ipm` for the LP, QP
    and SOCP.  Every ``optimal`` answer passes the same truthfulness check as ``solve``
    (:func:`forcealloc.batch.verify`); samples the fast path cannot certify (rank-deficient
    contacts, no convergence, unboundedness) are solved on the reference path, so no status
    is guessed.  Needs a method with a fast path, no ``solver=`` (the fast path is its own
    solver), only options it honours, and no ``"previous"`` continuity (which chains the
    samples) unless the method solves a chained cycle itself (``MethodSpec.batch_chain``:
    every sample in order, in one call, e.g. CasADi ``mapaccum``).
``"auto"`` (default) — ``"fast"`` when those conditions hold, else ``"cvxpy"``;
    ``CycleSolution.backend`` says what ran.

On the fast path the per-sample :class:`~forcealloc.Solution` objects are built lazily (on
first access of ``CycleSolution.solutions``), with the same checks and messages as
``solve``; a sample's ``wall_time`` is its share of the batch's wall time.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from . import _args
from .errors import NotApplicable, ProblemError
from .gaits import GaitCycle, cycle_stances
from .solution import EXACT_RTOL, FEASIBILITY_RTOL, Solution
from .solve import refuse_inapplicable, solve
from .stance import Stance
from .statement import Statement
from .cycle_solution import CycleSolution, _StanceArrays, _stance_arrays

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from .registry import MethodSpec

__all__ = ["CycleSolution", "solve_cycle", "plan_cycle", "CyclePlan", "blended_stances",
           "sample_verdicts"]


def _as_cycle(cycle) -> tuple[list[Stance], np.ndarray, tuple[str, ...], np.ndarray, GaitCycle | None]:
    from .batch import StanceBatch

    if isinstance(cycle, GaitCycle):
        return list(cycle.stances), cycle.times, cycle.legs, cycle.support, cycle
    if isinstance(cycle, StanceBatch):
        # an array batch (StanceBatch.from_arrays): its stances stay lazy
        B, m = cycle.B, cycle.m
        t = getattr(cycle.stances, "times", None)
        times = np.arange(B, dtype=float) if t is None else t
        return cycle.stances, times, tuple(f"c{i}" for i in range(m)), np.ones((B, m), bool), None
    stances = cycle_stances(cycle, "solve_cycle")
    n = max(s.n for s in stances)
    times = np.array([s.time if s.time is not None else k for k, s in enumerate(stances)], dtype=float)
    support = np.zeros((len(stances), n), dtype=bool)
    for k, s in enumerate(stances):
        support[k, :s.n] = True
    return stances, times, tuple(f"c{i}" for i in range(n)), support, None


def _delta_fixed(cycle: GaitCycle, method: str, solver, options,
                 fast: bool = False) -> dict[int, tuple[int, np.ndarray]]:
    """{sample: (leg, imposed force)} of Chen's δ(t) blend for the cycle (see module doc).
    ``fast``: the blend targets are solved together by the method's fast path (one batched
    call, same statuses and forces to its tolerance), else one by one by :func:`solve`."""
    T = cycle.period
    lifts = sorted((e.time, e.leg) for e in cycle.events if e.kind == "lift-off")
    out: dict[int, tuple[int, np.ndarray]] = {}
    windows = []
    for e in cycle.events:
        if e.kind != "touch-down":
            continue
        t_j, j = e.time, e.leg
        later = [(t, k) for t, k in lifts if t > t_j + 1e-12] or [(t + T, k) for t, k in lifts]
        t_k, k = min(later)
        mask = np.ones(len(cycle.legs), dtype=bool)
        mask[k] = False
        windows.append((t_j, j, t_k, mask, cycle.stance_at(t_k, mask)))
    targets = [w[4] for w in windows]
    if fast and targets:
        cs = solve_cycle(targets, method, solver, continuity="none", **options)
        status, forces = cs.status, [cs.forces[i, :t.n] for i, t in enumerate(targets)]
    else:
        sols = [solve(t, method=method, solver=solver, diagnose=False, **options) for t in targets]
        status, forces = [s.status for s in sols], [s.forces for s in sols]
    for (t_j, j, t_k, mask, _), st, F in zip(windows, status, forces):
        legs = list(np.flatnonzero(mask))
        f_target = F[legs.index(j)] if st == "optimal" else np.full(3, np.nan)
        for s_idx, t in enumerate(cycle.times):
            # the window [t_j, t_k), also when it wraps past the end of the cycle
            for shift in (0.0, T):
                tt = t + shift
                if t_j - 1e-12 <= tt < t_k - 1e-12 and cycle.support[s_idx, j]:
                    delta = (tt - t_j) / (t_k - t_j)
                    out[s_idx] = (j, delta * f_target)
    return out


def blended_stances(gc: GaitCycle, stances: list[Stance], spec: MethodSpec, solver: str | None,
                    options: dict[str, Any], fast: bool = False) -> tuple[dict, list[Stance]]:
    """Chen's δ blend applied to the cycle's stances: ({sample: (leg, force)}, stances with the
    blended leg fixed).  Cached on the cycle per (method, solver, options) when the options
    are plain values, so re-solving a cycle does not re-solve the blend targets."""
    try:
        key = (spec.name, solver, fast, tuple(sorted((k, v) for k, v in options.items())))
        hash(key)
    except TypeError:
        key = None
    cache = gc.__dict__.setdefault("_blend_cache", {})
    if key is not None and key in cache:
        return cache[key]
    # the blend targets are single stances with no previous sample: no continuity terms
    # batched only where the optimum is unique: an LP's blend target is a vertex for the
    # declarative solver and the centre of the optimal face for the IPM, and the blend (so
    # the cycle) would then depend on the backend
    fixed = _delta_fixed(gc, spec.name, solver, spec.unchained(options),
                         fast=fast and spec.batch is not None and spec.kind != "LP")
    out = []
    for k, s in enumerate(stances):
        if k in fixed:
            leg, f = fixed[k]
            if np.all(np.isfinite(f)):
                s = s.replace(fixed={list(np.flatnonzero(gc.support[k])).index(leg): f})
        out.append(s)
    result = (fixed, out)
    if key is not None:
        cache[key] = result
    return result


def _batchable(spec, solver, options, use_prev) -> str:
    """'' when the fast path can run, else why not."""
    if spec.batch is None:
        return f"method {spec.name!r} has no fast path"
    if use_prev and spec.batch_chain is None:
        return "'previous' continuity chains the samples (each needs the last one's forces)"
    if solver is not None and str(solver) != spec.batch_solver:
        return (f"solver={solver!r} was asked for; the fast path runs {spec.batch_solver!r} "
                "(pass solver=None)")
    extra = spec.batch_unsupported(options)
    if extra:
        return f"option(s) {', '.join(extra)} are not supported by the fast path"
    return ""


def _groups(stances: list[Stance], gc: GaitCycle | None, by_contacts: bool):
    """:func:`forcealloc.batch.group` of the stances, cached on the GaitCycle (per the exact
    stance objects, so blended stances are cached too)."""
    from . import batch as B

    batch = getattr(stances, "batch", None)
    if batch is not None:                        # the stances of an array batch: one structure
        return [batch]
    if gc is None:
        return B.group(stances, by_contacts=by_contacts)
    cache = gc.__dict__.setdefault("_group_cache", {})
    key = (by_contacts, tuple(map(id, stances)))
    if key not in cache:
        if len(cache) > 4:
            cache.clear()
        cache[key] = (B.group(stances, by_contacts=by_contacts), stances)  # ids stay valid
    return cache[key][0]


def _fast(stances: list[Stance], support: np.ndarray, spec, options, gc=None, chained=False):
    """Run the method's batch function over the stances (module docstring); ``chained``: the
    samples are chained, solved in order by ``spec.batch_chain`` in one call.

    Returns (forces (T, L, 3), status (T,) with FALLBACK where the reference path must
    solve, objective (T,), per-sample data for the lazy Solutions, wall time per sample)."""
    from . import batch as B

    t0 = time.perf_counter()
    Tn, L = support.shape
    forces = np.full((Tn, L, 3), np.nan)
    status = np.full(Tn, B.FALLBACK, dtype=object)
    objective = np.full(Tn, np.nan)
    parts = []
    # contact_leg[k, c]: the leg of contact c of sample k (contacts are the supporting legs
    # in leg order)
    contact_leg = np.argsort(~support, axis=1, kind="stable")
    # an objective that couples free and fixed forces: batch only identical contact sets then
    by_contacts = spec.batch_by_contacts(options)
    groups = _groups(stances, gc, by_contacts)
    results = (spec.batch_chain(groups, support, contact_leg, options) if chained
               else [spec.batch(grp, options) for grp in groups])
    statement = Statement.of(spec, options)            # what every answer is checked against
    for grp, res in zip(groups, results):
        st = np.asarray(res.status, dtype=object).copy()
        if res.certified is None:          # unproved infeasible verdicts: confirmed by solve
            st[st == "infeasible"] = B.FALLBACK
        opt = st == "optimal"
        if opt.any():
            # where infeasibility can be proved, an answer exact only to the tolerance goes to
            # the reference path, which decides it with a certificate (forcealloc.solve, "One
            # verdict per stance"); elsewhere the truthfulness tolerance
            exact = spec.confirm_infeasible is not None and statement.exact
            st[opt & ~statement.verify(grp, res.forces,
                                       rtol=EXACT_RTOL if exact else FEASIBILITY_RTOL)] = B.FALLBACK
        idx = grp.index
        done = st != B.FALLBACK
        rows = idx[done]
        forces[rows[:, None], contact_leg[rows[:, None], grp.free_index[done]]] = res.forces[done]
        # fixed forces only where the sample is solved: an infeasible sample has no
        # distribution at all (NaN everywhere, as its Solution and the reference path say)
        fr = (st == "optimal")[grp.fixed_rows]
        if fr.any():
            k_fixed = idx[grp.fixed_rows[fr]]
            forces[k_fixed, contact_leg[k_fixed, grp.fixed_contacts[fr]]] = grp.fixed_values[fr]
        status[idx] = st
        objective[rows] = res.objective[done]
        parts.append((grp, res, st))
    if chained:
        # a sample handed back breaks the chain: the ones after it were solved with forces
        # the reference path may not give it, so they are handed back too (solved in order)
        cut = np.flatnonzero(status == B.FALLBACK)
        if cut.size:
            late = np.arange(Tn) >= cut[0]
            status[late], forces[late], objective[late] = B.FALLBACK, np.nan, np.nan
            for grp, _res, st in parts:
                st[late[grp.index]] = B.FALLBACK
    n_fast = int(np.sum(status != B.FALLBACK))
    wall = (time.perf_counter() - t0) / max(1, n_fast)
    return forces, status, objective, parts, wall


def _lazy_solutions(parts, spec, diagnose: bool, wall: float, items: list, options=None):
    """Fill ``items`` (Solutions of fallback samples already in place) with the fast samples'
    Solutions, built through :func:`forcealloc.solve.solution_from_raw` like any solve's."""
    from . import batch as B
    from .registry import RawResult
    from .solve import solution_from_raw

    for grp, res, st in parts:
        for r, k in enumerate(grp.index):
            if st[r] == B.FALLBACK or k >= len(items):
                continue
            ext = {name: v[r] for name, v in res.extras.items()}
            ext["backend"] = "fast"
            certified = f"infeasible: {res.certified}" if st[r] == "infeasible" else None
            stance = grp.stances[r]
            F = None
            if st[r] == "optimal":
                F = stance.fixed_forces()
                F[grp.free_index[r]] = res.forces[r]
            raw = RawResult(F, st[r],
                            float(res.objective[r]), res.solver, math.nan,
                            res.message(r) if st[r] != "optimal" else "", ext, certified)
            sol = solution_from_raw(stance, spec, raw, time.perf_counter(), strict=False,
                                    diagnose=diagnose, options=options)
            items[k] = replace(sol, wall_time=wall, solve_time=wall)
    return tuple(items)


@dataclass
class CyclePlan:
    """How a cycle is solved (:func:`plan_cycle`): the method, its checked options, the coupling
    of consecutive samples and the backend."""

    spec: Any
    solver: str | None
    options: dict
    diagnose: bool
    stop_on_failure: bool
    use_prev: bool
    use_delta: bool
    use_fast: bool
    why_not: str
    backend: str


@dataclass
class _Run:
    """The per-sample arrays a backend fills (``n``: samples covered)."""

    forces: np.ndarray
    status: np.ndarray
    objective: np.ndarray
    solve_time: np.ndarray
    wall_time: np.ndarray
    items: Any
    n: int
    fallback: list = field(default_factory=list)
    solver: np.ndarray | None = None

    def __post_init__(self):
        if self.solver is None:
            self.solver = np.full(len(self.status), "", dtype=object)

    @classmethod
    def empty(cls, Tn: int, L: int) -> "_Run":
        return cls(np.full((Tn, L, 3), np.nan), np.empty(Tn, dtype=object), np.full(Tn, np.nan),
                   np.full(Tn, np.nan), np.full(Tn, np.nan), (), 0)

    def record(self, k: int, sol: Solution, legs) -> None:
        self.solver[k] = sol.solver
        self.status[k], self.objective[k] = sol.status, sol.objective
        self.solve_time[k], self.wall_time[k] = sol.solve_time, sol.wall_time
        self.forces[k, legs] = sol.forces


def plan_cycle(spec: MethodSpec, gc: GaitCycle | None, solver: str | None, continuity: str,
               backend: str, diagnose: bool, stop_on_failure: bool,
               options: dict[str, Any]) -> CyclePlan:
    """Check the arguments and decide continuity and backend (module docstring)."""
    solver, flags = _args.method_call(spec, solver, options, "solve_cycle", diagnose=diagnose,
                                      stop_on_failure=stop_on_failure)
    diagnose, stop_on_failure = flags["diagnose"], flags["stop_on_failure"]
    _args.choice(continuity, "continuity", ("auto", "delta", "previous", "delta+previous", "none"),
                 "solve_cycle")
    _args.choice(backend, "backend", ("auto", "fast", "cvxpy"), "solve_cycle")
    use_prev = "previous" in continuity or (continuity == "auto" and spec.uses_previous(options))
    use_delta = "delta" in continuity or (continuity == "auto" and gc is not None and gc.blend == "delta")
    if use_delta and gc is None:
        raise ProblemError("the delta blend needs a GaitCycle (its events and stance_at)")
    why_not = _batchable(spec, solver, options, use_prev) if backend != "cvxpy" else "backend='cvxpy'"
    if backend == "fast" and why_not:
        raise NotApplicable(f"backend='fast' cannot run: {why_not}; use backend='auto' or 'cvxpy'")
    use_fast = not why_not
    if use_fast and solver is not None:
        solver = None            # named the fast path's own solver; fallbacks use the default
    return CyclePlan(spec, solver, options, diagnose, stop_on_failure, use_prev, use_delta, use_fast,
                 why_not, backend)


def _solve_fast(plan: CyclePlan, stances, support, gc) -> _Run:
    """The method's batch function over the cycle; samples it hands back are solved on the
    declarative path, in order (``stop_on_failure`` stops at the first failure either way)."""
    from .batch import FALLBACK

    spec = plan.spec
    forces, status, objective, parts, fast_wall = _fast(stances, support, spec, plan.options, gc,
                                                        chained=plan.use_prev)
    Tn = len(stances)
    run = _Run(forces, status, objective, np.full(Tn, np.nan), np.full(Tn, np.nan), None, Tn)
    for grp, res, _ in parts:
        run.solver[grp.index] = res.solver
    todo = status == FALLBACK
    run.solve_time[~todo] = fast_wall
    run.wall_time[~todo] = fast_wall
    items: list[Any] = [None] * Tn
    if plan.stop_on_failure:
        bad = np.flatnonzero((status != "optimal") & ~todo)
        # fallback samples before the first fast failure are solved in order (below)
        run.n = int(bad[0]) + 1 if bad.size else Tn
    for k in np.flatnonzero(todo[:run.n]):
        run.fallback.append(int(k))
        s = stances[k]
        if plan.use_prev:             # chained: the previous sample's forces, as solved
            s = s.replace(previous=_chain_previous(plan, run, k, s, support))
        sol = solve(s, method=spec.name, solver=plan.solver, diagnose=plan.diagnose, **plan.options)
        sol.extras["backend"] = "cvxpy"          # handed back by the fast path
        items[k] = sol
        run.record(k, sol, np.flatnonzero(support[k]))
        if plan.stop_on_failure and sol.status != "optimal":
            run.n = int(k) + 1
            break
    run.items = functools.partial(_lazy_solutions, parts, spec, plan.diagnose, fast_wall,
                                  items[:run.n], plan.options)
    return run


def _chain_previous(plan: CyclePlan, run: _Run, k: int, s: Stance, support) -> np.ndarray:
    """The forces sample k of a chained cycle reads as ``Stance.previous``: the last sample's,
    or — when that one failed — the one before it (zeros where there is none, or for a leg
    that was not in contact); the first sample gets its own answer without the continuity
    options (zeros when that fails): a chain starts at rest on its own optimum.  The one
    rule of both backends (a method's ``batch_chain`` follows it too)."""
    if k == 0:
        spec = plan.spec
        first = solve(s, method=spec.name, solver=plan.solver, diagnose=False,
                      **spec.unchained(plan.options))
        return np.nan_to_num(first.forces) if first.status == "optimal" else np.zeros((s.n, 3))
    j = k - 1 if run.status[k - 1] == "optimal" else k - 2
    legs = np.flatnonzero(support[k])
    return np.nan_to_num(run.forces[j][legs]) if j >= 0 else np.zeros((len(legs), 3))


def _solve_sequential(plan: CyclePlan, stances, support) -> _Run:
    """Every sample through :func:`forcealloc.solve`, in order, each getting the previous
    sample's forces as ``Stance.previous`` when the samples are chained."""
    spec, options = plan.spec, plan.options
    Tn, L = support.shape
    run = _Run.empty(Tn, L)
    items = []
    for k, s in enumerate(stances):
        if plan.use_prev:
            s = s.replace(previous=_chain_previous(plan, run, k, s, support))
        sol = solve(s, method=spec.name, solver=plan.solver, diagnose=plan.diagnose, **options)
        items.append(sol)
        run.record(k, sol, np.flatnonzero(support[k]))
        run.n = k + 1
        if plan.stop_on_failure and sol.status != "optimal":
            break
    run.items = tuple(items)
    return run


@_args.entry_point
def solve_cycle(cycle: GaitCycle | Sequence[Stance], method: str = "socp_cone", solver: str | None = None,
                *, continuity: str = "auto", backend: str = "auto", diagnose: bool = False,
                stop_on_failure: bool = False, **options: Any) -> CycleSolution:
    """Solve every sample of a gait cycle (or a list of stances) with one method.

    Parameters
    ----------
    cycle:
        A :class:`~forcealloc.GaitCycle`, a sequence of :class:`~forcealloc.Stance`, or a
        :class:`~forcealloc.StanceBatch` made by ``StanceBatch.from_arrays``.
    method, solver, **options:
        As for :func:`forcealloc.solve`.
    continuity:
        ``"auto"``, ``"delta"``, ``"previous"``, ``"delta+previous"`` or ``"none"`` (module doc).
    backend:
        ``"auto"`` (default), ``"fast"`` or ``"cvxpy"`` (module doc).  ``"fast"`` raises
        :class:`~forcealloc.NotApplicable` with the reason when the fast path cannot run.
    diagnose:
        Passed to :func:`forcealloc.solve` (off by default: it costs a bisection per
        infeasible sample).
    stop_on_failure:
        Stop at the first sample that is not ``optimal`` (feasibility searches); the result
        then covers the samples up to and including it, and ``stopped_at`` says where.

    Examples
    --------
    >>> import forcealloc as fa
    >>> cs = fa.solve_cycle(fa.examples.chen_crawl("II", samples=20), "socp_cone")
    >>> cs.forces.shape, cs.backend, bool(cs.ok)     # (samples, legs, 3), one batched call
    ((20, 4, 3), 'fast', True)
    >>> round(cs.required_mu, 4)
    0.05
    """
    from .registry import get_method

    stances, times, legs, support, gc = _as_cycle(cycle)
    plan = plan_cycle(get_method(method), gc, solver, continuity, backend, diagnose, stop_on_failure,
                 options)
    refuse_inapplicable(plan.spec, plan.options, stances)
    fixed: dict = {}
    if plan.use_delta:
        fixed, stances = blended_stances(gc, stances, plan.spec, plan.solver, plan.options, plan.use_fast)
    run = _solve_fast(plan, stances, support, gc) if plan.use_fast else \
        _solve_sequential(plan, stances, support)
    n, Tn = run.n, len(stances)
    typed: dict[str, Any] = {"blend": {k: (legs[j], f) for k, (j, f) in fixed.items()}}
    if plan.use_fast:
        typed["fallback"] = tuple(run.fallback)
    elif plan.backend == "auto":
        typed["fast_path_skipped"] = plan.why_not
    if n < Tn:
        typed["stopped_at"] = n - 1
    # the same, under the names code before used (the samples as a list, as they were)
    extras: dict[str, Any] = {k: (list(v) if k == "fallback" else v) for k, v in typed.items()}
    chained = [x for x, on in (("delta", plan.use_delta), ("previous", plan.use_prev)) if on]
    return CycleSolution(
        forces=run.forces[:n], status=run.status[:n].astype(str), times=times[:n], legs=legs,
        support=support[:n], method=plan.spec.name, continuity="+".join(chained) or "none",
        objective=run.objective[:n], solve_time=run.solve_time[:n], wall_time=run.wall_time[:n],
        backend="fast" if plan.use_fast else "cvxpy", extras=extras, solvers=run.solver[:n],
        **typed,
        _items=run.items, _arrays=functools.partial(_cut_arrays, stances, support, n),
    )


def sample_verdicts(cycle: Any, method: str, solver: str | None,
                    options: dict[str, Any]) -> np.ndarray:
    """(T,) statuses of samples solved each on its own (``continuity="none"``), for
    :func:`forcealloc.walkable_mu`: the fast path's verdict on every sample; then, only when
    none of those is a failure, the samples it handed back, on the declarative path in order
    up to the first failure.  ``""`` where a sample was not decided."""
    from .batch import FALLBACK
    from .registry import get_method

    spec = get_method(method)
    stances, _times, _legs, support, _gc = _as_cycle(cycle)
    plan = plan_cycle(spec, None, solver, "none", "auto", False, True, options)
    out = np.full(len(stances), "", dtype=object)
    todo = np.arange(len(stances))
    if plan.use_fast:
        _, status, _, _, _ = _fast(stances, support, spec, plan.options)
        known = status != FALLBACK
        out[known] = status[known]
        if np.any(known & (status != "optimal")):
            return out
        todo = np.flatnonzero(~known)
    for k in todo:
        sol = solve(stances[k], method=spec.name, solver=plan.solver, diagnose=False, **plan.options)
        out[k] = sol.status
        if sol.status != "optimal":
            break
    return out


def _cut_arrays(stances, support, n: int) -> _StanceArrays:
    """The stance arrays of the first n samples."""
    a = _stance_arrays(stances, support)
    if n == len(support):
        return a
    return _StanceArrays(*(x[:n] for x in (a.frames, a.positions, a.mu, a.fz_min, a.fz_max,
                                           a.wrench, a.scale, a.fixed)),
                         *(x[a.tq_sample < n] for x in (a.tq_sample, a.tq_leg, a.tq_T, a.tq_tau)))
