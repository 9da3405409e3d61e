"""Numbers a user can trust: determinism, truthful infeasibility, typed errors for junk
arguments, pickling, fast path = reference on failing samples, a comparison table whose
columns cannot contradict each other.

Independent truths: the same call in another order or thread, HiGHS's simplex on the
polygonal friction model (tests/reference.py), the declarative path, field-by-field
comparison after a pickle round trip.
"""

from __future__ import annotations

import math
import pickle
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import forcealloc as fa
from forcealloc.solution import violations
import reference as R
from conftest import adversarial_stances, four_feet, random_stance

METHODS = ["pseudo_inverse", "jung_baek_target", "jung_baek_opt", "lp_pyramid", "compact_dual_lp",
           "qp_pyramid", "socp_cone", "chen_reduced_qp", "analytical_equal_ratio"]


def _stances_for(method):
    """Level stances (every method applies), a third of them at low μ (infeasible ones too)."""
    out = []
    for k in range(18):
        s = random_stance(100 + k, n=4 + k % 3, level=True, fixed=k % 4 == 0)
        if k % 3 == 0:
            s = s.with_mu(0.08)
        if fa.get_method(method).name.startswith("jung_baek") or method == "pseudo_inverse":
            s = s.replace(previous=None)
        out.append(s)
    return out


def _key(sol):
    return sol.status, np.nan_to_num(sol.forces, nan=-1.0)


def _run(method, stances):
    return [_key(fa.solve(s, method=method, diagnose=False)) for s in stances]


def _same(a, b):
    assert [x[0] for x in a] == [x[0] for x in b]
    for (_, fa_), (_, fb) in zip(a, b):
        np.testing.assert_allclose(fa_, fb, rtol=1e-9, atol=1e-9 * max(1.0, float(np.max(np.abs(fa_)))))


# --- determinism -------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_identical_calls_give_identical_answers_whatever_was_solved_before(method):
    stances = _stances_for(method)
    first = _run(method, stances)
    for other in METHODS:                     # other problems through the same caches
        _run(other, _stances_for(other)[:4])
    _same(first, _run(method, stances))
    _same(first, _run(method, stances[::-1])[::-1])


@pytest.mark.parametrize("method", METHODS)
def test_eight_threads_give_the_same_answers(method):
    stances = _stances_for(method)
    ref = _run(method, stances)
    with ThreadPoolExecutor(8) as ex:
        results = list(ex.map(lambda _: _run(method, stances), range(8)))
    for r in results:
        _same(ref, r)


# --- truthful infeasibility ------------------------------------------------------------------------
@pytest.mark.parametrize("method,cone", [("socp_cone", "exact"), ("qp_pyramid", "pyramid"),
                                         ("lp_pyramid", "pyramid"), ("compact_dual_lp", "pyramid")])
@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(s=adversarial_stances())
def test_infeasible_means_no_distribution_exists(method, cone, s):
    """'infeasible' only when an independent solver finds nothing either (the polygon inside
    the cone, or the pyramid itself, at the stance's μ); 'optimal' forces pass the check."""
    sol = fa.solve(s, method=method, diagnose=False)
    if sol.status == "infeasible":
        inner = R.polygon_feasible(s, 1.0, cone=cone, sides=128, inner=True)
        assert inner is not True, "reported infeasible, but HiGHS finds a distribution"
    elif sol.status == "optimal":
        # the free contacts' forces: a fixed contact's force is imposed (it may itself lie
        # outside the friction model — an adversarial stance draws such), not the method's
        v = violations(s, sol.forces, friction="cone" if cone == "exact" else "pyramid",
                       contacts=s.free)
        assert all(v[k] <= 1e-6 * s.scale() for k in ("equilibrium", "friction", "normal_min",
                                                        "normal_max", "torque"))


def test_jung_baek_opt_at_huge_mu_solves_what_it_solves_at_ordinary_mu():
    w = fa.examples.jung_baek_wave(samples=24)
    for s in w.stances[::4]:
        a = fa.solve(s.with_mu(0.9), "jung_baek_opt")
        b = fa.solve(s.with_mu(1e6), "jung_baek_opt")
        if a.status == "optimal":
            assert b.status == "optimal", b.message


