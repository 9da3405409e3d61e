"""socp_cone, qp_pyramid and lp_pyramid against independent statements of the same problems."""

from __future__ import annotations

import math

import numpy as np
import pytest

import forcealloc as fa
from conftest import four_feet, random_stance
from reference import clarabel_qp, highs_margin_lp, kkt_residual

SEEDS = range(24)
CONVEX = ["socp_cone", "qp_pyramid", "lp_pyramid"]


def _close(a, b, rel=1e-6):
    a, b = np.asarray(a), np.asarray(b)
    scale = max(1.0, float(np.max(np.abs(b))))
    return float(np.max(np.abs(a - b))) <= rel * scale


# The reference is a plain interior-point solve: on an active (curved) cone its forces are
# only accurate to ~√gap, a few 1e-7 of the largest force at gap 1e-11.  Our forces are
# polished to a KKT point, which the KKT test below certifies to 1e-8.
REF_RTOL = {"cone": 5e-6, "pyramid": 1e-6}


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("method,friction", [("socp_cone", "cone"), ("qp_pyramid", "pyramid")])
def test_quadratic_methods_match_direct_clarabel(method, friction, seed):
    s = random_stance(seed, fixed=seed % 3 == 0)
    sol = fa.solve(s, method=method)
    status, forces, obj = clarabel_qp(s, friction)
    assert sol.status == status, (sol.message, status)
    if status == "optimal":
        assert _close(sol.forces, forces, REF_RTOL[friction]), np.max(np.abs(sol.forces - forces))
        assert sol.objective == pytest.approx(obj, rel=1e-7, abs=1e-7)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("method,friction", [("socp_cone", "cone"), ("qp_pyramid", "pyramid")])
def test_quadratic_methods_satisfy_kkt(method, friction, seed):
    s = random_stance(seed, fixed=seed % 3 == 0)
    sol = fa.solve(s, method=method)
    if sol.status == "optimal":
        assert fa.solution.violations(s, sol.forces, friction=friction, contacts=s.free)["count"] == 0
        assert kkt_residual(s, sol.forces, friction, tol=1e-9) < 1e-8


@pytest.mark.parametrize("seed", SEEDS)
def test_quadratic_methods_with_general_objective_and_continuity(seed):
    """Q non-identity, p ≠ 0 and w_c > 0 fold into one quadratic: check against Clarabel."""
    s = random_stance(seed)
    rng = np.random.default_rng(100 + seed)
    n3 = 3 * s.n
    B = rng.normal(size=(n3, n3))
    Q = B @ B.T / n3 + 0.1 * np.eye(n3)
    p = rng.normal(size=n3)
    w_c = 0.5
    Qe = Q + w_c * np.eye(n3)
    pe = p - w_c * s.previous.reshape(-1)
    for method, friction in [("socp_cone", "cone"), ("qp_pyramid", "pyramid")]:
        sol = fa.solve(s, method=method, Q=Q, p=p, w_c=w_c)
        status, forces, obj = clarabel_qp(s, friction, Q=Qe, p=pe)
        assert sol.status == status
        if status == "optimal":
            assert _close(sol.forces, forces, REF_RTOL[friction])
            const = 0.5 * w_c * float(s.previous.reshape(-1) @ s.previous.reshape(-1))
            assert sol.objective == pytest.approx(obj + const, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("seed", SEEDS)
def test_lp_pyramid_matches_highs(seed):
    s = random_stance(seed, fixed=seed % 4 == 1)
    sol = fa.solve(s, method="lp_pyramid")
    status, forces, margin = highs_margin_lp(s)
    assert sol.status == status, sol.message
    if status == "optimal":
        assert sol.objective == pytest.approx(margin, rel=1e-6, abs=1e-6 * s.scale())
        # the LP optimum need not be unique: check our forces reach the margin instead
        loc = s.local_forces(sol.forces)
        k = s.mu / math.sqrt(2)
        free = s.free
        worst = np.min(k[free] * loc[free, 2] - np.max(np.abs(loc[free, :2]), axis=1))
        assert worst >= sol.objective - 1e-6 * s.scale()


@pytest.mark.parametrize("seed", SEEDS)
def test_lp_pyramid_agrees_across_solvers(seed):
    s = random_stance(seed)
    a = fa.solve(s, method="lp_pyramid", solver="HIGHS")
    b = fa.solve(s, method="lp_pyramid", solver="CLARABEL")
    assert a.status == b.status
    if a.status == "optimal":
        assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-6 * s.scale())


