"""``forcealloc reproduce``: the cross-method table — every method on Chen's crawl, Jung–Baek's
wave, and the real robots' gaits with a planned body (Go1's crawl and trot, Solo12's trot:
:mod:`forcealloc.centroidal`), with its walkable-μ searches (run in workers by ``--jobs``)
and one figure per cycle."""

from __future__ import annotations

import functools
from pathlib import Path

import forcealloc as fa

from .harness import write_table
from .reproduce_common import Verdict, _plt, _save
from .reproduce_jung_baek import JB_EPSILON_WEIGHT

__all__ = ["cross_method", "CROSS_OPTIONS"]


#: Options of the cross-method table (Jung–Baek's α and ε as in their figures).
CROSS_OPTIONS = {"jung_baek_target": {"alpha": 0.5},
                 "jung_baek_opt": {"alpha": 0.5, "epsilon_weight": JB_EPSILON_WEIGHT}}


@functools.lru_cache(maxsize=2)
def _cross_cycles(quick: bool) -> tuple:
    """The cross-method table's cycles (built once per process; forked workers inherit them)."""
    n_c, n_w, n_u = (20, 24, 20) if quick else (200, 240, 80)
    return (("chen_crawl_II", fa.examples.chen_crawl("II", samples=n_c)),
            ("jung_baek_wave_1.6_2/3", fa.examples.jung_baek_wave(1.6, 2 / 3, samples=n_w)),
            ("go1_crawl (URDF)", fa.examples.urdf_crawl("go1", samples=n_u)),
            ("go1_trot (URDF)", fa.examples.urdf_trot("go1", samples=n_u)),
            ("solo12_trot (URDF)", fa.examples.urdf_trot("solo12", samples=n_u)))


def _cross_rtol(quick: bool) -> float:
    return 1e-2 if quick else 1e-3


def _cross_searches(quick: bool) -> list[tuple[int, str]]:
    """(cycle index, method) of every walkable-μ bisection the table needs (methods that take
    μ and balance the load exactly; the others' value comes from their own solution)."""
    from forcealloc.metrics import _takes_mu

    specs = [fa.get_method(m) for m in fa.method_names()]
    return [(k, s.name) for k in range(len(_cross_cycles(quick)))
            for s in specs if _takes_mu(s) and s.equilibrium != "soft"]


def _cross_walkable(quick: bool, k: int, method: str) -> float | None:
    """One walkable-μ search of the cross-method table; None where it raises (the method
    does not apply, or fails): the table then searches it itself and fails as one process
    would — its reproduction reported as an error, not the whole run."""
    _, c = _cross_cycles(quick)[k]
    try:
        return fa.walkable_mu(c, method, rtol=_cross_rtol(quick), **CROSS_OPTIONS.get(method, {}))
    except fa.ForceAllocError:
        return None


def _cross_figure(g, name: str, out: Path) -> Path:
    """One cycle's panels of the cross-method table (its rows ``g``)."""
    fig = fa.plot.plot_compare(g, metrics=("walkable_mu", "required_mu", "residual_max",
                                           "time_median"))
    fig.suptitle(f"all methods — {name}", y=1.02)
    slug = "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")
    files: list[Path] = []
    _save(fig, out, f"cross_method_{slug}", files)
    return files[0]


def cross_method(out, quick, files, walkable=None, draw=None):
    """The cross-method table: every method on Chen's crawl, Jung–Baek's wave and Go1's crawl.
    ``walkable``: {cycle index: {method: μ}} already searched (:func:`_cross_walkable`);
    ``draw(jobs)``: the paths of :func:`_cross_figure` of each (rows, name, out) job, in
    order (default: drawn here, one after the other)."""
    import pandas as pd

    frames = []
    for k, (name, c) in enumerate(_cross_cycles(quick)):
        # one timed repeat (after the untimed warm-up): the table's times are per-stance
        # medians over the cycle's samples, and three repeats of the CVXPY-path methods cost
        # a sixth of the whole reproduction
        df = fa.compare(c, method_options=CROSS_OPTIONS, rtol=_cross_rtol(quick), repeats=1,
                        walkable=(walkable or {}).get(k, True))
        df.insert(0, "cycle", name)
        frames.append(df)
    tab = pd.concat(frames, ignore_index=True)
    shown = tab.copy()                  # for people: times in µs, the unit in each header
    for col in [c for c in shown.columns if c.startswith(("time_", "wall_"))]:
        shown[f"{col} [µs]"] = 1e6 * shown.pop(col)
    units = frames[0].attrs.get("units", {})
    shown = shown.rename(columns={c: f"{c} [{u}]" for c, u in units.items()
                                  if c in shown.columns and u not in ("–", "count", "s")})
    write_table(shown, out, "cross_method")
    _plt()
    jobs = []
    for name, g in tab.groupby("cycle", sort=False):
        g = g.reset_index(drop=True)
        g.attrs["units"] = frames[0].attrs.get("units", {})
        jobs.append((g, name, out))
    files += draw(jobs) if draw is not None else [_cross_figure(*job) for job in jobs]
    return [Verdict("cross-method", "all methods on both robots, Go1 crawl and trot, Solo12 trot", "—", f"{len(tab)} rows", "table",
                    "cross_method.md")]
