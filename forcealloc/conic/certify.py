r"""Certified feasibility decisions: checks that trust no solver, and a second solver.

A solver's word "infeasible" is not a proof.  A **Farkas certificate** is: for the problem in
Clarabel's canonical form

    find x   s.t.   A x + s = b,   s ∈ K = {0}^p × ℝ₊^l × Q³ × … × Q³,

a vector z in the dual cone K* = ℝ^p × ℝ₊^l × Q³ × … (Q³ is self-dual) with

    bᵀz < 0   and   ‖Aᵀz‖∞ ≤ (−bᵀz) / R,

which proves that no x with ‖x‖₁ ≤ R exists: for such an x, 0 ≤ sᵀz = bᵀz − xᵀAᵀz ≤
bᵀz + ‖x‖₁ ‖Aᵀz‖∞ < 0.  A residual ‖Aᵀz‖∞ at the floating-point floor (≤ 10⁻¹² ‖A‖ ‖z‖,
reached by :func:`clean_certificate`) makes z an exact certificate of data within 10⁻¹²
(relative) of the given ones — infeasible whatever the size of x, to the resolution of the
data.  When R bounds ‖x‖₁ over the whole feasible set (the caller proves
such a bound from the stance: normal-force caps, torque limits, or a direction every friction
cone points along, see :func:`forcealloc.friction.feasible_radius`), the certificate proves
infeasibility outright; without one, R = 10⁹ (in σ-scaled units: no distribution with
forces below 10⁹ × the load — the convention of Clarabel and ECOS).  z is projected onto K*
first, so it is exactly in the dual cone, and both conditions are evaluated here, in the
full unreduced variables, whatever solver produced z.

Deciding feasibility by solving the feasibility problem itself is ill-posed near the
boundary (a tiny feasible set, or a certificate of tiny margin), and interior-point methods
stall there.  :func:`decide` solves instead the **margin problem**

    maximise t ≤ 1   s.t.   the constraints, with every inequality tightened by t

(every linear row and the axis of every cone), which is strictly feasible and bounded
whatever the data (when the equalities have a solution): its optimal point is a distribution (verified directly: it is
feasible when its violations are within the tolerance), and its dual, when t* < 0, is a
Farkas certificate of the original problem (bᵀz = t*).  The batched interior-point method of
:mod:`.ipm` solves it on the reduced problem (equalities eliminated by the SVD, so
rank-deficient contacts are handled too); Clarabel, called directly, is the second solver.
What neither settles is ``"unknown"`` — never a guessed status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .polish import ConicData

__all__ = ["Canonical", "Decision", "Margin", "canonical", "farkas", "full_certificate", "decide",
           "margin_solve", "clarabel_solve", "margin_ipm_problem", "FARKAS_RADIUS"]

#: ‖x‖₁ ruled out by a certificate when no bound on the feasible set is known (scaled units).
FARKAS_RADIUS = 1e9
#: A certificate whose residual is below this (relative to ‖A‖ ‖z‖) is exact for data that
#: differ from the problem's by at most this much (relative): the floating-point floor.
BACKWARD_RTOL = 1e-12
#: Proximal weight on the distribution in the margin problem (scaled units).
MARGIN_PROX = 1e-13


@dataclass
class Canonical:
    """``A x + s = b``, s ∈ {0}^p × ℝ₊^l × Q^{soc[0]} × …, objective ½xᵀPx + qᵀx."""

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    b: np.ndarray
    p: int
    l: int
    soc: tuple[int, ...]


@dataclass
class Decision:
    """``status``: ``"feasible"`` (``x`` satisfies every constraint within the tolerance),
    ``"infeasible"`` (``z`` is a verified Farkas certificate) or ``"unknown"``; ``margin``
    the optimal friction margin t* (scaled units; NaN when not solved); ``how`` names what
    settled it."""

    status: str
    x: np.ndarray | None = None
    z: np.ndarray | None = None
    margin: float = float("nan")
    how: str = ""
    notes: list[str] = field(default_factory=list)


def canonical(data: ConicData) -> Canonical:
    """Clarabel's canonical form of a :class:`~.polish.ConicData` (cone ‖T g‖ ≤ cᵀg becomes
    the rows [−cᵀ; −T] with right-hand side 0)."""
    N = data.E.shape[1]
    rows = [data.E, data.C.reshape(-1, N)]
    rhs = [data.e, data.d]
    soc = []
    for T, c in data.cones:
        rows.append(np.vstack([-np.asarray(c)[None, :], -np.asarray(T)]))
        rhs.append(np.zeros(1 + T.shape[0]))
        soc.append(1 + T.shape[0])
    return Canonical(P=data.H, q=data.q, A=np.vstack(rows), b=np.concatenate(rhs),
                     p=data.E.shape[0], l=len(data.d), soc=tuple(soc))


def _project_dual(can: Canonical, z: np.ndarray) -> np.ndarray:
    """z projected onto K* (free, nonnegative, self-dual second-order cones)."""
    z = np.array(z, dtype=float, copy=True)
    o = can.p
    z[o:o + can.l] = np.maximum(z[o:o + can.l], 0.0)
    o += can.l
    for n in can.soc:
        t, v = z[o], z[o + 1:o + n]
        nv = float(np.linalg.norm(v))
        if nv <= t:
            pass
        elif nv <= -t:
            z[o:o + n] = 0.0
        else:
            a = 0.5 * (t + nv)
            z[o] = a
            z[o + 1:o + n] = a * v / nv
        o += n
    return z


def _holds(can: Canonical, z: np.ndarray, radius: float) -> bool:
    """bᵀz < 0 and either ‖Aᵀz‖∞ · radius < −bᵀz (no x with ‖x‖₁ ≤ radius), or ‖Aᵀz‖∞ at
    the floating-point floor (≤ BACKWARD_RTOL ‖A‖ ‖z‖): z is then an exact certificate of
    data within BACKWARD_RTOL (relative) of these — and −bᵀz clears the same floor."""
    val = float(can.b @ z)
    if not val < 0.0:
        return False
    res = float(np.max(np.abs(can.A.T @ z), initial=0.0))
    if res * radius < -val:
        return True
    zn = float(np.max(np.abs(z)))
    floor = BACKWARD_RTOL * zn
    return (res <= floor * max(1.0, float(np.max(np.abs(can.A))))
            and -val > floor * max(1.0, float(np.max(np.abs(can.b)))))


def _newton_certificate(can: Canonical, z: np.ndarray, *, support_rtol=1e-7, steps=12):
    """Gauss–Newton onto Aᵀz = 0 over the support of z, keeping z in K* by construction:
    equality multipliers free, supported linear rows free (checked ≥ 0 at the end), a cone
    block on the boundary of Q³ as κ(1, cos φ, sin φ) (κ, φ free), one inside as its three
    components (checked inside at the end).  Minimum-norm steps of the underdetermined
    system converge quadratically to a certificate next to z (or the attempt fails: None)."""
    p, l = can.p, can.l
    top = float(np.max(np.abs(z[p:]), initial=0.0))
    if not top > 0:
        return None
    lin = [i for i in range(p, p + l) if z[i] > support_rtol * top]
    blocks, o = [], p + l
    for n in can.soc:
        if z[o] > support_rtol * top:
            if n == 3 and abs(float(np.linalg.norm(z[o + 1:o + 3])) / z[o] - 1.0) < 1e-4:
                blocks.append(("edge", o, [z[o], math.atan2(z[o + 2], z[o + 1])]))
            else:
                blocks.append(("inside", o, list(z[o:o + n]), n))
        o += n
    At = can.A.T

    def assemble(w):
        out = np.zeros_like(z)
        k = 0
        out[:p] = w[:p]
        k = p
        for i in lin:
            out[i] = w[k]
            k += 1
        for b in blocks:
            if b[0] == "edge":
                kap, phi = w[k], w[k + 1]
                out[b[1]:b[1] + 3] = kap * np.array([1.0, math.cos(phi), math.sin(phi)])
                k += 2
            else:
                n = b[3]
                out[b[1]:b[1] + n] = w[k:k + n]
                k += n
        return out

    def jac(w):
        cols = [At[:, i] for i in range(p)] + [At[:, i] for i in lin]
        k = p + len(lin)
        for b in blocks:
            o = b[1]
            if b[0] == "edge":
                kap, phi = w[k], w[k + 1]
                cols.append(At[:, o:o + 3] @ np.array([1.0, math.cos(phi), math.sin(phi)]))
                cols.append(kap * (At[:, o:o + 3] @ np.array([0.0, -math.sin(phi), math.cos(phi)])))
                k += 2
            else:
                cols += [At[:, o + j] for j in range(b[3])]
                k += b[3]
        return np.array(cols).T

    w = np.concatenate([z[:p], z[lin]] + [np.array(b[2], dtype=float) for b in blocks]) \
        if (p or lin or blocks) else np.zeros(0)
    if not w.size:
        return None
    for _ in range(steps):
        r = At @ assemble(w)
        if float(np.max(np.abs(r))) <= 1e-16 * max(1.0, float(np.max(np.abs(w)))):
            break
        w = w - np.linalg.lstsq(jac(w), r, rcond=None)[0]
        if not np.all(np.isfinite(w)):
            return None
    out = assemble(w)
    if any(out[i] < 0 for i in lin):
        return None
    for b in blocks:
        o = b[1]
        if b[0] == "edge" and out[o] < 0:
            return None
        if b[0] == "inside" and out[o] < float(np.linalg.norm(out[o + 1:o + b[3]])):
            return None
    return out


def clean_certificate(can: Canonical, z: np.ndarray, *, sweeps: int = 60):
    """A nearly exact certificate next to an approximate one, or None.

    An interior-point method returns z with ‖Aᵀz‖ ≈ its tolerance (1e-9), too large for a
    certificate of a small margin to rule out far-away points.  The certificates form the
    intersection of the subspace {Aᵀz = 0} (equality multipliers free) and the cone K*.
    First a Gauss–Newton correction on z's support that keeps z in K* by construction
    (:func:`_newton_certificate`); failing that, alternating projections onto the two sets —
    the subspace exactly, by the pseudo-inverse of Aᵀ, then the cone — ending on the cone
    side.  The result is in K* exactly; its residual, and bᵀz, are checked by the caller."""
    z = _project_dual(can, z)
    At = can.A.T
    best, best_res = None, float(np.max(np.abs(At @ z), initial=0.0))
    zn = _newton_certificate(can, z)
    if zn is not None:
        zn = _project_dual(can, zn)
        res = float(np.max(np.abs(At @ zn), initial=0.0))
        if res < best_res:
            best, best_res = zn, res
            if res <= 1e-14 * max(1.0, float(np.max(np.abs(zn)))):
                return best
    Pinv = np.linalg.pinv(At)
    for _ in range(sweeps):
        z = _project_dual(can, z - Pinv @ (At @ z))
        res = float(np.max(np.abs(At @ z), initial=0.0))
        if res < best_res:
            best, best_res = z, res
        if best_res <= 1e-15 * max(1.0, float(np.max(np.abs(z)))):
            break
    return best


def farkas(can: Canonical, z: np.ndarray, radius: float = FARKAS_RADIUS) -> bool:
    """True when z (projected onto K*, or the exact certificate :func:`clean_certificate`
    finds next to it) proves that no x with ‖x‖₁ ≤ ``radius`` is feasible: bᵀz < 0 and
    ‖Aᵀz‖∞ · radius < −bᵀz (module docstring)."""
    if z is None or not np.all(np.isfinite(z)):
        return False
    zp = _project_dual(can, z)
    if _holds(can, zp, radius):
        return True
    zc = clean_certificate(can, zp)
    return zc is not None and _holds(can, zc, radius)


def full_certificate(can: Canonical, z_ineq: np.ndarray) -> np.ndarray:
    """A full-space certificate from the inequality part of a reduced-problem certificate
    (the equality multipliers y by least squares: min ‖A_eqᵀ y + A_ineqᵀ z‖)."""
    Aeq, Ain = can.A[:can.p], can.A[can.p:]
    y = np.linalg.lstsq(Aeq.T, -(Ain.T @ z_ineq), rcond=None)[0] if can.p else np.zeros(0)
    return np.concatenate([y, z_ineq])


def _margin_mask(data: ConicData, can: Canonical) -> np.ndarray:
    """(rows of the inequality part,) 1 on every row the margin tightens: all linear rows and
    the axis row of every cone (so the margin problem is feasible whatever the data, and
    t* ≥ 0 exactly when the original problem is feasible)."""
    mask = np.zeros(can.A.shape[0] - can.p)
    mask[:can.l] = 1.0
    o = can.l
    for n in can.soc:
        mask[o] = 1.0
        o += n
    return mask


def margin_ipm_problem(G, h, mask, l: int, q: int):
    """The margin problem of reduced problems G u + s = h (B, R, k): variables (u, t),
    friction rows tightened by ``mask`` × t ((R,) or (B, R) weights ≥ 0), the cap t ≤ 1
    appended to the linear rows, objective −t.  Returns the :class:`~.ipm.BatchConeQP`
    (cap row at index ``l``)."""
    from . import ipm

    B, R, k = G.shape
    mask = np.broadcast_to(mask, (B, R))
    Gm = np.zeros((B, R + 1, k + 1))
    Gm[:, :l, :k] = G[:, :l]
    Gm[:, :l, k] = mask[:, :l]
    Gm[:, l, k] = 1.0                                   # t ≤ 1
    Gm[:, l + 1:, :k] = G[:, l:]
    Gm[:, l + 1:, k] = mask[:, l:]
    hm = np.zeros((B, R + 1))
    hm[:, :l] = h[:, :l]
    hm[:, l] = 1.0
    hm[:, l + 1:] = h[:, l:]
    c = np.zeros((B, k + 1))
    c[:, k] = -1.0
    # a tiny proximal term on u makes the optimum unique where directions leave every row
    # unchanged (at λ = ∞ no row sees the tangential forces); it moves t* by ~1e-13 ‖u‖² and
    # the dual residual by ~1e-13 ‖u‖, below what a certificate needs
    P = np.zeros((B, k + 1, k + 1))
    P[:, np.arange(k), np.arange(k)] = MARGIN_PROX
    return ipm.BatchConeQP(P=P, c=c, G=Gm, h=hm, n_lin=l + 1, n_soc=q)


def violation(data: ConicData, x: np.ndarray) -> float:
    """Largest violation of any constraint of ``data`` at x (0 when feasible)."""
    return data.max_violation(np.asarray(x, dtype=float))


_SETTINGS = (
    {},
    {"equilibrate_enable": False},
    {"equilibrate_enable": False, "max_iter": 1000, "static_regularization_constant": 1e-7,
     "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
)


def clarabel_solve(can: Canonical, settings: dict | None = None):
    """(status string, x, z) from Clarabel's own API on the canonical form."""
    import clarabel
    import scipy.sparse as sp

    cones = []
    if can.p:
        cones.append(clarabel.ZeroConeT(can.p))
    if can.l:
        cones.append(clarabel.NonnegativeConeT(can.l))
    cones += [clarabel.SecondOrderConeT(n) for n in can.soc]
    st = clarabel.DefaultSettings()
    st.verbose = False
    for k, v in (settings or {}).items():
        setattr(st, k, v)
    P = sp.csc_matrix(np.triu(can.P))
    solver = clarabel.DefaultSolver(P, np.asarray(can.q, float), sp.csc_matrix(can.A),
                                    np.asarray(can.b, float), cones, st)
    sol = solver.solve()
    return str(sol.status), np.array(sol.x), np.array(sol.z)


