"""The compiled dual active-set method (forcealloc/conic/active_set.py) against independent truths.

* a second solver: the same QP (the rows of forcealloc.conic.build, dense) stated in CVXPY and
  solved by Clarabel with tight tolerances;
* its KKT conditions recomputed here in numpy from dense matrices (multipliers it returns);
* the closed form it starts with against the Goldfarb–Idnani iteration run from scratch;
* what it calls infeasible is infeasible for the declarative path too (it is never reported
  from here: the interior-point method proves it).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forcealloc as fa
from forcealloc import batch as B
from forcealloc.conic import active_set as AS
from forcealloc.conic.build import inequality_rows
from forcealloc.conic import dispatch as _fast

from conftest import adversarial_stances, random_stance


def _dense(prob, grp, r):
    """(H, q, A, b, C, d) of stance r of a ContactQP, with C g ≤ d in the kernel's row order."""
    m = grp.m
    H = np.zeros((3 * m, 3 * m))
    P = prob.P[0 if prob.P.shape[0] == 1 else r]
    for i in range(m):
        H[3 * i:3 * i + 3, 3 * i:3 * i + 3] = P[i]
    V, h = prob.rows()
    C = np.zeros((V.shape[1], 3 * m))
    n_pair = prob.n_pair
    for k in range(V.shape[1]):
        v, i = (V[r, k - n_pair], prob.contact[k - n_pair]) if n_pair <= k < 2 * n_pair \
            else (V[r, k], prob.contact[k])
        C[k, 3 * i:3 * i + 3] = -v if n_pair <= k < 2 * n_pair else v
    return H, prob.q[r].ravel(), grp.grasp()[r], prob.b[r], C, h[r]


def _clarabel(H, q, A, b, C, d):
    x = cp.Variable(len(q))
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(H)) + q @ x),
                      [A @ x == b, C @ x <= d])
    try:
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    except cp.SolverError:
        # at these tolerances Clarabel can fail outright on a near-degenerate adversarial
        # stance (seen in CI); its default tolerances are the reference there
        prob.solve(solver="CLARABEL")
    return prob.status, x.value


def _check(stances, options=None):
    options = options or {}
    n_opt = n_inf = 0
    for grp in B.group(stances):
        if 3 * grp.m <= 6:                   # no freedom left: the fast path never asks
            continue
        prob = _fast.build_contact(grp, "pyramid", "quad", options)
        if prob is None or prob.n_soc:
            continue
        g, y, z, status, _ = AS.solve(prob)
        spans = _fast.spans_equilibrium(grp.positions)
        for r in range(grp.B):
            if not spans[r]:                 # collinear feet: the declarative path decides
                continue
            H, q, A, b, C, d = _dense(prob, grp, r)
            if status[r] == AS.OPTIMAL:
                n_opt += 1
                x = g[r].ravel()
                # KKT, recomputed: feasibility, z ≥ 0, complementarity, stationarity
                assert np.abs(A @ x - b).max() <= 1e-9 * (1 + np.abs(b).max())
                assert (C @ x - d).max() <= 1e-9 * (1 + np.abs(d).max())
                assert z[r].min() >= -1e-12
                assert np.abs(z[r] * (d - C @ x)).max() <= 1e-9
                assert np.abs(H @ x + q + A.T @ y[r] + C.T @ z[r]).max() <= 1e-9 * (1 + np.abs(q).max())
                st_, xr = _clarabel(H, q, A, b, C, d)
                # near-collinear feet can leave Clarabel inaccurate; the KKT checks above hold
                assert st_ in ("optimal", "optimal_inaccurate")
                if st_ == "optimal":
                    np.testing.assert_allclose(x, xr, atol=1e-6 * max(1.0, np.abs(xr).max()))
            elif status[r] == AS.INFEASIBLE:
                n_inf += 1
                assert _clarabel(H, q, A, b, C, d)[0] in ("infeasible", "infeasible_inaccurate")
    return n_opt, n_inf


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stance=adversarial_stances())
def test_active_set_equals_clarabel_with_its_kkt_conditions_on_adversarial_stances(stance):
    _check([stance])


def test_active_set_is_exercised_with_active_rows_and_infeasible_stances():
    """Low μ: friction rows active (the Goldfarb–Idnani steps, not only the closed form), and
    stances it calls infeasible — checked like the rest."""
    stances = fa.examples.random_sequence(120, seed=4, mu=(0.1, 0.5)) + \
        list(fa.examples.chen_crawl("II", samples=60).with_mu(0.08).stances)
    n_opt, n_inf = _check(stances)
    assert n_opt >= 100 and n_inf >= 5


@pytest.mark.parametrize("seed", range(4))
def test_weighted_objective_and_linear_term(seed):
    rng = np.random.default_rng(seed)
    stances = [random_stance(100 * seed + k, n=4, torque=True, bounds=True) for k in range(20)]
    blocks = [rng.normal(size=(3, 3)) for _ in range(4)]
    Q = np.zeros((12, 12))
    for i, M in enumerate(blocks):
        Q[3 * i:3 * i + 3, 3 * i:3 * i + 3] = M @ M.T + 0.2 * np.eye(3)
    _check(stances, {"Q": Q, "p": rng.normal(scale=5.0, size=12)})
    fast = fa.solve_cycle(stances, "qp_pyramid", continuity="none", Q=Q, p=np.ones(12))
    ref = fa.solve_cycle(stances, "qp_pyramid", continuity="none", backend="cvxpy", Q=Q, p=np.ones(12))
    assert list(fast.status) == list(ref.status)
    ok = ref.status == "optimal"
    np.testing.assert_allclose(fast.forces[ok], ref.forces[ok], atol=1e-6 * np.nanmax(np.abs(ref.forces)))


def test_closed_form_start_equals_the_iteration_from_scratch():
    """Where no row is active the kernel answers with the equality-constrained minimiser of a
    6 × 6 system; the Goldfarb–Idnani steps from the unconstrained minimiser reach the same."""
    b = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(40, feet=5, seed=3))
    prob = _fast.build_contact(b, "pyramid", "quad", {})
    g, y, z, status, steps = AS.solve(prob)
    closed = (status == AS.OPTIMAL) & (steps == 0)
    assert closed.sum() >= 10
    f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    V, h = prob.rows()
    for r in np.flatnonzero(closed):
        x, yy, zz = np.zeros(15), np.zeros(6), np.zeros(V.shape[1])
        st_, it = AS._solve_one(5, f(prob.P[0]), f(prob.q[r].ravel()), f(prob.positions[r]),
                                f(prob.b[r]), f(V[r]), f(h[r]),
                                prob.contact.astype(np.int64), prob.n_pair, 1e-9, 500, x, yy, zz)
        assert st_ == AS.OPTIMAL and it == 6          # the six equality rows, nothing else
        np.testing.assert_allclose(x, g[r].ravel(), atol=1e-12)
        np.testing.assert_allclose(yy, y[r], atol=1e-10)


def test_it_refuses_a_margin_or_cones():
    b = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(3, feet=4, seed=0))
    with pytest.raises(ValueError, match="linear rows"):
        AS.solve(_fast.build_contact(b, "cone", "quad", {}))
    with pytest.raises(ValueError, match="linear rows"):
        AS.solve(_fast.build_contact(b, "pyramid", "margin", {}))
