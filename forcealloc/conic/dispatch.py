r"""The solver layer's dispatcher: the shared statement of a :class:`~forcealloc.StanceBatch`,
solved by the fastest of the core's solvers that can certify it.

``solve_batch(batch, friction, objective, options)`` is the fast path of ``lp_pyramid``,
``qp_pyramid``, ``socp_cone`` (and ``min_torque``'s per-contact blocks, ``smooth_cone``'s
relaxation, any plugin's): *the same problem* as the declarative CVXPY statement
(:mod:`forcealloc.declarative`) — same variables g = G/σ over the free contacts, same
constraint families (the rows of :func:`forcealloc.conic.build.inequality_rows`, from the
friction model's own rows, :mod:`forcealloc.friction_models`), same σ — for B stances as
stacked arrays:

* friction: the model's rows — polyhedral ``c d_k·(t1ᵢ·gᵢ, t2ᵢ·gᵢ) − (μᵢ/δ) nᵢ·gᵢ (+ t) ≤ 0``
  (the pyramids), or the exact cone ``(μᵢ nᵢ·gᵢ, t1ᵢ·gᵢ, t2ᵢ·gᵢ) ∈ Q³``;
* bounds  −nᵢ·gᵢ ≤ −fz_minᵢ/σ,  nᵢ·gᵢ ≤ fz_maxᵢ/σ (finite ones);  torque  ±T_k gᵢ ≤ τ_k/σ;
* equilibrium A g = b (A: 6 × 3m grasp matrix of the free contacts, b = −W̃/σ);
* objective ``quad``: ½ gᵀQ_ff g + qᵀg, q = (p_f + Q_f,fixed G_fixed)/σ  (Q, p options as in
  :func:`forcealloc.objective.quadratic_objective`); ``margin``: maximise t ≥ 0 (linear
  friction rows only).

Its thresholds and tolerances are one :class:`Settings` value: the defaults below, another
for one call (``settings=``), or for a block of code with :func:`using` (a context variable:
per thread, never a module global to patch).

Four solvers, one statement:

* :mod:`forcealloc.conic.active_set` for the pyramid QP (every row linear, Q_ff block
  diagonal): the dual active-set method of Goldfarb & Idnani (1983), compiled, after a closed
  form of the equality-constrained minimiser (a 6 × 6 system) that is the optimum whenever no
  row is active; its answers are KKT-checked and exact to round-off, and the stances it does
  not certify (infeasible, degenerate) go to the interior-point method below.
* :mod:`forcealloc.conic.simplex` for the margin LP of up to five free feet: Cheng & Orin's
  compact dual by a compiled revised simplex method (the equalities eliminated per stance by
  a Householder QR), answers certified by LP duality; it returns a vertex, as HiGHS does.
* :mod:`forcealloc.conic.contact_ipm` (whenever Q_ff is block diagonal over the contacts —
  the default Q = I and every per-contact weighting): the forces stay the variables, every
  Newton step is a 6 × 6 Schur complement, O(m) per iteration (Boyd & Wegbreit 2007).
  Tolerance 1e-11 for the QP/SOCP (forces within ~1e-9 σ of the optimum, no polish needed),
  1e-10 for the LP.
* :mod:`forcealloc.conic.ipm` for a Q that couples contacts: the equalities eliminated by the
  complete QR factorisation Aᵀ = [Q₁ Q₂][R; 0] (Cheng & Orin 1990; Chen et al. 2000 eqs.
  20–24, with an orthonormal basis), g = g₀ + Z u, a dense (3m − 6)-variable cone QP, and an
  active-set polish of the QP/SOCP optimum.

Stances whose free contacts do not span the six equilibrium equations (rank A < 6:
collinear feet, fewer than three contacts), every sample the IPM neither solves to its
tolerance nor proves infeasible (an LP that stalls is first solved again with the other
regularisations of ``REG_MARGIN_RETRY``), and (dense path) every optimum whose polish is not
certified, come back as ``fallback`` and are solved on the declarative path by
``solve_cycle`` — so the statuses are the declarative ones by construction where the
fast path is unsure.  Continuity against ``Stance.previous`` (``w_c``) couples consecutive
samples and is never batched.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterator, Mapping

import numpy as np

from ..batch import BatchResult, StanceBatch
from ..errors import ProblemError
from ..objective import batch_physical_quadratic, free_quadratic
from . import active_set as _aset
from . import contact_ipm as _cipm
from . import ipm as _ipm
from . import simplex as _simplex
from .build import equilibrium, equilibrium_rhs, inequality_rows, nullspace, reduce

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from ..friction_models import FrictionModel

__all__ = ["solve_batch", "Settings", "DEFAULT_SETTINGS", "current_settings", "using",
           "build", "build_contact", "spans_equilibrium", "SOLVER"]

SOLVER = "forcealloc-ipm"
SQRT2 = math.sqrt(2.0)
#: Stopping tolerances of the structured IPM (module docstring).
TOL_QUAD, TOL_MARGIN = 1e-11, 1e-10
#: KKT tolerance of the active-set answers (scaled units; they are exact to round-off).
TOL_ACTIVE_SET = 1e-9
#: Duality-gap tolerance of the simplex answers (scaled units), and the most free feet it
#: takes: its pivots grow quickly with the rows (4 feet 13, 6 feet 45, 8 feet 78 — measured);
#: the interior-point method is the faster one from 6 feet.
TOL_SIMPLEX, SIMPLEX_MAX_FEET = 1e-9, 5
#: Its static regularisation δᵢ = reg · max(1, diag Dᵢ): small where P ≻ 0 (the refinement
#: contracts by δ/(λmin(Dᵢ) + δ), λmin ≥ 1), larger for the LP (P = 0, λmin(Dᵢ) → 0; below
#: 1e-11 up to a tenth of random LPs stall before the tolerance — measured, see the tests).
REG_QUAD, REG_MARGIN = 1e-14, 1e-11
#: … and what the LP's stalled stances are tried again with before the dense path: a stall is
#: a regularisation that the refinement cannot remove (δᵢ ≫ λmin(Dᵢ)) or one too small for
#: the factorisation; which one differs by stance (measured on 10 000 random stances of 4–32
#: feet, level and tilted: 8 stall at 1e-11 — which ones shifts with round-off —, 1e-10 then
#: 1e-13 solve all 8, where the dense and declarative paths cost ≈ 1000× a kernel lane).
REG_MARGIN_RETRY = (1e-10, 1e-13)
#: Its iteration cap: random stances converge in 7–15 iterations (≤ 23 seen in 3200); a lane
#: still running at 30 is stalled and goes to the dense path — waiting longer holds its
#: lane-mates (one stalled LP lane made a 100-stance batch 2.5× slower at 60).
MAX_ITER = 30
#: Free contacts whose positions lie within this fraction of their spread from one line
#: leave A rank-deficient (the fast path hands them to the declarative one).
COLLINEAR_RTOL = 1e-9


@dataclass(frozen=True)
class Settings:
    """The dispatcher's thresholds and tolerances (the module constants are the defaults and
    say why each is what it is): ``tol_quad``/``tol_margin`` the structured IPM's stopping
    tolerances, ``reg_quad``/``reg_margin`` its regularisations and ``reg_margin_retry`` what
    a stalled LP is tried again with, ``max_iter`` its iteration cap, ``tol_active_set`` and
    ``tol_simplex`` the certificates' tolerances of the active-set and simplex answers, and
    ``simplex_max_feet`` the most free feet the margin LP is given to the simplex method
    (0: never — the interior-point path alone)."""

    tol_quad: float = TOL_QUAD
    tol_margin: float = TOL_MARGIN
    tol_active_set: float = TOL_ACTIVE_SET
    tol_simplex: float = TOL_SIMPLEX
    simplex_max_feet: int = SIMPLEX_MAX_FEET
    reg_quad: float = REG_QUAD
    reg_margin: float = REG_MARGIN
    reg_margin_retry: tuple[float, ...] = REG_MARGIN_RETRY
    max_iter: int = MAX_ITER

    def replace(self, **changes: Any) -> "Settings":
        """A copy with ``changes``."""
        return dataclasses.replace(self, **changes)


#: The settings every call uses unless told otherwise.
DEFAULT_SETTINGS = Settings()
_CURRENT: contextvars.ContextVar[Settings] = contextvars.ContextVar("forcealloc_dispatch",
                                                                   default=DEFAULT_SETTINGS)


def current_settings() -> Settings:
    """The settings in force here (:func:`using`), the defaults otherwise."""
    return _CURRENT.get()


@contextlib.contextmanager
def using(settings: Settings | None = None, **changes: Any) -> Iterator[Settings]:
    """Run a block with other dispatcher settings (``settings``, or the current ones with
    ``changes``), e.g. the margin LP on its interior-point path alone::

        with dispatch.using(simplex_max_feet=0):
            fa.solve_cycle(batch, "lp_pyramid")

    A context variable: other threads (and tasks) keep theirs."""
    new = (settings or current_settings()).replace(**changes) if changes else \
        (settings or current_settings())
    token = _CURRENT.set(new)
    try:
        yield new
    finally:
        _CURRENT.reset(token)


def spans_equilibrium(positions: np.ndarray) -> np.ndarray:
    """(B,) whether the grasp matrix of (B, m, 3) contact positions has rank 6, i.e. the points
    are not all on one line (Aᵀy = 0 needs y_m ∥ every pᵢ − pⱼ): O(m) per stance — the
    farthest point p_f from p₀ fixes the line, and some point must leave it by more than
    ``COLLINEAR_RTOL`` × ‖p_f − p₀‖."""
    d = positions - positions[:, :1]
    L = np.linalg.norm(d, axis=2)
    far = np.take_along_axis(d, np.argmax(L, axis=1)[:, None, None], axis=1)[:, 0]
    Lmax = L.max(axis=1)
    u = far / np.where(Lmax > 0, Lmax, 1.0)[:, None]
    off = np.linalg.norm(np.cross(d, u[:, None, :]), axis=2).max(axis=1)
    return (Lmax > 0) & (off > COLLINEAR_RTOL * Lmax)


def _contact_blocks(Hf: np.ndarray, m: int) -> np.ndarray | None:
    """(1, m, 3, 3) the diagonal blocks of Hf (3m × 3m), or None if Hf couples contacts."""
    H4 = Hf.reshape(m, 3, m, 3)
    blocks = np.stack([H4[i, :, i, :] for i in range(m)])
    off = H4.copy()
    for i in range(m):
        off[i, :, i, :] = 0.0
    return None if np.any(off) else blocks[None]


def _pairs(rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(plus, minus, rest) row indices of :func:`inequality_rows`' linear rows: the ± pairs
    (normal_max with normal_min of one contact, each torque row with its negation), whose row
    vectors are opposite, and the other linear rows in their order (friction first)."""
    kinds, nl, contact = rows.kinds, rows.n_lin, rows.contact
    lo = [r for r in range(nl) if kinds[r] == "normal_min"]
    hi = {int(contact[r]): r for r in range(nl) if kinds[r] == "normal_max"}
    plus, minus = [], []
    for r in lo:
        if int(contact[r]) in hi:
            plus.append(hi[int(contact[r])])
            minus.append(r)
    tq = [r for r in range(nl) if kinds[r] == "torque"]
    K = len(tq) // 2                                          # + rows, then their negations
    plus += tq[:K]
    minus += tq[K:]
    used = set(plus) | set(minus)
    rest = [r for r in range(nl) if r not in used]
    return np.array(plus, dtype=int), np.array(minus, dtype=int), np.array(rest, dtype=int)


