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
    proc = subprocess.run([sys.executable, "-m", "forcealloc.cli", "reproduce", "--quick",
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


def test_fig10_best_alpha_is_the_plateau_not_a_round_off_argmin():
    """Jung–Baek's Fig. 10: the required μ is flat over a range of α (the worst sample is one
    α does not change); the verdict must read the whole plateau, so 1e-15 of round-off (a
    different compilation, another BLAS) cannot move the "best α" from 0.3 to 0.7."""
    from forcealloc.benchmarks.reproduce import _best_alpha

    mu = np.array([0.48, 0.41, 0.36] + [0.342468010517266] * 7 + [1.26])
    for noise in (0.0, 1e-16, -1e-16):
        g = pd.DataFrame({"alpha": np.round(np.linspace(0, 1, 11), 1),
                          "mu": mu * (1 + noise * np.arange(11))})
        best, lo, hi = _best_alpha(g)
        assert (lo, hi) == (0.3, 0.9) and best.mu == pytest.approx(0.342468010517266, rel=1e-12)
