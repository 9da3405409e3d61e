"""forcealloc.plot: the figures draw what the data say — inf as a marked 'no μ works' bar,
NaN as 'not computed', log axes where values span decades — on the Agg backend."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import forcealloc as fa  # noqa: E402


def _texts(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def test_plot_compare_marks_inf_and_nan_and_uses_log_axes():
    table = pd.DataFrame({"method": ["a", "b", "c", "d"],
                          "walkable_mu": [0.05, math.inf, math.nan, 15.7],
                          "time_median": [1e-6, 1e-3, 2e-5, 3e-4]})
    fig = fa.plot.plot_compare(table, metrics=("walkable_mu", "time_median"))
    texts = _texts(fig)
    assert any("no μ" in t for t in texts) and any("not computed" in t for t in texts)
    ax_w, ax_t = fig.axes
    assert ax_w.get_xscale() == "log" and ax_t.get_xscale() == "log"     # 2+ decades each
    zero = fa.plot.plot_compare(table.assign(walkable_mu=[0.0, 1e-5, 1.0, 2.0]),
                                metrics=("walkable_mu",))
    assert " 0" in _texts(zero)                                      # not an invisible bar
    small = fa.plot.plot_compare(table.assign(walkable_mu=[0.5, 0.6, 0.7, 0.8]),
                                 metrics=("walkable_mu",))
    assert small.axes[0].get_xscale() == "linear" and not _texts(small)
    with pytest.raises(fa.ProblemError, match="no column"):
        fa.plot.plot_compare(table, metrics=("effort",))


def test_log_axes_label_their_decades_in_plain_text():
    """Decades as 10ⁿ (Unicode superscripts, no mathtext to parse), minor ticks unlabelled,
    and every decade of the axis labelled once it is drawn."""
    table = pd.DataFrame({"method": ["a", "b", "c"], "time_median": [2e-6, 3e-4, 5e-3]})
    fig = fa.plot.plot_compare(table, metrics=("time_median",))
    fig.canvas.draw()
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    major = {t.get_text() for t in ax.get_xticklabels()
             if t.get_text() and lo <= t.get_position()[0] <= hi}
    decades = {n for n in range(-12, 3) if lo <= 10.0 ** n <= hi}
    expected = {"10" + str(n).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")) for n in decades}
    assert decades and major == expected, (major, expected)
    assert all("$" not in t for t in major)
    assert not [t.get_text() for t in ax.get_xminorticklabels() if t.get_text()]
    fmt = ax.xaxis.get_major_formatter()
    assert fmt(1e-3, 0) == "10⁻³" and fmt(1.0, 0) == "10⁰" and fmt(100.0, 0) == "10²"
    assert fmt(3e-3, 0) == "" and fmt(0.0, 0) == ""


def test_cycle_and_stance_plots():
    c = fa.examples.chen_crawl("II", samples=20)
    cs = fa.solve_cycle(c, "socp_cone")
    fig = cs.plot()
    gait, top, bottom = fig.axes
    assert len(top.get_lines()) >= len(c.legs)
    # the gait diagram: one row of bars per leg, its bars where (and only where) it supports
    assert [t.get_text() for t in gait.get_yticklabels()] == list(c.legs)
    assert len(gait.collections) == len(c.legs) and not top.collections
    mu_line = [ln for ln in bottom.get_lines() if ln.get_linestyle() == "--"]
    assert mu_line and mu_line[0].get_ydata()[0] == pytest.approx(0.05)
    s = c.stances[3]
    sol = fa.solve(s, "socp_cone")
    f2 = s.plot(sol)
    assert f2.axes[0].get_xlabel() == "x [m]" and len(f2.axes[0].collections) >= 1
    f3 = s.plot(sol.forces, view="3d")
    assert f3.axes[0].name == "3d"
    with pytest.raises(fa.ProblemError, match="view"):
        s.plot(view="side")
    with pytest.raises(fa.ProblemError, match="forces"):
        s.plot(np.zeros((2, 3)))


def test_support_polygon_is_the_convex_hull():
    from forcealloc.plot import _hull

    P = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    H = _hull(P)
    assert len(H) == 4 and not any(np.allclose(h, [0.5, 0.5]) for h in H)


def test_compare_panels_show_small_values_round_off_and_times_readably():
    """0.05 beside 3.67 goes on a log axis (a linear one leaves a sliver); a 1e-14 residual
    beside a 4 N one is written as round-off, not drawn; a zero is written, never an
    invisible bar; times of microseconds are shown in µs."""
    table = pd.DataFrame({"method": ["a", "b", "c"],
                          "walkable_mu": [0.05, 3.67, 1.0],
                          "residual_max": [4.5e-15, 4.17, 0.0],
                          "time_median": [9e-6, 2.1e-4, 4e-5]})
    table.attrs["units"] = {"residual_max": "N or N·m", "time_median": "s"}
    fig = fa.plot.plot_compare(table, metrics=("walkable_mu", "residual_max", "time_median"))
    ax_w, ax_r, ax_t = fig.axes
    assert ax_w.get_xscale() == "log"
    texts = [t.get_text() for t in ax_r.texts]
    assert any("round-off" in t and "4e-15" in t for t in texts) and " 0" in texts
    assert len(ax_r.patches) == 1                      # only the 4.17 N residual is a bar
    assert ax_t.get_title() == "time_median [µs]"
    widths = sorted(p.get_width() + p.get_x() for p in ax_t.patches)
    np.testing.assert_allclose(widths, [9.0, 40.0, 210.0])


def test_stance_plot_keeps_arrows_and_names_inside_and_keys_the_arrow_scale():
    feet = [(-0.2, 0.15, -0.3), (0.2, 0.15, -0.3), (-0.2, -0.15, -0.3), (0.2, -0.15, -0.3)]
    stance = fa.Stance(contacts=[fa.Contact(p, mu=0.6, name=f"foot {i}") for i, p in enumerate(feet)],
                       load=fa.Wrench(force=(30.0, -20.0, -150.0)))
    sol = fa.solve(stance, "socp_cone")
    fig = stance.plot(sol)
    fig.canvas.draw()
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    P = stance.positions[:, :2]
    q = next(c for c in ax.collections if type(c).__name__ == "Quiver")
    tips = P + np.column_stack([q.U, q.V])
    for x, y in np.vstack([P, tips]):
        assert x0 < x < x1 and y0 < y < y1
    keys = [a for a in ax.artists if type(a).__name__ == "QuiverKey"]
    assert len(keys) == 1 and keys[0].text.get_text().endswith(" N")
    renderer = fig.canvas.get_renderer()
    box = ax.yaxis.label.get_window_extent(renderer)
    assert box.x0 >= 0 and box.y0 >= 0                # the y label is not cut off