def build_contact(batch: StanceBatch, friction: FrictionModel | str | None, objective: str,
                  options: Mapping[str, Any],
                  blocks: np.ndarray | None = None) -> _cipm.ContactQP | None:
    """The problems of the batch for :mod:`forcealloc.conic.contact_ipm`, or None when the
    objective couples contacts (then :func:`build`).  The linear rows are reordered — ± pairs
    first (``n_pair``: the kernel treats each pair as one row vector), then the rest — by
    ``prob.take``, without copying them (row j of the problem is row ``take[j]`` of
    :func:`forcealloc.conic.build.inequality_rows`, −1 for the margin's own row)."""
    B, m = batch.B, batch.m
    b = equilibrium_rhs(batch)
    margin = objective == "margin"
    rows = inequality_rows(batch, friction, normalize=not margin)
    plus, minus, rest = _pairs(rows)
    nl = rows.n_lin
    perm = np.concatenate([plus, minus, rest, np.arange(nl, rows.R)]).astype(int)
    contact = rows.contact[perm]
    kinds = [rows.kinds[r] for r in perm]
    e = np.zeros(rows.R)
    if margin:
        e[:nl] = [1.0 if kd == "friction" else 0.0 for kd in kinds[:nl]]   # … + t ≤ 0
        contact = np.concatenate([contact[:nl], [-1], contact[nl:]])
        e = np.concatenate([e[:nl], [-1.0], e[nl:]])                        # −t ≤ 0
        perm = np.concatenate([perm[:nl], [-1], perm[nl:]])                 # (a zero row)
        nl += 1
        P, q = np.zeros((1, m, 3, 3)), np.zeros((B, m, 3))
    elif blocks is not None:                     # per-stance contact blocks (min_torque)
        P, q = blocks, np.zeros((B, m, 3))
    else:
        Hf, qv = free_quadratic(batch, options)
        P = _contact_blocks(Hf, m)
        if P is None:
            return None
        q = qv.reshape(B, m, 3)
    # the rows stay where inequality_rows put them: ``take`` reorders them as the kernel packs
    prob = _cipm.ContactQP(P=P, q=q, positions=batch.positions, b=b, V=rows.V, h=rows.h,
                           contact=contact, e=e, n_lin=nl, n_soc=rows.n_soc,
                           c_t=-1.0 if margin else 0.0, margin=margin, n_pair=len(plus),
                           take=perm)
    return prob