@pytest.mark.parametrize("spread", [1e-7, 1e-5, 2e-4])
@pytest.mark.parametrize("method,cone", [("socp_cone", "exact"), ("qp_pyramid", "pyramid")])
def test_nearly_collinear_feet_just_above_the_required_friction(spread, method, cone):
    rng = np.random.default_rng(int(spread * 1e7) + len(method))
    P = np.column_stack([np.linspace(-0.3, 0.3, 4), spread * rng.uniform(-1, 1, 4),
                         -0.25 + rng.uniform(-0.02, 0.02, 4)])
    s = fa.Stance(contacts=[fa.Contact(p, mu=0.5) for p in P],
                  load=fa.Wrench(force=(12.0, -8.0, -200.0), moment=(0.0, 2.0, -1.0)))
    r = fa.required_friction(s, cone=cone)
    assert r.status == "optimal"
    sol = fa.solve(s.with_mu(s.mu * r.scale * 1.02), method)
    assert sol.status in ("optimal", "inaccurate") and sol.status != "infeasible", sol.message
    below = fa.solve(s.with_mu(s.mu * r.scale * 0.9), method, diagnose=False)
    assert below.status in ("infeasible", "inaccurate")


def test_an_unconfirmed_solver_verdict_is_not_reported_as_infeasible(monkeypatch):
    """When the solver says infeasible but a distribution exists, the answer is 'inaccurate'
    with the distribution found, not 'infeasible'."""
    from forcealloc import declarative as _cvxpy

    s = fa.Stance(contacts=four_feet(mu=0.8), load=fa.Wrench(force=(10, 0, -200)))
    real = _cvxpy.solve_parametric

    def liar(stance, shape, *a, **k):
        status, forces, extras = real(stance, shape, *a, **k)
        return "infeasible", None, extras

    monkeypatch.setattr(_cvxpy, "solve_parametric", liar)
    sol = fa.solve(s, "socp_cone")
    assert sol.status == "inaccurate" and "reported infeasible" in sol.message
    assert s.residual(sol.extras["feasible_forces"]) < 1e-6 * s.scale()


# --- typed errors for junk arguments -----------------------------------------------------------------
_S = fa.Stance(contacts=four_feet(mu=0.5), load=fa.Wrench(force=(10, 0, -200)))
_CYCLE = [_S, _S.replace(load=fa.Wrench(force=(0, 10, -200)))]
JUNK = [5, -1, 1.5, float("nan"), float("inf"), "x", "", [], [1, 2], {}, {"a": 1}, object(), True,
        np.array([1.0, 2.0])]
CALLS = {
    "solve": (lambda **kw: fa.solve(_S, **kw), ["method", "solver", "strict", "diagnose"]),
    "solve:socp_cone": (lambda **kw: fa.solve(_S, "socp_cone", **kw), ["Q", "p", "w_c", "solver_options"]),
    "solve:jung_baek_opt": (lambda **kw: fa.solve(_S, "jung_baek_opt", **kw),
                            ["alpha", "normalize", "epsilon"]),
    "solve:chen_reduced_qp": (lambda **kw: fa.solve(_S, "chen_reduced_qp", **kw), ["axis", "closed_form"]),
    "solve_cycle": (lambda **kw: fa.solve_cycle(_CYCLE, **kw),
                    ["method", "solver", "continuity", "backend", "diagnose", "stop_on_failure", "Q"]),
    "required_friction": (lambda **kw: fa.required_friction(_S, **kw), ["cone", "rtol", "max_iter"]),
    "walkable_mu": (lambda **kw: fa.walkable_mu(_CYCLE, **{"method": "socp_cone", "rtol": 0.1, **kw}),
                    ["method", "solver", "rtol", "solution"]),
    "compare": (lambda **kw: fa.compare(_CYCLE, **{"methods": ["pseudo_inverse"], "walkable": False,
                                                   "repeats": 1, **kw}),
                ["methods", "solver", "method_options", "walkable", "rtol", "repeats",
                 "return_solutions"]),
    "sweep": (lambda **kw: fa.sweep(**{"fn": _square, "grid": {"a": [1]}, "progress": False, **kw}),
              ["fn", "grid", "client", "progress", "chunk", "retries", "out", "resume"]),
}


