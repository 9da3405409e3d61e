"""solve_cycle's fast path against the declarative path (issue: fast path).

Independent truth: the per-stance CVXPY / numpy formulation (``backend="cvxpy"``), and for
the batched IPM a second solver (Clarabel through CVXPY) on hand-made cone QPs.  Nothing
here measures time (benchmarks/solve_time.py does).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import forcealloc as fa
from forcealloc import batch as B
from forcealloc.conic import ipm as _ipm

from conftest import random_stance

FAST = ["pseudo_inverse", "jung_baek_target", "jung_baek_opt", "analytical_equal_ratio",
        "chen_reduced_qp", "lp_pyramid", "compact_dual_lp", "qp_pyramid", "socp_cone"]
#: Options of the declarative reference: jung_baek_opt chains every sample to the last one, so
#: Clarabel's default accuracy (~1e-8 of the forces per sample) adds up along a cycle to ~1e-5;
#: the fast path's answers are KKT points to 1e-9 — compared with a reference as tight.
TIGHT = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "tol_ktratio": 1e-10}
REF = {"jung_baek_opt": {"solver_options": TIGHT}}


def _reference(c, method, **kw):
    """The declarative path's answer (tight where a chain needs it, :data:`REF`)."""
    return fa.solve_cycle(c, method, backend="cvxpy", **kw, **REF.get(method, {}))
CONVEX = ["lp_pyramid", "compact_dual_lp", "qp_pyramid", "socp_cone"]