def _block_diag(blocks: np.ndarray) -> np.ndarray:
    """(B, 3m, 3m) block-diagonal matrices of (B, m, 3, 3) contact blocks."""
    B, m = blocks.shape[:2]
    H = np.zeros((B, m, 3, m, 3))
    for i in range(m):
        H[:, i, :, i, :] = blocks[:, i]
    return H.reshape(B, 3 * m, 3 * m)


def build(batch: StanceBatch, friction: FrictionModel | str | None, objective: str,
          options: Mapping[str, Any], blocks: np.ndarray | None = None) -> dict:
    """The reduced cone QPs of the batch (module docstring) and what maps u back to forces:
    the constraint rows of :mod:`forcealloc.conic.build` (the builder every path shares), the
    equalities eliminated by its complete-QR null space."""
    A, b = equilibrium(batch)
    g0, Z, rank_ok = nullspace(A, b)
    margin = objective == "margin"
    # the margin LP measures its margin in force units on the rows as written: no row scaling
    rows = inequality_rows(batch, friction, normalize=not margin)
    Gred, hred = reduce(rows, g0, Z)
    nl, q = rows.n_lin, rows.n_soc
    lin_friction_rows = sum(1 for kd in rows.kinds[:nl] if kd == "friction")   # they come first
    B, k = batch.B, Z.shape[2]
    if margin:
        n_rows = Gred.shape[1] + 1
        Gu = np.zeros((B, n_rows, k + 1))
        Gu[:, :nl, :k] = Gred[:, :nl]
        Gu[:, :lin_friction_rows, k] = 1.0                    # pyramid rows: … + s ≤ 0
        Gu[:, nl, k] = -1.0                                   # −s ≤ 0
        Gu[:, nl + 1:, :k] = Gred[:, nl:]
        hu = np.zeros((B, n_rows))
        hu[:, :nl] = hred[:, :nl]
        hu[:, nl + 1:] = hred[:, nl:]
        P = np.zeros((B, k + 1, k + 1))
        c = np.zeros((B, k + 1))
        c[:, k] = -1.0
        nl += 1
    else:
        Gu, hu = Gred, hred
        if blocks is not None:
            Hf, qv = _block_diag(blocks), np.zeros((B, 3 * batch.m))
        else:
            Hf, qv = free_quadratic(batch, options)
        P = np.swapaxes(Z, 1, 2) @ Hf @ Z
        Hg0 = np.einsum("bij,bj->bi", Hf, g0) if Hf.ndim == 3 else g0 @ Hf.T
        c = np.einsum("bik,bi->bk", Z, Hg0 + qv)
    return {"prob": _ipm.BatchConeQP(P=P, c=c, G=Gu, h=hu, n_lin=nl, n_soc=q), "g0": g0, "Z": Z,
            "rank_ok": rank_ok, "k": k}


