"""The result of :func:`forcealloc.solve_cycle`: :class:`CycleSolution`, every sample's
forces and status as arrays, the cycle's metrics computed from them (friction ratios, normal
forces, residuals, violation counts, a long-form DataFrame), and the per-sample
:class:`~forcealloc.Solution` objects built on first access.  Kept apart from the solving
(:mod:`forcealloc.cycle`) so that reading a result needs none of it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .solution import Solution
from .stance import _Frozen, freeze_arrays

if TYPE_CHECKING:  # pragma: no cover - annotations only
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["CycleSolution"]


@dataclass(frozen=True, eq=False)
class CycleSolution:
    """Result of :func:`solve_cycle`.

    Attributes
    ----------
    forces:
        (T, L, 3) forces per sample and leg, body frame; NaN for legs not in contact (and for
        samples whose solve failed).
    status:
        (T,) status per sample.
    times, legs, support:
        As in the cycle (for a plain list of stances: legs are contact positions).
    method, continuity:
        What was solved, and how consecutive samples were coupled.
    objective, solve_time, wall_time:
        (T,) per sample: the method's objective, the solver-reported time and the wall time
        [s] (on the fast path, the batch's wall time shared out over its samples).
    backend:
        ``"cvxpy"`` or ``"fast"`` (the module docstring).
    fallback:
        The samples the fast path handed to the declarative path (it could not certify them).
    fast_path_skipped:
        With ``backend="auto"`` on the declarative path: why the fast path did not run.
    stopped_at:
        With ``stop_on_failure``: the sample it stopped at (None when it ran to the end).
    blend:
        {sample: (leg, force)} — the legs Chen's δ blend fixed, and their forces.
    extras:
        The same four under their names (``extras["fallback"]``, …), for code written before
        they were fields; nothing is read from it.
    solvers:
        (T,) the solver that produced each sample.
    solutions:
        The per-sample :class:`~forcealloc.Solution` objects (built on first access on the
        fast path).  ``friction_ratio``, ``required_mu``, ``normal_forces``, ``residuals``,
        ``violation_counts`` and ``to_frame`` are computed from arrays and never build them.
    """

    forces: np.ndarray
    status: np.ndarray
    times: np.ndarray
    legs: tuple[str, ...]
    support: np.ndarray
    method: str
    continuity: str
    objective: np.ndarray
    solve_time: np.ndarray
    wall_time: np.ndarray
    backend: str = "cvxpy"
    extras: dict[str, Any] = field(default_factory=dict)
    solvers: np.ndarray | None = None
    fallback: tuple[int, ...] = ()
    fast_path_skipped: str = ""
    stopped_at: int | None = None
    blend: dict[int, tuple[str, np.ndarray]] = field(default_factory=dict)
    _items: Any = field(default=(), repr=False)   # Solutions, or a function building them
    _arrays: Any = field(default=None, repr=False)  # _StanceArrays, or a function making it

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)        # read-only from birth, not only after a pickle

    def __len__(self) -> int:
        return len(self.status)

    def __getitem__(self, k: int | slice) -> "Solution | tuple[Solution, ...]":
        """The :class:`~forcealloc.Solution` of sample ``k`` (negative counts from the end; a
        slice gives a tuple)."""
        if isinstance(k, slice):
            return self.solutions[k]
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
            raise TypeError(f"a CycleSolution is indexed by sample number (int) or slice, got "
                            f"{type(k).__name__}; the arrays (forces, status, …) take any index")
        n = len(self)
        if not -n <= k < n:
            raise IndexError(f"sample {k} of a cycle of {n} samples")
        return self.solutions[int(k)]

    def __iter__(self):
        """The per-sample :class:`~forcealloc.Solution` objects, in sample order."""
        return iter(self.solutions)

    def plot(self, **kw: Any) -> Figure:
        """Normal forces and friction ratios over the cycle (:func:`forcealloc.plot.plot_cycle`)."""
        from .plot import plot_cycle

        return plot_cycle(self, **kw)

    def __repr__(self) -> str:
        from ._display import status_counts

        return (f"CycleSolution({self.method}: {len(self)} samples — {status_counts(self.status)}; "
                f"backend {self.backend}, continuity {self.continuity}, required_mu "
                f"{self.required_mu:.4g})")

    def _repr_html_(self) -> str:
        from ._display import html_table, status_counts

        return html_table(f"CycleSolution: {self.method}", [
            ("samples", len(self)), ("statuses", status_counts(self.status)),
            ("legs", ", ".join(self.legs)), ("backend", self.backend),
            ("continuity", self.continuity), ("required μ", f"{self.required_mu:.4g}"),
            ("fallback samples", len(self.fallback))])

    def __getstate__(self):
        # a fast-path result builds its Solutions lazily from batch data that need not pickle:
        # a copy carries the Solutions themselves
        state = dict(self.__dict__)
        state["_items"] = self.solutions
        state["_arrays"] = self.stance_arrays
        state.pop("_solutions", None)
        state.pop("_stance_arrays", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        freeze_arrays(self)

    @property
    def solutions(self) -> tuple[Solution, ...]:
        """Per-sample :class:`~forcealloc.Solution` objects (built on first access on the fast path)."""
        cached = self.__dict__.get("_solutions")
        if cached is None:
            cached = self._items() if callable(self._items) else tuple(self._items)
            object.__setattr__(self, "_solutions", cached)
        return cached

    @property
    def ok(self) -> bool:
        """True when every sample is optimal."""
        return bool(np.all(self.status == "optimal"))

    @property
    def stance_arrays(self) -> "_StanceArrays":
        """What the array metrics read of the stances, per sample and leg (made once)."""
        cached = self.__dict__.get("_stance_arrays")
        if cached is None:
            a = self._arrays
            cached = a() if callable(a) else a
            object.__setattr__(self, "_stance_arrays", cached)
        return cached

    def _local(self) -> np.ndarray:
        """(T, L, 3) forces in the contact frames (f_t1, f_t2, f_n)."""
        R = self.stance_arrays.frames
        return np.einsum("tlji,tlj->tli", R, self.forces)

    @property
    def normal_forces(self) -> np.ndarray:
        """(T, L) normal components f_n (NaN where not in contact or not solved)."""
        return self._local()[..., 2]

    @property
    def friction_ratio(self) -> np.ndarray:
        """(T, L) ‖f_t‖/f_n per leg (NaN where not in contact), the rule of
        :func:`forcealloc.solution.friction_ratio`: an unloaded foot (‖f‖ ≤ 1e-6 σ) has 0, a
        loaded one with f_n ≤ 0 has inf."""
        from .solution import FEASIBILITY_RTOL

        Lf = self._local()
        ft, fn = np.hypot(Lf[..., 0], Lf[..., 1]), Lf[..., 2]
        unloaded = np.hypot(ft, fn) <= FEASIBILITY_RTOL * self.stance_arrays.scale[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(fn > 0, ft / np.where(fn > 0, fn, 1.0), np.inf)
        r = np.where(unloaded, 0.0, r)
        return np.where(np.isnan(ft) | np.isnan(fn) | ~self.support, np.nan, r)

    @property
    def required_mu(self) -> float:
        """Largest friction ratio over the cycle's loaded feet (NaN when nothing is known)."""
        r = self.friction_ratio
        return float(np.nanmax(r)) if np.any(np.isfinite(r)) else math.nan

    @property
    def residuals(self) -> np.ndarray:
        """(T,) equilibrium residual ‖A G + W‖∞ per sample (NaN where not solved)."""
        a = self.stance_arrays
        F = np.where(self.support[..., None], self.forces, 0.0)
        bad = np.any(np.isnan(self.forces) & self.support[..., None], axis=(1, 2))
        F = np.nan_to_num(F)
        r = np.concatenate([F.sum(axis=1), np.cross(a.positions, F).sum(axis=1)], axis=1) + a.wrench
        return np.where(bad, np.nan, np.abs(r).max(axis=1))

    @property
    def violation_counts(self) -> np.ndarray:
        """(T,) (foot, family) pairs violated by more than 1e-9 σ — the exact cone at the
        stance's μ, the normal bounds and the torque limits (the ``count`` of
        :func:`forcealloc.solution.violations`, ``physical_violations`` of a Solution)."""
        a = self.stance_arrays
        Lf = self._local()
        ft, fn = np.hypot(Lf[..., 0], Lf[..., 1]), Lf[..., 2]
        tol = 1e-9 * a.scale[:, None]
        with np.errstate(invalid="ignore"):
            fam = [ft - a.mu * fn,
                   np.where(np.isfinite(a.fz_min), a.fz_min - fn, -np.inf),
                   np.where(np.isfinite(a.fz_max), fn - a.fz_max, -np.inf)]
            tq = np.full(self.support.shape, -np.inf)
            if a.tq_sample.size:
                f = self.forces[a.tq_sample, a.tq_leg]
                v = np.abs(np.einsum("kj,kj->k", a.tq_T, f)) - a.tq_tau
                np.maximum.at(tq, (a.tq_sample, a.tq_leg), np.nan_to_num(v, nan=-np.inf))
            fam.append(tq)
            count = sum(((v > tol) & self.support).sum(axis=1) for v in fam)
        return count

    def to_frame(self) -> pd.DataFrame:
        """Long-form DataFrame: one row per (sample, leg in contact)."""
        import pandas as pd

        k, leg = np.nonzero(self.support)
        f = self.forces[k, leg]
        fixed = self.stance_arrays.fixed[k, leg]
        solvers = self.solvers if self.solvers is not None else np.array([s.solver for s in self.solutions])
        res = self.residuals
        return pd.DataFrame({
            "sample": k, "time": self.times[k].astype(float), "leg": np.asarray(self.legs, dtype=object)[leg],
            "fx": f[:, 0], "fy": f[:, 1], "fz": f[:, 2], "fn": self.normal_forces[k, leg],
            "friction_ratio": self.friction_ratio[k, leg], "fixed": fixed.astype(bool),
            "status": self.status[k], "objective": self.objective[k], "method": self.method,
            "solver": solvers[k], "solve_time": self.solve_time[k], "wall_time": self.wall_time[k],
            "residual": res[k],
        })


@dataclass(frozen=True)
class _StanceArrays(_Frozen):
    """The stances of a cycle as (T, L, …) arrays per sample and leg (NaN / 0 where a leg is
    not in contact): what CycleSolution's array metrics read."""

    frames: np.ndarray      # (T, L, 3, 3)
    positions: np.ndarray   # (T, L, 3)
    mu: np.ndarray          # (T, L)
    fz_min: np.ndarray      # (T, L)
    fz_max: np.ndarray      # (T, L)
    wrench: np.ndarray      # (T, 6)
    scale: np.ndarray       # (T,)
    fixed: np.ndarray       # (T, L) bool
    tq_sample: np.ndarray   # (K,) torque-limit rows: sample, leg, T row (3,), limit
    tq_leg: np.ndarray
    tq_T: np.ndarray        # (K, 3)
    tq_tau: np.ndarray      # (K,)

    def __post_init__(self) -> None:
        freeze_arrays(self)


def _stance_arrays(stances, support: np.ndarray) -> _StanceArrays:
    """:class:`_StanceArrays` of the samples (an array batch's own arrays where it has them)."""
    T, L = support.shape
    batch = getattr(stances, "batch", None)
    if batch is not None and batch.B == T:
        K = batch.torque_row.size
        return _StanceArrays(batch.frames, batch.positions, batch.mu, batch.fz_min, batch.fz_max,
                             batch.load, batch.sigma, np.zeros((T, L), bool),
                             np.repeat(np.arange(T), K), np.tile(batch.torque_row, T),
                             batch.torque_map.reshape(-1, 3), batch.tau_max.reshape(-1))
    R = np.full((T, L, 3, 3), np.nan)
    P = np.zeros((T, L, 3))
    mu, lo, hi = np.full((T, L), np.nan), np.full((T, L), -np.inf), np.full((T, L), np.inf)
    W, sc, fixed = np.zeros((T, 6)), np.ones(T), np.zeros((T, L), bool)
    ts, tl, tT, tt = [], [], [], []
    for k in range(T):
        s = stances[k]
        legs = np.flatnonzero(support[k])
        R[k, legs], P[k, legs], mu[k, legs] = s.frames, s.positions, s.mu
        lo[k, legs] = [c.fz_min for c in s.contacts]
        hi[k, legs] = [c.fz_max for c in s.contacts]
        W[k], sc[k] = s.wrench, s.scale()
        if s.fixed:
            fixed[k, legs[list(s.fixed)]] = True
        for j, c in enumerate(s.contacts):
            if c.torque_map is not None and c.tau_max is not None:
                keep = np.isfinite(c.tau_max)
                ts += [k] * int(keep.sum())
                tl += [legs[j]] * int(keep.sum())
                tT.append(c.torque_map[keep])
                tt.append(c.tau_max[keep])
    return _StanceArrays(R, P, mu, lo, hi, W, sc, fixed, np.array(ts, dtype=int),
                         np.array(tl, dtype=int), np.vstack(tT) if tT else np.zeros((0, 3)),
                         np.concatenate(tt) if tt else np.zeros(0))