def _agree(ref: fa.CycleSolution, fast: fa.CycleSolution, method: str):
    assert list(fast.status) == list(ref.status)
    ok = ref.status == "optimal"
    if not ok.any():
        return
    scale = np.nanmax(np.abs(ref.forces[ok]))
    if fa.registry.get_method(method).kind == "LP":   # optima need not be unique: equal optimum
        # the margin agrees to 1e-8 of each stance's force scale (the IPM meets ~2e-10; an IPM
        # tolerance loosened to 1e-6 gives ~1e-5)
        sigma = np.array([s.stance.scale() for s in ref.solutions])[ok]
        assert np.all(np.abs(fast.objective[ok] - ref.objective[ok]) <= 1e-8 * sigma)
        if method == "compact_dual_lp":   # strong duality at the IPM's multipliers: cᵀu = s*
            dual = np.array([s.extras.get("dual_objective", np.nan) for s in fast.solutions])[ok]
            assert np.all(np.abs(dual - fast.objective[ok]) <= 1e-8 * sigma)
    else:
        np.testing.assert_allclose(fast.forces[ok], ref.forces[ok], rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(fast.objective[ok], ref.objective[ok], rtol=1e-6,
                                   atol=1e-9 * scale ** 2)


@pytest.mark.parametrize("method", FAST)
def test_methods_registry_says_what_has_a_fast_path(method):
    spec = fa.registry.get_method(method)
    assert spec.has_fast_path
    assert fa.methods().set_index("name").loc[method, "fast_path"] == spec.batch_solver


@pytest.mark.parametrize("method", CONVEX)
@pytest.mark.parametrize("seed", [0, 1])
def test_convex_random_sequence_agrees(method, seed):
    st_ = fa.examples.random_sequence(60, seed=seed, mu=(0.15, 0.6))   # low μ: some infeasible
    ref = fa.solve_cycle(st_, method, continuity="none", backend="cvxpy")
    fast = fa.solve_cycle(st_, method, continuity="none", backend="fast")
    assert fast.backend == "fast" and ref.backend == "cvxpy"
    _agree(ref, fast, method)
    # the fast path does the work itself: on these well-posed stances it hands back at most
    # 2 % to the declarative path (it hands back none today; a loosened IPM tolerance or a
    # broken polish sends 7–10 % back, unnoticed without this guard)
    assert len(fast.extras["fallback"]) <= 0.02 * len(st_)


@pytest.mark.parametrize("method", CONVEX)
def test_convex_mixed_structures_agree(method):
    """Random stances of every structure (3–6 feet, bounds, torque maps, fixed contacts,
    tilted or level): each structure becomes its own batch."""
    st_ = [random_stance(k, fixed=bool(k % 3 == 0)) for k in range(40)]
    _agree(fa.solve_cycle(st_, method, continuity="none", backend="cvxpy"),
           fa.solve_cycle(st_, method, continuity="none", backend="fast"), method)


@pytest.mark.parametrize("method", ["pseudo_inverse", "jung_baek_target", "analytical_equal_ratio",
                                    "chen_reduced_qp", "qp_pyramid", "socp_cone"])
@pytest.mark.parametrize("case", ["I", "II", "fig5"])
def test_chen_crawl_agrees(method, case):
    c = fa.examples.chen_crawl(case, samples=60)
    _agree(fa.solve_cycle(c, method, backend="cvxpy"), fa.solve_cycle(c, method), method)


@pytest.mark.parametrize("method", FAST)
def test_jung_baek_wave_agrees(method):
    c = fa.examples.jung_baek_wave(samples=48)
    ref = _reference(c, method)
    fast = fa.solve_cycle(c, method)
    _agree(ref, fast, method)


def test_infeasible_samples_stay_infeasible_and_are_explained():
    c = fa.examples.chen_crawl("II", samples=40)        # the inscribed pyramid cannot hold μ = 0.05
    fast = fa.solve_cycle(c, "lp_pyramid", backend="fast")
    assert set(fast.status) == {"infeasible"}
    assert all(s.status == "infeasible" and s.message for s in fast.solutions)
    fig5 = fa.solve_cycle(fa.examples.chen_crawl("fig5", samples=40), "chen_reduced_qp", backend="fast")
    bad = [s for s in fig5.solutions if s.status == "infeasible"]
    assert bad and all("interval" in s.message or "mu" in s.message for s in bad)


@pytest.mark.parametrize("method", ["qp_pyramid", "socp_cone", "pseudo_inverse"])
def test_lazy_solutions_match_the_arrays(method):
    c = fa.examples.jung_baek_wave(samples=24)
    cs = fa.solve_cycle(c, method)
    assert cs.backend == "fast"
    sols = cs.solutions
    assert len(sols) == len(cs)
    for k, s in enumerate(sols):
        assert s.status == cs.status[k]
        np.testing.assert_array_equal(s.forces, cs.forces[k, np.flatnonzero(cs.support[k])])
        assert s.extras["backend"] == ("cvxpy" if k in cs.extras["fallback"] else "fast")
        assert s.wall_time == pytest.approx(cs.wall_time[k])
    assert cs.solutions is sols       # built once
    assert len(cs.to_frame()) == int(cs.support.sum())
    m = fa.cycle_metrics(cs)
    assert m["solved"] == len(cs) and np.isfinite(m["wall_median"])


def test_stop_on_failure_on_the_fast_path():
    c = fa.examples.chen_crawl("fig5", samples=60)
    ref = fa.solve_cycle(c, "qp_pyramid", backend="cvxpy", stop_on_failure=True)
    fast = fa.solve_cycle(c, "qp_pyramid", backend="fast", stop_on_failure=True)
    assert fast.stopped_at == ref.stopped_at is not None
    assert list(fast.status) == list(ref.status)


def test_auto_falls_back_to_cvxpy_and_says_why(monkeypatch):
    import dataclasses

    c = fa.examples.chen_crawl("II", samples=20)
    # every built-in method has a fast path: a plug-in method without one
    spec = dataclasses.replace(fa.registry.get_method("lp_pyramid"), name="lp_no_fast", batch=None)
    monkeypatch.setitem(fa.registry._REGISTRY, "lp_no_fast", spec)
    cs = fa.solve_cycle(c, "lp_no_fast")
    assert cs.backend == "cvxpy" and "no fast path" in cs.fast_path_skipped
    cs = fa.solve_cycle(c, "socp_cone", w_c=0.5)
    assert cs.backend == "cvxpy" and "previous" in cs.fast_path_skipped
    cs = fa.solve_cycle(c, "socp_cone", solver="SCS")
    assert cs.backend == "cvxpy" and "solver" in cs.fast_path_skipped
    with pytest.raises(fa.NotApplicable, match="no fast path"):
        fa.solve_cycle(c, "lp_no_fast", backend="fast")
    with pytest.raises(fa.NotApplicable, match="option"):
        fa.solve_cycle(c, "lp_pyramid", backend="fast", solver_options={"time_limit": 1.0})
    with pytest.raises(fa.ProblemError, match="backend"):
        fa.solve_cycle(c, "socp_cone", backend="gpu")


def test_tilted_ground_methods_still_raise_not_applicable():
    st_ = fa.examples.random_sequence(5, level=False)
    with pytest.raises(fa.NotApplicable):
        fa.solve_cycle(st_, "pseudo_inverse", backend="fast")


def test_objective_options_on_the_fast_path():
    st_ = fa.examples.random_sequence(20, seed=3)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(12, 12))
    opts = {"Q": A @ A.T + np.eye(12), "p": rng.normal(size=12)}
    for m in ("qp_pyramid", "socp_cone"):
        _agree(fa.solve_cycle(st_, m, continuity="none", backend="cvxpy", **opts),
               fa.solve_cycle(st_, m, continuity="none", backend="fast", **opts), m)


def test_groups_keep_order_and_structure():
    st_ = [random_stance(k) for k in range(30)]
    groups = B.group(st_)
    idx = np.sort(np.concatenate([g.index for g in groups]))
    np.testing.assert_array_equal(idx, np.arange(30))
    for g in groups:
        for r, k in enumerate(g.index):
            s = st_[k]
            assert list(g.free_index[r]) == s.free
            np.testing.assert_array_equal(g.positions[r], s.positions[s.free])
            np.testing.assert_allclose(g.load[r], s.reduced_load())
            np.testing.assert_allclose(g.grasp()[r], s.grasp_matrix()[:, [3 * i + j for i in s.free for j in range(3)]])
            assert g.fixed_sq[r] == pytest.approx(float(np.sum(s.fixed_forces() ** 2)))
    assert len(groups) <= len(B.group(st_, by_contacts=True))    # free-contact structure merges