def solve_batch(batch: StanceBatch, friction: FrictionModel | str | None, objective: str,
                options: Mapping[str, Any], blocks: np.ndarray | None = None, *,
                settings: Settings | None = None) -> BatchResult:
    """Solve the shared statement for every stance of ``batch`` (module docstring).

    ``friction``: a conic :class:`~forcealloc.FrictionModel` or its registry name;
    ``objective``: ``"quad"`` or ``"margin"``; ``options``: the objective's ``Q``/``p``;
    ``blocks``: (B, m, 3, 3) per-stance contact blocks of the objective ½ gᵀ blockdiag(blocks) g,
    in place of ``Q``/``p`` (the objective is then the caller's to report); ``settings``: this
    call's :class:`Settings` (default :func:`current_settings`).  Rows no solver certifies come
    back as :data:`~forcealloc.batch.FALLBACK`; every infeasible row is proved (a Farkas
    certificate, ``BatchResult.certified``).

    Examples
    --------
    >>> import forcealloc as fa
    >>> from forcealloc.conic import dispatch
    >>> batch = fa.StanceBatch.from_arrays(**fa.examples.random_arrays(5, feet=4, seed=1))
    >>> res = dispatch.solve_batch(batch, fa.EXACT_CONE, "quad", {})
    >>> res.forces.shape, list(res.status)
    ((5, 4, 3), ['optimal', 'optimal', 'optimal', 'optimal', 'optimal'])
    >>> with dispatch.using(simplex_max_feet=0):         # the margin LP on the IPM alone
    ...     lp = dispatch.solve_batch(batch, "pyramid", "margin", {})
    >>> bool(abs(lp.objective - dispatch.solve_batch(batch, "pyramid", "margin", {}).objective).max() < 1e-6)
    True
    """
    cfg = settings or current_settings()
    if objective not in ("quad", "margin"):
        raise ProblemError(f"objective must be 'quad' or 'margin', got {objective!r}")
    if 3 * batch.m <= 6:                                     # no freedom left: the reference path
        return BatchResult.empty(batch, SOLVER)
    prob = build_contact(batch, friction, objective, options, blocks)
    if prob is None:
        return _solve_reduced(batch, friction, objective, options)
    if not prob.margin and prob.n_soc == 0:
        return _solve_active_set(batch, prob, friction, objective, options, blocks, cfg)
    if prob.margin and prob.n_soc == 0 and batch.m <= cfg.simplex_max_feet:
        return _solve_simplex(batch, prob, friction, objective, options, cfg)
    return _solve_ipm(batch, prob, friction, objective, options, blocks, cfg)


