"""compact_dual_lp, chen_reduced_qp, analytical_equal_ratio and the Jung–Baek family."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import forcealloc as fa
from conftest import four_feet, random_stance
from reference import highs_margin_lp

LEVEL_ONLY = ["pseudo_inverse", "jung_baek_target", "jung_baek_opt", "chen_reduced_qp",
              "analytical_equal_ratio"]


def close(a, b, rel=1e-6):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b))) <= rel * max(1.0, float(np.max(np.abs(b))))


# --- registry-wide ----------------------------------------------------------------------
def test_all_nine_methods_registered():
    classical = {"pseudo_inverse", "jung_baek_target", "jung_baek_opt", "lp_pyramid",
                 "compact_dual_lp", "qp_pyramid", "socp_cone", "chen_reduced_qp",
                 "analytical_equal_ratio"}
    assert set(fa.method_names()) == classical | {"balance_qp", "smooth_cone", "min_torque"}
    df = fa.methods().set_index("name")
    assert set(df.index[df.backend == "casadi"]) == {"balance_qp", "smooth_cone", "min_torque"}
    df = fa.methods().set_index("name")
    assert df.loc["chen_reduced_qp", "kind"] == "reduced QP"
    assert df.loc["pseudo_inverse", "kind"] == "closed-form"
    assert df.loc["compact_dual_lp", "kind"] == "LP"


@pytest.mark.parametrize("method", LEVEL_ONLY)
def test_level_ground_methods_refuse_tilted_normals(method):
    s = random_stance(0, n=4, level=False)
    with pytest.raises(fa.NotApplicable, match="level ground"):
        fa.solve(s, method=method)


@pytest.mark.parametrize("method", LEVEL_ONLY)
def test_level_ground_methods_need_three_feet(method):
    s = fa.Stance(contacts=four_feet()[:2], load=fa.Wrench(force=(0, 0, -100)))
    with pytest.raises(fa.NotApplicable, match="at least 3"):
        fa.solve(s, method=method)


EXACT = sorted(m for m in fa.method_names() if fa.get_method(m).equilibrium == "exact")


@pytest.mark.parametrize("method", EXACT)
@pytest.mark.parametrize("seed", range(6))
def test_every_optimal_solution_is_in_equilibrium(method, seed):
    s = random_stance(seed, level=True, torque=False, mu=(0.6, 1.0))
    if method == "min_torque":      # it minimises joint torques: every foot needs a torque map
        s = s.replace(contacts=[c.replace(torque_map=0.3 * np.eye(3) + 0.05 * k)
                                for k, c in enumerate(s.contacts)])
    sol = fa.solve(s, method=method)
    if sol.status == "optimal":
        assert sol.residual <= 1e-6 * s.scale(), sol.residual
        assert sol.forces.shape == (s.n, 3) and np.all(np.isfinite(sol.forces))


# --- compact-dual LP ------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(20))
def test_compact_dual_reaches_the_lp_optimum(seed):
    s = random_stance(seed, fixed=seed % 4 == 2)
    lp = fa.solve(s, method="lp_pyramid")
    cd = fa.solve(s, method="compact_dual_lp")
    assert cd.status == lp.status, cd.message
    if lp.status == "optimal":
        assert cd.objective == pytest.approx(lp.objective, rel=1e-6, abs=1e-6 * s.scale())
        # LP duality: the dual optimum equals the primal margin
        assert cd.extras["dual_objective"] == pytest.approx(cd.objective, rel=1e-6, abs=1e-6 * s.scale())
        assert cd.residual <= 1e-6 * s.scale()
        v = fa.solution.violations(s, cd.forces, friction="pyramid", contacts=s.free)
        assert v["count"] == 0
        # and the recovered forces reach the margin on every foot
        loc = s.local_forces(cd.forces)[s.free]
        k = s.mu[s.free] / math.sqrt(2)
        assert np.min(k * loc[:, 2] - np.max(np.abs(loc[:, :2]), axis=1)) >= cd.objective - 1e-6 * s.scale()


def test_compact_dual_is_compact():
    s = random_stance(1, n=4, torque=False, bounds=False)
    sizes = fa.solve(s, method="compact_dual_lp").extras["sizes"]
    # 4 feet: 16 pyramid rows + 4 rows f_n >= 0 + s >= 0
    assert sizes["primal"] == {"variables": 13, "equalities": 6, "inequalities": 21}
    assert sizes["dual"]["equalities"] == 7   # 12 − rank 6 + the margin
    assert sizes["reduced_primal"]["variables"] == 7


def test_compact_dual_statuses_by_duality():
    slippery = fa.Stance(contacts=four_feet(mu=0.1), load=fa.Wrench(force=(50, 0, -200)))
    assert fa.solve(slippery, method="compact_dual_lp").status == "infeasible"
    walls = [fa.Contact((x, y, -0.2), mu=2.0, normal=(0, -np.sign(y), 1))
             for x in (-0.3, 0.3) for y in (-0.2, 0.2)]
    squeeze = fa.Stance(contacts=walls, load=fa.Wrench(force=(0, 0, -100)))
    assert highs_margin_lp(squeeze)[0] == "unbounded"
    assert fa.solve(squeeze, method="compact_dual_lp").status == "unbounded"


# --- Chen's reduced QP ----------------------------------------------------------------
def direct_chen(stance, axis=None):
    """Chen's reduced problem stated directly over G in CVXPY (no elimination)."""
    free = stance.free
    W = stance.reduced_load()
    kx, ky = W[0] / W[2], W[1] / W[2]
    if axis is None:
        axis = "y" if abs(ky) >= abs(kx) else "x"
    a, b = (0, 1) if axis == "x" else (1, 0)
    k = (kx, ky)[a]
    G = cp.Variable((len(free), 3))
    cons = []
    P = stance.positions[free]
    cons.append(cp.sum(G, axis=0) == -W[:3])
    mom = sum(cp.hstack([P[i, 1] * G[i, 2] - P[i, 2] * G[i, 1], P[i, 2] * G[i, 0] - P[i, 0] * G[i, 2],
                         P[i, 0] * G[i, 1] - P[i, 1] * G[i, 0]]) for i in range(len(free)))
    cons.append(mom == -W[3:])
    for j, i in enumerate(free):
        c = stance.contacts[i]
        mus = math.sqrt(c.mu ** 2 - k ** 2)
        cons += [G[j, a] == k * G[j, 2], cp.abs(G[j, b]) <= mus * G[j, 2], G[j, 2] >= c.fz_min]
        if c.torque_map is not None and c.tau_max is not None:
            cons.append(cp.abs(c.torque_map @ G[j]) <= c.tau_max)
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(G)), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    forces = stance.fixed_forces()
    if prob.status == "optimal":
        forces[free] = G.value
        return "optimal", forces
    return prob.status, None


