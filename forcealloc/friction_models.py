r"""Friction models as types: what "a contact force inside the friction model" means, stated once.

A friction model says which forces a point contact with friction coefficient μ can transmit,
in its contact frame f = (f_t1, f_t2, f_n) (``docs/conventions.md``, "Friction"):

=======================  =================================================================
model (registry name)    the set of forces
=======================  =================================================================
``EXACT_CONE``           ‖(f_t1, f_t2)‖ ≤ μ f_n — the Coulomb cone, a second-order cone Q³
(``"cone"``)
``INSCRIBED_PYRAMID``    |f_t1|, |f_t2| ≤ (μ/√2) f_n — the square pyramid inscribed in the
(``"pyramid"``)          cone (its corners touch it), the classical LP/QP linearisation
``OUTER_PYRAMID``        |f_t1|, |f_t2| ≤ μ f_n — the circumscribed square pyramid (the MIT
(``"outer_pyramid"``)    Cheetah balance controller's); its corners leave the cone by √2
``SMOOTH_CONE``          μ f_n ≥ sqrt(‖f_t‖² + ε) — OCS2's smooth cone (ε > 0 a parameter of
(``"smooth"``)           the method, N²): inside the exact cone, not conic; stated in CasADi
``NO_FRICTION``          no friction constraint (closed forms that ignore μ)
(``"none"``)
=======================  =================================================================

Every place that needs a friction model asks the model, never its name: the one constraint
builder (:func:`forcealloc.conic.build.inequality_rows` — :meth:`FrictionModel.write_rows`),
the CVXPY statement (:meth:`~FrictionModel.cvxpy`), the CasADi statement
(:meth:`~FrictionModel.casadi`), the truthfulness check of an ``optimal`` answer and the
batch verification (:meth:`~FrictionModel.violation`), required friction and walkable μ
(:meth:`~FrictionModel.need`, :attr:`~FrictionModel.spread`), the symbolic KKT pieces of
:mod:`forcealloc.sensitivity` (:meth:`~FrictionModel.symbolic`,
:meth:`~FrictionModel.gradients`) and the dual cone a foot's multiplier must lie in
(:meth:`~FrictionModel.dual_room`).  Adding a friction model is one
:class:`FrictionModel` (a :class:`Polyhedral` one needs nothing but its faces) registered
with :func:`register_friction_model`; no other module compares friction-model names.

A polyhedral model is given by K unit directions d_k of the tangent plane and a divisor δ:
its faces are d_k · (f_t1, f_t2) ≤ (μ/δ) f_n.  The two pyramids are the directions
±t1, ±t2 (in that order: the rows' order is part of the builder's contract) with δ = √2 and
δ = 1.  Its vertices v_j (polygon {u : d_k·u ≤ 1/δ}) give the extreme rays (μ v_j, 1) of the
model, hence its dual cone {y : y_n + μ min_j v_j·y_t ≥ 0} and its ``spread`` max_j ‖v_j‖ —
the largest ‖f_t‖ / (μ f_n) inside it (1 for both the exact cone and the inscribed pyramid,
√2 for the outer pyramid).

Models are immutable values (frozen dataclasses): equal models compare equal and hash alike,
and :func:`friction_model` turns a registry name (or a model) into the model, with a typed
error listing the known names.
"""

from __future__ import annotations

import difflib
import math
import threading
from dataclasses import dataclass, field, fields
from typing import Any, Sequence, Union

import numpy as np

from .errors import ProblemError

__all__ = ["FrictionModel", "Polyhedral", "ExactCone", "SmoothCone", "NoFriction",
           "EXACT_CONE", "INSCRIBED_PYRAMID", "OUTER_PYRAMID", "SMOOTH_CONE", "NO_FRICTION",
           "friction_model", "friction_models", "register_friction_model",
           "unregister_friction_model", "UnknownFrictionModel"]

