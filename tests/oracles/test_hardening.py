"""Property-based hardening across every method: typed errors only, truthful statuses.

For random valid stances — level and tilted, 1 to 6 feet, loads from 1e-3 N to 1e7 N, nearly
collinear, coincident and CoM-located feet, torque maps, bounds, fixed forces — every method
either raises a ForceAllocError (NotApplicable, ProblemError) or returns a Solution whose
``optimal`` claim holds: equilibrium and every constraint family it enforces within 1e-6 of
the stance's force scale, and no NaN.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forcealloc as fa
from forcealloc.solution import violations

METHODS = sorted(fa.method_names())
finite = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def stances(draw):
    n = draw(st.integers(1, 6))
    level = draw(st.booleans())
    layout = draw(st.sampled_from(["spread", "collinear", "nearly_collinear", "duplicate", "at_com"]))
    pts = []
    for i in range(n):
        if layout == "collinear":
            p = (draw(finite) * 0.4, 0.0, -0.25)
        elif layout == "nearly_collinear":
            p = (draw(finite) * 0.4, draw(finite) * 1e-7, -0.25)
        elif layout == "duplicate" and i > 0:
            p = pts[0]
        elif layout == "at_com" and i == 0:
            p = (0.0, 0.0, 0.0)
        else:
            a = 2 * math.pi * i / n + draw(finite) * 0.3
            p = (0.35 * math.cos(a), 0.3 * math.sin(a), -0.25 + 0.03 * draw(finite))
        pts.append(p)
    contacts = []
    for i, p in enumerate(pts):
        kw = {}
        if not level:
            kw["normal"] = (0.3 * draw(finite), 0.3 * draw(finite), 1.0)
        if draw(st.booleans()):
            kw["torque_map"] = np.array([[draw(finite) for _ in range(3)] for _ in range(2)])
            kw["tau_max"] = draw(st.floats(1.0, 100.0))
        if draw(st.booleans()):
            kw["fz_min"] = draw(st.floats(0.0, 5.0))
            kw["fz_max"] = draw(st.one_of(st.just(math.inf), st.floats(50.0, 1e4)))
        contacts.append(fa.Contact(p, mu=draw(st.floats(0.05, 1.5)), **kw))
    scale = 10 ** draw(st.floats(-3, 7))
    load = fa.Wrench(force=(0.1 * draw(finite) * scale, 0.1 * draw(finite) * scale, -scale),
                     moment=(0.02 * draw(finite) * scale, 0.02 * draw(finite) * scale, 0.01 * draw(finite) * scale))
    fixed = None
    if n >= 2 and draw(st.booleans()):
        fixed = {0: (0.0, 0.0, 0.05 * scale)}
    prev = np.array([[draw(finite) * scale / n for _ in range(3)] for _ in range(n)])
    tang = np.array([[0.02 * draw(finite) * scale for _ in range(2)] for _ in range(n)]) if draw(st.booleans()) else None
    return fa.Stance(contacts=contacts, load=load, fixed=fixed, previous=prev, tangential=tang)


@pytest.mark.parametrize("method", METHODS)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(s=stances())
def test_only_typed_errors_and_truthful_optimal(method, s):
    spec = fa.get_method(method)
    try:
        sol = fa.solve(s, method=method, diagnose=False)
    except (fa.NotApplicable, fa.ProblemError):
        return
    assert sol.status in ("optimal", "infeasible", "unbounded", "inaccurate", "error")
    assert sol.forces.shape == (s.n, 3)
    if sol.status == "optimal":
        assert np.all(np.isfinite(sol.forces))
        v = violations(s, sol.forces, friction=spec.friction, contacts=s.free)
        tol = 1e-6 * s.scale()
        if spec.equilibrium == "exact":
            assert v["equilibrium"] <= tol
        elif v["equilibrium"] > tol:          # soft: tracked, and the message says by how much
            assert "soft equilibrium" in sol.message and sol.residual == v["equilibrium"]
        for fam in spec.enforces:
            assert v[fam] <= tol, (fam, v)
    else:
        assert sol.message, "a failed solve must say why"


@st.composite
def bad_inputs(draw):
    kind = draw(st.sampled_from(["nan_pos", "inf_mu", "neg_mu", "zero_normal", "bad_bounds",
                                 "bad_shape", "bad_torque", "empty", "bad_fixed", "bad_prev"]))
    return kind


@settings(max_examples=60, deadline=None)
@given(kind=bad_inputs(), x=st.floats(-1e3, 1e3))
def test_random_invalid_inputs_raise_problem_errors(kind, x):
    with pytest.raises(fa.ProblemError) as exc:
        if kind == "nan_pos":
            fa.Contact((x, math.nan, 0), mu=1)
        elif kind == "inf_mu":
            fa.Contact((x, 0, 0), mu=math.inf)
        elif kind == "neg_mu":
            fa.Contact((x, 0, 0), mu=-abs(x) - 1e-9)
        elif kind == "zero_normal":
            fa.Contact((x, 0, 0), mu=1, normal=(0, 0, 0))
        elif kind == "bad_bounds":
            fa.Contact((x, 0, 0), mu=1, fz_min=abs(x) + 1, fz_max=abs(x))
        elif kind == "bad_shape":
            fa.Contact((x, 0), mu=1)
        elif kind == "bad_torque":
            fa.Contact((x, 0, 0), mu=1, torque_map=np.ones((2, 2)))
        elif kind == "empty":
            fa.Stance(contacts=[])
        elif kind == "bad_fixed":
            fa.Stance(contacts=[fa.Contact((x, 0, 0), mu=1)] * 2, fixed={5: (0, 0, 1)})
        elif kind == "bad_prev":
            fa.Stance(contacts=[fa.Contact((x, 0, 0), mu=1)], previous=np.zeros((2, 3)))
    assert len(str(exc.value)) > 20


BAD_OPTIONS = [
    ("socp_cone", {"Q": np.ones((2, 2))}, "Q must be"),
    ("socp_cone", {"Q": -np.eye(12)}, "positive semidefinite"),
    ("qp_pyramid", {"p": np.ones(5)}, "p must be"),
    ("qp_pyramid", {"w_c": -1.0}, "w_c"),
    ("socp_cone", {"Q": np.array([[1.0, 2.0] + [0] * 10] + [[0] * 12] * 11)}, "symmetric"),
    ("jung_baek_target", {"alpha": 2.0}, "alpha"),
    ("jung_baek_opt", {"epsilon": "lots"}, "epsilon"),
    ("chen_reduced_qp", {"axis": "w"}, "axis"),
    ("lp_pyramid", {"alpha": 0.5}, "has no option"),
    ("socp_cone", {"solver_options": None, "bogus": 1}, "has no option"),
]


@pytest.mark.parametrize("method,opts,fragment", BAD_OPTIONS)
def test_bad_method_options(method, opts, fragment):
    feet = [(-0.3, 0.2, -0.243), (0.3, 0.2, -0.243), (-0.3, -0.2, -0.243), (0.3, -0.2, -0.243)]
    s = fa.Stance(contacts=[fa.Contact(p, mu=0.5) for p in feet], load=fa.Wrench(force=(0, 0, -100)))
    with pytest.raises(fa.ProblemError, match=fragment):
        fa.solve(s, method=method, **opts)


def test_collinear_feet_infeasible_says_so():
    s = fa.Stance(contacts=[fa.Contact((x, 0.0, -0.25), mu=0.8) for x in (-0.3, 0.0, 0.3)],
                  load=fa.Wrench(force=(0, 0, -100), moment=(5.0, 0, 0)))
    sol = fa.solve(s, method="socp_cone")
    assert sol.status == "infeasible"
    assert "collinear" in sol.message and "rank" in sol.message


def test_noSolution_carries_stance_and_solution():
    s = fa.Stance(contacts=[fa.Contact((x, 0.0, -0.25), mu=0.8) for x in (-0.3, 0.0, 0.3)],
                  load=fa.Wrench(force=(0, 0, -100), moment=(5.0, 0, 0)))
    with pytest.raises(fa.NoSolutionFound) as exc:
        fa.solve(s, method="lp_pyramid", strict=True)
    assert exc.value.stance is s and exc.value.solution.status == "infeasible"
    assert isinstance(exc.value, fa.ForceAllocError)
