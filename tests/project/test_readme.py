"""The README as a new user reads it: short, its first example early and runnable with the
values it shows, and its comparison table the committed run's numbers."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def test_the_readme_fits_a_screen_or_two_with_a_usage_example_early():
    lines = README.splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines"
    first = next(k for k, ln in enumerate(lines) if ln.startswith("```python"))
    assert first < 60, f"the first usage example starts at line {first + 1}"
    assert 'pip install -e ".[dev]" && forcealloc reproduce' in README
    assert 'pip install -e ".[dev]" && pytest' in README


def test_the_first_solve_runs_and_shows_what_it_returns():
    block = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    sol = ns["sol"]
    shown = re.search(r'sol\.status, sol\.required_mu\s+# \("(\w+)", ([0-9.]+)\.\.\.\)', block)
    assert shown, "the README shows the status and required μ of its first solve"
    assert sol.status == shown.group(1)
    assert str(sol.required_mu).startswith(shown.group(2))


def test_the_comparison_table_is_the_committed_runs():
    rows = re.findall(r"^\| `(\w+)` \| ([^|]+) \| ([^|]+) \| (\d+)/(\d+) \| ([^|]+) \| ([^|]+) \| "
                      r"(\d+) \|$", README, re.M)
    assert len(rows) == 12
    cycle = re.search(r"cross_method\.md\`\]\([^)]*\),\n(\S+ \w+)", README)
    df = pd.read_csv(ROOT / "benchmarks/results/reproduce/cross_method.csv")
    df = df[df["cycle"] == "go1_crawl (URDF)"].set_index("method")
    assert cycle is not None and cycle.group(1) == "Go1 crawl"

    def same(text, value):
        text = text.strip()
        if text == "—":
            return pd.isna(value)
        if text == "inf":
            return math.isinf(value)
        return float(text) == pytest.approx(value, rel=5e-3, abs=5e-4)

    for name, kind, friction, solved, samples, req, walk, time in rows:
        r = df.loc[name]
        assert (kind.strip(), friction.strip()) == (r["kind"], r["friction_model"]), name
        assert (int(solved), int(samples)) == (r["solved"], r["samples"]), name
        assert same(req, r["required_mu"]) and same(walk, r["walkable_mu"]), name
        assert abs(int(time) - r["time_median [µs]"]) <= 0.5 + 1e-9, name


def test_every_number_of_what_reproduces_is_in_the_committed_report():
    section = README.split("## What reproduces", 1)[1].split("\n## ", 1)[0]
    report = (ROOT / "benchmarks/results/reproduce/REPORT.md").read_text()
    numbers = set(re.findall(r"(?<![\w.])\d+\.\d+|(?<![\w.])\d{3}(?![\d.])", section))
    numbers -= {"2000"}                                        # the papers' year
    assert len(numbers) >= 10
    missing = sorted(n for n in numbers if n not in report)
    assert not missing, f"README numbers not in REPORT.md: {missing}"
