"""``forcealloc reproduce``: Jung & Baek (2000) — Figs. 6–12, the walkable-μ floor of the
actuator readings, the sensitivity study and the design by gradient (each writes its figure
and CSV and returns :class:`Verdict` rows).  Where a result depends on a choice the paper does
not make, the sensitivity study changes one at a time and shows how much."""

from __future__ import annotations

import math

import numpy as np

import forcealloc as fa

from .harness import write_table
from .reproduce_common import Verdict, judged, _fmt, _plt, _save

__all__ = ["jb_fig6", "jb_fig7_8", "jb_fig9_12", "jb_bound", "jb_sensitivity",
           "jb_gradient_study", "jb_fig10_11", "JB_EPSILON_WEIGHT"]


def _req_mu(cycle, method, **opts):
    cs = fa.solve_cycle(cycle, method, **opts)
    return fa.cycle_metrics(cs)["required_mu"], cs


def jb_fig6(out, quick, files):
    """Jung–Baek Fig. 6: the transfer leg's x-actuator force at 2.0 m/s."""
    w = fa.examples.jung_baek_wave(2.0, 0.5, samples=120 if quick else 480)
    Q = w.extras["actuator_forces"][..., 0]
    leg = 1  # the paper's "second leg"
    peak = float(np.max(np.abs(Q[:, leg][~w.support[:, leg]])))
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(w.times / w.period, np.where(w.support[:, leg], np.nan, np.abs(Q[:, leg])), label="transfer")
    ax.plot(w.times / w.period, np.where(w.support[:, leg], np.abs(Q[:, leg]), np.nan), label="support",
            alpha=0.6)
    ax.axhline(500, color="k", ls=":", lw=1, label="paper's peak ≈ 500 N")
    ax.set_xlabel("t / T")
    ax.set_ylabel("|x-actuator force| of leg 2 [N]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Jung–Baek Fig. 6: x actuator, v = 2.0 m/s, β = 1/2")
    _save(fig, out, "jung_baek_fig6", files)
    import pandas as pd

    write_table(pd.DataFrame({"t": w.times, "Qx_leg2": Q[:, leg], "support": w.support[:, leg]}), out,
                "jung_baek_fig6_actuator")
    return [judged("Jung–Baek Fig. 6", "peak transfer x-actuator force at 2.0 m/s", "≈ 500 N",
                   f"{peak:.0f} N", peak, 500.0, 0.05,
                   "the paper's \"comes up to 500 N\", read to about ±25 N",
                   "β = 1/2 at the paper's stroke 0.82 × pitch (0.77 m; this model's own optimum "
                   "is shorter, Fig. 7's row), Table-1 rods, no slider masses (the paper gives "
                   "none)")]


def _optimal_stroke(g) -> float:
    """The stroke of least μ on one speed's sweep: the vertex of the parabola through the
    grid's minimum and its two neighbours (the grid's point at an end of the sweep)."""
    g = g[np.isfinite(g.mu)].sort_values("stroke")
    if len(g) < 3:
        return math.nan
    k = int(np.argmin(g.mu.values))
    if k in (0, len(g) - 1):
        return float(g.stroke.values[k])
    x, y = g.stroke.values[k - 1:k + 2], g.mu.values[k - 1:k + 2]
    a, b, _ = np.polyfit(x, y, 2)
    return float(-b / (2 * a)) if a > 0 else float(x[1])


def _stroke_trend(half, pitch) -> Verdict:
    """Fig. 7's second claim: "as the body speed increases, the optimal stroke approaches a
    certain value, 0.77 m" — tested as: the optimum at the highest speed is nearer 0.77 m than
    at the lowest (criterion fixed before the sweep is read)."""
    speeds = sorted(half.speed.unique())
    best = {v: _optimal_stroke(half[half.speed == v]) for v in speeds}
    lo, hi = best[speeds[0]], best[speeds[-1]]
    ok = bool(np.isfinite(lo) and np.isfinite(hi) and abs(hi - 0.77) < abs(lo - 0.77))
    return Verdict("Jung–Baek Fig. 7", "optimal stroke as the speed rises (β = 1/2)",
                   "approaches 0.77 m", ", ".join(f"{b:.2f} m at {v:g} m/s" for v, b in best.items()),
                   "matches" if ok else "deviates",
                   "" if ok else "in this model the optimum shortens as the speed rises, away "
                   "from 0.77 m; where it lies depends on the body height and hip layout the "
                   "paper does not give (the sensitivity table's stroke and geometry rows)",
                   "the optimum (the parabola through the sweep's three lowest points) at the "
                   "highest speed is nearer 0.77 m than at the lowest")


