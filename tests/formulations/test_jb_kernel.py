"""The compiled solver of jung_baek_opt's QP (formulations/_jb_kernel.py) against independent truths.

* a second solver: the same separable box QP stated in CVXPY and solved by Clarabel (tight);
* infeasibility against the feasibility decision of forcealloc.conic.certify (a verified point
  or a verified Farkas certificate, computed without the kernel);
* KKT conditions recomputed here from the answer (multipliers by least squares);
* the working set it starts from (the hot start of a cycle) never changes the answer.
"""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forcealloc as fa
from forcealloc.conic.certify import decide
from forcealloc.conic.polish import ConicData
from forcealloc.formulations import _jb_kernel as K

TOL = 1e-9


def _problem(seed: int, kind: str):
    """A box QP shaped like eqs. (8)-(12): A = [1; x; y] of m feet, D > 0, g, and bounds l ≤ u
    (some infinite) that may or may not meet A x = 0."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(3, 8))
    ang = np.sort(rng.uniform(0, 2 * np.pi, m))
    xy = np.column_stack([np.cos(ang), np.sin(ang)]) * rng.uniform(0.3, 1.2, (m, 1))
    if kind == "collinear":                   # exactly on a line: A has rank 2
        xy[:, 1] = 0.3
    if kind == "near_collinear":              # 1e-6 off it: rank 3, badly conditioned
        xy[:, 1] = 0.3 + 1e-6 * rng.normal(size=m)
    A = np.vstack([np.ones(m), xy.T])
    D = rng.uniform(0.05, 3.0, m)
    g = rng.normal(scale=0.3, size=m)
    lo = -rng.uniform(0.0, 0.4, m)
    hi = rng.uniform(0.0, 0.4, m)
    if kind == "tight":                       # boxes so small that A x = 0 often misses them
        lo, hi = lo + rng.uniform(-0.2, 0.2, m), lo + rng.uniform(0.0, 0.05, m) + 0.2
    lo[rng.uniform(size=m) < 0.25] = -np.inf
    hi[rng.uniform(size=m) < 0.25] = np.inf
    if kind == "free":
        lo[:], hi[:] = -np.inf, np.inf
    if kind == "equal":                       # lᵢ = uᵢ on one foot: a prescribed Δf
        i = int(rng.integers(m))
        lo[i] = hi[i] = rng.uniform(-0.1, 0.1)
    return D, g, A, lo, hi


def _clarabel(D, g, A, lo, hi):
    x = cp.Variable(len(D))
    cons = [A @ x == 0]
    fl, fh = np.isfinite(lo), np.isfinite(hi)
    if fl.any():
        cons.append(x[np.flatnonzero(fl)] >= lo[fl])
    if fh.any():
        cons.append(x[np.flatnonzero(fh)] <= hi[fh])
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum(cp.multiply(D, cp.square(x))) + g @ x), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return prob.status, x.value


def _feasible(A, lo, hi) -> str:
    m = A.shape[1]
    eye = np.eye(m)
    fl, fh = np.isfinite(lo), np.isfinite(hi)
    C = np.vstack([-eye[fl], eye[fh]])
    d = np.concatenate([-lo[fl], hi[fh]])
    data = ConicData(H=np.zeros((m, m)), q=np.zeros(m), E=A, e=np.zeros(3), C=C, d=d,
                     kinds=["normal_min"] * int(fl.sum()) + ["normal_max"] * int(fh.sum()))
    return decide(data, tol=1e-9).status


def _solve(D, g, A, lo, hi, state=None):
    m = len(D)
    state = np.zeros(m, dtype=np.int64) if state is None else state
    x, lam = np.zeros(m), np.zeros(3)
    code = K.solve_one(D, g, A, lo, hi, state, x, lam, TOL)
    return code, x, lam, state


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1),
       kind=st.sampled_from(["generic", "tight", "free", "equal", "collinear", "near_collinear"]))
def test_box_qp_equals_clarabel_and_infeasibility_is_decided_alike(seed, kind):
    D, g, A, lo, hi = _problem(seed, kind)
    code, x, lam, state = _solve(D, g, A, lo, hi)
    if kind == "near_collinear" and code == K.UNKNOWN:
        return          # cond(A) ~ 1e6: handing it to the declarative path is the right answer
    assert code in (K.OPTIMAL, K.INFEASIBLE), "the kernel gave up on a well-posed problem"
    if code == K.INFEASIBLE:
        assert _feasible(A, lo, hi) == "infeasible"
        return
    status, xr = _clarabel(D, g, A, lo, hi)
    # near-collinear feet can leave Clarabel inaccurate; the KKT check below holds either way
    assert status in ("optimal", "optimal_inaccurate")
    if status == "optimal":      # cond(A) ~ 1e6 near a line: both solvers lose ~6 digits there
        tol = 1e-4 if kind == "near_collinear" else 1e-6
        np.testing.assert_allclose(x, xr, atol=tol * max(1.0, np.abs(xr).max()))
    # KKT, recomputed here: ν = D x + g + Aᵀλ with λ fitted on the free coordinates
    free = (x > lo + 1e-9) & (x < hi - 1e-9)
    assert np.abs(A @ x).max() <= 1e-9 and np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9)
    lam_fit = np.linalg.lstsq(A[:, free].T, -(D * x + g)[free], rcond=None)[0] if free.any() else lam
    nu = D * x + g + A.T @ lam_fit
    assert np.abs(nu[free]).max(initial=0.0) <= 1e-7
    at_lo, at_hi = ~free & (np.abs(x - lo) <= 1e-9), ~free & (np.abs(x - hi) <= 1e-9)
    # a bound row's multiplier has the sign of a constraint pushing x inward (λ may not be
    # unique when fewer than three coordinates are free: then the kernel's own λ is used)
    nu_k = D * x + g + A.T @ lam
    assert np.all(nu_k[at_lo & ~at_hi] >= -1e-7) and np.all(nu_k[at_hi & ~at_lo] <= 1e-7)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), start=st.integers(0, 2 ** 31 - 1))
def test_the_starting_working_set_does_not_change_the_answer(seed, start):
    D, g, A, lo, hi = _problem(seed, "generic")
    code, x, _, _ = _solve(D, g, A, lo, hi)
    state = np.random.default_rng(start).integers(0, 3, len(D)).astype(np.int64)
    state[(state == K.AT_LOWER) & ~np.isfinite(lo)] = K.FREE
    state[(state == K.AT_UPPER) & ~np.isfinite(hi)] = K.FREE
    code2, x2, _, _ = _solve(D, g, A, lo, hi, state)
    assert code2 == code
    if code == K.OPTIMAL:
        np.testing.assert_allclose(x2, x, atol=1e-9)


def test_a_box_that_contradicts_itself_is_infeasible_and_zero_dim_null_space_is_exact():
    D, g, A, lo, hi = _problem(3, "generic")
    lo[0], hi[0] = 0.2, 0.1
    assert _solve(D, g, A, lo, hi)[0] == K.INFEASIBLE
    # three feet: A is square, x = 0 is the only point — optimal iff 0 is in the box
    A3 = np.array([[1.0, 1.0, 1.0], [0.5, -0.4, 0.1], [0.2, 0.3, -0.6]])
    code, x, _, _ = _solve(np.ones(3), np.array([0.3, -0.1, 0.2]), A3, np.full(3, -1.0), np.ones(3))
    assert code == K.OPTIMAL and np.abs(x).max() <= 1e-12
    code = _solve(np.ones(3), np.zeros(3), A3, np.array([0.01, -1, -1]), np.ones(3))[0]
    assert code == K.INFEASIBLE


def test_chained_cycle_fast_samples_are_the_declarative_solve_of_the_chain():
    """Every fast sample of a chained Jung–Baek cycle is what fa.solve gives for its stance
    with the previous sample's forces as Stance.previous (the chain rule of solve_cycle)."""
    c = fa.examples.jung_baek_wave(samples=40)
    for opts in ({}, {"epsilon_weight": 0.3}, {"epsilon_weight": 0.02}):
        cs = fa.solve_cycle(c, "jung_baek_opt", **opts)
        assert cs.backend == "fast" and not cs.extras["fallback"]
        for k in range(1, len(cs)):
            legs = np.flatnonzero(cs.support[k])
            j = k - 1 if cs.status[k - 1] == "optimal" else k - 2
            prev = np.nan_to_num(cs.forces[j][legs]) if j >= 0 else np.zeros((len(legs), 3))
            ref = fa.solve(c.stances[k].replace(previous=prev), "jung_baek_opt",
                           solver_options={"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12,
                                           "tol_feas": 1e-12}, **opts)
            assert ref.status == cs.status[k], (opts, k)
            if ref.status == "optimal":
                np.testing.assert_allclose(cs.forces[k][legs], ref.forces, atol=1e-6 * 600)


