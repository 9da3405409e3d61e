"""The harness metrics on hand-built cycles with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import forcealloc as fa
from conftest import four_feet


def equal_ratio_stance(k, mu=0.9, fz=(50.0, 70.0, 60.0, 40.0)):
    """Loads built from forces at ratio k along x: every method's required μ is exactly k."""
    fz = np.asarray(fz)
    G = np.column_stack([k * fz, 0 * fz, fz])
    s = fa.Stance(contacts=four_feet(mu=mu))
    W = -s.grasp_matrix() @ G.reshape(-1)
    return s.replace(load=fa.Wrench(force=W[:3], moment=W[3:]))


def test_known_walkable_mu_and_required_mu():
    ks = [0.1, 0.3, 0.2]
    stances = [equal_ratio_stance(k) for k in ks]
    wmu = fa.walkable_mu(stances, "socp_cone", rtol=1e-4)
    assert wmu == pytest.approx(0.3, rel=2e-4)
    assert wmu >= 0.3 * (1 - 1e-6)           # bisection returns the feasible end
    # the pyramid needs √2 more along an axis
    assert fa.walkable_mu(stances, "qp_pyramid", rtol=1e-4) == pytest.approx(0.3 * math.sqrt(2), rel=2e-4)
    cs = fa.solve_cycle(stances, "socp_cone")
    # at μ = 0.9 the min-effort forces need more than the least possible friction, never less
    assert 0.3 - 1e-9 <= fa.cycle_metrics(cs, periodic=False)["required_mu"] <= 0.9
    # and for a method that ignores μ, walkable = required
    assert fa.walkable_mu(stances, "analytical_equal_ratio") == pytest.approx(0.3, rel=1e-9)


def test_known_force_jump():
    a = fa.Stance(contacts=four_feet(), load=fa.Wrench(force=(0, 0, -200)))
    b = a.replace(load=fa.Wrench(force=(0, 0, -240)))
    cs = fa.solve_cycle([a, b, a], "pseudo_inverse")
    m = fa.cycle_metrics(cs, periodic=False)
    assert m["max_jump"] == pytest.approx(10.0)       # 40 N over four equal feet
    assert m["switch_jump"] == 0.0
    assert m["min_normal"] == pytest.approx(50.0)


def test_known_switch_jumps_on_a_periodic_cycle():
    c = fa.examples.chen_crawl("I", samples=40)
    cs = fa.solve_cycle(c, "chen_reduced_qp")
    m = fa.cycle_metrics(cs)
    # touch-downs start from 0 (δ blend): the switch jump is the force a lifting leg drops
    manual = 0.0
    for k, leg, kind in c.switch_samples():
        if kind == "lift-off":
            manual = max(manual, float(np.linalg.norm(cs.forces[k - 1, leg])))
        else:
            assert np.linalg.norm(cs.forces[k, leg]) == pytest.approx(0.0, abs=1e-12)
    assert m["switch_jump"] == pytest.approx(manual)
    assert manual > 0


def test_known_violation_count():
    # pseudo-inverse ignores friction: with a lateral load and μ below the ratio, each of the
    # four feet slips in each of the three samples -> 12 violations
    stances = [equal_ratio_stance(0.3, mu=0.2)] * 3
    cs = fa.solve_cycle(stances, "pseudo_inverse")
    m = fa.cycle_metrics(cs, periodic=False)
    ratios = cs.friction_ratio
    assert np.all(ratios > 0.2)
    assert m["violations"] == 12


def test_compare_table_columns_and_gap():
    stances = [equal_ratio_stance(k, mu=0.6) for k in (0.1, 0.2)]
    df = fa.compare(stances, methods=["socp_cone", "qp_pyramid", "pseudo_inverse"], rtol=1e-3)
    assert list(df["method"]) == ["socp_cone", "qp_pyramid", "pseudo_inverse"]
    for col in ["method", "required_mu", "walkable_mu", "min_normal", "violations", "max_jump",
                "switch_jump", "objective_gap", "time_median", "time_p95"]:
        assert col in df.columns
    gap = df.set_index("method")["objective_gap"]
    assert gap["socp_cone"] == pytest.approx(0.0, abs=1e-9)   # least effort (the cone is widest)
    assert gap["qp_pyramid"] >= -1e-9
    with pytest.raises(fa.ProblemError, match="method_options"):
        fa.compare(stances, methods=["socp_cone"], method_options={"qp_pyramid": {}})