def _square(a):
    return {"b": a * a}


@pytest.mark.parametrize("call,keyword", [(c, k) for c, (_, ks) in CALLS.items() for k in ks])
def test_junk_arguments_raise_a_typed_error_naming_the_argument(call, keyword, tmp_path,
                                                                monkeypatch):
    monkeypatch.chdir(tmp_path)                   # sweep(out="x") writes here, not in the repo
    fn = CALLS[call][0]
    for value in JUNK:
        try:
            result = fn(**{keyword: value})
        except fa.ForceAllocError as exc:
            text = str(exc)
            assert keyword in text or (keyword == "method" and "method" in text.lower()), (value, text)
            continue
        # accepted: then it was a valid value, and the answer says what happened
        if isinstance(result, fa.Solution):
            assert result.status != "error", (keyword, value, result.message)
        if isinstance(result, fa.CycleSolution):
            assert "error" not in set(result.status), (keyword, value)


def test_required_friction_rejects_bad_tolerances():
    for bad in (float("nan"), float("inf"), -1.0, 0.0, 0.9, "x", True, None):
        with pytest.raises(fa.ProblemError, match="rtol"):
            fa.required_friction(_S, rtol=bad)
    for bad in (0, -3, 2.5, "x", True, None):
        with pytest.raises(fa.ProblemError, match="max_iter"):
            fa.required_friction(_S, max_iter=bad)


def test_required_friction_says_when_the_bracket_did_not_close():
    s = _S.replace(load=fa.Wrench(force=(30, 20, -200), moment=(1, -2, 0.5)))
    full = fa.required_friction(s)
    short = fa.required_friction(s, max_iter=17)
    assert full.status == "optimal"
    assert short.status == "inaccurate" and "bracket" in short.message and "max_iter" in short.message
    lo, hi = short.bracket
    assert lo <= full.mu * (1 + 1e-6) and hi >= full.mu * (1 - 1e-6) and short.mu == hi


def test_required_friction_of_a_foot_that_could_only_slide_without_load():
    """A torsion only two unloadable feet can carry (fz_max = 0): feasible only in the limit
    of infinite friction, so no finite μ — infeasible, mu = inf, and it says why."""
    cs = [fa.Contact((0.0, 0.0, -0.25), mu=0.5), fa.Contact((0.3, 0.0, -0.25), mu=0.5, fz_max=0.0),
          fa.Contact((-0.3, 0.0, -0.25), mu=0.5, fz_max=0.0)]
    s = fa.Stance(contacts=cs, load=fa.Wrench(force=(0, 0, -100), moment=(0, 0, 5)))
    r = fa.required_friction(s)
    assert r.status == "infeasible" and r.mu == math.inf and "limit" in r.message


def test_required_friction_blames_the_torque_limits_when_they_bind():
    cs = four_feet(mu=0.5, torque_map=np.eye(3), tau_max=20.0)
    s = fa.Stance(contacts=cs, load=fa.Wrench(force=(0, 0, -200)))      # 50 N per foot > 20
    r = fa.required_friction(s)
    assert r.status == "infeasible" and "torque" in r.message


def test_required_friction_at_extreme_mu():
    s = _S.replace(load=fa.Wrench(force=(30, 20, -200)))
    ref = fa.required_friction(s).mu
    for mu in (1e-6, 1e300):
        r = fa.required_friction(s.with_mu(mu))
        assert r.status == "optimal" and r.mu == pytest.approx(ref, rel=1e-5)
        assert fa.solve(s.with_mu(mu), "socp_cone").status in ("optimal", "infeasible")


