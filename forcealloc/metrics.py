"""Per-cycle metrics and the formulation-comparison table (``docs/conventions.md``, "Metrics").

Every metric is declared once, in :data:`METRICS` (name, unit, definition, how it is
computed); :func:`cycle_metrics`, :func:`compare`, the harness and the reports iterate that
list, so a new metric is one entry.  "Solved" means status ``optimal`` (verified by the
truthfulness check of :func:`forcealloc.solve`).

What inf and NaN mean — each one thing only:

* **inf** — *no friction coefficient works*: a loaded foot pulls (f_n ≤ 0 with a load on
  it: ``required_mu``), or the method fails at some sample for every μ up to
  :data:`MU_CAP` (``walkable_mu``).
* **NaN** — *not computed*: no sample was solved (nothing to measure), the column was
  not asked for (``walkable=False``), or it is not defined for the method (``walkable_mu``
  of a soft-equilibrium method, which returns forces at every μ by tracking the load
  instead of balancing it: its ``residual_max`` says how well).

A foot carrying no more than the truthfulness tolerance (10⁻⁶ of the stance's force scale)
is unloaded: its friction ratio is 0, not the ratio of two numerical zeros.  So
``required_mu`` and ``walkable_mu`` of one row cannot contradict each other: for a method
that ignores μ they are equal when every sample is solved (and both inf when a foot pulls);
for a method that takes μ both are ≤ the cycle's own μ when every sample is solved there
(≤ √2 μ for ``required_mu`` of a method with the outer pyramid, whose corners leave the
cone; ``required_mu`` and ``violations`` are always measured on the exact cone).

The definitions are in :data:`METRICS`; ``fa.metrics.describe()`` prints them as a table.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping

import numpy as np

from . import _args
from . import cycle as _cycle
from .cycle import CycleSolution, solve_cycle
from .errors import NotApplicable, ProblemError
from .gaits import GaitCycle, cycle_stances
from .registry import get_method, method_names

if TYPE_CHECKING:  # pragma: no cover - annotations only
    import pandas as pd

__all__ = ["Metric", "METRICS", "cycle_metrics", "walkable_mu", "walkable_mu_convergence",
           "Convergence", "compare", "effort_per_sample", "describe", "MU_FLOOR", "MU_CAP",
           "CONVERGENCE_RTOL"]

#: The walkable-μ search stops here: a cycle walkable at MU_FLOOR is reported as MU_FLOOR.
MU_FLOOR = 1e-4
#: A method that fails at some sample with μ = MU_CAP has walkable μ = inf.
MU_CAP = 10.0
#: Walkable μ at twice the samples may differ by this much (relative) and still count as
#: converged (:func:`walkable_mu_convergence`, ``compare(convergence=True)``).
CONVERGENCE_RTOL = 0.01


@dataclass(frozen=True)
class Metric:
    """One column of the comparison table.

    ``scope``: ``"cycle"`` — computed from one :class:`~forcealloc.CycleSolution` by ``fn(data)``
    (``data`` a :class:`_CycleData`); ``"compare"`` — needs more than one solve (other
    methods, repeats or re-solves at other μ) and is filled by :func:`compare`."""

    name: str
    unit: str
    definition: str
    scope: str = "cycle"
    fn: Callable[["_CycleData"], Any] | None = None


class _CycleData:
    """What the cycle-scope metrics read, computed once per CycleSolution."""

    def __init__(self, cs: CycleSolution, periodic: bool):
        self.cs, self.periodic = cs, periodic
        self.ok = cs.status == "optimal"
        # from the cycle's arrays: no per-sample Solution is built for a metric
        self.ratio = cs.friction_ratio                       # (T, L), unloaded feet 0
        fn = cs.normal_forces[self.ok][cs.support[self.ok]]
        self.normals = [float(np.min(fn))] if fn.size else []
        self.violations = int(cs.violation_counts[self.ok].sum())
        self.residuals = cs.residuals[self.ok]


def _required_mu(d: _CycleData) -> float:
    if not d.ok.any():
        return math.nan
    r = d.ratio[d.ok][d.cs.support[d.ok]]
    return float(np.max(r)) if r.size else 0.0


def _jumps(d: _CycleData) -> tuple[float, float]:
    F, sup, ok = d.cs.forces, d.cs.support, d.ok
    T = len(d.cs)
    # sample k against k − 1 (k = 0 against the last one when the cycle is periodic)
    ks = np.arange(T) if d.periodic else np.arange(1, T)
    js = ks - 1
    pair = ok[ks] & ok[js]
    with np.errstate(invalid="ignore"):
        both = sup[ks] & sup[js] & pair[:, None]
        step = np.linalg.norm(F[ks] - F[js], axis=2)
        down = sup[ks] & ~sup[js] & pair[:, None]
        up = ~sup[ks] & sup[js] & pair[:, None]
        nk, nj = np.linalg.norm(F[ks], axis=2), np.linalg.norm(F[js], axis=2)
    max_jump = float(np.max(step[both], initial=0.0))
    switch = float(max(np.max(nk[down], initial=0.0), np.max(nj[up], initial=0.0)))
    return (max_jump if ok.sum() > 1 else math.nan), (switch if ok.any() else math.nan)


def effort_per_sample(cs: CycleSolution) -> np.ndarray:
    """(T,) ½‖G‖² per sample (NaN where not solved)."""
    ok = cs.status == "optimal"
    F = np.where(ok[:, None, None], np.nan_to_num(cs.forces), np.nan)
    return 0.5 * np.sum(F ** 2, axis=(1, 2))


def _quantile(a: np.ndarray, p: float) -> float:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.percentile(a, p)) if a.size else math.nan


METRICS: tuple[Metric, ...] = (
    Metric("samples", "count", "samples in the cycle", fn=lambda d: len(d.cs)),
    Metric("solved", "count", "samples whose status is optimal (verified)",
           fn=lambda d: int(d.ok.sum())),
    Metric("required_mu", "–",
           "max over solved samples and loaded feet of ‖f_t‖/f_n of this method's forces at the "
           "cycle's own μ; inf: a loaded foot pulls; NaN: no sample solved", fn=_required_mu),
    Metric("walkable_mu", "–",
           "smallest ground μ (every foot) at which the method is optimal at every sample: "
           f"bisection on μ in [{MU_FLOOR:g}, {MU_CAP:g}] for methods that take μ (a cycle "
           f"walkable at {MU_FLOOR:g} is reported as {MU_FLOOR:g}), = required_mu for methods "
           "that ignore μ; inf: no μ up to the cap works; NaN: not computed (or a soft-"
           "equilibrium method, optimal at every μ)", scope="compare"),
    Metric("residual_max", "N or N·m",
           "largest equilibrium residual ‖A G + W‖∞ over solved samples: ≤ 1e-6 of the force "
           "scale for exact-equilibrium methods, the wrench error of a soft-equilibrium one",
           fn=lambda d: float(np.max(d.residuals)) if d.residuals.size else math.nan),
    Metric("min_normal", "N", "smallest normal force over solved samples and feet (< 0: a foot pulls)",
           fn=lambda d: float(min(d.normals)) if d.normals else math.nan),
    Metric("violations", "count",
           "(sample, foot, family) violations of the exact cone at the cycle's μ, the normal "
           "bounds and the torque limits, over solved samples",
           fn=lambda d: d.violations),
    Metric("max_jump", "N",
           "largest ‖f_k − f_{k−1}‖ of a foot in contact at both samples (periodic for a GaitCycle)",
           fn=lambda d: _jumps(d)[0]),
    Metric("switch_jump", "N",
           "largest force step at a contact switch: ‖f‖ at a touch-down sample, ‖f‖ at the last "
           "sample before a lift-off", fn=lambda d: _jumps(d)[1]),
    Metric("effort", "N²", "mean over solved samples of ½‖G‖² (the internal-force effort)",
           fn=lambda d: float(np.nanmean(effort_per_sample(d.cs))) if d.ok.any() else math.nan),
    Metric("objective_gap", "–",
           "mean over the samples this method solved of (its effort − the least effort any compared "
           "method reached there) / that least effort; 0 for the best wherever it solves",
           scope="compare"),
    Metric("time_median", "s", "median solver-reported time per stance over the timed repeats",
           scope="compare"),
    Metric("time_p95", "s", "95th percentile of the solver-reported time per stance", scope="compare"),
    Metric("time_max", "s", "largest solver-reported time per stance", scope="compare"),
    Metric("wall_median", "s", "median wall time per stance (the fast path: its batch's wall time "
           "shared out over the samples of one repeat)", scope="compare"),
    Metric("wall_p95", "s", "95th percentile of the wall time per stance", scope="compare"),
    Metric("wall_max", "s", "largest wall time per stance", scope="compare"),
)

#: Identity columns of the comparison table, before the metrics.
ID_COLUMNS = ("method", "kind", "friction_model", "equilibrium", "backend", "fallback")


def describe() -> pd.DataFrame:
    """The metrics as a DataFrame: name, unit, definition, scope."""
    import pandas as pd

    return pd.DataFrame([{"name": m.name, "unit": m.unit, "definition": m.definition,
                          "scope": m.scope} for m in METRICS])


def cycle_metrics(cs: CycleSolution, *, periodic: bool = True) -> dict[str, Any]:
    """The cycle-scope metrics of :data:`METRICS` for one CycleSolution (plus ``method``);
    the solver-reported and wall times of this one run as ``time_*`` / ``wall_*``."""
    if not isinstance(cs, CycleSolution):
        raise ProblemError(f"cycle_metrics() takes a CycleSolution (from fa.solve_cycle), got "
                           f"{type(cs).__name__}")
    d = _CycleData(cs, periodic)
    row: dict[str, Any] = {"method": cs.method}
    for m in METRICS:
        if m.fn is not None:
            row[m.name] = m.fn(d)
    row.update(_timing([cs]))
    return row


def _timing(runs: list[CycleSolution]) -> dict[str, float]:
    st = np.concatenate([np.asarray(r.solve_time, dtype=float) for r in runs])
    wt = np.concatenate([np.asarray(r.wall_time, dtype=float) for r in runs])
    return {"time_median": _quantile(st, 50), "time_p95": _quantile(st, 95), "time_max": _quantile(st, 100),
            "wall_median": _quantile(wt, 50), "wall_p95": _quantile(wt, 95), "wall_max": _quantile(wt, 100)}


def _with_mu(cycle, mu: float):
    from .batch import StanceBatch

    if isinstance(cycle, (GaitCycle, StanceBatch)):
        return cycle.with_mu(mu)
    return [s.with_mu(mu) for s in cycle]


def _cycle_mu(cycle) -> float:
    from .batch import StanceBatch

    if isinstance(cycle, StanceBatch):
        return float(np.max(cycle.mu))
    stances = cycle.stances if isinstance(cycle, GaitCycle) else list(cycle)
    return float(max(np.max(s.mu) for s in stances))


def _all_optimal(cycle, method, solver, options) -> bool:
    return solve_cycle(cycle, method, solver, stop_on_failure=True, **options).ok


def _takes_mu(spec) -> bool:
    return "friction" in spec.enforces and spec.friction.constrains


class _PerSample:
    """``works(μ)`` of :func:`walkable_mu` for a cycle whose samples, once Chen's δ blend (if
    any) has imposed its forces, are solved each on its own (no chaining).  An unblended
    sample's verdict depends on μ and that sample only, and a sample solved at μ stays solved
    at every larger μ and fails at every smaller one (the feasible set grows with μ — the
    assumption the bisection makes of the whole cycle), so each step solves only the samples
    no earlier step has settled: it fails at once when some sample failed at μ' ≥ μ and solves
    only those not yet solved at some μ' ≤ μ (after the first steps, the few samples whose
    friction need is near the bracket).  Blended samples — their imposed force is the blend
    target's answer at this μ — and the blend targets are solved at every step."""

    def __init__(self, cycle, spec, solver, options):
        from .batch import StanceBatch

        self.cycle, self.spec, self.solver, self.options = cycle, spec, solver, options
        self.batch = isinstance(cycle, StanceBatch)
        self.stances = cycle.stances if isinstance(cycle, (GaitCycle, StanceBatch)) else list(cycle)
        self.blend = isinstance(cycle, GaitCycle) and cycle.blend == "delta"
        T = len(self.stances)
        self.solved_at = np.full(T, math.inf)     # the least μ each sample was solved at
        self.failed_at = np.full(T, -math.inf)    # the largest μ it failed at
        self.blended_at: dict[float, np.ndarray] = {}      # per μ that worked: the blended
        # how solve_cycle blends this cycle (solver, options, fast targets): the same every step
        self.plan = (_cycle.plan_cycle(spec, cycle, solver, "auto", "auto", False, True, options)
                     if self.blend else None)

    def __call__(self, mu: float) -> bool:
        blended = np.zeros(len(self.stances), dtype=bool)
        if self.blend:
            plan = self.plan
            gc_mu = self.cycle.with_mu(mu)
            fixed, stances = _cycle.blended_stances(gc_mu, list(gc_mu.stances), self.spec, plan.solver,
                                             plan.options, plan.use_fast)
            blended[[k for k, (_, f) in fixed.items() if np.all(np.isfinite(f))]] = True
        if np.any(~blended & (self.failed_at >= mu)):
            return False
        todo = np.flatnonzero(blended | (self.solved_at > mu))
        ok = self._solve(mu, todo, blended, stances if self.blend else None)
        if ok:
            self.blended_at[mu] = blended
        return ok

    def _solve(self, mu, todo, blended, stances) -> bool:
        if todo.size == 0:
            return True
        if stances is not None:
            sub = [stances[k] for k in todo]
        elif self.batch:                  # an array batch of these samples, μ replaced
            sub = dataclasses.replace(self.cycle.take(todo), index=np.arange(todo.size))
            if getattr(self.stances, "batch", None) is self.cycle:
                sub.stances.batch = sub           # its stances stay lazy (one group)
            sub = sub.with_mu(mu)
        else:
            sub = [self.stances[k].with_mu(mu) for k in todo]
        verdict = _cycle.sample_verdicts(sub, self.spec.name, self.solver, self.options)
        ok = verdict == "optimal"
        own = ~blended[todo]                      # what a blended verdict says is about μ only
        self.solved_at[todo[ok & own]] = mu
        self.failed_at[todo[~ok & (verdict != "") & own]] = mu
        return bool(ok.all())

    def confirm(self, mu: float) -> bool:
        """Every sample solved at ``mu`` itself, where a step that worked there had solved an
        unblended sample at a smaller μ only (the blended ones it solved at ``mu``)."""
        blended = self.blended_at.get(mu)
        if blended is None:                       # not a μ a step worked at: check it whole
            return False
        todo = np.flatnonzero(~blended & (self.solved_at < mu))
        return self._solve(mu, todo, blended, None)


