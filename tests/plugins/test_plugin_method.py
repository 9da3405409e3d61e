"""A method registered at runtime is treated exactly like a built-in: solve, solve_cycle (its
fast path, and previous-sample chaining), compare.

The plugin here — ``smooth_cone`` minimising ½‖G‖² + ½w‖G − G_prev‖² inside the exact cone —
is written the way CONTRIBUTING.md says: a declarative CVXPY problem for one stance, and a
fast path on the core's constraint builder and batched interior-point method.  Its
independent truth is ``socp_cone`` (same problem for w = 0) and a fresh CVXPY problem.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

import forcealloc as fa
from forcealloc.batch import BatchResult
from forcealloc.conic import ipm
from forcealloc.conic.build import equilibrium, inequality_rows, nullspace, reduce
from forcealloc.registry import RawResult
from conftest import four_feet, random_stance

NAME = "_test_smooth_cone"


def _solve(stance, solver, options):
    w = float(options.get("w", 0.0))
    G = cp.Variable((stance.n, 3))
    prev = np.zeros((stance.n, 3)) if stance.previous is None else stance.previous
    cons = [cp.sum(G, axis=0) + stance.load.force == 0,
            sum(cp.hstack([stance.positions[i, 1] * G[i, 2] - stance.positions[i, 2] * G[i, 1],
                           stance.positions[i, 2] * G[i, 0] - stance.positions[i, 0] * G[i, 2],
                           stance.positions[i, 0] * G[i, 1] - stance.positions[i, 1] * G[i, 0]])
                for i in range(stance.n)) + stance.load.moment == 0]
    for i, c in enumerate(stance.contacts):
        R = c.frame
        cons.append(cp.norm(R[:, :2].T @ G[i]) <= c.mu * (R[:, 2] @ G[i]))
    obj = 0.5 * cp.sum_squares(G) + 0.5 * w * cp.sum_squares(G - prev)
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL")
    status = {"optimal": "optimal", "infeasible": "infeasible"}.get(prob.status, "inaccurate")
    forces = None if G.value is None else np.array(G.value)
    return RawResult(forces, status, float(prob.value) if forces is not None else np.nan, "CLARABEL")


def _batch(b, options):
    """The fast path (w = 0 only: w > 0 chains samples, which solve_cycle never batches)."""
    out = BatchResult.empty(b, "plugin-ipm")
    if b.fixed_rows.size or 3 * b.m <= 6:
        return out
    A, rhs = equilibrium(b)
    g0, Z, ok = nullspace(A, rhs)
    rows = inequality_rows(b, "cone")
    G, h = reduce(rows, g0, Z)
    k = Z.shape[2]
    prob = ipm.BatchConeQP(P=np.broadcast_to(np.eye(k), (b.B, k, k)).copy(),
                           c=np.einsum("bik,bi->bk", Z, g0), G=G, h=h,
                           n_lin=rows.n_lin, n_soc=rows.n_soc)
    res = ipm.solve_batch(prob)
    g = g0 + np.einsum("bik,bk->bi", Z, res.u)
    F = (g * b.sigma[:, None]).reshape(b.B, b.m, 3)
    good = ok & (res.status == ipm.OPTIMAL) & res.polished
    out.status[good] = "optimal"
    out.forces[good] = F[good]
    out.objective[good] = 0.5 * np.sum(F[good] ** 2, axis=(1, 2))
    out.status[ok & (res.status == ipm.INFEASIBLE)] = "infeasible"
    out.certified = "Farkas certificate (the core's batched IPM)"
    return out


@pytest.fixture
def plugin():
    spec = fa.register(fa.MethodSpec(
        name=NAME, kind="SOCP", backend="cvxpy", reference="tests", friction="cone",
        solve=_solve, default_solver="CLARABEL", solvers=("CLARABEL",),
        options={"w": "continuity weight against Stance.previous (default 0)"},
        batch=_batch, batch_solver="plugin-ipm",
        previous="chained", chain_options=("w",)))
    yield spec
    fa.unregister(NAME)


def test_solve_treats_the_plugin_like_a_built_in(plugin):
    s = fa.Stance(contacts=four_feet(mu=0.6), load=fa.Wrench(force=(10, -5, -200), moment=(1, 2, 0)))
    mine, ref = fa.solve(s, NAME), fa.solve(s, "socp_cone")
    assert mine.status == ref.status == "optimal"
    np.testing.assert_allclose(mine.forces, ref.forces, atol=1e-5 * s.scale())
    assert NAME in set(fa.methods()["name"])
    with pytest.raises(fa.ProblemError, match="no option"):
        fa.solve(s, NAME, alpha=1)
    low = fa.solve(s.with_mu(0.01), NAME)
    assert low.status == "infeasible"                 # confirmed like any solver's verdict


def test_solve_cycle_batches_the_plugin_and_chains_it_when_asked(plugin):
    stances = [random_stance(k, n=4, torque=False, bounds=False, level=False).replace(previous=None)
               for k in range(12)]
    fast = fa.solve_cycle(stances, NAME, continuity="none")
    ref = fa.solve_cycle(stances, NAME, continuity="none", backend="cvxpy")
    assert fast.backend == "fast" and ref.backend == "cvxpy"
    assert list(fast.status) == list(ref.status)
    ok = ref.status == "optimal"
    np.testing.assert_allclose(fast.forces[ok], ref.forces[ok], atol=1e-5 * np.nanmax(np.abs(ref.forces)))
    chained = fa.solve_cycle(stances, NAME, w=1.0)         # uses Stance.previous: sequential
    assert chained.backend == "cvxpy" and chained.continuity == "previous"
    assert "chains" in chained.extras["fast_path_skipped"]
    # each sample's previous is the last sample's forces: the smoothing pulls towards them
    for k in range(1, len(stances)):
        sol = chained.solutions[k]
        if sol.status == "optimal" and chained.status[k - 1] == "optimal":
            np.testing.assert_allclose(sol.stance.previous, chained.solutions[k - 1].forces)


def test_compare_has_a_row_for_the_plugin(plugin):
    c = fa.examples.chen_crawl("II", samples=20, mu=0.5)
    df = fa.compare(c, methods=["socp_cone", NAME], walkable=True, rtol=1e-2, repeats=1)
    rows = df.set_index("method")
    assert rows.loc[NAME, "solved"] == rows.loc["socp_cone", "solved"]
    assert rows.loc[NAME, "walkable_mu"] == pytest.approx(rows.loc["socp_cone", "walkable_mu"], rel=2e-2)
