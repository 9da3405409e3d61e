"""Batches of same-structure stances as arrays: the data model of ``solve_cycle``'s fast path.

A :class:`StanceBatch` holds B stances that share their *structure* — number of contacts,
which are fixed, which normal bounds and torque limits are finite, level or not, prescribed
tangential forces or not — as stacked numpy arrays, so a formulation's ``batch`` function
(``MethodSpec.batch``) can build and solve all B problems with vectorised code.  The same
numbers the per-stance formulations read (free contacts, W̃ = W + A_fixed G_fixed, σ =
:meth:`Stance.scale`) are packed, once per stance (cached on the immutable stance).

:func:`verify` is the vectorised twin of the truthfulness check of :func:`forcealloc.solve`
(equilibrium and the method's enforced families to 1e-6 of σ): a fast-path answer is only
reported ``optimal`` when it passes exactly the check the declarative path applies.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .arrays import ArrayStances, batch_fields
from .errors import ProblemError
from .friction_models import FrictionModel, friction_model
from .solution import FEASIBILITY_RTOL
from .stance import Stance, _Frozen, _mu, freeze_arrays

#: The keywords of :meth:`StanceBatch.from_arrays` besides positions, mu and load.
FROM_ARRAYS_KEYWORDS = ("normals", "fz_min", "fz_max", "torque_map", "tau_max", "time")

__all__ = ["StanceBatch", "BatchResult", "group", "verify", "FALLBACK"]

#: Status a fast path gives a sample it could not certify: ``solve_cycle`` then solves that
#: sample on the declarative path instead (never reported to users).
FALLBACK = "fallback"


@dataclass(frozen=True, eq=False)
class StanceBatch(_Frozen):
    """B stances whose *free* contacts share one structure (module docstring); arrays over
    the free contacts.  Stances with different numbers of contacts or different fixed
    contacts share a batch when their free contacts look alike (Chen's δ-blended four-leg
    stances and his three-leg stances all have three free feet).

    Attributes
    ----------
    index:
        (B,) positions of these stances in the caller's sequence.
    stances:
        The stances themselves.
    free_index:
        (B, m) indices of the free contacts within each stance.
    positions, frames, mu, fz_min, fz_max:
        (B, m, 3), (B, m, 3, 3), (B, m), (B, m), (B, m).
    lo, hi:
        (m,) bool: finite fz_min / fz_max (same for every stance of the batch).
    torque_map, tau_max, torque_row:
        (B, K, 3), (B, K) finite torque-limit rows and (K,) the free contact of each row.
    load:
        (B, 6) W̃ = W + A_fixed G_fixed — the load of the free contacts.
    sigma:
        (B,) force scale σ.
    fixed_sq:
        (B,) ‖G_fixed‖² (the fixed contacts' share of ½‖G‖²).
    fixed_rows, fixed_contacts, fixed_values:
        Every fixed force of the batch: batch row, contact index in its stance, (3,) force.
    tangential:
        (B, m, 2) prescribed tangential forces, or None.
    level:
        Every normal is +z.
    uniform:
        Every stance has the same contacts and the same fixed ones (then ``n``, ``free``
        and ``fixed_forces`` are defined) — batches built with ``by_contacts=True`` are.
    """

    index: np.ndarray
    stances: Sequence[Stance]
    free_index: np.ndarray
    positions: np.ndarray
    frames: np.ndarray
    mu: np.ndarray
    fz_min: np.ndarray
    fz_max: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    torque_map: np.ndarray
    tau_max: np.ndarray
    torque_row: np.ndarray
    load: np.ndarray
    sigma: np.ndarray
    fixed_sq: np.ndarray
    fixed_rows: np.ndarray
    fixed_contacts: np.ndarray
    fixed_values: np.ndarray
    tangential: np.ndarray | None
    level: bool
    uniform: bool

    def __post_init__(self) -> None:
        freeze_arrays(self)                   # read-only views: a caller's arrays keep their flag

    @property
    def B(self) -> int:
        """Number of stances in the batch."""
        return len(self.index)

    @property
    def m(self) -> int:
        """Free contacts per stance."""
        return self.positions.shape[1]

    @property
    def n(self) -> int:
        """Contacts per stance (``uniform`` batches only)."""
        self._need_uniform("n")
        return self.stances[0].n

    @property
    def free(self) -> tuple[int, ...]:
        """Indices of the free contacts (``uniform`` batches only)."""
        self._need_uniform("free")
        return tuple(int(i) for i in self.free_index[0])

    @property
    def fixed_forces(self) -> np.ndarray:
        """(B, n, 3) imposed forces, zeros on free contacts (``uniform`` batches only)."""
        self._need_uniform("fixed_forces")
        F = np.zeros((self.B, self.n, 3))
        F[self.fixed_rows, self.fixed_contacts] = self.fixed_values
        return F

    def _need_uniform(self, what: str) -> None:
        if not self.uniform:
            raise ValueError(f"StanceBatch.{what} needs a batch of identical contact sets "
                             "(group(..., by_contacts=True))")

    def grasp(self) -> np.ndarray:
        """(B, 6, 3m) Chen's A of the free contacts."""
        P = self.positions
        B, m = P.shape[:2]
        A = np.zeros((B, 6, m, 3))
        ar = np.arange(3)
        A[:, ar, :, ar] = 1.0
        x, y, z = P[..., 0], P[..., 1], P[..., 2]
        # rows 3..5: p × f = (y f_z − z f_y, z f_x − x f_z, x f_y − y f_x)
        A[:, 3, :, 1], A[:, 3, :, 2] = -z, y
        A[:, 4, :, 0], A[:, 4, :, 2] = z, -x
        A[:, 5, :, 0], A[:, 5, :, 1] = -y, x
        return A.reshape(B, 6, 3 * m)

    @classmethod
    def from_arrays(cls, positions: ArrayLike, mu: ArrayLike, load: ArrayLike,
                    **arrays: Any) -> "StanceBatch":
        """B stances straight from arrays, validated vectorised (positions (B, m, 3), mu,
        load (B, 6); keywords ``normals``, ``fz_min``, ``fz_max``, ``torque_map``,
        ``tau_max``, ``time``): see :mod:`forcealloc.arrays`.  ``fa.solve_cycle`` takes the
        batch as it is; its Stance objects are made only when one is read."""
        unknown = sorted(set(arrays) - set(FROM_ARRAYS_KEYWORDS))
        if unknown:
            raise ProblemError(f"StanceBatch.from_arrays: unknown keyword(s) {', '.join(unknown)}; "
                               f"it takes positions, mu, load and {', '.join(FROM_ARRAYS_KEYWORDS)}")
        batch = cls(**batch_fields(positions, mu, load, **arrays))
        batch.stances.batch = batch      # solve_cycle solves the batch itself, not its stances
        return batch

    def with_mu(self, mu: float) -> "StanceBatch":
        """The same batch on ground of friction ``mu`` (every contact; its stances too, made
        on demand for an array batch)."""
        mu = _mu(mu, "StanceBatch.with_mu")
        st = self.stances
        if isinstance(st, ArrayStances):
            stances = st.with_mu(mu)
        else:
            stances = tuple(s.with_mu(mu) for s in st)
        out = dataclasses.replace(self, mu=np.full_like(self.mu, mu), stances=stances)
        if getattr(st, "batch", None) is self:
            stances.batch = out
        return out

    def take(self, rows: ArrayLike) -> "StanceBatch":
        """The batch of stances ``rows`` (indices into this batch, repeats allowed): e.g.
        ``batch.take(np.zeros(K, int))`` is K copies of the first stance."""
        rows = np.asarray(rows, dtype=int)
        take = getattr(self.stances, "take", None)
        stances = take(rows) if take is not None else tuple(self.stances[r] for r in rows)
        # every copy carries its stance's fixed forces (batch row i of the result ← rows[i])
        sel = [(i, j) for i, r in enumerate(rows) for j in np.flatnonzero(self.fixed_rows == r)]
        fr = np.array([i for i, _ in sel], dtype=int)
        pick = np.array([j for _, j in sel], dtype=int)
        fc, fv = self.fixed_contacts[pick], self.fixed_values[pick]
        return dataclasses.replace(
            self, index=self.index[rows], stances=stances,
            free_index=self.free_index[rows], positions=self.positions[rows],
            frames=self.frames[rows], mu=self.mu[rows], fz_min=self.fz_min[rows],
            fz_max=self.fz_max[rows], torque_map=self.torque_map[rows], tau_max=self.tau_max[rows],
            load=self.load[rows], sigma=self.sigma[rows], fixed_sq=self.fixed_sq[rows],
            fixed_rows=fr, fixed_contacts=fc, fixed_values=fv.reshape(-1, 3),
            tangential=None if self.tangential is None else self.tangential[rows])

    def full_forces(self, free_forces: np.ndarray) -> np.ndarray:
        """(B, n, 3) forces of every contact from (B, m, 3) free ones (``uniform`` only)."""
        F = self.fixed_forces
        F[:, list(self.free)] = free_forces
        return F


@dataclass
class BatchResult:
    """What a formulation's ``batch`` function returns for a :class:`StanceBatch`.

    ``forces`` (B, m, 3) of the *free* contacts in newtons (NaN where unknown), ``status`` (B,) — ``"optimal"``,
    ``"infeasible"``, ``"unbounded"`` or :data:`FALLBACK` —, ``objective`` (B,) in the
    method's physical units, ``solver`` the name of what ran, ``message(row)`` why a row is
    not optimal (called only when its Solution is built, so a cycle of infeasible samples
    formats no text it does not show), ``extras`` {name: (B, …) array} per-sample method data,
    ``certified`` how its ``infeasible`` rows are proved (they are then reported as such,
    without the confirmation :func:`forcealloc.solve` gives a solver's unproved verdict).
    Left ``None`` (the default) the verdicts are unproved: ``solve_cycle`` hands those rows to
    the declarative path, which confirms them — a fast path that forgets to say how it proves
    infeasibility fails closed, not open.
    """

    forces: np.ndarray
    status: np.ndarray
    objective: np.ndarray
    solver: str
    message: Callable[[int], str] = field(default=lambda row: "")
    extras: dict[str, Any] = field(default_factory=dict)
    certified: str | None = None

    @classmethod
    def empty(cls, batch: "StanceBatch", solver: str) -> "BatchResult":
        """Every row :data:`FALLBACK` (NaN forces and objective): the starting point of a
        batch function, and its answer when it cannot treat the batch at all."""
        return cls(np.full((batch.B, batch.m, 3), np.nan), np.full(batch.B, FALLBACK, dtype=object),
                   np.full(batch.B, np.nan), solver)


def group(stances: Sequence[Stance], *, by_contacts: bool = False) -> list[StanceBatch]:
    """Split stances into batches whose free contacts share one structure (in order of first
    appearance).  ``by_contacts=True`` also separates stances with different contact counts
    or fixed contacts (needed when an objective couples free and fixed forces, e.g. a full
    ``Q``)."""
    keys: dict[tuple, list[int]] = {}
    packed = [s._batch_data for s in stances]
    for i, (key, contacts, _) in enumerate(packed):
        keys.setdefault((key, contacts) if by_contacts else key, []).append(i)
    out = []
    for rows in keys.values():
        m, lo, hi, trow, level, has_t = packed[rows[0]][0]
        K = len(trow)
        X = np.stack([packed[i][2][0] for i in rows])         # (B, flat) — see Stance._batch_data
        B = len(rows)
        sizes = [3 * m, 9 * m, m, m, m, 3 * K, K, 6, 1, m, 1, 2 * m if has_t else 0]
        parts = np.split(X, np.cumsum(sizes)[:-1], axis=1)
        fixed = [(r, c, v) for r, i in enumerate(rows) for c, v in packed[i][2][1]]
        out.append(StanceBatch(
            index=np.array(rows), stances=tuple(stances[i] for i in rows),
            free_index=parts[9].astype(int), positions=parts[0].reshape(B, m, 3),
            frames=parts[1].reshape(B, m, 3, 3), mu=parts[2], fz_min=parts[3], fz_max=parts[4],
            lo=np.array(lo, dtype=bool), hi=np.array(hi, dtype=bool),
            torque_map=parts[5].reshape(B, K, 3), tau_max=parts[6],
            torque_row=np.array(trow, dtype=int), load=parts[7], sigma=parts[8][:, 0],
            fixed_sq=parts[10][:, 0],
            fixed_rows=np.array([f[0] for f in fixed], dtype=int),
            fixed_contacts=np.array([f[1] for f in fixed], dtype=int),
            fixed_values=np.array([f[2] for f in fixed], dtype=float).reshape(-1, 3),
            tangential=parts[11].reshape(B, m, 2) if has_t else None, level=level,
            uniform=len({packed[i][1] for i in rows}) == 1))
    return out


def local_forces(batch: StanceBatch, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f_t1, f_t2, f_n), each (B, m): free-contact forces in the contact frames Rᵀf
    (written out: small-axis einsum/matmul calls cost more than the arithmetic here)."""
    R = batch.frames
    f0, f1, f2 = F[..., 0], F[..., 1], F[..., 2]
    return tuple(f0 * R[..., 0, i] + f1 * R[..., 1, i] + f2 * R[..., 2, i] for i in range(3))


def residual(batch: StanceBatch, F: np.ndarray) -> np.ndarray:
    """(B,) ‖A G + W‖∞ of the whole stance, from (B, m, 3) free-contact forces:
    A_free G_free + W̃ = [Σ fᵢ; Σ pᵢ × fᵢ] + W̃ with W̃ = W + A_fixed G_fixed."""
    P = batch.positions
    x, y, z = P[..., 0], P[..., 1], P[..., 2]
    fx, fy, fz = F[..., 0], F[..., 1], F[..., 2]
    r = np.empty((batch.B, 6))
    r[:, :3] = F.sum(axis=1)
    r[:, 3] = (y * fz - z * fy).sum(axis=1)         # Σ p × f, written out (np.cross is slow
    r[:, 4] = (z * fx - x * fz).sum(axis=1)         # on small arrays)
    r[:, 5] = (x * fy - y * fx).sum(axis=1)
    return np.abs(r + batch.load).max(axis=1)


def verify(batch: StanceBatch, F: np.ndarray, friction: "FrictionModel | str | None",
           enforces: Sequence[str], *, rtol: float = FEASIBILITY_RTOL,
           equilibrium: bool = True) -> np.ndarray:
    """(B,) True where (B, m, 3) free-contact forces pass :func:`forcealloc.solve`'s check: finite, the
    equilibrium residual (unless ``equilibrium=False``: a soft-equilibrium method) and the
    violations of ``enforces`` (friction model ``friction`` on the free contacts) within
    ``rtol`` σ (default 1e-6, the truthfulness tolerance) — the same formulas as
    :func:`forcealloc.solution.violations`."""
    tol = rtol * batch.sigma
    ok = np.all(np.isfinite(F), axis=(1, 2))
    with np.errstate(invalid="ignore"):
        if equilibrium:
            ok &= residual(batch, F) <= tol
        worst = np.full(batch.B, -np.inf)
        if not {"friction", "normal_min", "normal_max", "torque"} & set(enforces):
            return ok
        ft1, ft2, fn = local_forces(batch, F)
        model = friction_model(friction)
        if "friction" in enforces and model.constrains:
            v = model.violation(ft1, ft2, fn, batch.mu)
            worst = np.maximum(worst, v.max(axis=1))
        if "normal_min" in enforces and batch.lo.any():
            worst = np.maximum(worst, (batch.fz_min - fn)[:, batch.lo].max(axis=1))
        if "normal_max" in enforces and batch.hi.any():
            worst = np.maximum(worst, (fn - batch.fz_max)[:, batch.hi].max(axis=1))
        if "torque" in enforces and batch.torque_row.size:
            Ft, T = F[:, batch.torque_row], batch.torque_map
            tau = T[..., 0] * Ft[..., 0] + T[..., 1] * Ft[..., 1] + T[..., 2] * Ft[..., 2]
            worst = np.maximum(worst, (np.abs(tau) - batch.tau_max).max(axis=1))
        ok &= ~(worst > tol)
    return ok