def test_chen_crawl_batches_across_fixed_legs():
    """δ-blended four-leg stances (one leg fixed) and three-leg stances all have three free
    feet: one batch for the closed forms instead of one per fixed leg."""
    c = fa.examples.chen_crawl("II", samples=40)
    from forcealloc.cycle import blended_stances as _blended

    spec = fa.registry.get_method("chen_reduced_qp")
    _, blended = _blended(c, list(c.stances), spec, None, {})
    groups = B.group(blended)
    assert len(groups) == 1 and not groups[0].uniform
    with pytest.raises(ValueError, match="identical contact sets"):
        groups[0].fixed_forces


# --- the batched IPM itself, against Clarabel ----------------------------------------------
def _random_cone_qps(seed, B_=40, k=5, l=6, q=3, infeasible=10, rank=None):
    """Random cone QPs, the first ``infeasible`` of them infeasible; with ``rank`` < k, P has
    that rank and c lies in range(P): the objective is constant along null(P), and with few
    rows active at the optimum the minimiser is not unique."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(B_, k, k if rank is None else rank))
    P = A @ np.swapaxes(A, 1, 2) * 0.1
    c = rng.normal(size=(B_, k)) if rank is None else (P @ (3.0 * rng.normal(size=(B_, k, 1))))[..., 0]
    G = rng.normal(size=(B_, l + 3 * q, k))
    u0 = rng.normal(size=(B_, k)) * 0.3
    sl = rng.uniform(0.1, 1, (B_, l))
    sc = rng.normal(size=(B_, q, 3))
    sc[..., 0] = np.linalg.norm(sc[..., 1:], axis=-1) + rng.uniform(0.1, 1, (B_, q))
    h = (G @ u0[..., None])[..., 0] + np.concatenate([sl, sc.reshape(B_, -1)], 1)
    h[:infeasible, :l] -= 30.0
    return _ipm.BatchConeQP(P, c, G, h, l, q)


def _clarabel(prob, b):
    import cvxpy as cp

    u = cp.Variable(prob.P.shape[1])
    l = prob.n_lin
    cons = [prob.G[b, :l] @ u <= prob.h[b, :l]]
    for j in range(prob.n_soc):
        sv = prob.h[b, l + 3 * j:l + 3 * j + 3] - prob.G[b, l + 3 * j:l + 3 * j + 3] @ u
        cons.append(cp.SOC(sv[0], sv[1:]))
    pr = cp.Problem(cp.Minimize(0.5 * cp.quad_form(u, cp.psd_wrap(prob.P[b])) + prob.c[b] @ u), cons)
    pr.solve(solver="CLARABEL")
    return pr.status, u.value, pr.value


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_ipm_against_clarabel(seed):
    prob = _random_cone_qps(seed)
    res = _ipm.solve_batch(prob)
    names = {_ipm.OPTIMAL: "optimal", _ipm.INFEASIBLE: "infeasible"}
    for b in range(prob.B):
        status, u, val = _clarabel(prob, b)
        if res.status[b] == _ipm.UNKNOWN:
            continue                       # handed to the declarative path in real use
        assert names[res.status[b]] == status
        if status == "optimal":
            mine = 0.5 * res.u[b] @ prob.P[b] @ res.u[b] + prob.c[b] @ res.u[b]
            assert mine == pytest.approx(val, rel=1e-6, abs=1e-7)
            np.testing.assert_allclose(res.u[b], u, atol=1e-4 * max(1.0, np.abs(u).max()))
    assert np.mean(res.status != _ipm.UNKNOWN) >= 0.8   # the rest: declarative path


def test_ipm_optimum_is_a_kkt_point():
    prob = _random_cone_qps(5, infeasible=0)
    res = _ipm.solve_batch(prob)
    for b in np.flatnonzero(res.polished):
        _assert_kkt(prob, res, b)
    assert res.polished.sum() >= 0.9 * prob.B


def _assert_kkt(prob, res, b):
    """Problem b's KKT conditions at the IPM result to 1e-10 (stationarity, s and z in the
    cones, complementarity)."""
    u, z = res.u[b], res.z[b]
    s = prob.h[b] - prob.G[b] @ u
    assert np.abs(prob.P[b] @ u + prob.c[b] + prob.G[b].T @ z).max() < 1e-10
    assert _ipm._cone_violation(s[None], prob.n_lin, prob.n_soc)[0] < 1e-10
    assert _ipm._cone_violation(z[None], prob.n_lin, prob.n_soc)[0] < 1e-10
    assert abs(s @ z) < 1e-10


@pytest.mark.parametrize("rank, l, q", [(2, 4, 1), (3, 6, 0)])
def test_polish_certifies_non_unique_minimisers(rank, l, q):
    """A singular P whose null space the active rows do not fix (min_torque on a leg at a
    singularity): the polish's Newton matrix is singular there.  Every stance is still
    polished to a KKT point of the whole problem, at Clarabel's optimal value (without the
    polish's proximal term fewer than half were, measured)."""
    prob = _random_cone_qps(0, l=l, q=q, infeasible=0, rank=rank)
    res = _ipm.solve_batch(prob)
    assert np.all(res.status == _ipm.OPTIMAL) and np.all(res.polished)
    for b in range(prob.B):
        _assert_kkt(prob, res, b)
        u = res.u[b]
        status, _u, val = _clarabel(prob, b)
        assert status == "optimal"
        assert 0.5 * u @ prob.P[b] @ u + prob.c[b] @ u == pytest.approx(val, rel=1e-7, abs=1e-8)


