"""Time per stance of the CasADi methods, batched vs one stance at a time, measured in one run.

``forcealloc bench`` (after the fast-path table) times :func:`forcealloc.solve_cycle` of
``balance_qp``, ``smooth_cone`` and ``min_torque`` on

* ``chen_crawl``: Chen's case II crawl, 200 samples, δ blend, at Chen's μ = 0.05;
* ``chen_crawl_mu0.8``: the same crawl at μ = 0.8 (``smooth_cone`` needs f_n ≥ √ε/μ of every
  foot, and is infeasible at μ = 0.05 everywhere; at 0.8 on the three-leg samples whose third
  foot carries nothing by equilibrium);
* ``jung_baek_wave``: Jung & Baek's hexapod at 1.6 m/s, β = 2/3, 240 samples;
* ``random4``: 1000 random level four-foot stances straight from arrays
  (``StanceBatch.from_arrays``).

``batched``: the whole sequence in one ``solve_cycle`` call (CasADi ``Function.map`` /
``mapaccum``, or the structured IPM for ``min_torque``), per-stance time = wall time of the
call / samples; ``first_us`` is the very first call (it builds and caches the CasADi
functions: a cost a user pays once per process and shape), ``median_us`` / ``p95_us`` are over
``repeats`` later calls.  ``per_stance``: ``backend="cvxpy"`` — every sample through
``fa.solve`` with the method's own solver (qpOASES, IPOPT), median over the samples.  The
array batch is built inside the timed call (``from_arrays`` included).  Rows record whether
both paths give the same statuses and forces (to 1e-6 of the largest force) and objectives
(``max_rel_objective_error``: where the minimiser is not unique the forces may differ while
the objectives agree, and the report says so), the samples the batch handed to the
per-stance path, and the machine.

Target (issue "CasADi formulations"; never asserted in tests): each method on a 200-sample
crawl in one batched call at ≤ 50 µs per stance.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import forcealloc as fa
from forcealloc._display import status_counts

from .harness import markdown, report_header, write_table
from .solve_time import _no_gc

METHODS = ["balance_qp", "smooth_cone", "min_torque"]
TARGET_US = 50.0


def sequences():
    """(name, a function making the sequence) of the benchmark (module docstring)."""
    yield "chen_crawl", lambda: fa.examples.chen_crawl("II", samples=200)
    yield "chen_crawl_mu0.8", lambda: fa.examples.chen_crawl("II", samples=200).with_mu(0.8)
    yield "jung_baek_wave", lambda: fa.examples.jung_baek_wave(samples=240)
    arrays = fa.examples.random_arrays(1000, feet=4, seed=0)
    yield "random4", lambda: fa.StanceBatch.from_arrays(**arrays)


def run(repeats: int = 5, progress: bool = True):
    """The long-form table: one row per sequence and method."""
    import pandas as pd

    from forcealloc._progress import Progress

    rows = []
    fa.clear_caches()
    seqs = list(sequences())
    bar = Progress(len(seqs) * len(METHODS), "bench casadi", progress)
    for seq, make in seqs:
        for m in METHODS:
            t0 = time.perf_counter()
            cyc = make()
            first = fa.solve_cycle(cyc, m)
            first_us = 1e6 * (time.perf_counter() - t0) / len(first)
            times = []
            with _no_gc():
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    fast = fa.solve_cycle(make() if seq == "random4" else cyc, m)
                    times.append((time.perf_counter() - t0) / len(fast))
            with _no_gc():
                ref = fa.solve_cycle(cyc, m, backend="cvxpy")
            cv = np.asarray(ref.wall_time, dtype=float)
            ok = (ref.status == "optimal") & (fast.status == "optimal")
            scale = float(np.nanmax(np.abs(ref.forces[ok]))) if ok.any() else 1.0
            err = float(np.nanmax(np.abs(ref.forces[ok] - fast.forces[ok]))) / scale if ok.any() else 0.0
            # where the minimiser is not unique (min_torque on legs with singular torque maps)
            # the forces may differ while the objectives agree: both numbers are reported
            obj_scale = float(np.nanmax(np.abs(ref.objective[ok]))) if ok.any() else 1.0
            obj_err = (float(np.nanmax(np.abs(ref.objective[ok] - fast.objective[ok])))
                       / max(obj_scale, 1e-300) if ok.any() else 0.0)
            t = 1e6 * np.array(times)
            rows.append({"sequence": seq, "samples": len(fast), "method": m,
                         "solver": ", ".join(sorted(set(map(str, fast.solvers)))),
                         "first_us": first_us, "median_us": float(np.median(t)),
                         "p95_us": float(np.percentile(t, 95)),
                         "per_stance_us": 1e6 * float(np.median(cv)),
                         "ratio": float(np.median(cv) * 1e6 / np.median(t)),
                         "statuses_agree": bool(np.all(ref.status == fast.status)),
                         "max_rel_error": err, "max_rel_objective_error": obj_err,
                         "fallback": len(fast.extras.get("fallback", [])),
                         "statuses": status_counts(fast.status)})
            r = rows[-1]
            bar.step(f"{seq} {m}: batched {r['median_us']:.1f} us, per stance "
                     f"{r['per_stance_us']:.1f} us, x{r['ratio']:.1f} ({r['statuses']})")
    bar.close()
    return pd.DataFrame(rows)


def write(df, out: str | Path = "benchmarks/results") -> list[Path]:
    """casadi_methods.csv / .md and CASADI.md (the target lines and the machine)."""
    out = Path(out)
    files = write_table(df, out, "casadi_methods")
    lines = report_header("The CasADi methods: one batched call vs one stance at a time",
                          "benchmarks/casadi_methods.py") + [
             f"## Target: ≤ {TARGET_US:g} µs per stance on a 200-sample crawl, one batched call", ""]
    for r in df[df.sequence.str.startswith("chen_crawl")].itertuples():
        verdict = "meets" if r.median_us <= TARGET_US else "misses"
        lines.append(f"- {r.method} on {r.sequence}: {r.median_us:.1f} µs per stance ({verdict}), "
                     f"×{r.ratio:.1f} faster than per stance, statuses agree: {r.statuses_agree}, "
                     f"max relative force error {r.max_rel_error:.1e}; {r.statuses}"
                     + (f"; {r.fallback} samples on the per-stance path" if r.fallback else ""))
    loose = df[(df.max_rel_error > 1e-6) & (df.max_rel_objective_error <= 1e-9)]
    if len(loose):
        lines += ["", "Forces that differ while the objectives agree (to 1e-9) are two minimisers "
                  "of a problem whose minimiser is not unique, not an error: "
                  + "; ".join(f"{r.method} on {r.sequence} (forces {r.max_rel_error:.1e}, "
                              f"objectives {r.max_rel_objective_error:.1e})"
                              for r in loose.itertuples())
                  + " — min_torque's module: a leg whose torque map is singular leaves its force "
                    "free along the null direction."]
    lines += ["", "## Table", "", markdown(df), ""]
    rep = out / "CASADI.md"
    rep.write_text("\n".join(lines))
    return files + [rep]
