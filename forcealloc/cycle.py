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
    that were swinging carry zero force), for ``jung_baek_opt`` (f⁻ of eqs. 8, 12) and the QP
    continuity weight ``w_c``.  The first sample's "previous" is its own solution without the
    continuity terms.
``"auto"`` (default) — ``"delta"`` when the cycle asks for it (``GaitCycle.blend``), plus
    ``"previous"`` when the method uses it (``jung_baek_opt``, or ``w_c`` given).
``"none"`` — every sample on its own.

Every sample is returned with its own status — nothing is dropped; forces of swinging legs
are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .errors import ProblemError
from .gaits import GaitCycle
from .solution import Solution
from .solve import solve
from .stance import Stance

__all__ = ["CycleSolution", "solve_cycle"]

_CONTINUITY_OPTIONS = {"w_c", "epsilon"}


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
    solutions:
        The per-sample :class:`~forcealloc.Solution` objects.
    times, legs, support:
        As in the cycle (for a plain list of stances: legs are contact positions).
    method, continuity:
        What was solved, and how consecutive samples were coupled.
    """

    forces: np.ndarray
    status: np.ndarray
    solutions: tuple[Solution, ...]
    times: np.ndarray
    legs: tuple[str, ...]
    support: np.ndarray
    method: str
    continuity: str
    extras: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.solutions)

    @property
    def ok(self) -> bool:
        """True when every sample is optimal."""
        return bool(np.all(self.status == "optimal"))

    @property
    def objective(self) -> np.ndarray:
        return np.array([s.objective for s in self.solutions])

    @property
    def friction_ratio(self) -> np.ndarray:
        """(T, L) ‖f_t‖/f_n per leg (NaN where not in contact)."""
        out = np.full(self.support.shape, np.nan)
        for k, s in enumerate(self.solutions):
            out[k, np.flatnonzero(self.support[k])] = s.friction_ratio
        return out

    @property
    def required_mu(self) -> float:
        r = self.friction_ratio
        return float(np.nanmax(r)) if np.any(np.isfinite(r)) else math.nan

    def to_frame(self):
        """Long-form DataFrame: one row per (sample, leg in contact)."""
        import pandas as pd

        rows = []
        for k, s in enumerate(self.solutions):
            legs = np.flatnonzero(self.support[k])
            local = s.stance.local_forces(s.forces) if s.stance is not None else None
            for j, leg in enumerate(legs):
                f = self.forces[k, leg]
                rows.append({
                    "sample": k, "time": float(self.times[k]), "leg": self.legs[leg],
                    "fx": f[0], "fy": f[1], "fz": f[2],
                    "fn": float(local[j, 2]) if local is not None else math.nan,
                    "friction_ratio": float(s.friction_ratio[j]),
                    "fixed": bool(s.stance is not None and s.stance.fixed and j in s.stance.fixed),
                    "status": s.status, "objective": s.objective, "method": self.method,
                    "solver": s.solver, "solve_time": s.solve_time, "wall_time": s.wall_time,
                    "residual": s.residual,
                })
        return pd.DataFrame(rows)


def _as_cycle(cycle) -> tuple[list[Stance], np.ndarray, tuple[str, ...], np.ndarray, GaitCycle | None]:
    if isinstance(cycle, GaitCycle):
        return list(cycle.stances), cycle.times, cycle.legs, cycle.support, cycle
    try:
        stances = list(cycle)
    except TypeError as exc:
        raise ProblemError("solve_cycle() takes a GaitCycle or a sequence of Stances") from exc
    if not stances or not all(isinstance(s, Stance) for s in stances):
        raise ProblemError("solve_cycle() takes a GaitCycle or a non-empty sequence of fa.Stance")
    n = max(s.n for s in stances)
    times = np.array([s.time if s.time is not None else k for k, s in enumerate(stances)], dtype=float)
    support = np.zeros((len(stances), n), dtype=bool)
    for k, s in enumerate(stances):
        support[k, :s.n] = True
    return stances, times, tuple(f"c{i}" for i in range(n)), support, None


def _delta_fixed(cycle: GaitCycle, method: str, solver, options) -> dict[int, tuple[int, np.ndarray]]:
    """{sample: (leg, imposed force)} of Chen's δ(t) blend for the cycle (see module doc)."""
    T = cycle.period
    lifts = sorted((e.time, e.leg) for e in cycle.events if e.kind == "lift-off")
    out: dict[int, tuple[int, np.ndarray]] = {}
    for e in cycle.events:
        if e.kind != "touch-down":
            continue
        t_j, j = e.time, e.leg
        later = [(t, k) for t, k in lifts if t > t_j + 1e-12] or [(t + T, k) for t, k in lifts]
        t_k, k = min(later)
        mask = np.ones(len(cycle.legs), dtype=bool)
        mask[k] = False
        target = cycle.stance_at(t_k, mask)
        sol = solve(target, method=method, solver=solver, diagnose=False, **options)
        legs = list(np.flatnonzero(mask))
        f_target = sol.forces[legs.index(j)] if sol.status == "optimal" else np.full(3, np.nan)
        for s_idx, t in enumerate(cycle.times):
            # the window [t_j, t_k), also when it wraps past the end of the cycle
            for shift in (0.0, T):
                tt = t + shift
                if t_j - 1e-12 <= tt < t_k - 1e-12 and cycle.support[s_idx, j]:
                    delta = (tt - t_j) / (t_k - t_j)
                    out[s_idx] = (j, delta * f_target)
    return out


