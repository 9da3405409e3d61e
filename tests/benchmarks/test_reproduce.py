"""`forcealloc reproduce` end to end (quick mode), and its verdicts."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    proc = subprocess.run([sys.executable, "-m", "forcealloc.cli", "reproduce", "--quick", "--jobs", "2",
                           "--no-progress", "--out", str(out)], capture_output=True, text=True, timeout=900)
    return proc, out


def test_reproduce_writes_figures_and_tables(run):
    proc, out = run
    assert proc.returncode == 0, proc.stderr
    assert len(list(out.glob("*.png"))) >= 4
    assert len(list(out.glob("*.csv"))) >= 2
    assert (out / "REPORT.md").exists()
    report = (out / "REPORT.md").read_text()
    assert "numpy" in report and "cpu" in report        # versions and machine recorded
    assert "Chen Fig. 8" in proc.stdout and "Jung–Baek Fig. 12" in proc.stdout


def test_every_verdict_has_the_paper_value_and_a_reason_when_it_deviates(run):
    _, out = run
    df = pd.read_csv(out / "verdicts.csv", keep_default_na=False)
    assert {"figure", "paper", "ours", "verdict", "reason"} <= set(df.columns)
    for fig in ["Chen Fig. 5", "Chen Fig. 6", "Chen Fig. 7", "Chen Fig. 8", "Chen Fig. 9",
                "Jung–Baek Fig. 6", "Jung–Baek Fig. 7", "Jung–Baek Fig. 8", "Jung–Baek Fig. 10",
                "Jung–Baek Fig. 11", "Jung–Baek Fig. 12"]:
        assert fig in set(df.figure), fig
    bad = df[df.verdict.isin(["deviates", "cannot match"])]
    assert (bad.reason.str.len() > 10).all(), bad[["figure", "quantity"]]
    # Chen's case II band is matched
    row = df[(df.figure == "Chen Fig. 8")].iloc[0]
    assert row.verdict == "matches"
    # Jung–Baek Fig. 12: our three numbers beside the paper's three
    f12 = df[df.figure == "Jung–Baek Fig. 12"]
    assert {"0.763", "0.537", "0.561"} <= set(f12.paper)


def test_worker_processes_change_nothing_but_measured_times(run, tmp_path):
    """``--jobs 2`` (the fixture: reproductions and the cross-method table's walkable-μ
    searches in worker processes, the table's timed solves afterwards) writes the verdicts,
    tables and report of one process; only solve times differ."""
    from forcealloc.benchmarks.reproduce import reproduce

    _, par = run
    only = ["cross-method", "Jung–Baek Fig. 6", "walkable-μ floor"]
    df, files = reproduce(tmp_path, quick=True, progress=False, only=only, jobs=1)
    pv = pd.read_csv(par / "verdicts.csv", keep_default_na=False)
    sv = pd.read_csv(tmp_path / "verdicts.csv", keep_default_na=False)
    pv = pv.merge(sv[["figure", "quantity"]]).reset_index(drop=True)   # the rows of `only`
    assert len(sv) >= 3
    pd.testing.assert_frame_equal(sv, pv)
    assert {p.name for p in files if p.suffix == ".png"} <= {p.name for p in par.glob("*.png")}
    for name in ["cross_method.csv", "jung_baek_fig6_actuator.csv"]:
        a, b = pd.read_csv(tmp_path / name), pd.read_csv(par / name)
        timed = [c for c in a.columns if c.startswith(("time_", "wall_"))]
        assert len(a) > 0
        pd.testing.assert_frame_equal(a.drop(columns=timed), b.drop(columns=timed))
    assert np.isfinite(pd.read_csv(par / "cross_method.csv")["time_median [µs]"]).all()


def test_a_failing_search_in_a_worker_fails_its_reproduction_not_the_run(tmp_path, monkeypatch):
    """A walkable-μ search that raises in a worker is searched again by the table, which then
    fails as one process would: that reproduction is reported as an error, the run goes on."""
    import forcealloc as fa
    from forcealloc import metrics
    from forcealloc.benchmarks.reproduce import reproduce

    real = metrics.walkable_mu

    def broken(cycle, method, **kw):
        if method == "jung_baek_opt":
            raise fa.SolverError("injected failure")
        return real(cycle, method, **kw)

    monkeypatch.setattr(metrics, "walkable_mu", broken)     # the workers fork with it
    monkeypatch.setattr(fa, "walkable_mu", broken)
    df, _ = reproduce(tmp_path, quick=True, progress=False, jobs=2,
                      only=["cross-method", "walkable-μ floor"])
    row = df[df.figure == "cross-method table"].iloc[0]
    assert row.verdict == "cannot match" and "SolverError: injected failure" in row.reason
    assert (df.figure == "Jung–Baek Fig. 12").any()            # the other reproduction ran


def test_fig10_best_alpha_is_the_plateau_not_a_round_off_argmin():
    """Jung–Baek's Fig. 10: the required μ is flat over a range of α (the worst sample is one
    α does not change); the verdict must read the whole plateau, so 1e-15 of round-off (a
    different compilation, another BLAS) cannot move the "best α" from 0.3 to 0.7."""
    from forcealloc.benchmarks.reproduce_jung_baek import _best_alpha

    mu = np.array([0.48, 0.41, 0.36] + [0.342468010517266] * 7 + [1.26])
    for noise in (0.0, 1e-16, -1e-16):
        g = pd.DataFrame({"alpha": np.round(np.linspace(0, 1, 11), 1),
                          "mu": mu * (1 + noise * np.arange(11))})
        best, lo, hi = _best_alpha(g)
        assert (lo, hi) == (0.3, 0.9) and best.mu == pytest.approx(0.342468010517266, rel=1e-12)