def walkable_mu(cycle: Any, method: str, *, solver: str | None = None, rtol: float = 1e-3,
                solution: CycleSolution | None = None, **options: Any) -> float:
    """Smallest ground μ at which ``method`` solves every sample of ``cycle`` (:data:`METRICS`).

    For a method that takes μ: bisection on μ (every foot the same) between
    :data:`MU_FLOOR` and :data:`MU_CAP`, re-solving the whole cycle (continuity schemes
    included) at each step, to relative width ``rtol``; the reported value is the smallest
    μ found to work (on the fast path each step is one batched solve; an array batch is
    re-solved with μ replaced, no stance built or packed again).  Where the samples are not
    chained (δ blend or none), a step solves only the blended samples and those earlier steps
    have not settled (:class:`_PerSample`), and every sample is then checked at the answer
    itself.  For a method that ignores μ: its ``required_mu`` when every sample is solved, else inf.  NaN for a
    soft-equilibrium method (``MethodSpec.equilibrium``), which is optimal at every μ.  ``solution``: the method's CycleSolution on this cycle, if already
    computed (saves a solve for methods that ignore μ)."""
    cycle_stances(cycle, "walkable_mu")
    spec = get_method(method)
    solver = _args.solver_name(solver, "walkable_mu")
    rtol = _args.number(rtol, "rtol", "walkable_mu", lo=0.0, hi=0.5, lo_open=True)
    if solution is not None and not (isinstance(solution, CycleSolution) and solution.method == spec.name):
        raise ProblemError(f"walkable_mu: solution must be the CycleSolution of {spec.name!r} on this "
                           f"cycle (from fa.solve_cycle), or None; got {type(solution).__name__}")
    spec.check_options(options)
    if spec.equilibrium == "soft":        # optimal at every μ: the question has no answer
        return math.nan
    if not _takes_mu(spec):
        cs = solution if solution is not None else solve_cycle(cycle, method, solver, **options)
        return _required_mu(_CycleData(cs, True)) if cs.ok else math.inf
    def whole(mu: float) -> bool:
        return _all_optimal(_with_mu(cycle, mu), method, solver, options)

    if not spec.uses_previous(options):          # samples not chained: settled one by one
        settle = _PerSample(cycle, spec, solver, options)
        mu = _bisect(settle, _cycle_mu(cycle), rtol)
        # the answer is checked at itself for every sample, as without the shortcut (a cycle
        # whose verdicts are not monotone in μ gets the plain bisection)
        if mu == math.inf or settle.confirm(mu):
            return mu
    return _bisect(whole, _cycle_mu(cycle), rtol)


