"""fa.sensitivity against independent truths.

* central finite differences of the method's own answer (``fa.solve`` on perturbed stances,
  polished solutions) — on hypothesis-generated stances, with friction, bounds and cones
  active or not;
* a hand-derived case: the minimum-norm forces of a level stance with no active row are
  G = −A⁺W, so ∂G/∂W = −A⁺ exactly;
* the envelope theorem: the optimal value's gradient against finite differences of the value;
* refusals that say why: no optimum, a weakly active row, a method without derivatives.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forcealloc as fa

from conftest import central_differences, perturbed, random_stance

#: The QP's declarative reference, tight (Clarabel's defaults leave ~1e-8 of the forces, which
#: central differences with h = 1e-5 would amplify to 1e-3).
TIGHT = {"qp_pyramid": {"solver_options": {"tol_gap_abs": 1e-13, "tol_gap_rel": 1e-13,
                                           "tol_feas": 1e-13}}}


def _fd(s, method, name, shape, h=1e-5, value=False):
    return central_differences(s, method, name, shape, h=h, value=value, **TIGHT.get(method, {}))


def _agree(ana, num, scale):
    """Relative error ≤ 1e-5 of the derivative's size, above a floor of 1e-7 of the force scale
    per unit parameter: even at 1e-13 an interior-point reference depends ~1e-8 σ on rows near
    activity (a "derivative" of ~1e-6 N per unit μ where the exact one is 0)."""
    assert np.abs(ana - num).max() <= 1e-5 * max(np.abs(num).max(), 1e-3 * scale) + 1e-7 * scale


#: Central differences are a truth only away from infeasibility: within 1 % of it (the
#: friction scale λ of fa.required_friction above this) the optimum moves like 1/(1 − λ) per
#: unit parameter and the reference solver's error dominates a 1e-5 step (a CI run drew
#: λ = 0.9994, four cones active with multipliers ≈ 2000: the difference went 0.05 → 0.97 →
#: 1.55 → 56 N per unit load as h went 1e-3 → 1e-6, the analytic derivative fixed).
FD_LAMBDA_MAX = 0.99


@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), method=st.sampled_from(["qp_pyramid", "socp_cone"]),
       low_mu=st.booleans())
def test_derivatives_equal_central_differences(seed, method, low_mu):
    rng = np.random.default_rng(seed)
    s = random_stance(seed, n=int(rng.integers(3, 6)), bounds=True, torque=bool(rng.integers(2)),
                      mu=(0.2, 0.35) if low_mu else (0.5, 1.0))
    try:
        d = fa.sensitivity(s, method, step=1e-5)     # valid over the differences' step
    except fa.NotDifferentiable:
        return          # infeasible, or an active set that changes within the step
    if fa.required_friction(s, cone=fa.get_method(method).friction).scale > FD_LAMBDA_MAX:
        return          # at the edge of feasibility: the reference is not one (FD_LAMBDA_MAX)
    scale = np.abs(d.forces).max()
    for name in ("load", "positions", "mu", "fz_min", "fz_max"):
        _agree(d[name], _fd(s, method, name, d[name].shape[2:]), scale / max(1.0, np.abs(s.positions).max()))


def _near_a_bound(slack):
    """Four level feet, nothing active, then foot c0's fz_max set ``slack`` newtons above the
    normal force it carries: a row that activates after a tiny change of the load."""
    feet = [(-0.3, 0.2, -0.25), (0.3, 0.2, -0.25), (-0.3, -0.2, -0.25), (0.3, -0.22, -0.25)]
    s = fa.Stance(contacts=[fa.Contact(p, mu=0.8) for p in feet],
                  load=fa.Wrench(force=(5, -3, -200), moment=(2, 1, 0.5)))
    fn0 = fa.solve(s, "qp_pyramid").forces[0, 2]
    cs = list(s.contacts)
    cs[0] = cs[0].replace(fz_max=fn0 + slack)
    return s.replace(contacts=tuple(cs))


def test_a_derivative_is_refused_over_a_step_that_changes_the_active_set():
    """fz_max 1e-4 N above the load of c0: valid_step of F_x is slack / |∂f_n/∂F_x| (the row's
    rate, by hand: the derivative's own entry); over 1e-3 N central differences straddle the
    kink (error ≈ 0.5) and the derivative is refused naming the row; over 1e-5 N they agree
    and it is returned; step=0 gives the local derivative whatever the step."""
    s = _near_a_bound(1e-4)
    d = fa.sensitivity(s, "qp_pyramid", wrt="load", step=0)
    assert d.active == []
    rate = np.abs(d["load"][0, 2, :])                      # ∂f_n of c0 / ∂W (level: f_n = f_z)
    np.testing.assert_allclose(d.valid_step["load"][:5], 1e-4 / rate[:5], rtol=1e-3)
    with pytest.raises(fa.NotDifferentiable, match=r"load\[0\].*normal_max row of c0"):
        fa.sensitivity(s, "qp_pyramid", wrt="load", step=1e-3)
    assert np.abs(_fd(s, "qp_pyramid", "load", (6,), h=1e-3) - d["load"]).max() > 0.1
    ok = fa.sensitivity(s, "qp_pyramid", wrt="load", step=1e-5)
    _agree(ok["load"], _fd(s, "qp_pyramid", "load", (6,), h=1e-5), np.abs(ok.forces).max())
    assert set(ok.valid_step) == {"load"}
    with pytest.raises(fa.ProblemError, match="step"):
        fa.sensitivity(s, "qp_pyramid", wrt="load", step=-1.0)


def test_active_friction_is_differentiated_too():
    """Low μ: friction rows (pyramid) and cones (exact) active — their curvature and μ's role
    in them are in the derivative."""
    hit = {"qp_pyramid": 0, "socp_cone": 0}
    for seed in range(2, 12):
        s = random_stance(seed, n=4, bounds=True, mu=(0.2, 0.3))
        for method in hit:
            try:
                d = fa.sensitivity(s, method, wrt=("load", "mu"))
            except fa.NotDifferentiable:
                continue
            if not any(fam == "friction" for fam, _, _ in d.active):
                continue
            hit[method] += 1
            scale = np.abs(d.forces).max()
            _agree(d["mu"], _fd(s, method, "mu", (s.n,)), scale)
            _agree(d["load"], _fd(s, method, "load", (6,)), scale)
    assert min(hit.values()) >= 2, hit


def test_minimum_norm_forces_have_the_pseudo_inverse_as_derivative():
    s = fa.Stance(contacts=[fa.Contact(p, mu=1.0) for p in
                            [(0.3, 0.2, -0.25), (-0.3, 0.2, -0.25), (-0.3, -0.2, -0.25), (0.3, -0.2, -0.25)]],
                  load=fa.Wrench(force=(3, -2, -200), moment=(1, -1, 0.5)))
    d = fa.sensitivity(s, "qp_pyramid", wrt="load")
    assert d.active == []
    np.testing.assert_allclose(d["load"].reshape(12, 6), -np.linalg.pinv(s.grasp_matrix()), atol=1e-12)
    # the value ½‖G‖² has gradient Gᵀ ∂G/∂W
    np.testing.assert_allclose(d.value_gradient["load"], d.forces.reshape(-1) @ d["load"].reshape(12, 6),
                               atol=1e-9)


@pytest.mark.parametrize("method", ["qp_pyramid", "socp_cone", "lp_pyramid"])
def test_value_gradient_is_the_envelope_theorem(method):
    for seed in range(3, 12):
        s = random_stance(seed, n=4, bounds=True, mu=(0.25, 0.5))
        try:
            d = fa.sensitivity(s, method, wrt=("load", "mu"))
        except fa.NotDifferentiable:
            continue
        for name in ("load", "mu"):
            num = _fd(s, method, name, d.value_gradient[name].shape, value=True)
            assert np.abs(d.value_gradient[name] - num).max() <= 1e-5 * max(1.0, np.abs(num).max())
        return
    pytest.fail("no differentiable stance among the seeds")


def test_the_lp_gives_its_value_and_says_when_its_forces_have_no_derivative():
    found = {"value_only": 0, "both": 0}
    for seed in range(0, 14):
        s = random_stance(seed, n=4, bounds=True, mu=(0.3, 0.6))
        try:
            d = fa.sensitivity(s, "lp_pyramid", wrt="load")
        except fa.NotDifferentiable as e:
            assert "not unique" in str(e) or "infeasible" in str(e) or "weakly" in str(e)
            continue
        if d.derivatives is None:
            found["value_only"] += 1
            assert "not unique" in d.note
            with pytest.raises(fa.NotDifferentiable, match="not unique"):
                d["load"]
        else:
            found["both"] += 1
    assert sum(found.values()) >= 2


def test_refusals_say_why():
    s = random_stance(3, n=4)
    with pytest.raises(fa.ProblemError, match="wrt"):
        fa.sensitivity(s, "qp_pyramid", wrt="stiffness")
    with pytest.raises(fa.ProblemError, match="not differentiated"):
        fa.sensitivity(s, "lp_pyramid", Q=2.0)
    low = s.with_mu(0.01)
    with pytest.raises(fa.NotDifferentiable, match="infeasible"):
        fa.sensitivity(low, "socp_cone")
    # a row made weakly active: a normal bound exactly at the optimum's normal force
    sol = fa.solve(s, "qp_pyramid")
    i = int(np.argmin(s.local_forces(sol.forces)[:, 2]))
    fn = s.local_forces(sol.forces)[i, 2]
    cs = list(s.contacts)
    cs[i] = cs[i].replace(fz_min=fn)
    with pytest.raises(fa.NotDifferentiable, match="weakly active"):
        fa.sensitivity(s.replace(contacts=tuple(cs)), "qp_pyramid")


def _wave(**p):
    return fa.examples.jung_baek_wave(samples=36, **p)


@pytest.mark.parametrize("method", ["socp_cone", "qp_pyramid"])
def test_required_mu_gradient_by_the_argmax_rule_equals_finite_differences(method):
    """The arg-max rule through the active sample against central differences of the whole
    pipeline (gait → cycle → solve → largest friction ratio), for gait parameters."""
    params = {"speed": 1.6, "stroke": 0.7, "height": 1.0, "swing_height": 0.03}
    g = fa.required_mu_gradient(_wave(**params), method, gait=_wave, gait_params=params)
    assert set(g.gait) == set(params) and g.runner_up < g.required_mu
    for name, v in params.items():
        h = 1e-4 * v
        up, dn = (fa.solve_cycle(_wave(**{**params, name: v + s * h}), method).required_mu
                  for s in (1, -1))
        fd = (up - dn) / (2 * h)
        assert abs(g.gait[name] - fd) <= 1e-4 * max(abs(fd), 1e-2), (name, g.gait[name], fd)


def test_required_mu_gradient_wrt_the_active_samples_stance():
    stances = fa.examples.random_sequence(30, seed=2, mu=(0.6, 1.0))
    g = fa.required_mu_gradient(stances, "socp_cone", wrt=("load", "mu"))
    k = g.sample
    for name, n in (("load", 6), ("mu", stances[k].n)):
        num = np.zeros(n)
        for j in range(n):
            vals = []
            for s in (1, -1):
                st2 = stances[:k] + [perturbed(stances[k], name, j, s * 1e-4)] + stances[k + 1:]
                vals.append(fa.solve_cycle(st2, "socp_cone", continuity="none").required_mu)
            num[j] = (vals[0] - vals[1]) / 2e-4
        np.testing.assert_allclose(g.stance[name], num, atol=1e-5 * max(1.0, np.abs(num).max()))


def test_a_tie_at_the_maximum_is_said_and_symmetric_ties_still_have_gait_derivatives():
    """The wave gait's mirrored legs tie at the largest ratio: no gradient with respect to one
    sample's parameters, but the gait parameters move the tied ratios alike."""
    c = _wave(speed=1.6)
    with pytest.raises(fa.NotDifferentiable, match="pairs"):
        fa.required_mu_gradient(c, "socp_cone")
    params = {"speed": 1.6}
    g = fa.required_mu_gradient(c, "socp_cone", gait=_wave, gait_params=params)
    assert g.stance == {} and "speed" in g.gait


@pytest.mark.parametrize("method", ["pseudo_inverse", "jung_baek_target"])
@pytest.mark.parametrize("seed", [2, 5, 9])
def test_closed_forms_derivatives_equal_central_differences(method, seed):
    """The closed forms differentiate their own formula (checked to reproduce the answer)."""
    s = fa.examples.random_sequence(3, level=True, seed=seed)[1]
    d = fa.sensitivity(s, method)
    scale = np.abs(d.forces).max()
    for name in ("load", "positions"):
        _agree(d[name], _fd(s, method, name, d[name].shape[2:]), scale)
    assert np.all(d["mu"] == 0.0)           # these methods ignore μ


def test_jung_baek_target_gait_gradient_through_prescribed_tangential_forces():
    """On the wave the tangential forces are prescribed by the gait (the pantographs' driving
    forces): they move with the gait parameters and enter the chain rule."""
    params = {"speed": 1.6, "stroke": 0.7, "height": 1.0}
    g = fa.required_mu_gradient(_wave(**params), "jung_baek_target", gait=_wave, gait_params=params)
    for name, v in params.items():
        h = 1e-4 * v
        up, dn = (fa.solve_cycle(_wave(**{**params, name: v + s * h}), "jung_baek_target").required_mu
                  for s in (1, -1))
        fd = (up - dn) / (2 * h)
        assert abs(g.gait[name] - fd) <= 1e-5 * max(abs(fd), 1e-2), (name, g.gait[name], fd)


@pytest.mark.parametrize("method", ["socp_cone", "qp_pyramid"])
def test_walkable_mu_gradient_equals_finite_differences_of_the_bisection(method):
    """Walkable μ = the largest friction threshold over the samples (checked against the
    bisection of fa.walkable_mu), its gait derivative through the threshold program's KKT
    conditions (an unloaded foot at a cone's apex included) against central differences of
    fa.walkable_mu itself."""
    params = {"speed": 1.6, "stroke": 0.7, "height": 1.0}
    c = _wave(**params)
    g = fa.walkable_mu_gradient(c, method, gait=_wave, gait_params=params)
    assert abs(g.required_mu - fa.walkable_mu(c, method, rtol=1e-9)) <= 1e-6 * g.required_mu
    for name, v in params.items():
        h = 1e-4 * v
        up, dn = (fa.walkable_mu(_wave(**{**params, name: v + s * h}), method, rtol=1e-10)
                  for s in (1, -1))
        fd = (up - dn) / (2 * h)
        assert abs(g.gait[name] - fd) <= 1e-4 * max(abs(fd), 1e-2), (name, g.gait[name], fd)
    with pytest.raises(fa.NotApplicable, match="threshold"):
        fa.walkable_mu_gradient(c, "jung_baek_target")
