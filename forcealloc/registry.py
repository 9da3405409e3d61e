"""Name → method registry.

Each module of ``forcealloc.formulations`` calls :func:`register` at import time with a
:class:`MethodSpec`.  The core never imports a formulation at *its* import time: the
formulations package is imported lazily, the first time the registry is consulted
(:func:`get_method`, :func:`methods`).  Third-party packages can add methods through the
``forcealloc.formulations`` entry-point group (each entry point is imported, and registers).
"""

from __future__ import annotations

import enum
import importlib
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Mapping

from .errors import MethodNotFound, ProblemError
from .friction_models import FrictionModel, friction_model

if TYPE_CHECKING:  # pragma: no cover - annotations only
    import pandas as pd

class Choice(str, enum.Enum):
    """A closed set of strings: each member equals (and prints as) its value, so
    ``spec.kind == "LP"`` and tables read as before, while a :class:`MethodSpec` refuses a value
    outside the set when it is made (:meth:`parse`)."""

    def __str__(self) -> str:
        return str(self.value)

    @classmethod
    def parse(cls, value: Any, what: str) -> "Choice":
        """The member ``value`` names; a :class:`~forcealloc.ProblemError` listing the members
        otherwise (``what``: where, for the message)."""
        try:
            return cls(value)
        except ValueError:
            raise ProblemError(f"{what} must be one of {', '.join(repr(m.value) for m in cls)}, "
                               f"got {value!r}") from None


class Family(Choice):
    """A constraint family a method may enforce besides equilibrium (docs/conventions.md)."""

    FRICTION = "friction"
    NORMAL_MIN = "normal_min"
    NORMAL_MAX = "normal_max"
    TORQUE = "torque"


class Kind(Choice):
    """What kind of problem a method solves (``MethodSpec.kind``)."""

    LP = "LP"
    QP = "QP"
    SOCP = "SOCP"
    NLP = "NLP"
    REDUCED_QP = "reduced QP"
    CLOSED_FORM = "closed-form"


class Backend(Choice):
    """What states a method's per-stance problem (``MethodSpec.backend``)."""

    CVXPY = "cvxpy"
    CASADI = "casadi"
    NUMPY = "numpy"
    NUMPY_CVXPY = "numpy+cvxpy"


class Equilibrium(Choice):
    """``MethodSpec.equilibrium``: A G + W = 0 a checked constraint, or a penalty."""

    EXACT = "exact"
    SOFT = "soft"


class Previous(Choice):
    """``MethodSpec.previous``: when a method reads ``Stance.previous`` in a cycle."""

    NEVER = "never"
    ALWAYS = "always"
    CHAINED = "chained"


class Differentiable(Choice):
    """``MethodSpec.differentiable``: what :func:`forcealloc.sensitivity` differentiates (the
    empty value — falsy — when it cannot)."""

    NONE = ""
    QUADRATIC = "quadratic"
    MARGIN = "margin"
    FORMULA = "formula"
    PROGRAM = "program"


#: The constraint families a method may enforce besides equilibrium (docs/conventions.md).
FAMILIES = tuple(f.value for f in Family)
#: What ``MethodSpec.kind`` may say.
KINDS = tuple(k.value for k in Kind)
#: What ``MethodSpec.backend`` may say.
BACKENDS = tuple(b.value for b in Backend)

__all__ = ["MethodSpec", "RawResult", "register", "unregister", "get_method", "methods",
           "method_names", "register_caches", "cache_info", "clear_caches", "KINDS", "BACKENDS",
           "FAMILIES", "PLUGIN_ERRORS", "Choice", "Family", "Kind", "Backend", "Equilibrium",
           "Previous", "Differentiable"]


@dataclass
class RawResult:
    """What a formulation hands back to :func:`forcealloc.solve` (before metrics/checks).

    ``forces`` are (n, 3) in the body frame for *all* contacts of the stance (fixed ones
    included), or None when the solve produced nothing.
    """

    forces: Any
    status: str
    objective: float
    solver: str
    solve_time: float = float("nan")
    message: str = ""
    extras: dict[str, Any] = field(default_factory=dict)
    #: How an ``infeasible`` status is proved (e.g. "exact (…)", "Farkas certificate (…)"):
    #: set, the verdict is reported as it is; None (the default), :func:`forcealloc.solve`
    #: confirms it first (``MethodSpec.confirm_infeasible``).  ``extras["certified"]`` is read
    #: too, for methods written before this field.
    certified: str | None = None