def test_compare_takes_walkable_values_searched_elsewhere():
    """``walkable={method: μ}`` (what ``reproduce --jobs`` passes from its workers): the table
    equals the one that searched itself, the value given is the value shown (notes follow
    it), the methods left out are still searched, and wrong keys or values are refused."""
    c = fa.examples.chen_crawl("II", samples=20)
    methods = ["socp_cone", "qp_pyramid", "pseudo_inverse"]
    kept = ["method", "solved", "required_mu", "walkable_mu", "objective_gap", "notes"]
    full = fa.compare(c, methods=methods, repeats=1, rtol=1e-2)
    given = {"socp_cone": fa.walkable_mu(c, "socp_cone", rtol=1e-2)}
    part = fa.compare(c, methods=methods, repeats=1, rtol=1e-2, walkable=given)
    assert full[kept].equals(part[kept])
    floor = fa.compare(c, methods=methods, repeats=1, walkable={"socp_cone": fa.metrics.MU_FLOOR,
                                                                 "qp_pyramid": math.inf})
    row = floor.set_index("method")
    assert row.walkable_mu["socp_cone"] == fa.metrics.MU_FLOOR and "search floor" in row.notes["socp_cone"]
    assert row.walkable_mu["qp_pyramid"] == math.inf and "fails at some sample" in row.notes["qp_pyramid"]
    assert row.walkable_mu["pseudo_inverse"] == full.set_index("method").walkable_mu["pseudo_inverse"]
    for bad, words in [({"lp_pyramid": 0.1}, "not compared"), ({"socp_cone": -1.0}, "walkable"),
                       ({"socp_cone": "0.1"}, "must be a number")]:
        with pytest.raises(fa.ProblemError, match=words):
            fa.compare(c, methods=methods, repeats=1, walkable=bad)


def test_compare_skips_level_only_methods_on_tilted_ground():
    s = equal_ratio_stance(0.1)
    tilted = s.replace(contacts=[c.replace(normal=(0.05, 0, 1)) for c in s.contacts])
    df = fa.compare([tilted], walkable=False)
    assert "chen_reduced_qp" not in set(df["method"]) and "socp_cone" in set(df["method"])


def test_stop_on_failure_truncates_and_says_so():
    stances = [equal_ratio_stance(0.1), equal_ratio_stance(0.5, mu=0.2), equal_ratio_stance(0.1)]
    cs = fa.solve_cycle(stances, "socp_cone", stop_on_failure=True)
    assert len(cs) == 2 and cs.stopped_at == 1 == cs.extras["stopped_at"] and not cs.ok


def test_objective_gap_has_the_sign_and_size_of_the_extra_effort():
    """Where the inscribed pyramid binds, the QP needs more effort than the cone: its gap is
    the mean relative excess, computed here by hand from the two methods' forces."""
    from conftest import random_stance

    stances = []
    for seed in range(3):                       # μ 2 % above what the pyramid needs: it binds
        s = random_stance(seed, n=4, level=True, torque=False, bounds=False).replace(previous=None)
        stances.append(s.with_mu(s.mu * fa.required_friction(s, cone="pyramid").scale * 1.02))
    df, sols = fa.compare(stances, methods=["socp_cone", "qp_pyramid"], walkable=False, repeats=1,
                          return_solutions=True)
    e = {m: 0.5 * np.nansum(sols[m].forces ** 2, axis=(1, 2)) for m in sols}
    assert np.all(e["qp_pyramid"] > e["socp_cone"] * (1 + 1e-6))     # the pyramid binds
    want = float(np.mean((e["qp_pyramid"] - e["socp_cone"]) / e["socp_cone"]))
    gap = df.set_index("method")["objective_gap"]
    assert gap["qp_pyramid"] == pytest.approx(want, rel=1e-9) and want > 0
    assert gap["socp_cone"] == 0.0


