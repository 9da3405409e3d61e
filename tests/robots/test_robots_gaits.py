"""Robots, gaits, leg dynamics and whole-cycle solving (Chen's crawl, Jung–Baek's wave)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import forcealloc as fa
from forcealloc.trajectory import quintic, quintic_eval, swing


@pytest.fixture(scope="module")
def crawl_II():
    return fa.examples.chen_crawl("II")


@pytest.fixture(scope="module")
def chen_II(crawl_II):
    return fa.solve_cycle(crawl_II, method="chen_reduced_qp")


@pytest.fixture(scope="module")
def wave_2ms():
    return fa.examples.jung_baek_wave(speed=2.0, duty_factor=0.5, samples=240)


# --- Chen's quadruped kinematics --------------------------------------------------------
def test_ik_fk_identity_on_the_crawl(crawl_II):
    robot = fa.robots.chen_quadruped()
    for k in range(len(crawl_II)):
        for leg in range(4):
            p = crawl_II.feet[k, leg]
            q = robot.legs[leg].ik(p)
            np.testing.assert_allclose(robot.legs[leg].fk(q), p, atol=1e-12)


def test_torque_map_is_the_finite_difference_jacobian(crawl_II):
    robot = fa.robots.chen_quadruped()
    h = 1e-6
    for k in range(0, len(crawl_II), 7):
        for leg in range(4):
            L = robot.legs[leg]
            p = crawl_II.feet[k, leg]
            q = L.ik(p)
            J = np.column_stack([(L.fk(q + h * e) - L.fk(q - h * e)) / (2 * h) for e in np.eye(3)])
            np.testing.assert_allclose(L.torque_map(p), J.T, atol=1e-8)


def test_initial_posture_and_out_of_reach():
    robot = fa.robots.chen_quadruped()
    q = robot.legs[0].ik((-0.3, 0.2, -0.243))
    np.testing.assert_allclose(q, [0.0, 0.0, math.pi / 2], atol=1e-12)   # thigh flat, shank down
    with pytest.raises(fa.ProblemError, match="out of reach"):
        robot.legs[0].ik((-2.0, 0.2, -0.243))


# --- trajectories ---------------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=6, max_size=6), st.floats(0.05, 3.0))
def test_quintic_meets_its_boundary_conditions(bc, T):
    c = quintic(*bc, T)
    p0, v0, a0 = quintic_eval(c, 0.0)
    p1, v1, a1 = quintic_eval(c, T)
    np.testing.assert_allclose([p0, v0, a0, p1, v1, a1], bc, atol=1e-8 * max(1, 1 / T ** 2))


def test_swing_boundary_conditions_and_clearance():
    start, end = np.array([0.0, 0.0, -1.2]), np.array([1.0, 0.1, -1.19])
    t = np.linspace(0, 0.3, 301)
    p, v, a = swing(start, end, 0.3, t, height=0.1)
    np.testing.assert_allclose(p[0], start, atol=1e-12)
    np.testing.assert_allclose(p[-1], end, atol=1e-9)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-9)     # at rest on the ground
    np.testing.assert_allclose(a[[0, -1]], 0.0, atol=1e-7)
    assert v[-1, 2] == pytest.approx(0.0, abs=1e-9)           # zero vertical velocity at touch-down
    assert p[:, 2].max() == pytest.approx(-1.19 + 0.1)
    # velocity is the derivative of position (central differences)
    np.testing.assert_allclose(np.gradient(p[:, 0], t)[5:-5], v[5:-5, 0], rtol=1e-3, atol=1e-3)


# --- gait bookkeeping ------------------------------------------------------------------
@pytest.mark.parametrize("beta,samples", [(0.5, 240), (2 / 3, 240), (0.75, 240), (2 / 3, 97)])
def test_wave_duty_factor_and_samples(beta, samples):
    w = fa.examples.jung_baek_wave(speed=1.0, duty_factor=beta, samples=samples)
    assert len(w) == samples == len(w.times) == len(np.unique(w.times))
    np.testing.assert_allclose(np.diff(w.times), w.period / samples)
    assert w.times[0] == 0 and w.times[-1] < w.period
    np.testing.assert_allclose(w.measured_duty_factors(), beta, atol=1e-12)
    if samples % 12 == 0:  # every event on a sample: sampled duty factors are exact
        np.testing.assert_allclose(w.support.mean(axis=0), beta, atol=1e-12)
    n_support = w.support.sum(axis=1)
    assert n_support.min() >= 3
    if beta == 2 / 3:
        assert set(n_support) == {4}       # "legs contacting with the ground is four"
    if beta == 0.5:
        assert set(n_support) == {3}       # tripods


def test_crawl_schedule_matches_chen(crawl_II):
    c = crawl_II
    assert len(c) == 200
    np.testing.assert_allclose(c.measured_duty_factors(), 0.8)
    np.testing.assert_allclose(c.support.mean(axis=0), 0.8)
    lifts = [(e.time, e.leg) for e in c.events if e.kind == "lift-off"]
    assert [leg for _, leg in lifts] == [2, 0, 3, 1]               # 3 → 1 → 4 → 2
    np.testing.assert_allclose([t for t, _ in lifts], [0.0, 0.25, 0.5, 0.75])
    np.testing.assert_allclose(c.feet[0], fa.robots.chen.CHEN_FEET0)
    # the body moves 0.2 m along +Y per cycle: supporting feet move back at 0.2 m/T
    k = 60
    np.testing.assert_allclose(c.feet[k + 1, 2] - c.feet[k, 2], [0, -0.2 / 200, 0], atol=1e-12)
    # landing heights after the swing
    assert c.feet[199, 3, 2] == pytest.approx(-0.248) and c.feet[199, 1, 2] == pytest.approx(-0.238)
    # periodic in y: each foot is back where it started after one cycle
    end = c.stance_at(1.0, np.ones(4, bool)).positions
    np.testing.assert_allclose(end[:, :2], fa.robots.chen.CHEN_FEET0[:, :2], atol=1e-12)


# --- Chen's example ---------------------------------------------------------------------
def test_chen_case_I_ratio_zero_on_level_footholds():
    """Paper Fig. 6: f_x = f_y = 0, ratio 0 at every foot and sample — reproduced exactly when
    every foothold is at z = −0.243."""
    robot = fa.robots.chen_quadruped()
    level = fa.gaits.crawl(robot, mu=0.05, load=fa.examples.CHEN_LOADS["I"], sequence=[2, 0, 3, 1],
                           landing_heights=None, samples=200)
    cs = fa.solve_cycle(level, method="chen_reduced_qp")
    assert cs.ok
    assert np.nanmax(cs.friction_ratio) <= 1e-12


def test_chen_case_I_with_chen_footholds_deviates_only_by_internal_forces():
    """With the uneven footholds of §4 (z2 = −0.238, z4 = −0.248) the pitch moment couples to
    an internal f_x between feet at different heights, which Chen's own min-norm QP uses: the
    deviation from Fig. 6 is a sub-newton internal tangential force (reported, not hidden)."""
    c = fa.examples.chen_crawl("I")
    cs = fa.solve_cycle(c, method="chen_reduced_qp")
    assert cs.ok
    first_uneven = 140                                       # leg 4 lands at z = −0.248
    assert np.nanmax(cs.friction_ratio[:first_uneven]) <= 1e-12
    ft = cs.forces[..., :2]
    np.testing.assert_allclose(np.nansum(ft, axis=1), 0.0, atol=1e-9)   # internal only
    assert np.nanmax(np.abs(ft)) < 0.5                                   # < 0.2 % of the weight
    assert np.nanmax(cs.friction_ratio) <= 0.05 + 1e-9


def test_chen_case_II_ratio_band(chen_II):
    """Paper Fig. 8: 0.0427 <= ratio <= 0.05 (loaded feet; a foot at δ = 0 carries nothing)."""
    assert chen_II.ok
    r = chen_II.friction_ratio
    loaded = np.linalg.norm(np.nan_to_num(chen_II.forces), axis=2) > 1e-6
    assert 0.04 <= np.min(r[loaded]) and np.max(r[loaded]) <= 0.05 + 1e-9
    assert chen_II.solutions[0].extras["mu_star"] == pytest.approx(0.03)   # k_yz = −0.04


def test_chen_touch_down_force_rises_from_zero(crawl_II, chen_II):
    downs = [(k, leg) for k, leg, kind in crawl_II.switch_samples() if kind == "touch-down"]
    assert len(downs) == 4
    for k, leg in downs:
        ramp = chen_II.forces[k:k + 10, leg]
        np.testing.assert_allclose(ramp[0], 0.0, atol=1e-12)
        fz = ramp[:, 2]
        assert np.all(np.diff(fz) > 0)                      # rises ...
        np.testing.assert_allclose(np.diff(fz), np.diff(fz)[0], rtol=1e-9)   # ... linearly (δ)
        # ... towards leg j's force in the three-leg solution at the next lift-off (eq. 12)
        t_k, k_leg = min((e.time, e.leg) for e in crawl_II.events
                         if e.kind == "lift-off" and e.time > crawl_II.times[k] + 1e-12) \
            if k < 150 else (1.0, 2)
        mask = np.ones(4, bool)
        mask[k_leg] = False
        three = fa.solve(crawl_II.stance_at(t_k, mask), method="chen_reduced_qp")
        f_target = three.forces[list(np.flatnonzero(mask)).index(leg)]
        delta = (crawl_II.times[k + 9] - crawl_II.times[k]) / (t_k - crawl_II.times[k])
        np.testing.assert_allclose(chen_II.forces[k + 9, leg], delta * f_target, atol=1e-9)


def test_chen_leg2_torques_within_limits(crawl_II, chen_II):
    torques = []
    for k, sol in enumerate(chen_II.solutions):
        legs = crawl_II.contact_legs(k)
        if 1 in legs:
            torques.append(sol.torques[legs.index(1)])
    torques = np.array(torques)
    assert np.max(np.abs(torques)) <= 40.0
    assert np.max(np.abs(torques)) > 1.0         # and they are not trivially zero


def test_chen_fig5_analytical_pulls_on_legs_3_and_4():
    """Fig. 5: with F_z = 200 N, F_y = 20 N the analytical method gives f_z3, f_z4 < 0.
    Reproduced — and reported with its cause: in this gait's geometry the lateral load moves
    the effective centre of pressure 0.243 × 0.1 = 24 mm, past the 20 mm margin of the support
    triangle at the end of the swings of legs 1 and 2, so those stances are infeasible for
    every method (they are where the analytical forces go negative)."""
    c = fa.examples.chen_crawl("fig5")
    cs = fa.solve_cycle(c, method="analytical_equal_ratio")
    fz = cs.forces[..., 2]
    assert np.nanmin(fz[:, 2]) < 0 and np.nanmin(fz[:, 3]) < 0      # f_z3, f_z4 < 0 (Fig. 5)
    assert np.nanmin(fz[:, 0]) >= -1e-9 and np.nanmin(fz[:, 1]) >= -1e-9
    ok = fa.solve_cycle(c, method="socp_cone")
    negative = np.nanmin(fz, axis=1) < 0
    assert np.all(ok.status[negative] == "infeasible")
    good = ok.status == "optimal"
    assert good.sum() > 100 and np.nanmin(ok.forces[good][..., 2]) >= -1e-9


# --- Jung–Baek hexapod --------------------------------------------------------------------
def test_pantograph_magnifies_5_and_4():
    leg = fa.robots.jung_baek_hexapod().leg
    q = np.array([[0.01, 0.3], [0.03, 0.3], [0.01, 0.25]])
    res = leg.evaluate(q, np.zeros_like(q), np.zeros_like(q))
    foot = res["foot"]
    assert foot[1, 0] - foot[0, 0] == pytest.approx(5 * 0.02)
    assert foot[2, 1] - foot[0, 1] == pytest.approx(-4 * -0.05)
    np.testing.assert_allclose(res["lengths"], [[0.7, 1.0, 0.2, 0.56]] * 3, atol=1e-12)


def _casadi_pantograph(leg):
    """The pantograph of the hexapod module's docstring stated symbolically in CasADi: link
    centres and angles as expressions of q, Jacobians and their rates by CasADi's symbolic
    differentiation (independent of the numpy forward differentiation the model uses)."""
    import casadi as ca

    q, qd, qdd = (ca.SX.sym(n, 2) for n in ("q", "qd", "qdd"))
    (l1, m1, i1), (l2, m2, i2), (l3, m3, i3), (l4, m4, i4) = leg.links
    A, B = ca.vertcat(q[0], 0), ca.vertcat(0, q[1])
    F = 5 * A - 4 * B
    BF = F - B
    dist = ca.sqrt(ca.dot(BF, BF))
    u = BF / dist
    along = (l1 ** 2 - l2 ** 2 + dist ** 2) / (2 * dist)
    h = ca.sqrt(ca.fmax(l1 ** 2 - along ** 2, 0))
    K = B + along * u - h * ca.vertcat(-u[1], u[0])
    N, M = B + (l3 / l2) * (K - B), K + (l3 / l2) * (F - K)
    ends = [(B, K), (K, F), (N, A), (A, M)]
    c = ca.vertcat(*[(e0 + e1) / 2 for e0, e1 in ends])
    th = ca.vertcat(*[ca.atan2(e1[1] - e0[1], e1[0] - e0[0]) for e0, e1 in ends])
    Jc, Jt = ca.jacobian(c, q), ca.jacobian(th, q)
    cdd = Jc @ qdd + ca.jacobian(Jc @ qd, q) @ qd
    thdd = Jt @ qdd + ca.jacobian(Jt @ qd, q) @ qd
    Q = (Jc.T @ (ca.DM(np.repeat([m1, m2, m3, m4], 2)) * (cdd - ca.DM([0.0, -9.81] * 4)))
         + Jt.T @ (ca.DM([i1, i2, i3, i4]) * thdd))
    return ca.Function("pantograph", [q, qd, qdd], [Q, c, cdd, thdd, F, K])


def test_pantograph_dynamics_equal_casadis_symbolic_derivatives():
    leg = fa.robots.jung_baek_hexapod().leg
    rng = np.random.default_rng(3)
    k = 500
    q = np.column_stack([rng.uniform(-0.08, 0.08, k), rng.uniform(0.22, 0.3, k)])  # in reach
    qd, qdd = rng.normal(0, 0.5, (k, 2)), rng.normal(0, 5.0, (k, 2))
    mine = leg.evaluate(q, qd, qdd)
    ref = [np.array(v).T for v in _casadi_pantograph(leg).map(k)(q.T, qd.T, qdd.T)]
    names = ("Q", "c", "cdd", "thdd", "foot", "knee")
    for name, r in zip(names, ref):
        got = mine[name].reshape(k, -1)
        np.testing.assert_allclose(got, r, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(r).max()),
                                   err_msg=name)


def test_pantograph_out_of_reach_is_a_problem_error_not_nan():
    leg = fa.robots.jung_baek_hexapod().leg
    q = np.array([[0.0, 0.25], [0.3, 0.4]])          # the second foot is 2.6 m from B: no knee
    with pytest.raises(fa.ProblemError, match="out of its workspace"):
        leg.evaluate(q, np.ones_like(q), np.ones_like(q))


def test_pantograph_power_balance():
    """Independent check of the leg dynamics: actuator power Q·q̇ equals dE/dt."""
    leg = fa.robots.jung_baek_hexapod().leg
    t = np.linspace(0, 0.4, 4001)
    q = np.column_stack([0.05 * np.sin(8 * t), 0.3 + 0.02 * np.cos(11 * t)])
    qd = np.column_stack([0.4 * np.cos(8 * t), -0.22 * np.sin(11 * t)])
    qdd = np.column_stack([-3.2 * np.sin(8 * t), -2.42 * np.cos(11 * t)])
    res = leg.evaluate(q, qd, qdd)
    c = res["c"]
    cdot = np.gradient(c, t, axis=0)
    m, I = leg.masses, leg.inertias
    # link angles from the points (B, K, F, N, A, M), differentiated numerically
    B = np.column_stack([np.zeros(len(t)), q[:, 1]])
    A = np.column_stack([q[:, 0], np.zeros(len(t))])
    F = 5 * A - 4 * B
    K = res["knee"]
    N = B + 0.2 * (K - B)
    M = K + 0.2 * (F - K)
    ang = np.column_stack([np.arctan2(*(b - a).T[::-1]) for a, b in [(B, K), (K, F), (N, A), (A, M)]])
    omega = np.gradient(np.unwrap(ang, axis=0), t, axis=0)
    E = (0.5 * (m[None, :] * (cdot ** 2).sum(-1)).sum(1) + 0.5 * (I[None] * omega ** 2).sum(1)
         + 9.81 * (m[None] * c[..., 1]).sum(1))
    dE = np.gradient(E, t)
    P = (res["Q"] * qd).sum(1)
    inner = slice(10, -10)
    assert np.max(np.abs(dE[inner] - P[inner])) < 1e-3 * np.max(np.abs(P))


def test_peak_transfer_x_actuator_force_at_2ms(wave_2ms):
    """Fig. 6: "the driving force of the leg on the transfer phase comes up to 500 N for a
    body speed 2.0 m/s".  Ours (β = 1/2, stroke 0.82 × pitch, quintic x input, Table 1 rods,
    no actuator/slider masses) must land in a physically plausible band around it."""
    Q = wave_2ms.extras["actuator_forces"]
    peak = float(np.max(np.abs(Q[..., 0])[~wave_2ms.support]))
    print(f"peak transfer-leg x-actuator force at 2.0 m/s: {peak:.0f} N (paper Fig. 6: ~500 N)")
    assert 250.0 <= peak <= 1000.0
    # a supporting leg's x actuator works much less (only its own links' inertia)
    assert np.max(np.abs(Q[..., 0])[wave_2ms.support]) < 0.1 * peak


def test_momentum_loads_average_to_the_weight(wave_2ms):
    """Over a periodic cycle every momentum returns to its start: the load averages to the
    weight of body + legs and to zero horizontal force."""
    W = np.array([s.wrench for s in wave_2ms.stances])
    robot = fa.robots.jung_baek_hexapod()
    assert W[:, 2].mean() == pytest.approx(-robot.total_mass * 9.81, rel=2e-3)
    assert abs(W[:, 0].mean()) < 2e-3 * robot.total_mass * 9.81
    assert np.ptp(W[:, 0]) > 10.0   # and the legs' dynamics do show up


def test_wave_tangential_demands_balance_the_horizontal_load(wave_2ms):
    for s in wave_2ms.stances[::17]:
        ft = s.tangential
        np.testing.assert_allclose(ft.sum(axis=0), -s.load.force[:2], atol=1e-9)


def test_actuator_hip_reading_of_the_load():
    w = fa.examples.jung_baek_wave(speed=1.0, duty_factor=2 / 3, samples=60, reaction="actuator_hip")
    assert w.extras["reaction"] == "actuator_hip"
    # hand-derived, sample by sample: body and leg weights (each leg's at its hip) plus, for a
    # transfer leg, −Q_x along x at A = hip + (x_A, 0, 0) (the eq. 2 reading "actuator", at the
    # feet with −Q_y, is checked in tests/robots/test_jung_baek_model.py)
    robot = fa.robots.jung_baek_hexapod()
    g = np.array([0.0, 0.0, -9.81])
    Q = w.extras["actuator_forces"]
    q = w.extras["leg_states"]["q"]
    for k in (3, 17, 41):
        F = (robot.body_mass + 6 * robot.leg.mass) * g
        M = np.cross(robot.hips, robot.leg.mass * g).sum(axis=0)
        for i in np.flatnonzero(~w.support[k]):
            f = np.array([-Q[k, i, 0], 0.0, 0.0])
            A = robot.hips[i] + np.array([q[k, i, 0], 0.0, 0.0])
            F = F + f
            M = M + np.cross(A, f)
        np.testing.assert_allclose(w.stances[k].load.force, F, atol=1e-9)
        np.testing.assert_allclose(w.stances[k].load.moment, M, atol=1e-9)
    with pytest.raises(fa.ProblemError, match="reaction"):
        fa.examples.jung_baek_wave(speed=1.0, duty_factor=2 / 3, samples=12, reaction="magic")


# --- solve_cycle ----------------------------------------------------------------------
def test_solve_cycle_shapes_and_frame(crawl_II, chen_II):
    assert chen_II.forces.shape == (200, 4, 3)
    assert np.all(np.isnan(chen_II.forces[~crawl_II.support]))
    assert np.all(np.isfinite(chen_II.forces[crawl_II.support]))
    df = chen_II.to_frame()
    assert len(df) == int(crawl_II.support.sum())
    assert {"sample", "time", "leg", "fx", "fy", "fz", "status", "friction_ratio"} <= set(df.columns)
    assert chen_II.continuity == "delta"


def test_solve_cycle_on_plain_stances_and_infeasible_samples():
    c = fa.examples.chen_crawl("II", samples=40)
    stances = list(c.stances)
    stances[3] = stances[3].with_mu(0.01)       # too slippery: infeasible
    cs = fa.solve_cycle(stances, method="socp_cone", continuity="none")
    assert len(cs) == 40 and cs.status[3] == "infeasible"
    assert np.sum(cs.status == "optimal") == 39
    with pytest.raises(fa.ProblemError, match="delta"):
        fa.solve_cycle(stances, method="socp_cone", continuity="delta")


def test_previous_sample_continuity_for_jung_baek_opt():
    w = fa.examples.jung_baek_wave(speed=0.8, duty_factor=3 / 4, samples=96, mu=1.5)
    cs = fa.solve_cycle(w, method="jung_baek_opt", epsilon=40.0)
    assert cs.continuity == "previous"
    for k in range(1, len(cs)):
        if cs.status[k] != "optimal" or cs.status[k - 1] != "optimal":
            continue
        both = w.support[k] & w.support[k - 1]
        jump = np.abs(cs.forces[k, both, 2] - cs.forces[k - 1, both, 2])
        assert np.all(jump <= 40.0 + 1e-6)


def test_batched_tangential_splits_equal_the_per_stance_ones():
    """The wave's tangential split over all samples at once (a swinging leg: a zero column)
    equals the split of each stance's supporting feet alone, and gives swinging legs zero."""
    from forcealloc import linalg as L

    rng = np.random.default_rng(0)
    P, W = rng.normal(size=(6, 6, 3)), rng.normal(size=(6, 6))
    support = rng.random((6, 6)) > 0.3
    for split in (L.driving_min_norm, L.horizontal_min_norm):
        batched = split(P, W, support)
        for k in range(6):
            legs = np.flatnonzero(support[k])
            np.testing.assert_allclose(batched[k, legs], split(P[k, legs], W[k]), atol=1e-13)
            assert np.all(batched[k, ~support[k]] == 0.0)
    np.testing.assert_array_equal(L.horizontal_matrix(P)[2], L.horizontal_matrix(P[2]))
