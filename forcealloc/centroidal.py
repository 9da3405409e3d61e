r"""A centre-of-mass plan for a contact schedule: the body sways so that its loads balance.

A gait of :mod:`forcealloc.gaits` moves the feet in the body frame while the body travels at
constant velocity.  Real quadruped controllers do not command such a body: in a crawl's
three-leg phases the centre of mass would leave the support triangle, in a trot's two-leg
phases the load line would miss the diagonal, and no force distribution could balance it.
This module plans the horizontal offset c(t) of the centre of mass from the constant-velocity
body origin, periodic over the cycle, so that every sample's load is one a robot walking that
schedule would produce.

Model
-----
The body is a point mass m at height h above flat ground (h = −mean foot height in the body
frame), translating without rotating: the cart-table / linear inverted pendulum of S. Kajita,
F. Kanehiro, K. Kaneko, K. Fujiwara, K. Harada, K. Yokoi, H. Hirukawa, "Biped walking pattern
generation by using preview control of zero-moment point", ICRA 2003, eq. (6):

    zmp(t) = c(t) − (h / g) c̈(t)                                          (horizontal, 2-D)

The load on the body (docs/conventions.md: everything acting on it besides the feet) is then
gravity plus d'Alembert's inertial force, F = (−m c̈_x, −m c̈_y, −m g), M = 0 about the CoM,
with the feet at p_i(t) − c(t) relative to it.  Point feet on flat ground balance it (with
enough friction) exactly when the zero-moment point lies in the support polygon, the convex
hull of the supporting feet (M. Vukobratović, B. Borovac, "Zero-moment point — thirty five
years of its life", Int. J. Humanoid Robotics 1(1), 2004).

Plan (a convex QP over the path)
--------------------------------
On the cycle's samples t_0 < … < t_{N−1} (periodic, spacings Δ_k), with c̈ by the periodic
second difference c̈_k = 2[(c_{k+1} − c_k)/Δ_k − (c_k − c_{k−1})/Δ_{k−1}] / (Δ_{k−1} + Δ_k):

    minimise    Σ_k ½(Δ_{k−1} + Δ_k) ‖c̈_k‖² + ρ Σ_k ‖c_k‖²                 (ρ = 1e-6 s⁻³)
    subject to  zmp_k ∈ S_k ⊖ margin                              (every sample; both gaits)
                c_k   ∈ S_k ⊖ margin                              (mode "static" only)

S_k ⊖ margin is the support polygon shrunk by ``margin`` [m] (each edge moved inward;
McGhee & Frank's stability margin, "On the stability properties of quadruped creeping gaits",
Math. Biosci. 3, 1968); with two feet down it is the segment between them less ``margin`` at
each end (the ZMP must lie *on* the line: an equality).  At a touch-down sample the region
of the phase that ends there is imposed instead of the new one (it lies inside it), so the
margin holds on both sides of every contact event.  This is the ZMP-constrained
body-trajectory QP of M. Kalakrishnan, J. Buchli,
P. Pastor, M. Mistry, S. Schaal, "Fast, robust quadruped locomotion over challenging
terrain", ICRA 2010, Sec. III-C (there quintic splines and a preview horizon; here the
samples themselves and the whole periodic cycle at once, P.-B. Wieber's formulation,
"Trajectory free linear model predictive control for stable walking in the presence of
strong perturbations", Humanoids 2006).

* ``mode="static"`` (crawl, wave: at least three feet down at all times) — the CoM itself
  keeps the margin (statically stable: the robot could stop at any instant) and so does the
  ZMP (its loads balance while it moves).
* ``mode="dynamic"`` (trot, pace: two feet down) — the ZMP alone; the CoM sways across the
  diagonals as the inverted pendulum requires, c̈_⊥ = (g/h) (c − p)_⊥ on a support line.

Scope: crawls, waves and trots.  A pace or a bound (``fa.gaits.trot(pairs=...)`` with lateral
or fore-aft pairs) has a plan too, but its zero-moment point must cross from one support line
to the other within the short four-leg phase: on Go1 at β = 0.6 the bound's CoM accelerates at
8.7 m/s² (beyond μ g at μ = 0.6) — real bounds pitch the body, which this model leaves out.

Deviations: no angular momentum (the body does not pitch or roll), flat ground, massless
legs (a robot's own leg dynamics add to the load where it models them, as the gaits do);
the margin is a Euclidean distance to the polygon's edges in the horizontal plane.  When no
path keeps the requested margin, :func:`plan_com` raises :class:`~forcealloc.ProblemError`
with the largest one that exists (the same constraints with the margin a variable, an LP).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import ProblemError
from .stance import Wrench, _Frozen, freeze_arrays

__all__ = ["CentroidalPlan", "plan_com", "support_region", "G"]

#: Gravity [m/s²] of the plan (the robots' and gaits' value).
G = 9.81
#: Weight of ‖c‖² in the objective [s⁻³]: fixes the path where the acceleration leaves it free.
RHO = 1e-6
MODES = ("static", "dynamic")


@dataclass(frozen=True, eq=False)
class CentroidalPlan(_Frozen):
    """A periodic centre-of-mass plan (:func:`plan_com`).

    ``times`` (N,) and ``period`` [s]; ``com`` (N, 3) the CoM's offset from the
    constant-velocity body origin [m] (z = 0), ``com_velocity``, ``com_acceleration`` (N, 3);
    ``zmp`` (N, 2) the zero-moment point in the constant-velocity body frame; ``height`` h
    [m]; ``margin`` the margin imposed [m]; ``mode`` "static" or "dynamic"; ``com_margin`` and
    ``zmp_margin`` (N,) the distance of the CoM and of the ZMP inside their support polygon,
    measured on the plan (for a two-foot sample: along the segment, the ZMP's distance off
    the line in ``zmp_offline``)."""

    times: np.ndarray
    period: float
    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    height: float
    margin: float
    mode: str
    com_margin: np.ndarray
    zmp_margin: np.ndarray
    zmp_offline: np.ndarray

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(c, c̈) at any time t (periodic, linear between the samples)."""
        tt = np.concatenate([self.times, [self.times[0] + self.period]])
        x = float(t) % self.period
        c = np.array([np.interp(x, tt, np.r_[self.com[:, j], self.com[0, j]]) for j in range(3)])
        a = np.array([np.interp(x, tt, np.r_[self.com_acceleration[:, j],
                                             self.com_acceleration[0, j]]) for j in range(3)])
        return c, a

    def load(self, mass: float, t: float, base: Wrench | None = None) -> Wrench:
        """The body load at t: ``base`` (default the weight m g) plus the inertial force
        −m c̈ (no moment about the CoM: the body does not rotate)."""
        _, a = self.at(t)
        w = Wrench(force=(0.0, 0.0, -mass * G)) if base is None else base
        return Wrench(force=np.asarray(w.force) - mass * a, moment=w.moment)