def chen_stance(seed, n=3, fixed=False, torque=False):
    rng = np.random.default_rng(seed)
    cs = four_feet(mu=float(rng.uniform(0.3, 0.8)))
    cs = [c.replace(position=c.position + rng.uniform(-0.03, 0.03, 3)) for c in cs]
    if torque:
        cs = [c.replace(torque_map=rng.normal(size=(3, 3)) * 0.2, tau_max=60.0) for c in cs]
    idx = [0, 1, 2, 3] if n == 4 else [0, 1, 3]
    load = fa.Wrench(force=(rng.uniform(-15, 15), rng.uniform(-15, 15), -250.0),
                     moment=rng.uniform(-3, 3, 3))
    if n == 3:  # CoM well inside the triangle of legs 1, 2, 4
        load = fa.Wrench(force=load.force, moment=load.moment + np.cross((0.1, 0.07, 0), (0, 0, -250.0)))
    fix = None
    if fixed:
        idx = [0, 1, 2, 3]
        f3 = np.array([0.0, 0.0, rng.uniform(5, 40)])
        f3[:2] = load.force[:2] / load.force[2] * f3[2]   # at the global ratio (Chen's δ f_j)
        fix = {2: f3}
    return fa.Stance(contacts=[cs[i] for i in idx], load=load, fixed=fix)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("case", ["three", "four_one_fixed", "four", "three_torque"])
def test_chen_equals_direct_statement(seed, case):
    s = {"three": lambda: chen_stance(seed),
         "four_one_fixed": lambda: chen_stance(seed, fixed=True),
         "four": lambda: chen_stance(seed, n=4),
         "three_torque": lambda: chen_stance(seed, torque=True)}[case]()
    sol = fa.solve(s, method="chen_reduced_qp")
    status, forces = direct_chen(s)
    assert sol.status == status, sol.message
    if status == "optimal":
        assert close(sol.forces, forces, 1e-6), np.max(np.abs(sol.forces - forces))
        dim = sol.extras["sizes"]["reduced"]
        assert dim == (3 if case == "four" else 1)
        assert (sol.solver == "closed-form") == (dim == 1)