def _solve_simplex(batch: StanceBatch, prob, friction, objective, options, cfg) -> BatchResult:
    """The margin LP of a few feet: Cheng & Orin's compact dual by the compiled revised simplex
    method of :mod:`forcealloc.conic.simplex` (optimal and infeasible answers certified by LP
    duality / a Farkas ray); what it leaves open goes to the interior-point method."""
    g, t, z, st, pivots = _simplex.solve(prob, tol=cfg.tol_simplex)
    spans = spans_equilibrium(batch.positions)
    opt = (st == _simplex.OPTIMAL) & spans
    inf = (st == _simplex.INFEASIBLE) & spans
    B = batch.B
    out = BatchResult.empty(batch, SOLVER)
    out.status[opt], out.status[inf] = "optimal", "infeasible"
    out.forces[opt] = (g * batch.sigma[:, None, None])[opt]
    out.objective[opt] = (t * batch.sigma)[opt]
    # cᵀu of the compact dual at its solution z: Σ z_r (h_r − V_r·g) (= the margin)
    gc = np.where(prob.contact[None, :, None] >= 0, g[:, np.maximum(prob.contact, 0)], 0.0)
    dual = np.full(B, np.nan)
    V, h = prob.rows()
    dual[opt] = (np.sum(z * (h - np.sum(V * gc, axis=2)), axis=1) * batch.sigma)[opt]
    extras = {"iterations": pivots.copy(), "polished": np.zeros(B, dtype=bool),
              "dense_path": np.zeros(B, dtype=bool), "dual_objective": dual,
              "simplex": opt | inf}
    out.certified = f"Farkas certificate ({SOLVER})"
    _rest_to_ipm(batch, out, extras, np.flatnonzero(~(opt | inf)), friction, objective, options,
                 None, cfg)
    return out


