"""fa.sensitivity for the methods with their own problems ("program") and the equal-ratio
closed form, and gait derivatives through chained cycles — against independent truths:

* central finite differences of each method's own answer (``fa.solve`` on perturbed stances,
  its own solver: qpOASES, IPOPT, Clarabel, or the closed form) on hypothesis-generated
  stances, for every parameter the method reads — the previous sample's forces included;
* the equal-ratio baseline's load derivative along the loads where it is feasible;
* the forward-mode chain rule through a chained cycle (Jung & Baek's f⁻, a continuity
  weight) against central differences of the whole pipeline gait → cycle → required μ;
* Chen's δ-blended samples differentiated at the stance solve_cycle solved.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forcealloc as fa
from forcealloc.sensitivity.cycle import _Solved

from conftest import adversarial_stances, central_differences, perturbed, random_stance

#: Declarative references tightened where the default accuracy would drown central
#: differences (h = 1e-5 turns 1e-8 of force noise into 1e-3 of derivative).
TIGHT = {"jung_baek_opt": {"solver_options": {"tol_gap_abs": 1e-13, "tol_gap_rel": 1e-13,
                                              "tol_feas": 1e-13}},
         # IPOPT at its default 1e-11 keeps a barrier residue ~1e-6 N per unit μ at rows
         # 1e-3 σ from active (the exact derivative there is 0)
         "smooth_cone": {"solver_options": {"ipopt.tol": 1e-14}},
         "min_torque": {"solver_options": {"ipopt.tol": 1e-14}}}
PROGRAMS = ["balance_qp", "smooth_cone", "min_torque", "chen_reduced_qp", "jung_baek_opt"]
#: what each reads besides load, positions and mu
READS = {"balance_qp": ("fz_min", "fz_max", "previous"), "smooth_cone": ("fz_min", "fz_max"),
         "min_torque": ("fz_min", "fz_max"), "chen_reduced_qp": ("fz_min", "fz_max"),
         "jung_baek_opt": ("fz_min", "fz_max", "previous")}


def _stance(method, seed, low_mu=False):
    mu = (0.25, 0.4) if low_mu else (0.5, 1.0)
    if method == "min_torque":                       # every foot needs a torque map
        s = fa.examples.random_sequence(1, seed=seed, mu=mu)[0]
        rng = np.random.default_rng(seed)
        return s.replace(previous=rng.normal(scale=20.0, size=(s.n, 3)))
    level = method in ("chen_reduced_qp", "jung_baek_opt")
    s = random_stance(seed, n=4, bounds=True, level=level or None, torque=False, mu=mu)
    if method == "chen_reduced_qp" and low_mu:     # just above the global ratio: a thin band
        W = s.reduced_load()
        s = s.with_mu(1.05 * max(abs(W[0]), abs(W[1])) / abs(W[2]) + 0.01)
    return s


def _check(method, s, **options):
    try:
        d = fa.sensitivity(s, method, **options)
    except fa.NotDifferentiable:
        return None
    scale = np.abs(d.forces).max()
    ref = {**TIGHT.get(method, {}), **options}
    for name in ("load", "positions", "mu") + READS[method]:
        ana = d[name]
        if name == "fz_min" and np.isnan(ana).any():          # one-sided columns, said
            assert "one-sided" in d.note
            keep = ~np.isnan(ana).any(axis=(0, 1))
            s_keep = [i for i in range(s.n) if keep[i]]
            num = _columns(s, method, name, s_keep, ref)
            ana = ana[:, :, s_keep]
        else:
            num = central_differences(s, method, name, ana.shape[2:], richardson=True, **ref)
        err = np.abs(ana - num).max()
        # the floor 1e-7 σ per unit parameter: interior-point references (even tightened)
        # depend ~1e-8 σ on rows near activity, where the exact derivative is 0
        assert err <= 1e-5 * max(np.abs(num).max(), 1e-3 * scale) + 1e-7 * scale, (method, name, err)
    return d


def _columns(s, method, name, contacts, ref, h=1e-5):
    """Richardson central differences of the forces w.r.t. a per-contact parameter, for the
    given contacts only: (n, 3, len(contacts))."""
    out = []
    for i in contacts:
        d = [(fa.solve(perturbed(s, name, i, hh), method, **ref).forces
              - fa.solve(perturbed(s, name, i, -hh), method, **ref).forces) / (2 * hh)
             for hh in (h, h / 2)]
        out.append((4 * d[1] - d[0]) / 3)
    return np.stack(out, axis=2) if out else np.zeros((s.n, 3, 0))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), low_mu=st.booleans())
@pytest.mark.parametrize("method", PROGRAMS)
def test_program_derivatives_equal_central_differences(method, seed, low_mu):
    _check(method, _stance(method, seed, low_mu))


@pytest.mark.parametrize("method, options", [
    ("balance_qp", {}), ("smooth_cone", {}), ("min_torque", {}), ("chen_reduced_qp", {}),
    ("jung_baek_opt", {}), ("jung_baek_opt", {"epsilon_weight": 0.02})])
def test_active_rows_are_differentiated(method, options):
    """Low μ (or a tight ε): friction rows, cones, bands and continuity bounds active — their
    θ-dependence (μ, μ* = √(μ² − k²), ε = ε_w |F_z|) is in the derivative."""
    hit = 0
    for seed in range(40):
        s = _stance(method, seed, low_mu=True)
        if "epsilon_weight" in options:                # f⁻ near the answer: (12) binds
            s = random_stance(seed, n=6, bounds=True, level=True, torque=False, mu=(0.25, 0.4))
            base = fa.solve(s.replace(previous=None), method)
            if base.status != "optimal":
                continue
            noise = np.random.default_rng(seed).normal(scale=0.03 * abs(s.wrench[2]), size=s.n)
            s = s.replace(previous=base.forces + np.outer(noise, [0.0, 0.0, 1.0]))
        d = _check(method, s, **options)
        if d is not None and d.active:
            hit += 1
            if hit == 2:
                return
    pytest.fail(f"{method}: fewer than two differentiable stances with active rows")


def test_smooth_cone_barrier_is_differentiated():
    """The relaxed barrier has no constraint rows: the derivative is the objective's own
    (both branches of the relaxation), checked at low μ where the barrier pulls hardest."""
    done = 0
    for seed in range(6):
        d = _check("smooth_cone", _stance("smooth_cone", seed, low_mu=True), barrier=True)
        if d is not None:
            assert d.active == []
            done += 1
    assert done >= 3


def test_balance_qp_reads_the_previous_forces_and_others_do_not():
    s = _stance("balance_qp", 5)
    assert np.abs(fa.sensitivity(s, "balance_qp", wrt="previous")["previous"]).max() > 1e-3
    assert np.abs(fa.sensitivity(s, "socp_cone", wrt="previous")["previous"]).max() == 0.0


def test_chen_reduced_qp_with_a_vertical_load_refuses_only_the_load():
    """k_x = k_y = 0: a horizontal push chooses the tied axis, so no load derivative; the
    other parameters keep theirs, and axis= holds the axis."""
    s = fa.examples.chen_crawl("I", samples=20, mu=0.6).stances[2]
    with pytest.raises(fa.NotDifferentiable, match="axis"):
        fa.sensitivity(s, "chen_reduced_qp", wrt="load")
    d = fa.sensitivity(s, "chen_reduced_qp", wrt=("positions", "mu"))
    num = central_differences(s, "chen_reduced_qp", "positions", (s.n, 3))
    assert np.abs(d["positions"] - num).max() <= 1e-5 * max(np.abs(num).max(), 1.0)
    d = fa.sensitivity(s, "chen_reduced_qp", wrt="load", axis="y")
    num = central_differences(s, "chen_reduced_qp", "load", (6,), axis="y")
    assert np.abs(d["load"] - num).max() <= 1e-5 * max(np.abs(num).max(), 1.0)


def _consistent_stance():
    """Feet at different heights and a load whose moment is perpendicular to its force
    (k_x M_x + k_y M_y + M_z = 0): where every foot at the global ratio balances it."""
    F = np.array([3.0, -2.0, -200.0])
    d = F / F[2]
    M = np.array([1.0, -1.0, 0.5])
    M = M - (M @ d) / (d @ d) * d
    feet = [(0.3, 0.2, -0.25), (-0.3, 0.2, -0.3), (-0.3, -0.2, -0.22), (0.3, -0.2, -0.27)]
    return fa.Stance(contacts=[fa.Contact(p, mu=1.0) for p in feet], load=fa.Wrench(force=F, moment=M))


def test_equal_ratio_derivatives_on_the_set_where_it_is_feasible():
    s = _consistent_stance()
    d = fa.sensitivity(s, "analytical_equal_ratio")
    assert "along loads" in d.note
    num = central_differences(s, "analytical_equal_ratio", "positions", (4, 3))
    assert np.abs(d["positions"] - num).max() <= 1e-6 * np.abs(num).max()
    # the load: along a direction that keeps k_x M_x + k_y M_y + M_z = 0 (M_z re-solved)
    rng = np.random.default_rng(0)

    def on_set(W):
        W = W.copy()
        W[5] = -(W[0] * W[3] + W[1] * W[4]) / W[2]
        return W

    W0, h = s.wrench, 1e-5
    v = on_set(W0 + 1e-3 * rng.normal(size=6)) - W0
    v /= np.linalg.norm(v)
    a, b = (fa.solve(s.replace(load=fa.Wrench(force=W[:3], moment=W[3:])), "analytical_equal_ratio")
            for W in (on_set(W0 + h * v), on_set(W0 - h * v)))
    assert a.status == b.status == "optimal"
    num = (a.forces - b.forces) / (2 * h)
    # the set is curved: the chord's direction differs from v by O(h)
    assert np.abs(np.tensordot(d["load"], v, axes=(2, 0)) - num).max() <= 1e-5 * np.abs(num).max()
    # off the set the method is infeasible: no two-sided derivative, as the note says
    off = W0 + np.array([0, 0, 0, 0, 0, 1e-3])
    assert fa.solve(s.replace(load=fa.Wrench(force=off[:3], moment=off[3:])),
                    "analytical_equal_ratio").status == "infeasible"


def test_equal_ratio_refuses_where_it_has_no_derivative():
    s = random_stance(4, n=3, level=True)
    with pytest.raises(fa.NotDifferentiable):
        fa.sensitivity(s, "analytical_equal_ratio")


def _wave(**p):
    return fa.examples.jung_baek_wave(samples=36, mu=3.0, **p)


@pytest.mark.parametrize("method, options", [("jung_baek_opt", {}), ("socp_cone", {"w_c": 0.5})])
def test_gait_derivative_through_a_chained_cycle_equals_finite_differences(method, options):
    """Each sample reads the previous one's forces: the chain rule runs forward from the
    first sample (itself chained to its own unchained answer) to the arg-max — checked
    against central differences of gait → chained cycle → required μ."""
    params = {"speed": 1.2, "stroke": 0.7, "swing_height": 0.03}
    cs = fa.solve_cycle(_wave(**params), method, **options)
    assert cs.continuity == "previous"
    g = fa.required_mu_gradient(_wave(**params), method, gait=_wave, gait_params=params, **options)
    assert g.sample > 0
    for name, v in params.items():
        h = 1e-4 * v
        up, dn = (fa.solve_cycle(_wave(**{**params, name: v + s * h}), method, **options).required_mu
                  for s in (1, -1))
        fd = (up - dn) / (2 * h)
        assert abs(g.gait[name] - fd) <= 1e-5 * max(abs(fd), 1e-2), (name, g.gait[name], fd)


def test_the_chain_matters():
    """Dropping the previous sample's dependence (the stance-only terms) gives a different
    number: the forward recursion is what the test above checks, not a no-op."""
    params = {"speed": 1.2, "stroke": 0.7, "swing_height": 0.03}
    cyc = _wave(**params)
    g = fa.required_mu_gradient(cyc, "jung_baek_opt", gait=_wave, gait_params=params)
    cs = fa.solve_cycle(cyc, "jung_baek_opt")
    solved = _Solved(cyc, cs, "jung_baek_opt", {})
    k = g.sample
    leg = list(cs.legs).index(g.contact)
    i = list(np.flatnonzero(cs.support[k])).index(leg)
    d = fa.sensitivity(solved.stances[k], "jung_baek_opt", wrt=("load", "positions", "tangential"),
                       solution=cs.solutions[k])
    plus, minus = _wave(**{**params, "speed": 1.2 + 1e-6}), _wave(**{**params, "speed": 1.2 - 1e-6})
    sp, sm = plus.stances[k], minus.stances[k]
    from forcealloc.sensitivity.gradients import _ratio_gradient

    _, dr = _ratio_gradient(solved.stances[k], d.forces, i)
    local = (np.tensordot(d["load"][i], (sp.wrench - sm.wrench) / 2e-6, axes=1)
             + np.tensordot(d["positions"][i], (sp.positions - sm.positions) / 2e-6, axes=2)
             + np.tensordot(d["tangential"][i], (np.asarray(sp.tangential) - np.asarray(sm.tangential)) / 2e-6,
                            axes=2))
    assert abs(float(dr @ local) - g.gait["speed"]) > 1e-3 * abs(g.gait["speed"])


def test_blended_samples_are_differentiated_at_the_stance_solved():
    """Chen's δ blend fixes the lifting leg's force: sensitivity sees that stance (before,
    the cycle's unblended stance made the answer look like no KKT point); the gait chain
    through the blend is refused, saying what to do."""
    cyc = fa.examples.chen_crawl("I", samples=20, mu=0.6)
    cs = fa.solve_cycle(cyc, "socp_cone")
    solved = _Solved(cyc, cs, "socp_cone", {})
    blended = sorted(cs.blend)
    assert blended
    for k in blended:
        assert solved.stances[k].fixed
        d = fa.sensitivity(solved.stances[k], "socp_cone", wrt="load", solution=cs.solutions[k])
        num = central_differences(solved.stances[k], "socp_cone", "load", (6,))
        assert np.abs(d["load"] - num).max() <= 1e-5 * max(np.abs(num).max(), 1.0)
    solved.refuse_blend([0])
    with pytest.raises(fa.NotApplicable, match="continuity='none'"):
        solved.refuse_blend(blended)


def test_perturbed_helper_moves_the_previous_forces():
    s = random_stance(1, n=4)
    p = perturbed(s, "previous", (2, 1), 0.5)
    assert p.previous[2, 1] - s.previous[2, 1] == pytest.approx(0.5)


# --- a whole cycle at once ------------------------------------------------------------------

def _same(a, b):
    assert np.array_equal(a.status, b.status), [(k, x[:60], y[:60]) for k, (x, y) in
                                               enumerate(zip(a.status, b.status)) if x != y]
    for name in a.derivatives:
        x, y = a[name], b[name]
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        scale = max(1.0, float(np.nanmax(np.abs(y), initial=0.0)))
        assert np.nanmax(np.abs(x - y), initial=0.0) <= 1e-8 * scale, name
        # how far each parameter may move: the same rows, rates and multipliers on both paths
        # (beyond 1e9 — a rate at round-off on one path, exactly 0 on the other — is "never")
        ra, rb = (np.where(r > 1e9, np.inf, r) for r in (a.valid_step[name][a.ok],
                                                          b.valid_step[name][b.ok]))
        assert np.array_equal(np.isinf(ra), np.isinf(rb)), name
        fin = np.isfinite(rb)
        np.testing.assert_allclose(ra[fin], rb[fin], rtol=1e-6, err_msg=name)
        v, w = a.value_gradient[name], b.value_gradient[name]
        assert np.nanmax(np.abs(v - w), initial=0.0) <= 1e-8 * max(1.0, float(np.nanmax(np.abs(w), initial=0.0)))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stances=st.lists(adversarial_stances(), min_size=3, max_size=6),
       method=st.sampled_from(["socp_cone", "qp_pyramid"]))
def test_cycle_sensitivity_batch_equals_the_symbolic_path(stances, method):
    """The closed-form KKT pieces (hand-derived) against CasADi's automatic differentiation,
    sample by sample, on adversarial stances (unloaded, near-collinear, torque-limited,
    tilted, bounded, fixed feet): same refusals, same numbers."""
    cs = fa.solve_cycle(stances, method)
    a = fa.cycle_sensitivity(stances, method, solution=cs)
    b = fa.cycle_sensitivity(stances, method, solution=cs, backend="per-sample")
    assert a.backend == "batch" and b.backend == "per-sample"
    _same(a, b)


@pytest.mark.parametrize("method", ["socp_cone", "qp_pyramid"])
def test_cycle_sensitivity_on_gaits_with_active_rows(method):
    for cyc in (fa.examples.jung_baek_wave(samples=24, mu=0.45),
                fa.examples.chen_crawl("II", samples=20, mu=0.2)):
        cs = fa.solve_cycle(cyc, method)
        a = fa.cycle_sensitivity(cyc, method, solution=cs)
        b = fa.cycle_sensitivity(cyc, method, solution=cs, backend="per-sample")
        _same(a, b)
        assert a.ok.sum() >= len(a.status) // 2
        assert a.per_sample == []              # clear-cut samples: all vectorised
        # legs in the air carry no force: no derivative there, and nothing moves them
        swing = ~cs.support
        assert np.all(a["load"][a.ok][swing[a.ok]] == 0.0)


def test_cycle_sensitivity_per_sample_methods_and_refusals():
    cyc = _wave(speed=1.2, stroke=0.7, swing_height=0.03)
    d = fa.cycle_sensitivity(cyc, "jung_baek_opt", wrt=("load", "previous"))
    assert d.backend == "per-sample" and d.ok.all()
    cs = fa.solve_cycle(cyc, "jung_baek_opt")
    solved = _Solved(cyc, cs, "jung_baek_opt", {})
    k = 7
    legs = np.flatnonzero(cs.support[k])
    one = fa.sensitivity(solved.stances[k], "jung_baek_opt", wrt="previous", solution=cs.solutions[k])
    np.testing.assert_allclose(d["previous"][k][np.ix_(legs, range(3), legs, range(3))],
                               one["previous"], atol=1e-12)
    with pytest.raises(fa.NotApplicable, match="per-sample"):
        fa.cycle_sensitivity(cyc, "jung_baek_opt", backend="batch")
    low = fa.examples.jung_baek_wave(samples=12, mu=0.05)
    d = fa.cycle_sensitivity(low, "socp_cone", wrt="load")
    assert not d.ok.any() and all("infeasible" in s for s in d.status)
    assert np.isnan(d["load"]).all()


def test_duty_factor_and_foot_placement_derivatives():
    """The remaining gait parameters of the issue: the duty factor (event times move; the
    support pattern of the samples stays) and the foot placement (the hips' lateral offset
    of the rectangle layout), through the arg-max — against central differences of the
    pipeline with steps small enough that no event crosses a sample."""
    def make(**p):
        return fa.examples.jung_baek_wave(samples=48, mu=3.0, layout="rectangle", **p)

    params = {"duty_factor": 0.7, "half_width": 0.5}
    g = fa.required_mu_gradient(make(**params), "socp_cone", gait=make, gait_params=params)
    for name, v in params.items():
        h = 1e-5 * v
        up, dn = (fa.solve_cycle(make(**{**params, name: v + s * h}), "socp_cone").required_mu
                  for s in (1, -1))
        fd = (up - dn) / (2 * h)
        assert abs(g.gait[name] - fd) <= 1e-4 * max(abs(fd), 1e-2), (name, g.gait[name], fd)


@pytest.mark.parametrize("method", ["jung_baek_opt", "balance_qp", "pseudo_inverse"])
def test_walkable_mu_gradient_refuses_what_is_not_a_friction_threshold(method):
    """Chained (jung_baek_opt), soft equilibrium (balance_qp), μ-free (pseudo_inverse): the
    walkable μ is not the samples' friction threshold; the refusal says what to use."""
    with pytest.raises(fa.NotApplicable, match="required_mu_gradient"):
        fa.walkable_mu_gradient(_wave(), method)