def _margin_canonical(can: Canonical, mask: np.ndarray) -> Canonical:
    """The margin problem in canonical form: x = (g, t), friction rows + t, cap t ≤ 1."""
    N = can.A.shape[1]
    p, l = can.p, can.l
    col = np.concatenate([np.zeros(p), mask])
    A = np.hstack([can.A, col[:, None]])
    cap = np.zeros(N + 1)
    cap[N] = 1.0
    A = np.vstack([A[:p + l], cap, A[p + l:]])
    b = np.concatenate([can.b[:p + l], [1.0], can.b[p + l:]])
    q = np.zeros(N + 1)
    q[N] = -1.0
    P = np.zeros((N + 1, N + 1))
    P[np.arange(N), np.arange(N)] = MARGIN_PROX
    return Canonical(P=P, q=q, A=A, b=b, p=p, l=l + 1, soc=can.soc)


@dataclass
class Margin:
    """One solve of the margin problem: ``x`` the distribution (original variables, None when
    no solver converged), ``t`` the optimal margin, ``certified`` whether (t < 0 and) its dual
    is a verified Farkas certificate, ``how`` the solver, ``notes`` the failed attempts."""

    x: np.ndarray | None
    t: float
    certified: bool
    how: str
    notes: list[str] = field(default_factory=list)