def _second_difference(times: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """(D2, D1, weights): the periodic second and (central) first difference matrices of a
    non-uniform grid, and the trapezoid weights ½(Δ_{k−1} + Δ_k)."""
    N = len(times)
    dt = np.diff(np.concatenate([times, [times[0] + period]]))          # Δ_k = t_{k+1} − t_k
    prev = np.roll(dt, 1)                                                # Δ_{k−1}
    D2 = np.zeros((N, N))
    D1 = np.zeros((N, N))
    for k in range(N):
        kp, km = (k + 1) % N, (k - 1) % N
        s = 2.0 / (prev[k] + dt[k])
        D2[k, kp] += s / dt[k]
        D2[k, k] -= s / dt[k] + s / prev[k]
        D2[k, km] += s / prev[k]
        D1[k, kp] += 1.0 / (prev[k] + dt[k])
        D1[k, km] -= 1.0 / (prev[k] + dt[k])
    return D2, D1, 0.5 * (prev + dt)


def support_region(points: np.ndarray) -> tuple[str, np.ndarray, np.ndarray]:
    """The horizontal support region of ``points`` (n, 2): ("polygon", A, b) with the convex
    hull as {x : A x ≤ b} (unit outward normals), or ("segment", (p0, p1), length) for two
    points (or collinear ones: the extreme two); ("point", p, 0) for one."""
    P = np.asarray(points, dtype=float)
    if len(P) == 0:
        raise ProblemError("centroidal plan: a sample with no foot down has no support region")
    if len(P) >= 3:
        from scipy.spatial import ConvexHull, QhullError

        try:
            hull = ConvexHull(P)
            eq = hull.equations                          # a·x + c ≤ 0 inside, |a| = 1
            if hull.volume > 1e-12:
                return "polygon", eq[:, :2].copy(), -eq[:, 2].copy()
        except QhullError:
            pass
    if len(P) == 1 or np.ptp(P, axis=0).max() <= 1e-12:
        return "point", P[0].copy(), np.zeros(0)
    u = P[np.argmax(np.linalg.norm(P - P[0], axis=1))] - P[0]
    u /= np.linalg.norm(u)
    s = (P - P[0]) @ u
    p0, p1 = P[0] + s.min() * u, P[0] + s.max() * u
    return "segment", np.array([p0, p1]), np.array([float(s.max() - s.min())])


def _regions(feet: np.ndarray, support: np.ndarray, touchdowns: Sequence[tuple[int, int]]):
    """Per sample the support masks whose region must hold there: its own, except at a
    touch-down sample, where it is that of the phase ending there (the mask without the legs
    landing) — a subset of the feet, so its region lies inside the new one, and a point
    ``margin`` inside it is at least ``margin`` inside the new polygon (or on its edge, when
    the ending phase is a line: a pace's or a bound's pair)."""
    masks = [[support[k].copy()] for k in range(len(support))]
    landing: dict[int, list[int]] = {}
    for k, leg in touchdowns:
        landing.setdefault(int(k), []).append(int(leg))
    for k, legs in landing.items():                  # a trot's pair lands together
        before = support[k].copy()
        before[legs] = False
        if before.any():
            masks[k] = [before]
    return masks


def plan_com(times, period: float, feet, support, *, height: float, margin: float = 0.02,
             mode: str = "static", touchdowns: Sequence[tuple[int, int]] = ()) -> CentroidalPlan:
    """Plan the CoM path of a contact schedule (module docstring).

    Parameters
    ----------
    times:
        (N,) sample times in [0, period), increasing.
    period:
        Cycle time [s].
    feet:
        (N, L, 3) foot positions in the constant-velocity body frame (``forcealloc.gaits.schedule``).
    support:
        (N, L) bool.
    height:
        CoM height h above the ground [m] (> 0).
    margin:
        Stability margin [m] (≥ 0) of the ZMP (and, ``mode="static"``, of the CoM).
    mode:
        ``"static"`` or ``"dynamic"``.
    touchdowns:
        (sample, leg) pairs: leg lands at that sample (the ending phase's region holds there too).
    """
    from forcealloc._lazy import import_cvxpy

    cp = import_cvxpy()

    if mode not in MODES:
        raise ProblemError(f"centroidal plan: mode must be one of {MODES}, got {mode!r}")
    times = np.asarray(times, dtype=float)
    feet = np.asarray(feet, dtype=float)
    support = np.asarray(support, dtype=bool)
    if not (math.isfinite(height) and height > 0):
        raise ProblemError(f"centroidal plan: height must be > 0 m, got {height}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ProblemError(f"centroidal plan: margin must be a number >= 0 m, got {margin}")
    N = len(times)
    if N < 3 or not np.all(np.diff(times) > 0) or not (0 <= times[0] and times[-1] < period):
        raise ProblemError("centroidal plan: times must be >= 3 increasing samples in [0, period)")
    D2, D1, w = _second_difference(times, period)
    rows = _rows(times, feet, support, _regions(feet, support, touchdowns), mode)
    # x = (c_0x, c_0y, c_1x, …): the CoM and the ZMP as linear maps of it
    I2 = np.eye(2)
    Acc = np.kron(D2, I2)
    Zmp = np.kron(np.eye(N) - (height / G) * D2, I2)
    x = cp.Variable(2 * N)
    m = cp.Variable(nonneg=True)                      # the margin, for the feasibility LP

    def constraints(mv):
        out = []
        for target, (Ai, bi, si), (Ae, be) in ((Zmp, rows["zmp_ineq"], rows["zmp_eq"]),
                                               (np.eye(2 * N), rows["com_ineq"], (None, None))):
            if Ai is not None:
                out.append((Ai @ target) @ x <= bi - si * mv)
            if Ae is not None:
                out.append((Ae @ target) @ x == be)
        return out

    acc = Acc @ x
    objective = cp.Minimize(cp.sum(cp.multiply(np.repeat(w, 2), cp.square(acc)))
                            + RHO * cp.sum_squares(x))
    prob = cp.Problem(objective, constraints(margin))
    prob.solve(solver="CLARABEL")
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
        best = cp.Problem(cp.Maximize(m), constraints(m) + [m <= 1.0])
        best.solve(solver="CLARABEL")
        most = float(m.value) if best.status == cp.OPTIMAL and m.value is not None else math.nan
        raise ProblemError(
            f"centroidal plan: no periodic CoM path keeps a {margin:g} m margin "
            f"({mode} mode, {N} samples); the largest that exists is {most:.4g} m"
            + ("" if math.isfinite(most) else " (none: some sample's support region is empty)")
            + " — lower margin, or change the gait (duty factor, stride, sequence)")
    cv = np.asarray(x.value).reshape(N, 2)
    acc2 = _exact_on_lines(cv, (D2 @ cv), rows["zmp_eq"], height)
    C = np.zeros((N, 3))
    C[:, :2] = cv
    A3 = np.zeros((N, 3))
    A3[:, :2] = acc2
    Vel = np.zeros((N, 3))
    Vel[:, :2] = D1 @ cv
    Z = cv - (height / G) * A3[:, :2]
    com_m, zmp_m, off = _margins(C[:, :2], Z, feet, support)
    return CentroidalPlan(times=times, period=float(period), com=C, com_velocity=Vel,
                          com_acceleration=A3, zmp=Z, height=float(height), margin=float(margin),
                          mode=mode, com_margin=com_m, zmp_margin=zmp_m, zmp_offline=off)


def _rows(times, feet, support, masks, mode) -> dict:
    """The constraints of the plan as matrices over the stacked 2-D points (CoM or ZMP) of all
    samples: ``zmp_ineq`` / ``com_ineq`` (A, b, s) for A p ≤ b − s·margin, ``zmp_eq`` (A, b)
    for a ZMP held on a support line or point (module docstring)."""
    N = len(times)
    zi, ze, ci = [], [], []                           # (sample, a (2,), b, margin coefficient)
    for k in range(N):
        for mask in masks[k]:
            kind, A, b = support_region(feet[k, mask, :2])
            if kind == "polygon":
                for a, bb in zip(A, b):
                    zi.append((k, a, bb, 1.0))
                    if mode == "static":
                        ci.append((k, a, bb, 1.0))
                continue
            if mode == "static":
                raise ProblemError(
                    f"centroidal plan: sample {k} (t = {times[k]:.4g} s) has {int(mask.sum())} "
                    "feet down in a line — a statically stable plan needs a support polygon; "
                    "use mode='dynamic' (trot, pace)")
            if kind == "point":
                ze += [(k, np.array([1.0, 0.0]), A[0]), (k, np.array([0.0, 1.0]), A[1])]
                continue
            p0, p1 = A
            u = (p1 - p0) / b[0]
            n = np.array([-u[1], u[0]])
            ze.append((k, n, float(n @ p0)))
            zi.append((k, -u, -float(u @ p0), 1.0))                   # u·(z − p0) ≥ margin
            zi.append((k, u, float(u @ p0) + b[0], 1.0))              # u·(z − p0) ≤ L − margin

    def mat(entries, with_margin=True):
        if not entries:
            return (None, None, None) if with_margin else (None, None)
        A = np.zeros((len(entries), 2 * N))
        for r, e in enumerate(entries):
            A[r, 2 * e[0]:2 * e[0] + 2] = e[1]
        b = np.array([e[2] for e in entries], dtype=float)
        return (A, b, np.array([e[3] for e in entries])) if with_margin else (A, b)

    return {"zmp_ineq": mat(zi), "com_ineq": mat(ci), "zmp_eq": mat(ze, False)}


def _exact_on_lines(C: np.ndarray, acc: np.ndarray, eq, height: float) -> np.ndarray:
    """The accelerations with the ZMP's line (and point) equalities made exact: the solver
    meets them to its tolerance (~1e-9 m), and a two-foot load is balanceable only when its
    moment about the line through the feet vanishes — so at those samples c̈ is moved along
    the line's normal n by what the equality lacks, n·(c − (h/g) c̈) = n·p₀ (a change of the
    order of the solver's tolerance, g/h × 1e-9 m/s²)."""
    A, b = eq
    out = np.array(acc, dtype=float, copy=True)
    if A is None:
        return out
    for row, beta in zip(A, b):
        k = int(np.flatnonzero(row)[0]) // 2
        n = row[2 * k:2 * k + 2]
        miss = float(n @ (C[k] - (height / G) * out[k])) - float(beta)
        out[k] += n * miss * (G / height) / float(n @ n)
    return out


def _margins(C, Z, feet, support):
    """(N,) distance of the CoM and ZMP inside their sample's support region (negative
    outside; a segment: along it, NaN for the CoM), and the ZMP's distance off a segment."""
    N = len(C)
    com_m, zmp_m, off = np.full(N, np.nan), np.full(N, np.nan), np.zeros(N)
    for k in range(N):
        kind, A, b = support_region(feet[k, support[k], :2])
        if kind == "polygon":
            com_m[k] = float(np.min(b - A @ C[k]))
            zmp_m[k] = float(np.min(b - A @ Z[k]))
        elif kind == "segment":
            p0, p1 = A
            u = (p1 - p0) / b[0]
            s = float(u @ (Z[k] - p0))
            zmp_m[k] = min(s, b[0] - s)
            off[k] = abs(float(np.array([-u[1], u[0]]) @ (Z[k] - p0)))
        else:
            zmp_m[k] = 0.0
            off[k] = float(np.linalg.norm(Z[k] - A))
    return com_m, zmp_m, off