def _duty_rule(n: int) -> Verdict:
    """§3.4's rule: "for a six-legged robot, it is possible to sustain the stability in the case
    that the duty factor is more than 1/2" — tested on the wave gaits themselves: at β = 1/2,
    2/3, 3/4 every sample has at least three feet down with the CoM's projection (the body
    origin) inside their support polygon; below 1/2 the lift-off phases leave instants with
    fewer than three feet down."""
    from forcealloc.centroidal import support_region
    from forcealloc.gaits import wave_phases

    margins = {}
    for beta in (0.5, 2 / 3, 0.75):
        w = fa.examples.jung_baek_wave(1.0, beta, samples=n)
        worst = math.inf
        for s in w:
            kind, A, b = support_region(s.positions[:, :2])
            worst = min(worst, float(np.min(b)) if kind == "polygon" else -math.inf)
        margins[beta] = worst
    # β < 1/2: the number of feet down at the instants between the lift-offs
    phases = wave_phases(0.45)
    t = np.linspace(0.0, 1.0, 2000, endpoint=False)
    down = ((t[:, None] - phases[None, :]) % 1.0 >= 1 - 0.45).sum(axis=1)
    fewest = int(down.min())
    ok = all(m > 0 for m in margins.values()) and fewest < 3
    return Verdict("Jung–Baek §3.4", "static stability of the wave gait against β",
                   "stable for β ≥ 1/2",
                   ", ".join(f"β = {b:.3g}: CoM ≥ {100 * m:.1f} cm inside" for b, m in margins.items())
                   + f"; β = 0.45: {fewest} feet down at times",
                   "matches" if ok else "deviates",
                   "" if ok else "a wave gait with β ≥ 1/2 leaves the CoM outside its support "
                   "polygon at some sample, or one below 1/2 keeps three feet down",
                   "for β = 1/2, 2/3, 3/4 the CoM is inside every sample's support polygon (its "
                   "smallest distance to an edge > 0), and at β = 0.45 some instant has fewer "
                   "than three feet down")


def jb_fig7_8(out, quick, files):
    """Jung–Baek Figs. 7–8: the pseudo-inverse's friction need against stroke, speed and duty factor."""
    import pandas as pd

    strokes = np.linspace(0.4, 1.2, 5 if quick else 9)
    speeds = (1.0, 1.6) if quick else (0.8, 1.0, 1.3, 1.6, 2.0)
    n = 60 if quick else 240
    rows = []
    for v in speeds:
        for S in strokes:
            w = fa.examples.jung_baek_wave(v, 0.5, stroke=S, samples=n)
            mu, cs = _req_mu(w, "pseudo_inverse")
            rows.append({"beta": 0.5, "speed": v, "stroke": S, "mu": mu,
                         "min_normal": fa.cycle_metrics(cs)["min_normal"]})
    for beta in (2 / 3, 3 / 4):
        for S in strokes:
            w = fa.examples.jung_baek_wave(1.0, beta, stroke=S, samples=n)
            mu, cs = _req_mu(w, "pseudo_inverse")
            rows.append({"beta": beta, "speed": 1.0, "stroke": S, "mu": mu,
                         "min_normal": fa.cycle_metrics(cs)["min_normal"]})
    df = pd.DataFrame(rows)
    write_table(df, out, "jung_baek_fig7_fig8_stroke")
    plt = _plt()
    pitch = fa.robots.jung_baek_hexapod().pitch
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for v, g in df[df.beta == 0.5].groupby("speed"):
        fin = np.isfinite(g.mu)
        if fin.any():                    # a speed with no finite μ has no line (and no entry)
            axes[0].plot(g.stroke / pitch, g.mu.where(fin), "o-", label=f"v = {v} m/s")
        else:
            axes[0].plot([], [], " ", label=f"v = {v} m/s: no finite μ")
    axes[0].axvline(0.82, color="k", ls=":", lw=1, label="paper's optimum, 0.82 (0.77 m)")
    axes[0].set_title("Fig. 7: β = 1/2 (pseudo-inverse)")
    for b, g in df[df.speed == 1.0].groupby("beta"):
        axes[1].plot(g.stroke / pitch, g.mu.replace(np.inf, np.nan), "o-", label=f"β = {b:.3g}")
    axes[1].set_title("Fig. 8: v = 1.0 m/s")
    for ax in axes:
        ax.set_xlabel("stroke / body pitch (0.94 m)")
        ax.set_ylabel("minimum friction coefficient")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save(fig, out, "jung_baek_fig7_fig8", files)
    verdicts = []
    half = df[df.beta == 0.5]
    fast = half[half.speed == max(speeds)]
    finite = fast[np.isfinite(fast.mu)]
    if len(finite) >= 3:
        best = finite.loc[finite.mu.idxmin()]
        ratio = best.stroke / 0.94
        interior = finite.mu.idxmin() not in (finite.index[0], finite.index[-1])
        quantity = f"optimal stroke / pitch at v = {max(speeds)} m/s, β = 1/2"
        if interior:
            verdicts.append(judged(
                "Jung–Baek Fig. 7", quantity, "≈ 0.82 (0.77 m), convex curve",
                f"{ratio:.2f} ({best.stroke:.2f} m), convex", ratio, 0.82, 0.05,
                "the paper's 0.77 m / 0.94 m; the sweep's grid is 0.1 m",
                f"convex, with its optimum at stroke/pitch {ratio:.2f}: where it lies depends on "
                "the body height and hip layout the paper does not give (the sensitivity "
                "table's stroke and geometry rows)"))
        else:
            verdicts.append(Verdict("Jung–Baek Fig. 7", quantity, "≈ 0.82 (0.77 m), convex curve",
                                    f"{ratio:.2f} ({best.stroke:.2f} m), at the sweep's end",
                                    "deviates", "no interior minimum on the stroke grid",
                                    "an interior minimum of μ over the strokes (convex)"))
    else:
        slow = half[half.speed == min(speeds)]
        fin = slow[np.isfinite(slow.mu)]
        where = (f"at v = {min(speeds)} m/s the curve is convex with its minimum at stroke/pitch "
                 f"{fin.loc[fin.mu.idxmin()].stroke / 0.94:.2f}" if len(fin) >= 2 else "")
        verdicts.append(Verdict("Jung–Baek Fig. 7", f"optimal stroke / pitch at v = {max(speeds)} m/s, β = 1/2",
                                "≈ 0.82 (0.77 m), convex curve", "no finite μ",
                                "cannot match",
                                "with the legs' full momentum rates in the load, tripod support needs a foot "
                                "to pull (f_z < 0) at these speeds; " + where))
    at1 = df[df.speed == 1.0].groupby("beta").mu.apply(lambda s: float(np.nanmin(s.replace(np.inf, np.nan))))
    order = list(at1.sort_index().values)
    verdicts.append(_stroke_trend(half, pitch))
    verdicts.append(_duty_rule(n))
    grows = bool(all(np.diff(order) > 0))
    falls = {}
    for b, g in df[(df.speed == 1.0) & (df.beta > 0.5)].groupby("beta"):
        mu = g.sort_values("stroke").mu.replace(np.inf, np.nan).values
        falls[b] = bool(np.all(np.isfinite(mu)) and np.all(np.diff(mu) <= 1e-9))
    both = grows and all(falls.values())
    verdicts.append(Verdict("Jung–Baek Fig. 8", "min μ over strokes for β = 1/2, 2/3, 3/4 (v = 1.0)",
                            "grows with β; decreases with stroke for β > 1/2",
                            ", ".join(_fmt(x, 3) for x in order) + "; falls with stroke for β = "
                            + (", ".join(f"{b:.3g}: {'yes' if f else 'no'}" for b, f in falls.items())),
                            "matches" if both else "partial match" if grows or any(falls.values())
                            else "deviates",
                            "" if both else
                            ("more legs on the ground share the load: the normal force per foot "
                             "falls faster than the tangential demand" if not grows else
                             "for β > 1/2 the required μ does not fall at every step of the stroke "
                             "sweep"),
                            "the least μ over strokes grows with β, and for β = 2/3 and 3/4 μ "
                            "does not rise at any step of the stroke sweep"))
    return verdicts


