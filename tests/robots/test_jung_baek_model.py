"""Jung & Baek's hexapod as Table 1 describes it: the hexagon, the load readings, the
driving-direction tangential forces and ε as a fraction of the weight — checked against
hand-derived samples, moment sums and symmetry (never against the paper's figures)."""

from __future__ import annotations

import numpy as np
import pytest

import forcealloc as fa
from forcealloc.linalg import driving_min_norm
from forcealloc.robots.jung_baek import JungBaekHexapod

G = 9.81


def test_hips_on_a_hexagon_of_the_body_radius():
    r = fa.robots.jung_baek_hexapod()
    assert r.layout == "hexagon" and r.height == 1.0
    np.testing.assert_allclose(np.linalg.norm(r.hips[:, :2], axis=1), 0.94, atol=1e-12)
    # neighbours around the hexagon are one side = one radius = the 0.94 m pitch apart
    ring = r.hips[[0, 1, 2, 5, 4, 3], :2]
    sides = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1)
    np.testing.assert_allclose(sides, 0.94, atol=1e-12)
    # left and right mirror each other; feet straight below the hips
    np.testing.assert_allclose(r.hips[3:], r.hips[:3] * [1, -1, 1], atol=1e-15)
    np.testing.assert_allclose(r.nominal_feet, r.hips - [0, 0, 1.0])
    rect = JungBaekHexapod(layout="rectangle", half_width=0.94)
    np.testing.assert_allclose(rect.hips[:3, 1], 0.94)
    np.testing.assert_allclose(rect.hips[:3, 0], [0.94, 0.0, -0.94])
    with pytest.raises(fa.ProblemError, match="layout"):
        JungBaekHexapod(layout="circle")
    with pytest.raises(fa.ProblemError, match="height"):
        JungBaekHexapod(height=-1)


def _static_transfer(robot, legs_up):
    """Feet at the nominal stance, the legs ``legs_up`` lifted 0.05 m, nothing moving."""
    feet = robot.nominal_feet.copy()
    feet[legs_up, 2] += 0.05
    support = np.ones(6, bool)
    support[legs_up] = False
    zero = np.zeros((1, 6, 3))
    return feet, support, zero


@pytest.mark.parametrize("weight", ["total", "body"])
def test_actuator_reading_by_hand(weight):
    """A hand-derived sample: the transfer legs act through (−Q_x, 0, −Q_y) at their feet, the
    supporting legs' weights at their hips (weight='total'), the body's weight at the CoM."""
    r = fa.robots.jung_baek_hexapod()
    up = [1, 5]
    feet, support, zero = _static_transfer(r, up)
    (W,), st = r.loads(feet[None], zero, zero, support[None], reaction="actuator", weight=weight)
    Q = st["Q"][0]                                         # (6, 2) actuator forces
    F = np.array([0.0, 0.0, -r.body_mass * G])
    M = np.zeros(3)
    for i in range(6):
        if support[i]:
            if weight == "total":
                f = np.array([0.0, 0.0, -r.leg.mass * G])
                F, M = F + f, M + np.cross(r.hips[i], f)
        else:
            f = np.array([-Q[i, 0], 0.0, -Q[i, 1]])
            F, M = F + f, M + np.cross(feet[i], f)
    np.testing.assert_allclose(W.force, F, atol=1e-9)
    np.testing.assert_allclose(W.moment, M, atol=1e-9)


def test_loads_of_a_left_right_symmetric_sample_have_no_roll_yaw_or_side_force():
    r = fa.robots.jung_baek_hexapod()
    rng = np.random.default_rng(0)
    left = r.nominal_feet[:3] + np.c_[rng.uniform(-0.2, 0.2, 3), np.zeros(3), rng.uniform(0, 0.05, 3)]
    feet = np.vstack([left, left * [1, -1, 1]])
    vel = np.vstack([np.c_[rng.normal(size=3), np.zeros(3), rng.normal(size=3)]] * 2)
    acc = np.vstack([np.c_[rng.normal(size=3), np.zeros(3), rng.normal(size=3)] * 5] * 2)
    support = np.array([True, False, True, True, False, True])
    for reaction in ("momentum", "actuator", "actuator_hip"):
        (W,), _ = r.loads(feet[None], vel[None], acc[None], support[None], reaction=reaction)
        assert abs(W.force[1]) < 1e-9 and abs(W.moment[0]) < 1e-9 and abs(W.moment[2]) < 1e-9, reaction


