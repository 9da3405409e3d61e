"""Real robots from URDF (Pinocchio + example-robot-data): Go1 and Solo12."""

from __future__ import annotations

import numpy as np
import pytest

import forcealloc as fa

pin = pytest.importorskip("pinocchio")


@pytest.fixture(scope="module", params=["go1", "solo12"])
def robot(request):
    return fa.robots.load(request.param)


def independent_jacobians(robot, q):
    """J.T per foot straight from Pinocchio, leg columns found by joint-name prefix."""
    model = robot.model
    data = model.createData()
    out = []
    for foot in robot.feet:
        prefix = foot.split("_")[0] + "_"
        cols = []
        for j in range(2, model.njoints):           # 0 universe, 1 root_joint
            if model.names[j].startswith(prefix):
                cols += list(range(model.joints[j].idx_v, model.joints[j].idx_v + model.joints[j].nv))
        fid = model.getFrameId(foot)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        out.append(np.array(J)[:3, cols].T)
    return out


def test_torque_maps_equal_pinocchio_jacobians(robot):
    rng = np.random.default_rng(0)
    q = robot.q0.copy()
    q[7:] += rng.uniform(-0.2, 0.2, robot.nq - 7)
    s = robot.stance(q, mu=0.7)
    for c, JT in zip(s.contacts, independent_jacobians(robot, q)):
        assert c.torque_map.shape == (3, 3)
        np.testing.assert_allclose(c.torque_map, JT, atol=1e-12)


def test_positions_are_relative_to_the_com(robot):
    q = robot.q0
    model, data = robot.model, robot.model.createData()
    com = pin.centerOfMass(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    s = robot.stance(q, mu=0.7)
    for c, foot in zip(s.contacts, robot.feet):
        np.testing.assert_allclose(c.position, data.oMf[model.getFrameId(foot)].translation - com, atol=1e-12)
    assert s.load.force[2] == pytest.approx(-robot.mass * 9.81)
    assert [c.name for c in s.contacts] == robot.feet


def test_go1_torque_limits_bind_and_hold():
    go1 = fa.robots.load("go1")
    assert not go1.notes
    q = go1.q0
    W = go1.mass * 9.81   # five times the weight, a forward push and a pitch moment
    heavy = fa.Wrench(force=(0.3 * 5 * W, 0, -5 * W), moment=(0, 30.0, 0))
    s = go1.stance(q, mu=0.8, load=heavy)
    limits = [c.tau_max for c in s.contacts]
    free = fa.solve(s.replace(contacts=[c.replace(tau_max=None) for c in s.contacts]), method="socp_cone")
    assert free.status == "optimal"
    assert any(np.any(np.abs(t) > lim) for t, lim in zip(free.torques, limits))   # limits matter
    sol = fa.solve(s, method="socp_cone")
    assert sol.status == "optimal", sol.message
    for t, lim in zip(sol.torques, limits):
        assert np.all(np.abs(t) <= lim * (1 + 1e-6))
    over = go1.stance(q, mu=0.8, load=fa.Wrench(force=(0, 0, -40 * go1.mass * 9.81)))
    bad = fa.solve(over, method="socp_cone")
    assert bad.status == "infeasible" and "torque limits" in bad.message


def test_solo12_placeholder_limits_are_flagged_and_overridable():
    solo = fa.robots.load("solo12")
    assert solo.notes and "placeholder" in solo.notes[0]
    s = solo.stance(solo.q0, mu=0.8)
    assert all(np.all(c.tau_max >= 1000) for c in s.contacts)
    real = solo.stance(solo.q0, mu=0.8, tau_max=2.7, load=fa.Wrench(force=(0, 0, -60 * 9.81)))
    sol = fa.solve(real, method="socp_cone")
    assert sol.status in ("optimal", "infeasible")
    if sol.status == "optimal":
        assert max(np.max(np.abs(t)) for t in sol.torques) <= 2.7 * (1 + 1e-6)


def test_clear_errors():
    go1 = fa.robots.load("go1")
    with pytest.raises(fa.ProblemError, match="no frame named 'FL_toe'") as exc:
        fa.robots.from_urdf(go1.source, feet=["FL_toe"])
    assert "FL_foot" in str(exc.value)          # lists the frames that exist
    with pytest.raises(fa.ProblemError, match="must have 19 entries"):
        go1.stance(np.zeros(12), mu=0.5)
    with pytest.raises(fa.ProblemError, match="unknown robot"):
        fa.robots.load("spot")
    with pytest.raises(fa.ProblemError, match="does not exist"):
        fa.robots.from_urdf("/nonexistent.urdf", feet=["a"])


def test_ik_round_trip(robot):
    targets = robot.feet_positions(robot.q0) + np.array([0.02, -0.01, 0.015])
    q = robot.ik(targets)
    np.testing.assert_allclose(robot.feet_positions(q), targets, atol=1e-8)


@pytest.mark.parametrize("gait", ["crawl", "trot"])
def test_real_robot_gaits_solve_every_sample(robot, gait):
    load = fa.Wrench(force=(0, 0, -robot.mass * 9.81))
    if gait == "crawl":
        c = fa.gaits.crawl(robot, mu=0.6, load=load, stride=0.08, sequence=[2, 0, 3, 1],
                           direction=(1, 0, 0), samples=40, blend=None)
    else:
        c = fa.gaits.trot(robot, mu=0.6, load=load, samples=40)
    cs = fa.solve_cycle(c, "socp_cone")
    assert len(cs) == 40 and set(cs.status) <= {"optimal", "infeasible"}
    assert np.sum(cs.status == "optimal") > 0
    # feet in the stances are where the schedule put them (IK solved)
    for k in range(0, 40, 9):
        legs = c.contact_legs(k)
        np.testing.assert_allclose(c.stances[k].positions, c.feet[k, legs], atol=1e-7)
    table = fa.compare(c, methods=["socp_cone", "qp_pyramid"], walkable=False)
    assert len(table) == 2
