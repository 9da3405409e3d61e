"""The CasADi formulations (balance_qp, smooth_cone, min_torque) against independent statements.

Each problem is written a second time here in CVXPY, in physical units (no σ-scaling), from
the stance's plain data and the frames of docs/conventions.md re-derived in
``tests/reference.py`` — and solved by Clarabel; the per-stance CasADi answers, the batched
ones (``Function.map`` / ``mapaccum`` / the structured IPM) and the generated C code must all
give its forces.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess

import cvxpy as cp
import numpy as np
import pytest

import forcealloc as fa
from forcealloc.solution import violations

from conftest import random_stance
from reference import _A, _frames

CASADI = ("balance_qp", "smooth_cone", "min_torque")


def with_torque_maps(s: fa.Stance, seed: int) -> fa.Stance:
    """The stance with a torque map (3 joints) on every contact, no torque limits."""
    rng = np.random.default_rng(seed + 1000)
    cs = [c.replace(torque_map=rng.normal(size=(3, 3)) * 0.25 + 0.3 * np.eye(3), tau_max=None)
          for c in s.contacts]
    return s.replace(contacts=cs)


def close(a, b, scale, rtol=2e-6):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) <= rtol * scale


# ------------------------------------------------------------------ independent statements

def cvx_balance(s: fa.Stance, S=np.ones(6), alpha=0.1, eps=1e-3):
    """Focchi eq. 5–6 in CVXPY over the free contacts (fixed forces as data), physical units."""
    n = s.n
    G = cp.Variable(3 * n)
    A = _A(s)
    W = np.concatenate([s.load.force, s.load.moment])
    free = s.free
    cons = []
    fixed = s.fixed or {}
    for i, (t1, t2, nn) in enumerate(_frames(s)):
        f = G[3 * i:3 * i + 3]
        if i in fixed:
            cons.append(f == np.asarray(fixed[i]))
            continue
        c = s.contacts[i]
        mu = c.mu
        cons += [cp.abs(t1 @ f) <= mu * (nn @ f), cp.abs(t2 @ f) <= mu * (nn @ f)]
        if math.isfinite(c.fz_min):
            cons.append(nn @ f >= c.fz_min)
        if math.isfinite(c.fz_max):
            cons.append(nn @ f <= c.fz_max)
    cols = np.concatenate([np.arange(3 * i, 3 * i + 3) for i in free])
    obj = cp.sum(cp.multiply(S, cp.square(A @ G + W))) + eps * cp.sum_squares(G[cols])
    if s.previous is not None and alpha:
        obj = obj + alpha * cp.sum_squares(G[cols] - np.asarray(s.previous).reshape(-1)[cols])
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL")
    return prob.status, None if G.value is None else G.value.reshape(n, 3)


def cvx_cone(s: fa.Stance, objective: str, epsilon=0.0, q=None):
    """Minimum ½‖G‖² (``"norm"``) or Σ τᵀqτ (``"torque"``) with exact equilibrium, the cone
    ‖(t1·f, t2·f, √ε)‖ ≤ μ n·f (the exact cone at ε = 0), normal bounds and torque limits."""
    n = s.n
    G = cp.Variable(3 * n)
    A = _A(s)
    W = np.concatenate([s.load.force, s.load.moment])
    cons = [A @ G + W == 0]
    fixed = s.fixed or {}
    terms = []
    for i, (t1, t2, nn) in enumerate(_frames(s)):
        f = G[3 * i:3 * i + 3]
        c = s.contacts[i]
        if i in fixed:
            cons.append(f == np.asarray(fixed[i]))
            continue
        cons.append(cp.SOC(c.mu * (nn @ f), cp.hstack([t1 @ f, t2 @ f, math.sqrt(epsilon)])))
        if math.isfinite(c.fz_min):
            cons.append(nn @ f >= c.fz_min)
        if math.isfinite(c.fz_max):
            cons.append(nn @ f <= c.fz_max)
        if c.torque_map is not None and c.tau_max is not None:
            cons.append(cp.abs(c.torque_map @ f) <= c.tau_max)
        if objective == "torque":
            qq = np.eye(len(c.torque_map)) if q is None else q
            L = np.linalg.cholesky(qq + 1e-15 * np.eye(len(qq)))
            terms.append(cp.sum_squares(L.T @ (c.torque_map @ f)))
        else:
            terms.append(0.5 * cp.sum_squares(f))
    prob = cp.Problem(cp.Minimize(cp.sum(cp.hstack(terms))), cons)
    prob.solve(solver="CLARABEL")
    return prob.status, None if G.value is None else G.value.reshape(n, 3), prob.value


# ------------------------------------------------------------------ registry and metadata

def test_registered_with_casadi_backend_and_their_equilibrium():
    df = fa.methods().set_index("name")
    for m in CASADI:
        assert df.loc[m, "backend"] == "casadi"
        assert df.loc[m, "fast_path"]
    assert df.loc["balance_qp", "equilibrium"] == "soft"
    assert df.loc["smooth_cone", "equilibrium"] == "exact" == df.loc["min_torque", "equilibrium"]
    assert df.loc["balance_qp", "friction"] == "outer_pyramid"
    assert df.loc["balance_qp", "default_solver"] == "QPOASES"
    assert df.loc["smooth_cone", "default_solver"] == "IPOPT"


# ------------------------------------------------------------------ balance_qp

@pytest.mark.parametrize("seed", range(8))
def test_balance_qp_equals_its_cvxpy_statement(seed):
    s = random_stance(seed, torque=False, fixed=seed % 3 == 1)
    if seed % 2:
        s = s.replace(previous=np.random.default_rng(seed).normal(size=(s.n, 3)) * 30)
    opts = {"S": [1, 1, 1, 10, 10, 10], "alpha": 0.05, "eps": 1e-3} if seed % 4 == 3 else {}
    sol = fa.solve(s, "balance_qp", **opts)
    status, ref = cvx_balance(s, **{k: np.asarray(v) if k == "S" else v for k, v in opts.items()})
    assert status == "optimal" and sol.status == "optimal", sol.message
    assert close(sol.forces, ref, s.scale(), 2e-5)
    # soft equilibrium: the residual is reported as it is
    assert sol.residual == pytest.approx(s.residual(sol.forces))


@pytest.mark.parametrize("solver", ["DAQP", "OSQP", "QRQP"])
def test_balance_qp_solvers_agree(solver):
    for seed in range(4):
        s = random_stance(seed, torque=False)
        a = fa.solve(s, "balance_qp")
        b = fa.solve(s, "balance_qp", solver=solver)
        assert b.status == "optimal" and b.solver == solver
        assert close(a.forces, b.forces, s.scale(), 1e-5)


def test_push_beyond_friction_only_the_soft_method_returns_forces():
    c = fa.examples.chen_crawl("II", samples=20)
    s = c.stances[5]
    push = s.replace(load=fa.Wrench(force=(120.0, 0.0, -250.0)))     # 0.48 g sideways at μ = 0.05
    for m in ("socp_cone", "qp_pyramid", "smooth_cone", "min_torque"):
        assert fa.solve(push, m).status == "infeasible", m
    sol = fa.solve(push, "balance_qp")
    assert sol.status == "optimal" and np.all(np.isfinite(sol.forces))
    assert sol.residual > 50.0 and "soft equilibrium" in sol.message
    v = violations(push, sol.forces, friction="outer_pyramid", contacts=push.free)
    assert v["friction"] <= 1e-6 * push.scale()                 # inside its pyramid, not balanced
    status, ref = cvx_balance(push)
    assert close(sol.forces, ref, push.scale(), 2e-5)


def test_balance_qp_cycle_chains_in_one_call_like_the_sequential_path():
    c = fa.examples.chen_crawl("II", samples=40)
    fast = fa.solve_cycle(c, "balance_qp")
    ref = fa.solve_cycle(c, "balance_qp", backend="cvxpy")
    assert fast.backend == "fast" and ref.backend == "cvxpy"
    assert fast.continuity == ref.continuity == "delta+previous"
    assert not fast.extras["fallback"]
    assert np.all(fast.status == "optimal") and np.all(ref.status == "optimal")
    assert np.nanmax(np.abs(fast.forces - ref.forces)) <= 1e-7 * 250
    # the α term matters: without chaining the forces differ
    none = fa.solve_cycle(c, "balance_qp", continuity="delta")
    assert np.nanmax(np.abs(none.forces - fast.forces)) > 1e-3
    # and a sample solved alone with the previous sample's forces gives the same answer
    k = 17
    prev = np.nan_to_num(fast.forces[k - 1][fast.support[k]])
    stance = fast.solutions[k].stance
    alone = fa.solve(stance.replace(previous=prev), "balance_qp")
    assert close(alone.forces, fast.solutions[k].forces, 250, 1e-7)


def test_balance_qp_batch_honours_each_stances_previous():
    rng = np.random.default_rng(3)
    stances = [random_stance(k, n=4, torque=False) for k in range(6)]
    stances = [s.replace(previous=rng.normal(size=(4, 3)) * 20) if k % 2 else s
               for k, s in enumerate(stances)]
    cs = fa.solve_cycle(stances, "balance_qp", continuity="none")
    assert cs.backend == "fast"
    for k, s in enumerate(stances):
        assert close(cs.solutions[k].forces, fa.solve(s, "balance_qp").forces, s.scale(), 1e-7)


# ------------------------------------------------------------------ smooth_cone

@pytest.mark.parametrize("seed", range(8))
def test_smooth_cone_equals_its_cone_form(seed):
    s = random_stance(seed, mu=(0.6, 1.0), fixed=seed % 3 == 2)
    sol = fa.solve(s, "smooth_cone")
    status, ref, _ = cvx_cone(s, "norm", epsilon=25.0)
    if status == "infeasible":
        assert sol.status == "infeasible", sol.message
        return
    assert sol.status == "optimal", sol.message
    assert close(sol.forces, ref, s.scale())
    L = s.local_forces(sol.forces)
    h = s.mu * L[:, 2] - np.sqrt(L[:, 0] ** 2 + L[:, 1] ** 2 + 25.0)
    assert np.all(h[s.free] >= -1e-6 * s.scale())             # inside the smooth cone
    sqp = fa.solve(s, "smooth_cone", solver="SQPMETHOD")
    assert sqp.status == "optimal" and close(sqp.forces, ref, s.scale())


def test_smooth_cone_needs_more_than_the_exact_cone():
    s = random_stance(4, n=4, mu=(0.6, 1.0))
    exact = fa.solve(s, "socp_cone")
    smooth = fa.solve(s, "smooth_cone")
    assert smooth.objective >= exact.objective - 1e-9 * exact.objective
    # ε → 0: the exact cone's minimum-norm forces
    tiny = fa.solve(s, "smooth_cone", epsilon=1e-10)
    assert close(tiny.forces, exact.forces, s.scale(), 1e-4)


def test_smooth_cone_infeasible_where_a_foot_must_carry_nothing():
    # three feet with the load's line of action through two of them: the third carries
    # f_n = 0 by equilibrium, and the smooth cone demands f_n ≥ √ε/μ
    s = fa.examples.chen_crawl().stances[0].with_mu(1.0)
    sol = fa.solve(s, "smooth_cone")
    assert sol.status == "infeasible" and sol.extras.get("certified")
    assert fa.solve(s, "socp_cone").status == "optimal"
    assert fa.solve(s, "smooth_cone", barrier=True).status == "optimal"   # the barrier still solves


def test_smooth_cone_barrier_matches_the_log_barrier_where_it_is_inactive():
    # where every h > δ at the optimum the relaxed barrier is the plain log barrier: CVXPY
    s = random_stance(2, n=4, mu=(0.8, 1.0), torque=False, bounds=False)
    sol = fa.solve(s, "smooth_cone", barrier=True, barrier_mu=50.0)
    assert sol.status == "optimal", sol.message
    unit = fa.solve(s, "smooth_cone", barrier=True, barrier_mu=5e4, force_weight=1.0)
    assert close(sol.forces, unit.forces, s.scale(), 1e-6)     # only the ratio μ_b / r counts
    G = cp.Variable((s.n, 3))
    A = _A(s)
    W = np.concatenate([s.load.force, s.load.moment])
    hs = []
    for i, (t1, t2, nn) in enumerate(_frames(s)):
        hs.append(s.contacts[i].mu * (nn @ G[i]) - cp.norm(cp.hstack([t1 @ G[i], t2 @ G[i], 5.0])))
    r = 1e-3                                     # OCS2's R, the force cost's default weight
    prob = cp.Problem(cp.Minimize(0.5 * r * cp.sum_squares(G) - 50.0 * cp.sum(cp.log(cp.hstack(hs)))),
                      [A @ cp.reshape(G, (3 * s.n,), order="C") + W == 0])
    prob.solve(solver="CLARABEL")
    L = s.local_forces(sol.forces)
    h = s.mu * L[:, 2] - np.sqrt(L[:, 0] ** 2 + L[:, 1] ** 2 + 25.0)
    assert np.all(h > 5.0)
    assert close(sol.forces, G.value, s.scale(), 1e-5)


# ------------------------------------------------------------------ min_torque

@pytest.mark.parametrize("seed", range(8))
def test_min_torque_equals_its_cvxpy_statement_and_socp_cone_with_q(seed):
    s = with_torque_maps(random_stance(seed, mu=(0.6, 1.0), fixed=seed % 3 == 0), seed)
    q = np.diag([1.0, 2.0, 0.5]) if seed % 2 else None
    sol = fa.solve(s, "min_torque", **({"q": q} if q is not None else {}))
    status, ref, value = cvx_cone(s, "torque", q=q)
    assert status == sol.status == "optimal", sol.message
    assert close(sol.forces, ref, s.scale(), 2e-5)
    assert sol.objective == pytest.approx(value, rel=1e-6)
    # the same problem is socp_cone with Q = 2 blockdiag(TᵢᵀqᵢTᵢ) (its objective has a ½)
    Q = np.zeros((3 * s.n, 3 * s.n))
    for i, c in enumerate(s.contacts):
        qq = np.eye(3) if q is None else q
        Q[3 * i:3 * i + 3, 3 * i:3 * i + 3] = 2 * c.torque_map.T @ qq @ c.torque_map
    socp = fa.solve(s, "socp_cone", Q=Q)
    assert close(socp.forces, sol.forces, s.scale(), 2e-5)


def test_min_torque_and_min_force_are_two_rows():
    c = fa.examples.chen_crawl("II", samples=20)
    df = fa.compare(c, methods=["socp_cone", "min_torque"], walkable=False, repeats=1)
    assert list(df.method) == ["socp_cone", "min_torque"]
    assert df.loc[1, "effort"] > df.loc[0, "effort"]        # min force wins on ½‖G‖²
    tq = {m: fa.solve_cycle(c, m) for m in ("socp_cone", "min_torque")}
    torque = {m: np.nansum([sum(float(t @ t) for t in sol.torques if t is not None)
                            for sol in cs.solutions if sol.ok]) for m, cs in tq.items()}
    assert torque["min_torque"] < torque["socp_cone"]        # and min torque on Σ‖τ‖²


@pytest.mark.parametrize("mu", [0.36, 0.5])
def test_min_torque_fast_path_keeps_the_hexapods_non_unique_minimisers(mu):
    """The pantograph's torque maps are singular, so min_torque's minimiser on Jung–Baek's
    hexapod is not unique.  The fast path still certifies every sample itself (it handed 3
    of these 48 to IPOPT, one by one, before its polish took singular objectives), at the
    optimal value of the declarative path and of the cone SOCP in CVXPY."""
    c = fa.examples.jung_baek_wave(1.6, 2 / 3, samples=48).with_mu(mu)
    fast = fa.solve_cycle(c, "min_torque", continuity="none")
    assert fast.backend == "fast" and fast.ok and fast.extras["fallback"] == []
    ref = fa.solve_cycle(c, "min_torque", continuity="none", backend="cvxpy")
    assert list(ref.status) == list(fast.status)
    np.testing.assert_allclose(fast.objective, ref.objective, rtol=1e-6)
    for k in range(0, len(c), 8):
        status, _G, value = cvx_cone(c.stances[k], "torque")
        assert status == "optimal" and fast.objective[k] == pytest.approx(value, rel=1e-6)


def test_min_torque_without_torque_maps_is_not_applicable():
    s = random_stance(1, torque=False)
    with pytest.raises(fa.NotApplicable, match="torque_map"):
        fa.solve(s, "min_torque")


# ------------------------------------------------------------------ batches equal stances

@pytest.mark.parametrize("method", CASADI)
def test_batch_equals_per_stance_on_a_crawl(method):
    c = fa.examples.chen_crawl("II", samples=40).with_mu(0.9 if method == "smooth_cone" else 0.05)
    if method == "smooth_cone":                      # four-leg stances: every foot can carry √ε/μ
        c = [s for s in c.stances if s.n == 4 and not s.fixed]
    fast = fa.solve_cycle(c, method)
    ref = fa.solve_cycle(c, method, backend="cvxpy")
    assert fast.backend == "fast"
    assert list(fast.status) == list(ref.status)
    ok = ref.status == "optimal"
    assert ok.sum() >= 0.8 * len(ok)
    assert np.nanmax(np.abs(fast.forces[ok] - ref.forces[ok])) <= 2e-6 * 250


@pytest.mark.parametrize("method", CASADI)
def test_batch_equals_per_stance_on_random_arrays(method):
    d = fa.examples.random_arrays(24, feet=4, seed=5)
    b = fa.StanceBatch.from_arrays(**d)
    fast = fa.solve_cycle(b, method, continuity="none")
    assert fast.backend == "fast"
    for k in range(0, 24, 5):
        s = b.stances[k]
        one = fa.solve(s, method)
        assert one.status == fast.status[k]
        if one.ok:
            assert close(one.forces, fast.forces[k], s.scale(), 2e-6)


# ------------------------------------------------------------------ statuses and errors

@pytest.mark.parametrize("method,options,match", [
    ("balance_qp", {"S": [1, 2]}, "option S"),
    ("balance_qp", {"alpha": -1}, "option alpha"),
    ("balance_qp", {"eps": "x"}, "option eps"),
    ("smooth_cone", {"epsilon": 0.0}, "option epsilon"),
    ("smooth_cone", {"barrier": "yes"}, "option barrier"),
    ("smooth_cone", {"barrier_delta": -1}, "option barrier_delta"),
    ("min_torque", {"q": -np.eye(3)}, "option q"),
    ("min_torque", {"q": np.ones(5)}, "option q"),
])
def test_bad_options_name_the_option(method, options, match):
    s = with_torque_maps(random_stance(0, torque=False), 0)
    with pytest.raises(fa.ProblemError, match=match):
        fa.solve(s, method, **options)


def test_unknown_solver_is_a_solver_error():
    s = random_stance(0, torque=False)
    sol = fa.solve(s, "balance_qp", solver="CLARABEL")
    assert sol.status == "error" and "QPOASES" in sol.message
    with pytest.raises(fa.SolverError):
        fa.solve(s, "balance_qp", solver="CLARABEL", strict=True)


def test_ipopt_stopped_early_is_not_optimal():
    s = random_stance(3, mu=(0.6, 1.0))
    sol = fa.solve(s, "smooth_cone", solver_options={"ipopt.max_iter": 2})
    assert sol.status == "inaccurate" and "Maximum_Iterations_Exceeded" in sol.message
    with pytest.raises(fa.ProblemError, match="solver_options"):
        fa.solve(s, "smooth_cone", solver_options={"no_such_option": 1})


def test_compare_has_the_equilibrium_columns():
    c = fa.examples.chen_crawl("II", samples=20)
    df = fa.compare(c, methods=["socp_cone", "balance_qp", "min_torque"], walkable=True, repeats=1,
                    rtol=1e-2).set_index("method")
    assert df.loc["balance_qp", "equilibrium"] == "soft"
    assert df.loc["balance_qp", "residual_max"] > 1e-3            # the wrench it did not balance
    assert df.loc["socp_cone", "residual_max"] <= 1e-6 * 250
    assert math.isnan(df.loc["balance_qp", "walkable_mu"])
    assert "soft equilibrium" in df.loc["balance_qp", "notes"]
    assert "outer pyramid" in df.loc["balance_qp", "notes"]
    assert df.loc["min_torque", "walkable_mu"] <= 0.05 * (1 + 1e-9)


def test_casadi_functions_are_cached():
    fa.clear_caches()
    s = random_stance(0, n=4, torque=False)
    fa.solve(s, "balance_qp")
    fa.solve(s.with_mu(0.3), "balance_qp")
    info = [b for b in fa.cache_info()["backends"] if b.get("backend") == "casadi"][0]
    assert info["builds"] == 1 and info["hits"] >= 1


# ------------------------------------------------------------------ generated C code

CC = shutil.which("cc") or shutil.which("gcc")


def _compiled_solve(method, n, tmp_path, **opts):
    """The generated C of ``method`` compiled and loaded: call(stance, **inputs) → (rc, (n, 3)
    forces, kkt)."""
    src = fa.codegen(method, contacts=n, directory=tmp_path, **opts)
    assert src.suffix == ".c" and src.exists() and (tmp_path / f"{src.stem}.h").exists()
    lib = tmp_path / f"lib{src.stem}.so"
    subprocess.run([CC, "-O2", "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"], check=True)
    fn = getattr(ctypes.CDLL(str(lib)), f"{src.stem}_solve")
    dp = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [dp] * 11
    fn.restype = ctypes.c_int

    def call(s, **replace):
        fields = dict(positions=s.positions, frames=s.frames, mu=s.mu,
                      fz_min=[c.fz_min for c in s.contacts], fz_max=[c.fz_max for c in s.contacts],
                      load=s.wrench, G_prev=np.zeros((n, 3)), has_prev=[0.0],
                      torque_map=np.tile(np.eye(3), (n, 1, 1)))
        fields.update(replace)
        arrays = [np.ascontiguousarray(fields[k], dtype=float) for k in fields]
        forces, kkt = np.zeros(3 * n), np.zeros(1)
        rc = fn(*[a.ctypes.data_as(dp) for a in arrays], forces.ctypes.data_as(dp),
                kkt.ctypes.data_as(dp))
        return rc, forces.reshape(n, 3), kkt[0]

    return call


@pytest.mark.skipif(CC is None, reason="no C compiler (cc/gcc) on this machine: the generated "
                    "code cannot be compiled here")
@pytest.mark.parametrize("method", CASADI)
def test_generated_c_code_gives_the_forces_of_solve(method, tmp_path):
    c = fa.examples.chen_crawl("II", samples=40).with_mu(0.8)
    stances = [c.stances[k] for k in (3, 12, 30)]
    stances = [s for s in stances if not s.fixed]
    n = stances[0].n
    stances = [s for s in stances if s.n == n]
    opts = {"alpha": 0.2} if method == "balance_qp" else {}
    call = _compiled_solve(method, n, tmp_path, **opts)
    rng = np.random.default_rng(0)
    for s in stances:
        prev = rng.normal(size=(n, 3)) * 10 if method == "balance_qp" else np.zeros((n, 3))
        s = s.replace(previous=prev) if method == "balance_qp" else s
        rc, forces, kkt = call(s, G_prev=prev, has_prev=[1.0],
                               torque_map=[c.torque_map for c in s.contacts])
        sol = fa.solve(s, method, **opts)
        assert rc == 0 and sol.ok and kkt < 1e-6
        assert close(forces, sol.forces, s.scale(), 1e-6)


@pytest.mark.skipif(CC is None, reason="no C compiler (cc/gcc) on this machine")
@pytest.mark.parametrize("method", CASADI)
def test_generated_c_code_returns_non_zero_unless_it_has_an_answer(method, tmp_path):
    """rc = 0 only with an answer inside the method's constraints (CODEGEN_RETURN): never on a
    stance fa.solve proves infeasible, never on NaN input or an infinity where none may be —
    the C functions returned 0 on 27 infeasible and 2 inaccurate stances, and on a NaN load."""
    n = 4
    call = _compiled_solve(method, n, tmp_path)
    stances = [s for s in fa.examples.random_sequence(60, seed=4, mu=(0.05, 0.9))
               if s.n == n and not s.fixed]
    spec = fa.get_method(method)
    seen = {"optimal": 0, "infeasible": 0}
    for s in stances:
        rc, F, _ = call(s)
        sol = fa.solve(s, method)
        if rc == 0:
            assert sol.status == "optimal", (sol.status, sol.message)
            v = violations(s, F, friction=spec.friction)
            fams = [k for k in ("friction", "normal_min", "normal_max") if k in spec.enforces]
            if spec.equilibrium != "soft":
                fams.append("equilibrium")
            assert all(v[k] <= 1e-5 * s.scale() for k in fams), v
        if sol.status == "infeasible":
            assert rc != 0
        seen[sol.status] = seen.get(sol.status, 0) + (rc == 0 if sol.ok else 1)
    assert seen["optimal"] >= len(stances) // 2          # it does answer where there is one
    if spec.equilibrium != "soft":
        assert seen["infeasible"] > 0, "no infeasible stance drawn: the check did not run"
    s = stances[0]
    assert call(s, load=np.full(6, np.nan))[0] == 1
    assert call(s, positions=np.where(np.arange(3 * n).reshape(n, 3) == 4, np.inf, s.positions))[0] == 1
    assert call(s, fz_max=np.full(n, -np.inf))[0] == 1
    assert call(s, fz_min=np.full(n, -np.inf))[0] != 1      # no lower bound: allowed


def test_codegen_refuses_methods_without_a_casadi_solver(tmp_path):
    with pytest.raises(fa.NotApplicable, match="balance_qp"):
        fa.codegen("socp_cone", contacts=4, directory=tmp_path)
    with pytest.raises(fa.ProblemError, match="contacts"):
        fa.codegen("balance_qp", contacts=0, directory=tmp_path)
    with pytest.raises(fa.ProblemError, match="C identifier"):
        fa.codegen("balance_qp", contacts=4, directory=tmp_path, name="9 bad")
    with pytest.raises(fa.ProblemError, match="no option"):
        fa.codegen("balance_qp", contacts=4, directory=tmp_path, wrong=1)


def test_smooth_cone_batch_proves_infeasibility_without_the_per_stance_path():
    # at Chen's μ = 0.05 the smooth cone asks 100 N of every foot: no sample is feasible
    c = fa.examples.chen_crawl("II", samples=20)
    fast = fa.solve_cycle(c, "smooth_cone")
    assert fast.backend == "fast" and not fast.extras["fallback"]
    assert np.all(fast.status == "infeasible")
    assert "Farkas" in fast.solutions[3].extras["certified"]
    ref = fa.solve_cycle(c, "smooth_cone", backend="cvxpy")
    assert np.all(ref.status == "infeasible")


def test_kkt_check_rejects_a_point_outside_its_bounds():
    """A solver may stop 'successfully' at a point that violates its rows (sqpmethod on an
    infeasible smooth cone returned a negative normal force): zero multipliers and zero
    stationarity must not certify it."""
    from forcealloc.formulations import _casadi as K

    val = np.array([[0.5, -0.2], [1.0, 1.0]])          # (rows, B): sample 1 breaks row 0's lb
    lb, ub = np.zeros((2, 2)), np.full((2, 2), np.inf)
    ok = K.kkt_ok(np.zeros((3, 2)), np.zeros((2, 2)), val, lb, ub, np.ones(2))
    assert list(ok) == [True, False]


def test_a_batch_answer_off_its_kkt_point_is_not_certified():
    from forcealloc.formulations import _casadi as K
    from forcealloc.formulations import balance_qp

    b = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(6, feet=4, seed=2))
    M = balance_qp.METHOD
    st, w, view, c, name, H = M._setup(b, "QPOASES", {})
    X = K.pack(view, w)
    XP = np.zeros((3 * b.m, b.B))
    lbx, ubx, lbg, ubg = K.bounds(view, st)
    with K.quiet(c):
        x, lg, lx, stat, rows, _ = (np.asarray(a) for a in c.mapped(b.B)(X, XP, lbx, ubx, lbg, ubg))
    assert K.certify(stat, rows, x, lg, lx, lbx, ubx, lbg, ubg).all()

    def check(x, lg):                      # the KKT residuals at another point, recomputed
        st2, rows2 = (np.asarray(a) for a in c.kkt.map(b.B)(x, X, XP, lg, lx))
        return K.certify(st2, rows2, x, lg, lx, lbx, ubx, lbg, ubg)

    assert check(x, lg).all()
    moved = x.copy()
    moved[2, 1] += 1e-3                                  # a normal force off its optimum
    flipped = lg.copy()
    flipped[0] = 1.0                                     # a multiplier on an inactive row
    assert list(check(moved, lg)) == [True, False] + [True] * 4
    assert not check(x, flipped).any()


def test_smooth_cone_barrier_with_ocs2s_force_weight_stays_nearer_the_cone():
    """The relaxed barrier lets forces leave the cone; weighed against ½ r‖G‖² with OCS2's
    r = 1e-3 (the default) it lets them leave it less than against ½‖G‖² (r = 1), on every
    stance where the weaker barrier leaves it (where neither does there is no order: a
    barrier rebalances the feet)."""
    binding = 0
    for seed in range(8):
        s = random_stance(seed, n=4, mu=(0.1, 0.2), torque=False, bounds=False)
        ocs2 = fa.solve(s, "smooth_cone", barrier=True)
        unit = fa.solve(s, "smooth_cone", barrier=True, force_weight=1.0)
        assert ocs2.status == unit.status == "optimal"
        out_ocs2, out_unit = (float(np.max(sol.friction_ratio / s.mu)) for sol in (ocs2, unit))
        if out_unit > 1.0:
            binding += 1
            assert out_ocs2 < out_unit, (seed, out_ocs2, out_unit)
    assert binding >= 4                # the comparison says something
