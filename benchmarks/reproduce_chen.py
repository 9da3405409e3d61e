"""``forcealloc reproduce``: Chen et al. (2000), Figs. 5–9 — the quadruped's crawl, its torques
and the method cases (each writes its figure and CSV and returns :class:`Verdict` rows)."""

from __future__ import annotations

import numpy as np

import forcealloc as fa

from .harness import write_table
from .reproduce_common import Verdict, _fmt, _legs_plot, _plt, _save

__all__ = ["chen_fig5", "chen_cases"]


def chen_fig5(out, quick, files):
    """Chen Fig. 5: the analytical method's negative normal forces (F_z = 200 N, F_y = 20 N)."""
    c = fa.examples.chen_crawl("fig5", samples=40 if quick else 200)
    cs = fa.solve_cycle(c, "analytical_equal_ratio")
    ok = fa.solve_cycle(c, "socp_cone")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.2))
    _legs_plot(ax, c.times, cs.forces[..., 2], c.legs, "f_z [N] (analytical method)")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_title("Chen Fig. 5: analytical method, F_z = 200 N, F_y = 20 N")
    _save(fig, out, "chen_fig5", files)
    fz = cs.forces[..., 2]
    neg = np.nanmin(fz, axis=1) < 0
    write_table(cs.to_frame(), out, "chen_fig5_forces")
    mins = np.nanmin(fz, axis=0)
    both_infeasible = bool(np.all(ok.status[neg] == "infeasible"))
    return [Verdict("Chen Fig. 5", "min f_z of legs 3, 4 (analytical)", "< 0",
                    f"{_fmt(mins[2])} N, {_fmt(mins[3])} N",
                    "matches" if mins[2] < 0 and mins[3] < 0 and mins[0] >= -1e-9 and mins[1] >= -1e-9 else "deviates",
                    "at those samples no method has f_z >= 0 either: the 0.1 ratio at 0.243 m height moves "
                    "the centre of pressure 24 mm, past the 20 mm stability margin of the triangle"
                    if both_infeasible else "",
                    "legs 3 and 4 reach f_z < 0, legs 1 and 2 do not (on §4's footholds: the "
                    "examples docstring gives level ground's values)")]


def _touchdown_ramps(cs):
    """Over every δ-blend window of ``cs`` (consecutive samples blending one leg): the largest
    normal force at a window's first sample, whether the normal force never falls inside a
    window, and the number of windows."""
    keys = sorted(cs.blend)
    windows, start, monotone = [], 0.0, True
    for k in keys:
        leg, f = cs.blend[k]
        if windows and windows[-1][0] == leg and windows[-1][1][-1][0] == k - 1:
            windows[-1][1].append((k, f[2]))
        else:
            windows.append((leg, [(k, f[2])]))
    for _, w in windows:
        fz = np.array([v for _, v in w])
        start = max(start, abs(float(fz[0])))
        monotone &= bool(np.all(np.diff(fz) >= -1e-9))
    return start, monotone, len(windows)


def _chen_torques(c, cs, leg=1):
    tq = np.full((len(c), 3), np.nan)
    for k, s in enumerate(cs.solutions):
        legs = c.contact_legs(k)
        if leg in legs and s.status == "optimal":
            tq[k] = s.torques[legs.index(leg)]
    return tq