def test_dense_kernel_divides_by_zero_into_inf_not_an_exception():
    """A cone λ whose λ₀² − ‖λ₁‖² rounds to exactly 0 made the compiled dense kernel raise
    ZeroDivisionError out of a walkable-μ search (numba's default error model; it depended on
    how one compilation reassociated the sums).  In numpy's error model the division gives
    inf/NaN, which the iteration reports as UNKNOWN — the caller's fallback."""
    from forcealloc.conic import ipm_kernel as K

    out = np.zeros(3)
    K._jdiv(np.array([1.0, 1.0, 0.0]), np.array([1.0, 0.5, 0.0]), out, 0, 1)   # λ on ∂Q³
    assert not np.all(np.isfinite(out))
    out = np.zeros(1)
    K._jdiv(np.array([0.0]), np.array([1.0]), out, 1, 0)
    assert out[0] == np.inf


def test_ipm_infeasibility_certificate_is_a_farkas_certificate():
    prob = _random_cone_qps(7, infeasible=20)
    res = _ipm.solve_batch(prob)
    for b in np.flatnonzero(res.status == _ipm.INFEASIBLE):
        z = res.z[b]
        assert _ipm._cone_violation(z[None], prob.n_lin, prob.n_soc)[0] <= 0
        assert prob.h[b] @ z < 0
        assert np.abs(prob.G[b].T @ z).max() <= 1e-9 * -(prob.h[b] @ z)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), method=st.sampled_from(CONVEX))
def test_fast_equals_declarative_property(seed, method):
    st_ = fa.examples.random_sequence(6, seed=seed, mu=(0.2, 1.0), torque=bool(seed % 2))
    _agree(fa.solve_cycle(st_, method, continuity="none", backend="cvxpy"),
           fa.solve_cycle(st_, method, continuity="none", backend="fast"), method)


def test_bench_writes_its_tables(tmp_path, monkeypatch):
    from forcealloc.benchmarks import solve_time

    monkeypatch.setattr(solve_time, "sequences", lambda samples: iter(
        [("random4", fa.examples.random_sequence(samples, level=True))]))
    df = solve_time.run(samples=8, repeats=2, methods=["pseudo_inverse", "qp_pyramid"], progress=False)
    assert set(df.backend) == {"cvxpy", "fast"}
    assert df.statuses_agree.all() and (df.max_rel_error <= 1e-6).all()
    assert (df.median_us > 0).all() and (df.ratio > 0).all()     # measured, never asserted on
    files = solve_time.write(df, tmp_path)
    assert {f.name for f in files} == {"solve_time.csv", "solve_time.md", "SOLVE_TIME.md"}
    assert "cpu" in (tmp_path / "SOLVE_TIME.md").read_text()


def test_bench_peers_states_the_scaling_ratio_of_interleaved_timings(tmp_path, monkeypatch):
    """The 16-foot / 4-foot ratio of `bench --peers` comes from rows timed with the two sizes
    interleaved (the rows of the table are timed minutes apart); numbers measured, not
    asserted on."""
    import re

    from forcealloc.benchmarks import peers

    def table_row(problem, m, B, **_):      # the table's rows: a ratio of 100, not to be used
        return [{"problem": problem, "m": m, "B": B, "solver": "forcealloc", "raw_us": float(m ** 2),
                 "packed_us": 1.0, "max_force_diff": 0.0, "statuses_agree": True,
                 "fresh_over_repeated": 1.0, "fallback": 0}]

    monkeypatch.setattr(peers, "available", lambda: {})
    monkeypatch.setattr(peers, "measure", table_row)
    df = peers.run(feet=(4, 16), batches=(), B=12, repeats=1, progress=False)
    inter = df[df.solver.str.startswith(peers.INTERLEAVED)]
    assert set(inter.solver) == {peers.INTERLEAVED, peers.INTERLEAVED + " IPM path"}
    assert set(zip(inter.problem, inter.m)) >= {(p, m) for p in peers.PROBLEMS for m in (4, 16)}
    assert (inter.raw_us > 0).all()
    peers.write(df, tmp_path)
    text = (tmp_path / "PEERS.md").read_text()
    for p in peers.PROBLEMS:
        sub = inter[inter.solver == peers.INTERLEAVED].set_index(["problem", "m"]).raw_us
        r = sub[(p, 16)] / sub[(p, 4)]
        line = re.search(rf"- {p}: 16 feet / 4 feet = ([0-9.]+) \((meets|misses) ≤ 5; timed with the "
                         r"sizes interleaved; the table's rows, timed minutes apart, give 16.00\)", text)
        assert line and float(line.group(1)) == pytest.approx(r, abs=0.006), p
        assert line.group(2) == ("meets" if r <= 5 else "misses")
    assert "interior-point path alone" in text


