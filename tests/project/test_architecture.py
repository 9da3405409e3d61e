"""The structure CONTRIBUTING.md promises, checked: the core knows no particular method and
never imports a formulation at import time, no method module imports another, every module
and public function has a docstring, the code cites the repository's conventions (not a
document users do not have), no function is of cyclomatic grade F, no module is over 800
lines or under maintainability B, no core function is over 100 lines, the core's imports
form no circle (lazy ones included), and friction-model names are compared in one module."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

import forcealloc as fa

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGES = ["forcealloc", "formulations", "benchmarks"]
METHOD_MODULES = sorted(p.stem for p in (ROOT / "formulations").glob("*.py")
                        if not p.stem.startswith("_"))
#: Option names particular methods have (the core must learn about them from MethodSpec).
OPTION_NAMES = {"w_c", "epsilon", "alpha", "normalize", "axis", "closed_form"}


def _modules():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def test_every_module_and_public_function_has_a_docstring():
    missing = []
    for f in _modules():
        tree = ast.parse(f.read_text())
        if not ast.get_docstring(tree):
            missing.append(f"{f.relative_to(ROOT)}: module")

        def walk(node, prefix=""):
            for n in ast.iter_child_nodes(node):
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) \
                        and not n.name.startswith("_"):
                    if not ast.get_docstring(n):
                        missing.append(f"{f.relative_to(ROOT)}:{n.lineno} {prefix}{n.name}")
                    if isinstance(n, ast.ClassDef):
                        walk(n, prefix + n.name + ".")
        walk(tree)
    assert not missing, "\n".join(missing)


def test_no_method_module_imports_another():
    for f in (ROOT / "formulations").glob("*.py"):
        if f.name == "__init__.py":                       # the package imports them all
            continue
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                assert node.module not in METHOD_MODULES, f"{f.name} imports {node.module}"
                if node.module is None:
                    assert not {a.name for a in node.names} & set(METHOD_MODULES), f.name


def test_the_core_names_no_particular_method():
    """No registry name of a built-in method, and no option name of one, appears in the core's
    code (defaults of public signatures, the examples and the shared objective aside)."""
    allowed = {"examples.py", "studies.py", "cli.py"}
    for f in (ROOT / "forcealloc").rglob("*.py"):
        if f.name in allowed:
            continue
        tree = ast.parse(f.read_text())
        defaults = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                defaults |= {id(d) for d in node.args.defaults + node.args.kw_defaults if d is not None}
        options = set() if f.name == "objective.py" else OPTION_NAMES   # the shared objective
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and (node.value in METHOD_MODULES or node.value in options) \
                    and id(node) not in defaults:
                pytest.fail(f"{f.relative_to(ROOT)}:{node.lineno} names {node.value!r}")


def test_the_core_imports_no_formulation_at_import_time():
    code = ("import sys, forcealloc; bad = [m for m in sys.modules if m.startswith("
            "'forcealloc.formulations')]; print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_the_code_cites_the_repository_conventions():
    conventions = (ROOT / "docs" / "conventions.md").read_text()
    for heading in ("## Frames", "## Forces and the load", "## Statuses", "## Tolerances",
                    "## Methods", "## Metrics"):
        assert heading in conventions
    for f in list(_modules()) + [ROOT / "README.md", ROOT / "pyproject.toml"]:
        text = f.read_text()
        assert "SPEC §" not in text, f"{f.relative_to(ROOT)} cites a document users do not have"


def test_no_function_of_cyclomatic_grade_f():
    radon = pytest.importorskip("radon.complexity", reason="radon is not installed ([dev] has it)")
    worst = []
    for f in _modules():
        for block in radon.cc_visit(f.read_text()):
            if block.complexity > 40:                    # radon's grade F
                worst.append(f"{f.relative_to(ROOT)}:{block.lineno} {block.name} ({block.complexity})")
    assert not worst, "\n".join(worst)


def test_every_cached_cvxpy_problem_is_dpp():
    """A cached problem that is not DPP is recompiled by CVXPY at every solve (jung_baek_opt's
    objective once was: 10 ms instead of 2 ms per stance, a third of `forcealloc reproduce`)."""
    from forcealloc.declarative import ProblemCache

    wave = fa.examples.jung_baek_wave(samples=12)
    crawl = fa.examples.chen_crawl("fig5", samples=12)
    tilted = fa.examples.random_sequence(3, seed=1)
    for name in fa.method_names():
        for cyc in (wave, crawl, tilted):
            for opts in ({}, {"epsilon": 30.0}) if name == "jung_baek_opt" else ({},):
                try:
                    fa.solve_cycle(cyc, name, backend="cvxpy", **opts)
                except fa.NotApplicable:
                    pass
    seen = 0
    for cache in ProblemCache.caches:
        for key, prob in list(cache._items.items()):
            problem = getattr(prob, "problem", None)
            if problem is not None:
                seen += 1
                assert problem.is_dpp(), (cache.name, key)
    assert seen >= 4


# --- size, maintainability and the import graph ------------------------------------------
CORE = ROOT / "forcealloc"
#: The limits CONTRIBUTING.md states: lines per module (every package), per core function.
MAX_MODULE_LINES, MAX_CORE_FUNCTION_LINES = 800, 100


def _module_name(f: pathlib.Path) -> str:
    parts = list(f.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(text: str, module: str, is_package: bool, modules: frozenset = frozenset()) -> set[str]:
    """Every module the source ``text`` of ``module`` imports, at import time or inside a
    function (those under ``if TYPE_CHECKING:`` aside: annotations only); ``from X import y``
    is an edge to X.y when that is one of ``modules`` (a submodule), to X otherwise."""
    tree = ast.parse(text)
    hidden = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            hidden |= {id(x) for stmt in node.body for x in ast.walk(stmt)}
    package = module.split(".") if is_package else module.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if id(node) in hidden:
            continue
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[:len(package) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            subs = {f"{base}.{a.name}" for a in node.names}
            out |= subs & modules
            if subs - modules:
                out.add(base)
    return out


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return circles


def test_no_circle_of_imports_in_the_core():
    """The core's modules form a DAG, lazy (function-level) imports included: a module that
    needs another's type at run time reads it by attribute or imports it for annotations only
    — a circle hidden in a function is still a circle for whoever changes either module."""
    files = {_module_name(f): f for f in CORE.rglob("*.py")}
    known = frozenset(files)
    graph = {name: (_imports(f.read_text(), name, f.name == "__init__.py", known) & known) - {name}
             for name, f in files.items()}
    assert not _circles(graph), f"modules that import each other in a circle: {_circles(graph)}"


def test_the_import_check_sees_lazy_imports_and_circles():
    """The check above is not vacuous: a function-level import is an edge, a TYPE_CHECKING one
    is not, relative imports resolve, and a circle through a lazy import is found."""
    text = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .cycle import X\n"
            "def g():\n    from .solve import solve\n    from . import stance\n")
    got = _imports(text, "forcealloc.plot", False, frozenset({"forcealloc.stance"}))
    assert {"forcealloc.solve", "forcealloc.stance"} <= got and "forcealloc" not in got
    assert not any("cycle" in g for g in got)
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_module_size_and_maintainability():
    """No module over MAX_MODULE_LINES lines, and radon's maintainability index at least B
    (≥ 10) for every module of every package."""
    metrics = pytest.importorskip("radon.metrics", reason="radon is not installed ([dev] has it)")
    bad = []
    for f in _modules():
        text = f.read_text()
        n = text.count("\n")
        mi = metrics.mi_visit(text, True)
        if n > MAX_MODULE_LINES or metrics.mi_rank(mi) not in ("A", "B"):
            bad.append(f"{f.relative_to(ROOT)}: {n} lines, maintainability {mi:.1f}")
    assert not bad, "\n".join(bad)


def test_no_core_function_over_100_lines():
    long = []
    for f in CORE.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_CORE_FUNCTION_LINES:
                    long.append(f"{f.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "\n".join(long)


def test_friction_model_names_are_compared_in_one_module():
    """Only :mod:`forcealloc.friction_models` compares a value with a friction model's name:
    every other module asks the model (its rows, checks, need, dual cone)."""
    from forcealloc.friction_models import friction_models

    # "exact" is also MethodSpec.equilibrium's value ("exact" / "soft"): not counted
    names = set(friction_models()) | {"inscribed"}
    hits = []
    for f in _modules():
        if f.name == "friction_models.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Compare):
                for c in [node.left, *node.comparators]:
                    elts = c.elts if isinstance(c, (ast.Tuple, ast.List, ast.Set)) else [c]
                    if any(isinstance(e, ast.Constant) and e.value in names for e in elts):
                        hits.append(f"{f.relative_to(ROOT)}:{node.lineno} {ast.unparse(node)}")
    assert not hits, "\n".join(hits)


#: The least share of the package's public functions and methods whose every parameter and
#: return is annotated (py.typed is shipped: type checkers read these).
MIN_ANNOTATED = 0.85


def test_the_public_api_is_annotated():
    """Public functions and methods (not ``_``-prefixed, in modules not ``_``-prefixed) of
    the core: at least MIN_ANNOTATED of them annotate every parameter and the return."""
    total, bare = 0, []
    for f in CORE.rglob("*.py"):
        rel = f.relative_to(CORE)
        if any(part.startswith("_") and part != "__init__.py" for part in rel.parts):
            continue

        def walk(node, in_class=False):
            nonlocal total
            for n in ast.iter_child_nodes(node):
                if isinstance(n, ast.ClassDef) and not n.name.startswith("_"):
                    walk(n, True)
                elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                        and not n.name.startswith("_"):
                    a = n.args
                    params = a.posonlyargs + a.args + a.kwonlyargs
                    if in_class and params and params[0].arg in ("self", "cls"):
                        params = params[1:]
                    params += [p for p in (a.vararg, a.kwarg) if p is not None]
                    total += 1
                    if n.returns is None or any(p.annotation is None for p in params):
                        bare.append(f"{rel}:{n.lineno} {n.name}")
        walk(ast.parse(f.read_text()))
    share = 1.0 - len(bare) / total
    assert share >= MIN_ANNOTATED, (f"{share:.0%} of {total} public definitions annotated; "
                                    "not annotated:\n" + "\n".join(sorted(bare)))
