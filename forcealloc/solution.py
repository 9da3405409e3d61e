"""The result of a solve, and the per-sample metrics every method is measured by.

A :class:`Solution` is returned by :func:`forcealloc.solve` whatever happens: a failed solve
has a status other than ``"optimal"``, NaN forces where nothing trustworthy is known, and a
message that says why.  Metrics (friction ratios, violations, residual) are computed here,
from the forces alone, identically for every method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from .friction_models import FrictionModel, friction_model
from .stance import Stance, _Frozen, freeze_arrays

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Solution", "STATUSES", "friction_ratio", "violations"]

Status = Literal["optimal", "infeasible", "unbounded", "inaccurate", "error"]
STATUSES: tuple[str, ...] = ("optimal", "infeasible", "unbounded", "inaccurate", "error")

#: Relative tolerance (of the stance's force scale) within which an optimum must satisfy
#: its constraints before it is reported as ``optimal``.
FEASIBILITY_RTOL = 1e-6
#: Violations below this (relative to the force scale) are round-off; an ``optimal`` claim whose
#: forces break equilibrium or an enforced inequality by more (still within FEASIBILITY_RTOL) is
#: confirmed by a certificate before it is reported (:mod:`forcealloc.solve`, "One verdict").
#: It is the resolution of the certificates themselves
#: (:data:`forcealloc.conic.certify.BACKWARD_RTOL`): a stance infeasible by more has a proof.
EXACT_RTOL = 1e-12


def friction_ratio(stance: Stance, forces: np.ndarray) -> np.ndarray:
    """(n,) ‖f_t‖ / f_n per contact.

    A contact carrying no more than the truthfulness tolerance (``FEASIBILITY_RTOL`` × the
    stance's force scale, i.e. numerically nothing) is *unloaded* and has ratio 0 — the
    ratio of two numerical zeros is noise, not a friction need (the same rule as
    :func:`forcealloc.required_friction`).  A loaded contact whose normal force is ≤ 0 has
    ratio +inf (no friction coefficient holds it).  NaN forces give NaN.
    """
    L = stance.local_forces(forces)
    ft = np.hypot(L[:, 0], L[:, 1])
    fn = L[:, 2]
    unloaded = np.hypot(ft, fn) <= FEASIBILITY_RTOL * stance.scale()
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(fn > 0, ft / np.where(fn > 0, fn, 1.0), np.inf)
    r = np.where(unloaded, 0.0, r)
    return np.where(np.isnan(ft) | np.isnan(fn), np.nan, r)


def violations(stance: Stance, forces: np.ndarray, *, friction: "FrictionModel | str" = "cone",
               contacts: list[int] | None = None) -> dict[str, float]:
    """Largest violation of each constraint family by (n, 3) forces (0 when satisfied).

    Keys: ``equilibrium`` (‖A G + W‖∞, N or N·m), ``friction`` (the friction model's
    :meth:`~forcealloc.FrictionModel.violation` — cone: ‖f_t‖ − μ f_n; pyramid:
    |f_tk| − μ/√2 f_n; outer_pyramid: |f_tk| − μ f_n; N), ``normal_min``/``normal_max`` (N), ``torque`` (N·m),
    and ``count``: the number of (contact, family) pairs violated by more than 1e-9 of the
    stance's force scale.  ``friction`` is a :class:`~forcealloc.FrictionModel` or its
    registry name; ``"none"`` skips friction.  ``contacts`` restricts the
    per-contact checks (e.g. to the free contacts).
    """
    F = np.asarray(forces, dtype=float).reshape(stance.n, 3)
    idx = list(range(stance.n)) if contacts is None else list(contacts)
    L = stance.local_forces(F)
    ft1, ft2, fn = L[:, 0], L[:, 1], L[:, 2]
    mu = stance.mu
    out = {"equilibrium": stance.residual(F)}
    per: dict[str, np.ndarray] = {}
    model = friction_model(friction)
    if model.constrains:
        per["friction"] = model.violation(ft1, ft2, fn, mu)
    lo = np.array([c.fz_min for c in stance.contacts])
    hi = np.array([c.fz_max for c in stance.contacts])
    with np.errstate(invalid="ignore"):
        per["normal_min"] = np.where(np.isfinite(lo), lo - fn, -np.inf)
        per["normal_max"] = np.where(np.isfinite(hi), fn - hi, -np.inf)
    tq = np.full(stance.n, -np.inf)
    for i, (c, tau) in enumerate(zip(stance.contacts, stance.torques(F))):
        if tau is not None and c.tau_max is not None:
            tq[i] = np.max(np.abs(tau) - c.tau_max)
    per["torque"] = tq
    tol = 1e-9 * stance.scale()
    count = 0
    for k, v in per.items():
        v = v[idx] if idx else np.array([-np.inf])
        out[k] = float(max(np.max(v), 0.0)) if not np.any(np.isnan(v)) else math.nan
        count += int(np.sum(v > tol))
    out["count"] = count
    return out


@dataclass(frozen=True, eq=False)
class Solution(_Frozen):
    """Forces found by one method on one stance, with everything needed to judge them.

    Attributes
    ----------
    forces:
        (n, 3) ground reactions on the feet, body frame, contact order (NaN when unknown).
    status:
        ``"optimal" | "infeasible" | "unbounded" | "inaccurate" | "error"``.
    objective:
        The method's objective at ``forces`` in physical units (see the method's docstring),
        NaN when there is none.
    method, solver:
        Registry name and the solver that ran (``"closed-form"`` for closed forms).
    solve_time:
        Solver-reported time [s] (NaN when the solver does not report one).
    wall_time:
        Wall-clock time of the whole ``solve`` call [s].
    residual:
        ‖A G + W‖∞ [N or N·m].
    friction_ratio:
        (n,) ‖f_t‖ / f_n per contact.
    message:
        Why the status is what it is (empty when optimal and unremarkable).
    extras:
        Method-specific data (problem sizes, multipliers, the reduced variable, ...).
    stance:
        The stance solved.
    """

    forces: np.ndarray
    status: Status
    objective: float
    method: str
    solver: str
    solve_time: float
    wall_time: float
    residual: float
    friction_ratio: np.ndarray
    message: str = ""
    extras: dict[str, Any] = field(default_factory=dict)
    stance: Stance | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in ("forces", "friction_ratio"):
            a = np.array(getattr(self, name), dtype=float, copy=True)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        freeze_arrays(self)                   # the arrays in extras (multipliers, …) too

    @property
    def ok(self) -> bool:
        """True when ``status == "optimal"``."""
        return self.status == "optimal"

    @property
    def required_mu(self) -> float:
        """max over contacts of the friction ratio: the μ these forces need (NaN if unknown)."""
        r = self.friction_ratio
        return float(np.max(r)) if r.size and not np.all(np.isnan(r)) else math.nan

    @property
    def normal_forces(self) -> np.ndarray:
        """(n,) normal components f_n (along each contact normal)."""
        if self.stance is None:
            raise AttributeError("normal_forces needs the solution's stance")
        return self.stance.local_forces(self.forces)[:, 2]

    @property
    def min_normal(self) -> float:
        """Smallest normal force [N]."""
        return float(np.min(self.normal_forces))

    @property
    def torques(self) -> list[np.ndarray | None]:
        """Joint torques τ_i = T_i f_i per contact (None where there is no torque map)."""
        if self.stance is None:
            raise AttributeError("torques needs the solution's stance")
        return self.stance.torques(self.forces)

    def violations(self, friction: "FrictionModel | str" = "cone") -> dict[str, float]:
        """Constraint violations of these forces, see :func:`forcealloc.solution.violations`."""
        if self.stance is None:
            raise AttributeError("violations needs the solution's stance")
        return violations(self.stance, self.forces, friction=friction)

    def to_frame(self) -> pd.DataFrame:
        """One row per contact: ``contact`` (index), ``name``, ``fx, fy, fz`` (body frame),
        ``fn`` (along the normal), ``friction_ratio``, ``mu``, ``fixed``, and the solve's
        ``status``, ``method``, ``solver`` — the long form of
        :meth:`forcealloc.CycleSolution.to_frame` for one stance."""
        import pandas as pd

        n = self.forces.shape[0]
        st = self.stance
        fixed = set(st.fixed or {}) if st is not None else set()
        return pd.DataFrame({
            "contact": np.arange(n),
            "name": [c.name for c in st.contacts] if st is not None else [""] * n,
            "fx": self.forces[:, 0], "fy": self.forces[:, 1], "fz": self.forces[:, 2],
            "fn": self.normal_forces if st is not None else np.full(n, math.nan),
            "friction_ratio": self.friction_ratio,
            "mu": [c.mu for c in st.contacts] if st is not None else np.full(n, math.nan),
            "fixed": [k in fixed for k in range(n)],
            "status": self.status, "method": self.method, "solver": self.solver,
        })

    def __repr__(self) -> str:
        return (f"Solution({self.method} [{self.solver}]: {self.status}, objective "
                f"{self.objective:.6g}, required_mu {self.required_mu:.4g}, residual "
                f"{self.residual:.2e}, {self.forces.shape[0]} contacts)")

    def _repr_html_(self) -> str:
        from ._display import html_table

        return html_table(f"Solution: {self.method} [{self.solver}]", [
            ("status", self.status), ("objective", f"{self.objective:.6g}"),
            ("required μ", f"{self.required_mu:.4g}"), ("residual", f"{self.residual:.2e}"),
            ("forces [N]", self.forces.round(3).tolist()), ("message", self.message or "—")])

    def summary(self) -> str:
        """One line: method, status, objective, required μ, residual, time."""
        return (f"{self.method} [{self.solver}]: {self.status}, objective={self.objective:.6g}, "
                f"required_mu={self.required_mu:.4g}, residual={self.residual:.2e}, "
                f"wall={1e3 * self.wall_time:.3f} ms" + (f" ({self.message})" if self.message else ""))
