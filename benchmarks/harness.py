"""The benchmark harness: gait cycles × methods × solvers → one long-form table.

In the style of qpbenchmark: test sets are iterables of named cycles, every run produces one
long-form :class:`pandas.DataFrame` (one row per sample, foot and method/solver), summaries are
derived from it, and reports record the package versions and the CPU they were measured on.

Shipped inside the wheel as ``forcealloc.benchmarks`` (the repository folder is
``benchmarks/``), so ``forcealloc reproduce`` works from any install.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import sys
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

import forcealloc as fa

__all__ = ["builtin_cycles", "run", "summarize", "environment", "write_table", "write_report"]


def builtin_cycles(quick: bool = False) -> Iterator[tuple[str, fa.GaitCycle]]:
    """The built-in test set: Chen's crawl (cases I, II) and Jung–Baek's wave (v = 1.6 m/s,
    β = 2/3; v = 0.8 m/s, β = 3/4)."""
    n_chen = 40 if quick else 200
    n_wave = 60 if quick else 240
    yield "chen_crawl_I", fa.examples.chen_crawl("I", samples=n_chen)
    yield "chen_crawl_II", fa.examples.chen_crawl("II", samples=n_chen)
    yield "jung_baek_wave_1.6_2/3", fa.examples.jung_baek_wave(1.6, 2 / 3, samples=n_wave)
    yield "jung_baek_wave_0.8_3/4", fa.examples.jung_baek_wave(0.8, 3 / 4, samples=n_wave)


def run(cycles: Iterable[tuple[str, object]], methods: Sequence[str] | None = None,
        solvers: Mapping[str, Sequence[str | None]] | None = None,
        method_options: Mapping[str, Mapping] | None = None):
    """Solve every (cycle, method, solver); return the long-form per-sample table.

    ``solvers``: {method: [solver names]} (default: each method's default solver only).
    Methods that do not apply to a cycle (level-ground methods on tilted stances, too few
    contacts) are left out of it, as in :func:`forcealloc.compare`.  The per-cycle metrics of
    :data:`forcealloc.metrics.METRICS` of every run are in ``table.attrs["summary"]``
    (:func:`summarize`)."""
    import pandas as pd

    from forcealloc.metrics import cycle_metrics

    frames, summary = [], []
    for cname, cycle in cycles:
        names = methods or fa.method_names()
        for m in names:
            for solver in (solvers or {}).get(m, [None]):
                try:
                    cs = fa.solve_cycle(cycle, m, solver, **dict((method_options or {}).get(m, {})))
                except fa.NotApplicable:
                    continue
                df = cs.to_frame()
                df.insert(0, "cycle", cname)
                df["solver_requested"] = solver or "default"
                frames.append(df)
                row = cycle_metrics(cs, periodic=isinstance(cycle, fa.GaitCycle))
                summary.append({"cycle": cname, "solver_requested": solver or "default",
                                "backend": cs.backend, **row})
    long = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    long.attrs["summary"] = pd.DataFrame(summary)
    return long


def summarize(long):
    """Per (cycle, method, solver) summary of a :func:`run` table: the cycle-scope metrics of
    :data:`forcealloc.metrics.METRICS` (one column each, in that order) — computed by
    :func:`forcealloc.cycle_metrics` from the solved cycles, not re-derived here."""
    from forcealloc.metrics import METRICS

    s = long.attrs.get("summary")
    if s is None:
        raise ValueError("summarize() takes the table harness.run returned (it carries the metrics)")
    cols = ["cycle", "method", "solver_requested", "backend"] + [m.name for m in METRICS
                                                                   if m.name in s.columns]
    return s[cols].reset_index(drop=True)


def environment() -> dict[str, str]:
    """Versions and machine the numbers were measured on."""
    from importlib.metadata import PackageNotFoundError, version

    env = {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": _cpu_name(),
        "cpu_count": str(os.cpu_count()),
    }
    for pkg in ("forcealloc", "numpy", "scipy", "cvxpy", "clarabel", "osqp", "highspy", "casadi",
                "pandas", "matplotlib"):
        try:
            env[pkg] = version(pkg)
        except PackageNotFoundError:
            env[pkg] = "not installed"
    return env


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def write_table(df, out: Path, name: str) -> list[Path]:
    """Write ``df`` as ``name.csv`` and ``name.md``; return the paths."""
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{name}.csv"
    md = out / f"{name}.md"
    df.to_csv(csv, index=False)
    md.write_text(markdown(df) + "\n")
    return [csv, md]


def report_header(title: str, source: str, command: str = "forcealloc bench",
                  what: str = "how each number is measured", extra: list[str] | None = None) -> list[str]:
    """The opening lines of a benchmark report: its title, where its numbers come from and the
    machine (:func:`environment`), then ``extra`` machine lines."""
    return [f"# {title}", "",
            f"Measured in one run by `{command}` ({source}; its docstring says {what}).", "",
            "## Machine", "", *[f"- {k}: {v}" for k, v in environment().items()], *(extra or []), ""]


def markdown(df) -> str:
    """A GitHub Markdown table of a DataFrame (no tabulate dependency)."""
    cols = list(df.columns)

    def fmt(v):
        if isinstance(v, (float, np.floating)):
            if not np.isfinite(v):
                return "inf" if v == np.inf else ("-inf" if v == -np.inf else "—")
            return f"{v:.4g}"
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(fmt(v) for v in row) + " |")
    return "\n".join(lines)


def write_report(long, out: str | Path, name: str = "harness") -> list[Path]:
    """The long table as CSV, its summary as CSV + Markdown, and ``name.md`` with the
    environment (package versions, CPU) the numbers were measured on."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(long)
    files = [out / f"{name}_long.csv"]
    long.to_csv(files[0], index=False)
    files += write_table(summary, out, f"{name}_summary")
    env = environment()
    text = [f"# forcealloc benchmark: {name}", "", markdown(summary), "", "## Environment", ""]
    text += [f"- {k}: {v}" for k, v in env.items()]
    (out / f"{name}.md").write_text("\n".join(text) + "\n")
    files.append(out / f"{name}.md")
    return files


