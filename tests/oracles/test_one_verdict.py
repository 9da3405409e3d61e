"""One verdict per stance at the feasibility boundary.

Stances whose μ sits within 1e-5 … 1e-9 (relative) of the smallest friction that balances them
(``fa.required_friction``, the independent truth: a bisection over margin problems with
Farkas certificates) are the ones where a solver's tolerance and a certificate can disagree.
The statuses must not: the margin LP, the compact dual LP and the pyramid QP share one feasible
set, the exact cone contains it, and ``fa.solve`` and ``fa.solve_cycle``'s fast path must
agree with each other.  "optimal" and "infeasible" for the same set, or "optimal" for the
pyramid and "infeasible" for the cone, is a contradiction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import forcealloc as fa
from conftest import random_stance

PYRAMID = ("lp_pyramid", "compact_dual_lp", "qp_pyramid")
CONE = ("socp_cone",)


def _statuses(s: fa.Stance) -> dict[str, str]:
    out = {}
    for m in PYRAMID + CONE:
        out[m] = fa.solve(s, m, diagnose=False).status
        out[m + "@fast"] = str(fa.solve_cycle([s], m).status[0])
    return out


@pytest.mark.parametrize("cone", ["pyramid", "exact"])
@pytest.mark.parametrize("seed", range(500, 516))
def test_statuses_of_nesting_methods_and_both_paths_never_contradict(seed, cone):
    """Sixteen random stances (3–6 feet, tilted normals, torque limits, bounds), each at five
    friction scales around its boundary."""
    for delta in (-1e-5, -1e-7, -1e-9, 1e-9, 1e-7):
        _no_contradiction(seed, cone, delta)


def _no_contradiction(seed, cone, delta):
    s = random_stance(seed)
    req = fa.required_friction(s, cone=cone)
    if req.status != "optimal" or not math.isfinite(req.scale):
        return
    s = s.with_mu(s.mu * req.scale * (1.0 + delta))
    got = _statuses(s)
    pyramid = {v for k, v in got.items() if k.split("@")[0] in PYRAMID}
    cone_set = {v for k, v in got.items() if k.split("@")[0] in CONE}
    assert not {"optimal", "infeasible"} <= pyramid, got
    assert not {"optimal", "infeasible"} <= cone_set, got
    assert not ("optimal" in pyramid and "infeasible" in cone_set), got
    assert "error" not in got.values(), got


def test_a_negative_optimal_margin_is_reported_infeasible_with_the_forces_kept():
    """The margin LP's solver accepts s ≥ 0 to its tolerance: a tiny negative optimal margin
    is a stance with no distribution, proved by a certificate; the forces stay available."""
    s = random_stance(517)
    req = fa.required_friction(s, cone="pyramid", rtol=1e-9)
    below = s.with_mu(s.mu * req.scale * (1 - 1e-7))
    sol = fa.solve(below, "lp_pyramid", diagnose=False)
    assert sol.status == "infeasible", sol.message
    assert "Farkas" in sol.extras["certified"]
    kept = sol.extras["within_tolerance_forces"]
    assert np.all(np.isfinite(kept)) and np.all(np.isnan(sol.forces))
    # and the kept forces are what the message says: within tolerance, not exactly feasible
    assert below.residual(kept) < 1e-6 * below.scale()
    above = fa.solve(s.with_mu(s.mu * req.scale * (1 + 1e-7)), "lp_pyramid", diagnose=False)
    assert above.status == "optimal" and above.objective >= 0


@pytest.mark.parametrize("mu", [1.0, 1e4, 1e6])
def test_smooth_cone_gives_one_verdict_on_both_paths_where_a_foot_can_carry_nothing(mu):
    """Chen's crawl has samples whose middle foot lies on the line of the other two and must
    carry no force, while the smooth cone demands f_n ≥ √ε/μ > 0: infeasible at every μ, which
    a solver that balances the moment only to its tolerance would report as optimal."""
    cyc = fa.examples.chen_crawl(samples=12).with_mu(mu)
    cs = fa.solve_cycle(cyc, "smooth_cone")
    single = [fa.solve(s, "smooth_cone", diagnose=False).status for s in cyc.stances]
    assert list(map(str, cs.status)) == single
    assert [str(x) for x in cs.status] == [sol.status for sol in cs.solutions]