def test_naming_the_fast_solver_runs_the_fast_path():
    st_ = fa.examples.random_sequence(10, seed=4)
    cs = fa.solve_cycle(st_, "socp_cone", solver="forcealloc-ipm", continuity="none")
    assert cs.backend == "fast"
    ref = fa.solve_cycle(st_, "socp_cone", continuity="none", backend="cvxpy")
    _agree(ref, cs, "socp_cone")


def test_nesterov_todd_scaling_identities():
    """W z = W⁻¹ s = λ, W W⁻¹ = I, W symmetric, and Gᵀ W⁻² G from (η, w̄) equals (W⁻¹G)ᵀ(W⁻¹G)."""
    rng = np.random.default_rng(1)
    B_, l, q = 5, 2, 3

    def interior():
        x = rng.normal(size=(B_, l + 3 * q))
        x[:, :l] = np.abs(x[:, :l]) + 0.1
        c = x[:, l:].reshape(B_, q, 3)
        c[..., 0] = np.linalg.norm(c[..., 1:], axis=-1) + 0.3
        return x

    s, z = interior(), interior()
    W = _ipm._Scaling(s, z, l, q)
    np.testing.assert_allclose(W.apply(z), W.lam, atol=1e-14)
    np.testing.assert_allclose(W.apply(s, inverse=True), W.lam, atol=1e-14)
    v, u = rng.normal(size=(2, B_, l + 3 * q))
    np.testing.assert_allclose(W.apply(W.apply(v, inverse=True)), v, atol=1e-14)
    np.testing.assert_allclose(np.sum(v * W.apply(u), 1), np.sum(W.apply(v) * u, 1), atol=1e-13)
    G = rng.normal(size=(B_, l + 3 * q, 4))
    WiG = np.stack([W.apply(G[:, :, j], inverse=True) for j in range(4)], axis=2)
    Gc = G[:, l:].reshape(B_, q, 3, 4)
    JG = (np.einsum("bqi,bqj->bqij", Gc[:, :, 0], Gc[:, :, 0])
          - np.einsum("bqri,bqrj->bqij", Gc[:, :, 1:], Gc[:, :, 1:]))
    np.testing.assert_allclose(W.gram(G, JG), np.swapaxes(WiG, 1, 2) @ WiG, atol=1e-12)


#: Iterations two roundings of one interior-point algorithm may differ by on one stance.
ITERATION_SLACK = 3


@pytest.mark.parametrize("friction,objective", [("pyramid", "margin"), ("pyramid", "quad"), ("cone", "quad")])
@pytest.mark.parametrize("level", [True, False])
def test_compiled_kernel_equals_numpy_loop(friction, objective, level):
    """The numba kernel and the lock-step numpy loop are two implementations of one
    algorithm: same statuses, the same answers to the tolerance, and iteration counts within
    a stated slack — never identical counts: the two paths round differently (LLVM may
    reassociate and fuse the kernel's sums, and how depends on the CPU), and near the stopping
    tolerance one rounding can cost a stance a step or two (seen: 20 against 18 on one CPU,
    equal on another)."""
    from forcealloc.conic import dispatch as _fast

    st_ = fa.examples.random_sequence(80, level=level, seed=11, mu=(0.2, 0.9))
    grp = B.group(st_)[0]
    prob = _fast.build(grp, friction, objective, {})["prob"]
    a = _ipm.solve_batch(prob, compiled=False, polish=False)
    b = _ipm.solve_batch(prob, compiled=True, polish=False)
    np.testing.assert_array_equal(a.status, b.status)
    diff = np.abs(np.asarray(a.iterations) - np.asarray(b.iterations))
    assert diff.max() <= ITERATION_SLACK, diff
    assert np.mean(diff == 0) >= 0.9, diff           # a different algorithm would differ often
    ok = a.status == _ipm.OPTIMAL
    np.testing.assert_allclose(a.u[ok], b.u[ok], atol=1e-8 * max(1.0, np.abs(a.u[ok]).max()))


def test_compiled_kernel_against_clarabel():
    prob = _random_cone_qps(3)
    res = _ipm.solve_batch(prob, compiled=True)
    names = {_ipm.OPTIMAL: "optimal", _ipm.INFEASIBLE: "infeasible"}
    for b in np.flatnonzero(res.status != _ipm.UNKNOWN):
        status, u, val = _clarabel(prob, b)
        assert names[res.status[b]] == status
        if status == "optimal":
            mine = 0.5 * res.u[b] @ prob.P[b] @ res.u[b] + prob.c[b] @ res.u[b]
            assert mine == pytest.approx(val, rel=1e-6, abs=1e-7)


def test_batch_lstsq_equals_numpy_lstsq_also_when_rank_deficient():
    from forcealloc.formulations import _level

    rng = np.random.default_rng(2)
    A = rng.normal(size=(60, 4, 4))
    A[20:40, 3] = 2.0 * A[20:40, 1]                 # rank 3: proportional rows (F_y = 0 case)
    b = rng.normal(size=(60, 4))
    b[30:40] = (A[30:40] @ rng.normal(size=(10, 4, 1)))[..., 0]   # ... some of them consistent
    x, res = _level.batch_lstsq(A, b, clearly_inconsistent=np.full(60, 1e-8))
    for i in range(60):
        ref = np.linalg.lstsq(A[i], b[i], rcond=None)[0]
        r_ref = np.abs(A[i] @ ref - b[i]).max()
        assert res[i] == pytest.approx(r_ref, abs=1e-10)
        if r_ref <= 1e-8:                          # exact solutions: the same (min-norm) x
            np.testing.assert_allclose(x[i], ref, atol=1e-10)