@pytest.mark.parametrize("seed", range(12))
def test_chen_closed_form_equals_generic_qp(seed):
    s = chen_stance(seed, torque=seed % 2 == 0)
    a = fa.solve(s, method="chen_reduced_qp")
    b = fa.solve(s, method="chen_reduced_qp", closed_form=False)
    assert a.solver == "closed-form" and b.solver == "CLARABEL"
    assert a.status == b.status
    if a.status == "optimal":
        assert close(a.forces, b.forces, 1e-7)
        lo, hi = a.extras["interval"]
        assert lo - 1e-9 <= a.extras["x"][0] <= hi + 1e-9


def test_chen_keeps_feet_in_the_exact_cone_at_the_global_ratio():
    s = chen_stance(3)
    sol = fa.solve(s, method="chen_reduced_qp")
    assert sol.status == "optimal"
    W = s.reduced_load()
    k = W[1] / W[2] if sol.extras["axis"] == "y" else W[0] / W[2]
    a = 1 if sol.extras["axis"] == "y" else 0
    np.testing.assert_allclose(sol.forces[:, a], k * sol.forces[:, 2], atol=1e-9)
    assert np.all(sol.friction_ratio <= s.mu + 1e-9)


def test_chen_mu_below_global_ratio_is_infeasible_with_reason():
    s = fa.Stance(contacts=four_feet(mu=0.03), load=fa.Wrench(force=(0, 10, -250)))
    sol = fa.solve(s, method="chen_reduced_qp")
    assert sol.status == "infeasible"
    assert "mu <= |k_y|" in sol.message and "0.04" in sol.message


def test_chen_closed_form_true_needs_one_variable():
    with pytest.raises(fa.NotApplicable, match="one free variable"):
        fa.solve(chen_stance(0, n=4), method="chen_reduced_qp", closed_form=True)


def test_chen_axis_option():
    s = chen_stance(5)
    for axis in ("x", "y"):
        sol = fa.solve(s, method="chen_reduced_qp", axis=axis)
        assert sol.extras["axis"] == axis
        if sol.status == "optimal":
            assert close(sol.forces, direct_chen(s, axis)[1])
    with pytest.raises(fa.ProblemError, match="axis"):
        fa.solve(s, method="chen_reduced_qp", axis="z")


# --- analytical equal ratio -------------------------------------------------------------
def test_analytical_puts_every_foot_at_the_global_ratio():
    s = fa.Stance(contacts=four_feet(), load=fa.Wrench(force=(0, 20, -200)))
    sol = fa.solve(s, method="analytical_equal_ratio")
    assert sol.status == "optimal"
    k = 20 / 200
    np.testing.assert_allclose(sol.friction_ratio, k, rtol=1e-12)
    np.testing.assert_allclose(sol.forces[:, 1], -k * sol.forces[:, 2], rtol=1e-12)
    assert sol.objective == pytest.approx(k)
    assert sol.residual < 1e-9


def test_analytical_reproduces_negative_normal_forces_chen_fig5():
    """Four feet, the load line well inside the support rectangle but towards leg 2, and a
    lateral push.  The equal-ratio system has rank 3 here (its yaw row is a multiple of the
    pitch row when k_x = 0), so its least-squares normal forces are the minimum-norm ones —
    linear in the foot positions — and the far foot (leg 3) must pull: f_z3 < 0.  A method that
    keeps f_z >= 0 carries the same load with every foot pushing (leg 3 simply unloads)."""
    c = np.array([0.2, 0.1, 0.0])                     # centre of pressure in the rectangle
    F = np.array([0.0, 20.0, -200.0])
    M = np.cross(c, F)                                # F acting at c
    M[2] = -(F[1] / F[2]) * M[1]                      # yaw consistent with the equal ratio
    s = fa.Stance(contacts=four_feet(mu=0.5), load=fa.Wrench(force=F, moment=M))
    sol = fa.solve(s, method="analytical_equal_ratio")
    assert sol.status == "optimal"
    assert sol.normal_forces[2] < 0 and sol.min_normal == sol.normal_forces[2]
    assert "normal-force bounds" in sol.message and "leg 3" in sol.message
    assert sol.extras["physical_violations"]["normal_min"] > 0
    assert sol.residual < 1e-9                        # equilibrium holds: the flaw is f_z < 0
    for method in ("socp_cone", "chen_reduced_qp"):
        ok = fa.solve(s, method=method)
        assert ok.status == "optimal" and ok.min_normal >= -1e-9, method


