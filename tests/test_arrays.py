"""StanceBatch.from_arrays: the same batch as fa.Stance objects packed by batch.group, the same
answers from solve_cycle, the same input errors as Contact/Stance — and no Stance objects made
unless one is read."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

import forcealloc as fa
from forcealloc import batch as B
from forcealloc.arrays import frames_of

FIELDS = ["positions", "frames", "mu", "fz_min", "fz_max", "load", "sigma", "torque_map",
          "tau_max"]


def _as_arrays(stances):
    P = np.array([s.positions for s in stances])
    mu = np.array([s.mu for s in stances])
    W = np.array([s.wrench for s in stances])
    N = np.array([s.normals for s in stances])
    lo = np.array([[c.fz_min for c in s.contacts] for s in stances])
    hi = np.array([[c.fz_max for c in s.contacts] for s in stances])
    return P, mu, W, N, lo, hi


def _torque_arrays(stances):
    """{torque_map: (B, m, k, 3), tau_max: (B, m, k)} of stances whose contacts all have
    limited torques, else {}."""
    cs = [c for s in stances for c in s.contacts]
    if not all(c.torque_map is not None and c.tau_max is not None for c in cs):
        return {}
    return {"torque_map": np.array([[c.torque_map for c in s.contacts] for s in stances]),
            "tau_max": np.array([[c.tau_max for c in s.contacts] for s in stances])}


def _same_batch(a: B.StanceBatch, b: B.StanceBatch):
    for f in FIELDS:
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-14, err_msg=f)
    for f in ("lo", "hi", "torque_row"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.level == b.level and a.m == b.m and a.B == b.B


@settings(max_examples=40, deadline=None)
@given(seed=hst.integers(0, 10_000), feet=hst.integers(3, 6), level=hst.booleans(),
       near_x=hst.booleans(), bounded=hst.booleans())
def test_from_arrays_packs_what_group_packs(seed, feet, level, near_x, bounded):
    st = fa.examples.random_sequence(12, seed=seed, feet=feet, level=level)
    if near_x or bounded:                      # normals near the x axis switch the frame rule
        rng = np.random.default_rng(seed)
        st = [s.replace(contacts=tuple(
            c.replace(normal=(1.0, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)) if near_x else c.normal,
                      fz_min=5.0 if bounded else c.fz_min, fz_max=400.0 if bounded else c.fz_max)
            for c in s.contacts)) for s in st]
    P, mu, W, N, lo, hi = _as_arrays(st)
    ours = fa.StanceBatch.from_arrays(P, mu, W, normals=N, fz_min=lo, fz_max=hi,
                                      **_torque_arrays(st))
    (theirs,) = B.group(st)
    _same_batch(ours, theirs)
    # the lazily made stances are the originals again
    for k in (0, 5, 11):
        s, t = ours.stances[k], st[k]
        np.testing.assert_array_equal(s.positions, t.positions)
        np.testing.assert_allclose(s.frames, t.frames, atol=1e-15)
        assert s.scale() == pytest.approx(t.scale(), rel=1e-15)


def test_frames_follow_contact_frame_on_every_normal():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(500, 3))
    n[:50] = [1.0, 0.0, 0.0]
    n[50:100, 0] = 10.0                          # within 25° of x
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ref = np.array([fa.contact_frame(v) for v in n])
    np.testing.assert_allclose(frames_of(n), ref, atol=1e-14)


def test_torque_limits_pack_like_the_contacts():
    T = -np.eye(3)
    st = [fa.Stance(contacts=[fa.Contact(p, mu=0.7, torque_map=T, tau_max=(60.0, np.inf, 65.0 + k))
                              for p in [(-0.3, 0.2, -0.25), (0.3, 0.2, -0.25), (0.0, -0.2, -0.25)]],
                    load=fa.Wrench(force=(3.0, -2.0, -200.0 - k))) for k in range(5)]
    P, mu, W, *_ = _as_arrays(st)
    tm = np.array([[[60.0, np.inf, 65.0 + k]] * 3 for k in range(5)])
    ours = fa.StanceBatch.from_arrays(P, mu, W, torque_map=np.broadcast_to(T, (3, 3, 3)), tau_max=tm)
    _same_batch(ours, B.group(st)[0])


@pytest.mark.parametrize("method", ["lp_pyramid", "qp_pyramid", "socp_cone", "compact_dual_lp"])
def test_solve_cycle_on_an_array_batch_equals_the_stance_list(method):
    st = fa.examples.random_sequence(40, seed=8, mu=(0.2, 0.8))
    P, mu, W, N, lo, hi = _as_arrays(st)
    batch = fa.StanceBatch.from_arrays(P, mu, W, normals=N, **_torque_arrays(st))
    ours = fa.solve_cycle(batch, method, continuity="none")
    ref = fa.solve_cycle(st, method, continuity="none")
    assert list(ours.status) == list(ref.status)
    ok = ref.status == "optimal"
    if method in ("lp_pyramid", "compact_dual_lp"):      # LP optima need not be unique
        np.testing.assert_allclose(ours.objective[ok], ref.objective[ok], rtol=1e-7, atol=1e-9)
    else:
        scale = np.abs(ref.forces[ok]).max()
        np.testing.assert_allclose(ours.forces[ok], ref.forces[ok], rtol=0, atol=1e-6 * scale)
    assert ours.solutions[3].stance.n == 4


def test_no_stance_is_made_unless_read():
    st = fa.examples.random_sequence(30, seed=2, level=True)
    P, mu, W, *_ = _as_arrays(st)
    batch = fa.StanceBatch.from_arrays(P, mu, W, **_torque_arrays(st))
    cs = fa.solve_cycle(batch, "qp_pyramid")
    assert not cs.extras["fallback"]
    cs.forces, cs.status, cs.objective
    assert len(batch.stances._cache) == 0
    cs.solutions[7].forces                          # the per-sample objects: made on demand
    assert len(batch.stances._cache) == len(st)


def test_broadcasting_of_per_stance_and_per_contact_values():
    P = np.tile(np.array([[-0.3, 0.2, -0.25], [0.3, 0.2, -0.25], [0.3, -0.2, -0.25]]), (5, 1, 1))
    W = np.tile([0, 0, -200.0, 0, 0, 0], (5, 1))
    a = fa.StanceBatch.from_arrays(P, 0.5, W)
    b = fa.StanceBatch.from_arrays(P, np.full(5, 0.5), W)
    c = fa.StanceBatch.from_arrays(P, np.full((5, 3), 0.5), W, normals=(0, 0, 1))
    for x in (b, c):
        _same_batch(a, x)
    with pytest.raises(fa.ProblemError, match="ambiguous"):
        fa.StanceBatch.from_arrays(P[:3], np.full(3, 0.5), W[:3])


P3 = np.tile(np.array([[-0.3, 0.2, -0.25], [0.3, 0.2, -0.25], [0.3, -0.2, -0.25]]), (4, 1, 1))
W3 = np.tile([0, 0, -200.0, 0, 0, 0], (4, 1))


def _bad(k, i, value):
    a = np.full((4, 3), 0.5)
    a[k, i] = value
    return a


@pytest.mark.parametrize("kwargs,match", [
    ({"positions": P3[..., :2]}, r"positions must have shape \(B, m, 3\)"),
    ({"positions": np.where(np.arange(3)[None, :, None] == 1, np.nan, P3)}, "positions must be finite.*stance 0, contact 1"),
    ({"load": W3[:, :3]}, r"load must have shape \(4, 6\)"),
    ({"mu": _bad(2, 1, 0.0)}, r"mu must be a finite number > 0.*stance 2, contact 1"),
    ({"mu": _bad(3, 2, np.inf)}, "mu must be a finite number > 0.*stance 3, contact 2"),
    ({"mu": np.full((4, 5), 0.5)}, r"mu must be a scalar, \(4,\) per stance or \(4, 3\)"),
    ({"normals": np.zeros(3)}, "normals must be non-zero"),
    ({"fz_min": _bad(1, 0, math.inf)}, r"fz_min must be finite or -inf, got \+inf at stance 1, contact 0"),
    ({"fz_max": _bad(1, 0, -math.inf)}, "fz_max must be finite or \\+inf"),
    ({"fz_min": 10.0, "fz_max": np.where(np.arange(3) == 2, 5.0, 500.0) * np.ones((4, 1))}, r"fz_min \(10.0\) > fz_max \(5.0\) at stance 0, contact 2"),
    ({"fz_max": _bad(0, 0, math.inf)}, "fz_max of contact 0 is finite on some stances"),
    ({"tau_max": 5.0}, "tau_max given without torque_map"),
    ({"torque_map": np.ones((3, 3))}, r"torque_map must have shape \(m, k, 3\)"),
    ({"torque_map": np.ones((3, 2, 3)), "tau_max": -1.0}, "tau_max entries must be > 0"),
])
def test_bad_arrays_raise_problem_errors_that_say_where(kwargs, match):
    args = {"positions": P3, "mu": 0.5, "load": W3}
    args.update(kwargs)
    with pytest.raises(fa.ProblemError, match=match):
        fa.StanceBatch.from_arrays(args.pop("positions"), args.pop("mu"), args.pop("load"), **args)


def test_compare_and_walkable_mu_take_an_array_batch():
    arrays = fa.examples.random_arrays(8, seed=6)
    batch = fa.StanceBatch.from_arrays(**arrays)
    stances = list(batch.stances)                      # the same stances as objects
    ours = fa.compare(batch, methods=["qp_pyramid", "lp_pyramid"]).set_index("method")
    ref = fa.compare(stances, methods=["qp_pyramid", "lp_pyramid"]).set_index("method")
    for col in ("required_mu", "walkable_mu", "min_normal", "solved", "violations"):
        np.testing.assert_allclose(ours[col].astype(float), ref[col].astype(float), rtol=1e-9)
