r"""``required_friction``: the least friction with which a stance can be held at all.

For a stance with friction coefficients μᵢ, find the smallest common scale λ ≥ 0 such that
some distribution G of the free contacts satisfies equilibrium, the normal bounds, the
torque limits and

    cone      ‖(t1ᵢ·fᵢ, t2ᵢ·fᵢ)‖ ≤ λ μᵢ nᵢ·fᵢ        or
    pyramid   |t_kᵢ·fᵢ| ≤ λ (μᵢ/√2) nᵢ·fᵢ,

and such a distribution; the answer ``mu`` = λ max μᵢ is the ground friction it needs (with
the contacts' μ in their given proportions).  Internally λ is measured in units of the
largest μᵢ, so the search covers the physical range of μ whatever the stance's μ.  The feasible set grows with λ, so λ is bracketed, and the bracket
is **certified at both ends**:

* the upper end is the friction a distribution *itself* needs — max over loaded contacts of
  its tangential need over μᵢ nᵢ·fᵢ, computed from the forces — for a distribution that
  satisfies every constraint at the tested friction (its margin t* ≥ 0 to round-off) and
  whose equilibrium, bounds and torque limits hold to 1e-9 of the force scale (a contact
  carrying less than the truthfulness tolerance of :func:`forcealloc.solve`, 1e-6 of the
  force scale, is unloaded and needs no friction);
* the lower end is a λ at which a Farkas certificate of infeasibility was verified in the
  full variables (:mod:`forcealloc.conic.certify`).

Each λ is tested on the problem in the well-scaled form  (1 + λ)⁻¹ ‖f_t‖ ≤ λ(1 + λ)⁻¹ μ f_n
(O(1) coefficients from λ = 0 to λ = ∞, where only f_n ≥ 0 remains), min ½‖G/σ‖², by the
batched interior-point method — sixteen values of λ per call: a first geometric grid from
10⁻⁴ to 10⁴ together with λ = 0 and λ = ∞, then sixteen-section of the bracket.  A λ that the
IPM neither solves to a verified point nor certifies infeasible goes to Clarabel (called
directly, three settings); a solver failure is **never** counted as infeasible: it leaves
the bracket as it is.  When the bracket does not close to ``rtol`` within ``max_iter``
tested values of λ, the status is ``inaccurate`` and the message gives the certified
bracket.

Statuses and values: ``optimal`` — ``mu`` is certified to ``rtol`` (requirements below
10⁻¹² are reported as 0); ``inaccurate`` — ``mu`` is the certified upper end (inf if none
was found) and ``bracket`` the certified interval; ``infeasible`` — no friction holds the
stance (``mu`` = inf), with the reason: torque limits or geometry / normal bounds (certified
at λ = ∞: only f_n ≥ 0 left), or a stance that needs more than :data:`MU_LIMIT` = 10⁶ × the
largest μ (certified there) — held, if at all, only in the limit of infinite friction.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .errors import ProblemError
from .friction_models import EXACT_CONE, INSCRIBED_PYRAMID, FrictionModel, friction_model
from .solution import FEASIBILITY_RTOL
from .stance import Stance, _Frozen, freeze_arrays

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from .batch import StanceBatch

__all__ = ["required_friction", "FrictionRequirement", "feasibility", "Feasibility"]

#: λ values of the first round (besides 0 and ∞): geometric from 1e-4 to 1e4.
FIRST_GRID = tuple(float(x) for x in np.logspace(-4, 4, 14))
#: λ values tried when only λ = ∞ is feasible.
LARGE_GRID = tuple(float(x) for x in np.logspace(4.25, 6, 8))
#: No ground has friction beyond this (× the largest μ): a stance that needs more is reported
#: infeasible — certified infeasible at MU_LIMIT, held (if at all) only as μ → ∞.
MU_LIMIT = 1e6
#: λ values tested per round of the bisection.
PER_ROUND = 16
#: Tolerance (× σ) to which a distribution's equilibrium, bounds and torque limits must hold
#: before its friction need counts as an upper bound (the polished IPM points hold to ~1e-13).
POINT_RTOL = 1e-9
#: A distribution counts as an upper bound only if its margin t* ≥ −MARGIN_SLACK (scaled).
MARGIN_SLACK = 1e-11
#: Requirements below this are reported as exactly 0.
ZERO = 1e-12


@dataclass(frozen=True, eq=False)
class FrictionRequirement(_Frozen):
    """Result of :func:`required_friction`.

    Attributes
    ----------
    mu:
        λ · max μᵢ (over the free contacts) — the smallest ground friction coefficient that
        holds the stance when all contacts share one μ.  ``inf`` when no finite friction does (status
        ``infeasible``); the certified upper end of the bracket when ``inaccurate``.
    scale:
        λ, the factor on every contact's μ (inf when infeasible).
    mu_per_contact:
        (n,) λ μᵢ.
    forces:
        (n, 3) a distribution that holds the stance with friction ``mu`` (near the
        minimum-norm one at that friction), NaN when none was found.
    status:
        ``"optimal"``, ``"inaccurate"`` (bracket not closed; ``bracket`` says where it is)
        or ``"infeasible"``.
    cone:
        ``"exact"``, ``"pyramid"``, or the registry name of the friction model asked for.
    message:
        Why, when not optimal.
    iterations:
        Values of λ tested.
    bracket:
        (lo, hi) certified bounds on ``mu``: infeasible below lo (a verified certificate, or
        lo = 0), a verified distribution at hi.
    """

    mu: float
    scale: float
    mu_per_contact: np.ndarray
    forces: np.ndarray
    status: str
    cone: str
    message: str = ""
    iterations: int = 0
    bracket: tuple[float, float] = (math.nan, math.nan)
    stance: Stance | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        freeze_arrays(self, copy=True)

    def __float__(self) -> float:
        return float(self.mu)

    def explain(self) -> str:
        """One sentence for messages: what friction the stance needs."""
        if self.status == "infeasible":
            return self.message
        if self.status == "inaccurate":
            return (f"it needs friction mu in [{self.bracket[0]:.6g}, {self.bracket[1]:.6g}] "
                    f"({self.cone} cone; the bisection did not close: {self.message})")
        return (f"it needs friction mu >= {self.mu:.6g} ({self.cone} cone; "
                f"{self.scale:.4g} x the given mu)")


@dataclass(frozen=True, eq=False)
class Feasibility:
    """Result of :func:`feasibility`: ``status`` ``"feasible"`` / ``"infeasible"`` /
    ``"unknown"``; ``forces`` (n, 3) a verified distribution when feasible; ``need`` the
    friction scale that distribution needs; ``how`` what settled it."""

    status: str
    forces: np.ndarray | None
    need: float
    how: str


def feasible_radius(batch: StanceBatch, lam: float, friction: "FrictionModel | str") -> float:
    """A proven bound on ‖g‖₁ (σ-scaled forces of the free contacts) over every distribution
    feasible with friction scale ``lam`` — inf when none is known (then certificates use the
    10⁹ convention of :mod:`forcealloc.conic.certify`).  Per contact, a force inside its cone
    of half-angle α = atan(λμ) has ‖f‖ ≤ f_n / cos α, so a finite fz_max bounds it, and a torque
    map of rank 3 bounds it by ‖τ_max‖ / σ_min(T); for all contacts together, when every cone
    lies within 90° of a direction e (e = +z, or against the load), e·fᵢ ≥ cos(βᵢ + αᵢ)‖fᵢ‖
    and Σ e·fᵢ = −e·F̃ (equilibrium).  A friction model lies inside the cone of
    ``spread`` × μ (the inscribed pyramid inside the cone of the same μ, the outer pyramid
    inside that of √2 μ)."""
    b = batch
    spread = friction_model(friction).spread
    sig = float(b.sigma[0])
    m = b.m
    nrm = b.frames[0, :, :, 2]
    mu = b.mu[0]
    alpha = (np.arctan(lam * mu * spread) if math.isfinite(lam) and math.isfinite(spread)
             else np.full(m, math.pi / 2))
    per = np.full(m, np.inf)
    cos_a = np.cos(alpha)
    cap = b.hi & (alpha < math.pi / 2 - 1e-9)
    per[cap] = np.maximum(b.fz_max[0, cap], 0.0) / cos_a[cap]
    for ci in np.unique(b.torque_row):
        T = b.torque_map[0, b.torque_row == ci]
        s = np.linalg.svd(T, compute_uv=False)
        if s.size >= 3 and s[2] > 1e-12 * max(s[0], 1e-300):
            per[ci] = min(per[ci], float(np.linalg.norm(b.tau_max[0, b.torque_row == ci])) / s[2])
    total = float(per.sum())
    F = b.load[0, :3]
    dirs = [np.array([0.0, 0.0, 1.0])]
    if np.linalg.norm(F) > 0:
        dirs.append(-F / np.linalg.norm(F))
    for e in dirs:
        ang = np.arccos(np.clip(nrm @ e, -1.0, 1.0)) + alpha
        if np.all(ang < math.pi / 2 - 1e-9):
            total = min(total, max(float(-e @ F), 0.0) / float(np.min(np.cos(ang))))
    return math.sqrt(3.0) * total / sig if math.isfinite(total) else math.inf


class _Family:
    """One stance's friction family: the margin problem at any λ, many λ at a time.

    At friction scale λ (a = λ/(1+λ), c = 1/(1+λ)) the margin problem maximises t ≤ 1 with
    every friction row tightened by t (:func:`forcealloc.conic.certify.margin_ipm_problem`):
    its optimal point is a distribution, whose own need is an upper bound on λ* whenever its
    other constraints hold; when t* < 0 its dual is a Farkas certificate that λ < λ*."""

    def __init__(self, stance: Stance, friction: FrictionModel):
        from .batch import group
        from .conic.build import equilibrium, nullspace_svd

        self.stance = stance
        self.friction = friction
        b0 = group([stance])[0]
        # friction in units of the largest μ: λ is then the answer itself (a ground μ), and
        # the search grid is the physical range whatever the stance's μ (even 1e300)
        self.mu_max = float(np.max(b0.mu))
        self.batch = dataclasses.replace(b0, mu=b0.mu / self.mu_max)
        A, b = equilibrium(self.batch)
        self.A, self.b = A, b
        self.g0, self.Z, self.rank, self.inconsistency = nullspace_svd(A[0], b[0])
        self.sigma = float(self.batch.sigma[0])
        self._mask = None

    def need(self, free_forces: np.ndarray) -> np.ndarray:
        """(K,) the friction scale λ each (K, m, 3) distribution needs (unloaded contacts 0)."""
        from .batch import local_forces

        b = self.batch
        ft1, ft2, fn = local_forces(b.take(np.zeros(len(free_forces), int)), free_forces)
        loaded = np.sqrt(ft1 ** 2 + ft2 ** 2 + fn ** 2) > FEASIBILITY_RTOL * self.sigma
        r = np.where(loaded, self.friction.need(ft1, ft2, fn, b.mu), 0.0)
        return r.max(axis=1) if r.shape[1] else np.zeros(len(free_forces))

    def weights(self, free_forces: np.ndarray) -> np.ndarray:
        """(m,) Crouzeix–Ferland–Schaible weights of a distribution: each contact's share of
        the margin ∝ its denominator μᵢ f_n,i (floored at 1e-3 of the largest), which makes
        the Dinkelbach iteration λ ← need(argmax margin at λ) converge superlinearly."""
        from .batch import local_forces

        fn = local_forces(self.batch, free_forces[None])[2][0]
        d = np.maximum(self.batch.mu[0] * fn, 0.0)
        top = float(d.max()) if d.size else 0.0
        return np.maximum(d / top, 1e-3) if top > 0 else np.ones_like(d)

    def _others_ok(self, free_forces: np.ndarray) -> np.ndarray:
        """Equilibrium, bounds and torque limits hold to POINT_RTOL σ — far tighter than the
        truthfulness tolerance, so that a distribution cannot buy a small friction need with a
        violation the check would forgive (e.g. a little normal force on a foot capped at 0)."""
        from .batch import verify

        b = self.batch.take(np.zeros(len(free_forces), int))
        return verify(b, free_forces, None, ("normal_min", "normal_max", "torque"), rtol=POINT_RTOL)

    def evaluate(self, lams, weights=None) -> "_Evaluation":
        """The margin problems at every λ of ``lams`` (batched IPM calls); ``weights`` (K, m)
        > 0 scale each contact's share of the margin on its friction rows (default 1).  At
        λ = ∞ the friction model is only nᵢ·fᵢ ≥ 0, stated as linear rows (a cone whose
        tangential rows vanish is degenerate for the IPM)."""
        lams = np.asarray(lams, dtype=float)
        K = len(lams)
        W = np.ones((K, self.batch.m)) if weights is None else np.asarray(weights, dtype=float)
        ev = _Evaluation(self, lams)
        inf = np.isinf(lams)
        for sel, friction in ((np.flatnonzero(~inf), self.friction),
                              (np.flatnonzero(inf), INSCRIBED_PYRAMID)):
            if sel.size:
                ev.fill(sel, *self._solve(lams[sel], W[sel], friction))
        return ev

    def _solve(self, lams, W, friction):
        from .conic import ipm
        from .conic.build import inequality_rows, reduce, to_conic
        from .conic.certify import _margin_mask, canonical, margin_ipm_problem

        K = len(lams)
        inf = np.isinf(lams)
        with np.errstate(invalid="ignore"):
            a = np.where(inf, 1.0, lams / (1.0 + lams))
            c = np.where(inf, 0.0, 1.0 / (1.0 + lams))
        tb = self.batch.take(np.zeros(K, int))
        rows = inequality_rows(tb, friction, normal_coef=a[:, None], tangent_coef=c[:, None])
        m, k = tb.m, self.Z.shape[1]
        d0 = to_conic(rows, self.A, self.b, 0)
        mask = _margin_mask(d0, canonical(d0))
        fr = np.array([kd == "friction" for kd in rows.kinds], dtype=bool)
        mask = np.where(fr, mask * W[:, rows.contact], mask)      # weights on friction rows
        G, h = reduce(rows, self.g0[None], self.Z[None])
        res = ipm.solve_batch(margin_ipm_problem(G, h, mask, rows.n_lin, rows.n_soc))
        g = self.g0[None] + res.u[:, :k] @ self.Z.T
        F = g.reshape(K, m, 3) * self.sigma
        conv = res.status == ipm.OPTIMAL
        tmargin = res.u[:, k]
        # an upper bound only from a distribution that satisfies every constraint at λ (margin
        # ≥ 0, to round-off): a tolerance-sized violation must not buy a smaller need
        good = conv & np.all(np.isfinite(F), axis=(1, 2)) & (tmargin >= -MARGIN_SLACK)
        good &= self._others_ok(F)
        need = np.where(good, self.need(F), np.inf)
        F[~good] = np.nan
        return rows, F, need, np.where(conv, res.u[:, k], np.nan), conv, res.z

    def radius(self, lam: float) -> float:
        from .conic.certify import FARKAS_RADIUS

        r = feasible_radius(self.batch, float(lam), self.friction)
        return r if math.isfinite(r) else FARKAS_RADIUS

    def full(self, free_forces: np.ndarray | None) -> np.ndarray:
        """(n, 3) forces of every contact (fixed ones as imposed)."""
        if free_forces is None:
            return np.full((self.stance.n, 3), np.nan)
        F = self.stance.fixed_forces()
        F[self.stance.free] = free_forces
        return F


class _Evaluation:
    """The margin problems of a set of λ (``_Family.evaluate``): verified distributions
    ``forces`` (K, m, 3) (NaN where none) and their ``need`` (inf where none), the margins
    ``t`` (NaN where the IPM did not converge); certificates are checked on demand
    (:meth:`certified`), the direct path (:meth:`settle`) run only where it is needed."""

    def __init__(self, fam, lams):
        K, m = len(lams), fam.batch.m
        self.fam, self.lams = fam, lams
        self.forces = np.full((K, m, 3), np.nan)
        self.need = np.full(K, np.inf)
        self.t = np.full(K, np.nan)
        self.conv = np.zeros(K, dtype=bool)
        self.where: list = [None] * K          # (rows, row of the batch, z) per λ

    def fill(self, sel, rows, F, need, t, conv, z):
        self.forces[sel], self.need[sel], self.t[sel], self.conv[sel] = F, need, t, conv
        for j, i in enumerate(sel):
            self.where[i] = (rows, j, z[j])

    def certified(self, i: int) -> bool:
        """λᵢ < λ*, proved: the dual of the margin problem is a verified certificate."""
        from .conic.build import to_conic
        from .conic.certify import canonical, farkas, full_certificate

        if self.conv[i] and not self.t[i] < 0:
            return False            # a converged margin ≥ 0: feasible, nothing to certify
        rows, j, zi = self.where[i]     # (an unconverged last iterate may still be one)
        can = canonical(to_conic(rows, self.fam.A, self.fam.b, j))
        z = full_certificate(can, np.delete(zi, rows.n_lin))
        return farkas(can, z, self.fam.radius(self.lams[i]))

    def settle(self, i: int) -> bool:
        """The direct path (SVD-reduced IPM, then Clarabel) for λᵢ; fills forces/need/t;
        returns whether λᵢ < λ* was certified."""
        from .conic.build import to_conic
        from .conic.certify import margin_solve

        fam, m = self.fam, self.fam.batch.m

        def usable(x, certified):
            return certified or (x is not None and bool(np.all(np.isfinite(x))) and
                                 bool(fam._others_ok((x.reshape(m, 3) * fam.sigma)[None])[0]))

        rows, j, _ = self.where[i]
        r = margin_solve(to_conic(rows, fam.A, fam.b, j), radius=fam.radius(self.lams[i]),
                         accept=usable)
        if r.x is not None and r.t >= -MARGIN_SLACK and usable(r.x, False):
            F = (r.x.reshape(m, 3) * fam.sigma)[None]
            self.forces[i], self.need[i] = F[0], float(fam.need(F)[0])
        self.t[i] = r.t
        return r.certified


def _model(cone) -> FrictionModel:
    """The conic friction model ``cone`` names (``"exact"`` is the exact cone)."""
    try:
        model = friction_model(cone) if isinstance(cone, (str, FrictionModel)) else None
    except ProblemError:
        model = None
    if model is None or not model.conic:
        raise ProblemError(f"cone must be 'exact', 'pyramid' or a conic friction model (one the "
                           f"constraint builder states, e.g. 'outer_pyramid'), got {cone!r}")
    return model


def _label(model: FrictionModel) -> str:
    """``FrictionRequirement.cone``: "exact" for the exact cone, else the model's name."""
    return "exact" if model == EXACT_CONE else model.name


