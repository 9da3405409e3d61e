"""fa.Statement: its emitters against independent statements of the same problem (this
suite's Clarabel and HiGHS programs in tests/reference.py), against each other (the CVXPY
path, the fast path, the CasADi program), and its checks against a perturbation of a known
answer and against the per-stance check on random forces (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import forcealloc as fa
from forcealloc.batch import group
from conftest import four_feet, random_stance
from reference import clarabel_qp, highs_margin_lp

CONE, PYRAMID = fa.EXACT_CONE, fa.INSCRIBED_PYRAMID
SEEDS = range(12)


def _tol(stance):
    return 1e-5 * stance.scale()


@pytest.mark.parametrize("bad, fix", [
    ({"friction": "conee"}, "Did you mean 'cone'"),
    ({"friction": "cone", "objective": "margin"}, "polyhedral"),
    ({"friction": "cone", "objective": "min"}, "'quadratic', 'margin'"),
    ({"friction": "cone", "enforces": "friction"}, "sequence of family names"),
    ({"friction": "cone", "enforces": ("friction", "torques")}, "'torque'"),
    ({"friction": "cone", "equilibrium": "approx"}, "'exact', 'soft'"),
])
def test_bad_statements_are_typed_errors_that_say_the_fix(bad, fix):
    with pytest.raises(fa.ProblemError, match=fix):
        fa.Statement(**bad)


@pytest.mark.parametrize("name", ["socp_cone", "qp_pyramid", "lp_pyramid", "compact_dual_lp",
                                  "balance_qp", "smooth_cone", "pseudo_inverse"])
def test_every_method_has_the_statement_it_is_checked_against(name):
    spec = fa.get_method(name)
    st_ = fa.Statement.of(spec)
    assert st_.friction == spec.friction and st_.equilibrium == spec.equilibrium
    assert set(st_.enforces) == set(spec.enforced({}))
    if spec.statement is not None:                # declared: the same problem, same objective
        assert st_ == spec.statement
        assert spec.differentiable == st_.objective


def test_a_spec_refuses_a_statement_of_another_friction_model():
    with pytest.raises(fa.ProblemError, match="statement's friction model 'pyramid'"):
        fa.MethodSpec(name="_x", kind="QP", backend="cvxpy", reference="", friction="cone",
                      solve=lambda *a: None, statement=fa.Statement(PYRAMID))
    with pytest.raises(fa.ProblemError, match="contradicts"):
        fa.MethodSpec(name="_x", kind="QP", backend="cvxpy", reference="", friction="cone",
                      solve=lambda *a: None, statement=fa.Statement(CONE), differentiable="margin")


@pytest.mark.parametrize("model", [CONE, PYRAMID], ids=lambda m: m.name)
@pytest.mark.parametrize("seed", SEEDS)
def test_the_quadratic_statement_is_the_reference_qp(model, seed):
    """The CVXPY emitter and the fast-path emitter solve this suite's own Clarabel program of
    the same problem (min ½‖G‖², equilibrium, the model, bounds, torque limits)."""
    stance = random_stance(seed)
    statement = fa.Statement(model)
    status, F_ref, obj_ref = clarabel_qp(stance, "cone" if model is CONE else "pyramid")
    raw = statement.solve_stance(stance, None, {}, solvers=("CLARABEL",))
    res = statement.solve_batch(group([stance])[0], {})
    assert raw.status == str(res.status[0]) == status
    if status != "optimal":
        return
    tol = _tol(stance)
    assert np.abs(raw.forces - F_ref).max() <= tol
    free = list(stance.free)
    assert np.abs(res.forces[0] - F_ref[free]).max() <= tol
    assert not statement.violated(stance, raw.forces)
    assert statement.verify(group([stance])[0], res.forces)[0]


@pytest.mark.parametrize("seed", SEEDS)
def test_the_margin_statement_is_the_reference_lp(seed):
    """The margin LP's optimal value (the friction margin s, unique even where its forces are
    not) through CVXPY and the fast path, against HiGHS on this suite's own statement."""
    stance = random_stance(seed, fixed=False)
    statement = fa.Statement(PYRAMID, "margin")
    status, _, s_ref = highs_margin_lp(stance)
    raw = statement.solve_stance(stance, None, {}, solvers=("HIGHS", "CLARABEL"))
    res = statement.solve_batch(group([stance])[0], {})
    assert raw.status == str(res.status[0]) == status
    if status == "optimal":
        assert raw.objective == pytest.approx(s_ref, rel=1e-6, abs=1e-6 * stance.scale())
        assert not statement.violated(stance, raw.forces)


