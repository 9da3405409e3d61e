"""Argument checks shared by the public entry points: one message style, one error type.

Every check raises :class:`~forcealloc.ProblemError` naming the argument, what it got and
what it takes — never a bare TypeError or ValueError from deep inside numpy or a solver.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from .errors import ProblemError

__all__ = ["boolean", "optional_boolean", "choice", "number", "integer", "solver_name",
           "solver_options", "method_call"]


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def boolean(value: Any, name: str, where: str = "") -> bool:
    """``value`` as a bool; only True/False (and numpy booleans) are accepted."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ProblemError(f"{where + ': ' if where else ''}{name} must be True or False, "
                       f"got {_show(value)}")


def optional_boolean(value: Any, name: str, where: str = "") -> bool | None:
    """None, True or False."""
    return None if value is None else boolean(value, name, where)


def choice(value: Any, name: str, choices: Iterable[str], where: str = "") -> str:
    """One of ``choices`` (strings)."""
    choices = tuple(choices)
    if isinstance(value, str) and value in choices:
        return value
    raise ProblemError(f"{where + ': ' if where else ''}{name} must be one of "
                       f"{', '.join(map(repr, choices))}, got {_show(value)}")


def number(value: Any, name: str, where: str = "", *, lo: float = -math.inf, hi: float = math.inf,
           lo_open: bool = False, hi_open: bool = False, finite: bool = True) -> float:
    """A real number (not a bool) in [lo, hi] (open ends as asked), finite unless ``finite``
    is False."""
    pre = f"{where + ': ' if where else ''}{name}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise ProblemError(f"{pre} must be a number, got {_show(value)}")
    x = float(value)
    if math.isnan(x) or (finite and math.isinf(x)):
        raise ProblemError(f"{pre} must be a finite number, got {x}")
    if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ProblemError(f"{pre} must be in {lb}{lo:g}, {hi:g}{rb}, got {x:g}")
    return x


def integer(value: Any, name: str, where: str = "", *, lo: int | None = None) -> int:
    """An integer (not a bool), ≥ ``lo`` when given."""
    pre = f"{where + ': ' if where else ''}{name}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
        raise ProblemError(f"{pre} must be an integer, got {_show(value)}")
    v = int(value)
    if lo is not None and v < lo:
        raise ProblemError(f"{pre} must be an integer >= {lo}, got {v}")
    return v


def solver_name(value: Any, where: str = "") -> str | None:
    """None or a solver name (str)."""
    if value is None or isinstance(value, str):
        return value
    raise ProblemError(f"{where + ': ' if where else ''}solver must be a solver name (a string such "
                       f"as 'CLARABEL') or None for the method's default, got {_show(value)}")


def solver_options(value: Any, where: str = "") -> dict[str, Any]:
    """None or a dict {setting name: value} for the backend solver."""
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise ProblemError(f"{where + ': ' if where else ''}solver_options must be a dict "
                           f"{{setting name: value}} passed to the solver, got {_show(value)}")
    return dict(value)


#: The keyword arguments of the entry points that run a method ({"solve": {...}, ...}),
#: registered by their modules (:func:`entry_point`): a keyword one of them takes and another
#: is given is named as such instead of as a missing method option.
ENTRY_ARGUMENTS: dict[str, frozenset[str]] = {}


def entry_point(fn: Callable) -> Callable:
    """Register ``fn``'s keyword arguments in :data:`ENTRY_ARGUMENTS` (a decorator)."""
    import inspect

    ENTRY_ARGUMENTS[fn.__name__] = frozenset(
        name for name, p in inspect.signature(fn).parameters.items()
        if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL))
    return fn


def _not_an_argument(spec, options: Mapping[str, Any], where: str) -> None:
    """A keyword that is neither the method's option nor an argument of ``where`` but an
    argument of another entry point (``strict`` given to ``solve_cycle``): say so, instead
    of blaming the method for not having it."""
    own = ENTRY_ARGUMENTS.get(where)
    if own is None:
        return
    for other, theirs in ENTRY_ARGUMENTS.items():
        stray = sorted(k for k in options if k in theirs and k not in own and k not in spec.options)
        if other != where and stray:
            args = ", ".join(sorted(k for k in own if k not in ("stance", "cycle")))
            raise ProblemError(
                f"{where}() has no argument {', '.join(map(repr, stray))} (that is an argument "
                f"of forcealloc.{other}(), and not an option of method {spec.name!r}); "
                f"{where}() takes: {args}, and the method's options "
                f"({', '.join(sorted(spec.options)) or 'none'})")


def method_call(spec, solver: Any, options: dict, where: str, **flags: Any) -> tuple[str | None, dict]:
    """The common checks of a call that runs a method: the solver name, boolean ``flags``
    (name → value), the option names (``spec.check_options``) and ``solver_options``.
    Returns (solver, {flag: bool}); ``options`` is normalised in place."""
    solver = solver_name(solver, where)
    checked = {name: boolean(value, name, where) for name, value in flags.items()}
    _not_an_argument(spec, options, where)
    spec.check_options(options)
    if "solver_options" in options:
        options["solver_options"] = solver_options(options["solver_options"], where)
    return solver, checked
