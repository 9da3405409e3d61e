"""The cycle metrics recomputed from their definitions (docs/conventions.md, "Metrics";
``fa.metrics.describe()``) with plain loops over samples and legs — an implementation that
shares nothing with forcealloc.metrics' vectorised one — on cycles that include failed
samples and the periodic wrap-around pair (the last sample against the first)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import forcealloc as fa


def _by_hand(cs, periodic: bool) -> dict:
    T, L = cs.support.shape
    ok = [cs.status[k] == "optimal" for k in range(T)]
    F, sup = cs.forces, cs.support
    pairs = [(k, k - 1) for k in range(1, T)] + ([(0, T - 1)] if periodic else [])
    max_jump = switch = 0.0
    for k, j in pairs:
        if not (ok[k] and ok[j]):
            continue
        for leg in range(L):
            if sup[k, leg] and sup[j, leg]:
                max_jump = max(max_jump, math.dist(F[k, leg], F[j, leg]))
            elif sup[k, leg] and not sup[j, leg]:                      # touch-down at k
                switch = max(switch, math.hypot(*F[k, leg]))
            elif sup[j, leg] and not sup[k, leg]:                      # lift-off after j
                switch = max(switch, math.hypot(*F[j, leg]))
    solved = [k for k in range(T) if ok[k]]
    effort = [0.5 * sum(float(F[k, leg] @ F[k, leg]) for leg in range(L) if sup[k, leg])
              for k in solved]
    normals = [float(cs.normal_forces[k, leg]) for k in solved for leg in range(L) if sup[k, leg]]
    return {"max_jump": max_jump if len(solved) > 1 else math.nan,
            "switch_jump": switch if solved else math.nan,
            "effort": float(np.mean(effort)) if solved else math.nan,
            "min_normal": min(normals) if normals else math.nan}


CYCLES = {
    "chen_II": lambda: fa.examples.chen_crawl("II", samples=20),
    "wave": lambda: fa.examples.jung_baek_wave(samples=24),
    "go1_trot": lambda: fa.examples.urdf_trot("go1", samples=16),
}


@pytest.mark.parametrize("name", list(CYCLES))
@pytest.mark.parametrize("method", ["socp_cone", "qp_pyramid", "jung_baek_opt", "balance_qp"])
@pytest.mark.parametrize("periodic", [True, False])
def test_cycle_metrics_equal_their_definitions(name, method, periodic):
    if name == "go1_trot":
        pytest.importorskip("pinocchio")
    cycle = CYCLES[name]()
    try:
        cs = fa.solve_cycle(cycle, method)
    except fa.NotApplicable:
        pytest.skip(f"{method} does not apply to {name}")
    got = fa.cycle_metrics(cs, periodic=periodic)
    want = _by_hand(cs, periodic)
    for key, value in want.items():
        if math.isnan(value):
            assert math.isnan(got[key]), (key, got[key])
        else:
            assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-9), key


def test_the_wrap_around_pair_counts_only_on_a_periodic_cycle():
    """Four stances whose loads climb 100 → 110 → 120 → 300 N: the largest step between
    neighbours is 120 → 300, the wrap-around 300 → 100 is larger still — counted only when the
    cycle is periodic."""
    from conftest import four_feet

    stances = [fa.Stance(contacts=four_feet(mu=0.9), load=fa.Wrench(force=(0.0, 0.0, -w)))
               for w in (100.0, 110.0, 120.0, 300.0)]
    cs = fa.solve_cycle(stances, "socp_cone")
    wrap, inner = _by_hand(cs, True)["max_jump"], _by_hand(cs, False)["max_jump"]
    assert wrap == pytest.approx(200.0 / 4) and inner == pytest.approx(180.0 / 4)  # per foot
    assert fa.cycle_metrics(cs, periodic=True)["max_jump"] == pytest.approx(wrap)
    assert fa.cycle_metrics(cs, periodic=False)["max_jump"] == pytest.approx(inner)


def test_failed_samples_are_left_out_of_every_pair():
    """jung_baek_opt on Chen's crawl solves some samples only: the by-hand metrics (which skip
    a pair with a failed sample) and the library's agree, and there are failures to skip."""
    cs = fa.solve_cycle(fa.examples.chen_crawl("II", samples=40), "jung_baek_opt")
    assert 0 < int(np.sum(cs.status == "optimal")) < len(cs)
    got, want = fa.cycle_metrics(cs), _by_hand(cs, True)
    for key in want:
        assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-9), key