#: ε of eq. (12) in the reproductions: the paper's "ε = 0.3" read as a fraction of the weight
#: per sample (its upper 0.5 is in the sensitivity study); the ε sweep shows 0.3 is above the
#: switch — the largest normal-force step the cycle needs — so the cycle stays feasible.
JB_EPSILON_WEIGHT = 0.3
JB_PAPER_MU = {"pseudo_inverse": 0.763, "jung_baek_target": 0.537, "jung_baek_opt": 0.561}
JB_METHODS = (("pseudo_inverse", {}), ("jung_baek_target", {"alpha": 0.5}),
              ("jung_baek_opt", {"alpha": 0.5, "epsilon_weight": JB_EPSILON_WEIGHT}))


def _bars(ax, x, values, width, label, cap):
    """Bars of walkable μ: finite values as they are; inf drawn to ``cap`` hatched and marked
    "inf" (no μ ≤ 10 works); NaN marked "n/a" (not computed)."""
    finite = [v if np.isfinite(v) else 0.0 for v in values]
    bars = ax.bar(x, finite, width, label=label)
    for xi, v, b in zip(x, values, bars):
        if v == math.inf:
            ax.bar(xi, cap, width, fill=False, hatch="//", edgecolor=b.get_facecolor())
            ax.text(xi, cap, "inf", ha="center", va="bottom", fontsize=8)
        elif not np.isfinite(v):
            ax.text(xi, 0.02, "n/a", ha="center", va="bottom", fontsize=8)
        else:
            ax.text(xi, v, f"{v:.3g}", ha="center", va="bottom", fontsize=7)


