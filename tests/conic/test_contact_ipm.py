"""The structured interior-point method (forcealloc.conic.contact_ipm) against independent
truths: the same problems written densely and solved by Clarabel through CVXPY, the KKT
conditions and Farkas certificates checked in numpy, and invariances of its lane layout."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

import forcealloc as fa
from forcealloc import batch as B
from forcealloc.conic import contact_ipm as C
from forcealloc.conic import dispatch as _fast

CASES = [("pyramid", "quad"), ("cone", "quad"), ("pyramid", "margin")]


def _problem(seed, friction, objective, n=40, feet=4, level=False, mu=(0.15, 0.9)):
    st_ = fa.examples.random_sequence(n, seed=seed, feet=feet, level=level, mu=mu)
    grp = B.group(st_)[0]
    return grp, _fast.build_contact(grp, friction, objective, {})


def _dense(prob: C.ContactQP, k: int):
    """Problem k as dense matrices over x = (g, t): P, c, A, b, G, h."""
    m = prob.positions.shape[1]
    N = 3 * m + 1
    V, h = prob.rows()
    R = V.shape[1]
    G = np.zeros((R, N))
    for r in range(R):
        i = prob.contact[r]
        if i >= 0:
            G[r, 3 * i:3 * i + 3] = V[k, r]
        G[r, 3 * m] = prob.e[r]
    A = np.zeros((6, N))
    for i, (px, py, pz) in enumerate(prob.positions[k]):
        A[:3, 3 * i:3 * i + 3] = np.eye(3)
        A[3:, 3 * i:3 * i + 3] = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
    P = np.zeros((N, N))
    Pk = prob.P[0] if prob.P.shape[0] == 1 else prob.P[k]
    for i in range(m):
        P[3 * i:3 * i + 3, 3 * i:3 * i + 3] = Pk[i]
    c = np.zeros(N)
    c[:3 * m] = prob.q[k].ravel()
    c[3 * m] = prob.c_t
    return P, c, A, prob.b[k], G, h[k]


def _clarabel(prob: C.ContactQP, k: int):
    P, c, A, b, G, h = _dense(prob, k)
    N = len(c)
    x = cp.Variable(N)
    nl, nq = prob.n_lin, prob.n_soc
    cons = [A @ x == b]
    if nl:
        cons.append(G[:nl] @ x <= h[:nl])
    for j in range(nq):
        o = nl + 3 * j
        r = h[o:o + 3] - G[o:o + 3] @ x
        cons.append(cp.SOC(r[0], r[1:]))
    if not prob.margin:
        cons.append(x[N - 1] == 0)
    obj = 0.5 * cp.quad_form(x, cp.psd_wrap(P)) + c @ x
    pb = cp.Problem(cp.Minimize(obj), cons)
    pb.solve(solver=cp.CLARABEL)
    return pb.status, x.value, pb.value


@pytest.mark.parametrize("friction,objective", CASES)
@pytest.mark.parametrize("seed", [0, 4])
def test_statuses_and_optima_equal_clarabel(friction, objective, seed):
    grp, prob = _problem(seed, friction, objective, mu=(0.15, 0.6))
    res = C.solve(prob, tol=_fast.TOL_MARGIN if prob.margin else _fast.TOL_QUAD,
                  reg=_fast.REG_MARGIN if prob.margin else _fast.REG_QUAD)
    seen = set()
    for k in range(prob.B):
        status, xv, val = _clarabel(prob, k)
        if res.status[k] == C.UNKNOWN:
            continue                                 # handed on; the rate is tested below
        mine = "optimal" if res.status[k] == C.OPTIMAL else "infeasible"
        assert mine == status, k
        seen.add(mine)
        if mine == "optimal":
            P, c, *_ = _dense(prob, k)
            x = np.concatenate([res.g[k].ravel(), [res.t[k]]])
            assert 0.5 * x @ P @ x + c @ x == pytest.approx(val, abs=1e-6)
            if objective == "quad":
                # strongly convex: one optimum (Clarabel to its own ~1e-7)
                np.testing.assert_allclose(res.g[k].ravel(), xv[:-1], atol=2e-5)
    assert "optimal" in seen
    assert np.mean(res.status == C.UNKNOWN) <= 0.05


def _cone_violation(v, nl, nq):
    lin = np.max(-v[:nl], initial=0.0)
    soc = v[nl:].reshape(nq, 3) if nq else np.zeros((0, 3))
    return max(lin, np.max(np.linalg.norm(soc[:, 1:], axis=1) - soc[:, 0], initial=0.0))


@pytest.mark.parametrize("friction,objective", CASES)
def test_optimal_points_satisfy_kkt_and_infeasible_ones_carry_a_farkas_certificate(friction, objective):
    grp, prob = _problem(2, friction, objective, n=60, mu=(0.1, 0.5))
    res = C.solve(prob, tol=1e-10, reg=_fast.REG_MARGIN if prob.margin else _fast.REG_QUAD)
    nl, nq = prob.n_lin, prob.n_soc
    counts = {C.OPTIMAL: 0, C.INFEASIBLE: 0}
    for k in range(prob.B):
        P, c, A, b, G, h = _dense(prob, k)
        x = np.concatenate([res.g[k].ravel(), [res.t[k]]])
        y, z, s = res.y[k], res.z[k], res.s[k]
        if res.status[k] == C.OPTIMAL:
            counts[C.OPTIMAL] += 1
            grad = P @ x + c + A.T @ y + G.T @ z
            if not prob.margin:
                grad = grad[:-1]                     # t does not exist without the margin
            assert np.abs(grad).max() <= 1e-8
            assert np.abs(A @ x - b).max() <= 1e-8
            assert _cone_violation(h - G @ x, nl, nq) <= 1e-8
            assert np.abs(G @ x + s - h).max() <= 1e-8 and _cone_violation(s, nl, nq) <= 1e-12
            assert _cone_violation(z, nl, nq) <= 1e-12
            assert abs(z @ (h - G @ x)) <= 1e-8
        elif res.status[k] == C.INFEASIBLE:
            counts[C.INFEASIBLE] += 1
            assert _cone_violation(z, nl, nq) <= 1e-12
            gap = b @ y + h @ z
            r = A.T @ y + G.T @ z
            if prob.margin:
                r[-1] = min(r[-1], 0.0)              # a positive t entry is cancelled by −t ≤ 0
            else:
                r = r[:-1]
            assert gap < 0 and np.abs(r).max() <= 1e-8 * -gap
    assert counts[C.OPTIMAL] and counts[C.INFEASIBLE]


@pytest.mark.parametrize("friction,objective", CASES)
def test_a_problem_alone_and_inside_any_batch_gives_the_same_answer(friction, objective):
    """Problems advance LANES at a time, padded with copies and frozen once done: neither the
    neighbours of a lane nor the padding may change its answer beyond round-off (a group
    refines while any lane needs it, so the last digits may differ; LP optima are a face)."""
    grp, prob = _problem(5, friction, objective, n=C.LANES + 7)
    full = C.solve(prob)
    for k in (0, C.LANES - 1, C.LANES + 3):
        one = C.ContactQP(P=prob.P, q=prob.q[k:k + 1], positions=prob.positions[k:k + 1],
                          b=prob.b[k:k + 1], V=prob.V[k:k + 1], h=prob.h[k:k + 1],
                          contact=prob.contact, e=prob.e, n_lin=prob.n_lin, n_soc=prob.n_soc,
                          c_t=prob.c_t, margin=prob.margin, take=prob.take)
        alone = C.solve(one)
        assert alone.status[0] == full.status[k]
        assert abs(alone.iterations[0] - full.iterations[k]) <= 1
        if prob.margin:
            assert alone.t[0] == pytest.approx(full.t[k], abs=1e-9)
        else:
            np.testing.assert_allclose(alone.g[0], full.g[k], rtol=0, atol=1e-10)


def test_empty_batch_and_margin_with_cones_are_handled():
    _, prob = _problem(1, "cone", "quad", n=3)
    empty = C.ContactQP(P=prob.P, q=prob.q[:0], positions=prob.positions[:0], b=prob.b[:0],
                        V=prob.V[:0], h=prob.h[:0], contact=prob.contact, e=prob.e,
                        n_lin=prob.n_lin, n_soc=prob.n_soc, take=prob.take)
    assert C.solve(empty).status.shape == (0,)
    prob.margin = True
    with pytest.raises(ValueError, match="margin"):
        C.solve(prob)


@settings(max_examples=60, deadline=None)
@given(seed=hst.integers(0, 10_000), m=hst.integers(3, 7),
       collinear=hst.booleans(), scale=hst.sampled_from([1e-3, 1.0, 1e3]))
def test_spans_equilibrium_is_the_rank_of_the_grasp_matrix(seed, m, collinear, scale):
    rng = np.random.default_rng(seed)
    if collinear:
        d = rng.normal(size=3)
        p = rng.normal(size=3) + np.outer(rng.uniform(-1, 1, m), d)
    else:
        p = rng.normal(size=(m, 3))
    p = p * scale
    A = np.zeros((6, 3 * m))
    for i, (px, py, pz) in enumerate(p):
        A[:3, 3 * i:3 * i + 3] = np.eye(3)
        A[3:, 3 * i:3 * i + 3] = np.array([[0, -pz, py], [pz, 0, -px], [-py, px, 0]]) / scale
    rank6 = np.linalg.matrix_rank(A, tol=1e-9 * np.linalg.norm(A, 2)) == 6
    assert bool(_fast.spans_equilibrium(p[None])[0]) == rank6


def test_collinear_feet_are_never_reported_by_the_fast_path():
    cs = [fa.Contact((x, 0.0, -0.3), mu=0.6) for x in (-0.3, 0.0, 0.3)]
    st = fa.Stance(contacts=cs, load=fa.Wrench(force=(0, 0, -100.0)))
    grp = B.group([st])[0]
    for fr, obj in CASES:
        assert _fast.solve_batch(grp, fr, obj, {}).status[0] == B.FALLBACK


@pytest.mark.parametrize("friction,objective", CASES)
def test_suspended_stragglers_resume_to_their_answers_alone(friction, objective):
    """A group runs while half its lanes do; the rest are suspended and resumed, packed with
    other groups' stragglers, from their iterates (x, y, s, z).  A problem converged in the
    batch, resumed or not, must give the answer it gives solved alone (round-off: a group
    refines while any lane needs it) in its own number of iterations (±1).  Lanes that stall
    (LPs on tilted ground, the fast path's retry takes them) or whose diverging iterates
    break down before the Farkas test are decided by round-off, alone or not — the kernel
    before suspension did the same — so they are not compared."""
    grp, prob = _problem(11, friction, objective, n=3 * C.LANES + 9, mu=(0.3, 0.9))
    full = C.solve(prob)
    assert full.resumed.any() and not full.resumed.all()
    compared = {True: 0, False: 0}
    for k in np.flatnonzero(full.status == C.OPTIMAL):
        alone = C.solve(prob.subset([k]))
        assert not alone.resumed[0]                   # one problem: nothing to compact
        if alone.status[0] != C.OPTIMAL:
            continue
        compared[bool(full.resumed[k])] += 1
        assert abs(alone.iterations[0] - full.iterations[k]) <= 1
        if prob.margin:
            assert alone.t[0] == pytest.approx(full.t[k], abs=1e-9)
        else:
            np.testing.assert_allclose(alone.g[0], full.g[k], rtol=0, atol=1e-9)
    assert compared[True] >= 0.9 * np.sum(full.resumed & (full.status == C.OPTIMAL))
    assert compared[False] >= 0.9 * np.sum(~full.resumed & (full.status == C.OPTIMAL))


def test_take_reorders_rows_without_copying_them():
    """build_contact hands the builder's rows with ``take`` (its reordering and the margin's
    zero row): the kernel reading them through ``take`` must give what the materialised rows
    give, and ``rows()`` is that materialisation."""
    grp, prob = _problem(3, "pyramid", "margin", n=20)
    V, h = prob.rows()
    assert V.shape == (prob.B, prob.R, 3) and not np.any(V[:, prob.take < 0])
    dense = C.ContactQP(P=prob.P, q=prob.q, positions=prob.positions, b=prob.b, V=V, h=h,
                        contact=prob.contact, e=prob.e, n_lin=prob.n_lin, n_soc=prob.n_soc,
                        c_t=prob.c_t, margin=prob.margin, n_pair=prob.n_pair)
    a, b = C.solve(prob), C.solve(dense)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.z, b.z)
