"""CycleSolution's metrics from arrays (friction ratios, normal forces, residuals, violation
counts, to_frame) against the per-sample Solutions and forcealloc.solution's functions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

import forcealloc as fa
from forcealloc.solution import friction_ratio, violations

CYCLES = {
    "chen_fig5_delta": lambda: fa.examples.chen_crawl("fig5", samples=40),
    "chen_II": lambda: fa.examples.chen_crawl("II", samples=40),
    "jung_baek_wave": lambda: fa.examples.jung_baek_wave(samples=36),
    "random_list": lambda: fa.examples.random_sequence(30, seed=3, mu=(0.1, 0.5)),
    "array_batch": lambda: fa.StanceBatch.from_arrays(**fa.examples.random_arrays(30, seed=4, level=False)),
}


def _reference_frame(cs):
    """to_frame written over the Solutions (what it was before the arrays)."""
    rows = []
    for k, s in enumerate(cs.solutions):
        legs = np.flatnonzero(cs.support[k])
        local = s.stance.local_forces(s.forces)
        for j, leg in enumerate(legs):
            f = cs.forces[k, leg]
            rows.append({"sample": k, "time": float(cs.times[k]), "leg": cs.legs[leg],
                         "fx": f[0], "fy": f[1], "fz": f[2], "fn": float(local[j, 2]),
                         "friction_ratio": float(s.friction_ratio[j]),
                         "fixed": bool(s.stance.fixed and j in s.stance.fixed), "status": s.status,
                         "objective": s.objective, "method": cs.method, "solver": s.solver,
                         "solve_time": s.solve_time, "wall_time": s.wall_time,
                         "residual": s.residual})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("cycle", list(CYCLES))
@pytest.mark.parametrize("method", ["qp_pyramid", "lp_pyramid", "analytical_equal_ratio"])
def test_array_metrics_equal_the_solutions(cycle, method):
    cyc = CYCLES[cycle]()
    try:
        cs = fa.solve_cycle(cyc, method)
    except fa.NotApplicable:
        pytest.skip("method not defined on tilted ground")
    ref = _reference_frame(cs)
    ours = cs.to_frame()
    pd.testing.assert_frame_equal(ours.reset_index(drop=True), ref, check_dtype=False,
                                  rtol=1e-12, atol=1e-9)
    counts = np.array([s.extras.get("physical_violations", {}).get("count", 0) for s in cs.solutions])
    ok = cs.status == "optimal"
    np.testing.assert_array_equal(cs.violation_counts[ok], counts[ok])
    if cycle == "chen_fig5_delta":
        assert ours.fixed.any()                       # the δ blend's imposed forces


@settings(max_examples=40, deadline=None)
@given(seed=hst.integers(0, 10_000), scale=hst.sampled_from([1e-9, 1e-3, 1.0, 30.0]))
def test_violation_counts_and_ratios_on_arbitrary_forces(seed, scale):
    """Forces nudged off the optimum (and feet nearly unloaded, scale 1e-9): the vectorised
    rules equal forcealloc.solution.violations / friction_ratio sample by sample."""
    st = fa.examples.random_sequence(12, seed=seed % 50, mu=(0.2, 0.9))
    cs = fa.solve_cycle(st, "qp_pyramid")
    rng = np.random.default_rng(seed)
    F = np.nan_to_num(cs.forces) + scale * rng.normal(size=cs.forces.shape)
    if scale == 1e-9:
        F = scale * rng.normal(size=cs.forces.shape)
    moved = dataclasses.replace(cs, forces=F)
    for k, s in enumerate(st):
        assert moved.violation_counts[k] == violations(s, F[k])["count"]
        np.testing.assert_array_equal(moved.friction_ratio[k], friction_ratio(s, F[k]))
        assert moved.residuals[k] == pytest.approx(s.residual(F[k]), rel=1e-12, abs=1e-12)


def test_metrics_of_an_array_batch_build_no_solution():
    batch = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(40, seed=9))
    cs = fa.solve_cycle(batch, "socp_cone")
    fa.cycle_metrics(cs)
    cs.to_frame()
    assert "_solutions" not in cs.__dict__
    assert len(batch.stances._cache) == 0
