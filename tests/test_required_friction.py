"""required_friction against hand-derived cases and against the methods' own feasibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forcealloc as fa
from conftest import four_feet, random_stance


def equal_ratio_stance(k, direction=(1.0, 0.0), mu=0.9):
    """A load built from forces that all sit at tangential/normal ratio k along `direction`.

    Any distribution carries Σ‖f_t‖ ≥ ‖F_t‖ with Σ f_n = −F_z, so its largest ratio is at
    least ‖F_t‖/|F_z| = k: the required μ is exactly k (exact cone).  On the pyramid the
    per-axis bound is μ/√2, so it needs k·max(|d_x|, |d_y|)·√2.
    """
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    cs = four_feet(mu=mu)
    fz = np.array([50.0, 70.0, 60.0, 40.0])
    G = np.column_stack([k * d[0] * fz, k * d[1] * fz, fz])
    s = fa.Stance(contacts=cs)
    W = -s.grasp_matrix() @ G.reshape(-1)
    return s.replace(load=fa.Wrench(force=W[:3], moment=W[3:])), d


@pytest.mark.parametrize("k", [0.0, 0.05, 0.2, 0.7])
@pytest.mark.parametrize("direction", [(1, 0), (0, 1), (1, 1), (3, -1)])
def test_equal_ratio_cases(k, direction):
    s, d = equal_ratio_stance(k, direction)
    exact = fa.required_friction(s, cone="exact")
    assert exact.status == "optimal"
    assert exact.mu == pytest.approx(k, rel=1e-6, abs=1e-9)
    pyr = fa.required_friction(s, cone="pyramid")
    assert pyr.mu == pytest.approx(k * math.sqrt(2) * np.max(np.abs(d)), rel=1e-6, abs=1e-9)
    # the returned distribution is feasible at that friction
    ratio = fa.solution.friction_ratio(s, exact.forces)
    assert np.max(ratio) <= exact.mu * (1 + 1e-5) + 1e-9
    assert s.residual(exact.forces) < 1e-6 * s.scale()


def test_float_and_scale():
    s, _ = equal_ratio_stance(0.3)
    r = fa.required_friction(s)
    assert float(r) == r.mu
    assert r.scale == pytest.approx(0.3 / 0.9, rel=1e-6)
    np.testing.assert_allclose(r.mu_per_contact, r.scale * s.mu)


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("cone,method", [("exact", "socp_cone"), ("pyramid", "qp_pyramid")])
def test_threshold_separates_feasible_from_infeasible(seed, cone, method):
    s = random_stance(seed, torque=False)
    r = fa.required_friction(s, cone=cone)
    if r.status != "optimal" or r.scale == 0:
        return
    above = s.with_mu(s.mu * r.scale * 1.001)
    below = s.with_mu(s.mu * r.scale * 0.99)
    assert fa.solve(above, method=method).status == "optimal"
    assert fa.solve(below, method=method, diagnose=False).status == "infeasible"


def test_infeasible_for_any_friction():
    s = fa.Stance(contacts=four_feet(), load=fa.Wrench(force=(0, 0, -200), moment=(0, 200, 0)))
    r = fa.required_friction(s)
    assert r.status == "infeasible" and r.mu == math.inf     # inf: no friction coefficient works
    assert "any friction" in r.message
    assert np.all(np.isnan(r.forces))


def test_bad_arguments():
    s, _ = equal_ratio_stance(0.1)
    with pytest.raises(fa.ProblemError, match="exact"):
        fa.required_friction(s, cone="round")
    with pytest.raises(fa.ProblemError):
        fa.required_friction("not a stance")


@settings(max_examples=20, deadline=None)
@given(st.floats(0.0, 1.5), st.floats(-math.pi, math.pi))
def test_property_required_mu_never_below_global_ratio(k, angle):
    """‖F_t‖/|F_z| is a lower bound for every stance on level ground (sum of cones)."""
    s, _ = equal_ratio_stance(k, (math.cos(angle), math.sin(angle)))
    # perturb the moment: the bound still holds, the requirement may only grow
    s2 = s.replace(load=fa.Wrench(force=s.load.force, moment=s.load.moment + (1.0, -2.0, 0.5)))
    r = fa.required_friction(s2)
    if r.status == "optimal":
        bound = np.hypot(*s2.load.force[:2]) / abs(s2.load.force[2])
        assert r.mu >= bound * (1 - 1e-6) - 1e-9


# --- against an independent computation, on stances a user may bring ------------------------
from conftest import adversarial_stances  # noqa: E402
import reference as R  # noqa: E402


def _reference_bracket(s, cone):
    """[λ_lo, λ_hi] of the independent reference (tests/reference.py): polygonal friction
    solved by HiGHS's simplex, bisected.  λ_lo: the outer polygon (for the exact cone) with
    every inequality relaxed by the truthfulness tolerance 1e-6 σ — below it nothing holds the
    stance even within the tolerance; λ_hi: the inner polygon, exact — a distribution exists."""
    sig = s.scale()
    if cone == "exact":
        lo = R.polygon_required_friction(s, cone="exact", sides=128, slack=1e-6 * sig)
        hi = R.polygon_required_friction(s, cone="exact", sides=128, inner=True)
    else:
        lo = R.polygon_required_friction(s, cone="pyramid", slack=1e-6 * sig)
        hi = R.polygon_required_friction(s, cone="pyramid")
    return lo, hi


@pytest.mark.parametrize("cone", ["exact", "pyramid"])
@settings(max_examples=110, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(s=adversarial_stances())
def test_required_friction_against_an_independent_bisection(cone, s):
    r = fa.required_friction(s, cone=cone)
    lo, hi = _reference_bracket(s, cone)
    if lo is None or hi is None:                      # HiGHS could not decide somewhere
        return
    assert r.status in ("optimal", "infeasible", "inaccurate")
    if math.isinf(hi):
        # the reference holds nothing for any friction: neither may we
        assert r.status in ("infeasible", "inaccurate") and r.mu == math.inf or (
            lo < math.inf and r.mu >= lo * (1 - 1e-6)), (r.status, r.mu, lo, hi, r.message)
        return
    if r.status == "infeasible":
        pytest.fail(f"required_friction says infeasible ({r.message}); the reference holds the "
                    f"stance at mu in [{lo}, {hi}]")
    # the certified answer (λ, the scale on every contact's μ) lies between the relaxed and
    # the exact reference values; an unclosed bracket at least overlaps them
    lam = r.scale
    mmax = max(s.mu[s.free])
    if r.status == "inaccurate":
        b_lo, b_hi = r.bracket[0] / mmax, r.bracket[1] / mmax
        assert b_lo <= hi * (1 + 1e-6) + 1e-12 and b_hi >= lo * (1 - 1e-6) - 1e-12, (r.bracket, lo, hi)
        assert b_hi - b_lo <= 1e-3 * b_hi, r.message      # still narrow: only the last digits open
    else:
        assert lo * (1 - 1e-6) - 1e-12 <= lam <= hi * (1 + 1e-6) + 1e-12, (r.status, lam, lo, hi)
    assert r.mu == pytest.approx(lam * mmax, rel=1e-12)
    # and the returned distribution holds the stance at that friction
    from forcealloc.solution import violations

    v = violations(s, r.forces, friction="none", contacts=s.free)
    assert all(v[k] <= 1e-6 * s.scale() for k in ("equilibrium", "normal_min", "normal_max", "torque"))
    if cone == "exact":
        need = fa.solution.friction_ratio(s, r.forces) / s.mu
        assert np.max(need[s.free]) <= lam * (1 + 1e-9) + 1e-12
    # the certified bracket contains the answer
    assert r.bracket[0] <= r.mu * (1 + 1e-12) and r.bracket[1] == pytest.approx(r.mu, rel=1e-12)
    if r.status == "optimal":
        assert r.bracket[1] - r.bracket[0] <= 1e-6 * r.bracket[1] + 1e-12