def solve_cycle(cycle: GaitCycle | Sequence[Stance], method: str = "socp_cone", solver: str | None = None,
                *, continuity: str = "auto", diagnose: bool = False, stop_on_failure: bool = False,
                **options) -> CycleSolution:
    """Solve every sample of a gait cycle (or a list of stances) with one method.

    Parameters
    ----------
    cycle:
        A :class:`~forcealloc.GaitCycle` or a sequence of :class:`~forcealloc.Stance`.
    method, solver, **options:
        As for :func:`forcealloc.solve`.
    continuity:
        ``"auto"``, ``"delta"``, ``"previous"``, ``"delta+previous"`` or ``"none"`` (module doc).
    diagnose:
        Passed to :func:`forcealloc.solve` (off by default: it costs a bisection per
        infeasible sample).
    stop_on_failure:
        Stop at the first sample that is not ``optimal`` (feasibility searches); the result
        then covers the samples up to and including it, and ``extras["stopped_at"]`` says where.
    """
    from .registry import get_method

    stances, times, legs, support, gc = _as_cycle(cycle)
    spec = get_method(method)
    if continuity not in ("auto", "delta", "previous", "delta+previous", "none"):
        raise ProblemError(f"continuity must be 'auto', 'delta', 'previous', 'delta+previous' or 'none', "
                           f"got {continuity!r}")
    use_prev = "previous" in continuity or (
        continuity == "auto" and (spec.name == "jung_baek_opt" or options.get("w_c", 0)))
    use_delta = "delta" in continuity or (continuity == "auto" and gc is not None and gc.blend == "delta")
    if use_delta and gc is None:
        raise ProblemError("the delta blend needs a GaitCycle (its events and stance_at)")
    fixed = _delta_fixed(gc, method, solver, options) if use_delta else {}
    Tn, L = support.shape
    forces = np.full((Tn, L, 3), np.nan)
    sols = []
    prev_leg_forces = None
    for k, s in enumerate(stances):
        contact_legs = list(np.flatnonzero(support[k]))
        if k in fixed:
            leg, f = fixed[k]
            if np.all(np.isfinite(f)):
                s = s.replace(fixed={contact_legs.index(leg): f})
        if use_prev:
            if prev_leg_forces is None:
                warm = {key: v for key, v in options.items() if key not in _CONTINUITY_OPTIONS}
                first = solve(s, method=method, solver=solver, diagnose=False, **warm)
                prev = np.nan_to_num(first.forces) if first.status == "optimal" else np.zeros((s.n, 3))
            else:
                prev = np.nan_to_num(prev_leg_forces[contact_legs])
            s = s.replace(previous=prev)
        sol = solve(s, method=method, solver=solver, diagnose=diagnose, **options)
        sols.append(sol)
        forces[k, contact_legs] = sol.forces
        prev_leg_forces = np.zeros((L, 3))
        if sol.status == "optimal":
            prev_leg_forces[contact_legs] = sol.forces
        elif k > 0:
            prev_leg_forces = np.nan_to_num(forces[k - 1])
        if stop_on_failure and sol.status != "optimal":
            break
    n = len(sols)
    extras = {"blend": {k: (legs[j], f) for k, (j, f) in fixed.items()}}
    if n < Tn:
        extras["stopped_at"] = n - 1
    return CycleSolution(
        forces=forces[:n], status=np.array([s.status for s in sols]), solutions=tuple(sols),
        times=times[:n], legs=legs, support=support[:n], method=spec.name,
        continuity="+".join([x for x, on in (("delta", use_delta), ("previous", use_prev)) if on]) or "none",
        extras=extras,
    )
