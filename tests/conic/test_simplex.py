"""The compiled compact-dual simplex (forcealloc/conic/simplex.py) against independent truths.

* a second solver: the margin LP stated in CVXPY and solved by HiGHS (the declarative
  lp_pyramid) — the same optimal margin, the same infeasible verdicts;
* LP duality recomputed here in numpy from dense matrices: the forces balance the load and
  keep every row, the margin equals cᵀu of the returned multipliers;
* degenerate LPs (Chen's crawl: many rows tie at the optimal margin) finish without cycling.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import forcealloc as fa
from forcealloc import batch as B
from forcealloc.conic import simplex as SX
from forcealloc.conic import dispatch as _fast

from conftest import adversarial_stances


def _check(stances):
    counts = {"optimal": 0, "infeasible": 0}
    for grp in B.group(stances):
        if 3 * grp.m <= 6 or grp.m > 5:
            continue
        prob = _fast.build_contact(grp, "pyramid", "margin", {})
        g, t, z, status, _ = SX.solve(prob)
        V, h = prob.rows()
        spans = _fast.spans_equilibrium(grp.positions)
        A = grp.grasp()
        for r in np.flatnonzero(spans):
            if status[r] == SX.UNKNOWN:
                continue
            ref = fa.solve(grp.stances[r], "lp_pyramid")
            if status[r] == SX.INFEASIBLE:
                counts["infeasible"] += 1
                assert ref.status == "infeasible"
                continue
            counts["optimal"] += 1
            assert ref.status == "optimal"
            sig = grp.sigma[r]
            assert abs(t[r] * sig - ref.objective) <= 1e-8 * sig
            x = g[r].ravel()
            assert np.abs(A[r] @ x - prob.b[r]).max() <= 1e-9 * (1 + np.abs(prob.b[r]).max())
            # every row (with the margin t) holds, and cᵀu = Σ z_r (h_r − V_r·g) equals t
            gi = np.where(prob.contact[:, None] >= 0, g[r][np.maximum(prob.contact, 0)], 0.0)
            lhs = np.sum(V[r] * gi, axis=1) + prob.e * t[r]
            assert (lhs - h[r]).max() <= 1e-9 * (1 + np.abs(h[r]).max())
            assert z[r].min() >= -1e-12
            assert abs(np.sum(z[r] * (h[r] - np.sum(V[r] * gi, axis=1))) - t[r]) <= 1e-8
    return counts


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stance=adversarial_stances())
def test_simplex_equals_highs_on_adversarial_stances(stance):
    _check([stance])


def test_simplex_on_random_sequences_and_chens_degenerate_crawl():
    stances = fa.examples.random_sequence(150, seed=7, mu=(0.1, 0.6)) + \
        list(fa.examples.chen_crawl("II", samples=60).with_mu(0.3).stances)
    counts = _check(stances)
    assert counts["optimal"] >= 100 and counts["infeasible"] >= 5, counts


def test_lp_fast_path_uses_the_simplex_up_to_five_feet_and_agrees():
    for feet, expect in ((4, True), (5, True), (7, False)):
        b = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(40, feet=feet, seed=feet))
        fast = fa.solve_cycle(b, "compact_dual_lp", continuity="none")
        used = np.array([s.extras.get("simplex", False) for s in fast.solutions])
        assert used.any() == expect
        ref = fa.solve_cycle(b, "compact_dual_lp", continuity="none", backend="cvxpy")
        assert list(fast.status) == list(ref.status)
        ok = ref.status == "optimal"
        np.testing.assert_allclose(fast.objective[ok], ref.objective[ok], atol=1e-8 * np.max(b.sigma))


def test_it_refuses_a_quadratic_or_cones():
    b = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(3, feet=4, seed=0))
    for fr, obj in (("pyramid", "quad"), ("cone", "margin")):
        with pytest.raises(ValueError, match="margin LP"):
            SX.solve(_fast.build_contact(b, fr, obj, {}))
