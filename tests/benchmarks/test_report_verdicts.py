"""The reproduction report's verdicts follow their stated criteria: the committed REPORT.md
and verdicts.csv read back, every row checked against its criterion and its number."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pandas as pd
import pytest

from forcealloc.benchmarks.reproduce_common import TOLERANCE_VERDICTS, by_tolerance

ROOT = Path(__file__).resolve().parents[2]
REP = ROOT / "benchmarks" / "results" / "reproduce"
VERDICTS = {"matches", "close", "deviates", "partial match", "cannot match", "table", "study"}


@pytest.fixture(scope="module")
def table():
    return pd.read_csv(REP / "verdicts.csv", keep_default_na=False,
                       na_values={"paper_value": ["", "nan"], "our_value": ["", "nan"],
                                  "rtol": ["", "nan"]})


def test_by_tolerance_decides_as_its_docstring_says():
    assert by_tolerance(0.504, 0.5, 0.01) == "matches"
    assert by_tolerance(0.508, 0.5, 0.01) == "close"
    assert by_tolerance(0.52, 0.5, 0.01) == "deviates"
    assert by_tolerance(math.inf, 0.5, 0.01) == "deviates"
    assert by_tolerance(419.0, 500.0, 0.05) == "deviates"


def test_every_row_has_a_criterion_and_a_known_verdict(table):
    for r in table.itertuples():
        assert r.verdict in VERDICTS, (r.figure, r.verdict)
        if r.verdict not in ("table", "study"):
            assert r.criterion.strip(), f"{r.figure} / {r.quantity}: no criterion"


def test_rows_with_a_tolerance_have_the_verdict_their_numbers_give(table):
    tol = table[pd.to_numeric(table.rtol, errors="coerce").notna()]
    assert len(tol) >= 8                      # Fig. 6, Fig. 7, Fig. 12's six walkable μ, ...
    for r in tol.itertuples():
        rtol, paper, ours = float(r.rtol), float(r.paper_value), float(r.our_value)
        assert r.verdict in TOLERANCE_VERDICTS
        assert r.verdict == by_tolerance(ours, paper, rtol), (r.figure, r.quantity)
        assert 0 < rtol <= 0.05, "no band wider than a figure's reading precision"
        assert f"{100 * rtol:g} %" in r.criterion
        shown = [float(x) for x in re.findall(r"-?\d+\.?\d*", r.ours)]
        if math.isfinite(ours):               # the number shown is the number judged
            assert any(abs(x - ours) <= 0.006 * max(1.0, abs(ours)) for x in shown), (r.ours, ours)


def test_report_md_shows_each_rows_verdict_and_criterion(table):
    text = (REP / "REPORT.md").read_text()
    lines = [ln for ln in text.splitlines() if ln.startswith("| ") and not ln.startswith("| figure")]
    assert len(lines) == len(table)
    for ln, r in zip(lines, table.itertuples()):
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", ln)[1:-1]]
        assert cells[0] == r.figure and cells[4] == r.verdict
        assert cells[5] == (r.criterion or "no claim of the paper to test")


def test_the_papers_stated_trends_are_rows(table):
    """Each quantitative claim of the results sections has its row: Fig. 7's speed trend and
    Fig. 12 under both tangential readings among them."""
    q = set(table.quantity)
    assert "optimal stroke as the speed rises (β = 1/2)" in q
    assert "static stability of the wave gait against β" in q          # §3.4's rule
    for m in ("pseudo_inverse", "jung_baek_target", "jung_baek_opt"):
        assert f"walkable μ: {m}" in q
        assert any(x.startswith(f"walkable μ: {m}, min-norm lateral") for x in q)