def jb_fig9_12(out, quick, files):
    """Jung–Baek Figs. 9 and 12: friction over the cycle and walkable μ of the three methods,
    on the default model (Table 1's hexagon, body height 1.0 m, swing 0.02 m, the exact load,
    tangential forces along the driving direction)."""
    import pandas as pd

    n = 60 if quick else 240
    rtol = 1e-3 if not quick else 1e-2
    w = fa.examples.jung_baek_wave(1.6, 2 / 3, samples=n)
    res = {m: fa.walkable_mu(w, m, rtol=rtol, **opts) for m, opts in JB_METHODS}
    # the other reading of the tangential forces the paper leaves open (eq. 10's |f_x| could
    # be the whole tangential force, or its driving part with a lateral rest): min-norm lateral
    w_lat = fa.examples.jung_baek_wave(1.6, 2 / 3, samples=n, tangential="min-norm")
    res_lat = {m: fa.walkable_mu(w_lat, m, rtol=rtol, **opts) for m, opts in JB_METHODS}
    extra = {"jung_baek_opt, no ε": fa.walkable_mu(w, "jung_baek_opt", rtol=rtol, alpha=0.5),
             "socp_cone": fa.walkable_mu(w, "socp_cone", rtol=rtol)}
    pi = fa.solve_cycle(w, "pseudo_inverse")
    tv = fa.solve_cycle(w, "jung_baek_target", alpha=0.5)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.0))
    for cs, name in ((pi, "pseudo-inverse"), (tv, "target vector, α = 0.5")):
        ax.plot(w.times / w.period, np.nanmax(cs.friction_ratio, axis=1), label=name)
    ax.axhline(JB_PAPER_MU["pseudo_inverse"], color="C0", ls=":", lw=1,
               label="paper's walkable μ, pseudo-inverse (0.763)")
    ax.axhline(JB_PAPER_MU["jung_baek_target"], color="C1", ls=":", lw=1,
               label="paper's walkable μ, target (0.537)")
    ax.set_xlabel("t / T")
    ax.set_ylabel("max |f_t| / f_z over the feet")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2,
              frameon=False)                 # below the axes: inside, it hid a peak
    ax.set_title("Jung–Baek Fig. 9: v = 1.6 m/s, β = 2/3")
    _save(fig, out, "jung_baek_fig9", files)
    tab = pd.DataFrame([{"method": m, "paper_mu": JB_PAPER_MU[m], "our_walkable_mu": res[m]}
                        for m in JB_PAPER_MU]
                       + [{"method": m, "paper_mu": math.nan, "our_walkable_mu": v} for m, v in extra.items()])
    write_table(tab, out, "jung_baek_fig12_walkable")
    fig, ax = plt.subplots(figsize=(6, 3.4))
    x = np.arange(3)
    ours = [res[m] for m in JB_PAPER_MU]
    cap = 1.1 * max([v for v in ours + list(JB_PAPER_MU.values()) if np.isfinite(v)])
    _bars(ax, x - 0.2, list(JB_PAPER_MU.values()), 0.4, "paper", cap)
    _bars(ax, x + 0.2, ours, 0.4, "ours (default model)", cap)
    ax.set_xticks(x, ["pseudo-inverse", "target vector", f"optimised (ε = {JB_EPSILON_WEIGHT} W)"])
    ax.set_ylabel("walkable μ")
    ax.legend(fontsize=8)
    ax.set_title("Jung–Baek Fig. 12: v = 1.6 m/s, β = 2/3, α = 0.5")
    _save(fig, out, "jung_baek_fig12", files)
    reason = ("tangential forces along the pantographs' driving direction (eq. 10's |f_x|): M_z "
              "is balanced by f_x alone, which raises every method's need; the sensitivity table "
              "gives the min-norm lateral split (closer to the paper) and the other open "
              "choices; optimisation without ε "
              f"{_fmt(extra['jung_baek_opt, no ε'], 3)}, socp_cone {_fmt(extra['socp_cone'], 3)}")
    peak_pi = float(np.nanmax(pi.friction_ratio))
    peak_tv = float(np.nanmax(tv.friction_ratio))
    lower = peak_tv < peak_pi * (1 - 1e-3)
    fig9 = Verdict("Jung–Baek Fig. 9", "peak friction need over the cycle: target vs pseudo-inverse",
                   "the target vector lowers it", f"{_fmt(peak_tv, 3)} vs {_fmt(peak_pi, 3)}",
                   "matches" if lower else "deviates",
                   "" if lower else "the worst sample is one the target vector cannot relieve",
                   "the target vector's peak ratio below the pseudo-inverse's by more than 0.1 %")
    err = {name: float(np.mean([abs(r[m] - JB_PAPER_MU[m]) / JB_PAPER_MU[m] for m in JB_PAPER_MU]))
           for name, r in (("driving", res), ("min-norm lateral", res_lat))}
    closest = min(err, key=err.get)
    why = ("the paper prints three digits; our walkable μ is converged in the sampling to 1 % "
           "(fa.metrics.CONVERGENCE_RTOL)")
    lat_reason = (f"min-norm lateral tangential forces (the reading closest to the paper: mean "
                  f"error {100 * err['min-norm lateral']:.0f} % against {100 * err['driving']:.0f} % "
                  "with the driving split): M_z is balanced by lateral forces too, which the "
                  "driving split cannot use" if closest == "min-norm lateral" else
                  "min-norm lateral tangential forces (the driving split is closer to the paper)")
    v = [fig9]
    for m in JB_PAPER_MU:
        v.append(judged("Jung–Baek Fig. 12", f"walkable μ: {m}", f"{JB_PAPER_MU[m]}", _fmt(res[m], 3),
                        res[m], JB_PAPER_MU[m], 0.01, why, reason))
        v.append(judged("Jung–Baek Fig. 12", f"walkable μ: {m}, min-norm lateral tangential forces"
                        + (" (closest reading)" if closest == "min-norm lateral" else ""),
                        f"{JB_PAPER_MU[m]}", _fmt(res_lat[m], 3), res_lat[m], JB_PAPER_MU[m], 0.01,
                        why, lat_reason))
    order = sorted(JB_PAPER_MU, key=lambda m: -res[m] if np.isfinite(res[m]) else -math.inf)
    paper_order = ["pseudo_inverse", "jung_baek_opt", "jung_baek_target"]
    verdict = ("matches" if order == paper_order else
               "partial match" if order[0] == "pseudo_inverse" else "deviates")
    v.append(Verdict("Jung–Baek Fig. 12", "ordering pseudo-inverse > optimised > target",
                     "0.763 > 0.561 > 0.537",
                     " > ".join(f"{m.replace('jung_baek_', '')} {_fmt(res[m], 3)}" for m in order),
                     verdict, "" if verdict == "matches" else
                     "the pseudo-inverse needs the most friction, as in the paper; the optimised "
                     "and target-vector results are in the other order (the target vector pulls "
                     "normal forces towards the driving forces without the no-slip bound (10))",
                     "matches: the paper's order of the three walkable μ; partial match: the "
                     "pseudo-inverse needs the most, the other two swap"))
    return v


