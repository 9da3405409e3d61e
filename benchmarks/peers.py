"""forcealloc beside the QP/SOCP solvers a user would pick instead: ``forcealloc bench --peers``.

The same problems — :func:`forcealloc.examples.random_arrays`: random level stances of one
structure, μ ∈ [0.5, 1], 0 ≤ f_n ≤ 600 N, random 3 × 3 torque maps with limits 60–120 N·m —
solved in one run by

* **forcealloc**: ``fa.solve_cycle(fa.StanceBatch.from_arrays(**arrays), method,
  continuity="none")`` — validation, packing, the batched solve, the checks;
* **DAQP** (``daqp.solve``, a direct loop), **CasADi** ``conic('daqp').map(B)``, **quadprog**,
  **OSQP** and **Clarabel** (one workspace, updated per stance), **QOCO** (one workspace,
  updated per stance; SOCP) — whatever of them is installed (``pip install -e ".[bench]"``).

Problems (physical units, forces G ∈ ℝ^{3m}): ``qp_pyramid``: min ½‖G‖² s.t. A G = −W,
pyramid ±f_x, ±f_y ≤ (μ/√2) f_z, 0 ≤ f_z ≤ 600, ±T G ≤ τ; ``socp_cone``: the cone
‖(f_x, f_y)‖ ≤ μ f_z instead of the pyramid; ``lp_pyramid``: max s with s added to the
pyramid rows (Cheng & Orin's margin), the other rows as above.

Each time is per stance and from **raw arrays**: everything from the arrays to forces is
inside the timing (for the peers: building their matrices from the arrays, vectorised
numpy over the batch, plus what each needs per stance — CSC matrices, settings —, then the
loop); ``packed`` times the solve alone on prebuilt data.  Median of ``repeats`` calls, GC
off; the first call of each is untimed (imports, JIT caches, workspace creation).  Forces
are compared with ours (max |ΔG| / max |G|, and statuses); the LP compares the margin.
``fresh`` (ours) = the first timed call on arrays never solved before (the median over
``FRESH_SETS`` such sets of the same distribution) / the median of repeated calls.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import time
from pathlib import Path

import numpy as np

import forcealloc as fa

from .harness import markdown, report_header, write_table
from .solve_time import _no_gc

PROBLEMS = ("qp_pyramid", "socp_cone", "lp_pyramid")
#: Sets of never-solved arrays whose first calls give the "fresh" time (their median).
FRESH_SETS = 3
SQRT2 = math.sqrt(2.0)


# --- the peers' matrices, from the raw arrays (vectorised numpy, as a user would) ----------
def dense(arrays: dict, problem: str) -> dict:
    """(B, …) matrices of the problems over x = G (3m) (+ s for the LP), level ground."""
    P, mu, W = arrays["positions"], arrays["mu"], arrays["load"]
    B, m = P.shape[:2]
    n = 3 * m + (problem == "lp_pyramid")
    A = np.zeros((B, 6, m, 3))
    for k in range(3):
        A[:, k, :, k] = 1.0
    x, y, z = P[..., 0], P[..., 1], P[..., 2]
    A[:, 3, :, 1], A[:, 3, :, 2] = -z, y
    A[:, 4, :, 0], A[:, 4, :, 2] = z, -x
    A[:, 5, :, 0], A[:, 5, :, 1] = -y, x
    A = A.reshape(B, 6, 3 * m)
    rows, h = [], []

    def add(block, rhs):                      # block (B, r, m, 3) → rows over G
        rows.append(block.reshape(B, block.shape[1], 3 * m))
        h.append(rhs)

    eye = np.eye(m)
    if problem != "socp_cone":
        for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
            Vb = np.zeros((B, m, m, 3))
            Vb[:, :, :, axis] = sign * eye
            Vb[:, :, :, 2] = -(mu / SQRT2)[:, :, None] * eye
            add(Vb, np.zeros((B, m)))
    lo = np.zeros((B, m, m, 3))
    lo[..., 2] = -eye
    add(lo, np.zeros((B, m)))
    add(-lo, np.broadcast_to(arrays["fz_max"], (B, m)).astype(float))
    if "torque_map" in arrays:
        T, tau = arrays["torque_map"], arrays["tau_max"]           # (B, m, k, 3), (B, m, k)
        k = T.shape[2]
        Tb = np.zeros((B, m, k, m, 3))
        Tb[:, np.arange(m), :, np.arange(m)] = np.moveaxis(T, 1, 0)
        Tb = Tb.reshape(B, m * k, m, 3)
        add(Tb, tau.reshape(B, -1))
        add(-Tb, tau.reshape(B, -1))
    G = np.concatenate(rows, axis=1)
    hv = np.concatenate(h, axis=1)
    if problem == "lp_pyramid":
        G = np.concatenate([G, np.zeros((B, G.shape[1], 1))], axis=2)
        G[:, :4 * m, -1] = 1.0                                      # pyramid rows + s ≤ 0
        A = np.concatenate([A, np.zeros((B, 6, 1))], axis=2)
    out = {"A": A, "b": -W, "G": G, "h": hv, "n": n, "m": m, "B": B}
    if problem == "socp_cone":                # Q³ blocks h − G x ∈ Q³: (μ f_z, f_x, f_y)
        C = np.zeros((B, m, 3, m, 3))
        C[:, np.arange(m), 0, np.arange(m), 2] = -mu
        C[:, np.arange(m), 1, np.arange(m), 0] = -1.0
        C[:, np.arange(m), 2, np.arange(m), 1] = -1.0
        out["Gc"] = C.reshape(B, 3 * m, 3 * m)
    return out


# --- one function per peer: (forces (B, m, 3), ok (B,)) ------------------------------------
def _daqp(d, problem):
    import daqp

    B, n, m = d["B"], d["n"], d["m"]
    H = np.eye(n) if problem != "lp_pyramid" else np.zeros((n, n))
    f = np.zeros(n)
    if problem == "lp_pyramid":
        f[-1] = -1.0
    R = d["G"].shape[1]
    Acat = np.ascontiguousarray(np.concatenate([d["A"], d["G"]], axis=1))
    bu = np.ascontiguousarray(np.concatenate([d["b"], d["h"]], axis=1))
    bl = np.concatenate([d["b"], np.full((B, R), -1e30)], axis=1)
    if problem == "lp_pyramid":
        bl[:, 6 + 4 * m:] = -1e30
    sense = np.concatenate([np.full(6, 5), np.zeros(R)]).astype(np.int32)
    X = np.full((B, n), np.nan)
    ok = np.zeros(B, bool)
    for i in range(B):
        x, _, flag, _ = daqp.solve(H, f, Acat[i], bu[i], bl[i], sense)
        ok[i] = flag == 1
        X[i] = x
    return X, ok


def _casadi_daqp(d, problem):
    import casadi as ca

    B, n = d["B"], d["n"]
    R = d["G"].shape[1]
    Acat = np.concatenate([d["A"], d["G"]], axis=1)                 # (B, 6 + R, n)
    H = ca.DM.eye(n)
    S = ca.conic("S", "daqp", {"h": H.sparsity(), "a": ca.Sparsity.dense(6 + R, n)},
                 {"error_on_fail": False})
    Sm = S.map(B)
    lba = np.concatenate([d["b"], np.full((B, R), -np.inf)], axis=1)
    uba = np.concatenate([d["b"], d["h"]], axis=1)
    a = np.concatenate(list(Acat), axis=1) if B else np.zeros((6 + R, 0))   # horizcat
    sol = Sm(h=ca.repmat(H, 1, B), g=np.zeros((n, B)), a=ca.DM(a), lba=lba.T, uba=uba.T)
    X = np.array(sol["x"]).T
    return X, np.all(np.isfinite(X), axis=1)


def _quadprog(d, problem):
    import quadprog

    B, n = d["B"], d["n"]
    H = np.eye(n)
    X = np.full((B, n), np.nan)
    ok = np.zeros(B, bool)
    for i in range(B):
        C = np.concatenate([d["A"][i], -d["G"][i]], axis=0).T
        bvec = np.concatenate([d["b"][i], -d["h"][i]])
        try:
            X[i] = quadprog.solve_qp(H, np.zeros(n), C, bvec, meq=6)[0]
            ok[i] = True
        except ValueError:
            pass
    return X, ok


def _csc_pattern(M):
    import scipy.sparse as sp

    return sp.csc_matrix(np.where(np.abs(M).max(axis=0) > 0, 1.0, 0.0))


def _osqp(d, problem):
    import osqp
    import scipy.sparse as sp

    B, n = d["B"], d["n"]
    R = d["G"].shape[1]
    Acat = np.concatenate([d["A"], d["G"]], axis=1)
    pat = _csc_pattern(Acat)
    rows, cols = pat.nonzero()
    order = np.lexsort((rows, cols))                               # CSC order of the values
    rows, cols = rows[order], cols[order]
    l = np.concatenate([d["b"], np.full((B, R), -np.inf)], axis=1)
    u = np.concatenate([d["b"], d["h"]], axis=1)
    solver = osqp.OSQP()
    A0 = sp.csc_matrix((Acat[0][rows, cols], (rows, cols)), shape=pat.shape)
    solver.setup(sp.identity(n, format="csc"), np.zeros(n), A0, l[0], u[0], verbose=False,
                 eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=20000)
    X = np.full((B, n), np.nan)
    ok = np.zeros(B, bool)
    for i in range(B):
        solver.update(Ax=Acat[i][rows, cols], l=l[i], u=u[i])
        r = solver.solve()
        ok[i] = r.info.status_val == 1
        X[i] = r.x
    return X, ok


def _clarabel(d, problem):
    import clarabel
    import scipy.sparse as sp

    B, n = d["B"], d["n"]
    R = d["G"].shape[1]
    soc = problem == "socp_cone"
    Gfull = np.concatenate([d["A"], d["G"]] + ([d["Gc"]] if soc else []), axis=1)
    hfull = np.concatenate([d["b"], d["h"]] + ([np.zeros((B, 3 * d["m"]))] if soc else []), axis=1)
    pat = _csc_pattern(Gfull)
    rows, cols = pat.nonzero()
    order = np.lexsort((rows, cols))
    rows, cols = rows[order], cols[order]
    cones = [clarabel.ZeroConeT(6), clarabel.NonnegativeConeT(R)]
    if soc:
        cones += [clarabel.SecondOrderConeT(3)] * d["m"]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-9
    Pm = sp.triu(sp.identity(n, format="csc")).tocsc()
    X = np.full((B, n), np.nan)
    ok = np.zeros(B, bool)
    solver = None
    for i in range(B):
        Ai = sp.csc_matrix((Gfull[i][rows, cols], (rows, cols)), shape=pat.shape)
        if solver is None:
            solver = clarabel.DefaultSolver(Pm, np.zeros(n), Ai, hfull[i], cones, settings)
        else:
            solver.update(A=Gfull[i][rows, cols], b=hfull[i])
        r = solver.solve()
        ok[i] = str(r.status) == "Solved"
        X[i] = np.asarray(r.x)
    return X, ok


def _qoco(d, problem):
    import qoco
    import scipy.sparse as sp

    B, n, m = d["B"], d["n"], d["m"]
    soc = problem == "socp_cone"
    Gfull = np.concatenate([d["G"]] + ([d["Gc"]] if soc else []), axis=1)
    hfull = np.concatenate([d["h"]] + ([np.zeros((B, 3 * m))] if soc else []), axis=1)
    l, nsoc = d["G"].shape[1], (m if soc else 0)
    q = np.full(nsoc, 3, dtype=np.int64) if soc else np.zeros(0, dtype=np.int64)
    patG, patA = _csc_pattern(Gfull), _csc_pattern(d["A"])
    rg, cg = patG.nonzero()
    og = np.lexsort((rg, cg))
    rg, cg = rg[og], cg[og]
    ra, ca_ = patA.nonzero()
    oa = np.lexsort((ra, ca_))
    ra, ca_ = ra[oa], ca_[oa]
    Pm = sp.triu(sp.identity(n, format="csc")).tocsc()
    X = np.full((B, n), np.nan)
    ok = np.zeros(B, bool)
    solver = None
    for i in range(B):
        if solver is None:
            solver = qoco.QOCO()
            solver.setup(n, Gfull.shape[1], 6, Pm, np.zeros(n),
                         sp.csc_matrix((d["A"][i][ra, ca_], (ra, ca_)), shape=patA.shape), d["b"][i],
                         sp.csc_matrix((Gfull[i][rg, cg], (rg, cg)), shape=patG.shape), hfull[i],
                         l, nsoc, q, verbose=False, abstol=1e-9, reltol=1e-9)
        else:
            solver.update_matrix_data(A=d["A"][i][ra, ca_], G=Gfull[i][rg, cg])
            solver.update_vector_data(b=d["b"][i], h=hfull[i])
        r = solver.solve()
        ok[i] = r.status == "QOCO_SOLVED"
        X[i] = r.x
    return X, ok


PEERS = {
    # name: (module, function, problems it solves)
    "DAQP loop": ("daqp", _daqp, ("qp_pyramid", "lp_pyramid")),
    "CasADi daqp map": ("casadi", _casadi_daqp, ("qp_pyramid",)),
    "quadprog": ("quadprog", _quadprog, ("qp_pyramid",)),
    "OSQP (workspace)": ("osqp", _osqp, ("qp_pyramid",)),
    "Clarabel (workspace)": ("clarabel", _clarabel, ("qp_pyramid", "socp_cone")),
    "QOCO (workspace)": ("qoco", _qoco, ("qp_pyramid", "socp_cone")),
}


def available() -> dict:
    """The peers whose package is installed."""
    out = {}
    for name, (mod, fn, probs) in PEERS.items():
        try:
            importlib.import_module(mod)
        except ImportError:
            continue
        out[name] = (fn, probs)
    return out


def _ours(arrays, problem):
    batch = fa.StanceBatch.from_arrays(**arrays)
    cs = fa.solve_cycle(batch, problem, continuity="none")
    return cs


def _warm_second_tries(problem: str, m: int) -> None:
    """Load the kernels of the paths a few stances take (the dense IPM and its polish), which
    a warm-up set need not have touched: their first load is a cost of the process, not of
    a fresh sequence."""
    from forcealloc.conic import dispatch

    friction, objective = {"qp_pyramid": ("pyramid", "quad"), "socp_cone": ("cone", "quad"),
                           "lp_pyramid": ("pyramid", "margin")}[problem]
    batch = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(4, feet=m, seed=99))
    dispatch._solve_reduced(batch, friction, objective, {})


def _timed(fn, repeats):
    times, out = [], None
    with _no_gc():
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
    return np.array(times), out


@contextlib.contextmanager
def _simplex_off(off: bool = True):
    """The LP on its interior-point path alone (the compact-dual simplex switched off: the
    dispatcher's settings for this block, :func:`forcealloc.conic.dispatch.using`)."""
    from forcealloc.conic import dispatch

    with dispatch.using(simplex_max_feet=0) if off else contextlib.nullcontext():
        yield


def _ipm_path_row(arrays, problem, repeats) -> dict:
    """Our LP on its interior-point path alone: the path whose cost per stance is linear in
    m, for the scaling comparison."""
    with _simplex_off():
        _ours(arrays, problem)
        t_raw, _ = _timed(lambda: _ours(arrays, problem), repeats)
    B = len(arrays["load"])
    return {"solver": "forcealloc (IPM path)", "raw_us": 1e6 * np.median(t_raw) / B,
            "packed_us": np.nan, "max_force_diff": np.nan, "statuses_agree": True,
            "fresh_over_repeated": np.nan, "fallback": 0}


def measure(problem: str, m: int, B: int, *, repeats: int = 5, peers=None, seed: int = 0) -> list:
    """Rows of the long-form table for one (problem, m, B)."""
    arrays = fa.examples.random_arrays(B, feet=m, seed=seed)
    # warm-up on other stances of the same size: JIT caches and every code path (the dense
    # second try, the polish) loaded, so that "fresh" measures new stances, not a new process
    _ours(fa.examples.random_arrays(B, feet=m, seed=seed + 1), problem)
    _warm_second_tries(problem, m)
    # "fresh": the first call on arrays never solved before — on FRESH_SETS such sets (one
    # timed call each, the median taken: one call alone moved by ±40 % on these shared cores)
    fresh_t = [_timed(lambda: _ours(a, problem), 1)[0][0]
               for a in [arrays] + [fa.examples.random_arrays(B, feet=m, seed=seed + 100 + k)
                                    for k in range(FRESH_SETS - 1)]]
    t_raw, ref = _timed(lambda: _ours(arrays, problem), repeats)
    batch = fa.StanceBatch.from_arrays(**arrays)
    t_packed, _ = _timed(lambda: fa.solve_cycle(batch, problem, continuity="none"), repeats)
    ok_ref = ref.status == "optimal"
    F = ref.forces
    scale = float(np.nanmax(np.abs(F[ok_ref]))) if ok_ref.any() else 1.0
    base = {"problem": problem, "m": m, "B": B}
    rows = [{**base, "solver": "forcealloc", "raw_us": 1e6 * np.median(t_raw) / B,
             "packed_us": 1e6 * np.median(t_packed) / B, "max_force_diff": 0.0,
             "statuses_agree": True,
             "fresh_over_repeated": float(np.median(fresh_t) / np.median(t_raw)),
             "fallback": len(ref.extras.get("fallback", []))}]
    if problem == "lp_pyramid":
        rows.append({**base, **_ipm_path_row(arrays, problem, repeats)})
    for name, (fn, probs) in (peers if peers is not None else available()).items():
        if problem not in probs:
            continue
        d = dense(arrays, problem)
        fn(dense(fa.examples.random_arrays(2, feet=m, seed=seed + 2), problem), problem)  # warm
        t_r, (X, ok) = _timed(lambda: fn(dense(arrays, problem), problem), repeats)
        t_p, _ = _timed(lambda: fn(d, problem), repeats)
        Fp = X[:, :3 * m].reshape(B, m, 3)
        both = ok & ok_ref
        if problem == "lp_pyramid":
            diff = float(np.max(np.abs(X[both, -1] - ref.objective[both]), initial=0.0)) / scale
        else:
            diff = float(np.nanmax(np.abs(Fp[both] - F[both]), initial=0.0)) / scale
        rows.append({**base, "solver": name, "raw_us": 1e6 * np.median(t_r) / B,
                     "packed_us": 1e6 * np.median(t_p) / B, "max_force_diff": diff,
                     "statuses_agree": bool(np.all(ok == ok_ref)), "fresh_over_repeated": np.nan,
                     "fallback": 0})
    return rows


#: Solver label of the scaling rows timed with the sizes interleaved (:func:`interleaved`).
INTERLEAVED = "forcealloc (sizes interleaved)"


def interleaved(problem: str, feet=(4, 16), B: int = 1000, *, rounds: int = 9, seed: int = 0,
                ipm_path: bool = False) -> list:
    """Our raw-array time per stance at each m of ``feet``, timed in ``rounds`` rounds that
    each time every m once, one after the other (medians over the rounds): the load of a
    shared machine comes in phases of seconds to minutes, which the rows of :func:`measure`
    — timed minutes apart — do not share, so their ratio can be off by 2× either way; here
    every size sees the same phases.  ``ipm_path``: the LP with the simplex switched off."""
    sets = {m: fa.examples.random_arrays(B, feet=m, seed=seed) for m in feet}
    with _simplex_off(ipm_path):
        for m in feet:                                   # warm: kernels, second tries
            _ours(fa.examples.random_arrays(B, feet=m, seed=seed + 1), problem)
            _warm_second_tries(problem, m)
        times = {m: [] for m in feet}
        with _no_gc():                                   # one collection before, none inside
            for _ in range(rounds):
                for m in feet:
                    t0 = time.perf_counter()
                    _ours(sets[m], problem)
                    times[m].append(time.perf_counter() - t0)
    label = INTERLEAVED + (" IPM path" if ipm_path else "")
    return [{"problem": problem, "m": m, "B": B, "solver": label,
             "raw_us": 1e6 * float(np.median(times[m])) / B, "packed_us": np.nan,
             "max_force_diff": np.nan, "statuses_agree": True, "fresh_over_repeated": np.nan,
             "fallback": 0} for m in feet]


def run(*, feet=(4, 6, 8, 16, 32), batches=(10, 100, 1000, 10000), B: int = 1000,
        repeats: int = 5, progress: bool = True):
    """The long-form table: every problem at m = 4 and 8 (B stances) with every peer; then
    scaling in m (B stances) and in B (4 feet) for forcealloc and the best peers."""
    import pandas as pd

    rows = []
    peers = available()
    todo = [(p, m, B, peers) for p in PROBLEMS for m in sorted(set(feet) | {4, 8})]
    todo += [(p, 4, b, peers) for p in PROBLEMS for b in batches if b != B]
    from forcealloc._progress import Progress

    bar = Progress(len(todo), "bench peers", progress)
    for p, m, b, pe in todo:
        if m > 8:                   # the slow peers do not scale: the best of each kind only
            pe = {k: v for k, v in pe.items() if k in ("DAQP loop", "QOCO (workspace)", "Clarabel (workspace)")}
        if b > 1000:
            pe = {k: v for k, v in pe.items() if k in ("DAQP loop", "QOCO (workspace)")}
        r = measure(p, m, b, repeats=repeats, peers=pe)
        rows += r
        bar.step(f"{p} m={m} B={b}: " + ", ".join(f"{x['solver']} {x['raw_us']:.1f}" for x in r))
    bar.close()
    if {4, 16} <= set(feet):                 # the linear-scaling target, sizes interleaved
        for p in PROBLEMS:
            rows += interleaved(p, (4, 16), B)
            if p == "lp_pyramid":
                rows += interleaved(p, (4, 16), B, ipm_path=True)
    return pd.DataFrame(rows)


def _best_peer(df, problem, m, B):
    sub = df[(df.problem == problem) & (df.m == m) & (df.B == B) & ~df.solver.str.startswith("forcealloc")]
    sub = sub[sub.statuses_agree & (sub.max_force_diff <= 1e-4)]
    return None if sub.empty else sub.loc[sub.raw_us.idxmin()]


def write(df, out: str | Path = "benchmarks/results") -> list[Path]:
    """PEERS.md, peers.csv / peers.md (qpbenchmark style: one long-form table + a report)."""
    out = Path(out)
    files = write_table(df, out, "peers")
    import importlib.metadata as md

    vers = []
    for pkg in ("daqp", "casadi", "quadprog", "osqp", "clarabel", "qoco", "numba", "numpy"):
        try:
            vers.append(f"{pkg} {md.version(pkg)}")
        except md.PackageNotFoundError:
            pass
    ours = df[df.solver == "forcealloc"].set_index(["problem", "m", "B"])
    lines = report_header("forcealloc beside the solvers a user would pick", "benchmarks/peers.py",
                          "forcealloc bench --peers", "what is timed; times are µs per stance, from raw "
                          "arrays unless marked packed", [f"- versions: {', '.join(vers)}"]) + [
        "## Targets", ""]
    B = int(df.B.mode()[0])
    targets = {"qp_pyramid": "DAQP loop", "lp_pyramid": "DAQP loop", "socp_cone": "QOCO (workspace)"}
    for p, peer in targets.items():
        for m in (4, 8):
            sub = df[(df.problem == p) & (df.m == m) & (df.B == B) & (df.solver == peer)]
            if sub.empty or (p, m, B) not in ours.index:
                lines.append(f"- {p}, {m} feet: {peer} not measured (not installed)")
                continue
            mine, theirs = ours.loc[(p, m, B), "raw_us"], float(sub.raw_us.iloc[0])
            lines.append(f"- {p}, {m} feet, from raw arrays: forcealloc {mine:.1f} µs vs {peer} "
                         f"{theirs:.1f} µs — ×{theirs / mine:.2f} ({'meets' if mine <= theirs else 'misses'} "
                         "'no slower')")
    def ratio(solver, p):
        sub = df[(df.problem == p) & (df.B == B) & (df.solver == solver)].set_index("m").raw_us
        return float(sub[16] / sub[4]) if {4, 16} <= set(sub.index) else None

    for p in PROBLEMS:
        table, inter = ratio("forcealloc", p), ratio(INTERLEAVED, p)
        if table is None:
            continue
        r = inter if inter is not None else table
        how = (f"timed with the sizes interleaved; the table's rows, timed minutes apart, give "
               f"{table:.2f}" if inter is not None else "from the table's rows")
        lines.append(f"- {p}: 16 feet / 4 feet = {r:.2f} ({'meets' if r <= 5 else 'misses'} ≤ 5; {how})")
        ipm = ratio(INTERLEAVED + " IPM path", p) or ratio("forcealloc (IPM path)", p)
        if ipm is not None:
            lines.append(f"  - its interior-point path alone (up to five feet the compact-dual "
                         f"simplex answers): 16 feet / 4 feet = {ipm:.2f}")
    fr = ours.reset_index()
    fr = fr[fr.B == B]
    lines.append(f"- fresh sequence / repeated: at most {fr.fresh_over_repeated.max():.2f} "
                 f"({'meets' if fr.fresh_over_repeated.max() <= 1.5 else 'misses'} ≤ 1.5)")
    for p, goal in (("qp_pyramid", 3.0), ("socp_cone", 6.0)):
        if (p, 4, B) in ours.index:
            v = ours.loc[(p, 4, B), "raw_us"]
            lines.append(f"- stretch: {p} at 4 feet {v:.1f} µs ({'meets' if v <= goal else 'misses'} "
                         f"≤ {goal:g} µs)")
    lines += ["", "## Best peer per problem (raw arrays)", ""]
    for p in PROBLEMS:
        for m in sorted(df[df.B == B].m.unique()):
            bp = _best_peer(df, p, m, B)
            if (p, m, B) in ours.index and bp is not None:
                lines.append(f"- {p}, m = {m}: forcealloc {ours.loc[(p, m, B), 'raw_us']:.1f} µs, "
                             f"{bp.solver} {bp.raw_us:.1f} µs")
    lines += ["", "## Table", "", markdown(df), ""]
    rep = out / "PEERS.md"
    rep.write_text("\n".join(lines))
    return files + [rep]


def main(argv=None) -> int:
    """``python -m forcealloc.benchmarks.peers``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/results")
    args = ap.parse_args(argv)
    df = run(repeats=args.repeats)
    for f in write(df, args.out):
        print("wrote", f)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