@dataclass(frozen=True)
class MethodSpec:
    """Capability metadata and entry point of one method.

    Attributes
    ----------
    name:
        Registry name (docs/conventions.md, "Methods").
    kind:
        A :class:`Kind`: ``"LP"``, ``"QP"``, ``"SOCP"``, ``"NLP"``, ``"reduced QP"`` or
        ``"closed-form"``.  This field and ``backend``, ``enforces``, ``previous``,
        ``equilibrium`` and ``differentiable`` are given as members or their strings and
        stored as members (:class:`Choice`: each equals its string); a value outside the set is
        refused when the spec is made, with the values it may take.
    backend:
        A :class:`Backend`: ``"cvxpy"``, ``"casadi"``, ``"numpy"`` or ``"numpy+cvxpy"``.
    reference:
        Paper and equation numbers.
    friction:
        The :class:`~forcealloc.FrictionModel` the method enforces — given as a model or its
        registry name (``"cone"``, ``"pyramid"`` — inscribed, μ/√2 per axis —,
        ``"outer_pyramid"`` — circumscribed, μ per axis —, ``"none"``;
        :func:`forcealloc.friction_models`), stored as the model; an ``optimal`` claim is
        checked against it.  An unknown name is refused when the spec is made.
    solve:
        ``solve(stance, solver, options) -> RawResult``.
    default_solver:
        Solver used when ``solver=None`` (None for closed forms).
    solvers:
        Solvers the method accepts.
    options:
        {option name: one-line description, with default}.
    level_ground_only:
        Raises :class:`~forcealloc.NotApplicable` on tilted normals.
    min_contacts:
        Fewest free contacts the method can treat.
    batch:
        Optional fast path: ``batch(stance_batch, options) -> BatchResult`` solving a
        :class:`~forcealloc.batch.StanceBatch` at once (see :mod:`forcealloc.batch`);
        ``batch_solver`` names what it runs, ``batch_options`` the options it honours (any
        other option given sends ``solve_cycle`` to the declarative path).
    enforces:
        Constraint families the method guarantees besides equilibrium (``"friction"``,
        ``"normal_min"``, ``"normal_max"``, ``"torque"``); an ``optimal`` claim is verified
        against exactly these, and violations of the others are reported, not hidden.
    previous:
        Whether the method reads ``Stance.previous`` in a cycle: ``"never"``, ``"always"`` (its
        objective is defined by the previous sample, e.g. Jung & Baek's f⁻) or ``"chained"``
        (only when one of ``chain_options`` is set, e.g. a continuity weight).
        ``solve_cycle(continuity="auto")`` chains the samples exactly then.
    chain_options:
        Options that couple a sample to its predecessor; dropped for a stance solved on its
        own (a chain's first sample, Chen's δ-blend targets); left at zero they do not keep a
        cycle off the fast path.
    batch_couples:
        Options that couple free and fixed forces (a full ``Q``, a ``p``): given, the fast path
        batches only stances with identical contact sets.
    batch_chain:
        Optional fast path of a cycle whose samples are chained (``previous``):
        ``batch_chain(groups, support, contact_leg, options) -> [BatchResult, ...]`` solves the
        samples of every group (:func:`forcealloc.batch.group`) in cycle order, each with the
        previous sample's forces, in one call (e.g. CasADi ``mapaccum``); ``contact_leg[k, c]``
        is the leg of contact c of sample k.
    equilibrium:
        ``"exact"`` (A G + W = 0 is a constraint, checked) or ``"soft"`` (the wrench error is
        in the objective: an optimum need not balance the load; its residual is reported).
    soft_options:
        {option: families} — options that, when true, turn constraint families into penalties
        (e.g. a barrier): an optimum is then not checked against those families.
    codegen:
        Optional ``codegen(contacts, directory, name, options) -> Path``: write C source of the
        method for a fixed number of contacts (:func:`forcealloc.codegen`).
    differentiable:
        ``"quadratic"`` (the optimum of ½GᵀQG + pᵀG over the shared constraint families with
        this method's friction model) or ``"margin"`` (the friction-margin LP): then
        :func:`forcealloc.sensitivity` differentiates its optimum through the KKT system of
        that statement; ``"formula"``: the method's answer is an explicit formula, given
        by ``symbolic``; ``"program"``: the answer is the unique optimum of the method's own
        optimisation problem, which ``symbolic`` states; ``""`` when it cannot yet.
    symbolic:
        ``symbolic(stance, theta, options) -> (forces (3n,), objective[, note])``: the
        method's closed form as CasADi expressions of the parameter symbols ``theta``
        (:func:`forcealloc.sensitivity.symbols`), for ``differentiable = "formula"`` (a note
        says where the derivative holds only along some directions); for ``"program"``, ``symbolic(stance, options) ->``
        :class:`forcealloc.sensitivity.Program` (the method's problem in those symbols).
    summary:
        What it solves, in one line.
    statement:
        The :class:`~forcealloc.Statement` of a method that solves the shared problem
        (docs/conventions.md, "Methods"): its friction model must be ``friction``; then
        ``differentiable`` defaults to its objective, and the truthfulness check, the fast
        path's verification and :func:`forcealloc.sensitivity` read it
        (:meth:`forcealloc.Statement.of`).  None for a method with its own problem.
    confirm_infeasible:
        How :func:`forcealloc.solve` confirms an ``infeasible`` answer before reporting it
        (a solver's word is not a proof): ``"families"`` — certify infeasibility of the
        constraint families the method enforces, with its friction model, at the stance's μ
        (:func:`forcealloc.friction.feasibility`: a verified Farkas certificate, or a
        verified distribution that shows the solver wrong); a callable
        ``confirm(stance, options) -> "infeasible" | "feasible" | "unknown"`` for a method
        whose feasible set is its own; ``None`` when the method's infeasible verdicts are
        exact by construction (closed forms).  A result whose ``RawResult.certified`` is set
        (e.g. by a Farkas certificate of the fast path) is not confirmed again.  What is not
        confirmed is reported ``inaccurate``, with the reason.
    """

    name: str
    kind: Kind | str
    backend: Backend | str
    reference: str
    friction: FrictionModel
    solve: Callable[..., RawResult]
    default_solver: str | None = None
    solvers: tuple[str, ...] = ()
    options: Mapping[str, str] = field(default_factory=dict)
    level_ground_only: bool = False
    min_contacts: int = 1
    summary: str = ""
    enforces: tuple[Family | str, ...] = ("friction", "normal_min", "normal_max", "torque")
    batch: Callable[..., Any] | None = None
    batch_solver: str = ""
    batch_options: tuple[str, ...] = ()
    confirm_infeasible: str | Callable[..., str] | None = "families"
    previous: Previous | str = "never"
    chain_options: tuple[str, ...] = ()
    batch_couples: tuple[str, ...] = ()
    batch_chain: Callable[..., Any] | None = None
    equilibrium: Equilibrium | str = "exact"
    soft_options: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    codegen: Callable[..., Any] | None = None
    differentiable: Differentiable | str = ""
    symbolic: Callable[..., Any] | None = None
    statement: Any = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ProblemError(f"MethodSpec name must be a non-empty string, got {self.name!r}")
        try:
            object.__setattr__(self, "friction", friction_model(self.friction))
        except ProblemError as exc:
            raise ProblemError(f"MethodSpec {self.name!r}: friction: {exc}") from None
        st = self.statement
        if st is not None:
            if not (hasattr(st, "objective") and hasattr(st, "program")):
                raise ProblemError(f"MethodSpec {self.name!r}: statement must be a "
                                   f"forcealloc.Statement, got {type(st).__name__}")
            if st.friction != self.friction:
                raise ProblemError(f"MethodSpec {self.name!r}: statement's friction model "
                                   f"{st.friction.name!r} is not the method's "
                                   f"{self.friction.name!r}")
            if not self.differentiable:
                object.__setattr__(self, "differentiable", str(st.objective))
            elif str(self.differentiable) != str(st.objective):
                raise ProblemError(f"MethodSpec {self.name!r}: differentiable="
                                   f"{str(self.differentiable)!r} contradicts its statement's "
                                   f"objective {str(st.objective)!r}")
        for attr, choice in (("kind", Kind), ("backend", Backend), ("equilibrium", Equilibrium),
                             ("previous", Previous), ("differentiable", Differentiable)):
            object.__setattr__(self, attr, choice.parse(getattr(self, attr),
                                                        f"MethodSpec {self.name!r}: {attr}"))
        bad = [f for f in self.enforces if f not in FAMILIES]
        if bad:
            raise ProblemError(f"MethodSpec {self.name!r}: enforces names unknown families {bad}; "
                               f"the families are {', '.join(FAMILIES)}")
        object.__setattr__(self, "enforces", tuple(Family(f) for f in self.enforces))
        if not callable(self.solve):
            raise ProblemError(f"MethodSpec {self.name!r}: solve must be callable")
        if not (self.confirm_infeasible is None or callable(self.confirm_infeasible)
                or self.confirm_infeasible == "families"):
            raise ProblemError(f"MethodSpec {self.name!r}: confirm_infeasible must be 'families', "
                               f"a callable or None, got {self.confirm_infeasible!r}")
        if self.differentiable in ("formula", "program") and self.symbolic is None:
            raise ProblemError(f"MethodSpec {self.name!r}: differentiable={self.differentiable!r} "
                               "needs symbolic=")
        missing = [o for o in self.chain_options + self.batch_couples + self.batch_options
                   + tuple(self.soft_options) if o not in self.options]
        if missing:
            raise ProblemError(f"MethodSpec {self.name!r}: options {missing} are named in "
                               "chain_options/batch_couples/batch_options/soft_options but not "
                               "in options")

    def enforced(self, options: Mapping[str, Any] | None = None) -> tuple[str, ...]:
        """The constraint families an optimum satisfies with these options: ``enforces``
        without the families a true ``soft_options`` option turns into penalties."""
        soft = {f for k, fams in self.soft_options.items() if (options or {}).get(k) for f in fams}
        return tuple(f for f in self.enforces if f not in soft)

    def uses_previous(self, options: Mapping[str, Any]) -> bool:
        """True when solving a cycle with these options chains each sample to the previous
        one (``Stance.previous``): always, or when a chain option is given a non-zero value."""
        if self.previous == "always":
            return True
        return self.previous == "chained" and any(options.get(k) for k in self.chain_options)

    def unchained(self, options: Mapping[str, Any]) -> dict[str, Any]:
        """The options without the ones that couple a sample to its predecessor — for a stance
        solved on its own (the first sample of a chain, a δ-blend target)."""
        return {k: v for k, v in options.items() if k not in self.chain_options}

    def batch_unsupported(self, options: Mapping[str, Any]) -> list[str]:
        """Options the fast path does not honour (chain options left at zero are harmless)."""
        return [k for k, v in options.items()
                if k not in self.batch_options and not (k in self.chain_options and not v)]

    def batch_by_contacts(self, options: Mapping[str, Any]) -> bool:
        """True when these options couple free and fixed forces, so the fast path may batch
        only stances with identical contact sets."""
        return any(k in options for k in self.batch_couples)

    @property
    def has_fast_path(self) -> bool:
        """True when the method solves whole batches of stances (``solve_cycle``'s fast path)."""
        return self.batch is not None

    def check_options(self, options: Mapping[str, Any]) -> None:
        """Raise ProblemError for option names the method does not have (listing the ones it has)."""
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            known = ", ".join(sorted(self.options)) or "(none)"
            raise ProblemError(
                f"method {self.name!r} has no option(s) {', '.join(map(repr, unknown))}; "
                f"its options are: {known}"
            )