def jb_bound(out, quick, files):
    """The walkable-μ floor of the literal actuator reading: Σ|f_t| ≥ |F_x| and Σ f_n = |F_z|
    give max_i |f_t,i| / f_n,i ≥ |F_x| / |F_z| at every sample (the mediant inequality)."""
    n = 60 if quick else 240
    rows = []
    for reaction in ("momentum", "actuator", "actuator_hip"):
        w = fa.examples.jung_baek_wave(1.6, 2 / 3, samples=n, reaction=reaction)
        W = np.array([s.wrench for s in w.stances])
        rows.append((reaction, float(np.max(np.abs(W[:, 0]) / np.abs(W[:, 2])))))
    b = dict(rows)
    return [Verdict("Jung–Baek Fig. 12", "walkable-μ floor max |F_x|/|F_z| (no method walks below it)",
                    "0.537 (target), 0.561 (optimised)",
                    ", ".join(f"{r} {_fmt(v, 3)}" for r, v in rows),
                    "cannot match" if min(b["actuator"], b["actuator_hip"]) > 0.561 else "matches",
                    "some foot needs |f_t|/f_n ≥ |F_x|/|F_z| (mediant inequality on Σ f_t = −F_x, "
                    "Σ f_n = −F_z); under the literal actuator readings the two swinging legs' "
                    f"x-load reaches {_fmt(b['actuator_hip'], 2)}–{_fmt(b['actuator'], 2)} of the "
                    "weight, above the paper's 0.537 / 0.561: its transfer force must have been "
                    f"smaller; the exact momentum load's floor is {_fmt(b['momentum'], 2)}",
                    "cannot match when both literal actuator readings' floors exceed the "
                    "paper's 0.561: no method can then walk where the paper's did")]


#: The sensitivity study: (parameter, value, jung_baek_wave keywords, methods' extra options).
JB_SENSITIVITY = (
    ("default", "—", {}, {}),
    ("swing height [m]", 0.0, {"swing_height": 0.0}, {}),
    ("swing height [m]", 0.05, {"swing_height": 0.05}, {}),
    ("swing height [m]", 0.1, {"swing_height": 0.1}, {}),
    ("hips", "rectangle ±0.35", {"layout": "rectangle", "half_width": 0.35}, {}),
    ("hips", "rectangle ±0.94", {"layout": "rectangle", "half_width": 0.94}, {}),
    ("body height [m]", 1.2, {"height": 1.2}, {}),
    ("stroke [m] (β = 2/3)", 0.6, {"stroke": 0.6}, {}),
    ("stroke [m] (β = 2/3)", 0.7, {"stroke": 0.7}, {}),
    ("stroke [m] (β = 2/3)", 0.85, {"stroke": 0.85}, {}),
    ("stroke [m] (β = 2/3)", 0.94, {"stroke": 0.94}, {}),
    ("load reading", "actuator", {"reaction": "actuator"}, {}),
    ("load reading", "actuator_hip", {"reaction": "actuator_hip"}, {}),
    ("W (actuator reading)", "body only", {"reaction": "actuator", "weight": "body"}, {}),
    ("tangential", "min-norm lateral", {"tangential": "min-norm"}, {}),
    ("ε [W per sample]", 0.2, {}, {"jung_baek_opt": {"epsilon_weight": 0.2}}),
    ("ε [W per sample]", 0.5, {}, {"jung_baek_opt": {"epsilon_weight": 0.5}}),
    ("target rescaled to ‖A⁺w‖", "no", {}, {"jung_baek_target": {"normalize": False},
                                            "jung_baek_opt": {"normalize": False}}),
)


#: The gradient study's box (stroke [m], body height [m]): the stroke sweep's range, and body
#: heights the pantograph reaches at every stroke in it.
JB_DESIGN_BOX = {"stroke": (0.4, 1.2), "height": (0.8, 1.2)}