def test_a_chain_broken_by_a_handed_back_sample_is_finished_in_order(monkeypatch):
    """When a chained fast path hands back sample k, samples after k were computed from forces
    the reference path may not give k: solve_cycle hands them back too and solves them in
    order, each from the forces before it."""
    from forcealloc.formulations import jung_baek_opt as J
    from forcealloc import batch as B

    real = J.SPEC.batch_chain
    cut = 15

    def broken(groups, support, contact_leg, options):
        out = real(groups, support, contact_leg, options)
        for grp, res in zip(groups, out):
            res.status[grp.index == cut] = B.FALLBACK
        return out

    fa.registry.get_method("jung_baek_opt")                # the registry is loaded
    monkeypatch.setitem(fa.registry._REGISTRY, "jung_baek_opt",
                        dataclasses.replace(J.SPEC, batch_chain=broken))
    c = fa.examples.jung_baek_wave(samples=30)
    cs = fa.solve_cycle(c, "jung_baek_opt", epsilon_weight=0.3)
    assert cs.fallback == tuple(range(cut, len(cs))) and cs.extras["fallback"] == list(cs.fallback)
    for k in range(cut, len(cs)):
        sol = cs.solutions[k]
        legs = np.flatnonzero(cs.support[k])
        np.testing.assert_allclose(sol.stance.previous, np.nan_to_num(cs.forces[k - 1][legs]))