def _solve_active_set(batch: StanceBatch, prob, friction, objective, options, blocks,
                      cfg) -> BatchResult:
    """QPs with linear rows only (the pyramid): the compiled dual active-set method of
    :mod:`forcealloc.conic.active_set` (KKT-checked answers); what it does not certify —
    infeasible or degenerate stances — goes to the interior-point method (:func:`_solve_ipm`)."""
    g, _y, _z, st, steps = _aset.solve(prob, tol=cfg.tol_active_set)
    done = (st == _aset.OPTIMAL) & spans_equilibrium(batch.positions)
    B = batch.B
    out = BatchResult.empty(batch, SOLVER)
    free_forces = g * batch.sigma[:, None, None]
    out.status[done] = "optimal"
    out.forces[done] = free_forces[done]
    if blocks is None:
        out.objective[done] = batch_physical_quadratic(batch, free_forces, options)[done]
    extras = {"iterations": steps.copy(), "polished": np.zeros(B, dtype=bool),
              "dense_path": np.zeros(B, dtype=bool), "active_set": done.copy()}
    out.certified = f"Farkas certificate ({SOLVER})"
    _rest_to_ipm(batch, out, extras, np.flatnonzero(~done), friction, objective, options, blocks,
                 cfg)
    return out


def _rest_to_ipm(batch, out, extras, rest, friction, objective, options, blocks, cfg) -> None:
    """Solve the stances ``rest`` that a first solver left open with :func:`_solve_ipm` and
    merge its answers and per-stance extras into ``out`` (which then carries ``extras``)."""
    if rest.size:
        sub_batch = batch.take(rest)
        sub_blocks = None if blocks is None else blocks[rest]
        sub = _solve_ipm(sub_batch, build_contact(sub_batch, friction, objective, options, sub_blocks),
                         friction, objective, options, sub_blocks, cfg)
        out.status[rest], out.forces[rest], out.objective[rest] = sub.status, sub.forces, sub.objective
        for k in extras:
            if k in sub.extras:
                extras[k][rest] = sub.extras[k]
    out.extras = extras