def _bisect(works: Callable[[float], bool], mu0: float, rtol: float) -> float:
    """The walkable-μ bisection of ``works`` (:func:`walkable_mu`), starting at ``mu0``."""
    hi = min(mu0, MU_CAP)
    while not works(hi):
        if hi >= MU_CAP:
            return math.inf
        hi = min(2.0 * hi, MU_CAP)
    if hi <= MU_FLOOR or works(MU_FLOOR):
        return MU_FLOOR
    lo = MU_FLOOR                               # fails at lo, works at hi
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi) if hi > 4.0 * lo else 0.5 * (lo + hi)
        if works(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _notes(spec, row, mu0: float) -> str:
    notes = []
    if row["solved"] < row["samples"]:
        notes.append(f"solved {row['solved']}/{row['samples']} at the cycle's mu = {mu0:.3g}")
    if spec.friction.note:
        notes.append(spec.friction.note)
    if spec.equilibrium == "soft":
        notes.append("soft equilibrium: the load is tracked, not balanced (residual_max is the "
                     "wrench error); walkable_mu is not defined")
    if not _takes_mu(spec):
        notes.append("ignores mu: walkable_mu = required_mu when every sample is solved")
    w = row.get("walkable_mu", math.nan)
    if w == MU_FLOOR:
        notes.append(f"walkable at the search floor mu = {MU_FLOOR:g} (may walk on less)")
    elif w == math.inf and _takes_mu(spec):
        notes.append(f"fails at some sample for every mu <= {MU_CAP:g}")
    if row.get("fallback"):
        notes.append(f"{row['fallback']} samples solved on the declarative path")
    return "; ".join(notes)


@dataclass(frozen=True)
class Convergence:
    """Walkable μ at a cycle's sampling and at ``factor`` × as many samples
    (:func:`walkable_mu_convergence`): ``converged`` when they agree to ``tolerance``
    (relative; two infinities agree, NaN — a soft-equilibrium method — is never converged)."""

    method: str
    samples: int
    walkable_mu: float
    refined_samples: int
    refined: float
    tolerance: float

    @property
    def change(self) -> float:
        """The relative change abs(refined − walkable_mu) / refined: 0 when equal (two zeros
        or two infinities included), NaN when undefined (a NaN, or one of them infinite or
        zero)."""
        a, b = self.walkable_mu, self.refined
        if a == b:                        # equal, 0 and 0 or two infinities included
            return 0.0
        if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
            return math.nan
        return abs(b - a) / b

    @property
    def converged(self) -> bool:
        """The change is within the tolerance."""
        return bool(self.change <= self.tolerance)


def walkable_mu_convergence(cycle: Any, method: str, *, factor: int = 2,
                            tolerance: float = CONVERGENCE_RTOL, rtol: float = 1e-3,
                            solver: str | None = None, **options: Any) -> Convergence:
    """:func:`walkable_mu` of ``cycle`` and of the same gait with ``factor`` × the samples
    (:meth:`forcealloc.GaitCycle.refined`): a cycle metric that moves as the sampling is refined
    is a property of the grid, not of the method.  ``tolerance``: relative change still counted
    as converged (default :data:`CONVERGENCE_RTOL`).

    Examples
    --------
    >>> import forcealloc as fa
    >>> c = fa.metrics.walkable_mu_convergence(fa.examples.urdf_trot("go1", 20), "qp_pyramid")
    >>> c.samples, c.refined_samples, c.converged
    (20, 40, True)
    """
    if not isinstance(cycle, GaitCycle):
        raise ProblemError("walkable_mu_convergence: takes a GaitCycle made by a gait generator "
                           f"(it is made again with more samples), got {type(cycle).__name__}")
    tolerance = _args.number(tolerance, "tolerance", "walkable_mu_convergence", lo=0.0)
    fine = cycle.refined(factor)
    a = walkable_mu(cycle, method, solver=solver, rtol=rtol, **options)
    b = walkable_mu(fine, method, solver=solver, rtol=rtol, **options)
    return Convergence(method=method, samples=len(cycle), walkable_mu=float(a),
                       refined_samples=len(fine), refined=float(b), tolerance=float(tolerance))


def compare(cycle: Any, methods: Iterable[str] | None = None, *, solver: str | None = None,
            method_options: Mapping[str, Mapping[str, Any]] | None = None,
            walkable: bool | Mapping[str, float] = True, rtol: float = 1e-3, repeats: int = 3,
            return_solutions: bool = False, progress: bool = False,
            convergence: bool = False) -> pd.DataFrame | tuple[pd.DataFrame, dict[str, CycleSolution]]:
    """The comparison table: one row per method over one gait cycle.

    Columns: ``method, kind, friction_model, equilibrium`` (``exact`` or ``soft``), ``backend,
    fallback``, every metric of
    :data:`METRICS` in order, and ``notes`` (why a row's numbers are what they are).  Units
    and definitions: :func:`describe`.

    Timing protocol: each method is solved once untimed (the warm-up: JIT compilation,
    CVXPY canonicalisation, caches — its results are the row's metrics), then ``repeats``
    more times, timed; ``time_*`` / ``wall_*`` are the median / p95 / max over every
    (repeat, sample) of the per-stance times — on the fast path a sample's time is its
    batch's time shared out, so the spread is the spread between repeats.

    Parameters
    ----------
    cycle:
        A :class:`~forcealloc.GaitCycle`, a sequence of stances or an array batch
        (``StanceBatch.from_arrays``).
    methods:
        Registry names (default: every registered method).  Methods that do not apply to the
        cycle (level-ground methods on tilted stances, too few contacts at some sample) are
        left out: ``table.attrs["skipped"]`` maps each to the reason.
    method_options:
        {method: options} passed to that method (e.g. ``{"jung_baek_opt": {"epsilon": 20}}``).
    walkable:
        Compute ``walkable_mu`` (a bisection of whole-cycle solves per μ-taking method).  A
        dict {method: μ} gives the values already computed by :func:`walkable_mu` on this
        cycle with the same ``rtol``, solver and options (e.g. in other processes, as
        ``forcealloc reproduce --jobs`` does); the methods it leaves out are searched here.
    repeats:
        Timed repeats per method (≥ 1).
    return_solutions:
        Also return {method: CycleSolution}.
    progress:
        Show progress over the methods on stderr (a bar in a terminal, lines in a log).
    convergence:
        Also search walkable μ on the same gait with twice the samples (a GaitCycle made by a
        generator: :meth:`~forcealloc.GaitCycle.refined`): columns ``walkable_mu_2N`` and
        ``converged`` (they agree to :data:`CONVERGENCE_RTOL`), after ``walkable_mu``.

    Examples
    --------
    >>> import forcealloc as fa
    >>> table = fa.compare(fa.examples.chen_crawl("II", samples=20),
    ...                    methods=["socp_cone", "qp_pyramid"], walkable=False, repeats=1)
    >>> table[["method", "solved", "required_mu"]]      # the inscribed pyramid needs more μ
          method  solved  required_mu
    0   socp_cone      20         0.05
    1  qp_pyramid       0          NaN
    """
    import pandas as pd

    from ._progress import Progress

    a = _CompareArgs.check(cycle, methods, solver, method_options, walkable, rtol, repeats,
                           return_solutions, progress)
    convergence = _args.boolean(convergence, "convergence", "compare")
    bar = Progress(len(a.methods), "compare", a.progress)
    rows, sols, efforts, skipped = [], {}, {}, {}
    for m in a.methods:
        bar.step(m)
        opts = dict(a.method_options.get(m, {}))
        try:
            cs = solve_cycle(cycle, m, a.solver, **opts)           # warm-up: untimed
        except NotApplicable as exc:
            skipped[m] = str(exc)
            continue
        timed = [solve_cycle(cycle, m, a.solver, **opts) for _ in range(a.repeats)]
        sols[m] = cs
        rows.append(_method_row(cycle, m, cs, timed, a, opts))
        efforts[m] = effort_per_sample(cs)
    bar.close()
    _objective_gaps(rows, efforts)
    for row in rows:
        row["notes"] = _notes(get_method(row["method"]), row, a.mu0)
    cols = list(ID_COLUMNS) + [m.name for m in METRICS] + ["notes"]
    df = pd.DataFrame(rows, columns=cols)
    df.attrs["skipped"] = skipped
    df.attrs["units"] = {m.name: m.unit for m in METRICS}
    if convergence:
        _convergence_columns(df, cycle, a)
    return (df, sols) if a.return_solutions else df


def _join_note(note: str, more: str) -> str:
    return f"{note}; {more}" if note else more


def _moves(c: Convergence, cycle: GaitCycle) -> str:
    """The note of a walkable μ that moves as the sampling is refined, with its cause where the
    cycle says it (Chen's δ blend ramps the lifting leg's normal force to zero)."""
    text = (f"walkable_mu moves with the sampling ({c.walkable_mu:.4g} at {c.samples} samples, "
            f"{c.refined:.4g} at {c.refined_samples}): the value is the grid's, not the method's")
    if cycle.blend == "delta":
        text += (" — the δ blend ramps the lifting leg's normal force to zero at lift-off, and "
                 "this method keeps tangential force there (or a normal-force floor), so the "
                 "friction it needs grows as 1 / (time to lift-off)")
    return text


def _convergence_columns(df, cycle, a: "_CompareArgs") -> None:
    """``walkable_mu_2N`` and ``converged`` of :func:`compare` (in place, after walkable_mu)."""
    if not isinstance(cycle, GaitCycle):
        raise ProblemError("compare: convergence=True needs a GaitCycle made by a gait "
                           f"generator (it is made again with twice the samples), got "
                           f"{type(cycle).__name__}")
    if not a.walkable:
        raise ProblemError("compare: convergence=True compares walkable μ; it needs walkable=True")
    fine = cycle.refined(2)
    refined, ok = [], []
    for i, (m, base) in enumerate(zip(df["method"], df["walkable_mu"])):
        value = walkable_mu(fine, m, solver=a.solver, rtol=a.rtol,
                            **a.method_options.get(m, {}))
        c = Convergence(m, len(cycle), float(base), len(fine), float(value), CONVERGENCE_RTOL)
        refined.append(value)
        soft = get_method(m).equilibrium == "soft"             # no walkable μ to converge
        ok.append(math.nan if soft else c.converged)
        if not soft and not c.converged:
            df.at[i, "notes"] = _join_note(df.at[i, "notes"], _moves(c, cycle))
    at = list(df.columns).index("walkable_mu") + 1
    df.insert(at, "walkable_mu_2N", refined)
    df.insert(at + 1, "converged", ok)
    df.attrs["units"].update({"walkable_mu_2N": "–", "converged": "bool"})


@dataclass(frozen=True)
class _CompareArgs:
    """The arguments of :func:`compare`, checked (typed errors naming the argument)."""

    methods: list[str]
    solver: str | None
    method_options: dict[str, Mapping[str, Any]]
    walkable: bool
    given: dict[str, float]          # walkable μ already searched, by method
    rtol: float
    repeats: int
    return_solutions: bool
    progress: bool
    periodic: bool
    mu0: float                       # the cycle's μ, for the notes

    @classmethod
    def check(cls, cycle, methods, solver, method_options, walkable, rtol, repeats,
              return_solutions, progress) -> "_CompareArgs":
        stances = cycle_stances(cycle, "compare")
        if methods is None:
            methods = method_names()
        if isinstance(methods, str) or not isinstance(methods, Iterable):
            raise ProblemError(f"compare: methods must be a list of registry names or None, got "
                               f"{methods!r:.60}")
        methods = list(methods)
        if not methods:
            raise ProblemError("compare: methods is empty; name at least one method, or pass None "
                               "for every method that applies")
        for m in methods:
            get_method(m)
        solver = _args.solver_name(solver, "compare")
        given: dict[str, float] = {}
        if isinstance(walkable, Mapping):
            given = {k: (math.nan if isinstance(v, float) and math.isnan(v) else   # soft methods
                         _args.number(v, f"walkable[{k!r}]", "compare", lo=0.0, finite=False))
                     for k, v in walkable.items()}
            walkable = True
        walkable = _args.boolean(walkable, "walkable", "compare")
        return_solutions = _args.boolean(return_solutions, "return_solutions", "compare")
        rtol = _args.number(rtol, "rtol", "compare", lo=0.0, hi=0.5, lo_open=True)
        repeats = _args.integer(repeats, "repeats", "compare", lo=1)
        if method_options is not None and (not isinstance(method_options, Mapping) or not all(
                isinstance(v, Mapping) for v in method_options.values())):
            raise ProblemError("compare: method_options must be a dict {method: {option: value}}, "
                               f"got {method_options!r:.60}")
        method_options = dict(method_options or {})
        unknown = set(method_options) - set(methods)
        if unknown:
            raise ProblemError(f"compare: method_options for methods not compared: {sorted(unknown)}")
        unknown = set(given) - set(methods)
        if unknown:
            raise ProblemError(f"compare: walkable values for methods not compared: {sorted(unknown)}")
        return cls(methods=methods, solver=solver, method_options=method_options,
                   walkable=walkable, given=given, rtol=rtol, repeats=repeats,
                   return_solutions=return_solutions,
                   progress=_args.boolean(progress, "progress", "compare"),
                   periodic=isinstance(cycle, GaitCycle),
                   mu0=_cycle_mu(cycle) if stances else math.nan)


def _method_row(cycle, m: str, cs, timed: list, a: _CompareArgs, opts: dict) -> dict[str, Any]:
    """One method's row of :func:`compare` (its ``objective_gap`` and ``notes`` come later)."""
    spec = get_method(m)
    row: dict[str, Any] = {"method": m, "kind": str(spec.kind), "friction_model": spec.friction.name,
                           "equilibrium": str(spec.equilibrium), "backend": cs.backend,
                           "fallback": len(cs.fallback)}
    d = _CycleData(cs, a.periodic)
    for metric in METRICS:
        if metric.fn is not None:
            row[metric.name] = metric.fn(d)
    row["walkable_mu"] = (math.nan if not a.walkable else a.given[m] if m in a.given else
                          walkable_mu(cycle, m, solver=a.solver, rtol=a.rtol, solution=cs, **opts))
    row.update(_timing(timed))
    return row


def _objective_gaps(rows: list[dict], efforts: dict[str, np.ndarray]) -> None:
    """Each row's ``objective_gap``: its mean relative excess effort over the best method's,
    on the samples it solved."""
    if not efforts:
        return
    E = np.array([efforts[r["method"]] for r in rows])
    with warnings.catch_warnings():   # samples no method solved are all-NaN columns
        warnings.simplefilter("ignore", RuntimeWarning)
        best = np.nanmin(E, axis=0)
    for row, e in zip(rows, E):
        solved = np.isfinite(e)
        row["objective_gap"] = (float(np.mean((e[solved] - best[solved])
                                              / np.maximum(best[solved], 1e-300)))
                                if solved.any() else math.nan)