def _random_crawl(seed: int) -> fa.GaitCycle:
    """A random crawl of Chen's quadruped: random body load, μ, leg order, stride and samples."""
    rng = np.random.default_rng(seed)
    load = fa.Wrench(force=(rng.uniform(-15, 15), rng.uniform(-15, 15), -rng.uniform(180, 320)),
                     moment=rng.uniform(-3, 3, 3))
    return fa.gaits.crawl(fa.robots.chen_quadruped(), mu=float(rng.uniform(0.03, 0.4)), load=load,
                          sequence=[int(i) for i in rng.permutation(4)],
                          stride=float(rng.uniform(0.1, 0.25)), samples=int(rng.integers(20, 41)),
                          blend="delta" if seed % 2 else None)


@pytest.mark.parametrize("method", FAST)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_gait_cycles_agree(method, seed):
    """Random crawls (with and without Chen's δ blend, low μ so that some samples are
    infeasible): every method with a fast path agrees with its declarative path."""
    c = _random_crawl(seed)
    ref = _reference(c, method)
    fast = fa.solve_cycle(c, method, backend="fast")
    _agree(ref, fast, method)
    if fa.registry.get_method(method).friction.constrains:   # the case the test is about
        assert (ref.status == "infeasible").any() and (ref.status == "optimal").any()


@pytest.mark.parametrize("method", ["pseudo_inverse", "jung_baek_target", "analytical_equal_ratio",
                                    "chen_reduced_qp"])
def test_closed_forms_on_random_level_sequences_agree(method):
    st_ = fa.examples.random_sequence(50, level=True, seed=5) + fa.examples.random_sequence(
        30, feet=3, level=True, seed=6)
    _agree(fa.solve_cycle(st_, method, continuity="none", backend="cvxpy"),
           fa.solve_cycle(st_, method, continuity="none", backend="fast"), method)


@pytest.mark.parametrize("method", FAST)
def test_the_fast_path_does_the_work_on_the_papers_cycles(method):
    """Falling back is always correct, so agreement alone cannot show the fast path works:
    on the papers' cycles it must certify (almost) every sample itself."""
    cycles = [fa.examples.chen_crawl("II", samples=60), fa.examples.chen_crawl("fig5", samples=60),
              fa.examples.jung_baek_wave(samples=60), fa.examples.random_sequence(60, level=True)]
    for c in cycles:
        cs = fa.solve_cycle(c, method, backend="fast")
        applicable = method != "chen_reduced_qp" or len(cs.legs) == 4 and isinstance(c, fa.GaitCycle)
        if applicable:
            assert len(cs.extras["fallback"]) <= 0.05 * len(cs), (method, getattr(c, "name", "list"))


@pytest.mark.parametrize("shape", [(3, 4), (3, 8), (4, 3), (4, 6)])
def test_batch_pinv_equals_numpy_pinv(shape):
    from forcealloc.formulations import _level

    rng = np.random.default_rng(7)
    A = rng.normal(size=(30,) + shape)
    A[:5, 1] = A[:5, 0] * 3.0                       # rank-deficient rows (collinear feet)
    np.testing.assert_allclose(_level.batch_pinv(A), np.linalg.pinv(A), atol=1e-10)


@pytest.mark.parametrize("friction", ["cone", "pyramid"])
def test_verify_is_the_check_of_solve(friction):
    """batch.verify (vectorised) against forcealloc.solution.violations (per stance) on
    optimal forces nudged across the tolerance in random directions."""
    from forcealloc.solution import FEASIBILITY_RTOL, violations

    st_ = [random_stance(k, n=4, level=False, torque=True, bounds=True) for k in range(40)]
    method = "socp_cone" if friction == "cone" else "qp_pyramid"
    cs = fa.solve_cycle(st_, method, continuity="none", backend="cvxpy")
    rng = np.random.default_rng(0)
    enforces = ("friction", "normal_min", "normal_max", "torque")
    for grp in B.group(st_):
        F = np.stack([cs.solutions[k].forces[list(grp.free_index[r])] for r, k in enumerate(grp.index)])
        for scale in (0.0, 1e-7, 1e-5):
            Fp = F + scale * grp.sigma[:, None, None] * rng.normal(size=F.shape)
            got = B.verify(grp, Fp, friction, enforces)
            for r, k in enumerate(grp.index):
                s = st_[k]
                full = s.fixed_forces()
                full[list(grp.free_index[r])] = Fp[r]
                v = violations(s, full, friction=friction, contacts=s.free)
                tol = FEASIBILITY_RTOL * s.scale()
                want = np.all(np.isfinite(Fp[r])) and all(v[key] <= tol for key in ("equilibrium",) + enforces)
                assert got[r] == want


