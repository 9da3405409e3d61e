"""``forcealloc reproduce``: the two papers' figures, regenerated, the paper's value beside ours.

Each reproduction writes its figure (PNG) and data (CSV) and returns :class:`Verdict` rows —
paper value, ours, and a one-line verdict (``matches`` / ``partial match`` / ``deviates`` /
``cannot match``, with the reason).  Nothing here is tuned to a paper's number: every model
choice is fixed in the robot and gait modules, before any comparison, and documented there;
where a result depends on a choice the paper does not make (swing height, hip layout, body
height, stroke, the load reading, the tangential split, ε, the target's rescaling), the
Jung–Baek sensitivity study changes one at a time and shows how much.

Chen et al. (2000): Figs. 5, 6, 7, 8, 9.  Jung & Baek (2000): Figs. 6, 7, 8, 9, 10, 11, 12,
the walkable-μ floor of the actuator readings and the sensitivity study.  Plus the
cross-method table: all methods on both robots' cycles.

The reproductions live in :mod:`benchmarks.reproduce_chen`, :mod:`benchmarks.reproduce_jung_baek`
and :mod:`benchmarks.reproduce_cross` (shared pieces in :mod:`benchmarks.reproduce_common`);
this module runs them (in worker processes with ``--jobs``) and writes ``REPORT.md``.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Callable

import forcealloc as fa

from forcealloc import _coldstart
from forcealloc._progress import Progress

from .harness import environment, markdown, write_table
from .reproduce_chen import chen_cases, chen_fig5
from .reproduce_common import Verdict
from .reproduce_cross import (CROSS_OPTIONS, _cross_cycles, _cross_figure, _cross_searches,
                              _cross_walkable, cross_method)
from .reproduce_jung_baek import (jb_bound, jb_fig6, jb_fig7_8, jb_fig9_12, jb_fig10_11,
                                  jb_gradient_study, jb_sensitivity)

__all__ = ["Verdict", "reproduce", "REPRODUCTIONS"]


REPRODUCTIONS: list[tuple[str, Callable]] = [
    ("Chen Fig. 5", chen_fig5),
    ("Chen Figs. 6–9", chen_cases),
    ("Jung–Baek Fig. 6", jb_fig6),
    ("Jung–Baek Figs. 7–8", jb_fig7_8),
    ("Jung–Baek Figs. 9, 12", jb_fig9_12),
    ("Jung–Baek walkable-μ floor", jb_bound),
    ("Jung–Baek sensitivity", jb_sensitivity),
    ("Jung–Baek design by gradient", jb_gradient_study),
    ("Jung–Baek Figs. 10–11", jb_fig10_11),
    ("cross-method table", cross_method),
]


#: What ``--quick`` changes, stated in its REPORT.md.
QUICK_NOTE = ("Quick run: coarse samples (Chen 40, Jung–Baek 48–60 per cycle instead of 200–240), "
              "coarse sweeps (5 strokes, speeds 1.0 and 1.6 m/s only — Fig. 7's verdict is then at "
              "1.6 m/s, not 2.0 —, 5 values of α, 2 of ε), walkable μ to 1–2 % instead of 0.1 %.")


def _reasons_once(df):
    """The verdict table with each distinct reason replaced by its number in a list below
    (a reason shared by several rows is written once)."""
    reasons: list[str] = []
    col = []
    for r in df.reason:
        if not r:
            col.append("")
            continue
        if r not in reasons:
            reasons.append(r)
        col.append(f"({reasons.index(r) + 1})")
    return df.assign(reason=col), reasons


def _run_one(name: str, fn: Callable, out: Path, quick: bool, **kw) -> tuple[list, list]:
    """One reproduction: (its verdicts, the files it wrote); one that cannot run says so."""
    files: list[Path] = []
    try:
        return fn(out, quick, files, **kw), files
    except fa.ForceAllocError as exc:
        return [Verdict(name, "—", "—", "error", "cannot match", f"{type(exc).__name__}: {exc}")], files


def _warm(quick: bool, methods: list[str] | None = None) -> None:
    """Solve every method (or ``methods``) once on the cross-method table's cycles before the
    workers fork (the table's own untimed warm-up, moved ahead): the kernels loaded from
    numba's cache, the CasADi functions and CVXPY problems built and the stances packed are
    inherited by every worker instead of being made again in each — and the table's warm-up
    afterwards is cheap.  Its times are measured after a warm-up either way."""
    for _, c in _cross_cycles(quick):
        for m in methods or fa.method_names():
            try:
                fa.solve_cycle(c, m, **CROSS_OPTIONS.get(m, {}))
            except fa.ForceAllocError:        # a method that does not apply: compare says so
                pass


def _compile_ahead(quick: bool, jobs: int, ctx, status: dict) -> None:
    """First run (kernels missing from numba's cache): compile them in ``jobs`` processes at
    once, each writing numba's cache, before this process loads them in :func:`_warm`.
    Serially the first run spends ≈ 2 min here compiling; the methods that share a fast-path
    solver (``MethodSpec.batch_solver``: the same kernels) go to the same process, one after
    the other, so no kernel is compiled twice at the same time."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from forcealloc.registry import get_method

    groups: dict[str, list[str]] = {}
    for m in fa.method_names():
        groups.setdefault(get_method(m).batch_solver, []).append(m)
    tasks = sorted(groups.values(), key=len, reverse=True)
    status["phase"] = f"compiling fast-path kernels in {jobs} processes: 0 of {len(tasks)} groups done"
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = [pool.submit(_warm, quick, ms) for ms in tasks]
        for k, fut in enumerate(as_completed(futures), 1):
            fut.result()
            status["phase"] = (f"compiling fast-path kernels in {jobs} processes: {k} of "
                               f"{len(tasks)} groups done")
    status["phase"] = ""


def _in_parallel(todo, out: Path, quick: bool, jobs: int, bar, status: dict) -> dict:
    """Every reproduction of ``todo`` but the cross-method table, and the table's walkable-μ
    searches, in ``jobs`` worker processes; then the table itself here, alone, so that its
    solve times are not measured beside the workers' load.  {name: (verdicts, files)}."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    cross = [(n, f) for n, f in todo if f is cross_method]
    rest = [(n, f) for n, f in todo if f is not cross_method]
    searches = _cross_searches(quick) if cross else []
    # fork where the platform has it: the workers inherit the imported libraries, the loaded
    # kernels and the table's cycles (built here first) instead of building them again
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    if cross and ctx is not None:
        if status.get("cold"):
            _compile_ahead(quick, jobs, ctx, status)
        status["phase"] = "solving every method once (kernels loaded, problems built)"
        _warm(quick)
        status["phase"] = ""
    results, walkable = {}, {}
    running = status.setdefault("running", [])
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        def draw(figures):           # the table's figures: one here, the others in the workers
            later = [pool.submit(_cross_figure, *fig) for fig in figures[1:]]
            return ([_cross_figure(*figures[0])] if figures else []) + [f.result() for f in later]

        futures = {pool.submit(_run_one, n, f, out, quick): n for n, f in rest}
        futures.update({pool.submit(_cross_walkable, quick, k, m): (k, m) for k, m in searches})
        running.extend(n for n, _ in rest)
        left = len(searches)

        def searching(left: int) -> str:
            return (f"walkable-μ searches of the cross-method table: {len(searches) - left} of "
                    f"{len(searches)} done" if left else "")
        status["phase"] = searching(left)
        try:
            for fut in as_completed(futures):
                key = futures[fut]
                if isinstance(key, str):
                    results[key] = fut.result()
                    running.remove(key)
                    bar.step(key)
                else:
                    if (mu := fut.result()) is not None:
                        walkable.setdefault(key[0], {})[key[1]] = mu
                    left -= 1
                    status["phase"] = searching(left)
            for n, f in cross:       # the workers are idle: the table's times are its own
                running.append(n)
                results[n] = _run_one(n, f, out, quick, walkable=walkable, draw=draw)
                running.remove(n)
                bar.step(n)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return results


def _cold_start(bar: Progress) -> dict:
    """Say, before anything slow, whether this run compiles the fast-path kernels (a first
    run: numba's cache has no entry for some of them); the heartbeat's shared state."""
    fa.method_names()                         # the method modules, and so their kernels
    missing = _coldstart.uncompiled()
    cold = bool(missing and missing[0])
    if cold:
        where = ", ".join(_coldstart.cache_folders()[:1]) or "numba's cache"
        bar.say(f"first run: compiling {missing[0]} of {missing[1]} fast-path kernels "
                f"(about 1–2 min on 2 cores, once)")
        bar.say(f"  numba caches them in {where}")
    return {"cold": cold, "phase": "", "running": []}


def _status_line(status: dict, watch) -> str:
    """The heartbeat's label: what runs, and what compiles."""
    parts = []
    if status.get("phase"):
        parts.append(status["phase"])
    running = list(status.get("running", ()))
    if running:
        parts.append("running " + ", ".join(running[:3]) + (" …" if len(running) > 3 else ""))
    if watch.current:
        parts.append(watch.describe())
    return "; ".join(parts) or "working"


def reproduce(out: str | Path = "reproduce-out", *, quick: bool = False, progress: bool = True,
              only: list[str] | None = None, jobs: int = 1):
    """Run the reproductions; write figures, tables and ``REPORT.md`` under ``out``.

    ``jobs`` > 1: the reproductions (and the cross-method table's walkable-μ searches) run in
    that many worker processes, the table's timed solves afterwards in this one, alone; the
    verdicts, tables and figures are those of ``jobs=1`` (only measured times differ).

    Returns (verdicts DataFrame, list of written files).
    """
    import pandas as pd

    from forcealloc import _args

    jobs = _args.integer(jobs, "jobs", "reproduce", lo=1)
    todo = [(n, f) for n, f in REPRODUCTIONS if not only or any(o.lower() in n.lower() for o in only)]
    if not todo:
        names = "; ".join(n for n, _ in REPRODUCTIONS)
        raise fa.ProblemError(f"reproduce: --only {' '.join(only)} matches no reproduction; "
                              f"the names are: {names}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bar = Progress(len(todo), "reproduce", enabled=progress)
    bar.say(f"reproduce: {len(todo)} reproduction(s) into {out}/, {jobs} process(es)"
            + (" (--quick)" if quick else ""))
    status = _cold_start(bar)
    with _coldstart.CompileWatch() as watch:
        bar.heartbeat(lambda: _status_line(status, watch))
        try:
            if jobs > 1 and (len(todo) > 1 or todo[0][1] is cross_method):
                results = _in_parallel(todo, out, quick, jobs, bar, status)
            else:
                results = {}
                running = status.setdefault("running", [])
                for name, fn in todo:
                    running[:] = [name]
                    results[name] = _run_one(name, fn, out, quick)
                    running.clear()
                    bar.step(name)
        finally:
            bar.close()
    verdicts: list[Verdict] = []
    files: list[Path] = []
    for name, _ in todo:                      # in the order of REPRODUCTIONS, however run
        verdicts.extend(results[name][0])
        files.extend(results[name][1])
    df = pd.DataFrame([asdict(v) for v in verdicts])
    files += write_table(df, out, "verdicts")
    env = environment()
    shown, reasons = _reasons_once(df)
    shown = shown.assign(criterion=[c or ("no claim of the paper to test" if v in ("table", "study")
                                          else "") for c, v in zip(shown.criterion, shown.verdict)])
    shown = shown[["figure", "quantity", "paper", "ours", "verdict", "criterion", "reason"]]
    report = ["# forcealloc reproduction report", "",
              "Paper values beside ours, with a one-line verdict each, decided by the criterion "
              "beside it (fixed in the code before the number is computed): a tolerance no wider "
              "than the paper's own reading precision — \"matches\" within it, \"close\" within "
              "twice it, \"deviates\" beyond — or the test of a qualitative claim.  " +
              (QUICK_NOTE if quick else "Full run."), "",
              markdown(shown), ""]
    if reasons:
        report += ["## Reasons", ""] + [f"{k}. {r}" for k, r in enumerate(reasons, 1)] + [""]
    report += ["## Figures", ""]
    report += [f"![{p.stem}]({p.name})\n" for p in files if p.suffix == ".png"]
    report += ["", "## Environment", ""] + [f"- {k}: {v}" for k, v in env.items()]
    path = out / "REPORT.md"
    path.write_text("\n".join(report) + "\n")
    files.append(path)
    return df, files