def _descend(make, method, x0, box, *, iters=30, step0=0.1, min_step=1e-3, rtol=1e-4):
    """Projected gradient descent with backtracking (stopping once a step gains less than
    ``rtol`` of μ) on a cycle's walkable μ (a method that
    ignores μ: its required μ) over gait parameters; the gradient by
    :func:`forcealloc.required_mu_gradient` — at a kink of the maximum (tied ratios) the
    steepest-descent direction of its subdifferential.  Returns (path [(params, μ)], cycle
    solves)."""
    x = dict(x0)
    cs = fa.solve_cycle(make(**x), method)
    mu, solves = cs.required_mu, 1
    path = [(dict(x), mu)]
    step = step0
    for _ in range(iters):
        g = fa.required_mu_gradient(make(**x), method, solution=cs, gait=make, gait_params=x,
                                    on_tie="subgradient").gait
        norm = math.sqrt(sum(v * v for v in g.values()))
        if norm <= 1e-9:                      # stationary (a kink where tied ratios balance)
            break
        while step >= min_step:
            trial = {k: float(np.clip(x[k] - step * g[k] / norm, *box[k])) for k in x}
            cs_t = fa.solve_cycle(make(**trial), method)
            solves += 1
            if np.isfinite(cs_t.required_mu) and cs_t.required_mu < mu:
                gain = mu - cs_t.required_mu
                x, mu, cs = trial, cs_t.required_mu, cs_t
                path.append((dict(x), mu))
                step *= 1.5
                break
            step *= 0.5
        else:
            break
        if gain <= rtol * mu:                 # converged: steps no longer pay
            break
    return path, solves


def jb_gradient_study(out, quick, files):
    """Gradient descent on Jung & Baek's stroke and body height (v = 1.0 m/s, β = 1/2, the
    pseudo-inverse of Figs. 7–8, whose walkable μ is its required μ) against the grid."""
    import pandas as pd

    n = 48 if quick else 96
    pitch = fa.robots.jung_baek_hexapod().pitch

    def make(stroke, height):
        return fa.examples.jung_baek_wave(1.0, 0.5, stroke=stroke, samples=n, height=height)

    path, solves = _descend(make, "pseudo_inverse", {"stroke": 0.82 * pitch, "height": 1.0},
                            JB_DESIGN_BOX)
    strokes = np.linspace(*JB_DESIGN_BOX["stroke"], 5 if quick else 7)
    heights = np.linspace(*JB_DESIGN_BOX["height"], 3 if quick else 5)      # 1.0 m among them
    grid = np.array([[fa.solve_cycle(make(S, h), "pseudo_inverse").required_mu for S in strokes]
                     for h in heights])
    rows = [{"kind": "descent", "step": i, "stroke": p["stroke"], "height": p["height"], "mu": m}
            for i, (p, m) in enumerate(path)]
    rows += [{"kind": "grid", "step": -1, "stroke": S, "height": h, "mu": grid[a, b]}
             for a, h in enumerate(heights) for b, S in enumerate(strokes)]
    write_table(pd.DataFrame(rows), out, "jung_baek_gradient_study")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.6))
    shown = np.where(np.isfinite(grid), grid, np.nan)
    im = ax.pcolormesh(strokes / pitch, heights, shown, shading="nearest", cmap="viridis")
    fig.colorbar(im, ax=ax, label="walkable μ (pseudo-inverse)")
    bad = ~np.isfinite(grid)
    if bad.any():
        hs, ss = np.meshgrid(heights, strokes, indexing="ij")
        ax.plot(ss[bad] / pitch, hs[bad], "x", color="r", label="no μ works (a foot pulls)")
    px = [p["stroke"] / pitch for p, _ in path]
    py = [p["height"] for p, _ in path]
    ax.plot(px, py, ".-", color="tab:orange", label=f"gradient descent ({solves} cycle solves)")
    ax.plot(px[-1], py[-1], "*", color="tab:orange", ms=12)
    a, b = np.unravel_index(np.nanargmin(shown), shown.shape)
    ax.plot(strokes[b] / pitch, heights[a], "s", mfc="none", mec="tab:cyan", ms=12, mew=2,
            label=f"grid optimum ({grid.size} solves)")
    ax.set_xlabel("stroke / body pitch (0.94 m)")
    ax.set_ylabel("body height [m]")
    ax.set_title("v = 1.0 m/s, β = 1/2: walkable μ over stroke and body height")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    _save(fig, out, "jung_baek_gradient_study", files)
    mu_gd, mu_grid = path[-1][1], float(np.nanmin(shown))
    one_d = grid[int(np.argmin(np.abs(heights - 1.0)))]          # the stroke sweep at 1.0 m
    best = path[-1][0]
    return [Verdict("Jung–Baek design by gradient",
                    "min walkable μ over stroke and body height (v = 1.0, β = 1/2, pseudo-inverse)",
                    "— (the paper sweeps the stroke at one height)",
                    f"μ {mu_gd:.3f} at stroke/pitch {best['stroke'] / pitch:.2f}, height "
                    f"{best['height']:.2f} m in {solves} cycle solves; the grid's best {mu_grid:.3f} "
                    f"in {grid.size}, the stroke sweep's {np.nanmin(one_d):.3f} in {len(strokes)}",
                    "study", "gradients by fa.required_mu_gradient (the arg-max rule, the gait's "
                    "derivative by central differences of its generator)")]