def chen_cases(out, quick, files):
    """Chen Figs. 6–9: forces, ratios and leg-2 torques of load cases I and II."""
    n = 40 if quick else 200
    rows = []
    plt = _plt()
    for case, fig_f, fig_t in (("I", "6", "7"), ("II", "8", "9")):
        c = fa.examples.chen_crawl(case, samples=n)
        cs = fa.solve_cycle(c, "chen_reduced_qp")
        write_table(cs.to_frame(), out, f"chen_case{case}_forces")
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
        _legs_plot(axes[0], c.times, cs.forces[..., 2], c.legs, "f_z [N]")
        _legs_plot(axes[1], c.times, cs.friction_ratio, c.legs, "|f_t| / f_z")
        if case == "II":                        # the paper's band beside ours
            axes[1].axhspan(0.0427, 0.05, color="0.5", alpha=0.2, label="paper's band 0.0427–0.05")
            axes[1].legend(fontsize=7)
        fig.suptitle(f"Chen Fig. {fig_f}: foot forces, case {case} (chen_reduced_qp, δ blend)")
        _save(fig, out, f"chen_fig{fig_f}", files)
        tq = _chen_torques(c, cs)
        fig, ax = plt.subplots(figsize=(6, 3.2))
        _legs_plot(ax, c.times, tq, ["τ1", "τ2", "τ3"], "leg 2 joint torque [N·m]")
        ax.axhline(40, color="r", lw=0.6, ls="--", label="±40 N·m (the paper's limit)")
        ax.axhline(-40, color="r", lw=0.6, ls="--")
        ax.legend(fontsize=7)
        ax.set_title(f"Chen Fig. {fig_t}: joint torques of leg 2, case {case}")
        _save(fig, out, f"chen_fig{fig_t}", files)
        r = cs.friction_ratio
        loaded = np.linalg.norm(np.nan_to_num(cs.forces), axis=2) > 1e-6
        lo, hi = float(np.min(r[loaded])), float(np.max(r[loaded]))
        tmax = float(np.nanmax(np.abs(tq)))
        mu = float(np.max(c[0].mu))
        rows.append(Verdict(f"Chen §4.{1 if case == 'I' else 2}", f"no foot slips, case {case}",
                            f"ratio below μ = {mu:g} at every foot", f"max ratio {hi:.4f}",
                            "matches" if hi <= mu * (1 + 1e-9) else "deviates",
                            "" if hi <= mu * (1 + 1e-9) else "a loaded foot needs more than μ",
                            "the largest |f_t|/f_n over loaded feet and samples ≤ μ"))
        if case == "I":
            ft = float(np.nanmax(np.abs(cs.forces[..., :2])))
            rows.append(Verdict("Chen Fig. 6", "tangential/normal ratio, case I", "0 at every foot and sample",
                                f"{_fmt(lo)}–{_fmt(hi)} (max |f_t| {ft:.2g} N)",
                                "matches" if hi <= 1e-9 else "deviates",
                                ("" if hi <= 1e-9 else
                                "zero until legs 4 and 2 land 5 mm lower/higher; then the min-norm QP uses an "
                                "internal f_x (sum 0, < 0.5 N) to balance pitch between feet at different heights, "
                                "reaching the band on a nearly unloaded foot; 0 everywhere on level footholds"),
                                "the largest ratio over loaded feet and samples ≤ 1e-9"))
            start, monotone, windows = _touchdown_ramps(cs)
            ramp_ok = windows > 0 and start <= 1e-9 * 250.0 and monotone
            rows.append(Verdict("Chen Fig. 6", "touch-down force", "rises smoothly from 0",
                                f"{windows} touch-downs: {start:.1e} N at touch-down, "
                                + ("then never falls (δ ramp)" if monotone else "then falls"),
                                "matches" if ramp_ok else "deviates", "",
                                "each blended leg's normal force is ≤ 1e-9 of the load at its "
                                "touch-down sample and does not decrease until its blend ends"))
            rows.append(Verdict("Chen Fig. 7", "leg-2 torques, case I", "within ±40 N·m",
                                f"max |τ| = {tmax:.3g} N·m", "matches" if tmax <= 40 else "deviates",
                                "", "max |τ| ≤ 40 N·m over the cycle (the figure's axis limits)"))
        else:
            rows.append(Verdict("Chen Fig. 8", "tangential/normal ratio, case II", "0.0427–0.05",
                                f"{lo:.4f}–{hi:.4f}",
                                "matches" if abs(lo - 0.0427) <= 1e-3 and abs(hi - 0.05) <= 1e-3
                                else "deviates",
                                "loaded feet; a foot at δ = 0 carries no force",
                                "both ends of the band within 0.001 of the paper's (its axis read "
                                "to about ±0.001)"))
            rows.append(Verdict("Chen Fig. 9", "leg-2 torques, case II", "within ±40 N·m",
                                f"max |τ| = {tmax:.3g} N·m", "matches" if tmax <= 40 else "deviates",
                                "", "max |τ| ≤ 40 N·m over the cycle (the figure's axis limits)"))
    return rows