def test_analytical_inconsistent_yaw_is_reported_not_hidden():
    s = fa.Stance(contacts=four_feet(), load=fa.Wrench(force=(-5, 10, -250), moment=(1, 0, 0)))
    sol = fa.solve(s, method="analytical_equal_ratio")
    assert sol.status == "infeasible" and "global ratio" in sol.message
    assert sol.extras["least_squares_residual"] > 0


# --- Jung–Baek family ---------------------------------------------------------------------
def jb_stance(seed, tangential=True, n=4, previous=True):
    rng = np.random.default_rng(seed)
    xs = np.array([0.47, 0.0, -0.47, 0.47, 0.0, -0.47])
    ys = np.array([0.3, 0.35, 0.3, -0.3, -0.35, -0.3])
    idx = np.sort(rng.choice(6, n, replace=False))
    while len({ys[i] > 0 for i in idx}) < 2 or len({xs[i] for i in idx}) < 2:
        idx = np.sort(rng.choice(6, n, replace=False))
    cs = [fa.Contact((xs[i] + rng.uniform(-0.05, 0.05), ys[i], -0.6), mu=float(rng.uniform(0.5, 1.0)),
                     name=f"leg {i + 1}") for i in idx]
    ft = rng.normal(scale=40.0, size=(n, 2))
    P = np.array([c.position for c in cs])
    # a load balanced by these tangential forces (transfer-leg reactions and weight)
    F = np.array([-ft[:, 0].sum(), -ft[:, 1].sum(), -520.0])
    Mz = -np.sum(P[:, 0] * ft[:, 1] - P[:, 1] * ft[:, 0])
    load = fa.Wrench(force=F, moment=(rng.uniform(-10, 10), rng.uniform(-10, 10), Mz))
    prev = np.column_stack([ft, np.full(n, 520.0 / n) + rng.normal(scale=10, size=n)]) if previous else None
    return fa.Stance(contacts=cs, load=load, tangential=ft if tangential else None, previous=prev)


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("tangential", [True, False])
def test_target_with_alpha_zero_is_the_pseudo_inverse(seed, tangential):
    s = jb_stance(seed, tangential)
    pi = fa.solve(s, method="pseudo_inverse")
    tv = fa.solve(s, method="jung_baek_target", alpha=0.0)
    np.testing.assert_allclose(tv.forces, pi.forces, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_pseudo_inverse_is_the_minimum_norm_vertical_solution(seed):
    s = jb_stance(seed)
    sol = fa.solve(s, method="pseudo_inverse")
    np.testing.assert_allclose(sol.forces[:, :2], s.tangential)   # tangential as prescribed
    fz = sol.forces[:, 2]
    # independent: min ‖f_z‖ subject to the vertical rows of Chen's A G + W = 0
    A = s.grasp_matrix()
    rows = [2, 3, 4]
    Az = A[np.ix_(rows, np.arange(2, 3 * s.n, 3))]
    rhs = -s.wrench[rows] - A[rows] @ np.column_stack([s.tangential, np.zeros(s.n)]).reshape(-1)
    f = cp.Variable(s.n)
    cp.Problem(cp.Minimize(cp.sum_squares(f)), [Az @ f == rhs]).solve(solver="CLARABEL")
    np.testing.assert_allclose(fz, f.value, rtol=1e-6, atol=1e-6)
    assert sol.residual < 1e-9


@pytest.mark.parametrize("seed", range(10))
def test_target_solution_is_nearest_to_the_target(seed):
    s = jb_stance(seed)
    sol = fa.solve(s, method="jung_baek_target", alpha=0.3)
    p = sol.extras["target"]
    A = np.vstack([np.ones(s.n), s.positions[:, 0], s.positions[:, 1]])
    # f_z − p must lie in the row space of A (normal equations of min ‖f − p‖ s.t. A f = w)
    d = sol.forces[:, 2] - p
    proj = A.T @ np.linalg.lstsq(A.T, d, rcond=None)[0]
    np.testing.assert_allclose(proj, d, atol=1e-8)
    assert sol.residual < 1e-9


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("method", ["pseudo_inverse", "jung_baek_target", "jung_baek_opt"])
def test_jung_baek_equilibrium_is_exact(seed, method):
    s = jb_stance(seed, tangential=seed % 2 == 0)
    sol = fa.solve(s, method=method)
    if sol.status == "optimal":
        assert sol.residual <= 1e-8 * s.scale()


def direct_jb_opt(s, fplus, eps=None):
    """Eqs. (8)–(12) stated directly over f_z (no Δf), CVXPY + Clarabel."""
    mu = s.mu
    ft = np.hypot(s.tangential[:, 0], s.tangential[:, 1])
    fm = s.previous[:, 2]
    A = np.vstack([np.ones(s.n), s.positions[:, 0], s.positions[:, 1]])
    f = cp.Variable(s.n)
    cons = [A @ f == A @ fplus, ft <= cp.multiply(mu, f), f >= 0]
    if eps is not None:
        cons.append(cp.abs(f - fm) <= eps)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(f - fm) + cp.sum_squares(cp.multiply(mu, f) - ft)), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return prob.status, f.value


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("eps", [None, 15.0])
def test_jung_baek_opt_equals_direct_statement(seed, eps):
    s = jb_stance(seed)
    sol = fa.solve(s, method="jung_baek_opt", epsilon=eps)
    status, fz = direct_jb_opt(s, sol.extras["target_solution"], eps)
    assert sol.status == status
    if status == "optimal":
        np.testing.assert_allclose(sol.forces[:, 2], fz, rtol=1e-6, atol=1e-5)
        if eps is not None:
            assert np.all(np.abs(sol.forces[:, 2] - s.previous[:, 2]) <= eps + 1e-6)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.02, 1.2), st.sampled_from([None, 5.0, 50.0]))