def test_static_actuator_forces_are_the_potential_energy_gradient():
    """At rest Q = ∂V/∂q with V = Σ mᵢ g zᵢ (virtual work), by central differences of the link
    centres' heights — and the exact load is the whole robot's weight."""
    r = fa.robots.jung_baek_hexapod()
    feet, support, zero = _static_transfer(r, [0, 4])
    (Wm,), st = r.loads(feet[None], zero, zero, support[None], reaction="momentum")
    assert Wm.force[2] == pytest.approx(-r.total_mass * G)
    leg = r.leg
    q0 = st["q"][0, 0]
    h = 1e-6

    def V(q):
        c = leg.evaluate(q[None], np.zeros((1, 2)), np.zeros((1, 2)))["c"][0]   # (4, 2) x, z
        return float((leg.masses * G * c[:, 1]).sum())

    grad = [(V(q0 + h * e) - V(q0 - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(st["Q"][0, 0], grad, rtol=1e-6, atol=1e-6)


def test_driving_tangential_forces_are_along_x_and_balance_fx_and_mz():
    rng = np.random.default_rng(1)
    P = np.c_[rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4), -np.ones(4)]
    W = np.array([30.0, 0.0, -600.0, 5.0, -3.0, 12.0])
    T = driving_min_norm(P, W)
    assert np.all(T[:, 1] == 0)
    assert T[:, 0].sum() == pytest.approx(-W[0])
    assert (-P[:, 1] * T[:, 0]).sum() == pytest.approx(-W[5])
    # the minimum-norm one: orthogonal to the null space of the two rows
    H = np.vstack([np.ones(4), -P[:, 1]])
    null = np.linalg.svd(H)[2][2:]
    np.testing.assert_allclose(null @ T[:, 0], 0, atol=1e-10)


def test_wave_records_driving_tangential_forces_by_default():
    c = fa.examples.jung_baek_wave(samples=24)
    assert c.extras["tangential"] == "driving" and c.extras["schedule"]["swing_height"] == 0.02
    for s in c.stances:
        assert np.all(s.tangential[:, 1] == 0)
        np.testing.assert_allclose(s.tangential[:, 0].sum(), -s.wrench[0], atol=1e-9)
    lat = fa.examples.jung_baek_wave(samples=24, tangential="min-norm")
    assert max(np.abs(s.tangential[:, 1]).max() for s in lat.stances) > 1.0
    with pytest.raises(fa.ProblemError, match="tangential"):
        fa.examples.jung_baek_wave(samples=24, tangential="sideways")


def test_epsilon_weight_is_epsilon_in_units_of_the_weight():
    c = fa.examples.jung_baek_wave(samples=24)
    s = c.stances[5].replace(previous=np.nan_to_num(
        fa.solve_cycle(c, "jung_baek_opt", alpha=0.5).forces[4][c.support[5]]))
    Wz = abs(s.load.force[2])
    a = fa.solve(s, "jung_baek_opt", alpha=0.5, epsilon_weight=0.3)
    b = fa.solve(s, "jung_baek_opt", alpha=0.5, epsilon=0.3 * Wz)
    assert a.status == b.status
    if a.ok:
        np.testing.assert_allclose(a.forces, b.forces, atol=1e-9 * Wz)
    with pytest.raises(fa.ProblemError, match="not both"):
        fa.solve(s, "jung_baek_opt", epsilon=10.0, epsilon_weight=0.3)
    with pytest.raises(fa.ProblemError, match="epsilon_weight"):
        fa.solve(s, "jung_baek_opt", epsilon_weight=-0.1)


def test_epsilon_is_a_switch():
    """Below the largest normal-force step the cycle needs, every sample chain fails; above
    it the bound is inactive and the forces are the ones without ε."""
    c = fa.examples.jung_baek_wave(samples=60).with_mu(1.5)
    free = fa.solve_cycle(c, "jung_baek_opt", alpha=0.5)
    assert free.ok
    steps = [np.nanmax(np.abs(free.forces[k, :, 2] - np.nan_to_num(free.forces[k - 1, :, 2])))
             for k in range(1, len(c))]
    need = max(steps) / abs(c.stances[0].load.force[2])
    loose = fa.solve_cycle(c, "jung_baek_opt", alpha=0.5, epsilon_weight=1.05 * need)
    tight = fa.solve_cycle(c, "jung_baek_opt", alpha=0.5, epsilon_weight=0.5 * need)
    assert loose.ok and np.nanmax(np.abs(loose.forces - free.forces)) < 1e-6 * 700
    assert not tight.ok