# --- pickling ----------------------------------------------------------------------------------------
def _assert_same(a, b, path="obj", seen=None):
    """Field-by-field equality (NaN-aware arrays) of two objects."""
    seen = set() if seen is None else seen
    if id(a) in seen:
        return
    seen.add(id(a))
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.shape == b.shape, path
        if a.dtype.kind in "fc":
            assert np.array_equal(a, b, equal_nan=True), path
        else:
            assert np.array_equal(a, b), path
        return
    if isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), path
        return
    if isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{i}]", seen)
        return
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}[{k!r}]", seen)
        return
    if hasattr(a, "__dataclass_fields__"):
        assert type(a) is type(b), path
        for name in a.__dataclass_fields__:
            if name in ("stance_at", "_items", "_arrays"):   # lazy vs made: same content
                continue
            _assert_same(getattr(a, name), getattr(b, name), f"{path}.{name}", seen)
        return
    if callable(a) or hasattr(a, "__dict__"):
        assert type(a) is type(b), path
        return
    assert a == b, (path, a, b)


@pytest.mark.parametrize("make", [lambda: fa.examples.chen_crawl("II", samples=20),
                                  lambda: fa.examples.jung_baek_wave(samples=12),
                                  lambda: fa.examples.urdf_crawl("go1", samples=10)],
                         ids=["chen", "jung_baek", "go1"])
def test_gait_cycles_pickle_and_round_trip_equal(make):
    c = make()
    c2 = pickle.loads(pickle.dumps(c))
    _assert_same(c, c2)
    assert not c2.stances[0].positions.flags.writeable            # still immutable
    if c.stance_at is not None:                                   # the δ blend needs it
        _assert_same(c.stance_at(0.3 * c.period), c2.stance_at(0.3 * c.period))
        np.testing.assert_array_equal(c.with_mu(0.3).stance_at(0.1).mu,
                                      c2.with_mu(0.3).stance_at(0.1).mu)


@pytest.mark.parametrize("backend", ["fast", "cvxpy"])
def test_cycle_solutions_pickle_and_round_trip_equal(backend):
    c = fa.examples.chen_crawl("fig5", samples=40)
    cs = fa.solve_cycle(c, "socp_cone", backend=backend)
    cs2 = pickle.loads(pickle.dumps(cs))
    _assert_same(cs, cs2)
    for s1, s2 in zip(cs.solutions, cs2.solutions):
        _assert_same(s1, s2)


def test_solution_and_friction_requirement_pickle():
    for obj in (fa.solve(_S), fa.solve(_S.with_mu(0.01), "socp_cone"), fa.required_friction(_S)):
        obj2 = pickle.loads(pickle.dumps(obj))
        _assert_same(obj, obj2)
        assert not obj2.forces.flags.writeable


# --- the fast path agrees with the reference on failing samples ------------------------------------------
@pytest.mark.parametrize("method", ["socp_cone", "qp_pyramid", "lp_pyramid", "chen_reduced_qp",
                                    "analytical_equal_ratio"])
@pytest.mark.parametrize("cycle", ["fig5", "low_mu_crawl"])
def test_fast_path_failing_samples_match_the_reference(method, cycle):
    c = (fa.examples.chen_crawl("fig5", samples=60) if cycle == "fig5"
         else fa.examples.chen_crawl("II", samples=60, mu=0.044))
    fast = fa.solve_cycle(c, method, backend="auto")
    ref = fa.solve_cycle(c, method, backend="cvxpy")
    assert list(fast.status) == list(ref.status)
    if method != "analytical_equal_ratio":                  # (it ignores f_z >= 0: solves all)
        assert not (fast.status == "optimal").all()           # the point: failing samples exist
    np.testing.assert_array_equal(np.isnan(fast.forces), np.isnan(ref.forces))
    bad = fast.status != "optimal"
    assert np.all(np.isnan(fast.forces[bad]))
    # arrays and solution objects agree, sample by sample
    for k, sol in enumerate(fast.solutions):
        assert sol.status == fast.status[k]
        legs = np.flatnonzero(fast.support[k])
        np.testing.assert_array_equal(sol.forces, fast.forces[k, legs])


# --- a comparison table that cannot contradict itself ---------------------------------------------
def test_compare_leaves_out_methods_that_do_not_apply_with_the_reason():
    c = fa.examples.urdf_trot("go1", samples=12)                   # two-foot samples
    df = fa.compare(c, methods=["socp_cone", "pseudo_inverse"], walkable=False, repeats=1)
    assert list(df["method"]) == ["socp_cone"]
    assert "pseudo_inverse" in df.attrs["skipped"] and "contacts" in df.attrs["skipped"]["pseudo_inverse"]