@pytest.mark.parametrize("method", ["lp_pyramid", "qp_pyramid", "socp_cone", "chen_reduced_qp",
                                    "min_torque"])
@pytest.mark.parametrize("cycle", ["wave", "stances", "arrays", "crawl"])
def test_walkable_mu_settling_samples_once_equals_the_plain_bisection(method, cycle):
    """Where samples are not chained, the walkable-μ search solves at each step only the
    samples earlier steps left open (and, on Chen's δ-blended crawl, the blended samples and
    their targets); every verdict is the whole cycle's, so the bisection takes the same steps
    and returns the same μ, bit for bit, as solving the whole cycle at every step (the plain
    bisection, run here as the reference)."""
    from forcealloc import metrics as M

    c = {"wave": lambda: fa.examples.jung_baek_wave(1.6, 2 / 3, samples=48),
         "stances": lambda: fa.examples.random_sequence(40, seed=5, mu=(0.2, 0.8),
                                                        level=method == "chen_reduced_qp"),
         "arrays": lambda: fa.StanceBatch.from_arrays(**fa.examples.random_arrays(40, feet=4, seed=2)),
         "crawl": lambda: fa.examples.chen_crawl("II", samples=40)}[cycle]()
    steps = []
    whole = lambda mu: steps.append(mu) or M._all_optimal(M._with_mu(c, mu), method, None, {})  # noqa: E731
    plain = M._bisect(whole, M._cycle_mu(c), 1e-3)
    assert 0 < plain < M.MU_CAP and len(steps) > 8
    assert fa.walkable_mu(c, method) == plain


@pytest.mark.parametrize("method", ["lp_pyramid", "socp_cone", "chen_reduced_qp"])
def test_walkable_mu_of_an_array_batch_equals_that_of_its_stances(method):
    """The bisection on an array batch (μ replaced in the packed arrays) and on the same
    stances as objects (each re-validated at every μ) give the same walkable μ."""
    for seed in (4, 5):
        batch = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(20, seed=seed))
        assert fa.walkable_mu(batch, method) == fa.walkable_mu(list(batch.stances), method)
        assert 0 < fa.walkable_mu(batch, method) < 10


# --- convergence as the sampling is refined -------------------------------------------------
def test_a_gait_made_again_with_more_samples_is_the_same_gait():
    """refined(2): the generator's call with twice the samples (same μ after with_mu, same
    loads at the shared instants); a cycle no generator made says it cannot."""
    c = fa.examples.chen_crawl("II", samples=20).with_mu(0.3)
    f = c.refined(2)
    assert len(f) == 40 and f.name == c.name
    assert np.all(f.stances[0].mu == 0.3)
    np.testing.assert_allclose(f.times[::2], c.times)
    for a, b in zip(c.stances, f.stances[::2]):
        np.testing.assert_allclose(a.wrench, b.wrench, atol=1e-12)
        np.testing.assert_allclose(a.positions, b.positions, atol=1e-12)
    import dataclasses
    with pytest.raises(fa.ProblemError, match="not made by a gait generator"):
        dataclasses.replace(c, remake=None).refined()
    with pytest.raises(fa.ProblemError, match="factor"):
        c.refined(0)


def test_walkable_mu_convergence_flags_a_metric_that_moves_with_the_sampling():
    """On Chen's crawl the exact cone's walkable μ is a property of the method (40 and 80
    samples agree); the pseudo-inverse's, the largest friction ratio of forces that ignore μ,
    peaks between samples near lift-off and moves (3.67 → 6.68): flagged, not hidden."""
    ch = fa.examples.chen_crawl("II", samples=40)
    cone = fa.metrics.walkable_mu_convergence(ch, "socp_cone")
    assert cone.converged and cone.refined_samples == 80
    pinv = fa.metrics.walkable_mu_convergence(ch, "pseudo_inverse")
    assert not pinv.converged and pinv.change > 0.1
    assert pinv.walkable_mu == pytest.approx(fa.walkable_mu(ch, "pseudo_inverse"))
    with pytest.raises(fa.ProblemError, match="GaitCycle"):
        fa.metrics.walkable_mu_convergence(list(ch.stances), "socp_cone")