@pytest.mark.parametrize("objective", ["quadratic", "margin"])
def test_the_symbolic_program_is_the_same_problem(objective):
    """The CasADi program the derivatives are taken through: at the solved forces its rows
    hold (≤ 0), its equalities are met and its objective is the method's objective."""
    import casadi as ca

    stance = fa.Stance(contacts=four_feet(mu=0.6), load=fa.Wrench(force=(15, -10, -250)))
    statement = fa.Statement(PYRAMID, objective)
    raw = statement.solve_stance(stance, None, {}, solvers=("CLARABEL", "HIGHS"))
    assert raw.status == "optimal"
    prog = statement.program(stance, {})
    G = raw.forces[list(prog.free)].reshape(-1)
    x = np.concatenate([G, [raw.objective]]) if objective == "margin" else G
    f = ca.Function("f", [prog.x, prog.theta_vec], [prog.f, prog.eq, prog.rows])
    from forcealloc.sensitivity.program import _theta0

    val, eq, rows = (np.asarray(v, dtype=float).ravel() for v in f(x, _theta0(stance)))
    tol = _tol(stance)
    assert np.abs(eq).max() <= tol and rows.max() <= tol
    expected = -raw.objective if objective == "margin" else raw.objective
    assert val[0] == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_the_check_finds_what_a_perturbation_breaks():
    stance = fa.Stance(contacts=four_feet(mu=0.5), load=fa.Wrench(force=(0, 0, -200)))
    statement = fa.Statement(CONE)
    F = statement.solve_stance(stance, None, {}, solvers=("CLARABEL",)).forces
    assert not statement.violated(stance, F)
    pushed = F.copy()
    pushed[0, 0] += 60.0                       # 60 N sideways on a foot carrying 50 N
    pushed[1, 0] -= 60.0                       # (the load still balanced in force)
    bad = statement.violated(stance, pushed)
    assert "friction" in bad and bad["friction"] > 0
    assert not fa.Statement(CONE, enforces=("normal_min",)).violated(stance, pushed).get("friction")
    b = group([stance])[0]
    assert statement.verify(b, F[None])[0] and not statement.verify(b, pushed[None])[0]


#: The (statement, verdict) pairs the property below met, to show it met both verdicts.
_SEEN: set = set()


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.0, 3.0), balanced=st.booleans(),
       model=st.sampled_from([CONE, PYRAMID, fa.OUTER_PYRAMID]))
def test_the_batch_check_is_the_stance_check(seed, scale, balanced, model):
    """verify (vectorised over a batch) and violated (one stance, the per-family formulas of
    forcealloc.solution) agree on random forces — an optimum moved along the internal forces
    (equilibrium kept: friction and bounds go either way) or by any noise — except within a
    hair of the tolerance itself."""
    stance = random_stance(seed, fixed=False)
    statement = fa.Statement(model)
    rng = np.random.default_rng(seed)
    F = statement.solve_stance(stance, None, {}, solvers=("CLARABEL",)).forces \
        if model is not fa.OUTER_PYRAMID else None
    if F is None or not np.all(np.isfinite(F)):
        F = np.tile([0.0, 0.0, -stance.load.force[2] / stance.n], (stance.n, 1))
    noise = scale * rng.normal(scale=10.0, size=F.size)
    if balanced:                                   # in the null space of the grasp matrix
        A = fa.grasp_matrix(stance.positions)
        noise -= np.linalg.pinv(A) @ (A @ noise)
    F = F + noise.reshape(F.shape)
    bad = statement.violated(stance, F)
    ok = statement.verify(group([stance])[0], F[None])[0]
    found = statement.violations(stance, F)
    tol = 1e-6 * stance.scale()
    near = any(abs(found[k] - tol) <= 1e-9 * stance.scale() for k in statement.checked)
    if not near:
        assert ok == (not bad), (bad, found)
        _SEEN.add(bool(ok))
    assert math.isfinite(found["equilibrium"])


def test_the_property_met_both_verdicts():
    """Run after the property above (file order): it saw forces that pass and forces that
    fail, so its agreement is not vacuous."""
    if not _SEEN:
        pytest.skip("the property test did not run in this process")
    assert _SEEN == {True, False}
