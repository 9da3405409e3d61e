"""Figures of cycles, comparison tables and stances (matplotlib, imported on first use).

* :func:`plot_cycle` (``CycleSolution.plot()``): a gait diagram of the support phases, each
  leg's normal force over the cycle, and each leg's friction ratio against the ground's μ.
* :func:`plot_compare` (``fa.plot.plot_compare(table)``): one small panel per metric of a
  :func:`forcealloc.compare` table; a log axis where the positive values span more than one
  decade (``LOG_DECADES``: 0.05 beside 3.67 is not a sliver), where round-off values
  (≤ ``ROUNDOFF_RTOL`` × the largest) are written "≈ 0", not drawn as bars; times in µs or
  ms when that small; inf drawn as a hatched bar to the panel's edge marked "no μ works" (or
  "inf"), NaN marked "not computed" — never a zero bar.
* :func:`plot_stance` (``Stance.plot()``): the feet, the support polygon, the CoM's
  projection (the origin) and, given forces, their arrows; top view or 3-D.

Every function returns the matplotlib ``Figure`` (and draws into ``ax`` when given one).
This module is a leaf of the core: it reads its arguments by the attributes it draws
(:data:`CYCLE_FIELDS`, :data:`STANCE_FIELDS`) and imports no other forcealloc module but
the errors, so the objects' ``plot()`` methods import it without a circle.
"""

from __future__ import annotations

import inspect
import math
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from .errors import ProblemError

if TYPE_CHECKING:  # pragma: no cover - annotations only
    import pandas as pd
    from matplotlib.figure import Figure

    from .cycle import CycleSolution
    from .stance import Stance

__all__ = ["plot_cycle", "plot_compare", "plot_stance"]

#: What :func:`plot_cycle` reads of its argument (a :class:`~forcealloc.CycleSolution`).
CYCLE_FIELDS = ("times", "normal_forces", "friction_ratio", "support", "legs", "status", "method",
                "stance_arrays")
#: What :func:`plot_stance` reads of its argument (a :class:`~forcealloc.Stance`).
STANCE_FIELDS = ("n", "names", "positions")


def _has(obj, fields: tuple[str, ...]) -> bool:
    """Whether ``obj`` has every one of ``fields`` (looked up statically: no property runs)."""
    missing = object()
    return all(inspect.getattr_static(obj, f, missing) is not missing for f in fields)


#: What an infinite value of a column means, for its panel's label.
INF_LABEL = {"walkable_mu": "no μ ≤ 10 works", "required_mu": "a loaded foot pulls"}


def _plt():
    import matplotlib.pyplot as plt

    return plt


def plot_cycle(cs: CycleSolution, *, mu: float | None = None, axes: Any = None) -> Figure:
    """A gait diagram (each leg's support phases as bars), the normal force per leg over the
    cycle and the friction ratio per leg (the ground's μ dashed: ``mu``, default the cycle's
    largest μ).  ``axes``: three axes to draw into (two: no gait diagram)."""
    if not _has(cs, CYCLE_FIELDS):
        raise ProblemError(f"plot_cycle takes a CycleSolution (from fa.solve_cycle), got "
                           f"{type(cs).__name__}")
    plt = _plt()
    L = len(cs.legs)
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=(8.5, 6.2 + 0.12 * L), sharex=True,
                                 gridspec_kw={"height_ratios": [0.35 + 0.12 * L, 3, 2]})
    else:
        fig = axes[0].figure
    gait, force, friction = (axes if len(axes) == 3 else (None, *axes))
    t = np.asarray(cs.times, dtype=float)
    fn = cs.normal_forces
    ratio = cs.friction_ratio
    for j, leg in enumerate(cs.legs):
        line, = force.plot(t, fn[:, j], label=leg)
        friction.plot(t, np.where(np.isfinite(ratio[:, j]), ratio[:, j], np.nan),
                      color=line.get_color())
        if gait is not None:
            gait.fill_between(t, j - 0.38, j + 0.38, where=cs.support[:, j], step="mid",
                              color=line.get_color(), lw=0)
    if gait is not None:
        gait.set_yticks(range(L), list(cs.legs), fontsize=7)
        gait.set_ylim(L - 0.5, -0.5)
        gait.set_title(f"{cs.method}: {len(cs)} samples — bars: the leg supports", fontsize=9)
        gait.tick_params(axis="x", labelbottom=False)
    else:
        force.set_title(f"{cs.method}: {len(cs)} samples")
    if mu is None:
        try:
            mu = float(np.nanmax(cs.stance_arrays.mu))
        except (AttributeError, ValueError):  # pragma: no cover - no stance data
            mu = math.nan
    if math.isfinite(mu):
        friction.axhline(mu, color="k", ls="--", lw=1, label=f"ground μ = {mu:.3g}")
    bad = cs.status != "optimal"
    if bad.any():
        for ax in (force, friction):
            ax.plot(t[bad], np.zeros(int(bad.sum())), "x", color="C3", ms=4,
                    label="not optimal" if ax is force else None)
    force.set_ylabel("normal force f_n [N]")
    friction.set_ylabel("|f_t| / f_n")
    friction.set_xlabel("t [s]")
    for ax in (force, friction):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    fig.tight_layout()
    return fig