#: A float or an array of them (broadcast together).
ArrayF = Union[float, np.ndarray]

SQRT2 = math.sqrt(2.0)


class UnknownFrictionModel(ProblemError):
    """A friction-model name that is not registered (the message lists the known ones)."""


@dataclass(frozen=True, eq=False)
class FrictionModel:
    """Base of every friction model (module docstring).

    Attributes
    ----------
    name:
        Registry name (``"cone"``, ``"pyramid"``, …), what tables and messages print.
    label:
        Human-readable name.
    note:
        What a comparison table should say about a method checked against this model (empty
        when nothing needs saying).
    """

    name: str
    label: str = ""
    note: str = ""

    # ------------------------------------------------------------------ facts
    #: Whether the model constrains the tangential force at all.
    constrains: bool = field(default=True, init=False, repr=False)
    #: Rows of the builder per contact: linear rows, and second-order-cone blocks of three.
    linear_rows: int = field(default=0, init=False, repr=False)
    cone_blocks: int = field(default=0, init=False, repr=False)

    @property
    def spread(self) -> float:
        """max ‖f_t‖ / (μ f_n) over the forces inside the model (its enclosing cone, in units
        of μ): a force inside it is inside the exact cone of ``spread`` × μ."""
        return 1.0

    @property
    def conic(self) -> bool:
        """True when the constraint builder can state the model (linear rows or Q³ blocks):
        then feasibility certificates, required friction and the fast path can use it."""
        return self.constrains and (self.linear_rows + self.cone_blocks) > 0

    def __str__(self) -> str:
        return self.name

    def _key(self) -> tuple:
        return (type(self),) + tuple(getattr(self, f.name) for f in fields(self))

    def __eq__(self, other) -> bool:
        """Equal to a model of the same type and parameters, and to its own registry name (so
        ``spec.friction == "cone"`` reads as it did when models were strings)."""
        if isinstance(other, str):
            return other == self.name
        if isinstance(other, FrictionModel):
            return self._key() == other._key()
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.name)

    # ------------------------------------------------------------------ numbers
    def violation(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """Largest violation [N] of the model by local forces (arrays broadcast): ≤ 0 inside."""
        raise NotImplementedError

    def need(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """The friction scale λ each force needs: the smallest λ with the force inside the
        model at friction λ μ (``inf`` where f_n ≤ 0 and the force is not zero; the caller
        decides which forces count as unloaded)."""
        raise NotImplementedError

    def normal_coefficient(self, mu: ArrayF) -> ArrayF:
        """The coefficient κ(μ) of f_n in the model's rows ``kt · (tangential part) ≤ κ f_n``
        (μ/δ for a polyhedral model, μ for the cone)."""
        return mu

    def dual_room(self, y1: ArrayF, y2: ArrayF, yn: ArrayF, mu: ArrayF) -> np.ndarray:
        """How far y = (y1, y2, yn) (contact frame) lies inside the model's dual cone at
        friction μ (> 0: strictly inside) — the test that an unloaded foot stays unloaded."""
        raise NotImplementedError

    # ------------------------------------------------------------------ emitters
    def write_rows(self, V_lin: np.ndarray, V_soc: np.ndarray, kn: np.ndarray, kt: np.ndarray,
                   t1: np.ndarray, t2: np.ndarray, nrm: np.ndarray) -> None:
        """Write the model's builder rows (:mod:`forcealloc.conic.build`): ``V_lin`` (B,
        linear_rows·m, 3) face-major blocks of m rows ``V · g ≤ 0``; ``V_soc`` (B, m, 3, 3)
        the Q³ blocks ``−V g ∈ Q³``; ``kn``/``kt`` (B, m) the normal and tangential
        coefficients, ``t1``/``t2``/``nrm`` (B, m, 3) the contact axes."""
        raise ProblemError(f"friction model {self.name!r} has no conic rows for the constraint "
                           "builder (it is stated in CasADi only)")

    def cvxpy(self, ft1: Any, ft2: Any, mfn: Any, margin: Any = None) -> list:
        """CVXPY constraints of the model on expressions of every contact's (scaled) tangential
        components and κ f_n; ``margin``: a variable s subtracted from every face (the
        friction-margin LP, polyhedral models only)."""
        raise ProblemError(f"friction model {self.name!r} has no CVXPY statement")

    def casadi(self, t1: Any, t2: Any, fn: Any, mu: Any,
               eps: Any) -> list[tuple[Any, float, float]]:
        """[(expression, lower, upper)]: the model's rows for one contact in CasADi symbols
        (``eps``: the smooth cone's ε in the statement's units)."""
        raise ProblemError(f"friction model {self.name!r} has no CasADi statement")

    #: Whether the CasADi rows need n·x ≥ 0 stated on the normal row (the squared cone).
    casadi_nonneg_normal: bool = field(default=False, init=False, repr=False)
    #: (lower, upper) bounds of every one of the model's CasADi rows.
    casadi_bounds: tuple[float, float] = field(default=(0.0, math.inf), init=False, repr=False)

    @property
    def casadi_rows(self) -> int:
        """Rows of :meth:`casadi` per contact."""
        return self.linear_rows + self.cone_blocks

    @property
    def curved(self) -> bool:
        """True when the model's rows are not linear (a cone row: no gradient at its apex)."""
        return self.constrains and self.linear_rows == 0

    def symbolic(self, ft1: Any, ft2: Any, fn: Any, mu: Any) -> list[tuple[Any, str]]:
        """[(g, shape)]: the model's rows g ≤ 0 for one contact as CasADi expressions, shape
        ``"linear"`` or ``"cone"`` (for :mod:`forcealloc.sensitivity`)."""
        raise ProblemError(f"friction model {self.name!r} has no symbolic statement")

    def gradients(self, t1: np.ndarray, t2: np.ndarray, nn: np.ndarray, f1: np.ndarray,
                  f2: np.ndarray, fn: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, ...]:
        """Batched KKT pieces of the model's rows at forces with local components f1, f2, fn
        (arrays (…)) and axes t1, t2, nn (…, 3): (grad (…, r, 3), value (…, r), ∂value/∂μ
        (…, r), ∂grad/∂μ (…, r, 3), Hessian of each row (…, r, 3, 3) — zero for linear
        rows); ``mu`` (…)."""
        raise ProblemError(f"friction model {self.name!r} has no batched KKT pieces")


@dataclass(frozen=True, eq=False)
class Polyhedral(FrictionModel):
    """Faces d_k · (f_t1, f_t2) ≤ (μ/δ) f_n for unit directions ``directions`` d_k (K, 2) of
    the tangent plane and the divisor ``divisor`` δ (module docstring).  The directions must
    positively span the plane (the model is then a pointed cone).

    Examples
    --------
    The regular octagon inscribed in the cone (its vertices on it, faces at cos(π/8) μ):

    >>> import math
    >>> import forcealloc as fa
    >>> octagon = fa.Polyhedral("octagon", "inscribed octagon",
    ...                         directions=[(math.cos(k * math.pi / 4), math.sin(k * math.pi / 4))
    ...                                     for k in range(8)],
    ...                         divisor=1 / math.cos(math.pi / 8))
    >>> round(octagon.spread, 12), len(octagon.vertices)      # inside the cone of the same μ
    (1.0, 8)
    >>> round(float(octagon.need(1.0, 0.0, 1.0, mu=1.0)), 6)   # f_t along a face normal
    1.082392
    """

    directions: tuple[tuple[float, float], ...] = ()
    divisor: float = 1.0

    def __post_init__(self):
        d = np.asarray(self.directions, dtype=float)
        if d.ndim != 2 or d.shape[1] != 2 or d.shape[0] < 3 or not np.all(np.isfinite(d)):
            raise ProblemError(f"friction model {self.name!r}: directions must be (K >= 3, 2) "
                               "finite tangent-plane vectors")
        if not np.allclose(np.hypot(d[:, 0], d[:, 1]), 1.0, rtol=0, atol=1e-12):
            raise ProblemError(f"friction model {self.name!r}: directions must be unit vectors")
        if not (math.isfinite(self.divisor) and self.divisor > 0):
            raise ProblemError(f"friction model {self.name!r}: divisor must be a positive number")
        # the polygon {u : d_k·u ≤ 1/δ} must be bounded: every half-plane's normal direction
        # within 180° of the next one (sorted by angle)
        ang = np.sort(np.arctan2(d[:, 1], d[:, 0]))
        gaps = np.diff(np.concatenate([ang, ang[:1] + 2 * math.pi]))
        if np.max(gaps) >= math.pi - 1e-12:
            raise ProblemError(f"friction model {self.name!r}: the directions must positively "
                               "span the tangent plane (no gap of 180 degrees or more)")
        object.__setattr__(self, "directions", tuple((float(a), float(b)) for a, b in d))
        object.__setattr__(self, "divisor", float(self.divisor))
        object.__setattr__(self, "linear_rows", int(d.shape[0]))
        object.__setattr__(self, "casadi_bounds", (-math.inf, 0.0))
        object.__setattr__(self, "_d", d)
        object.__setattr__(self, "_vertices", self._polygon(d, 1.0 / self.divisor))

    @staticmethod
    def _polygon(d: np.ndarray, r: float) -> np.ndarray:
        """Vertices of {u : d_k·u ≤ r}: intersections of angularly consecutive face lines."""
        order = np.argsort(np.arctan2(d[:, 1], d[:, 0]))
        ds = d[order]
        verts = []
        for a, b in zip(ds, np.roll(ds, -1, axis=0)):
            M = np.array([a, b])
            if abs(np.linalg.det(M)) < 1e-14:
                continue
            v = np.linalg.solve(M, [r, r])
            if np.all(d @ v <= r * (1 + 1e-9)):          # a face that no other face cuts off
                verts.append(v)
        return np.array(verts)

    @property
    def vertices(self) -> np.ndarray:
        """(J, 2) vertices of the model's section at μ f_n = 1 (read-only copy)."""
        return self._vertices.copy()

    @property
    def spread(self) -> float:
        """max_j ‖v_j‖: the outer pyramid's corners leave the cone by √2, the inscribed
        pyramid's touch it."""
        return float(np.max(np.hypot(self._vertices[:, 0], self._vertices[:, 1])))

    def normal_coefficient(self, mu: ArrayF) -> ArrayF:
        """μ/δ."""
        return mu / self.divisor

    def _faces(self, ft1, ft2):
        """max_k d_k · f_t, written so that the pyramids' ±axis faces cost one abs each."""
        d = self._d
        if self._axis_aligned():
            return np.maximum(np.abs(ft1), np.abs(ft2))
        return np.max([dk[0] * ft1 + dk[1] * ft2 for dk in d], axis=0)

    def _axis_aligned(self) -> bool:
        return self.directions == _AXES

    def violation(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """max_k d_k·f_t − (μ/δ) f_n."""
        return self._faces(ft1, ft2) - self.normal_coefficient(mu) * fn

    def need(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """max_k d_k·f_t / ((μ/δ) f_n)."""
        ft, coef = self._faces(ft1, ft2), self.normal_coefficient(mu)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(fn > 0, ft / (coef * np.where(fn > 0, fn, 1.0)), np.inf)

    def dual_room(self, y1: ArrayF, y2: ArrayF, yn: ArrayF, mu: ArrayF) -> np.ndarray:
        """y_n + μ min_j v_j·y_t (the extreme rays are (μ v_j, 1))."""
        v = self._vertices
        if self._axis_aligned():                 # the square: min_j v_j·y = −(|y1|+|y2|)/δ
            return yn - (mu / self.divisor) * (np.abs(y1) + np.abs(y2))
        return yn + mu * np.min([vj[0] * y1 + vj[1] * y2 for vj in v], axis=0)

    def write_rows(self, V_lin: np.ndarray, V_soc: np.ndarray, kn: np.ndarray, kt: np.ndarray,
                   t1: np.ndarray, t2: np.ndarray, nrm: np.ndarray) -> None:
        """Face k, contact i: kt (d_k1 t1 + d_k2 t2) − kn n, face-major (all contacts' face 1,
        then face 2, …)."""
        m = kn.shape[1]
        kmu = kn[..., None] * nrm
        ct1, ct2 = kt[..., None] * t1, kt[..., None] * t2
        for k, (a, b) in enumerate(self.directions):
            blk = V_lin[:, k * m:(k + 1) * m]
            if b == 0.0:
                np.multiply(ct1, a, out=blk)
            elif a == 0.0:
                np.multiply(ct2, b, out=blk)
            else:
                np.multiply(ct1, a, out=blk)
                blk += b * ct2
            blk -= kmu

    def cvxpy(self, ft1: Any, ft2: Any, mfn: Any, margin: Any = None) -> list:
        """d_k1 ft1 + d_k2 ft2 ≤ κ f_n (− s)."""
        rhs = mfn if margin is None else mfn - margin
        return [_lin(a, b, ft1, ft2) <= rhs for a, b in self.directions]

    def casadi(self, t1: Any, t2: Any, fn: Any, mu: Any,
               eps: Any) -> list[tuple[Any, float, float]]:
        """(d_k·t − (μ/δ) fn) / (1 + μ/δ) ≤ 0 (divided as the builder's rows are: O(1)
        coefficients for any μ)."""
        c = mu if self.divisor == 1.0 else mu / self.divisor
        return [((_lin(a, b, t1, t2) - c * fn) / (1 + c), -math.inf, 0.0)
                for a, b in self.directions]

    def symbolic(self, ft1: Any, ft2: Any, fn: Any, mu: Any) -> list[tuple[Any, str]]:
        """d_k·f_t − (μ/δ) f_n ≤ 0, linear."""
        cf = mu if self.divisor == 1.0 else mu / self.divisor
        return [(_lin(a, b, ft1, ft2) - cf * fn, "linear") for a, b in self.directions]

    def gradients(self, t1: np.ndarray, t2: np.ndarray, nn: np.ndarray, f1: np.ndarray,
                  f2: np.ndarray, fn: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, ...]:
        """Linear faces: ∇ = d_k1 t1 + d_k2 t2 − (μ/δ) n, ∂/∂μ = −f_n/δ, no curvature."""
        K = self.linear_rows
        shp = fn.shape
        grad = np.zeros(shp + (K, 3))
        val = np.zeros(shp + (K,))
        dmu = np.zeros(shp + (K,))
        mix = np.zeros(shp + (K, 3))
        cf = 1.0 / self.divisor
        for k, (a, b) in enumerate(self.directions):
            grad[..., k, :] = a * t1 + b * t2 - cf * mu[..., None] * nn
            val[..., k] = a * f1 + b * f2 - cf * mu * fn
            dmu[..., k] = -cf * fn
            mix[..., k, :] = -cf * nn
        return grad, val, dmu, mix, np.zeros(shp + (K, 3, 3))


def _lin(a: float, b: float, x, y):
    """a x + b y without multiplying by ±1 or adding a zero term (the pyramids' rows stay the
    expressions ±x, ±y)."""
    def term(c, v):
        if c == 1.0:
            return v
        if c == -1.0:
            return -v
        return c * v
    if b == 0.0:
        return term(a, x)
    if a == 0.0:
        return term(b, y)
    return term(a, x) + term(b, y)


@dataclass(frozen=True, eq=False)
class ExactCone(FrictionModel):
    """‖(f_t1, f_t2)‖ ≤ μ f_n: one Q³ block per contact."""

    def __post_init__(self):
        object.__setattr__(self, "cone_blocks", 1)
        object.__setattr__(self, "casadi_nonneg_normal", True)

    def violation(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """‖f_t‖ − μ f_n."""
        return np.hypot(ft1, ft2) - mu * fn

    def need(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """‖f_t‖ / (μ f_n)."""
        ft = np.hypot(ft1, ft2)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(fn > 0, ft / (mu * np.where(fn > 0, fn, 1.0)), np.inf)

    def dual_room(self, y1: ArrayF, y2: ArrayF, yn: ArrayF, mu: ArrayF) -> np.ndarray:
        """y_n − μ ‖y_t‖ (the cone of half-angle atan μ has the dual of half-angle atan 1/μ,
        in this scaling: y ∈ K* ⇔ y_n ≥ μ ‖y_t‖)."""
        return yn - mu * np.hypot(y1, y2)

    def write_rows(self, V_lin: np.ndarray, V_soc: np.ndarray, kn: np.ndarray, kt: np.ndarray,
                   t1: np.ndarray, t2: np.ndarray, nrm: np.ndarray) -> None:
        """−V g = (kn n·g, kt t1·g, kt t2·g) ∈ Q³."""
        np.multiply(-kn[..., None], nrm, out=V_soc[:, :, 0])
        np.multiply(-kt[..., None], t1, out=V_soc[:, :, 1])
        np.multiply(-kt[..., None], t2, out=V_soc[:, :, 2])

    def cvxpy(self, ft1: Any, ft2: Any, mfn: Any, margin: Any = None) -> list:
        """SOC(κ f_n, (ft1, ft2)); no margin form."""
        from forcealloc._lazy import import_cvxpy

        cp = import_cvxpy()

        if margin is not None:
            raise ProblemError("the friction-margin objective is defined for polyhedral friction "
                               "models (linear faces), not the exact cone")
        return [cp.SOC(mfn, cp.vstack([ft1, ft2]), axis=0)]

    def casadi(self, t1: Any, t2: Any, fn: Any, mu: Any,
               eps: Any) -> list[tuple[Any, float, float]]:
        """((μ fn)² − ‖t‖²) / (1 + μ)² ≥ 0, with n·x ≥ 0 on the normal row
        (:attr:`casadi_nonneg_normal`); divided so that its coefficients stay O(1) for any μ."""
        a, c = mu / (1 + mu), 1 / (1 + mu)
        return [((a * fn) ** 2 - (c * t1) ** 2 - (c * t2) ** 2, 0.0, math.inf)]

    def symbolic(self, ft1: Any, ft2: Any, fn: Any, mu: Any) -> list[tuple[Any, str]]:
        """‖f_t‖ − μ f_n ≤ 0 (a cone row: not differentiable at the apex)."""
        import casadi as ca

        return [(ca.sqrt(ft1 ** 2 + ft2 ** 2) - mu * fn, "cone")]

    def gradients(self, t1: np.ndarray, t2: np.ndarray, nn: np.ndarray, f1: np.ndarray,
                  f2: np.ndarray, fn: np.ndarray, mu: np.ndarray) -> tuple[np.ndarray, ...]:
        """∇ = u1 t1 + u2 t2 − μ n (u = f_t/‖f_t‖), ∂/∂μ = −f_n, Hessian Tᵀ(I − uuᵀ)T/‖Tf‖ =
        v vᵀ/‖f_t‖ with v = −u2 t1 + u1 t2."""
        shp = fn.shape
        nt = np.hypot(f1, f2)
        safe = np.where(nt > 0, nt, 1.0)
        u1, u2 = f1 / safe, f2 / safe
        grad = (u1[..., None] * t1 + u2[..., None] * t2 - mu[..., None] * nn)[..., None, :]
        val = (nt - mu * fn)[..., None]
        dmu = (-fn)[..., None]
        mix = (-nn)[..., None, :]
        v = -u2[..., None] * t1 + u1[..., None] * t2
        hess = np.einsum("...a,...b->...ab", v, v) / safe[..., None, None]
        return grad, val, dmu, mix, hess.reshape(shp + (1, 3, 3))


@dataclass(frozen=True, eq=False)
class SmoothCone(FrictionModel):
    """μ f_n ≥ sqrt(‖f_t‖² + ε): OCS2's smooth cone (``epsilon`` ε in N² for the numeric
    checks; the CasADi statement takes ε as a parameter of the method).  Not conic: the
    constraint builder cannot state it; certificates use the exact cone, which contains it."""

    epsilon: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.epsilon) and self.epsilon >= 0):
            raise ProblemError("SmoothCone: epsilon must be a finite number >= 0 (N^2)")

    @property
    def conic(self) -> bool:
        """False: not a conic constraint (stated in CasADi only)."""
        return False

    @property
    def casadi_rows(self) -> int:
        """One row per contact."""
        return 1

    def violation(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """sqrt(‖f_t‖² + ε) − μ f_n."""
        return np.sqrt(ft1 ** 2 + ft2 ** 2 + self.epsilon) - mu * fn

    def need(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """sqrt(‖f_t‖² + ε) / (μ f_n)."""
        ft = np.sqrt(ft1 ** 2 + ft2 ** 2 + self.epsilon)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(fn > 0, ft / (mu * np.where(fn > 0, fn, 1.0)), np.inf)

    def dual_room(self, y1: ArrayF, y2: ArrayF, yn: ArrayF, mu: ArrayF) -> np.ndarray:
        """As the exact cone's (the smooth cone is not a cone; at the apex it has none)."""
        return yn - mu * np.hypot(y1, y2)

    def casadi(self, t1: Any, t2: Any, fn: Any, mu: Any,
               eps: Any) -> list[tuple[Any, float, float]]:
        """μ fn − sqrt(‖t‖² + ε) ≥ 0 (not divided by 1 + μ as the cone's rows are: the method's
        check is the exact cone, so the solver's own row tolerance must stay in newtons here)."""
        import casadi as ca

        return [(mu * fn - ca.sqrt(t1 ** 2 + t2 ** 2 + eps), 0.0, math.inf)]


@dataclass(frozen=True, eq=False)
class NoFriction(FrictionModel):
    """No friction constraint: every force passes (methods that ignore μ)."""

    def __post_init__(self):
        object.__setattr__(self, "constrains", False)

    @property
    def spread(self) -> float:
        """inf: no bound on the tangential force."""
        return math.inf

    def violation(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """−inf everywhere (nothing to violate)."""
        return np.full(np.broadcast(ft1, ft2, fn, mu).shape, -np.inf)

    def need(self, ft1: ArrayF, ft2: ArrayF, fn: ArrayF, mu: ArrayF) -> np.ndarray:
        """0: no friction is asked for."""
        return np.zeros(np.broadcast(ft1, ft2, fn, mu).shape)

    def dual_room(self, y1: ArrayF, y2: ArrayF, yn: ArrayF, mu: ArrayF) -> np.ndarray:
        """inf."""
        return np.full(np.broadcast(y1, y2, yn).shape, np.inf)

    def write_rows(self, V_lin: np.ndarray, V_soc: np.ndarray, kn: np.ndarray, kt: np.ndarray,
                   t1: np.ndarray, t2: np.ndarray, nrm: np.ndarray) -> None:
        """No rows."""

    def cvxpy(self, ft1: Any, ft2: Any, mfn: Any, margin: Any = None) -> list:
        """No constraints."""
        return []

    def casadi(self, t1: Any, t2: Any, fn: Any, mu: Any,
               eps: Any) -> list[tuple[Any, float, float]]:
        """No rows."""
        return []

    def symbolic(self, ft1: Any, ft2: Any, fn: Any, mu: Any) -> list[tuple[Any, str]]:
        """No rows."""
        return []


_AXES = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))

EXACT_CONE = ExactCone("cone", "exact friction cone")
INSCRIBED_PYRAMID = Polyhedral(
    "pyramid", "inscribed pyramid", directions=_AXES, divisor=SQRT2,
    note="inscribed pyramid: mu/sqrt(2) per tangential axis, so up to sqrt(2) x the friction of "
         "the exact cone")
OUTER_PYRAMID = Polyhedral(
    "outer_pyramid", "outer pyramid", directions=_AXES, divisor=1.0,
    note="outer pyramid: mu per tangential axis, its corners need up to sqrt(2) mu on the exact "
         "cone (counted in violations)")
SMOOTH_CONE = SmoothCone("smooth", "smooth cone (OCS2)")
NO_FRICTION = NoFriction("none", "no friction constraint")

_MODELS: dict[str, FrictionModel] = {}
_LOCK = threading.Lock()


def register_friction_model(model: FrictionModel) -> FrictionModel:
    """Make ``model`` known under ``model.name`` (replacing one of the same name)."""
    if not isinstance(model, FrictionModel):
        raise ProblemError(f"register_friction_model() takes a FrictionModel, got "
                           f"{type(model).__name__}")
    with _LOCK:
        _MODELS[model.name] = model
    return model


def unregister_friction_model(name: str) -> None:
    """Forget the friction model registered as ``name`` (the built-in ones cannot be removed)."""
    if name in _BUILTIN:
        raise ProblemError(f"the built-in friction model {name!r} cannot be unregistered")
    with _LOCK:
        if _MODELS.pop(name, None) is None:
            raise UnknownFrictionModel(_unknown(name))


def friction_models() -> dict[str, FrictionModel]:
    """{name: model} of every registered friction model."""
    with _LOCK:
        return dict(_MODELS)


def _unknown(name: Any) -> str:
    close = difflib.get_close_matches(str(name), list(_MODELS), n=1) if isinstance(name, str) else []
    hint = f" Did you mean {close[0]!r}?" if close else ""
    return (f"unknown friction model {name!r}.{hint} Known: {', '.join(_MODELS)} "
            "(or pass a forcealloc.FrictionModel)")


def friction_model(model: "FrictionModel | str | None") -> FrictionModel:
    """The :class:`FrictionModel` for a registry name, a model (returned as is) or None (no
    friction).  ``"exact"`` is accepted for the exact cone (:func:`forcealloc.required_friction`'s
    ``cone="exact"``).

    Examples
    --------
    >>> import forcealloc as fa
    >>> fa.friction_model("pyramid") is fa.INSCRIBED_PYRAMID
    True
    >>> round(fa.OUTER_PYRAMID.spread, 6)        # its corners need √2 μ on the exact cone
    1.414214
    >>> fa.friction_model("piramid")
    Traceback (most recent call last):
    ...
    forcealloc.friction_models.UnknownFrictionModel: unknown friction model 'piramid'. Did you mean 'pyramid'? ...
    """
    if isinstance(model, FrictionModel):
        return model
    if model is None:
        return NO_FRICTION
    if isinstance(model, str):
        key = "cone" if model == "exact" else model
        with _LOCK:
            found = _MODELS.get(key)
        if found is not None:
            return found
    raise UnknownFrictionModel(_unknown(model))


for _m in (EXACT_CONE, INSCRIBED_PYRAMID, OUTER_PYRAMID, SMOOTH_CONE, NO_FRICTION):
    register_friction_model(_m)
_BUILTIN = frozenset(_MODELS)


def as_models(names: Sequence[Any]) -> tuple[FrictionModel, ...]:
    """Each of ``names`` as a model (:func:`friction_model`)."""
    return tuple(friction_model(n) for n in names)