_REGISTRY: dict[str, MethodSpec] = {}
#: Entry points of the ``forcealloc.formulations`` group that failed to load: {name: error}.
PLUGIN_ERRORS: dict[str, str] = {}
_LOADED = False
_LOCK = threading.RLock()


def register(spec: MethodSpec) -> MethodSpec:
    """Add a method to the registry (replacing a previous registration of the same name)."""
    if not isinstance(spec, MethodSpec):
        raise ProblemError(f"register() takes a MethodSpec, got {type(spec).__name__}")
    with _LOCK:
        _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> MethodSpec:
    """Remove the method registered as ``name`` and return its spec (unknown names raise
    :class:`~forcealloc.MethodNotFound`, listing the known ones)."""
    spec = get_method(name)
    with _LOCK:
        _REGISTRY.pop(spec.name, None)
    return spec


def _ensure_loaded() -> None:
    global _LOADED
    if _LOADED:
        return
    with _LOCK:
        if _LOADED:
            return
        importlib.import_module("forcealloc.formulations")
        _load_plugins()
        _LOADED = True


def _load_plugins() -> None:
    """Import every ``forcealloc.formulations`` entry point, each on its own: one that fails
    is recorded in :data:`PLUGIN_ERRORS` and named in a warning, and the others still load."""
    import warnings
    from importlib.metadata import entry_points

    try:
        eps = list(entry_points(group="forcealloc.formulations"))
    except Exception as exc:  # pragma: no cover - a broken environment's metadata
        warnings.warn(f"forcealloc: the entry points could not be listed ({exc!r})", stacklevel=3)
        return
    for ep in eps:
        try:
            ep.load()
        except Exception as exc:  # a broken third-party plugin must not break the others
            PLUGIN_ERRORS[ep.name] = f"{type(exc).__name__}: {exc}"
            warnings.warn(f"forcealloc: the method plugin {ep.name!r} ({ep.value}) failed to "
                          f"load and is skipped: {type(exc).__name__}: {exc}", stacklevel=3)


