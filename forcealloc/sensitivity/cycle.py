"""A whole solved cycle: every sample's derivatives (:func:`cycle_sensitivity`) — one batched
KKT solve for the shared statement (:mod:`.vectorised`), :func:`forcealloc.sensitivity` for the
samples it does not settle — and the per-sample answers the cycle gradients read
(:class:`_Solved`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..errors import NotApplicable
from ..stance import _Frozen, freeze_arrays
from ..statement import Statement
from .kkt import sensitivity
from .program import PARAMETERS, NotDifferentiable, _wrt

__all__ = ['cycle_sensitivity', 'CycleSensitivity']


@dataclass(frozen=True)
class CycleSensitivity(_Frozen):
    """Derivatives of every sample of a solved cycle (:func:`cycle_sensitivity`), leg-indexed.

    ``derivatives[name]`` has shape (T, L, 3) + the parameter's leg shape — load (6,),
    positions (L, 3), μ, fz_min, fz_max (L,), tangential (L, 2), previous (L, 3): ∂ of sample
    k's force at leg l with respect to sample k's own parameters (legs not in contact: 0;
    samples without a derivative: NaN).  ``value_gradient[name]``: (T,) + leg shape.
    ``status[k]``: "ok", or why sample k has none (its solve failed, or
    :class:`NotDifferentiable`'s message); ``backend``: "batch" (closed-form KKT pieces,
    one batched solve) or "per-sample" (:func:`sensitivity` at each sample).  In a chained
    cycle the previous sample's forces are a parameter ("previous"): these are the partial
    derivatives, which :func:`required_mu_gradient` chains.  ``valid_step[name]`` ((T,) + leg
    shape, the parameter's units) is :attr:`Sensitivity.valid_step` of every sample: how far
    each parameter may move before the active set changes (NaN where there is no derivative;
    tangential and previous forces are not rows of the method: inf)."""

    method: str
    legs: tuple
    derivatives: dict[str, np.ndarray]
    value_gradient: dict[str, np.ndarray]
    status: np.ndarray
    backend: str
    #: samples the batch backend handed to the per-sample path (a check failed or came close)
    per_sample: list = field(default_factory=list)
    valid_step: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)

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
                      step: float = 1e-6, backend: str = "auto", **options) -> CycleSensitivity:
    """Derivatives of every sample of a cycle (a GaitCycle, a list of stances or a
    StanceBatch) — what :func:`sensitivity` gives one stance, for all of them in one call, at
    the stances :func:`forcealloc.solve_cycle` solved (Chen's δ blend, chained previous
    forces).

    ``backend="auto"``: for the methods whose answer is the shared quadratic statement
    (``differentiable == "quadratic"``: qp_pyramid, socp_cone; default objective) the KKT
    pieces are written in closed form (:mod:`forcealloc.sensitivity.vectorised`) for every sample at
    once and solved in one batched call (benchmarks/results/GRADIENTS.md has the time per
    stance beside the symbolic path and central differences); a sample whose checks fail or
    come close to their tolerances is decided by the per-sample path instead
    (``per_sample`` lists them), so refusals are worded as :func:`sensitivity` words them.
    Other methods go through :func:`sensitivity` sample by sample ("per-sample").  Both give the same numbers (tested).  Deviation: the KKT
    systems are rebuilt from the answers rather than taken from the fast path's own
    factorisations, which live inside its compiled kernels and are not handed back.  The active-set rules and refusals are :func:`sensitivity`'s;
    a sample without a derivative says why in ``status`` instead of raising — among them a
    sample whose active set changes within ``step`` of a requested parameter (its own units,
    as :func:`sensitivity`'s ``step``).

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
    from .. import _args
    from ..cycle import solve_cycle
    from ..registry import get_method

    wrt = _wrt(wrt)
    step = _args.number(step, "step", "cycle_sensitivity", lo=0.0)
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
    S = {w: np.full((Tn,) + _LEG_SHAPE[w](L), np.nan) for w in wrt}
    status = np.array(["" for _ in range(Tn)], dtype=object)
    done = np.zeros(Tn, dtype=bool)
    todo = np.flatnonzero(cs.status == "optimal")
    if use_batch and todo.size:
        # every sample's KKT system at once; what is not clear-cut goes through
        # fa.sensitivity below, which decides (and words a refusal) as for one stance
        from .vectorised import take, vectorised

        st = Statement.of(spec, options)
        Dv, Vv, good, Sv = vectorised(take(cs.stance_arrays, todo), cs.support[todo],
                                      cs.forces[todo], st.friction, st.enforces, act_tol,
                                      strict_tol, step, wrt)
        for w in wrt:
            if w in Dv:
                D[w][todo[good]], V[w][todo[good]] = Dv[w][good], Vv[w][good]
                S[w][todo[good]] = np.where(_on_legs(w, cs.support[todo[good]]), Sv[w][good],
                                            np.inf)
            else:                                 # tangential, previous: not read by the method
                D[w][todo[good]], V[w][todo[good]] = 0.0, 0.0
                S[w][todo[good]] = np.inf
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
                                       act_tol=act_tol, strict_tol=strict_tol, step=step,
                                       **solved.options[k])))
        except NotDifferentiable as exc:
            status[k] = str(exc)
    for k, sens in per:
        _put(sens, np.flatnonzero(cs.support[k]), k, wrt, D, V, S)
        status[k] = "ok"
    return CycleSensitivity(method=spec.name, legs=tuple(cs.legs), derivatives=D, value_gradient=V,
                            status=status, backend="batch" if use_batch else "per-sample",
                            per_sample=handed, valid_step=S)


def _put(sens, legs, k, wrt, D, V, S) -> None:
    """Sample k's :class:`Sensitivity` (over its contacts, the legs ``legs``) into the
    leg-indexed arrays D, V (derivatives, value gradients) and S (valid steps)."""
    for w in wrt:
        D[w][k] = 0.0
        V[w][k] = 0.0
        d, v = sens.derivatives[w], sens.value_gradient[w]
        r = sens.valid_step.get(w)             # None for a closed form: no active set
        S[w][k] = np.inf if r is not None else np.nan
        if w == "load":
            D[w][k, legs] = d
            V[w][k] = v
            if r is not None:
                S[w][k] = r
        else:
            idx = (legs, np.arange(3), legs) + ((np.arange(d.shape[3]),) if d.ndim == 4 else ())
            D[w][k][np.ix_(*idx)] = d
            V[w][k][legs] = v
            if r is not None:
                S[w][k][legs] = r


def _on_legs(name: str, support: np.ndarray) -> np.ndarray:
    """Where a leg-indexed parameter belongs to a leg in contact ((T,) + its leg shape)."""
    if name == "load":
        return np.ones((support.shape[0], 6), dtype=bool)
    return support[:, :, None] if name == "positions" else support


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
        from ..cycle import _as_cycle
        from ..registry import get_method

        self.spec = get_method(method)
        self.cs, self.method, self.base = cs, method, dict(options)
        self._raw = _as_cycle(cycle)[0]              # indexable; an array batch stays lazy
        self._memo: dict[int, Any] = {}
        self._first = None
        self.blend = dict(cs.blend)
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
            from ..solve import solve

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