def jb_sensitivity(out, quick, files):
    """How walkable μ at 1.6 m/s, β = 2/3 depends on what the paper leaves open (one row per
    setting, every other setting at its default), and the ε switch."""
    import pandas as pd

    n, rtol = (48, 2e-2) if quick else (96, 2e-2)
    rows = []
    for param, value, kw, extra in JB_SENSITIVITY:
        w = fa.examples.jung_baek_wave(1.6, 2 / 3, samples=n, **kw)
        row = {"parameter": param, "value": value}
        for m, opts in JB_METHODS:
            row[m] = fa.walkable_mu(w, m, rtol=rtol, **{**opts, **extra.get(m, {})})
        rows.append(row)
    df = pd.DataFrame(rows)
    write_table(df, out, "jung_baek_sensitivity")
    w = fa.examples.jung_baek_wave(1.6, 2 / 3, samples=n)
    eps = (0.05, 0.1, 0.2, 0.3, 0.5) if not quick else (0.1, 0.3)
    sweep = pd.DataFrame([{"epsilon_weight": e, "walkable_mu": fa.walkable_mu(
        w, "jung_baek_opt", rtol=rtol, alpha=0.5, epsilon_weight=e)} for e in eps])
    none = fa.walkable_mu(w, "jung_baek_opt", rtol=rtol, alpha=0.5)
    write_table(sweep, out, "jung_baek_epsilon_switch")
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [3, 1.3]})
    labels = [f"{p}: {v}" for p, v in zip(df.parameter, df.value)]
    y = np.arange(len(df))
    cap = 1.1 * np.nanmax(np.where(np.isfinite(df[[m for m, _ in JB_METHODS]].values),
                                   df[[m for m, _ in JB_METHODS]].values, np.nan))
    floor = 0.1
    for k, (m, _) in enumerate(JB_METHODS):
        vals = df[m].values
        yk = y + 0.27 * (k - 1)
        axes[0].barh(yk, np.where(np.isfinite(vals), vals, 0.0) - floor, 0.27, left=floor,
                     label=m, color=f"C{k}")
        for yi, v in zip(yk, vals):
            if v == math.inf:                      # no μ ≤ 10 works: a hatched bar to the edge
                axes[0].barh(yi, cap - floor, 0.27, left=floor, fill=False, hatch="//",
                             edgecolor=f"C{k}")
            elif not np.isfinite(v):
                axes[0].text(floor, yi, " n/a", va="center", fontsize=6)
    values = df[[m for m, _ in JB_METHODS]].to_numpy(dtype=float)
    for yi, row in zip(y, values):                 # one "inf" label per setting, not per bar
        inf = [m for (m, _), v in zip(JB_METHODS, row) if v == math.inf]
        if inf:
            axes[0].text(cap, yi, " inf: " + ("all" if len(inf) == len(row) else ", ".join(inf)),
                         va="center", fontsize=6, clip_on=False)
    for m, c in zip(JB_PAPER_MU, ("C0", "C1", "C2")):
        axes[0].axvline(JB_PAPER_MU[m], color=c, ls=":", lw=1)
    axes[0].set_yticks(y, labels, fontsize=7)
    axes[0].invert_yaxis()
    axes[0].set_xscale("log")
    axes[0].set_xlim(floor, cap)
    axes[0].set_xlabel("walkable μ, log scale (dotted: the paper's; hatched: inf)")
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_title("Jung–Baek sensitivity, v = 1.6 m/s, β = 2/3 (inf: no μ ≤ 10 works)")
    fin = sweep[np.isfinite(sweep.walkable_mu)]
    axes[1].plot(sweep.epsilon_weight, np.where(np.isfinite(sweep.walkable_mu), sweep.walkable_mu,
                                                np.nan), "o-", label="with ε")
    top = 1.2 * max([v for v in list(sweep.walkable_mu) + [none] if np.isfinite(v)] or [1.0])
    bad = ~np.isfinite(sweep.walkable_mu)
    if bad.any():                                  # on the top edge, marked: not a μ value
        axes[1].plot(sweep.epsilon_weight[bad], np.ones(int(bad.sum())), "^", color="C3",
                     transform=axes[1].get_xaxis_transform(), clip_on=False, ms=7,
                     label="inf: every μ ≤ 10 fails (drawn on the top edge)")
    axes[1].set_ylim(0, top)
    if np.isfinite(none):
        axes[1].axhline(none, color="k", ls="--", lw=1, label="without ε")
    axes[1].set_xlabel("ε [fraction of the weight per sample]")
    axes[1].set_ylabel("walkable μ (jung_baek_opt)")
    axes[1].legend(fontsize=7, loc="lower left")
    axes[1].set_title("ε acts as a switch", pad=12)
    fig.tight_layout()
    _save(fig, out, "jung_baek_sensitivity", files)
    switch = float(fin.epsilon_weight.min()) if len(fin) else math.nan
    return [Verdict("Jung–Baek sensitivity", "walkable μ vs what the paper leaves open",
                    "—", f"{len(df)} settings; ε switch between "
                         f"{_fmt(float(sweep.epsilon_weight[sweep.epsilon_weight < switch].max()), 2) if np.isfinite(switch) and (sweep.epsilon_weight < switch).any() else '—'}"
                         f" and {_fmt(switch, 2)} W", "table",
                    "jung_baek_sensitivity.md: swing height, hip layout, body height, stroke, load "
                    "reading, W, tangential split, ε and the target's rescaling, one at a time; "
                    f"its rows use {n} samples and walkable μ to {100 * rtol:g} % (18 settings × 3 "
                    "methods), so its default row differs from Fig. 12's (240 samples, 0.1 %) by "
                    "that resolution only")]