def test_compare_timing_protocol_and_columns():
    c = fa.examples.chen_crawl("II", samples=20)
    df = fa.compare(c, methods=["pseudo_inverse", "socp_cone", "lp_pyramid"], walkable=False, repeats=3)
    assert set(df["backend"]) <= {"fast", "cvxpy"}
    for _, row in df.iterrows():
        assert 0 < row.time_median <= row.time_p95 <= row.time_max
        assert 0 < row.wall_median <= row.wall_p95 <= row.wall_max
    assert list(df.columns[:6]) == ["method", "kind", "friction_model", "equilibrium", "backend",
                                    "fallback"]
    assert df.attrs["units"]["min_normal"] == "N"
    assert set(fa.metrics.describe()["name"]) <= set(df.columns)


@pytest.mark.parametrize("cycle", ["chen_II", "solo12", "chen_fig5"])
def test_required_and_walkable_mu_never_contradict(cycle):
    c = {"chen_II": lambda: fa.examples.chen_crawl("II", samples=20),
         "solo12": lambda: fa.examples.urdf_crawl("solo12", samples=16),
         "chen_fig5": lambda: fa.examples.chen_crawl("fig5", samples=20)}[cycle]()
    df = fa.compare(c, rtol=1e-2, repeats=1)
    mu0 = max(float(np.max(s.mu)) for s in c.stances)
    for _, r in df.iterrows():
        spec = fa.get_method(r.method)
        takes_mu = "friction" in spec.enforces and spec.friction != "none"
        if r.solved == 0:
            assert math.isnan(r.required_mu) and math.isnan(r.min_normal)   # NaN: not computed
        assert r.equilibrium == spec.equilibrium
        if spec.equilibrium == "soft":       # optimal at every μ: walkable μ is not defined
            assert math.isnan(r.walkable_mu) and "soft equilibrium" in r.notes
            # the outer pyramid's corners need up to √2 μ on the exact cone, no more
            assert r.solved < r.samples or r.required_mu <= math.sqrt(2) * mu0 * (1 + 1e-6)
            continue
        assert r.residual_max <= 1e-6 * 1e3 or r.solved == 0
        if not takes_mu:
            if r.solved == r.samples:
                assert r.walkable_mu == r.required_mu or (math.isinf(r.walkable_mu) and math.isinf(r.required_mu))
            else:
                assert r.walkable_mu == math.inf                 # inf: no μ makes it solve
        elif r.solved == r.samples:
            assert r.walkable_mu <= mu0 * (1 + 1e-9) and r.required_mu <= mu0 * (1 + 1e-6)
        if math.isfinite(r.walkable_mu) and takes_mu:
            assert r.walkable_mu >= fa.metrics.MU_FLOOR
        if r.required_mu == math.inf:
            assert r.min_normal <= 1e-6 * 1e3 or not takes_mu    # a loaded foot pulls


# --- the truthfulness check downgrades what violates a family by a few tolerances -----------------
def _given_forces_method(friction):
    """A plugin method that returns the forces it is given (option ``forces``): what the
    truthfulness check of fa.solve makes of them is then the only thing under test."""
    name = f"_test_given_forces_{friction}"

    def solve(stance, solver, options):
        return fa.registry.RawResult(np.asarray(options["forces"], float), "optimal", 0.0, "given")

    fa.register(fa.MethodSpec(name=name, kind="QP", backend="numpy", reference="tests",
                              friction=friction, solve=solve, options={"forces": "(n, 3)"},
                              confirm_infeasible=None))
    return name


def _stance_with(G, **contact_kw):
    """Four feet whose load is exactly balanced by G (so equilibrium holds by construction)."""
    cs = four_feet(mu=0.5, **contact_kw)
    s = fa.Stance(contacts=cs)
    W = -s.grasp_matrix() @ np.asarray(G, float).reshape(-1)
    return s.replace(load=fa.Wrench(force=W[:3], moment=W[3:]))