def test_jung_baek_opt_never_claims_optimal_while_slipping(seed, mu, eps):
    s = jb_stance(seed).with_mu(mu)
    sol = fa.solve(s, method="jung_baek_opt", epsilon=eps, diagnose=False)
    assert sol.status in ("optimal", "infeasible", "inaccurate")
    if sol.status == "optimal":
        assert np.all(sol.friction_ratio <= mu * (1 + 1e-6) + 1e-9)
        assert sol.min_normal >= -1e-6


def test_jung_baek_opt_tight_continuity_is_infeasible():
    s = jb_stance(2)
    prev = s.previous.copy()
    prev[:, 2] = prev[:, 2] + np.array([200.0, -200.0, 200.0, -200.0])
    sol = fa.solve(s.replace(previous=prev), method="jung_baek_opt", epsilon=1.0, diagnose=False)
    assert sol.status == "infeasible" and "epsilon" in sol.message


def test_unbalanced_prescribed_tangential_forces_are_infeasible():
    s = jb_stance(1)
    bad = s.replace(tangential=s.tangential + 10.0)
    for method in ("pseudo_inverse", "jung_baek_target", "jung_baek_opt"):
        sol = fa.solve(bad, method=method)
        assert sol.status == "infeasible" and "unbalanced" in sol.message


def test_pseudo_inverse_reports_slip_it_does_not_prevent():
    s = jb_stance(4).with_mu(0.05)
    sol = fa.solve(s, method="pseudo_inverse")
    assert sol.status == "optimal"
    assert sol.required_mu > 0.05 and "slipping" in sol.message
    assert sol.extras["physical_violations"]["friction"] > 0


@pytest.mark.parametrize("bad", [{"alpha": 1.5}, {"alpha": "x"}, {"epsilon": -1.0}])
def test_bad_jung_baek_options(bad):
    method = "jung_baek_opt" if "epsilon" in bad else "jung_baek_target"
    with pytest.raises(fa.ProblemError):
        fa.solve(jb_stance(0), method=method, **bad)


def test_chen_equals_direct_statement_where_the_band_binds():
    """The band |f_b| ≤ μ* f_z of eq. (8) made active: μ is chosen so that μ* = √(μ² − k²) sits
    just below the band ratio the unconstrained optimum uses, so μ* decides the forces."""
    active = 0
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        s = chen_stance(seed)
        s = s.replace(load=fa.Wrench(force=(4.0, 15.0, -250.0),
                                     moment=s.load.moment + (0.0, 0.0, rng.uniform(2.0, 4.0))))
        k = s.load.force[1] / s.load.force[2]              # the y axis has the larger ratio
        F0 = fa.solve(s.with_mu(0.9), method="chen_reduced_qp").forces[s.free]
        mus = 0.995 * float(np.max(np.abs(F0[:, 0]) / F0[:, 2]))
        s = s.with_mu(math.sqrt(mus ** 2 + k ** 2))
        sol = fa.solve(s, method="chen_reduced_qp")
        status, forces = direct_chen(s)
        assert sol.status == status, sol.message
        if status == "optimal":
            assert close(sol.forces, forces, 1e-6)
            F = sol.forces[s.free]
            active += bool(np.any(np.isclose(np.abs(F[:, 0]), mus * F[:, 2], rtol=1e-6, atol=1e-6)))
    assert active >= 5, f"the band was active in {active} of 10 stances"