@pytest.mark.parametrize("seed", SEEDS)
def test_pyramid_inside_cone_and_cone_optimum_not_worse(seed):
    s = random_stance(seed)
    pyr = fa.solve(s, method="qp_pyramid")
    cone = fa.solve(s, method="socp_cone")
    if pyr.status == "optimal":
        v = fa.solution.violations(s, pyr.forces, friction="cone", contacts=s.free)
        assert v["friction"] <= 1e-6 * s.scale()
        assert cone.status == "optimal"
        assert cone.objective <= pyr.objective + 1e-6 * abs(pyr.objective)


@pytest.mark.parametrize("method", CONVEX)
@pytest.mark.parametrize("seed", range(8))
def test_equilibrium_residual_small(method, seed):
    s = random_stance(seed)
    sol = fa.solve(s, method=method)
    if sol.status == "optimal":
        assert sol.residual <= 1e-6 * s.scale()
        assert sol.forces.shape == (s.n, 3)
        assert not sol.forces.flags.writeable


@pytest.mark.parametrize("method", CONVEX)
@pytest.mark.parametrize("load", [1e-3, 1.0, 250.0, 1e5, 1e7])
def test_scale_invariance(method, load):
    """Forces scale linearly with the load from 1e-3 N to 1e7 N (problems are non-dimensional)."""
    base = fa.Stance(contacts=four_feet(mu=0.5), load=fa.Wrench(force=(-5, 10, -250), moment=(1, 0, 0)))
    ref = fa.solve(base, method=method)
    k = load / 250.0
    s = base.replace(load=fa.Wrench(force=base.load.force * k, moment=base.load.moment * k))
    sol = fa.solve(s, method=method)
    assert sol.status == "optimal", sol.message
    assert sol.residual <= 1e-6 * s.scale()
    if method != "lp_pyramid":  # the LP optimum is not unique
        assert _close(sol.forces / k, ref.forces)
    else:
        assert sol.objective / k == pytest.approx(ref.objective, rel=1e-6)


@pytest.mark.parametrize("method", CONVEX)
def test_too_slippery_is_infeasible_and_says_how_much_friction(method):
    s = fa.Stance(contacts=four_feet(mu=0.1, z=-0.25), load=fa.Wrench(force=(50, 0, -200)))
    sol = fa.solve(s, method=method)
    assert sol.status == "infeasible"
    assert np.all(np.isnan(sol.forces))
    req = sol.extras["required_friction"]
    expected = 0.25 if method == "socp_cone" else 0.25 * math.sqrt(2)
    assert req.mu == pytest.approx(expected, rel=1e-5)
    assert "mu >=" in sol.message
    with pytest.raises(fa.NoSolutionFound) as exc:
        fa.solve(s, method=method, strict=True)
    assert exc.value.solution.status == "infeasible"
    assert exc.value.stance is s


def test_lp_unbounded_when_internal_forces_grow_without_limit():
    """Feet on opposite 45° walls with μ = 2 > √2 can squeeze the body without bound,
    raising every foot's margin (the margin is the smallest over all feet)."""
    contacts = [
        fa.Contact((x, y, -0.2), mu=2.0, normal=(0, -np.sign(y), 1))
        for x in (-0.3, 0.3) for y in (-0.2, 0.2)
    ]
    s = fa.Stance(contacts=contacts, load=fa.Wrench(force=(0, 0, -100)))
    sol = fa.solve(s, method="lp_pyramid")
    assert sol.status == "unbounded", sol.message
    assert highs_margin_lp(s)[0] == "unbounded"
    # bounding the normal forces makes it bounded again
    capped = s.replace(contacts=[c.replace(fz_max=500.0) for c in contacts])
    assert fa.solve(capped, method="lp_pyramid").status == "optimal"
    with pytest.raises(fa.NoSolutionFound):
        fa.solve(s, method="lp_pyramid", strict=True)


def test_qp_unbounded_with_a_linear_objective_pulling_out_internal_force():
    contacts = [
        fa.Contact((0.0, 0.2, 0.0), mu=2.0, normal=(0, -1, 1)),
        fa.Contact((0.0, -0.2, 0.0), mu=2.0, normal=(0, 1, 1)),
        fa.Contact((0.3, 0.0, -0.2), mu=2.0),
    ]
    s = fa.Stance(contacts=contacts, load=fa.Wrench(force=(0, 0, -100)))
    p = np.zeros(9)
    p[1], p[4] = 1.0, -1.0   # reward the squeeze f1_y < 0, f2_y > 0
    sol = fa.solve(s, method="socp_cone", Q=0.0, p=p)
    assert sol.status == "unbounded", sol.message