def _check_args(stance, cone, rtol, max_iter):
    if not isinstance(stance, Stance):
        raise ProblemError(f"required_friction() takes an fa.Stance, got {type(stance).__name__}")
    _model(cone)
    if isinstance(rtol, bool) or not isinstance(rtol, numbers.Real):
        raise ProblemError(f"rtol must be a number in [1e-12, 0.5], got {rtol!r}")
    if not (1e-12 <= float(rtol) <= 0.5):
        raise ProblemError(f"rtol (relative width of the final bracket) must be in [1e-12, 0.5], "
                           f"got {rtol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, numbers.Integral) or max_iter < 1:
        raise ProblemError(f"max_iter (values of the friction scale to test) must be an integer "
                           f">= 1, got {max_iter!r}")


def feasibility(stance: Stance, cone: "str | FrictionModel" = "exact",
                scale: float = 1.0) -> Feasibility:
    """Is the stance feasible with friction ``scale`` × each contact's μ (``cone``: ``"exact"``,
    ``"pyramid"`` or any conic :class:`~forcealloc.FrictionModel`), within the normal bounds and
    torque limits?  Certified either way (module
    docstring); ``"unknown"`` when neither a verified distribution nor a verified
    certificate was found."""
    _check_args(stance, cone, 1e-7, 1)
    fam = _Family(stance, _model(cone))
    if fam.inconsistency > 1e-9 * (1.0 + float(np.max(np.abs(fam.b)))):
        return Feasibility("infeasible", None, math.nan, "equilibrium has no solution")
    lam = float(scale) * fam.mu_max                     # in the family's units (largest μ = 1)
    ev = fam.evaluate([lam])
    if np.isfinite(ev.need[0]) and ev.need[0] <= lam * (1 + 1e-9):
        return Feasibility("feasible", fam.full(ev.forces[0]), float(ev.need[0]) / fam.mu_max,
                           "margin problem")
    if ev.certified(0) or (not ev.conv[0] and ev.settle(0)):
        return Feasibility("infeasible", None, math.nan, "Farkas certificate")
    return Feasibility("unknown", None, math.nan, "no solver settled it")


def required_friction(stance: Stance, cone: "str | FrictionModel" = "exact", *, rtol: float = 1e-6,
                      max_iter: int = 400) -> FrictionRequirement:
    """The smallest friction (common scale λ on every μᵢ) with a feasible distribution.

    Parameters
    ----------
    stance:
        The stance; fixed contacts are imposed, normal bounds and torque limits honoured.
    cone:
        ``"exact"`` (Coulomb cone), ``"pyramid"`` (inscribed pyramid, μ/√2 per axis), or any
        conic friction model (a :class:`~forcealloc.FrictionModel` or its registry name, e.g.
        ``"outer_pyramid"``).
    rtol:
        Relative width of the final certified bracket, in [1e-12, 0.5].  The default 1e-6
        matches the truthfulness tolerance the distributions are verified to (a bracket
        tighter than that would claim more than the verification checks).
    max_iter:
        Most values of λ to test (16 per round) before giving up with ``inaccurate``.

    Returns
    -------
    FrictionRequirement
        ``.mu`` (``float(result)`` too), ``.forces``, ``.status``, ``.bracket``
        (module docstring).

    Examples
    --------
    >>> import forcealloc as fa
    >>> feet = [(-0.3, 0.2, -0.243), (0.3, 0.2, -0.243), (-0.3, -0.2, -0.243), (0.3, -0.2, -0.243)]
    >>> stance = fa.Stance(contacts=[fa.Contact(p, mu=0.5) for p in feet],
    ...                    load=fa.Wrench(force=(10, 0, -250)))
    >>> req = fa.required_friction(stance)
    >>> req.status, round(req.mu, 6)     # 10 N of push over 250 N of weight
    ('optimal', 0.04)
    """
    _check_args(stance, cone, rtol, max_iter)
    rtol = float(rtol)
    friction = _model(cone)
    fam = _Family(stance, friction)
    out = _Outcome(stance, _label(friction), fam.mu_max)
    if fam.inconsistency > 1e-9 * (1.0 + float(np.max(np.abs(fam.b)))):
        return out.infeasible(0, (math.inf, math.inf), (
            f"infeasible for any friction: the contacts are collinear or too few (grasp matrix "
            f"rank {fam.rank} < 6) and the load has a component they cannot balance (e.g. a moment "
            "about the line through the feet); add a contact off that line"))
    search = _Search(fam)
    search.run([0.0, math.inf, *FIRST_GRID])
    if math.isinf(search.lo):                           # λ = ∞ certified infeasible
        return out.infeasible(search.it + 1, (math.inf, math.inf),
                              "infeasible for any friction: " + _why_infeasible(stance, friction))
    if math.isinf(search.hi):
        # no distribution with a finite need yet (λ = ∞ not certified infeasible either):
        # larger finite scales, up to the physical limit
        search.run(list(LARGE_GRID))
    search.bisect(rtol, max_iter)
    return out.of(search, rtol, max_iter)


class _Outcome:
    """The :class:`FrictionRequirement` of a search on ``stance`` (λ in units of the largest
    free μ ``mmax``: it is the ground μ asked for, see :class:`_Family`)."""

    def __init__(self, stance: Stance, cone: str, mmax: float):
        self.stance, self.cone, self.mmax = stance, cone, mmax
        self.nan = np.full((stance.n, 3), np.nan)

    def result(self, lam, forces, status="optimal", message="", it=0,
               bracket=(0.0, math.inf)) -> FrictionRequirement:
        mus = self.stance.mu
        return FrictionRequirement(mu=lam, scale=lam / self.mmax,
                                   mu_per_contact=lam * (mus / self.mmax), forces=forces,
                                   status=status, cone=self.cone, message=message, iterations=it,
                                   bracket=bracket, stance=self.stance)

    def infeasible(self, it: int, bracket: tuple, message: str) -> FrictionRequirement:
        return self.result(math.inf, self.nan, "infeasible", message, it, bracket)

    def of(self, search: "_Search", rtol: float, max_iter: int) -> FrictionRequirement:
        """The answer once the bisection has stopped: closed, infeasible, or inaccurate."""
        lo, hi, it, best = search.lo, search.hi, search.it, search.best
        if lo >= MU_LIMIT:
            return self.infeasible(it, (lo, math.inf), (
                f"no friction up to mu = {MU_LIMIT:.3g} holds the stance (certified infeasible "
                "there): it could be held, if at all, only in the limit of infinite friction — "
                "some foot must carry tangential force with (almost) no normal force"))
        fam = search.fam
        if best is None or math.isinf(hi):
            return self.result(math.inf, self.nan if best is None else fam.full(best),
                               "inaccurate", (
                f"no verified distribution was found ({search.undecided} values of the friction "
                f"scale were undecided by every solver); certified infeasible below {lo:.6g}"),
                it, (lo, math.inf))
        F = fam.full(best)
        if hi <= 0.0 or hi - lo <= rtol * hi:
            return self.result(hi, F, it=it, bracket=(lo, hi))
        why = ("max_iter reached" if it >= max_iter else
               "values of the friction scale near the threshold were not certified by any solver")
        return self.result(hi, F, "inaccurate", f"bracket [{lo:.6g}, {hi:.6g}] not closed to "
                           f"rtol={rtol:g}: {why}", it, (lo, hi))


def _why_infeasible(stance: Stance, friction: FrictionModel) -> str:
    """Why λ = ∞ is infeasible: the torque limits (feasible without them) or the geometry."""
    untorqued = stance.replace(contacts=tuple(c.replace(tau_max=None) for c in stance.contacts))
    loose = _Family(untorqued, friction).evaluate([math.inf])
    if np.isfinite(loose.need[0]) or loose.t[0] >= 0:
        return "the torque limits cannot deliver the load (it is feasible without them)"
    return ("the contact geometry and normal bounds cannot carry the load (e.g. the load line "
            "falls outside the support polygon, or the contacts are too few or collinear)")


class _Search:
    """The certified bracket [lo, hi] of :func:`required_friction` over a family: ``best`` the
    distribution whose need is ``hi``, ``it`` values of λ tested, ``undecided`` those no solver
    decided, ``tested`` λ → margin t*(λ) of the converged ones."""

    def __init__(self, fam: "_Family"):
        self.fam = fam
        self.lo, self.hi = 0.0, math.inf
        self.best = None
        self.it = 0
        self.undecided = 0
        self.tested: dict[float, float] = {}

    def run(self, points) -> bool:
        """Test the λ of ``points`` (and Dinkelbach's step from the best distribution so far);
        move the certified bracket; True when it moved."""
        fam = self.fam
        points = sorted({float(p) for p in points if p not in self.tested and self.lo <= p})
        W = np.ones((len(points), fam.batch.m))
        if self.best is not None and 0.0 < self.hi < math.inf:
            points.append(self.hi)                  # λ ← need(argmax weighted margin at λ)
            W = np.vstack([W, fam.weights(self.best)])
        if not points:
            return False
        ev = fam.evaluate(points, W)
        self.it += len(points)
        moved = self._upper(ev)
        moved |= self._lower(ev, points, [i for i in range(len(points)) if not ev.t[i] >= 0])
        # where the IPM did not converge and the answer matters (inside the new bracket, or
        # λ = ∞ while nothing finite is known): the direct path
        late = [i for i in range(len(points)) if not ev.conv[i] and self.lo < points[i]
                and (points[i] < self.hi or math.isinf(self.hi))]
        for i in late:
            if ev.settle(i) and points[i] > self.lo:
                self.lo, moved = points[i], True
            if not np.isfinite(ev.t[i]):
                self.undecided += 1
        if late:
            moved |= self._upper(ev)
        for lam, tv, w in zip(points, ev.t, W):
            if np.isfinite(tv) and np.all(w == 1.0):
                self.tested[lam] = float(tv)
        self.lo = min(self.lo, self.hi)
        return moved

    def _upper(self, ev) -> bool:
        """hi ← the smallest need of the distributions found; True when it moved."""
        j = int(np.argmin(ev.need))
        if ev.need[j] < self.hi:
            self.hi, self.best = max(float(ev.need[j]), 0.0), ev.forces[j].copy()
            if self.hi <= ZERO:
                self.hi = 0.0
            return True
        return False

    def _lower(self, ev, points, candidates) -> bool:
        """lo ← the largest λ of ``candidates`` certified infeasible; True when it moved."""
        for i in sorted(candidates, key=lambda i: -points[i]):
            if points[i] <= self.lo:
                return False
            if ev.certified(i):
                self.lo = points[i]
                return True
        return False

    def bisect(self, rtol: float, max_iter: int) -> None:
        """Close the bracket to ``rtol`` (three rounds without a move stop it)."""
        stalls = 0
        while math.isfinite(self.hi) and self.hi > 0.0 and self.hi - self.lo > rtol * self.hi \
                and self.it < max_iter and self.lo < MU_LIMIT:
            pts = _next_points(self.lo, self.hi, self.tested, stalls, rtol)
            if self.run(pts[:max(1, max_iter - self.it)]):
                stalls = 0
            else:
                stalls += 1
                if stalls >= 3:
                    break


def _next_points(lo: float, hi: float, tested: dict[float, float], stalls: int,
                 rtol: float) -> list[float]:
    """The λ to test next inside (lo, hi): half of them spread over the bracket (geometric
    when it spans decades), half around the root of the secant through the two tested λ
    nearest the sign change of the margin t*(λ) (it crosses 0 exactly at λ*)."""
    w = hi - lo
    n_spread = PER_ROUND // 2 if stalls == 0 else PER_ROUND
    if lo <= 0.0:
        spread = np.geomspace(hi * 1e-9, hi, n_spread + 1, endpoint=False)[1:]
    elif hi / lo > 4.0:
        spread = np.geomspace(lo, hi, n_spread + 2)[1:-1]
    else:
        shift = 0.37 * stalls
        spread = lo + w * ((np.arange(n_spread) + 0.5 + shift) % n_spread + 0.5) / (n_spread + 1)
    pts = list(spread)
    # just below the upper end: where the certificate of a converged bracket must come from
    pts += [hi * (1.0 - f * rtol) for f in (0.25, 0.5, 0.9)]
    neg = [(lam, t) for lam, t in tested.items() if t < 0 and lam < hi]
    pos = [(lam, t) for lam, t in tested.items() if t >= 0 and lam > lo and math.isfinite(lam)]
    if stalls == 0 and neg and pos:
        la, ta = max(neg)
        lb, tb = min(pos)
        if tb > ta:
            root = la + (lb - la) * (-ta) / (tb - ta)
            d = lb - la
            for f in (1e-6, 1e-4, 1e-2, 1e-1):
                pts += [root - f * d, root + f * d]
    return [float(p) for p in pts if lo < p < hi]