_CACHE_HOOKS: list[tuple[Callable[[], Mapping[str, Any]], Callable[[], None]]] = []


def register_caches(info: Callable[[], Mapping[str, Any]], clear: Callable[[], None]) -> None:
    """Backends with compiled-problem caches register how to report and clear them (the core
    never imports a backend: it asks the hooks)."""
    _CACHE_HOOKS.append((info, clear))


def cache_info() -> dict[str, Any]:
    """{"builds", "hits", "size"} summed over every registered backend cache, and the
    backends' own reports under ``backends``."""
    _ensure_loaded()
    reports = [dict(info()) for info, _ in _CACHE_HOOKS]
    out: dict[str, Any] = {k: sum(int(r.get(k, 0)) for r in reports) for k in ("builds", "hits", "size")}
    out["backends"] = reports
    return out


def clear_caches() -> None:
    """Forget every compiled problem of every backend (their counters too)."""
    _ensure_loaded()
    for _, clear in _CACHE_HOOKS:
        clear()


def method_names() -> list[str]:
    """Registered method names, in registration order."""
    _ensure_loaded()
    return list(_REGISTRY)


def get_method(name: str) -> MethodSpec:
    """The :class:`MethodSpec` registered under ``name``; unknown names list the known ones."""
    _ensure_loaded()
    if not isinstance(name, str):
        raise MethodNotFound(f"method must be a registry name (str), got {name!r}; "
                             f"known methods: {', '.join(_REGISTRY)}")
    try:
        return _REGISTRY[name]
    except KeyError:
        import difflib

        folded = {k.lower(): k for k in _REGISTRY}
        close = ([folded[name.lower()]] if name.lower() in folded else
                 difflib.get_close_matches(name.lower(), list(_REGISTRY), n=1))
        hint = f" Did you mean {close[0]!r}?" if close else ""
        if name.lower() in folded:
            hint += " (method names are lower case; solver names are not case-sensitive)"
        raise MethodNotFound(
            f"unknown method {name!r}.{hint} Known methods: {', '.join(_REGISTRY)} "
            "(see forcealloc.methods())"
        ) from None


def methods() -> pd.DataFrame:
    """All registered methods as a pandas DataFrame.

    Columns: ``name, kind, backend, default_solver, solvers, friction, level_ground_only,
    equilibrium, fast_path, derivatives, reference, summary`` (``fast_path``: what
    ``solve_cycle``'s fast path runs; ``derivatives``: ``MethodSpec.differentiable``, what
    :func:`forcealloc.sensitivity` differentiates).
    """
    import pandas as pd

    _ensure_loaded()
    rows = [
        {
            "name": s.name,
            "kind": str(s.kind),
            "backend": str(s.backend),
            "default_solver": s.default_solver or "",
            "solvers": ", ".join(s.solvers),
            "friction": s.friction.name,
            "level_ground_only": s.level_ground_only,
            "equilibrium": str(s.equilibrium),
            "fast_path": s.batch_solver if s.batch is not None else "",
            "derivatives": str(s.differentiable),
            "reference": s.reference,
            "summary": s.summary,
        }
        for s in _REGISTRY.values()
    ]
    return pd.DataFrame(rows)
