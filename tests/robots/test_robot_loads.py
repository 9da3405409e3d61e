"""The robots' loads, sample by sample, against independent computations.

Jung–Baek's hexapod puts its legs' inertia into the body load (``reaction="momentum"``):
F = Σ m g − dp/dt and M = Σ c × m g − dL/dt (Newton–Euler for body + legs about the body's
origin, the body at constant velocity).  Here p and L are computed from an independent numpy
forward kinematics of the Table-1 pantograph (no CasADi, no Jacobians) and differentiated in
time by finite differences; the library's analytic loads must match sample by sample — a
flipped acceleration sign, a wrong moment arm or a spin term of the wrong sign cannot pass.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import forcealloc as fa
from forcealloc.robots.jung_baek import TABLE1

G = 9.81


def pantograph_fk(foot_xz):
    """Link centres (4, 2) and angles (4,) of the Table-1 pantograph for a foot at (x, z)
    relative to the hip, written from the geometry alone: A = (x_f/5, 0) on the horizontal
    slider, B = (0, −z_f/4) on the vertical one (F = 5A − 4B), knee K closing |BK| = 0.7,
    |KF| = 1.0 behind the foot, N and M at 0.2 along BK and KF."""
    (l1, _, _), (l2, _, _), (l3, _, _), _ = TABLE1
    fx, fz = foot_xz
    A = np.array([fx / 5.0, 0.0])
    B = np.array([0.0, -fz / 4.0])
    F = np.array([fx, fz])
    assert np.allclose(5 * A - 4 * B, F)
    d = np.linalg.norm(F - B)
    u = (F - B) / d
    along = (l1 ** 2 - l2 ** 2 + d ** 2) / (2 * d)
    h = math.sqrt(max(l1 ** 2 - along ** 2, 0.0))
    K = B + along * u - h * np.array([-u[1], u[0]])
    r = l3 / l2
    N, M = B + r * (K - B), K + r * (F - K)
    ends = [(B, K), (K, F), (N, A), (A, M)]
    centres = np.array([(a + b) / 2 for a, b in ends])
    angles = np.array([math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in ends])
    return centres, angles


def leg_state(robot, feet):
    """(centres (6, 4, 3) body frame, angles (6, 4)) from the independent kinematics."""
    C = np.zeros((6, 4, 3))
    T = np.zeros((6, 4))
    for i in range(6):
        rel = feet[i] - robot.hips[i]
        c, th = pantograph_fk((rel[0], rel[2]))
        C[i, :, 0] = robot.hips[i, 0] + c[:, 0]
        C[i, :, 1] = robot.hips[i, 1]
        C[i, :, 2] = robot.hips[i, 2] + c[:, 1]
        T[i] = th
    return C, T


def trajectories(robot, seed):
    """Six smooth foot paths (t → (6, 3) and its two derivatives), inside the workspace."""
    rng = np.random.default_rng(seed)
    amp = rng.uniform(0.02, 0.15, (6, 2))
    w = rng.uniform(2.0, 12.0, (6, 2))
    ph = rng.uniform(0, 2 * math.pi, (6, 2))
    base = robot.nominal_feet

    def p(t):
        out = base.copy()
        out[:, 0] += amp[:, 0] * np.sin(w[:, 0] * t + ph[:, 0])
        out[:, 2] += amp[:, 1] * np.sin(w[:, 1] * t + ph[:, 1])
        return out

    def v(t):
        out = np.zeros((6, 3))
        out[:, 0] = amp[:, 0] * w[:, 0] * np.cos(w[:, 0] * t + ph[:, 0])
        out[:, 2] = amp[:, 1] * w[:, 1] * np.cos(w[:, 1] * t + ph[:, 1])
        return out

    def a(t):
        out = np.zeros((6, 3))
        out[:, 0] = -amp[:, 0] * w[:, 0] ** 2 * np.sin(w[:, 0] * t + ph[:, 0])
        out[:, 2] = -amp[:, 1] * w[:, 1] ** 2 * np.sin(w[:, 1] * t + ph[:, 1])
        return out

    return p, v, a


def fd_load(robot, p, t, h=2e-4):
    """Body weight + Σ legs (m g − dp/dt) and (c × m g − dL/dt), by central differences of the
    independent kinematics: velocities at t ± h from positions at t ± h ± h/2."""
    m = np.array([x[1] for x in TABLE1])
    inertia = np.array([x[2] for x in TABLE1])
    g = np.array([0.0, 0.0, -G])

    def state(tt):
        return leg_state(robot, p(tt))

    def velocities(tt):
        c1, a1 = state(tt + h / 2)
        c0, a0 = state(tt - h / 2)
        return (c1 - c0) / h, (a1 - a0) / h

    def L(tt):
        c, _ = state(tt)
        cd, ad = velocities(tt)
        lin = (m[None, :, None] * cd).sum(axis=(0, 1))
        ang = np.cross(c, m[None, :, None] * cd).sum(axis=(0, 1))
        # a rod turning by +θ in the x–z plane (from x towards z) turns about −y
        ang[1] += -(inertia[None, :] * ad).sum()
        return lin, ang

    (p1, l1), (p0, l0) = L(t + h), L(t - h)
    c, _ = state(t)
    F = robot.body_mass * g + m.sum() * 6 * g - (p1 - p0) / (2 * h)
    M = np.cross(c, m[None, :, None] * g).sum(axis=(0, 1)) - (l1 - l0) / (2 * h)
    return F, M


@pytest.mark.parametrize("seed", range(6))
def test_jung_baek_momentum_load_equals_finite_differences_of_leg_momentum(seed):
    robot = fa.robots.jung_baek_hexapod()
    p, v, a = trajectories(robot, seed)
    times = np.array([0.05, 0.31, 0.77])
    feet = np.array([p(t) for t in times])
    feet_v = np.array([v(t) for t in times])
    feet_a = np.array([a(t) for t in times])
    loads, _ = robot.loads(feet, feet_v, feet_a, np.ones((3, 6), bool), reaction="momentum")
    for t, W in zip(times, loads):
        F, M = fd_load(robot, p, t)
        np.testing.assert_allclose(W.force, F, rtol=0, atol=1e-5 * np.abs(F).max())
        np.testing.assert_allclose(W.moment, M, rtol=0, atol=1e-5 * np.abs(M).max() + 1e-6)


def test_jung_baek_load_at_rest_is_the_weight_with_its_moment():
    """Hand-derived: legs at rest carry their weight at their link centres, nothing else."""
    robot = fa.robots.jung_baek_hexapod()
    feet = robot.nominal_feet.copy()
    feet[0, 0] += 0.1                       # one leg forward: the weights' moment is not zero
    zero = np.zeros((1, 6, 3))
    (W,), _ = robot.loads(feet[None], zero, zero, np.ones((1, 6), bool), reaction="momentum")
    C, _ = leg_state(robot, feet)
    m = np.array([x[1] for x in TABLE1])
    np.testing.assert_allclose(W.force, (0, 0, -robot.total_mass * G), atol=1e-9)
    # c × (0, 0, −m g) = (−m g c_y, m g c_x, 0), summed over the links
    Mx = -G * float((m[None, :] * C[..., 1]).sum())
    My = G * float((m[None, :] * C[..., 0]).sum())
    np.testing.assert_allclose(W.moment[:2], (Mx, My), atol=1e-9)
    assert W.moment[2] == pytest.approx(0.0, abs=1e-12)


def test_jung_baek_cycle_loads_match_finite_differences_sample_by_sample():
    """On the gait itself: the wave's loads against the momentum of the same feet,
    differentiated along the gait (the schedule evaluated at t ± h)."""
    from forcealloc import gaits

    c = fa.examples.jung_baek_wave(speed=1.6, duty_factor=2 / 3, samples=24)
    robot = fa.robots.jung_baek_hexapod()
    sched = c.extras["schedule"]

    def p(t):
        return gaits.schedule(times=[t], **sched)[1][0]

    events = {round(e.time / c.period * 24) for e in c.events}   # (the jerk jumps there)
    for k in [k for k in range(24) if k not in events][::2]:
        t = float(c.times[k])
        F, M = fd_load(robot, p, t, h=1e-4)
        W = c.stances[k].load
        np.testing.assert_allclose(W.force, F, rtol=0, atol=2e-4 * np.abs(F).max())
        np.testing.assert_allclose(W.moment, M, rtol=0, atol=2e-4 * np.abs(M).max())


@pytest.mark.parametrize("name", ["go1", "solo12"])
def test_urdf_crawl_load_is_the_weight_from_the_urdf_masses(name):
    """The URDF robots carry their own weight: the masses summed straight from the URDF's XML
    (no Pinocchio) times g, on every sample of the constant-velocity body; the planned body
    adds the inertial force −m c̈ of its CoM plan (and nothing vertical, no moment)."""
    import xml.etree.ElementTree as ET

    robot = fa.robots.load(name)
    root = ET.parse(robot.source).getroot()
    mass = sum(float(m.get("value")) for m in root.iter("mass"))
    assert robot.mass == pytest.approx(mass, rel=1e-12)
    c = fa.examples.urdf_crawl(name, samples=8, body="constant")
    for s in c.stances:
        np.testing.assert_allclose(s.load.force, (0.0, 0.0, -mass * 9.81), rtol=1e-12)
        np.testing.assert_allclose(s.load.moment, 0.0, atol=1e-12)
    planned = fa.examples.urdf_crawl(name, samples=8)
    plan = planned.extras["plan"]
    for t, s in zip(planned.times, planned.stances):
        _, acc = plan.at(t)
        np.testing.assert_allclose(s.load.force, (-mass * acc[0], -mass * acc[1], -mass * 9.81),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s.load.moment, 0.0, atol=1e-12)
    assert np.abs(plan.com_acceleration).max() > 0.01         # it does sway