def _best_alpha(g):
    """(row of the least μ, least and largest α within round-off (1e-9) of it): the least μ
    is often reached on a plateau of α (the worst sample is one α does not change), and every
    α on it is a best α — not the one ``idxmin`` happens to land on after round-off."""
    best = g.loc[g.mu.idxmin()]
    flat = g[g.mu <= best.mu * (1 + 1e-9)].alpha
    return best, float(flat.min()), float(flat.max())


def jb_fig10_11(out, quick, files):
    """Jung–Baek Figs. 10–11: the target vector's weight α and the duty factor."""
    import pandas as pd

    n = 60 if quick else 240
    alphas = np.linspace(0, 1, 5 if quick else 11)
    rows = []
    for v in (0.8, 1.0):
        w = fa.examples.jung_baek_wave(v, 3 / 4, samples=n)
        for a in alphas:
            rows.append({"speed": v, "alpha": a, "mu": _req_mu(w, "jung_baek_target", alpha=a)[0]})
    df10 = pd.DataFrame(rows)
    rows = []
    for beta in (0.5, 2 / 3, 3 / 4):
        w = fa.examples.jung_baek_wave(1.0, beta, samples=n)
        rows.append({"beta": beta, "pseudo_inverse": _req_mu(w, "pseudo_inverse")[0],
                     "target_alpha_0.5": _req_mu(w, "jung_baek_target", alpha=0.5)[0]})
    df11 = pd.DataFrame(rows)
    write_table(df10, out, "jung_baek_fig10_alpha")
    write_table(df11, out, "jung_baek_fig11_duty")
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    for v, g in df10.groupby("speed"):
        axes[0].plot(g.alpha, g.mu.replace(np.inf, np.nan), "o-", label=f"v = {v} m/s")
    axes[0].axvspan(0.2, 0.5, color="0.5", alpha=0.15, label="paper's best α, 0.2–0.5")
    axes[0].set_xlabel("α")
    axes[0].set_title("Fig. 10: β = 3/4")
    axes[1].plot(df11.beta, df11.pseudo_inverse.replace(np.inf, np.nan), "o-", label="without (pseudo-inverse)")
    axes[1].plot(df11.beta, df11["target_alpha_0.5"].replace(np.inf, np.nan), "s-", label="with target, α = 0.5")
    axes[1].set_xlabel("duty factor")
    axes[1].set_title("Fig. 11: v = 1.0 m/s")
    for ax in axes:
        ax.set_ylabel("required μ")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save(fig, out, "jung_baek_fig10_fig11", files)
    verdicts = []
    for v, g in df10.groupby("speed"):
        best, lo_a, hi_a = _best_alpha(g)
        base = g[g.alpha == 0].mu.iloc[0]
        helps = best.mu < base * (1 - 1e-3)            # a gain of 0.1 %, not round-off
        inside = helps and 0.2 <= lo_a and hi_a <= 0.5
        meets = helps and lo_a <= 0.5 and hi_a >= 0.2
        good = inside
        where = f"α = {lo_a:.2g}" if lo_a == hi_a else f"α ∈ [{lo_a:.2g}, {hi_a:.2g}]"
        if good:
            why = ""
        elif meets:
            why = (f"the least μ holds on a plateau, {where}: it meets the paper's 0.2–0.5 but "
                   "extends beyond it (the required μ is set by one sample that α stops changing "
                   "once the target has unloaded it)")
        elif helps:
            why = (f"the target vector helps, but most at {where}: with the legs' momentum "
                   "rates in the load the tangential demands differ from the paper's actuator forces")
        else:
            why = ("no α lowers the required μ: the worst sample is one where a foot with little "
                   "tangential demand is unloaded by the target, or where A has no null space")
        verdicts.append(Verdict("Jung–Baek Fig. 10", f"best α at v = {v} m/s, β = 3/4", "0.2–0.5 (a suitable α exists)",
                                f"{where} (μ {_fmt(best.mu, 3)} vs {_fmt(base, 3)} at α = 0)",
                                "matches" if good else "close" if meets else "deviates", why,
                                "matches: the α of least μ (its plateau, to the search's "
                                "tolerance) lies within 0.2–0.5 and beats α = 0 by > 0.1 %; "
                                "close: the plateau meets 0.2–0.5 but extends beyond it"))
    gain = (df11.pseudo_inverse - df11["target_alpha_0.5"]).values
    gain = np.where(np.abs(gain) < 1e-6, 0.0, gain)      # round-off is no gain
    good = bool(np.all(np.isfinite(gain)) and np.all(np.diff(gain) < 0))
    verdicts.append(Verdict("Jung–Baek Fig. 11", "gain of the target vector for β = 1/2, 2/3, 3/4 (v = 1.0)",
                            "larger for smaller β", ", ".join(f"{g:.3f}" for g in gain),
                            "matches" if good else "deviates",
                            "" if good else "at β = 1/2 three feet support and the vertical subsystem has no "
                            "null space, so the target vector cannot change the normal forces (gain 0); the "
                            "paper's larger gain there is not reproducible with eq. (5)",
                            "the gain (pseudo-inverse's required μ − the target's) strictly falls "
                            "as β rises"))
    return verdicts
