r"""The shared problem as one value: :class:`Statement` — a friction model, an objective, the
constraint families enforced and how equilibrium holds — and its emitters to every form the
toolkit solves, checks or differentiates.

The standard problem of docs/conventions.md ("Methods") over the free contact forces
G = [f_1; …; f_n]:

.. code-block:: text

    minimise    ½ GᵀQG + pᵀG (+ ½ w_c ‖G − G_prev‖²)       objective QUADRATIC
      or        maximise s                                  objective MARGIN (LP)
    subject to  A G + W̃ = 0                                 equilibrium (Chen et al. 2000, eq. 1)
                friction model rows of every free contact   (its module: forcealloc.friction_models;
                                                             MARGIN: every face tightened by s ≥ 0)
                fz_minᵢ ≤ nᵢ·fᵢ ≤ fz_maxᵢ                   normal bounds (Chen eq. 4)
                −τ_max ≤ Tᵢ fᵢ ≤ τ_max                       torque limits (Chen eq. 3)

A method that solves this problem declares its statement (``MethodSpec.statement``, e.g.
``socp_cone``'s ``Statement(EXACT_CONE)``, ``lp_pyramid``'s ``Statement(INSCRIBED_PYRAMID,
Objective.MARGIN)``); any method has one for checking (:meth:`Statement.of`: its friction model,
the families it enforces with the options given, its equilibrium).  Every reader asks the
statement, never restates the problem:

======================  ===========================================================================
:meth:`Statement.rows`  the numeric rows of a batch (:mod:`forcealloc.conic.build`)
:meth:`~Statement.solve_batch`  the fast path (:func:`forcealloc.conic.dispatch.solve_batch`)
:meth:`~Statement.shape`        the cached CVXPY problem's structure (:mod:`forcealloc.declarative`)
:meth:`~Statement.solve_stance` one stance through CVXPY (the declarative path)
:meth:`~Statement.program`      the problem in CasADi symbols of θ, for the KKT derivatives
                                (:mod:`forcealloc.sensitivity`)
:meth:`~Statement.violated`     the truthfulness check of :func:`forcealloc.solve`
:meth:`~Statement.verify`       the same check on a batch (the fast path's answers)
======================  ===========================================================================

Each backend's own vocabulary for the objective (``"quad"`` in the CVXPY and fast-path
statements, ``"quadratic"`` in the symbolic one) is this module's business alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from .errors import ProblemError
from .friction_models import FrictionModel, friction_model
from .registry import FAMILIES, Choice, Equilibrium, Family
from .solution import FEASIBILITY_RTOL, violations

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from .batch import BatchResult, StanceBatch
    from .conic.build import Rows
    from .conic.dispatch import Settings
    from .declarative import Shape
    from .registry import MethodSpec, RawResult
    from .sensitivity.program import Program
    from .stance import Stance

__all__ = ["Statement", "Objective"]


class Objective(Choice):
    """What a :class:`Statement` optimises."""

    #: ½GᵀQG + pᵀG (+ ½w_c‖G − G_prev‖²), options ``Q``, ``p``, ``w_c`` (forcealloc.objective).
    QUADRATIC = "quadratic"
    #: max s ≥ 0 with every friction face tightened by s (an LP: polyhedral models only).
    MARGIN = "margin"


#: The objective's name in the CVXPY and fast-path statements.
_NUMERIC = {Objective.QUADRATIC: "quad", Objective.MARGIN: "margin"}

#: The largest friction coefficient the margin objective is solved at.  Its margin is measured
#: in newtons on the rows as written, (μ/δ) n·f − d·f_t ≥ s: beyond this the margin is ~1e9 ×
#: the load, the rows' coefficients span as much, and HiGHS and the compiled simplex end in
#: errors or unsound certificates (Chen's crawl at μ = 1e18: 3 of 12 samples "infeasible"
#: where the pyramid QP solves all 12) — refused instead (docs/conventions.md, "Input numbers").
MARGIN_MU_MAX = 1e9


@dataclass(frozen=True)
class Statement:
    """The shared problem (module docstring) with one friction model and objective.

    Attributes
    ----------
    friction:
        A :class:`~forcealloc.FrictionModel` or its registry name (stored as the model).
    objective:
        An :class:`Objective` or its value (``"quadratic"``, ``"margin"``).
    enforces:
        The constraint families besides equilibrium (default all four; a check reads only
        these).
    equilibrium:
        ``"exact"`` (a constraint, checked) or ``"soft"`` (a penalty: not checked).

    Examples
    --------
    >>> import forcealloc as fa
    >>> st = fa.Statement(fa.INSCRIBED_PYRAMID, "margin")
    >>> st.objective, st.friction.name, len(st.enforces)
    (<Objective.MARGIN: 'margin'>, 'pyramid', 4)
    >>> fa.Statement.of(fa.get_method("lp_pyramid")) == st
    True
    """

    friction: FrictionModel | str
    objective: Objective | str = Objective.QUADRATIC
    enforces: tuple[Family | str, ...] = FAMILIES
    equilibrium: Equilibrium | str = Equilibrium.EXACT

    def __post_init__(self):
        try:
            model = friction_model(self.friction)
        except ProblemError as exc:
            raise ProblemError(f"Statement: friction: {exc}") from None
        object.__setattr__(self, "friction", model)
        object.__setattr__(self, "objective", Objective.parse(self.objective, "Statement: objective"))
        object.__setattr__(self, "equilibrium",
                           Equilibrium.parse(self.equilibrium, "Statement: equilibrium"))
        if isinstance(self.enforces, str):
            raise ProblemError("Statement: enforces must be a sequence of family names, e.g. "
                               f"('friction', 'torque'), got the string {self.enforces!r}")
        object.__setattr__(self, "enforces", tuple(Family.parse(f, "Statement: enforces")
                                                   for f in self.enforces))
        if self.objective is Objective.MARGIN and not (model.linear_rows and not model.cone_blocks):
            raise ProblemError(f"Statement: the friction margin is defined for polyhedral friction "
                               f"models (linear faces), not {model.name!r}")

    @classmethod
    def of(cls, spec: MethodSpec, options: Mapping[str, Any] | None = None) -> "Statement":
        """The statement a method's answers are checked against with ``options``: the one it
        declares (``MethodSpec.statement``; a method that differentiates as the shared problem,
        ``differentiable`` ``"quadratic"`` or ``"margin"``, states it with that objective) or,
        for a method with its own problem, its friction model and equilibrium; either way the families it enforces with these options
        (``MethodSpec.enforced``: a soft option's families are not checked)."""
        declared = getattr(spec, "statement", None)
        if declared is not None:
            objective = declared.objective
        elif str(spec.differentiable) in ("quadratic", "margin"):   # the shared problem, undeclared
            objective = Objective(str(spec.differentiable))
        else:
            objective = Objective.QUADRATIC
        return cls(friction=spec.friction, objective=objective, enforces=spec.enforced(options),
                   equilibrium=spec.equilibrium)

    def __repr__(self) -> str:
        families = "+".join(str(f) for f in self.enforces) or "none"
        return (f"Statement({self.friction.name}, {self.objective}, enforces={families}, "
                f"equilibrium={self.equilibrium})")

    @property
    def exact(self) -> bool:
        """True when equilibrium is a constraint (checked)."""
        return self.equilibrium is Equilibrium.EXACT

    @property
    def checked(self) -> tuple[str, ...]:
        """The families an optimum is checked against: equilibrium (when exact) and
        :attr:`enforces`."""
        return (("equilibrium",) if self.exact else ()) + tuple(str(f) for f in self.enforces)

    def not_applicable(self, mu_max: float) -> str:
        """Why this statement cannot be solved with friction coefficients up to ``mu_max``
        ('' when it can): the margin objective above :data:`MARGIN_MU_MAX`."""
        if (self.objective is Objective.MARGIN and Family.FRICTION in self.enforces
                and mu_max > MARGIN_MU_MAX):
            return (f"its friction margin is measured in newtons, (μ/√2) n·f − |t·f| ≥ s, which "
                    f"at μ = {mu_max:.3g} (above {MARGIN_MU_MAX:g}) is a number {mu_max:.0e} × the "
                    "load and no LP solver states it soundly; use qp_pyramid or socp_cone (their "
                    "rows are scaled for any μ), or a μ at most 1e9")
        return ""

    # --- emitters --------------------------------------------------------------------------
    def rows(self, batch: StanceBatch) -> Rows:
        """The numeric friction, bound and torque rows of a batch (σ-scaled; the margin
        objective's friction rows as written, the others normalised): the one constraint
        builder, :func:`forcealloc.conic.build.inequality_rows`."""
        from .conic.build import inequality_rows

        friction = self.friction if Family.FRICTION in self.enforces else None
        return inequality_rows(batch, friction, normalize=self.objective is not Objective.MARGIN)

    def solve_batch(self, batch: StanceBatch, options: Mapping[str, Any], *,
                    blocks: np.ndarray | None = None,
                    settings: Settings | None = None) -> BatchResult:
        """The fast path of a whole batch (:func:`forcealloc.conic.dispatch.solve_batch`)."""
        from .conic.dispatch import solve_batch

        return solve_batch(batch, self.friction, _NUMERIC[self.objective], options, blocks,
                           settings=settings)

    def shape(self, stance: Stance) -> Shape:
        """The structure of the stance's cached CVXPY problem (:class:`forcealloc.declarative.Shape`)."""
        from .declarative import Shape

        return Shape.of(stance, self.friction, _NUMERIC[self.objective])

    def solve_stance(self, stance: Stance, solver: str | None, options: Mapping[str, Any], *,
                     solvers: tuple[str, ...], default: str | None = None) -> RawResult:
        """One stance through CVXPY (the declarative path): the cached DPP problem of its
        :meth:`shape`, with ``solver`` (default ``default``: CLARABEL for the quadratic
        objective, HiGHS for the margin) among ``solvers``."""
        from . import declarative as D

        if self.objective is Objective.QUADRATIC:
            return D.solve_quadratic(stance, solver, options, friction=self.friction,
                                     solvers=solvers, default=default or "CLARABEL")
        name = D.cvxpy_solver_name(solver, default or "HIGHS", solvers)
        status, forces, extras = D.solve_parametric(stance, self.shape(stance), name,
                                                    options.get("solver_options"))
        return D.raw(status, forces, extras.get("s", float("nan")), name, extras)

    def program(self, stance: Stance, options: Mapping[str, Any]) -> Program:
        """The problem in CasADi symbols of θ (:func:`forcealloc.sensitivity.program.shared_program`),
        for the derivatives of its optimum through the KKT system."""
        from .sensitivity.program import shared_program

        return shared_program(stance, self.friction, str(self.objective), self.enforces, options)

    # --- checks ----------------------------------------------------------------------------
    def violations(self, stance: Stance, forces: np.ndarray) -> dict[str, float]:
        """Largest violation of every family by (n, 3) forces, the free contacts' friction
        read with this statement's model (:func:`forcealloc.solution.violations`)."""
        return violations(stance, forces, friction=self.friction, contacts=stance.free)

    def violated(self, stance: Stance, forces: np.ndarray, found: Mapping[str, float] | None = None,
                 *, rtol: float = FEASIBILITY_RTOL) -> dict[str, float]:
        """{family: violation} of the :attr:`checked` families beyond ``rtol`` σ — empty when the
        forces are a truthful answer (:func:`forcealloc.solve`'s check); ``found``: the
        :meth:`violations` already computed."""
        found = self.violations(stance, forces) if found is None else found
        tol = rtol * stance.scale()
        return {k: v for k, v in found.items() if k in self.checked and not v <= tol}

    def verify(self, batch: StanceBatch, free_forces: np.ndarray, *,
               rtol: float = FEASIBILITY_RTOL) -> np.ndarray:
        """(B,) True where the batch's (B, m, 3) free-contact forces pass the same check
        (:func:`forcealloc.batch.verify`, vectorised)."""
        from .batch import verify

        return verify(batch, free_forces, self.friction, tuple(str(f) for f in self.enforces),
                      rtol=rtol, equilibrium=self.exact)
