"""Built-in sweep studies (module-level, so Dask can ship them to workers) and their TOML form.

A study config::

    study = "walkable_mu_wave"          # one of STUDIES
    [grid]                              # swept parameters (lists)
    speed = [0.8, 1.6]
    duty_factor = [0.5, 0.6667]
    stroke = [0.6, 0.77]
    method = ["pseudo_inverse", "jung_baek_target"]
    [options]                           # fixed keyword arguments of the study
    samples = 60
    rtol = 0.01
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from . import _args
from .errors import ProblemError

__all__ = ["walkable_mu_wave", "walkable_mu_crawl", "STUDIES", "load_config", "check_config"]


def walkable_mu_wave(speed: float, duty_factor: float, method: str, stroke: float | None = None,
                     alpha: float | None = None, samples: int = 120, rtol: float = 1e-2,
                     swing_height: float = 0.02, epsilon: float | None = None) -> dict[str, Any]:
    """Walkable and required μ of ``method`` over Jung–Baek's wave gait at one grid point."""
    import forcealloc as fa

    cycle = fa.examples.jung_baek_wave(speed, duty_factor, stroke=stroke, samples=int(samples),
                                       swing_height=swing_height)
    opts: dict[str, Any] = {}
    takes = fa.get_method(method).options         # pass alpha / epsilon to methods that have them
    if alpha is not None and "alpha" in takes:
        opts["alpha"] = float(alpha)
    if epsilon is not None and "epsilon" in takes:
        opts["epsilon"] = float(epsilon)
    cs = fa.solve_cycle(cycle, method, **opts)
    m = fa.cycle_metrics(cs)
    return {"walkable_mu": fa.walkable_mu(cycle, method, rtol=rtol, solution=cs, **opts),
            "required_mu": m["required_mu"], "min_normal": m["min_normal"],
            "period": cycle.period, "solved": m["solved"]}


def walkable_mu_crawl(case: str, method: str, samples: int = 100, rtol: float = 1e-2) -> dict[str, Any]:
    """Walkable and required μ of ``method`` over Chen's crawl (load case I, II or fig5)."""
    import forcealloc as fa

    cycle = fa.examples.chen_crawl(case, samples=int(samples))
    cs = fa.solve_cycle(cycle, method)
    m = fa.cycle_metrics(cs)
    return {"walkable_mu": fa.walkable_mu(cycle, method, rtol=rtol, solution=cs),
            "required_mu": m["required_mu"], "min_normal": m["min_normal"], "solved": m["solved"]}


STUDIES = {"walkable_mu_wave": walkable_mu_wave, "walkable_mu_crawl": walkable_mu_crawl}


def load_config(path: str | Path):
    """(study function, grid, fixed options) of a TOML study file."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    p = Path(path)
    if not p.exists():
        raise ProblemError(f"sweep config {p} does not exist")
    if not p.is_file():
        raise ProblemError(f"sweep config {p} is not a file (give the study's .toml file)")
    try:
        cfg = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ProblemError(f"{p} is not a text (UTF-8) TOML file") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{p} is not valid TOML: {exc}") from exc
    name = cfg.get("study")
    if name not in STUDIES:
        raise ProblemError(f"{p}: study must be one of {', '.join(STUDIES)}, got {name!r}")
    grid = cfg.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise ProblemError(f"{p}: a [grid] table of parameter lists is required")
    options = cfg.get("options", {})
    if not isinstance(options, dict):
        raise ProblemError(f"{p}: options must be a table ([options] key = value), got "
                           f"{type(options).__name__}")
    check_config(STUDIES[name], grid, options, where=str(p))
    return STUDIES[name], grid, options


def _method(v, name: str) -> None:
    import forcealloc as fa

    if not isinstance(v, str):
        raise ProblemError(f"{name} must be a method name (text)")
    fa.get_method(v)                                  # MethodNotFound lists what exists


def _case(v, name: str) -> None:
    from .examples import CHEN_LOADS

    if v not in CHEN_LOADS:
        raise ProblemError(f"{name} must be one of {', '.join(CHEN_LOADS)}")


#: What each study parameter may be — ``check(value, name)`` raising ProblemError /
#: MethodNotFound (``name`` reads "rtol = nan" in the message) — so a config is refused
#: before its first point instead of failing at every one.
PARAMETER_CHECKS = {
    "speed": lambda v, name: _args.number(v, name, lo=0.0, lo_open=True),
    "duty_factor": lambda v, name: _args.number(v, name, lo=0.0, hi=1.0, lo_open=True, hi_open=True),
    "stroke": lambda v, name: _args.number(v, name, lo=0.0, lo_open=True),
    "alpha": lambda v, name: _args.number(v, name, lo=0.0),
    "samples": lambda v, name: _args.integer(v, name, lo=4),
    "rtol": lambda v, name: _args.number(v, name, lo=0.0, hi=0.5, lo_open=True),
    "swing_height": lambda v, name: _args.number(v, name, lo=0.0),
    "epsilon": lambda v, name: _args.number(v, name, lo=0.0, lo_open=True),
    "method": _method,
    "case": _case,
}


def check_config(fn, grid: dict, options: dict, where: str = "sweep config") -> None:
    """Refuse a study config that cannot run: a grid or option name the study does not take
    (a misspelling), one given in both, a required parameter given in neither, a grid entry
    that is not a non-empty list, or a value its check refuses (:data:`PARAMETER_CHECKS`: a
    NaN tolerance, an unknown method, ...)."""
    import inspect

    from .errors import MethodNotFound

    sig = inspect.signature(fn)
    takes = set(sig.parameters)
    for table, names in (("[grid]", grid), ("[options]", options)):
        unknown = sorted(set(names) - takes)
        if unknown:
            raise ProblemError(f"{where}: {table} names {', '.join(unknown)}, which {fn.__name__} does "
                               f"not take; its parameters are {', '.join(sig.parameters)}")
    both = sorted(set(grid) & set(options))
    if both:
        raise ProblemError(f"{where}: {', '.join(both)} given in both [grid] and [options]; keep one")
    missing = [n for n, q in sig.parameters.items()
               if q.default is inspect.Parameter.empty and n not in grid and n not in options]
    if missing:
        raise ProblemError(f"{where}: {fn.__name__} needs {', '.join(missing)} in [grid] or [options]")
    for n, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ProblemError(f"{where}: [grid] {n} must be a non-empty list of values, got {v!r:.60}")
    for n, vs in [*grid.items(), *((k, [v]) for k, v in options.items())]:
        check = PARAMETER_CHECKS.get(n)
        for v in vs:
            if check is None or (v is None and sig.parameters[n].default is None):
                continue
            try:
                check(v, f"{n} = {v!r}")
            except (ProblemError, MethodNotFound) as exc:
                raise ProblemError(f"{where}: {exc}") from None


def bind(fn, options):
    """A picklable fn(**point) with fixed options (functools.partial of a module function)."""
    import functools

    return functools.partial(fn, **options)
