"""What a new user types first: mistakes get a message that names the real cause, and the
objects behave like the containers they look like (index, iterate, to_frame)."""

from __future__ import annotations

import numpy as np
import pytest

import forcealloc as fa


@pytest.fixture(scope="module")
def cycle():
    return fa.examples.chen_crawl("II", samples=12)


def test_an_argument_of_the_other_entry_point_is_named_as_such(cycle):
    """strict= belongs to solve(), stop_on_failure= to solve_cycle(): the message says so
    instead of blaming the method for not having the option."""
    with pytest.raises(fa.ProblemError) as exc:
        fa.solve_cycle(cycle, "qp_pyramid", strict=True)
    msg = str(exc.value)
    assert "solve_cycle() has no argument 'strict'" in msg and "forcealloc.solve()" in msg
    assert "stop_on_failure" in msg and "w_c" in msg         # what it takes instead
    with pytest.raises(fa.ProblemError, match=r"solve\(\) has no argument 'stop_on_failure'"):
        fa.solve(cycle[0], "qp_pyramid", stop_on_failure=True)
    with pytest.raises(fa.ProblemError, match="has no option"):     # a plain typo: the method's
        fa.solve(cycle[0], "qp_pyramid", wc=1.0)


@pytest.mark.parametrize("name,hint", [("SOCP_CONE", "socp_cone"), ("Qp_Pyramid", "qp_pyramid"),
                                       ("socp_cones", "socp_cone")])
def test_method_names_in_another_case_get_a_did_you_mean(cycle, name, hint):
    with pytest.raises(fa.MethodNotFound, match=f"Did you mean '{hint}'"):
        fa.solve(cycle[0], name)


def test_a_cycle_solution_indexes_and_iterates_as_its_samples(cycle):
    sol = fa.solve_cycle(cycle, "qp_pyramid")
    items = list(sol)
    assert len(items) == len(sol) == len(cycle)
    for k in (0, 5, -1):
        s = sol[k]
        assert isinstance(s, fa.Solution) and s.status == sol.status[k]
        legs = np.flatnonzero(sol.support[k])
        np.testing.assert_allclose(s.forces, sol.forces[k, legs], atol=1e-9)
    assert sol[-1] is items[-1] and sol[2:4] == tuple(items[2:4])
    with pytest.raises(IndexError, match="of a cycle of 12 samples"):
        sol[12]
    with pytest.raises(TypeError, match="indexed by sample number"):
        sol["0"]


def test_a_solution_to_frame_is_one_row_per_contact_matching_its_arrays(cycle):
    stance = cycle[3]
    s = fa.solve(stance, "socp_cone")
    df = s.to_frame()
    assert list(df["contact"]) == list(range(len(stance.contacts)))
    np.testing.assert_allclose(df[["fx", "fy", "fz"]].to_numpy(), s.forces)
    np.testing.assert_allclose(df["fn"], s.normal_forces)
    np.testing.assert_allclose(df["friction_ratio"], s.friction_ratio)
    assert list(df["name"]) == [c.name for c in stance.contacts]
    assert set(df["status"]) == {s.status} and set(df["method"]) == {"socp_cone"}
    # the per-stance frame agrees with the cycle's long form on the same sample
    cyc = fa.solve_cycle(cycle, "socp_cone").to_frame()
    row = cyc[cyc["sample"] == 3]
    np.testing.assert_allclose(row[["fx", "fy", "fz"]].to_numpy(), s.forces, atol=1e-6)


def test_gaits_take_the_robots_own_weight_when_load_is_left_out():
    pytest.importorskip("pinocchio")
    robot = fa.robots.load("go1")
    weight = fa.Wrench(force=(0.0, 0.0, -robot.mass * 9.81))
    for gait in (fa.gaits.trot, fa.gaits.crawl):
        a = gait(robot, mu=0.6, samples=8)
        b = gait(robot, mu=0.6, load=weight, samples=8)
        for sa, sb in zip(a, b):
            np.testing.assert_allclose(sa.load.vector, sb.load.vector, atol=1e-9)
    with pytest.raises(fa.ProblemError, match="give load="):
        fa.gaits.crawl(fa.robots.chen_quadruped(), mu=0.6, samples=8)