def test_verify_checks_both_sides_of_the_torque_limits():
    """A torque beyond −τ_max is as much a violation as one beyond +τ_max."""
    from forcealloc.solution import FEASIBILITY_RTOL

    for sign in (1.0, -1.0):
        cs = [fa.Contact(p, mu=0.8, torque_map=sign * np.eye(3), tau_max=60.0)
              for p in [(-0.3, 0.2, -0.25), (0.3, 0.2, -0.25), (-0.3, -0.2, -0.25), (0.3, -0.2, -0.25)]]
        G = np.array([[0, 0, 60.0], [0, 0, 40.0], [0, 0, 40.0], [0, 0, 60.0]])
        s0 = fa.Stance(contacts=cs)
        W = -s0.grasp_matrix() @ G.reshape(-1)
        s = s0.replace(load=fa.Wrench(force=W[:3], moment=W[3:]))
        grp = B.group([s])[0]
        tol = FEASIBILITY_RTOL * s.scale()
        for over, ok in ((0.3 * tol, True), (3 * tol, False)):
            F = G.copy()
            F[0, 2] += over
            F[1, 2] -= over                                    # keep equilibrium up to a moment
            s2 = s0.replace(load=fa.Wrench(*np.split(-s0.grasp_matrix() @ F.reshape(-1), 2)))
            g2 = B.group([s2])[0]
            assert bool(B.verify(g2, F[None], "cone", ("torque",))[0]) is ok, (sign, over)


@pytest.mark.parametrize("method", CONVEX)
def test_lower_torque_limits_binding_are_solved_by_the_fast_path(method):
    """Torque maps T = −I: the limit |τ| ≤ τ_max binds from below (τ = −f ≥ −τ_max caps f_z).
    The fast path must solve these itself (no fallback) and agree with the declarative one."""
    rng = np.random.default_rng(3)
    stances = []
    for k in range(24):
        cs = [fa.Contact(np.array(p) + rng.uniform(-0.02, 0.02, 3), mu=0.7,
                         torque_map=-np.eye(3), tau_max=float(rng.uniform(55, 70)))
              for p in [(-0.3, 0.2, -0.25), (0.3, 0.2, -0.25), (-0.3, -0.2, -0.25), (0.3, -0.2, -0.25)]]
        load = fa.Wrench(force=(rng.uniform(-10, 10), rng.uniform(-10, 10), -230.0),
                         moment=(rng.uniform(-8, 8), rng.uniform(-8, 8), 0.0))
        stances.append(fa.Stance(contacts=cs, load=load))
    ref = fa.solve_cycle(stances, method, continuity="none", backend="cvxpy")
    fast = fa.solve_cycle(stances, method, continuity="none", backend="fast")
    _agree(ref, fast, method)
    assert not fast.extras["fallback"]
    # the limits do bind: some normal force sits at its foot's τ_max
    fz = np.nan_to_num(ref.forces[..., 2])
    caps = np.array([[c.tau_max[2] for c in s.contacts] for s in stances])
    assert np.any(np.isclose(fz, caps, rtol=1e-6))


@pytest.mark.parametrize("cycle", ["fig5", "random4"])
@pytest.mark.parametrize("closed_form", [None, False])
def test_chen_reduced_qp_with_four_free_feet_fast_equals_declarative(cycle, closed_form):
    """dim x = 3 (four free feet) and closed_form=False: the batched reduced QPs (dense IPM +
    polish) give the declarative statuses and forces, and do the work themselves."""
    c = (fa.examples.chen_crawl("fig5", samples=60) if cycle == "fig5"
         else fa.examples.random_sequence(50, seed=5, level=True, mu=(0.2, 0.8)))
    opts = {} if closed_form is None else {"closed_form": closed_form}
    # no δ blend: the four-leg phases then have four free feet
    ref = fa.solve_cycle(c, "chen_reduced_qp", backend="cvxpy", continuity="none", **opts)
    fast = fa.solve_cycle(c, "chen_reduced_qp", backend="fast", continuity="none", **opts)
    _agree(ref, fast, "chen_reduced_qp")
    assert len(fast.extras["fallback"]) <= 0.05 * len(fast)
    four = [k for k, s in enumerate(fast.solutions) if s.stance is not None and len(s.stance.free) == 4]
    assert four and all(fast.solutions[k].extras["backend"] == "fast" for k in four
                        if k not in fast.extras["fallback"])


@pytest.mark.parametrize("seed", range(6))
def test_with_mu_keeps_a_packing_equal_to_a_fresh_one(seed):
    """Stance.with_mu hands the packed arrays on with only μ replaced (walkable-μ searches
    pack each stance once): equal to packing the new stance from scratch."""
    import dataclasses

    s = random_stance(seed, fixed=bool(seed % 2), torque=True, bounds=True)
    s._batch_data                                       # packed once
    mus = np.linspace(0.2, 0.9, s.n)
    t = s.with_mu(mus)
    fresh = fa.Stance(**{f.name: getattr(t, f.name) for f in dataclasses.fields(fa.Stance)})
    (k1, i1, (f1, x1, K1)), (k2, i2, (f2, x2, K2)) = t._batch_data, fresh._batch_data
    assert (k1, i1, K1) == (k2, i2, K2)
    np.testing.assert_array_equal(f1, f2)
    assert [(c, tuple(v)) for c, v in x1] == [(c, tuple(v)) for c, v in x2]


