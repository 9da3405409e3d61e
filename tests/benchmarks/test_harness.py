"""The benchmark harness: long-form table, summary, report with versions and CPU."""

from __future__ import annotations

import numpy as np

import forcealloc as fa
from forcealloc.benchmarks import harness


def test_run_summarize_and_report(tmp_path):
    cycles = [("chen_II", fa.examples.chen_crawl("II", samples=20)),
              ("stances", list(fa.examples.chen_crawl("I", samples=20).stances)[:5])]
    long = harness.run(cycles, methods=["socp_cone", "qp_pyramid"],
                       solvers={"qp_pyramid": ["CLARABEL", "OSQP"]})
    # one row per (cycle, method, solver, sample, foot in contact)
    per_cycle_feet = int(cycles[0][1].support.sum()) + sum(s.n for s in cycles[1][1])
    assert len(long) == per_cycle_feet * 3
    assert {"cycle", "method", "solver", "sample", "leg", "fx", "fz", "status", "solve_time"} <= set(long.columns)
    summary = harness.summarize(long)
    assert len(summary) == 2 * 3
    from forcealloc.metrics import METRICS

    assert [m.name for m in METRICS if m.name in summary.columns] == \
        [m.name for m in METRICS if m.scope == "cycle"] + ["time_median", "time_p95", "time_max",
                                                           "wall_median", "wall_p95", "wall_max"]
    osqp = summary[(summary.method == "qp_pyramid") & (summary.solver_requested == "OSQP")]
    clar = summary[(summary.method == "qp_pyramid") & (summary.solver_requested == "CLARABEL")]
    assert np.allclose(osqp.required_mu.values, clar.required_mu.values, atol=1e-5, equal_nan=True)
    assert (osqp.solved.values == clar.solved.values).all()
    # the summary's metrics are cycle_metrics of the same solves
    direct = fa.cycle_metrics(fa.solve_cycle(cycles[0][1], "socp_cone"))
    row = summary[(summary.cycle == "chen_II") & (summary.method == "socp_cone")].iloc[0]
    assert row.required_mu == direct["required_mu"] and row.solved == direct["solved"]
    files = harness.write_report(long, tmp_path)
    report = (tmp_path / "harness.md").read_text()
    assert "cvxpy" in report and "cpu" in report and "| cycle |" in report
    assert all(f.exists() for f in files)


def test_builtin_cycles_are_an_iterable_test_set():
    names = [n for n, _ in harness.builtin_cycles(quick=True)]
    assert names[:2] == ["chen_crawl_I", "chen_crawl_II"] and len(names) == 4
