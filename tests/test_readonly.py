"""Results are read-only from birth: every array a result, a cycle or a batch holds rejects
writes — its fields, the arrays inside its dict fields (``extras``, ``derivatives``, …) and
in their tuples — fresh and after a pickle round trip; and an array a property computes
cannot carry an edit into the next read.

Before: a solved ``CycleSolution``'s ``forces`` and ``status`` were writable (an edit moved
``residual_max`` from 5.7e-14 to 1.0 and ``to_frame()`` showed it), likewise a
``GaitCycle``'s ``times``/``support``/``feet``, a ``StanceBatch``'s arrays and a
``CycleSensitivity``'s ``status``; only unpickled ones were read-only.
"""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import forcealloc as fa


def _arrays(obj, path="", seen=None):
    """(path, array) of every ndarray reachable through dataclass fields, dicts, lists and
    tuples (not into stances of a result: those are checked as stances)."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        yield path, obj
        if obj.dtype == object:
            for k, x in enumerate(obj.ravel()[:4]):
                yield from _arrays(x, f"{path}[{k}]", seen)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            yield from _arrays(obj.__dict__.get(f.name), f"{path}.{f.name}", seen)
    elif isinstance(obj, dict):
        for k, x in obj.items():
            yield from _arrays(x, f"{path}[{k!r}]", seen)
    elif isinstance(obj, (list, tuple)):
        for k, x in enumerate(obj[:8]):
            yield from _arrays(x, f"{path}[{k}]", seen)


def _results():
    crawl = fa.examples.chen_crawl(samples=24)
    wave = fa.examples.jung_baek_wave(samples=24)
    s = crawl.stances[1]
    out = {
        "Solution (CVXPY)": fa.solve(s, "socp_cone"),
        "Solution (CasADi)": fa.solve(s, "balance_qp"),
        "Solution (closed form)": fa.solve(s, "pseudo_inverse"),
        "CycleSolution (fast)": fa.solve_cycle(crawl, "socp_cone"),
        "CycleSolution (cvxpy)": fa.solve_cycle(crawl, "socp_cone", backend="cvxpy"),
        "CycleSolution (chained CasADi)": fa.solve_cycle(wave, "balance_qp"),
        "GaitCycle (crawl)": crawl,
        "GaitCycle (wave)": wave,
        "StanceBatch (arrays)": fa.StanceBatch.from_arrays(**fa.examples.random_arrays(5, seed=1)),
        "FrictionRequirement": fa.required_friction(s),
        "Sensitivity": fa.sensitivity(s, "socp_cone", wrt="load"),
        "CycleSensitivity": fa.cycle_sensitivity(crawl, "qp_pyramid", wrt="load"),
        "RequiredMuGradient": fa.required_mu_gradient(fa.examples.random_sequence(30, seed=2, mu=(0.6, 1.0)), "socp_cone", wrt=("load", "mu")),
        "Stance": s,
    }
    out["Solution (from a cycle)"] = out["CycleSolution (fast)"].solutions[3]
    return out


NAMES = ["Solution (CVXPY)", "Solution (CasADi)", "Solution (closed form)", "CycleSolution (fast)",
         "CycleSolution (cvxpy)", "CycleSolution (chained CasADi)", "GaitCycle (crawl)",
         "GaitCycle (wave)", "StanceBatch (arrays)", "FrictionRequirement", "Sensitivity",
         "CycleSensitivity", "RequiredMuGradient", "Stance", "Solution (from a cycle)"]


@pytest.fixture(scope="module")
def results():
    out = _results()
    assert sorted(out) == sorted(NAMES)
    return out


@pytest.mark.parametrize("pickled", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_every_array_of_a_result_rejects_writes(results, name, pickled):
    obj = results[name]
    if pickled:
        obj = pickle.loads(pickle.dumps(obj))
    found = list(_arrays(obj))
    assert found, f"{name}: no arrays found — the walker is broken"
    writable = [p for p, a in found if a.flags.writeable]
    assert not writable, f"{name}: writable arrays at {writable}"
    for p, a in found[:3]:
        if a.size:
            with pytest.raises(ValueError):
                a.flat[0] = a.flat[0]


@pytest.mark.parametrize("name", [n for n in NAMES if n.startswith("CycleSolution")])
def test_a_cycles_computed_arrays_do_not_carry_an_edit(results, name):
    cs = results[name]
    for prop in ("friction_ratio", "required_mu", "normal_forces", "residuals"):
        first = getattr(cs, prop)
        if isinstance(first, np.ndarray) and first.flags.writeable:
            keep = first.copy()
            first[...] = 1e9
            np.testing.assert_array_equal(getattr(cs, prop), keep)


def test_a_batch_does_not_freeze_the_callers_arrays():
    arrays = fa.examples.random_arrays(4, seed=2)
    fa.StanceBatch.from_arrays(**arrays)
    assert all(a.flags.writeable for a in arrays.values() if isinstance(a, np.ndarray))
