"""A friction model and a method that uses it, each added in this one file through public
names only (``fa.Polyhedral``, ``fa.Statement``, ``fa.MethodSpec``), run through every entry
point: fa.solve, fa.solve_cycle (its fast path), fa.required_friction, fa.compare and
fa.sensitivity.

The model is the regular octagon inscribed in the Coulomb cone — eight faces
d_k · f_t ≤ μ cos(π/8) f_n, d_k at 0°, 45°, …, 315° — a finer linearisation than the
square pyramid that still lies inside the exact cone.  The method is the shared quadratic
statement (min ½‖G‖², equilibrium, friction, bounds, torque rows) inside that octagon.  The
independent truths are this file's own CVXPY statement of the octagon QP, the nesting
pyramid ⊂ octagon ⊂ cone (so its required friction lies between theirs), a bisection of
this file's own feasibility problem, and central differences of the method's answers.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest

import forcealloc as fa
from conftest import four_feet

ANGLES = np.arange(8) * math.pi / 4
OCTAGON = fa.Polyhedral("_test_octagon", "inscribed octagon",
                        directions=tuple((math.cos(a), math.sin(a)) for a in ANGLES),
                        divisor=1.0 / math.cos(math.pi / 8))
NAME = "_test_qp_octagon"
#: The method's problem: the shared statement inside the octagon, quadratic objective.
STATEMENT = fa.Statement(OCTAGON)


def _solve(stance, solver, options):
    return STATEMENT.solve_stance(stance, solver, options, solvers=("CLARABEL",))


def _batch(b, options):
    return STATEMENT.solve_batch(b, options)


@pytest.fixture(scope="module")
def method():
    fa.register_friction_model(OCTAGON)
    spec = fa.register(fa.MethodSpec(
        name=NAME, kind="QP", backend="cvxpy", reference="tests", friction=OCTAGON.name,
        solve=_solve, default_solver="CLARABEL", solvers=("CLARABEL",),
        batch=_batch, batch_solver="forcealloc-ipm", statement=STATEMENT))
    yield spec
    fa.unregister(NAME)
    fa.unregister_friction_model(OCTAGON.name)


def _reference(stance, mu_scale=1.0, objective=True):
    """This file's own statement: min ½‖G‖² (or feasibility) inside the octagons."""
    G = cp.Variable((stance.n, 3))
    F, M = stance.load.force, stance.load.moment
    cons = [cp.sum(G, axis=0) + F == 0,
            sum(cp.hstack([p[1] * G[i, 2] - p[2] * G[i, 1], p[2] * G[i, 0] - p[0] * G[i, 2],
                           p[0] * G[i, 1] - p[1] * G[i, 0]])
                for i, p in enumerate(stance.positions)) + M == 0]
    for i, c in enumerate(stance.contacts):
        R = c.frame
        ft, fn = R[:, :2].T @ G[i], R[:, 2] @ G[i]
        for a in ANGLES:
            cons.append(math.cos(a) * ft[0] + math.sin(a) * ft[1]
                        <= mu_scale * c.mu * math.cos(math.pi / 8) * fn)
        cons.append(fn >= c.fz_min)
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(G) if objective else 0), cons)
    prob.solve(solver="CLARABEL")
    return prob.status, (None if G.value is None else np.array(G.value))


def _stance(push=(30.0, -20.0), mu=0.6, tilt=0.0):
    normal = (math.sin(tilt), 0.0, math.cos(tilt))
    cs = four_feet(mu=mu, normal=normal)
    return fa.Stance(contacts=cs, load=fa.Wrench(force=(push[0], push[1], -250.0),
                                                 moment=(2.0, -3.0, 1.5)))


def test_the_model_is_the_octagon():
    v = OCTAGON.vertices
    assert len(v) == 8
    np.testing.assert_allclose(np.hypot(v[:, 0], v[:, 1]), 1.0, rtol=1e-12)   # on the cone
    assert OCTAGON.spread == pytest.approx(1.0, rel=1e-12)
    # a tangential force along a vertex direction needs exactly μ (the vertex is on the cone);
    # along a face normal the face is at cos(π/8) μ, so it needs μ / cos(π/8)
    ang = math.pi / 8
    assert OCTAGON.need(math.cos(ang), math.sin(ang), 1.0, 1.0) == pytest.approx(1.0, rel=1e-12)
    assert OCTAGON.need(1.0, 0.0, 1.0, 1.0) == pytest.approx(1 / math.cos(math.pi / 8), rel=1e-12)