@pytest.mark.parametrize("method", CONVEX)
def test_fixed_contact_forces_are_imposed(method):
    s = random_stance(3, n=4, level=True, torque=False, bounds=False, fixed=True)
    sol = fa.solve(s, method=method)
    assert sol.status == "optimal"
    (k, f), = s.fixed.items()
    np.testing.assert_allclose(sol.forces[k], f, atol=1e-12)
    assert sol.residual <= 1e-6 * s.scale()


def test_torque_limits_bind_and_hold():
    """A heavy load on legs with weak joints: limits bind but are never exceeded."""
    T = np.array([[0.0, 0.0, 0.3], [0.2, 0.0, 0.05], [0.0, 0.25, 0.0]])
    # leg 1's first joint is weak: the even split (75 N per foot) would need 22.5 N·m of it
    cs = [c.replace(torque_map=T, tau_max=(20.0 if i == 0 else 40.0, 40.0, 40.0))
          for i, c in enumerate(four_feet(mu=0.6))]
    s = fa.Stance(contacts=cs, load=fa.Wrench(force=(0, 0, -300)))
    free = fa.solve(s.replace(contacts=[c.replace(tau_max=None) for c in cs]), method="socp_cone")
    assert abs(free.torques[0][0]) > 20.0  # the limit matters here
    for method in CONVEX:
        sol = fa.solve(s, method=method)
        assert sol.status == "optimal", (method, sol.message)
        for c, tau in zip(cs, sol.torques):
            assert np.all(np.abs(tau) <= c.tau_max * (1 + 1e-6))
        if method != "lp_pyramid":
            assert abs(sol.torques[0][0]) == pytest.approx(20.0, rel=1e-6)  # it binds
    over = s.replace(load=fa.Wrench(force=(0, 0, -2000)))
    sol = fa.solve(over, method="socp_cone")
    assert sol.status == "infeasible"
    assert "torque limits" in sol.message


def test_osqp_and_scs_agree_with_clarabel(quad_stance):
    ref = fa.solve(quad_stance, method="qp_pyramid", solver="CLARABEL")
    osqp = fa.solve(quad_stance, method="qp_pyramid", solver="OSQP")
    assert osqp.solver == "OSQP" and osqp.status == "optimal"
    assert _close(osqp.forces, ref.forces, rel=1e-5)
    scs = fa.solve(quad_stance, method="socp_cone", solver="SCS")
    assert scs.status in ("optimal", "inaccurate")


def test_unknown_solver_lists_the_supported_ones(quad_stance):
    with pytest.raises(fa.ProblemError, match="CLARABEL"):
        fa.solve(quad_stance, method="socp_cone", solver="GUROBI")


def test_unknown_option_is_rejected(quad_stance):
    with pytest.raises(fa.ProblemError, match="w_c"):
        fa.solve(quad_stance, method="qp_pyramid", wc=1.0)


def test_continuity_weight_needs_previous(quad_stance):
    with pytest.raises(fa.ProblemError, match="previous"):
        fa.solve(quad_stance, method="qp_pyramid", w_c=1.0)


def test_continuity_weight_pulls_towards_previous(quad_stance):
    prev = np.tile([0.0, 0.0, 62.5], (4, 1)) + np.array([[0, 0, 30], [0, 0, -30], [0, 0, -30], [0, 0, 30]])
    s = quad_stance.replace(previous=prev)
    d0 = np.abs(fa.solve(s, method="qp_pyramid").forces - prev).max()
    d1 = np.abs(fa.solve(s, method="qp_pyramid", w_c=10.0).forces - prev).max()
    assert d1 < d0


def test_infeasible_for_any_friction_says_why():
    # load line outside the support polygon: no friction can help
    s = fa.Stance(contacts=four_feet(mu=0.5), load=fa.Wrench(force=(0, 0, -200), moment=(0, 200, 0)))
    sol = fa.solve(s, method="socp_cone")
    assert sol.status == "infeasible"
    assert "any friction" in sol.message and "geometry" in sol.message