def test_mu_free_memo_is_shared_by_with_mu_and_not_by_replace():
    s = random_stance(3)
    calls = []
    s.memo("k", lambda: calls.append(1) or 42)
    assert s.with_mu(0.3).memo("k", lambda: calls.append(1) or 0) == 42 and len(calls) == 1
    moved = s.replace(load=fa.Wrench(force=(0, 0, -100)))
    assert moved.memo("k", lambda: calls.append(1) or 7) == 7 and len(calls) == 2
    assert s.with_mu(0.3).scale() == s.scale() and moved.scale() != s.scale()
    # a memo first filled on one μ variant (a walkable-μ bisection step) serves the next one
    t = random_stance(4)
    t.with_mu(0.5).memo("k", lambda: calls.append(1) or 5)
    assert t.with_mu(0.7).memo("k", lambda: calls.append(1) or 0) == 5 and len(calls) == 3


def test_stalled_lp_stances_are_tried_again_before_the_dense_path(monkeypatch):
    """An LP lane that stalls at the default regularisation is solved again with the next
    ones (REG_MARGIN_RETRY) before it may go to the dense and declarative paths: here the
    first attempt is made to leave stances 0 and 7 UNKNOWN; they must come back optimal from
    the retry, with the margin of an untouched solve and all attempts' iterations counted."""
    from forcealloc.conic import contact_ipm as cipm
    from forcealloc.conic import dispatch as _fast

    batch = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(40, feet=7, seed=4))
    clean = _fast.solve_batch(batch, "pyramid", "margin", {})
    real, calls = cipm.solve, []

    def stalls_first(prob, **kw):
        res = real(prob, **kw)
        calls.append((prob.B, kw["reg"]))
        if len(calls) == 1:
            res.status[[0, 7]] = cipm.UNKNOWN
        return res

    monkeypatch.setattr(cipm, "solve", stalls_first)
    out = _fast.solve_batch(batch, "pyramid", "margin", {})
    assert calls == [(40, _fast.REG_MARGIN), (2, _fast.REG_MARGIN_RETRY[0])]
    assert list(out.status) == list(clean.status) and not out.extras["dense_path"].any()
    np.testing.assert_allclose(out.objective, clean.objective, rtol=1e-9)
    assert np.all(out.extras["iterations"][[0, 7]] > clean.extras["iterations"][[0, 7]])


def test_lps_of_many_feet_need_no_dense_path():
    """32-foot random LPs: the stances that stall at the first regularisation (4 of these
    1000 did before the retry, and went to the declarative path at ≈ 1000× a lane's cost)
    are solved by the retry; each margin equals HiGHS's."""
    from forcealloc.conic import dispatch as _fast

    arrays = fa.examples.random_arrays(1000, feet=32, seed=0)
    batch = fa.StanceBatch.from_arrays(**arrays)
    out = _fast.solve_batch(batch, "pyramid", "margin", {})
    assert not out.extras["dense_path"].any() and np.all(out.status == "optimal")
    first = _fast._cipm.solve(_fast.build_contact(batch, "pyramid", "margin", {}),
                              tol=_fast.TOL_MARGIN, reg=_fast.REG_MARGIN, max_iter=_fast.MAX_ITER)
    retried = np.flatnonzero(first.status == _fast._cipm.UNKNOWN)
    for k in list(retried) + [1, 2]:
        ref = fa.solve(batch.take([k]).stances[0], "lp_pyramid")
        assert ref.status == "optimal"
        assert abs(out.objective[k] - ref.objective) <= 1e-7 * max(1.0, abs(ref.objective))


@pytest.mark.parametrize("feet", [4, 6])
def test_the_dense_margin_lp_gives_the_margin_the_reference_lp_gives(feet):
    """The dense IPM path of the margin LP (the fallback of the contact IPM, and the path of a
    coupled Q) against the CVXPY statement: the friction margin s itself, not only the forces
    (a margin entering the rows at another weight leaves the optimal vertex where it is)."""
    from forcealloc.conic import dispatch

    stances = fa.examples.random_sequence(12, feet=feet, seed=23)
    batch = B.group(stances)[0]
    assert batch.B == len(stances)                       # one structure: rows are the stances
    res = dispatch._solve_reduced(batch, "pyramid", "margin", {})
    ref = [fa.solve(s, "lp_pyramid") for s in stances]
    ok = [k for k, r in enumerate(ref) if r.ok and res.status[k] == "optimal"]
    assert len(ok) >= 8
    for k in ok:
        assert res.objective[k] == pytest.approx(ref[k].objective, rel=1e-6, abs=1e-9 * stances[k].scale())


@pytest.mark.parametrize("alpha", [0.0, 0.2, 0.9])
def test_the_target_vector_fast_path_agrees_at_every_alpha(alpha):
    """Eq. (6)'s mix p = α F_act + (1 − α) A⁺w on the batch path against the per-stance one,
    away from α = 1/2 (where swapping the two terms changes nothing)."""
    c = fa.examples.jung_baek_wave(samples=24)
    _agree(_reference(c, "jung_baek_target", alpha=alpha),
           fa.solve_cycle(c, "jung_baek_target", alpha=alpha), "jung_baek_target")
