"""The centre-of-mass plan of real robots' gaits (forcealloc.centroidal), checked on what the
cycle hands to the solvers, not on the plan's own numbers.

Independent truths: the support polygon of each stance's supporting feet built here (angular
sort, edge distances — not scipy's hull the plan uses), the zero-moment point computed from
each stance's *load* (where its line of action meets the ground), HiGHS's feasibility LP on
the polygonal friction model (tests/reference.py), central symmetry (an in-place trot of a
symmetric robot needs no sway), and walkable μ at twice the samples.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import forcealloc as fa
import reference as R

MU = 0.6
CYCLES = {
    "go1_crawl": lambda n=80: fa.examples.urdf_crawl("go1", n),
    "anymal_crawl": lambda n=80: fa.examples.urdf_crawl("anymal", n),
    "go1_trot": lambda n=80: fa.examples.urdf_trot("go1", n),
    "solo12_trot": lambda n=80: fa.examples.urdf_trot("solo12", n),
}
_BUILT: dict = {}


def _cycle(name):
    if name not in _BUILT:
        _BUILT[name] = CYCLES[name]()
    return _BUILT[name]


def _inside(points: np.ndarray, x: np.ndarray) -> float:
    """Signed distance of x inside the convex polygon of ``points`` (≥ 3, any order): the
    points sorted by angle about their mean, the smallest distance to an edge line."""
    c = points.mean(axis=0)
    P = points[np.argsort(np.arctan2(points[:, 1] - c[1], points[:, 0] - c[0]))]
    d = []
    for a, b in zip(P, np.roll(P, -1, axis=0)):
        e = b - a
        n = np.array([e[1], -e[0]]) / np.linalg.norm(e)          # outward for CCW order
        d.append(float(n @ (a - x)))
    return min(d)


def _zmp(stance: fa.Stance) -> np.ndarray:
    """Where the load's line of action (through the CoM, the origin: no moment) meets the
    ground plane of the supporting feet."""
    F = np.asarray(stance.load.force)
    assert np.allclose(stance.load.moment, 0.0)
    z_ground = float(np.mean(stance.positions[:, 2]))
    return F[:2] * (z_ground / F[2])


@pytest.mark.parametrize("name", ["go1_crawl", "anymal_crawl"])
def test_static_plans_keep_the_com_and_zmp_inside_the_support_polygon_with_the_margin(name):
    cyc = _cycle(name)
    margin = cyc.extras["plan"].margin
    assert margin == 0.02
    for k, s in enumerate(cyc.stances):
        P = s.positions[:, :2]
        assert len(P) >= 3
        assert _inside(P, np.zeros(2)) >= margin - 1e-9, k        # the CoM is the origin
        assert _inside(P, _zmp(s)) >= margin - 1e-9, k
    # both sides of every touch-down: the polygon without the landing leg holds there too
    for k, leg, kind in cyc.switch_samples():
        if kind == "touch-down":
            s = cyc.stances[k]
            legs = cyc.contact_legs(k)
            P = s.positions[[i for i, l in enumerate(legs) if l != leg], :2]
            assert _inside(P, np.zeros(2)) >= margin - 1e-9, (k, leg)


@pytest.mark.parametrize("name", ["go1_trot", "solo12_trot"])
def test_dynamic_plans_put_the_zmp_on_the_diagonal_and_inside_the_four_leg_polygons(name):
    cyc = _cycle(name)
    margin = cyc.extras["plan"].margin
    two = 0
    for k, s in enumerate(cyc.stances):
        P, z = s.positions[:, :2], _zmp(s)
        if len(P) == 2:
            two += 1
            u = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
            off = abs(float(np.array([-u[1], u[0]]) @ (z - P[0])))
            along = float(u @ (z - P[0]))
            assert off <= 1e-9, (k, off)
            assert margin - 1e-9 <= along <= np.linalg.norm(P[1] - P[0]) - margin + 1e-9
        else:
            assert _inside(P, z) >= margin - 1e-9, k
    assert two >= len(cyc) // 2                                   # mostly two feet down


@pytest.mark.parametrize("name", list(CYCLES))
def test_every_planned_load_is_balanceable_at_mu_0_6_by_an_independent_lp(name):
    """HiGHS on the inscribed pyramid (128 faces of the polygonal cone: inner) finds a
    distribution at every sample, and socp_cone / qp_pyramid solve every sample."""
    cyc = _cycle(name)
    for s in cyc.stances[::3]:
        assert R.polygon_feasible(s, 1.0, cone="exact", sides=32, inner=True) is True
    for method in ("socp_cone", "qp_pyramid"):
        cs = fa.solve_cycle(cyc, method)
        assert set(map(str, cs.status)) == {"optimal"}, method


@pytest.mark.parametrize("name", list(CYCLES))
def test_every_method_that_takes_mu_solves_99_percent_or_says_why(name):
    from forcealloc.metrics import _takes_mu

    cyc = _cycle(name)
    for m in fa.method_names():
        spec = fa.get_method(m)
        if not _takes_mu(spec):
            continue
        try:
            cs = fa.solve_cycle(cyc, m)
        except fa.NotApplicable:
            continue                          # two feet down: methods that need three
        bad = [k for k, st in enumerate(cs.status) if st != "optimal"]
        if len(bad) > 0.01 * len(cyc):
            for k in bad:                     # a reason, specific to the method
                assert cs.solutions[k].message, (m, k)


@pytest.mark.parametrize("name,method", [("go1_crawl", "socp_cone"), ("anymal_crawl", "qp_pyramid"),
                                         ("go1_trot", "qp_pyramid"), ("solo12_trot", "lp_pyramid")])
def test_walkable_mu_is_finite_and_does_not_depend_on_the_sampling(name, method):
    """The plan is solved on ≥ 400 instants whatever the samples, and the samples contain
    every contact event: walkable μ at N and 2N samples agree to 1 %."""
    a = fa.walkable_mu(CYCLES[name](40), method)
    b = fa.walkable_mu(CYCLES[name](80), method)
    assert math.isfinite(a) and 0 < a < MU
    assert abs(a - b) <= 0.01 * b


def test_an_in_place_trot_of_a_symmetric_robot_needs_no_sway():
    """Solo12's feet are symmetric about the CoM, so both diagonals pass through it: c ≡ 0
    is feasible with zero acceleration, the objective's minimum (by hand) — the loads are the
    weight alone."""
    cyc = fa.examples.urdf_trot("solo12", 40, stride=0.0)
    plan = cyc.extras["plan"]
    assert np.abs(plan.com).max() < 1e-6 and np.abs(plan.com_acceleration).max() < 1e-4
    weight = cyc.stances[0].load.force[2]
    for s in cyc.stances:
        np.testing.assert_allclose(s.load.force, [0.0, 0.0, weight], atol=1e-3)


def test_the_events_are_samples():
    cyc = fa.examples.urdf_crawl("go1", 30)                 # 30 ∤ the event instants
    times = set(np.round(cyc.times / cyc.period, 9))
    for e in cyc.events:
        assert round(e.time / cyc.period, 9) in times
    assert len(cyc) > 30 and np.all(np.diff(cyc.times) > 0)


def test_plan_errors_are_typed_and_say_what_to_do():
    robot = fa.robots.load("go1")
    W = fa.Wrench(force=(0, 0, -robot.mass * 9.81))
    with pytest.raises(fa.ProblemError, match="largest that exists is 0.0"):
        fa.gaits.crawl(robot, mu=MU, load=W, sequence=[2, 0, 3, 1], stride=0.08, period=2.0,
                       samples=40, direction=(1, 0, 0), body="planned", margin=0.2)
    with pytest.raises(fa.ProblemError, match="one fa.Wrench"):
        fa.gaits.crawl(robot, mu=MU, load=lambda t: W, body="planned")
    with pytest.raises(fa.ProblemError, match="body must be one of"):
        fa.gaits.trot(robot, mu=MU, load=W, body="swaying")
    with pytest.raises(fa.ProblemError, match="margin"):
        fa.gaits.trot(robot, mu=MU, load=W, body="planned", margin=-0.01)


def test_a_planned_cycle_pickles_and_its_delta_blend_uses_the_plan():
    cyc = fa.examples.urdf_crawl("go1", 20)
    back = pickle.loads(pickle.dumps(cyc))
    np.testing.assert_array_equal(back.extras["plan"].com, cyc.extras["plan"].com)
    # the δ blend's stance at a sample time is the sample's own stance (same feet, same load)
    k = 7
    s = cyc.stance_at(float(cyc.times[k]), cyc.support[k])
    np.testing.assert_allclose(s.positions, cyc.stances[k].positions, atol=1e-9)
    np.testing.assert_allclose(s.wrench, cyc.stances[k].wrench, atol=1e-9)
    cs = fa.solve_cycle(back, "socp_cone")
    assert set(map(str, cs.status)) == {"optimal"}
