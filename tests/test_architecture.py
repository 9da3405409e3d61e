"""The structure CONTRIBUTING.md promises, checked: the core knows no particular method and
never imports a formulation at import time, no method module imports another, every module
and public function has a docstring, the code cites the repository's conventions (not a
document users do not have), and no function is of cyclomatic grade F."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

import forcealloc as fa

ROOT = pathlib.Path(__file__).resolve().parents[1]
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
