"""Stance description: conventions (docs/conventions.md), immutability, validation messages."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import forcealloc as fa
from conftest import four_feet


def test_level_frame_is_body_axes():
    np.testing.assert_allclose(fa.contact_frame((0, 0, 1)), np.eye(3))
    np.testing.assert_allclose(fa.Contact((0, 0, 0), mu=1).frame, np.eye(3))


def test_frame_switches_to_y_near_x():
    R = fa.contact_frame((1.0, 0.0, 0.2))  # 11° from x: t1 from y
    np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=1e-12)
    R = fa.contact_frame((1.0, 0.0, 0.6))  # 31° from x: t1 from x projected
    assert R[0, 0] > 0 and abs(R[1, 0]) < 1e-12


@given(st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3))
def test_frames_are_right_handed_orthonormal(n):
    R = fa.contact_frame(n)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], np.asarray(n) / np.linalg.norm(n), atol=1e-12)


def test_grasp_matrix_matches_chen_eq1():
    s = fa.Stance(contacts=four_feet(), load=fa.Wrench(force=(0, 0, -250)))
    A = s.grasp_matrix()
    G = np.random.default_rng(0).normal(size=12)
    F = G.reshape(4, 3)
    np.testing.assert_allclose(A[:3] @ G, F.sum(axis=0))
    np.testing.assert_allclose(A[3:] @ G, np.cross(s.positions, F).sum(axis=0))
    # B_i exactly as printed in Chen eq. (1)
    x, y, z = s.positions[1]
    np.testing.assert_allclose(A[3:, 3:6], [[0, -z, y], [z, 0, -x], [-y, x, 0]])


def test_equilibrium_sign_convention():
    """Standing still F = (0, 0, -m g): the feet push up by m g in total."""
    s = fa.Stance(contacts=four_feet(), load=fa.Wrench.gravity(25.0))
    sol = fa.solve(s, method="qp_pyramid")
    assert sol.forces[:, 2].sum() == pytest.approx(25.0 * 9.81)
    assert sol.residual < 1e-9


def test_objects_are_immutable():
    c = fa.Contact((0.1, 0.2, -0.3), mu=0.5)
    with pytest.raises(Exception):
        c.mu = 1.0
    with pytest.raises(ValueError):
        c.position[0] = 5.0
    s = fa.Stance(contacts=[c, c.replace(position=(0.1, -0.2, -0.3)), c.replace(position=(-0.2, 0, -0.3))])
    with pytest.raises(Exception):
        s.load = fa.Wrench()
    src = np.array([1.0, 2.0, 3.0])
    w = fa.Wrench(force=src)
    src[0] = 100.0
    assert w.force[0] == 1.0  # copied, not aliased


def test_replace_and_with_mu_revalidate():
    s = fa.Stance(contacts=four_feet(mu=0.6))
    assert np.all(s.with_mu(0.3).mu == 0.3)
    with pytest.raises(fa.ProblemError):
        s.with_mu(-1.0)
    with pytest.raises(fa.ProblemError):
        s.contacts[0].replace(fz_min=10.0, fz_max=1.0)


def test_with_mu_copies_make_their_contacts_on_first_use_and_equal_a_fresh_stance():
    """``with_mu`` copies (walkable-μ searches make thousands) carry the packed arrays and build
    their contacts only when read; whatever is read equals a stance built with that μ."""
    import pickle

    feet = four_feet(mu=0.6)
    feet[1] = feet[1].replace(name="front", torque_map=np.eye(3), tau_max=np.array([50.0, 60.0, 200.0]))
    s = fa.Stance(contacts=feet, load=fa.Wrench(force=(1.0, -2.0, -250.0)), fixed={3: (0, 0, 40.0)})
    fa.solve(s, "socp_cone")                             # packs the stance's batch arrays
    for mu in (0.3, [0.2, 0.4, 0.5, 0.7]):
        v = s.with_mu(0.9).with_mu(mu)                   # a copy of a copy
        assert v.n == len(v) == 4 and "contacts" not in v.__dict__
        np.testing.assert_array_equal(v.mu, np.broadcast_to(mu, (4,)))
        assert not v.mu.flags.writeable
        fresh = fa.Stance(contacts=[c.replace(mu=m) for c, m in zip(feet, np.broadcast_to(mu, (4,)))],
                          load=s.load, fixed=s.fixed)
        np.testing.assert_array_equal(v._batch_data[2][0], fresh._batch_data[2][0])
        for a, b in zip(v.contacts, fresh.contacts):        # made now, from the original's
            assert (a.mu, a.name, a.fz_min) == (b.mu, b.name, b.fz_min)
            np.testing.assert_array_equal(a.frame, b.frame)
        back = pickle.loads(pickle.dumps(s.with_mu(mu)))
        np.testing.assert_array_equal([c.mu for c in back.contacts], np.broadcast_to(mu, (4,)))
        a, b = fa.solve(v, "socp_cone"), fa.solve(fresh, "socp_cone")
        assert a.status == b.status == "optimal"
        np.testing.assert_allclose(a.forces, b.forces, atol=1e-9)
    with pytest.raises(fa.ProblemError, match="Contact 'front': mu must be > 0"):
        s.with_mu([0.5, -0.1, 0.5, 0.5])
    with pytest.raises(fa.ProblemError, match="mu must be a number or 4 numbers"):
        s.with_mu([0.5, 0.5])
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        s.with_mu(0.5).nope


BAD_CONTACTS = [
    (dict(position=(0, 0, math.nan), mu=0.5), "finite"),
    (dict(position=(0, math.inf, 0), mu=0.5), "finite"),
    (dict(position=(0, 0), mu=0.5), "shape (3,)"),
    (dict(position="abc", mu=0.5), "position"),
    (dict(position=(0, 0, 0), mu=0.0), "mu must be > 0"),
    (dict(position=(0, 0, 0), mu=-0.3), "mu must be > 0"),
    (dict(position=(0, 0, 0), mu=math.nan), "finite"),
    (dict(position=(0, 0, 0), mu=0.5, normal=(0, 0, 0)), "non-zero"),
    (dict(position=(0, 0, 0), mu=0.5, normal=(0, 0, math.nan)), "finite"),
    (dict(position=(0, 0, 0), mu=0.5, fz_min=10, fz_max=5), "fz_min (10.0) > fz_max (5.0)"),
    (dict(position=(0, 0, 0), mu=0.5, fz_min=math.inf), "fz_min must be finite"),
    (dict(position=(0, 0, 0), mu=0.5, fz_max=-math.inf), "fz_max must be finite"),
    (dict(position=(0, 0, 0), mu=0.5, torque_map=np.eye(2)), "shape (k, 3)"),
    (dict(position=(0, 0, 0), mu=0.5, torque_map=np.full((3, 3), math.nan)), "torque_map must be finite"),
    (dict(position=(0, 0, 0), mu=0.5, tau_max=10.0), "without torque_map"),
    (dict(position=(0, 0, 0), mu=0.5, torque_map=np.eye(3), tau_max=(1.0, 2.0)), "match"),
    (dict(position=(0, 0, 0), mu=0.5, torque_map=np.eye(3), tau_max=-1.0), "tau_max entries must be > 0"),
]


@pytest.mark.parametrize("kwargs,fragment", BAD_CONTACTS)
def test_bad_contacts_raise_problem_error(kwargs, fragment):
    with pytest.raises(fa.ProblemError) as exc:
        fa.Contact(**kwargs)
    assert fragment in str(exc.value)
    assert isinstance(exc.value, fa.ForceAllocError) and isinstance(exc.value, ValueError)


def _ok():
    return four_feet()


BAD_STANCES = [
    (dict(contacts=[]), "contacts is empty"),
    (dict(contacts=[(0, 0, 0)]), "not an fa.Contact"),
    (dict(contacts=_ok(), load=(0, 0, -100)), "load must be an fa.Wrench"),
    (dict(contacts=_ok(), previous=np.zeros((3, 3))), "previous must have shape (4, 3)"),
    (dict(contacts=_ok(), previous=np.full((4, 3), math.nan)), "previous must be finite"),
    (dict(contacts=_ok(), tangential=np.zeros((4, 3))), "tangential must have shape (4, 2)"),
    (dict(contacts=_ok(), fixed={7: (0, 0, 1)}), "keys must be contact indices 0..3"),
    (dict(contacts=_ok(), fixed={0: (0, 0)}), "fixed[0] must have shape (3,)"),
    (dict(contacts=_ok(), fixed=[(0, 0, 1)]), "fixed must be a dict"),
    (dict(contacts=_ok(), fixed={i: (0, 0, 1) for i in range(4)}), "every contact is fixed"),
    (dict(contacts=_ok(), time=math.nan), "time must be a finite number"),
]


@pytest.mark.parametrize("kwargs,fragment", BAD_STANCES)
def test_bad_stances_raise_problem_error(kwargs, fragment):
    with pytest.raises(fa.ProblemError) as exc:
        fa.Stance(**kwargs)
    assert fragment in str(exc.value)


@pytest.mark.parametrize("kwargs,fragment", [
    (dict(force=(0, 0)), "force must have shape (3,)"),
    (dict(moment=(0, math.inf, 0)), "moment must be finite"),
])
def test_bad_wrenches(kwargs, fragment):
    with pytest.raises(fa.ProblemError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        fa.Wrench(**kwargs)


def test_solve_rejects_non_stance():
    with pytest.raises(fa.ProblemError, match="fa.Stance"):
        fa.solve([fa.Contact((0, 0, 0), mu=1)], method="socp_cone")


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 0)), min_size=1, max_size=6),
       st.floats(0.01, 2.0))
def test_valid_stances_round_trip(positions, mu):
    s = fa.Stance(contacts=[fa.Contact(p, mu=mu) for p in positions])
    assert s.n == len(positions)
    np.testing.assert_allclose(s.positions, np.array(positions, dtype=float).reshape(-1, 3))
    assert s.is_level and s.free == list(range(s.n))
    assert s.scale() > 0
