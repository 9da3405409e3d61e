"""Hostile input: every numeric argument of ``Contact``, ``Wrench``, ``Stance``,
``StanceBatch.from_arrays``, ``solve``, ``solve_cycle``, ``sensitivity`` and ``codegen``
given complex, boolean and text values (each in the argument's own shape) is refused with a
typed error naming the argument; overflowing and subnormal values are refused the same way
or accepted and then solved to a truthful status (never ``error``, never an untyped
traceback).  A normal of any finite length stays a unit normal — above ≈ 1.3e154 its squared
length used to overflow and leave the zero vector, a constraint silently gone
(``from_arrays`` then solved ``lp_pyramid`` to optimal with a foot pulling the ground).

The truth for the accepted cases is the stance with the plain value: a unit normal of the
same direction, a status among those ``fa.solve`` reports, forces within the constraints.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import forcealloc as fa
from conftest import four_feet

_S = fa.Stance(contacts=four_feet(mu=0.5), load=fa.Wrench(force=(10, 0, -200)))
_TORQUED = _S.replace(contacts=tuple(c.replace(torque_map=np.eye(3)) for c in _S.contacts))


def _kinds(valid):
    """(kind, hostile value in the shape of ``valid``) for the refused kinds."""
    a = np.asarray(valid, dtype=float)
    if a.ndim == 0:
        return [("complex", complex(float(a), 1.0)), ("numpy complex", np.complex128(float(a))),
                ("boolean", True), ("numpy boolean", np.bool_(True)), ("text", str(float(a)))]
    return [("complex", a + 0j), ("boolean", np.ones(a.shape, dtype=bool)),
            ("text", a.astype(str)), ("list of text", [str(x) for x in a.ravel().tolist()])
            if a.ndim == 1 else ("nested text", a.astype(str).tolist())]


def _contact(**kw):
    base = dict(position=(0.2, 0.1, -0.3), mu=0.5, normal=(0.0, 0.0, 1.0), fz_min=0.0,
                fz_max=500.0, torque_map=np.eye(3), tau_max=np.full(3, 50.0))
    return fa.Contact(**{**base, **kw})


def _arrays(**kw):
    a = fa.examples.random_arrays(3, feet=4, seed=5)
    B, m = a["positions"].shape[:2]
    base = dict(a, normals=np.tile((0.0, 0.0, 1.0), (B, m, 1)), fz_min=np.zeros((B, m)),
                fz_max=np.full((B, m), 900.0), torque_map=np.tile(np.eye(3), (m, 1, 1)),
                tau_max=np.full((m, 3), 80.0), time=np.arange(B, dtype=float))
    return fa.StanceBatch.from_arrays(**{**base, **kw})


def _stance(**kw):
    n = _S.n
    base = dict(previous=np.zeros((n, 3)), time=0.5)
    return _S.replace(**{**base, **kw})


ARGUMENTS = {
    # call, argument → (valid value, function of the value)
    ("Contact", "position"): ((0.2, 0.1, -0.3), lambda v: _contact(position=v)),
    ("Contact", "mu"): (0.5, lambda v: _contact(mu=v)),
    ("Contact", "normal"): ((0.1, 0.0, 1.0), lambda v: _contact(normal=v)),
    ("Contact", "fz_min"): (1.0, lambda v: _contact(fz_min=v)),
    ("Contact", "fz_max"): (500.0, lambda v: _contact(fz_max=v)),
    ("Contact", "torque_map"): (np.eye(3), lambda v: _contact(torque_map=v)),
    ("Contact", "tau_max"): (np.full(3, 50.0), lambda v: _contact(tau_max=v)),
    ("Wrench", "force"): ((0.0, 0.0, -100.0), lambda v: fa.Wrench(force=v)),
    ("Wrench", "moment"): ((1.0, 0.0, 0.0), lambda v: fa.Wrench(moment=v)),
    ("Wrench.gravity", "mass"): (10.0, lambda v: fa.Wrench.gravity(v)),
    ("Wrench.gravity", "g"): (9.81, lambda v: fa.Wrench.gravity(10.0, g=v)),
    ("Stance", "previous"): (np.zeros((4, 3)), lambda v: _stance(previous=v)),
    ("Stance", "fixed"): ((0.0, 0.0, 40.0), lambda v: _stance(fixed={0: v})),
    ("Stance", "time"): (0.5, lambda v: _stance(time=v)),
    ("Stance.with_mu", "mu"): (0.7, lambda v: _S.with_mu(v)),
    ("from_arrays", "positions"): (fa.examples.random_arrays(3, feet=4, seed=5)["positions"],
                                   lambda v: _arrays(positions=v)),
    ("from_arrays", "mu"): (np.full((3, 4), 0.6), lambda v: _arrays(mu=v)),
    ("from_arrays", "load"): (fa.examples.random_arrays(3, feet=4, seed=5)["load"],
                              lambda v: _arrays(load=v)),
    ("from_arrays", "normals"): (np.tile((0.1, 0.0, 1.0), (3, 4, 1)), lambda v: _arrays(normals=v)),
    ("from_arrays", "fz_min"): (np.ones((3, 4)), lambda v: _arrays(fz_min=v)),
    ("from_arrays", "fz_max"): (np.full((3, 4), 900.0), lambda v: _arrays(fz_max=v)),
    ("from_arrays", "torque_map"): (np.tile(np.eye(3), (4, 1, 1)), lambda v: _arrays(torque_map=v)),
    ("from_arrays", "tau_max"): (np.full((4, 3), 80.0), lambda v: _arrays(tau_max=v)),
    ("from_arrays", "time"): (np.arange(3.0), lambda v: _arrays(time=v)),
    ("solve", "Q"): (np.ones(12), lambda v: fa.solve(_S, "socp_cone", Q=v)),
    ("solve", "p"): (np.zeros(12), lambda v: fa.solve(_S, "socp_cone", p=v)),
    ("solve", "w_c"): (0.0, lambda v: fa.solve(_S, "socp_cone", w_c=v)),
    ("solve", "S"): (np.ones(6), lambda v: fa.solve(_S, "balance_qp", S=v)),
    ("solve", "alpha"): (0.1, lambda v: fa.solve(_S, "balance_qp", alpha=v)),
    ("solve", "q"): (np.ones(3), lambda v: fa.solve(_TORQUED, "min_torque", q=v)),
    ("solve_cycle", "Q"): (1.0, lambda v: fa.solve_cycle([_S, _S], "qp_pyramid", Q=v)),
    ("sensitivity", "act_tol"): (1e-7, lambda v: fa.sensitivity(_S, "qp_pyramid", act_tol=v)),
    ("sensitivity", "strict_tol"): (1e-7, lambda v: fa.sensitivity(_S, "qp_pyramid", strict_tol=v)),
    ("codegen", "contacts"): (4, None),                 # an integer: tested separately below
    ("codegen", "alpha"): (0.1, "codegen"),
    ("codegen", "S"): (np.ones(6), "codegen"),
}


def _call(key, value, tmp_path):
    valid, fn = ARGUMENTS[key]
    if fn == "codegen":
        return fa.codegen("balance_qp", contacts=3, directory=tmp_path, **{key[1]: value})
    return fn(value)


def _named(exc, name):
    text = str(exc)
    return name in text or name.replace("_", " ") in text


@pytest.mark.parametrize("key", [k for k, (_, fn) in ARGUMENTS.items() if fn is not None],
                         ids=lambda k: f"{k[0]}-{k[1]}")
def test_complex_boolean_and_text_values_are_refused_naming_the_argument(key, tmp_path):
    valid, _ = ARGUMENTS[key]
    _call(key, valid, tmp_path)                         # the plain value is accepted
    for kind, value in _kinds(valid):
        with warnings.catch_warnings():
            warnings.simplefilter("error")              # no ComplexWarning either
            with pytest.raises(fa.ForceAllocError) as info:
                _call(key, value, tmp_path)
        assert _named(info.value, key[1]), (kind, str(info.value))


def _truthful(result):
    """What an accepted value led to is one of the statuses fa.solve reports, never 'error'."""
    if isinstance(result, fa.Solution):
        assert result.status in ("optimal", "infeasible", "inaccurate", "unbounded"), result.message
        if result.ok:
            spec = fa.get_method(result.method)
            v = result.violations(friction=spec.friction)
            families = [k for k in ("friction", "normal_min", "normal_max") if k in spec.enforces]
            if spec.equilibrium != "soft":
                families.append("equilibrium")
            scale = result.stance.scale()
            assert all(v[k] <= 1e-6 * scale for k in families), v
    elif isinstance(result, fa.Stance):
        _truthful(fa.solve(result, "socp_cone"))
    elif isinstance(result, fa.StanceBatch):
        cs = fa.solve_cycle(result, "socp_cone")
        assert "error" not in set(cs.status)
    elif isinstance(result, fa.Contact):
        assert abs(np.linalg.norm(result.normal) - 1.0) < 1e-12
        _truthful(fa.Stance(contacts=(result, *four_feet(mu=0.5)[1:]),
                            load=fa.Wrench(force=(0, 0, -200))))


@pytest.mark.parametrize("scale", [1e200, 1e-300, 5e-324], ids=["overflowing", "tiny", "subnormal"])
@pytest.mark.parametrize("key", [k for k, (_, fn) in ARGUMENTS.items() if fn is not None],
                         ids=lambda k: f"{k[0]}-{k[1]}")
def test_overflowing_and_subnormal_values_are_refused_or_solved_truthfully(key, scale, tmp_path):
    valid, _ = ARGUMENTS[key]
    value = np.asarray(valid, dtype=float) * scale
    if value.ndim == 0:
        value = float(value)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # overflow inside a solver is its business
        try:
            result = _call(key, value, tmp_path)
        except fa.ForceAllocError as exc:
            assert _named(exc, key[1]) or isinstance(exc, (fa.NotDifferentiable,)), str(exc)
            return
        _truthful(result)


@pytest.mark.parametrize("length", [1e-12, 1.0, 1.3e154, 1e200, 1e308])
def test_a_normal_of_any_finite_length_is_a_unit_normal(length):
    d = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    c = _contact(normal=d * length)
    np.testing.assert_allclose(c.normal, d, rtol=1e-14, atol=1e-15)
    b = _arrays(normals=np.tile(d * length, (3, 4, 1)))
    np.testing.assert_allclose(b.frames[..., 2], np.broadcast_to(d, (3, 4, 3)), rtol=1e-14, atol=1e-15)


def test_a_huge_normal_keeps_its_foot_on_the_ground():
    """The case that went wrong: normals of length 1e200 in an array batch; lp_pyramid must
    keep every normal force ≥ 0 (it solved to optimal with f_z = −250 N before)."""
    a = fa.examples.random_arrays(4, feet=4, seed=3)
    b = fa.StanceBatch.from_arrays(**a, normals=np.array([0.0, 0.0, 1e200]))
    cs = fa.solve_cycle(b, "lp_pyramid")
    ok = cs.status == "optimal"
    assert ok.any()
    assert np.nanmin(cs.forces[ok][..., 2]) >= -1e-9 * np.abs(a["load"]).max()


def test_codegen_contacts_is_bounded():
    for bad in (True, 2.5, "4", 0, 10 ** 6, 4 + 0j):
        with pytest.raises(fa.ForceAllocError, match="contacts"):
            fa.codegen("balance_qp", contacts=bad, directory=".")


@pytest.mark.parametrize("call", [fa.compare, lambda c: fa.walkable_mu(c, "socp_cone"),
                                  lambda c: fa.solve_cycle(c, "socp_cone")],
                         ids=["compare", "walkable_mu", "solve_cycle"])
@pytest.mark.parametrize("cycle", [None, "abc", 5, _S, [], [_S, 5]],
                         ids=["None", "text", "int", "a-stance", "empty", "mixed"])
def test_a_cycle_argument_that_is_not_one_is_refused(call, cycle):
    with pytest.raises(fa.ProblemError, match="takes a GaitCycle"):
        call(cycle)


def test_from_arrays_refuses_unknown_keywords_and_wrong_time_shapes():
    a = fa.examples.random_arrays(3, seed=0)
    with pytest.raises(fa.ProblemError, match="unknown keyword.*normal\\b"):
        fa.StanceBatch.from_arrays(**a, normal=(0, 0, 1))
    with pytest.raises(fa.ProblemError, match="time"):
        fa.StanceBatch.from_arrays(**a, time=np.zeros(5))


def test_sensitivity_refuses_bad_wrt_and_solution():
    for wrt in (5, None, [], ["nope"]):
        with pytest.raises(fa.ProblemError, match="wrt"):
            fa.sensitivity(_S, "qp_pyramid", wrt=wrt)
    with pytest.raises(fa.ProblemError, match="solution"):
        fa.sensitivity(_S, "qp_pyramid", solution=5)
    assert not math.isnan(fa.sensitivity(_S, "qp_pyramid", wrt="load")["load"].sum())


@pytest.mark.parametrize("mu", [1e9, 1e20])
def test_a_casadi_batch_whose_plugin_throws_hands_its_samples_to_the_per_stance_path(mu):
    """qpOASES throws inside the batch map at μ ≈ 1e9 (CasADi's RuntimeError ended
    solve_cycle before); the samples are then solved one by one and report their own status."""
    cyc = fa.examples.chen_crawl(samples=12).with_mu(mu)
    cs = fa.solve_cycle(cyc, "balance_qp")
    assert set(cs.status) <= {"optimal", "infeasible", "inaccurate"}
    single = fa.solve(cyc.stances[3], "balance_qp")
    assert single.status in ("optimal", "infeasible", "inaccurate") and (single.ok or single.message)


@pytest.mark.parametrize("mu", [1e6, 1e12, 1e18, 1e30])
def test_balance_qp_solves_at_any_mu_what_it_solves_where_friction_is_slack(mu):
    """Its CasADi friction rows are divided by 1 + μ/δ as the builder's are: qpOASES stopped
    'inaccurate' on every sample at μ = 1e6 and 'unbounded' on 9 of 12 at 1e12 before."""
    cyc = fa.examples.chen_crawl(samples=12)
    ref = fa.solve_cycle(cyc.with_mu(1e3), "balance_qp")
    big = cyc.with_mu(mu)
    cs = fa.solve_cycle(big, "balance_qp")
    single = [fa.solve(s, "balance_qp") for s in big.stances]
    assert set(map(str, ref.status)) == {"optimal"}
    assert list(map(str, cs.status)) == ["optimal"] * 12 == [s.status for s in single]
    scale = max(s.scale() for s in big.stances)
    np.testing.assert_allclose(cs.forces, ref.forces, atol=1e-6 * scale, equal_nan=True)
    slack = [fa.solve(s, "balance_qp").forces for s in cyc.with_mu(1e3).stances]
    np.testing.assert_allclose(np.stack([s.forces for s in single]), np.stack(slack),
                               atol=1e-6 * scale)


@pytest.mark.parametrize("method", ["lp_pyramid", "compact_dual_lp"])
def test_the_margin_lps_refuse_a_mu_their_newton_margin_cannot_state(method):
    """Above MARGIN_MU_MAX the margin (μ/√2) f_n − |f_t| is ~1e9 × the load: HiGHS ended
    'error' and the compiled simplex proved 3 of Chen's 12 samples 'infeasible' at μ = 1e18,
    where the pyramid QP (the same feasible set) solves all 12.  Refused, typed, before any
    work; at the bound both paths solve every sample; fa.compare leaves the method out."""
    from forcealloc.statement import MARGIN_MU_MAX

    cyc = fa.examples.chen_crawl(samples=12)
    at = cyc.with_mu(MARGIN_MU_MAX)
    assert list(map(str, fa.solve_cycle(at, method).status)) == ["optimal"] * 12
    assert {fa.solve(s, method).status for s in at.stances} == {"optimal"}
    above = cyc.with_mu(MARGIN_MU_MAX * 1e3)
    with pytest.raises(fa.NotApplicable, match="qp_pyramid or socp_cone"):
        fa.solve(above.stances[0], method)
    with pytest.raises(fa.NotApplicable, match="margin"):
        fa.solve_cycle(above, method)
    table = fa.compare(above, methods=[method, "qp_pyramid"])
    assert list(table["method"]) == ["qp_pyramid"] and method in table.attrs["skipped"]
