"""Registry, lazy loading of formulations, compilation re-use."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import forcealloc as fa
from conftest import random_stance


def test_core_does_not_import_formulations_at_import_time():
    code = ("import sys, forcealloc; "
            "assert 'forcealloc.formulations' not in sys.modules, 'imported eagerly'; "
            "assert 'cvxpy' not in sys.modules, 'cvxpy imported eagerly'; "
            "forcealloc.methods(); assert 'forcealloc.formulations' in sys.modules; "
            "heavy = {'cvxpy', 'jax'} & {m.split('.')[0] for m in sys.modules}; "
            "assert not heavy, f'listing the methods imported {heavy}'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cvxpy_is_imported_at_the_first_declarative_solve_from_many_threads():
    """The method modules hold a lazy stand-in for CVXPY: the first solve that needs it
    imports it — once, with the same module for every thread, and (mpax absent) without jax;
    the status table spelled out without CVXPY agrees with CVXPY's constants."""
    code = """
import sys, threading, importlib.util
import forcealloc as fa
stances = fa.examples.random_sequence(8, seed=5)
out, errors = [], []
def run(s):
    try:
        out.append(fa.solve(s, "compact_dual_lp").status)
    except Exception as exc:
        errors.append(repr(exc))
threads = [threading.Thread(target=run, args=(s,)) for s in stances]
[t.start() for t in threads]; [t.join() for t in threads]
assert not errors, errors
assert out == ["optimal"] * 8, out
import cvxpy
from forcealloc import declarative as D
"""
    code += """
assert D.cp.Variable is cvxpy.Variable
if importlib.util.find_spec("mpax") is None:
    assert "jax" not in sys.modules, "the lazy CVXPY import pulled in jax"
import cvxpy.settings as st
assert set(D.CVXPY_STATUS) == {st.OPTIMAL, st.OPTIMAL_INACCURATE, st.INFEASIBLE,
    st.INFEASIBLE_INACCURATE, st.UNBOUNDED, st.UNBOUNDED_INACCURATE, st.USER_LIMIT,
    st.SOLVER_ERROR}
print("ok")
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]


def test_lazy_module_stand_in_is_read_only_and_says_what_it_is():
    from forcealloc._lazy import lazy_module

    m = lazy_module("json")
    assert "not imported yet" in repr(m)
    assert m.dumps([1]) == "[1]" and "imported" in repr(m)
    with pytest.raises(AttributeError, match="lazy stand-in"):
        m.dumps = None


def test_methods_table():
    df = fa.methods()
    assert {"socp_cone", "qp_pyramid", "lp_pyramid"} <= set(df["name"])
    assert {"name", "kind", "backend", "default_solver", "reference"} <= set(df.columns)
    row = df.set_index("name").loc["socp_cone"]
    assert row.kind == "SOCP" and row.backend == "cvxpy" and row.default_solver == "CLARABEL"
    assert df.set_index("name").loc["lp_pyramid"].kind == "LP"


def test_unknown_method_lists_known_names(quad_stance):
    with pytest.raises(fa.MethodNotFound) as exc:
        fa.solve(quad_stance, method="socp_cones")
    msg = str(exc.value)
    assert "socp_cones" in msg and "Did you mean 'socp_cone'" in msg
    for name in ("lp_pyramid", "qp_pyramid", "socp_cone"):
        assert name in msg
    assert isinstance(exc.value, KeyError) and isinstance(exc.value, fa.ForceAllocError)


def test_every_method_module_documents_its_mathematics():
    import importlib

    for name in fa.method_names():
        mod = importlib.import_module(f"forcealloc.formulations.{name}")
        doc = mod.__doc__ or ""
        assert "Mathematics" in doc and "eq" in doc, name
        assert "eviation" in doc, f"{name} must say where it deviates from the paper"


@pytest.mark.parametrize("method", ["socp_cone", "qp_pyramid", "lp_pyramid"])
def test_same_shape_stances_are_compiled_once(method, monkeypatch):
    """Count CVXPY canonicalisations (SolvingChain.apply), not time."""
    from cvxpy.reductions.solvers.solving_chain import SolvingChain

    calls = {"n": 0}
    orig = SolvingChain.apply

    def counting(self, *a, **k):
        calls["n"] += 1
        return orig(self, *a, **k)

    monkeypatch.setattr(SolvingChain, "apply", counting)
    stances = [random_stance(seed, n=4, level=False, torque=False, bounds=False) for seed in range(12)]
    before = fa.cache_info()["builds"]
    sols = [fa.solve(s, method=method) for s in stances]
    assert all(s.status in ("optimal", "infeasible") for s in sols)
    assert calls["n"] <= 1            # at most the first solve canonicalises
    assert fa.cache_info()["builds"] - before <= 1
    # and the re-used problem gives the same answer as a fresh one
    monkeypatch.setattr(SolvingChain, "apply", orig)
    fa.clear_caches()
    fresh = fa.solve(stances[-1], method=method)
    assert fresh.status == sols[-1].status
    if fresh.status == "optimal":
        assert fresh.objective == pytest.approx(sols[-1].objective, rel=1e-7, abs=1e-9)


def test_different_shapes_get_different_problems():
    fa.clear_caches()
    fa.solve(random_stance(1, n=3, torque=False, bounds=False), method="qp_pyramid")
    fa.solve(random_stance(1, n=5, torque=False, bounds=False), method="qp_pyramid")
    assert fa.cache_info()["builds"] == 2


def test_solver_options_do_not_leak_between_calls(quad_stance):
    """CVXPY merges options into a cached solver's old settings; we must not."""
    a = fa.solve(quad_stance, method="socp_cone", solver_options={"max_iter": 1})
    assert a.status in ("inaccurate", "error")
    b = fa.solve(quad_stance, method="socp_cone")
    assert b.status == "optimal"


def test_rejected_solver_setting_is_a_bad_argument(quad_stance):
    """A setting the solver does not know is the caller's mistake: ProblemError naming
    solver_options, with the solver's own exception as the cause."""
    with pytest.raises(fa.ProblemError, match="solver_options") as exc:
        fa.solve(quad_stance, method="socp_cone", solver_options={"no_such_setting": 1})
    assert exc.value.__cause__ is not None


def test_backend_failure_is_wrapped(quad_stance, monkeypatch):
    """A backend that raises (not a bad argument) gives status error, or SolverError with
    the original as its cause under strict=True — never a bare exception."""
    import cvxpy as cp

    def boom(self, *a, **k):
        raise RuntimeError("simulated backend crash")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    sol = fa.solve(quad_stance, method="socp_cone")
    assert sol.status == "error" and "simulated backend crash" in sol.message
    assert np.all(np.isnan(sol.forces))
    with pytest.raises(fa.SolverError) as exc:
        fa.solve(quad_stance, method="socp_cone", strict=True)
    assert exc.value.__cause__ is not None