def test_compare_reports_convergence_columns():
    cyc = fa.examples.urdf_crawl("go1", 20)
    tab = fa.compare(cyc, methods=["socp_cone", "balance_qp"], repeats=1, rtol=1e-2,
                     convergence=True)
    cols = list(tab.columns)
    assert cols[cols.index("walkable_mu") + 1:cols.index("walkable_mu") + 3] == [
        "walkable_mu_2N", "converged"]
    row = tab.set_index("method")
    assert bool(row.loc["socp_cone", "converged"])
    assert row.loc["socp_cone", "walkable_mu_2N"] == pytest.approx(
        row.loc["socp_cone", "walkable_mu"], rel=0.01)
    assert np.isnan(row.loc["balance_qp", "walkable_mu_2N"])      # soft: no walkable μ
    with pytest.raises(fa.ProblemError, match="convergence"):
        fa.compare(cyc, methods=["socp_cone"], convergence="yes")


@pytest.mark.parametrize("make", [lambda: fa.examples.chen_crawl("II"), lambda: fa.examples.jung_baek_wave()],
                         ids=["chen_crawl_II", "jung_baek_wave"])
@pytest.mark.parametrize("method", ["socp_cone", "qp_pyramid"])
def test_the_papers_cycles_walkable_mu_converges_at_the_default_sampling(make, method):
    """The cone and pyramid methods on the papers' cycles at their default N (200, 240) and
    2N agree to CONVERGENCE_RTOL (the real robots' cycles: tests/robots/test_centroidal.py)."""
    c = fa.metrics.walkable_mu_convergence(make(), method)
    assert c.converged and math.isfinite(c.walkable_mu), c


def test_compare_says_why_a_walkable_mu_moves_with_the_sampling():
    tab = fa.compare(fa.examples.chen_crawl("II", samples=40), methods=["pseudo_inverse"],
                     repeats=1, rtol=1e-2, convergence=True)
    assert not tab.converged[0]
    assert "moves with the sampling" in tab.notes[0] and "δ blend" in tab.notes[0]


@pytest.mark.parametrize("scale", [1.0, 1e4])          # a threshold in newtons would show
def test_an_unloaded_foot_has_friction_ratio_zero_and_a_loaded_one_its_ratio(scale):
    """By hand: feet 1–3 at ratios 0.1, 0.3, 0.2; foot 0 carries nothing, or a tangential
    force of 1e-9 of the force scale with no normal force (numerically nothing: ratio 0, the
    documented rule, not 0/0 or inf); a foot loaded tangentially with f_n ≤ 0 needs inf."""
    s = fa.Stance(contacts=four_feet(mu=0.9),
                  load=fa.Wrench(force=(0.0, 0.0, -200.0 * scale)))
    G = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 50.0], [0.0, 21.0, 70.0], [12.0, 0.0, 60.0]]) * scale
    np.testing.assert_allclose(fa.solution.friction_ratio(s, G), [0.0, 0.1, 0.3, 0.2], rtol=1e-12)
    G[0] = (1e-9 * s.scale(), 0.0, 0.0)
    assert fa.solution.friction_ratio(s, G)[0] == 0.0
    G[0] = (1e-3 * s.scale(), 0.0, 0.0)                # a real tangential load, no normal force
    assert fa.solution.friction_ratio(s, G)[0] == math.inf
    G[0] = (0.0, 0.0, 0.0)
    sol = fa.Solution(forces=G, status="optimal", objective=0.0, method="m", solver="s",
                      solve_time=0.0, wall_time=0.0, residual=0.0,
                      friction_ratio=fa.solution.friction_ratio(s, G), stance=s)
    assert sol.required_mu == pytest.approx(0.3)
