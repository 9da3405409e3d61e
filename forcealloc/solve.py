"""``forcealloc.solve``: one stance, one method, one :class:`~forcealloc.Solution`.

The method's formulation builds (or re-uses) its problem and solves it; this module does
what is common to every method: argument checks, applicability, wrapping of backend
failures, metrics, and the *truthfulness check* — an ``optimal`` claim is verified against
the method's own constraints (equilibrium, its friction model on the free contacts, normal
bounds, torque limits) to a relative tolerance of 1e-6 of the stance's force scale, and
downgraded to ``inaccurate`` with the violation in the message when it fails.

**One verdict per stance.**  The tolerance forgives a solver's last digits; it must not turn a
stance with no distribution into an ``optimal`` one.  When the forces of an ``optimal`` claim
break an inequality the method enforces by more than round-off (:data:`EXACT_RTOL` of the
force scale, e.g. a margin LP whose optimal margin is slightly negative), or the solver stopped
with ``inaccurate`` or ``error``, the stance's feasibility is decided by a certificate
(``MethodSpec.confirm_infeasible``: a verified Farkas certificate of the method's families, as
the fast path, :func:`forcealloc.required_friction` and the other methods use): proved
infeasible, the answer is ``infeasible`` (the solver's forces kept in
``extras["within_tolerance_forces"]``).  So the statuses of the fast path and of this path, and
of methods whose feasible sets nest (the inscribed pyramid inside the cone), cannot contradict
each other at the feasibility boundary (docs/conventions.md, "Statuses").
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from . import _args
from .errors import ForceAllocError, NoSolutionFound, NotApplicable, ProblemError, SolverError
from .registry import RawResult, get_method
from .solution import EXACT_RTOL, FEASIBILITY_RTOL, STATUSES, Solution, friction_ratio, violations
from .stance import Stance
from .statement import Statement

__all__ = ["solve", "solution_from_raw"]


def _check_stance(stance: Any) -> Stance:
    if not isinstance(stance, Stance):
        raise ProblemError(
            f"solve() takes an fa.Stance, got {type(stance).__name__}; "
            "build one with fa.Stance(contacts=[fa.Contact(...), ...], load=fa.Wrench(...))"
        )
    return stance


@_args.entry_point
def solve(stance: Stance, method: str = "socp_cone", solver: str | None = None,
          strict: bool = False, diagnose: bool = True, **options: Any) -> Solution:
    """Distribute the stance's load over its contacts with one registered method.

    Parameters
    ----------
    stance:
        The :class:`~forcealloc.Stance`.
    method:
        Registry name (see :func:`forcealloc.methods`).
    solver:
        Backend solver (e.g. ``"CLARABEL"``, ``"OSQP"``, ``"HIGHS"``); the method's default
        when None.
    strict:
        Raise :class:`~forcealloc.NoSolutionFound` (carrying stance and solution) unless the
        status is ``optimal``; backend failures raise :class:`~forcealloc.SolverError`.
    diagnose:
        On an ``infeasible`` friction-constrained solve, compute the friction the stance
        would need (:func:`forcealloc.required_friction`) and put it in the message and in
        ``extras["required_friction"]``.
    **options:
        Method options (see each method's docstring / ``fa.methods()``).

    Returns
    -------
    Solution
        Never None.  A failed solve has a non-``optimal`` status and a message saying why.

    Examples
    --------
    >>> import forcealloc as fa
    >>> feet = [(-0.3, 0.2, -0.243), (0.3, 0.2, -0.243), (-0.3, -0.2, -0.243), (0.3, -0.2, -0.243)]
    >>> stance = fa.Stance(contacts=[fa.Contact(p, mu=0.5) for p in feet],
    ...                    load=fa.Wrench(force=(10, 0, -250)))
    >>> sol = fa.solve(stance, method="socp_cone")
    >>> sol.status
    'optimal'
    >>> sol.forces.round(1) + 0.0    # the push shared equally, more load on the front feet
    array([[-2.5,  0. , 60.5],
           [-2.5,  0. , 64.5],
           [-2.5,  0. , 60.5],
           [-2.5,  0. , 64.5]])
    >>> round(sol.required_mu, 4), sol.residual < 1e-9
    (0.0413, True)
    """
    t0 = time.perf_counter()
    _check_stance(stance)
    spec = get_method(method)
    solver, flags = _args.method_call(spec, solver, options, "solve", strict=strict, diagnose=diagnose)
    strict, diagnose = flags["strict"], flags["diagnose"]
    if spec.level_ground_only and not stance.is_level:
        tilted = [stance.names[i] for i, c in enumerate(stance.contacts) if not c.is_level]
        from .registry import method_names

        others = [m for m in method_names() if not get_method(m).level_ground_only]
        raise NotApplicable(
            f"method {spec.name!r} is defined for level ground (normals +z) only; contacts "
            f"{', '.join(tilted)} have tilted normals — use one of {', '.join(others)}"
        )
    refuse_inapplicable(spec, options, [stance])
    if len(stance.free) < spec.min_contacts:
        raise NotApplicable(
            f"method {spec.name!r} needs at least {spec.min_contacts} free contacts, the stance "
            f"has {len(stance.free)}"
        )
    solver_name = solver or spec.default_solver or "closed-form"
    try:
        raw = spec.solve(stance, solver, dict(options))
    except (ProblemError, NotApplicable):
        raise
    except SolverError as exc:
        if strict:
            raise
        raw = RawResult(None, "error", math.nan, str(solver_name), message=str(exc))
    except ForceAllocError:
        raise
    except Exception as exc:  # never leak a backend exception unwrapped
        if strict:
            raise SolverError(f"{spec.name} failed: {type(exc).__name__}: {exc}") from exc
        raw = RawResult(None, "error", math.nan, str(solver_name),
                        message=f"{type(exc).__name__}: {exc}")
    return solution_from_raw(stance, spec, raw, t0, strict=strict, diagnose=diagnose,
                             options=options)


def _physical_notes(stance: Stance, forces: np.ndarray, families: set[str]) -> str:
    """'friction: slipping at leg 2 (ratio 0.7 > mu 0.5); normal-force bounds: ...' notes for
    the violated constraint families among ``families``."""
    L = stance.local_forces(forces)
    names = stance.names
    tol = 1e-9 * stance.scale()
    notes = []
    if "friction" in families:
        ratio = friction_ratio(stance, forces)
        slip = [f"{names[i]} (ratio {ratio[i]:.3g} > mu {stance.mu[i]:.3g})"
                for i in stance.free if ratio[i] > stance.mu[i] * (1 + 1e-9)]
        if slip:
            notes.append("friction: slipping at " + ", ".join(slip))
    out = []
    if "normal_min" in families:
        out += [f"{names[i]} ({L[i, 2]:.4g} N < fz_min {stance.contacts[i].fz_min:.4g} N)"
                for i in stance.free if L[i, 2] < stance.contacts[i].fz_min - tol]
    if "normal_max" in families:
        out += [f"{names[i]} ({L[i, 2]:.4g} N > fz_max {stance.contacts[i].fz_max:.4g} N)"
                for i in stance.free if L[i, 2] > stance.contacts[i].fz_max + tol]
    if out:
        notes.append("normal-force bounds: " + ", ".join(out))
    if "torque" in families:
        tq = [names[i] for i, (c, t) in enumerate(zip(stance.contacts, stance.torques(forces)))
              if i in stance.free and t is not None and c.tau_max is not None
              and np.any(np.abs(t) > c.tau_max * (1 + 1e-9))]
        if tq:
            notes.append("torque limits: exceeded at " + ", ".join(tq))
    return "; ".join(notes)


def _confirm_infeasible(stance: Stance, spec, options, extras) -> tuple[str, str]:
    """(status, note) for an ``infeasible`` answer of ``spec``'s solver (MethodSpec docs)."""
    how = spec.confirm_infeasible
    if how is None:
        return "infeasible", ""
    try:
        if callable(how):
            verdict, by = how(stance, options), "the method's own feasibility check"
        elif how == "families" and spec.friction.conic and spec.equilibrium == "exact":
            from .friction import feasibility

            f = feasibility(stance, cone=spec.friction)
            verdict, by = f.status, f.how
            if f.status == "feasible":
                extras["feasible_forces"] = f.forces
        else:
            # nothing can decide this method's feasible set: an unproved verdict stays unproved
            verdict, by = "unknown", (f"no certificate exists for the families of "
                                      f"{spec.name!r} (friction model {spec.friction.name!r}, "
                                      f"{spec.equilibrium} equilibrium); give its MethodSpec a "
                                      "confirm_infeasible callable")
    except ForceAllocError as exc:        # the confirmation itself could not run
        verdict, by = "unknown", f"{type(exc).__name__}: {exc}"
    if verdict == "infeasible":
        extras["certified"] = f"infeasible: {by}"
        return "infeasible", ""
    if verdict == "feasible":
        return "inaccurate", ("the solver reported infeasible, but a distribution satisfying every "
                              f"constraint of the method exists (found by {by}, in "
                              "extras['feasible_forces'] where available); try another solver")
    return "inaccurate", ("the solver reported infeasible and neither a certificate nor a second "
                          f"solver confirms it ({by}); the stance is at the edge of feasibility")


def refuse_inapplicable(spec, options, stances) -> None:
    """NotApplicable, before any work, when ``spec``'s statement cannot be solved at the
    friction coefficients of ``stances``' free contacts
    (:meth:`forcealloc.Statement.not_applicable`) — for one stance and for a cycle alike."""
    st = Statement.of(spec, options)
    if not st.not_applicable(math.inf):
        return                                # no μ it cannot take: no stance is read
    batch = getattr(stances, "batch", None)   # an array batch: its arrays, no stance made
    if batch is not None:
        mu_max = float(np.max(batch.mu)) if batch.mu.size else 0.0
    else:
        mu_max = max((float(np.max(s.mu[s.free])) for s in stances if s.free), default=0.0)
    why = st.not_applicable(mu_max)
    if why:
        raise NotApplicable(f"method {spec.name!r}: {why}")


def _provable(spec) -> bool:
    """Whether ``spec``'s infeasibility can be decided by a certificate (exact equilibrium and
    a confirmation: without exact equilibrium every stance has an answer)."""
    return spec.confirm_infeasible is not None and spec.equilibrium == "exact"


def _join(message: str, note: str) -> str:
    return (message + "; " if message else "") + note if note else message


def _check_optimal(stance: Stance, spec, forces: np.ndarray, extras: dict,
                   options=None) -> tuple[str, str]:
    """(status, note) of an ``optimal`` claim: the truthfulness check against the families the
    method enforces with these options (downgraded to ``inaccurate`` with the violations), and
    notes on what the forces do physically to the families it does not enforce (a
    soft-equilibrium method's wrench error among them)."""
    status, message = "optimal", ""
    if not np.all(np.isfinite(forces)):
        return "inaccurate", "solver returned non-finite forces"
    st = Statement.of(spec, options)
    viol = st.violations(stance, forces)
    extras["violations"] = viol
    tol = FEASIBILITY_RTOL * stance.scale()
    enforced, exact = st.enforces, st.exact
    bad = st.violated(stance, forces, viol)
    if bad:
        status = "inaccurate"
        message = ("solver claimed optimal but the forces violate "
                   + ", ".join(f"{k} by {v:.3g}" for k, v in bad.items())
                   + f" (tolerance {tol:.3g}); tighten the solver tolerances or try another solver")
    # what the forces do physically (exact cone, f_n bounds, torques), whatever the method
    # enforces: methods that ignore friction or f_n >= 0 say so here instead of hiding it
    phys = violations(stance, forces, friction="cone")
    extras["physical_violations"] = phys
    ignored = {"friction", "normal_min", "normal_max", "torque"} - set(enforced)
    if phys["count"] and any(phys[k] > 0 for k in ignored):
        notes = _physical_notes(stance, forces, ignored)
        if notes:
            message = _join(message, "this method does not enforce " + notes)
    if not exact and not viol["equilibrium"] <= tol:
        message = _join(message, f"soft equilibrium: the load is tracked, not balanced — wrench "
                                 f"residual ‖A G + W‖∞ = {viol['equilibrium']:.4g}")
    return status, message


def _explain(stance: Stance, spec, status: str, raw: RawResult, extras: dict, diagnose: bool) -> str:
    """The message of a failed solve that did not bring one (and, for an infeasible friction
    problem with ``diagnose``, the friction it would need)."""
    if status == "infeasible":
        message = f"no force distribution satisfies the {spec.name} constraints"
        if diagnose and spec.friction.conic and spec.confirm_infeasible == "families":
            from .friction import required_friction

            try:
                req = required_friction(stance, cone=spec.friction)
            except ForceAllocError:  # pragma: no cover - diagnosis must never mask the result
                req = None
            if req is not None:
                extras["required_friction"] = req
                message += "; " + req.explain()
        return message
    if status == "unbounded":
        return "the objective is unbounded (internal forces can grow without limit; bound fz_max)"
    if status in ("inaccurate", "error"):
        why = extras.get("cvxpy_status", status)
        return (f"{raw.solver} stopped without reaching its tolerances (status {why!r}); the "
                "forces, where given, are its last iterate, not a certified optimum")
    return ""


def solution_from_raw(stance: Stance, spec, raw: RawResult, t0: float, *, strict: bool = False,
                      diagnose: bool = False, options=None) -> Solution:
    """The :class:`~forcealloc.Solution` of a method's :class:`~forcealloc.registry.RawResult`:
    the truthfulness check of an ``optimal`` claim, the confirmation of an ``infeasible`` one
    (``MethodSpec.confirm_infeasible``), the physical notes, the diagnosis and the metrics —
    everything :func:`solve` does after the method ran (``solve_cycle``'s fast path builds its
    per-sample Solutions through it too).  ``t0``: when the work started
    (``time.perf_counter()``), for ``wall_time``."""
    status = raw.status if raw.status in STATUSES else "error"
    message = raw.message
    extras = dict(raw.extras)
    if raw.certified and status == "infeasible":
        extras["certified"] = raw.certified
    if status == "infeasible" and not extras.get("certified"):
        status, note = _confirm_infeasible(stance, spec, dict(options or {}), extras)
        message = _join(message, note)
    elif status in ("inaccurate", "error") and _provable(spec):
        # a solver that stopped short (IPOPT at its iteration limit, OSQP's numerical error) on
        # a problem whose infeasibility can be proved: one verdict, the proved one, instead of
        # "inaccurate" where a certificate says there is no distribution at all
        proved, _ = _confirm_infeasible(stance, spec, dict(options or {}), extras)
        if proved == "infeasible":
            status = "infeasible"
            message = _join(message, f"{raw.solver} stopped short (status {raw.status!r}), and "
                                     f"the stance is infeasible ({extras['certified']})")
    stopped_short = raw.status != "optimal" and status == "infeasible"   # its iterate is no answer
    forces = (np.full((stance.n, 3), np.nan) if raw.forces is None or stopped_short
              else np.asarray(raw.forces, dtype=float).reshape(stance.n, 3))
    if status == "optimal":
        status, note = _check_optimal(stance, spec, forces, extras, options)
        message = _join(message, note)
    # equilibrium or an enforced inequality broken beyond round-off, within the tolerance
    inexact = (Statement.of(spec, options).violated(stance, forces, extras["violations"],
                                                    rtol=EXACT_RTOL)
               if status == "optimal" and _provable(spec) else {})
    if inexact:
        proved, _ = _confirm_infeasible(stance, spec, dict(options or {}), extras)
        if proved == "infeasible":
            extras["within_tolerance_forces"] = forces
            fam = max(inexact, key=inexact.get)
            status, message = "infeasible", _join(message, (
                f"the solver's forces break {fam} by {inexact[fam]:.3g} — within its tolerance, but "
                f"no distribution satisfies the constraints exactly ({extras['certified']}); "
                "they are in extras['within_tolerance_forces']"))
            forces = np.full((stance.n, 3), np.nan)
    if not message:
        message = _explain(stance, spec, status, raw, extras, diagnose)
    sol = Solution(
        forces=forces,
        status=status,  # type: ignore[arg-type]
        objective=float(raw.objective) if raw.objective is not None else math.nan,
        method=spec.name,
        solver=raw.solver,
        solve_time=float(raw.solve_time) if raw.solve_time is not None else math.nan,
        wall_time=time.perf_counter() - t0,
        residual=stance.residual(forces),
        friction_ratio=friction_ratio(stance, forces),
        message=message,
        extras=extras,
        stance=stance,
    )
    if strict and status != "optimal":
        raise NoSolutionFound(f"{spec.name}: status {status}: {message}", stance=stance, solution=sol)
    return sol