#: plot_compare: a log axis where the positive values span more than this many decades
LOG_DECADES = 1.0
#: plot_compare: |x| ≤ this × the panel's largest |x| is round-off (drawn as "≈ 0" on a log axis)
ROUNDOFF_RTOL = 1e-12


def _readable_time(v: np.ndarray, metric: str, unit: str) -> tuple[np.ndarray, str]:
    """Times in seconds shown in ms or µs when they are all that small (tick labels such as
    0.0001 overlap and read badly)."""
    is_time = unit == "s" or (not unit and metric.split("_")[0] in ("time", "wall"))
    if not is_time:
        return v, unit
    fin = np.isfinite(v)
    top = np.abs(v[fin]).max() if fin.any() else 0.0
    if 0 < top < 1e-3:
        return v * 1e6, "µs"
    if 0 < top < 1.0:
        return v * 1e3, "ms"
    return v, "s"


def _max_ticks(n: int):
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(nbins=n, steps=[1, 2, 2.5, 5, 10])


def _span_decades(v: np.ndarray) -> float:
    pos = v[np.isfinite(v) & (v > 0)]
    return math.log10(pos.max() / pos.min()) if pos.size > 1 else 0.0


def plot_compare(table: pd.DataFrame, metrics: Sequence[str] = ("walkable_mu", "required_mu",
                                                                 "max_jump", "residual_max",
                                                                 "time_median"), *,
                 axes: Any = None) -> Figure:
    """One horizontal-bar panel per metric of a comparison table (module docstring)."""
    import pandas as pd

    if not isinstance(table, pd.DataFrame) or "method" not in table:
        raise ProblemError("plot_compare takes the DataFrame of fa.compare(...)")
    missing = [m for m in metrics if m not in table]
    if missing:
        raise ProblemError(f"plot_compare: the table has no column(s) {missing}; it has "
                           f"{', '.join(map(str, table.columns))}")
    plt = _plt()
    if axes is None:
        fig, axes = plt.subplots(1, len(metrics), figsize=(3.3 * len(metrics), 0.32 * len(table) + 1.6),
                                 sharey=True)
    else:
        fig = np.atleast_1d(axes)[0].figure
    axes = np.atleast_1d(axes)
    units = table.attrs.get("units", {})
    y = np.arange(len(table))
    for ax, m in zip(axes, metrics):
        v = np.asarray(table[m], dtype=float)
        unit = units.get(m, "")
        v, unit = _readable_time(v, m, unit)
        fin = np.isfinite(v)
        top = np.abs(v[fin]).max() if fin.any() else 1.0
        # round-off (a residual of 1e-15 N beside 4 N): said as such, never a bar of its own
        roundoff = fin & (v != 0) & (np.abs(v) <= ROUNDOFF_RTOL * top)
        log = _span_decades(np.where(roundoff, np.nan, v)) > LOG_DECADES
        shown = fin & ~(log & roundoff)
        pos = shown & (v > 0)
        lo = v[pos].min() / 2 if log and pos.any() else 0.0
        edge = top * (3 if log else 1.15) if top > 0 else 1.0
        bars = shown & ~roundoff & (v != 0) & ~(log & (v < 0))
        ax.barh(y[bars], v[bars] - lo, left=lo, color="C0")
        for yi, x, r in zip(y, v, roundoff):
            if x == math.inf:
                ax.barh(yi, edge - lo, left=lo, fill=False, hatch="//", edgecolor="C3")
                ax.text(edge, yi, " " + INF_LABEL.get(m, "inf"), va="center", fontsize=7, color="C3",
                        clip_on=False)
            elif not math.isfinite(x):
                ax.text(lo if log else 0.0, yi, " not computed", va="center", fontsize=7,
                        color="0.4")
            elif r:                                # on either axis an invisible bar: say it
                ax.text(lo, yi, f" ≈ 0 ({x:.0e}: round-off)", va="center", fontsize=7, color="0.3")
            elif x == 0 or (log and x < 0):        # no bar to see (or none on a log axis)
                ax.text(lo, yi, f" {x:g}", va="center", fontsize=7)
        if log:
            ax.set_xscale("log")
            _decade_labels(ax.xaxis)
        else:
            ax.xaxis.set_major_locator(_max_ticks(4))      # no overlapping tick labels
        ax.set_xlim(lo if log else min(0.0, float(v[fin].min()) * 1.15 if fin.any() else 0.0), edge)
        ax.set_title(m + (f" [{unit}]" if unit and unit not in ("–", "count") else ""), fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    axes[0].set_yticks(y, list(table["method"]), fontsize=8)
    axes[0].invert_yaxis()
    fig.tight_layout()
    return fig


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _decade_labels(axis) -> None:
    """Label a log axis's decades as 10ⁿ in plain text and leave its minor ticks unlabelled:
    matplotlib's default labels are mathtext, which parses each label (≈ 0.3 s per panel of a
    12-method table, most of drawing it)."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    def label(x, _pos):
        n = round(math.log10(x)) if x > 0 else None
        return "" if n is None or not math.isclose(x, 10.0 ** n) else "10" + str(n).translate(_SUPERSCRIPT)

    axis.set_major_formatter(FuncFormatter(label))
    axis.set_minor_formatter(NullFormatter())


def plot_stance(stance: Stance, forces: Any = None, *, view: str = "top", ax: Any = None,
                scale: float | None = None) -> Figure:
    """Feet, support polygon, the CoM's projection and force arrows (``forces`` (n, 3), e.g. a
    Solution's); ``view`` ``"top"`` (x–y) or ``"3d"``."""
    if not _has(stance, STANCE_FIELDS):
        raise ProblemError(f"plot_stance takes an fa.Stance, got {type(stance).__name__}")
    if view not in ("top", "3d"):
        raise ProblemError(f"plot_stance: view must be 'top' or '3d', got {view!r}")
    plt = _plt()
    P = stance.positions
    F = None if forces is None else np.asarray(getattr(forces, "forces", forces), dtype=float)
    if F is not None and F.shape != P.shape:
        raise ProblemError(f"plot_stance: forces must be ({stance.n}, 3), got {F.shape}")
    span = float(np.ptp(P[:, :2], axis=0).max()) or 1.0
    if scale is None and F is not None and np.isfinite(F).any():
        # the arrows drawn: horizontal ones in the top view, whole forces in 3-D
        shown = F[:, :2] if view == "top" else F
        scale = 0.4 * span / max(float(np.nanmax(np.linalg.norm(shown, axis=1))), 1e-12)
    hull = _hull(P[:, :2])
    if view == "top":
        if ax is None:
            fig, ax = plt.subplots(figsize=(4.5, 4.5))
        fig = ax.figure
        ax.fill(hull[:, 0], hull[:, 1], alpha=0.15, label="support polygon")
        ax.plot(P[:, 0], P[:, 1], "o", color="C0", label="feet")
        for i, name in enumerate(stance.names):
            ax.annotate(name, P[i, :2], textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.plot([0], [0], "+", color="k", ms=10, label="CoM (projection)")
        pts = [P[:, :2], np.zeros((1, 2))]
        if F is not None:
            q = ax.quiver(P[:, 0], P[:, 1], F[:, 0] * scale, F[:, 1] * scale, angles="xy",
                          scale_units="xy", scale=1, color="C3", width=0.006, label="f_x, f_y")
            tips = P[:, :2] + np.nan_to_num(F[:, :2]) * scale
            pts.append(tips)
            ref = _round_force(0.25 * span / scale)            # a key arrow a quarter span long
            ax.quiverkey(q, 0.80, 1.03, ref * scale, f"{ref:g} N", labelpos="E",
                         coordinates="axes", fontproperties={"size": 7})
        allp = np.vstack(pts)
        pad = 0.12 * span                                    # the names and arrow heads fit
        ax.set_xlim(allp[:, 0].min() - pad, allp[:, 0].max() + pad)
        ax.set_ylim(allp[:, 1].min() - pad, allp[:, 1].max() + pad)
        ax.set_aspect("equal")                               # the box adapts, not the limits
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    else:
        if ax is None:
            fig = plt.figure(figsize=(5, 4.5))
            ax = fig.add_subplot(projection="3d")
        fig = ax.figure
        ring = np.vstack([hull, hull[:1]])
        z = float(P[:, 2].mean())
        ax.plot(ring[:, 0], ring[:, 1], np.full(len(ring), z), color="C0", alpha=0.5)
        ax.scatter(P[:, 0], P[:, 1], P[:, 2], color="C0", label="feet")
        ax.scatter([0], [0], [0], color="k", marker="+", s=80, label="CoM")
        if F is not None:
            ax.quiver(P[:, 0], P[:, 1], P[:, 2], F[:, 0] * scale, F[:, 1] * scale, F[:, 2] * scale,
                      color="C3", label="forces")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.14), ncol=2, frameon=False)
    fig.tight_layout()
    return fig


def _round_force(x: float) -> float:
    """1, 2 or 5 × 10ⁿ newtons nearest below ``x`` (the arrow key's length)."""
    if not math.isfinite(x) or x <= 0:
        return 1.0
    n = math.floor(math.log10(x))
    return max(m for m in (1, 2, 5, 10) if m * 10.0 ** n <= x * 1.0000001) * 10.0 ** n


def _hull(P: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain; 1–2 points as
    they are)."""
    pts = sorted(map(tuple, np.asarray(P, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])
