"""Threads and repeats: every method from 8 threads × 20 calls gives, bit for bit, the answer
of the same call made alone; a repeated call, after other methods' calls, too; the process's
standard output is the same object, and file descriptor 1 the same file, afterwards.

The truths are the sequential calls themselves: the contract (docs/threads.md) is bit
identity on one machine, so these compare with ``np.array_equal``, never a tolerance.  What
broke before the contract: ``smooth_cone`` from 8 threads ended the process (IPOPT's MUMPS
and a shared CasADi memory), ``balance_qp`` drifted by 1e-11 N between identical calls
(qpOASES hot-started from whatever it solved last), and the banner silencing could leave
``sys.stdout`` a ``StringIO`` and fd 1 on /dev/null.
"""

from __future__ import annotations

import io
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import forcealloc as fa

METHODS = list(fa.methods().name)
THREADS, CALLS = 8, 20


@pytest.fixture(scope="module")
def stances():
    """Eight stances of Chen's crawl: four and three legs, feasible and (at its μ, for the
    exact-cone methods) infeasible ones — a failed answer must repeat as exactly."""
    cyc = fa.examples.chen_crawl(samples=200)
    return [cyc.stance_at(k) for k in range(0, 200, 25)]


def _key(sol):
    forces = None if sol.forces is None else np.array(sol.forces, copy=True)
    return sol.status, forces, sol.objective


def _same(a, b) -> bool:
    (sa, fa_, oa), (sb, fb, ob) = a, b
    if sa != sb or (fa_ is None) != (fb is None):
        return False
    if fa_ is not None and not np.array_equal(fa_, fb, equal_nan=True):
        return False
    return (oa == ob) or (oa != oa and ob != ob)          # NaN objectives of failed solves


def _stdout_state():
    st = os.fstat(1)
    return sys.stdout, (st.st_dev, st.st_ino)


@pytest.mark.parametrize("method", METHODS)
def test_eight_threads_give_each_call_the_answer_it_gets_alone(method, stances):
    before = _stdout_state()
    alone = [_key(fa.solve(s, method)) for s in stances]

    def call(k):
        return k, _key(fa.solve(stances[k % len(stances)], method))

    with ThreadPoolExecutor(THREADS) as ex:
        got = list(ex.map(call, range(THREADS * CALLS)))
    bad = [k for k, r in got if not _same(r, alone[k % len(stances)])]
    assert not bad, f"{method}: {len(bad)} of {len(got)} threaded calls differ from the call alone"
    assert _stdout_state() == before, "sys.stdout or file descriptor 1 was left swapped"


@pytest.mark.parametrize("method", METHODS)
def test_a_repeated_call_is_bit_identical_after_other_methods(method, stances):
    first = [_key(fa.solve(s, method)) for s in stances]
    again = [_key(fa.solve(s, method)) for s in stances[::-1]][::-1]    # after other stances
    for other in METHODS:
        fa.solve(stances[3], other)
    after = [_key(fa.solve(s, method)) for s in stances]
    assert all(_same(a, b) for a, b in zip(first, again)), f"{method}: a repeat differs"
    assert all(_same(a, b) for a, b in zip(first, after)), f"{method}: differs after other methods"


@pytest.mark.parametrize("method", METHODS)
def test_cycles_from_threads_equal_the_cycle_alone(method):
    cyc = fa.examples.chen_crawl(samples=24)
    alone = fa.solve_cycle(cyc, method)
    with ThreadPoolExecutor(4) as ex:
        runs = list(ex.map(lambda _: fa.solve_cycle(cyc, method), range(8)))
    for r in runs:
        assert list(r.status) == list(alone.status)
        assert np.array_equal(r.forces, alone.forces, equal_nan=True)


@pytest.mark.parametrize("solver", ["QPOASES", "OSQP", "DAQP"])
def test_warm_starting_plugins_start_cold_every_call(solver, stances):
    """qpOASES hot-starts from its previous active set and OSQP from its previous iterate in
    CasADi's interfaces: solved after a different stance, the answer must still be the one
    the stance gets first."""
    s, other = stances[1], stances[5]
    first = _key(fa.solve(s, "balance_qp", solver=solver))
    fa.solve(other, "balance_qp", solver=solver)
    assert _same(first, _key(fa.solve(s, "balance_qp", solver=solver)))
    one = fa.solve_cycle(fa.examples.chen_crawl(samples=12), "balance_qp")
    two = fa.solve_cycle(fa.examples.chen_crawl(samples=12), "balance_qp")
    assert np.array_equal(one.forces, two.forces, equal_nan=True)


def test_the_banner_window_drops_only_the_solving_threads_output(monkeypatch):
    """While qpOASES runs, ``sys.stdout`` drops what the solving thread (the banner) writes and
    passes every other thread's output through; afterwards it is the stream it was."""
    from forcealloc.formulations import _casadi as K
    from forcealloc.formulations import balance_qp

    b = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(2, feet=4, seed=1))
    c = balance_qp.METHOD._setup(b, "QPOASES", {})[3]
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stdout", stream)
    with K.quiet(c):
        print("from the solving thread")
        t = threading.Thread(target=lambda: print("from another thread"))
        t.start()
        t.join()
        c.fresh()                                  # a new instance: qpOASES prints its banner
    assert sys.stdout is stream
    assert stream.getvalue() == "from another thread\n"


@pytest.mark.parametrize("call", [
    lambda s: fa.sensitivity(s, "qp_pyramid", wrt=("load", "mu")).derivatives["load"],
    lambda s: fa.sensitivity(s, "smooth_cone", wrt="load").derivatives["load"],
    lambda s: np.array([fa.required_friction(s).mu]),
], ids=["sensitivity-qp_pyramid", "sensitivity-smooth_cone", "required_friction"])
def test_derivatives_and_required_friction_from_threads_equal_the_call_alone(call):
    ok = [s for s in fa.examples.random_sequence(12, seed=2, mu=(0.6, 1.0))
          if fa.solve(s, "smooth_cone").ok][:4]
    assert ok

    def safe(s):
        try:
            return np.array(call(s), copy=True)
        except fa.ForceAllocError as exc:           # NotDifferentiable at a kink: repeatable too
            return type(exc).__name__

    alone = [safe(s) for s in ok]
    with ThreadPoolExecutor(4) as ex:
        got = list(ex.map(lambda k: (k, safe(ok[k % len(ok)])), range(16)))
    for k, r in got:
        a = alone[k % len(ok)]
        assert (r == a) if isinstance(a, str) else np.array_equal(r, a, equal_nan=True)
