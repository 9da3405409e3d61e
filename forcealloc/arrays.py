"""Stances from raw arrays: :meth:`StanceBatch.from_arrays <forcealloc.StanceBatch.from_arrays>`.

A user who has B stances as arrays (contact positions from a simulator, a sweep, a
trajectory optimiser) should not pay for B × m Python objects to get forces.
:func:`batch_fields` validates the arrays vectorised — the same checks, with the same error
messages, as :class:`~forcealloc.Contact` and :class:`~forcealloc.Stance`, naming the
offending stance and contact — and packs them straight into the fields of a
:class:`~forcealloc.batch.StanceBatch` (contact frames, force scale σ and torque rows
computed on the arrays).  The batch's ``stances`` is a :class:`ArrayStances`: a sequence
whose :class:`~forcealloc.Stance` objects are made only when one is read (a fallback sample,
a Solution a user opens), so ``fa.solve_cycle(batch, ...)`` never builds the ones it does not
need.

Broadcasting: per-stance values have shape (B,), per-contact ones (B, m), one value for all
is a scalar; ``normals`` (3,), (m, 3) or (B, m, 3); ``torque_map`` (m, k, 3) or
(B, m, k, 3) with ``tau_max`` broadcast to (B, m, k).  Every stance of one batch must share
its structure (which bounds and torque limits are finite, level or not) — that is what a
batch is; mixed structures raise with the fix (one batch per structure, or fa.Stance lists).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import ProblemError
from .stance import (FRAME_SWITCH_ANGLE, LEVEL_TOLERANCE, SCALE_FLOOR, Contact, Stance, Wrench,
                     real_array, unit_rows)

__all__ = ["batch_fields", "ArrayStances", "frames_of", "scale_of"]

WHAT = "StanceBatch.from_arrays"


def _at(mask: np.ndarray) -> str:
    """Where the first True of a (B, …) mask is, for an error message."""
    idx = tuple(int(i) for i in np.argwhere(mask)[0])
    names = ("stance", "contact", "row")
    return ", ".join(f"{n} {i}" for n, i in zip(names, idx))


def _array(value: Any, name: str) -> np.ndarray:
    """A new float array of real numbers (:func:`forcealloc.stance.real_array`; normals and μ
    of any size): the batch keeps its own copy, so a caller who edits an input afterwards does
    not edit the batch."""
    return real_array(value, name, what=WHAT, bounded=name not in ("normals", "mu"))


def _broadcast(value: Any, name: str, B: int, m: int) -> np.ndarray:
    """Scalar, (B,) or (B, m) → (B, m)."""
    a = _array(value, name)
    if a.ndim == 1 and a.shape == (B,) and B != m:
        a = a[:, None]
    elif a.ndim == 1 and a.shape == (B,) and B == m:
        raise ProblemError(f"{WHAT}: {name} of shape ({B},) is ambiguous when B = m = {B}; "
                           f"pass shape ({B}, 1) for one value per stance or (1, {m}) per contact")
    try:
        return np.broadcast_to(a, (B, m)).astype(float)
    except ValueError:
        raise ProblemError(f"{WHAT}: {name} must be a scalar, ({B},) per stance or ({B}, {m}) "
                           f"per contact, got shape {a.shape}") from None


def frames_of(normals: np.ndarray) -> np.ndarray:
    """(…, 3, 3) contact frames [t1 t2 n] (columns) of (…, 3) unit normals: the rule of
    :func:`forcealloc.stance.contact_frame` (t1 = body x projected on the contact plane, body
    y within 25° of x), written out on the arrays."""
    n0, n1, n2 = normals[..., 0], normals[..., 1], normals[..., 2]
    use_x = np.abs(n0) < math.cos(FRAME_SWITCH_ANGLE)
    r0, r1 = np.where(use_x, 1.0, 0.0), np.where(use_x, 0.0, 1.0)
    d = r0 * n0 + r1 * n1
    t0, t1_, t2_ = r0 - d * n0, r1 - d * n1, -d * n2
    inv = 1.0 / np.sqrt(t0 * t0 + t1_ * t1_ + t2_ * t2_)
    t0, t1_, t2_ = t0 * inv, t1_ * inv, t2_ * inv
    R = np.empty(normals.shape[:-1] + (3, 3))
    R[..., 0, 0], R[..., 1, 0], R[..., 2, 0] = t0, t1_, t2_
    R[..., 0, 1] = n1 * t2_ - n2 * t1_                     # t2 = n × t1
    R[..., 1, 1] = n2 * t0 - n0 * t2_
    R[..., 2, 1] = n0 * t1_ - n1 * t0
    R[..., 0, 2], R[..., 1, 2], R[..., 2, 2] = n0, n1, n2
    return R


def scale_of(positions: np.ndarray, load: np.ndarray, fz_min: np.ndarray) -> np.ndarray:
    """(B,) :meth:`Stance.scale <forcealloc.Stance.scale>` of stances without fixed forces:
    max(‖F‖∞, ‖M‖∞/ℓ, finite |fz_min|, SCALE_FLOOR), ℓ = max(max |pᵢ|, 1e-3); 1 where the
    first three are 0."""
    ell = np.maximum(np.sqrt(np.sum(positions ** 2, axis=2)).max(axis=1), 1e-3)
    s = np.maximum(np.abs(load[:, :3]).max(axis=1), np.abs(load[:, 3:]).max(axis=1) / ell)
    lo = np.where(np.isfinite(fz_min), np.abs(fz_min), 0.0)
    s = np.maximum(s, lo.max(axis=1))
    return np.where(s > 0.0, np.maximum(s, SCALE_FLOOR), 1.0)


def _check_finite(a: np.ndarray, name: str) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        raise ProblemError(f"{WHAT}: {name} must be finite, got {a[bad][0]} at {_at(bad)}")


def _positions_load(positions, load):
    P = _array(positions, "positions")
    if P.ndim != 3 or P.shape[2] != 3 or P.shape[0] < 1 or P.shape[1] < 1:
        raise ProblemError(f"{WHAT}: positions must have shape (B, m, 3) (B ≥ 1 stances of m ≥ 1 "
                           f"contacts), got {P.shape}")
    _check_finite(P, "positions")
    B = P.shape[0]
    W = _array(load, "load")
    if W.shape != (B, 6):
        raise ProblemError(f"{WHAT}: load must have shape ({B}, 6) (force, moment per stance; "
                           f"equilibrium is A G + W = 0), got {W.shape}")
    _check_finite(W, "load")
    return P, W


def _normals(normals, B: int, m: int) -> np.ndarray:
    if normals is None:
        N = np.zeros((B, m, 3))
        N[..., 2] = 1.0
        return N
    N = _array(normals, "normals")
    try:
        N = np.broadcast_to(N, (B, m, 3)).astype(float)
    except ValueError:
        raise ProblemError(f"{WHAT}: normals must have shape (3,), ({m}, 3) or ({B}, {m}, 3), "
                           f"got {N.shape}") from None
    _check_finite(N, "normals")
    unit, nrm = unit_rows(N)
    bad = ~(nrm >= 1e-12)
    if bad.any():
        raise ProblemError(f"{WHAT}: normals must be non-zero vectors (length ≥ 1e-12), got "
                           f"{N[bad][0].tolist()} at {_at(bad)}; use (0, 0, 1) for level ground")
    return unit


def _bounds(mu, fz_min, fz_max, B: int, m: int):
    mu = _broadcast(mu, "mu", B, m)
    bad = ~(mu > 0.0) | ~np.isfinite(mu)
    if bad.any():
        raise ProblemError(f"{WHAT}: mu must be a finite number > 0 (a friction coefficient), got "
                           f"{mu[bad][0]} at {_at(bad)}; for a frictionless contact use a small "
                           "positive mu such as 1e-6")
    lo = _broadcast(fz_min, "fz_min", B, m)
    hi = _broadcast(fz_max, "fz_max", B, m)
    for a, name in ((lo, "fz_min"), (hi, "fz_max")):
        if np.isnan(a).any():
            raise ProblemError(f"{WHAT}: {name} must be a number, got nan at {_at(np.isnan(a))}")
    if (lo == math.inf).any():
        raise ProblemError(f"{WHAT}: fz_min must be finite or -inf, got +inf at {_at(lo == math.inf)}")
    if (hi == -math.inf).any():
        raise ProblemError(f"{WHAT}: fz_max must be finite or +inf, got -inf at {_at(hi == -math.inf)}")
    bad = lo > hi
    if bad.any():
        raise ProblemError(f"{WHAT}: fz_min ({lo[bad][0]}) > fz_max ({hi[bad][0]}) at {_at(bad)}; "
                           "the normal-force bounds are empty, swap them or lower fz_min")
    lo_f, hi_f = np.isfinite(lo), np.isfinite(hi)
    for f, name in ((lo_f, "fz_min"), (hi_f, "fz_max")):
        mixed = f.any(axis=0) & ~f.all(axis=0)
        if mixed.any():
            i = int(np.flatnonzero(mixed)[0])
            raise ProblemError(f"{WHAT}: {name} of contact {i} is finite on some stances and "
                               "infinite on others; one batch has one structure — split it "
                               "(one from_arrays call per structure) or pass fa.Stance objects")
    return mu, lo, hi, lo_f[0], hi_f[0]


def _torques(torque_map, tau_max, B: int, m: int):
    """(T (B, K, 3), τ (B, K), row contacts (K,), T_all (B, m, k, 3) or None, τ_all)."""
    if torque_map is None:
        if tau_max is not None:
            raise ProblemError(f"{WHAT}: tau_max given without torque_map; pass torque_map "
                               "(m, k, 3) so the torques τᵢ = Tᵢ fᵢ can be limited")
        return np.zeros((B, 0, 3)), np.zeros((B, 0)), np.zeros(0, dtype=int), None, None
    T = _array(torque_map, "torque_map")
    if T.ndim not in (3, 4) or T.shape[-1] != 3 or T.shape[-2] < 1:
        raise ProblemError(f"{WHAT}: torque_map must have shape (m, k, 3) or (B, m, k, 3) "
                           f"(k joints × 3 force components per contact), got {T.shape}")
    k = T.shape[-2]
    try:
        T = np.broadcast_to(T, (B, m, k, 3)).astype(float)
    except ValueError:
        raise ProblemError(f"{WHAT}: torque_map must have shape ({m}, {k}, 3) or "
                           f"({B}, {m}, {k}, 3), got {T.shape}") from None
    _check_finite(T, "torque_map")
    if tau_max is None:
        return np.zeros((B, 0, 3)), np.zeros((B, 0)), np.zeros(0, dtype=int), T, None
    tm = _array(tau_max, "tau_max")
    try:
        tm = np.broadcast_to(tm, (B, m, k)).astype(float)
    except ValueError:
        raise ProblemError(f"{WHAT}: tau_max must broadcast to ({B}, {m}, {k}) (a scalar, (k,), "
                           f"(m, k) or (B, m, k)), got shape {tm.shape}") from None
    bad = np.isnan(tm) | (tm <= 0.0)
    if bad.any():
        raise ProblemError(f"{WHAT}: tau_max entries must be > 0 (use inf for no limit), got "
                           f"{tm[bad][0]} at {_at(bad)}")
    fin = np.isfinite(tm)
    if (fin.any(axis=0) & ~fin.all(axis=0)).any():
        raise ProblemError(f"{WHAT}: a torque limit is finite on some stances and infinite on "
                           "others; one batch has one structure — split it")
    keep = fin[0]                                        # (m, k)
    ci, ki = np.nonzero(keep)
    if keep.all():                   # every joint limited: the rows in order, no gather
        return T.reshape(B, m * k, 3), tm.reshape(B, m * k), ci.astype(int), T, tm
    return T[:, ci, ki], tm[:, ci, ki], ci.astype(int), T, tm


def batch_fields(positions: ArrayLike, mu: ArrayLike, load: ArrayLike, *,
                 normals: ArrayLike | None = None, fz_min: ArrayLike = 0.0,
                 fz_max: ArrayLike = math.inf, torque_map: ArrayLike | None = None,
                 tau_max: ArrayLike | None = None, time: ArrayLike | None = None) -> dict[str, Any]:
    """The keyword fields of a :class:`~forcealloc.batch.StanceBatch` of B stances of m
    contacts, validated (module docstring); its ``stances`` an :class:`ArrayStances` whose
    ``batch`` the caller sets (:meth:`StanceBatch.from_arrays
    <forcealloc.StanceBatch.from_arrays>` does).  This module never imports the batch: the
    batch imports it."""
    P, W = _positions_load(positions, load)
    B, m = P.shape[:2]
    N = _normals(normals, B, m)
    mu_, lo, hi, lo_f, hi_f = _bounds(mu, fz_min, fz_max, B, m)
    Tk, tk, trow, T_all, tm_all = _torques(torque_map, tau_max, B, m)
    times = None
    if time is not None:
        t = _array(time, "time")
        try:
            times = np.broadcast_to(t, (B,)).astype(float)
        except ValueError:
            raise ProblemError(f"{WHAT}: time must be a scalar or ({B},) one per stance, got "
                               f"shape {t.shape}") from None
        _check_finite(times, "time")
    level = bool(np.all((np.abs(N[..., 0]) <= LEVEL_TOLERANCE) & (np.abs(N[..., 1]) <= LEVEL_TOLERANCE)
                        & (N[..., 2] > 0)))
    data = {"positions": P, "normals": N, "mu": mu_, "fz_min": lo, "fz_max": hi,
            "torque_map": T_all, "tau_max": tm_all, "load": W, "time": times}
    return dict(
        index=np.arange(B), stances=ArrayStances(data, np.arange(B)),
        free_index=np.broadcast_to(np.arange(m), (B, m)).copy(), positions=P,
        frames=frames_of(N), mu=mu_, fz_min=lo, fz_max=hi, lo=lo_f, hi=hi_f,
        torque_map=Tk, tau_max=tk, torque_row=trow, load=W, sigma=scale_of(P, W, lo),
        fixed_sq=np.zeros(B), fixed_rows=np.zeros(0, dtype=int),
        fixed_contacts=np.zeros(0, dtype=int), fixed_values=np.zeros((0, 3)),
        tangential=None, level=level, uniform=True)


class ArrayStances(Sequence):
    """The stances of an array batch as a sequence of :class:`~forcealloc.Stance`, each made
    (and validated again, by its constructor) the first time it is read."""

    #: The batch these are the stances of (set by :meth:`StanceBatch.from_arrays
    #: <forcealloc.StanceBatch.from_arrays>`; None for a subset).
    batch = None

    def __init__(self, data: dict, rows: np.ndarray, cache: dict | None = None):
        self._data, self._rows = data, np.asarray(rows, dtype=int)
        self._cache = {} if cache is None else cache

    @property
    def times(self) -> np.ndarray | None:
        """(len,) sample times, or None if none were given."""
        t = self._data["time"]
        return None if t is None else t[self._rows]

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return ArrayStances(self._data, self._rows[k], self._cache)
        r = int(self._rows[k])
        if r not in self._cache:
            self._cache[r] = self._make(r)
        return self._cache[r]

    def with_mu(self, mu: float) -> "ArrayStances":
        """The same stances with friction ``mu`` everywhere (made on demand, like these)."""
        if not (math.isfinite(mu) and mu > 0.0):
            raise ProblemError(f"{WHAT}: mu must be a finite number > 0, got {mu}")
        data = dict(self._data, mu=np.full_like(self._data["mu"], mu))
        return ArrayStances(data, self._rows)

    def torque_maps(self) -> np.ndarray | None:
        """(len, m, k, 3) every contact's torque map T (limited or not), or None if none given."""
        T = self._data["torque_map"]
        return None if T is None else T[self._rows]

    def take(self, rows: ArrayLike) -> "ArrayStances":
        """The stances at ``rows`` (positions in this sequence)."""
        return ArrayStances(self._data, self._rows[np.asarray(rows, dtype=int)], self._cache)

    def _make(self, r: int) -> Stance:
        d = self._data
        T, tm = d["torque_map"], d["tau_max"]
        cs = tuple(Contact(d["positions"][r, i], float(d["mu"][r, i]), normal=d["normals"][r, i],
                           fz_min=float(d["fz_min"][r, i]), fz_max=float(d["fz_max"][r, i]),
                           torque_map=None if T is None else T[r, i],
                           tau_max=None if tm is None else tm[r, i])
                   for i in range(d["positions"].shape[1]))
        W = d["load"][r]
        t = None if d["time"] is None else float(d["time"][r])
        return Stance(contacts=cs, load=Wrench(force=W[:3], moment=W[3:]), time=t)