def margin_solve(data: ConicData, *, radius: float = FARKAS_RADIUS, accept=None,
                 second_solver: bool = True) -> Margin:
    """Solve the margin problem of ``data`` (module docstring): the IPM on the SVD-reduced
    problem, then Clarabel with up to three settings, stopping at the first converged answer
    that ``accept(x, certified)`` takes (default: any point or a certificate)."""
    from . import ipm
    from .build import nullspace_svd

    accept = accept or (lambda x, cert: x is not None or cert)
    can = canonical(data)
    mask = _margin_mask(data, can)
    notes: list[str] = []
    last = Margin(None, float("nan"), False, "no solver converged", notes)
    g0, Z, rank, bad = nullspace_svd(data.E, data.e)
    Ain, bin_ = can.A[can.p:], can.b[can.p:]
    N = can.A.shape[1]

    def certified(z_in, t):
        return bool(t < 0 and farkas(can, full_certificate(can, z_in), radius))

    if bad > 1e-9 * (1.0 + float(np.max(np.abs(data.e), initial=0.0))):
        r = data.E @ g0 - data.e                 # A g = b has no solution: r is a certificate
        z = np.concatenate([r, np.zeros(len(bin_))])
        return Margin(None, -np.inf, farkas(can, z, radius), "inconsistent equalities", notes)
    if all(n == 3 for n in can.soc):
        k = Z.shape[1]
        prob = margin_ipm_problem((Ain @ Z)[None], (bin_ - Ain @ g0)[None], mask, can.l, len(can.soc))
        try:
            res = ipm.solve_batch(prob, polish=True)
        except (np.linalg.LinAlgError, ValueError) as exc:   # pragma: no cover - defensive
            res = None
            notes.append(f"forcealloc-ipm failed: {exc}")
        if res is not None and res.status[0] == ipm.OPTIMAL:
            x, t = g0 + Z @ res.u[0, :k], float(res.u[0, k])
            last = Margin(x, t, certified(np.delete(res.z[0], can.l), t), "forcealloc-ipm", notes)
            if accept(last.x, last.certified):
                return last
            notes.append(f"forcealloc-ipm: margin {t:.3g}, not accepted")
        elif res is not None:
            notes.append("forcealloc-ipm: did not converge")
    if not second_solver:
        return last
    mcan = _margin_canonical(can, mask)
    for k, settings in enumerate(_SETTINGS):
        try:
            status, x, z = clarabel_solve(mcan, settings)
        except Exception as exc:  # noqa: BLE001 - a backend failure is an undecided attempt
            notes.append(f"CLARABEL {settings or 'defaults'}: {type(exc).__name__}: {exc}")
            continue
        if "Solved" in status and np.all(np.isfinite(x)):
            t = float(x[N])
            last = Margin(x[:N], t, certified(np.delete(z[can.p:], can.l), t),
                          f"CLARABEL (attempt {k + 1})", notes)
            if accept(last.x, last.certified):
                return last
        notes.append(f"CLARABEL {settings or 'defaults'}: {status}, not accepted")
    return last


def decide(data: ConicData, *, tol: float = 1e-6, radius: float = FARKAS_RADIUS,
           second_solver: bool = True) -> Decision:
    """Is there an x satisfying every constraint of ``data`` (objective ignored) within
    ``tol``?  ``radius``: a proven bound on ‖x‖₁ over the feasible set (default: the 10⁹
    convention).  See the module docstring."""
    def ok(x):
        return x is not None and bool(np.all(np.isfinite(x))) and violation(data, x) <= tol

    r = margin_solve(data, radius=radius, second_solver=second_solver,
                     accept=lambda x, cert: ok(x) or cert)
    if ok(r.x):
        return Decision("feasible", x=r.x, margin=r.t, how=r.how, notes=r.notes)
    if r.certified:
        return Decision("infeasible", margin=r.t, how=r.how + " (Farkas certificate)", notes=r.notes)
    return Decision("unknown", margin=r.t, how="no solver settled it", notes=r.notes)