def _solve_ipm(batch: StanceBatch, prob, friction, objective, options, blocks, cfg) -> BatchResult:
    """The structured interior-point method (module docstring) on the batch's problems."""
    B = batch.B
    out = BatchResult.empty(batch, SOLVER)
    status, forces, obj = out.status, out.forces, out.objective
    tol = cfg.tol_margin if prob.margin else cfg.tol_quad
    res = _cipm.solve(prob, tol=tol, reg=cfg.reg_margin if prob.margin else cfg.reg_quad,
                      max_iter=cfg.max_iter)
    rank_ok = spans_equilibrium(batch.positions)
    for reg in cfg.reg_margin_retry if prob.margin else ():
        stuck = np.flatnonzero((res.status == _cipm.UNKNOWN) & rank_ok)
        if not stuck.size:
            break
        again = _cipm.solve(prob.subset(stuck), tol=tol, reg=reg, max_iter=cfg.max_iter)
        again.iterations += res.iterations[stuck]               # what the stance cost in all
        for name in ("g", "t", "y", "s", "z", "status", "iterations"):
            getattr(res, name)[stuck] = getattr(again, name)
    free_forces = res.g * batch.sigma[:, None, None]
    opt = (res.status == _cipm.OPTIMAL) & rank_ok
    inf = (res.status == _cipm.INFEASIBLE) & rank_ok
    polished = np.zeros(B, dtype=bool)
    if not prob.margin:
        weak = np.flatnonzero(opt & _weakly_active(res, prob))
        if weak.size:
            ok_w, g_w = _polish_weak(batch.take(weak), friction, objective, options, res, weak,
                                     prob.take, None if blocks is None else blocks[weak])
            polished[weak] = ok_w
            free_forces[weak[ok_w]] = g_w[ok_w] * batch.sigma[weak[ok_w], None, None]
            opt[weak[~ok_w]] = False                 # uncertified: the declarative path
    status[opt] = "optimal"
    status[inf] = "infeasible"
    forces[opt] = free_forces[opt]
    if prob.margin:
        obj[opt] = res.t[opt] * batch.sigma[opt]
        dual = np.full(B, np.nan)        # cᵀu of the LP dual at the multipliers z: zᵀ(s + e t)
        dual[opt] = np.sum(res.z * (res.s + prob.e * res.t[:, None]), axis=1)[opt] * batch.sigma[opt]
    elif blocks is None:
        obj[opt] = batch_physical_quadratic(batch, free_forces, options)[opt]
    iterations = res.iterations.copy()
    # what the structured IPM leaves open (mostly infeasible stances whose iterates break down
    # before the Farkas test holds) goes to the dense path first, the declarative one after
    rest = np.flatnonzero(~opt & ~inf & rank_ok)
    if rest.size:
        sub = _solve_reduced(batch.take(rest), friction, objective, options,
                             None if blocks is None else blocks[rest])
        status[rest], forces[rest], obj[rest] = sub.status, sub.forces, sub.objective
        polished[rest] = sub.extras["polished"]
        iterations[rest] += sub.extras["iterations"]
        if prob.margin:
            dual[rest] = sub.extras["dual_objective"]
    dense = np.zeros(B, dtype=bool)
    dense[rest] = True
    out.extras = {"iterations": iterations, "polished": polished, "dense_path": dense}
    if prob.margin:
        out.extras["dual_objective"] = dual
    out.certified = f"Farkas certificate ({SOLVER})"
    return out


#: A row (a cone) is weakly active where its slack and its multiplier both stay below this
#: at the IPM's optimum (σ-scaled units, forces and multipliers O(1)).
WEAK = 1e-3