@pytest.mark.parametrize("tilt", [0.0, 0.2])
@pytest.mark.parametrize("push", [(30.0, -20.0), (80.0, 60.0)])
def test_solve_equals_an_independent_statement(method, push, tilt):
    s = _stance(push, mu=0.7, tilt=tilt)
    sol = fa.solve(s, NAME)
    status, G = _reference(s)
    assert status == "optimal" and sol.status == "optimal", sol.message
    np.testing.assert_allclose(sol.forces, G, atol=1e-6 * s.scale())
    assert sol.extras["violations"]["friction"] <= 1e-6 * s.scale()


def test_an_infeasible_stance_is_confirmed_through_the_model(method):
    s = _stance((150.0, 150.0), mu=0.3)          # pushes far beyond 0.3 × 250 N
    assert _reference(s)[0] == "infeasible"
    sol = fa.solve(s, NAME)
    assert sol.status == "infeasible", sol.message
    assert sol.extras.get("certified")


def test_solve_cycle_takes_the_fast_path(method):
    stances = [_stance((20.0 * math.cos(k), 30.0 * math.sin(k)), mu=0.4, tilt=0.1 * (k % 3))
               for k in range(12)]
    cs = fa.solve_cycle(stances, NAME)
    assert cs.backend == "fast" and not cs.fallback, cs.fallback
    for s, F, st in zip(stances, cs.forces, cs.status):
        status, G = _reference(s)
        assert st == status == "optimal"
        np.testing.assert_allclose(F, G, atol=1e-6 * s.scale())


def test_required_friction_lies_between_the_nested_models_and_is_the_threshold(method):
    s = _stance((60.0, -45.0), mu=0.5)
    oct_ = fa.required_friction(s, OCTAGON)
    cone = fa.required_friction(s, "exact")
    pyr = fa.required_friction(s, "pyramid")
    assert oct_.status == cone.status == pyr.status == "optimal"
    assert cone.mu * (1 - 1e-6) <= oct_.mu <= pyr.mu * (1 + 1e-6)
    assert oct_.cone == OCTAGON.name
    # the threshold of this file's own feasibility problem (μ scales every contact alike)
    scale = oct_.mu / 0.5
    assert _reference(s, scale * (1 + 1e-4), objective=False)[0] == "optimal"
    assert _reference(s, scale * (1 - 1e-4), objective=False)[0] == "infeasible"


def test_compare_reports_the_model(method):
    stances = [_stance((10.0 * k, -5.0 * k), mu=0.6) for k in range(6)]
    table = fa.compare(stances, methods=[NAME, "qp_pyramid", "socp_cone"], repeats=1)
    row = table.set_index("method").loc[NAME]
    assert row["friction_model"] == OCTAGON.name
    req = max(fa.required_friction(s, OCTAGON).mu for s in stances)
    assert row["walkable_mu"] == pytest.approx(req, rel=2e-3)
    # nested feasible sets: octagon walks where the pyramid does, the cone where the octagon does
    t = table.set_index("method")["walkable_mu"]
    assert t["socp_cone"] <= t[NAME] * (1 + 2e-3) <= t["qp_pyramid"] * (1 + 4e-3)


def test_sensitivity_equals_central_differences(method):
    s = _stance((60.0, -45.0), mu=0.5)
    sens = fa.sensitivity(s, NAME, wrt="load")
    D = sens.derivatives["load"]                           # (n, 3, 6)
    h = 1e-3
    for j in range(6):
        W = np.r_[s.load.force, s.load.moment]
        up, dn = W.copy(), W.copy()
        up[j] += h
        dn[j] -= h
        Fu = fa.solve(s.replace(load=fa.Wrench(force=up[:3], moment=up[3:])), NAME).forces
        Fd = fa.solve(s.replace(load=fa.Wrench(force=dn[:3], moment=dn[3:])), NAME).forces
        np.testing.assert_allclose(D[..., j], (Fu - Fd) / (2 * h), atol=1e-4)