_G0 = np.array([[5.0, -3.0, 60.0], [-4.0, 2.0, 55.0], [2.0, 4.0, 70.0], [-3.0, -3.0, 65.0]])


@pytest.mark.parametrize("family", ["equilibrium", "cone", "pyramid", "normal_min", "normal_max",
                                    "torque"])
@pytest.mark.parametrize("factor,expect", [(3.0, "inaccurate"), (0.3, "optimal")])
def test_a_violation_of_a_few_tolerances_is_downgraded(family, factor, expect):
    friction = "pyramid" if family == "pyramid" else "cone"
    method = _given_forces_method(friction)
    try:
        kw = {}
        if family == "normal_min":
            kw = {"fz_min": 60.0}
        elif family == "normal_max":
            kw = {"fz_max": 60.0}
        elif family == "torque":
            kw = {"torque_map": np.eye(3), "tau_max": 60.0}
        G = _G0.copy()
        s = _stance_with(G, **kw)
        delta = factor * 1e-6 * s.scale()
        if family == "equilibrium":
            F = G.copy()
            F[0, 0] += delta                                 # the load stays G's
        else:
            if family == "cone":                              # foot 0 at the cone + δ
                G[0, :2] = G[0, :2] / np.linalg.norm(G[0, :2]) * (0.5 * G[0, 2] + delta)
            elif family == "pyramid":                         # |f_x| at μ/√2 f_n + δ
                G[0, 0] = 0.5 / math.sqrt(2) * G[0, 2] + delta
                G[0, 1] = 0.0
            elif family == "normal_min":                      # every foot at ≥ 60 but foot 0
                G[:, 2] = [60.0 - delta, 61.0, 70.0, 65.0]
            elif family == "normal_max":
                G[:, 2] = [60.0 + delta, 55.0, 50.0, 45.0]
            else:                                             # |τ_z| = |f_z| at 60 + δ
                G[:, 2] = [60.0 + delta, 55.0, 50.0, 45.0]
            s = _stance_with(G, **kw)
            F = G
        sol = fa.solve(s, method, forces=F)
        assert sol.status == expect, (family, factor, sol.message)
        if expect == "inaccurate":
            assert "violate" in sol.message
    finally:
        fa.unregister(method)


@pytest.mark.parametrize("method", ["smooth_cone", "min_torque", "socp_cone"])
def test_a_solver_that_stops_short_on_a_provably_infeasible_stance_reports_infeasible(method):
    """One verdict per stance: where the method's feasible set is provably empty, a solver
    stopping at its iteration limit ("inaccurate") is reported as the proved "infeasible" (the
    certificate named in the message, no forces); on a feasible stance the same stop stays
    "inaccurate".  Before, smooth_cone and min_torque said "inaccurate" on 5 of 120 stances
    Clarabel proves infeasible."""
    from forcealloc.registry import RawResult

    spec = fa.get_method(method)
    feet = lambda mu: four_feet(mu=mu, torque_map=np.eye(3))          # noqa: E731 (min_torque)
    s_bad = fa.Stance(contacts=feet(0.05), load=fa.Wrench(force=(60, 0, -200)))
    s_ok = fa.Stance(contacts=feet(0.8), load=fa.Wrench(force=(10, 0, -200)))
    assert fa.solve(s_bad, method).status == "infeasible"
    assert fa.solve(s_ok, method).status == "optimal"

    def stops_short(stance, solver, options):
        return RawResult(np.full((stance.n, 3), 1.0), "inaccurate", float("nan"), "STUB",
                         message="STUB hit its iteration limit")

    import dataclasses

    stub = dataclasses.replace(spec, name=f"{method}_stopping_short", solve=stops_short, batch=None,
                               batch_chain=None)
    fa.register(stub)
    try:
        bad = fa.solve(s_bad, stub.name)
        ok = fa.solve(s_ok, stub.name)
    finally:
        fa.unregister(stub.name)
    assert bad.status == "infeasible" and "stopped short" in bad.message
    assert bad.extras["certified"] and np.isnan(bad.forces).all()
    assert ok.status == "inaccurate"