def _weakly_active(res, prob) -> np.ndarray:
    """(B,) some row has slack and multiplier both below ``WEAK``, or some cone is active:
    there the IPM point is only ≈ √(sᵀz) accurate (1e-6 of the forces at tol 1e-11) and
    needs the active-set polish."""
    nl = prob.n_lin
    s, z = res.s, res.z
    weak = np.zeros(len(s), dtype=bool)
    if nl:
        weak |= np.any(np.maximum(s[:, :nl], z[:, :nl]) < WEAK, axis=1)
    if prob.n_soc:
        # and a cone active on its boundary (z₀ > 0, s ≠ 0): measured, the IPM's forces there
        # also converge only as √(sᵀz) (1e-6 σ at 1e-11, 5e-8 σ at 1e-14)
        weak |= np.any(z[:, nl::3] > 1e-8, axis=1)
    return weak


def _polish_weak(sub: StanceBatch, friction, objective, options, res, rows, perm, blocks=None):
    """The active-set polish of :func:`forcealloc.conic.ipm._polish` for the stances ``rows``
    of a structured-IPM result, on their reduced problem (:func:`build`): (certified (b,),
    g (b, m, 3))."""
    d = build(sub, friction, objective, options, blocks)
    g = res.g[rows].reshape(len(rows), -1)
    u = np.einsum("bik,bi->bk", d["Z"], g - d["g0"])
    prob = d["prob"]
    s = prob.h - np.einsum("brk,bk->br", prob.G, u)
    z = np.empty((len(rows), prob.G.shape[1]))
    z[:, perm] = res.z[rows]                            # back to the builder's row order
    r = _ipm.IPMResult(u=u, s=s, z=z,
                       status=np.where(d["rank_ok"], _ipm.OPTIMAL, _ipm.UNKNOWN),
                       iterations=res.iterations[rows].copy(),
                       polished=np.zeros(len(rows), dtype=bool))
    _ipm._polish(prob, r)
    gp = d["g0"] + np.einsum("bik,bk->bi", d["Z"], r.u)
    return r.polished & d["rank_ok"], gp.reshape(len(rows), sub.m, 3)


def _solve_reduced(batch: StanceBatch, friction, objective: str, options,
                   blocks=None) -> BatchResult:
    """The dense path (module docstring): a Q that couples contacts."""
    B = batch.B
    out = BatchResult.empty(batch, SOLVER)
    status, forces, obj = out.status, out.forces, out.objective
    d = build(batch, friction, objective, options, blocks)
    res = _ipm.solve_batch(d["prob"], polish=objective == "quad")   # LP optima need not be unique
    k = d["k"]
    u = res.u[:, :k]
    g = d["g0"] + np.einsum("bik,bk->bi", d["Z"], u)
    free_forces = (g * batch.sigma[:, None]).reshape(B, batch.m, 3)
    opt = (res.status == _ipm.OPTIMAL) & d["rank_ok"]
    if objective == "quad":
        # an unpolished IPM point is only ~√gap accurate where a constraint is weakly active:
        # hand it to the declarative path rather than report forces 1e-5 off the optimum
        opt &= res.polished
    inf = (res.status == _ipm.INFEASIBLE) & d["rank_ok"]
    status[opt] = "optimal"
    status[inf] = "infeasible"
    forces[opt] = free_forces[opt]
    out.extras = {"iterations": res.iterations, "polished": res.polished}
    if objective == "margin":
        obj[opt] = res.u[opt, k] * batch.sigma[opt]
        # cᵀu of the LP dual at the multipliers z: zᵀ(s + e t), e the margin's column
        e_t = d["prob"].G[:, :, k] * res.u[:, k, None]
        dual = np.full(B, np.nan)
        dual[opt] = np.sum(res.z * (res.s + e_t), axis=1)[opt] * batch.sigma[opt]
        out.extras["dual_objective"] = dual
    elif blocks is None:
        obj[opt] = batch_physical_quadratic(batch, free_forces, options)[opt]
    out.certified = f"Farkas certificate ({SOLVER}, reduced problem)"
    return out
