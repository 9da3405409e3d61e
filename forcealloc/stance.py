"""The shared stance description: contacts, load wrench, previous and fixed forces.

Conventions (docs/conventions.md)
---------------------------------
* SI units; body frame x forward, y left, z up, origin at the body's centre of mass.
* ``Contact.position`` p_i is the contact point in the body frame; ``Contact.normal`` n_i
  fixes the contact frame R_i = [t1 t2 n] (columns): t1 is the body x axis projected on the
  contact plane and normalised (the body y axis instead when n is within 25° of x), and
  t2 = n × t1.  On level ground t1 = x, t2 = y, n = z.
* A force f_i is the ground reaction *on the foot*, in the body frame.
* The load W = (F, M) is everything acting on the body besides the feet; equilibrium is
  Chen's eq. (1), ``A G + W = 0``, with G = [f_1; ...; f_n] and

      A = [ I_3  ...  I_3 ]        B_i = [p_i]_x  (so B_i f_i = p_i × f_i).
          [ B_1  ...  B_n ]

* Friction cone ‖(f_t1, f_t2)‖ ≤ μ_i f_n; inscribed pyramid |f_t1|, |f_t2| ≤ (μ_i/√2) f_n.
* Normal bounds fz_min_i ≤ f_n ≤ fz_max_i; torque limits |T_i f_i| ≤ tau_max_i elementwise.

Every object here is a frozen dataclass whose arrays are read-only copies, validated on
construction: bad input raises :class:`~forcealloc.errors.ProblemError` saying what to fix.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .errors import ProblemError

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from matplotlib.figure import Figure

__all__ = ["Contact", "Wrench", "Stance", "contact_frame", "skew", "grasp_matrix"]

#: A normal within this angle of the body x axis takes t1 from the body y axis instead.
FRAME_SWITCH_ANGLE = math.radians(25.0)
_COS_SWITCH = math.cos(FRAME_SWITCH_ANGLE)
#: Normals closer to +z than this (in radians) count as level ground.
LEVEL_TOLERANCE = 1e-9


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


def read_only(a: np.ndarray, copy: bool = False) -> np.ndarray:
    """``a`` as an array that rejects writes: itself when it already does, else a read-only
    view (``copy=False``: the caller's array keeps its own flag) or a read-only copy."""
    if not a.flags.writeable:
        return a
    out = a.copy() if copy else a.view()
    out.setflags(write=False)
    return out


def freeze_arrays(obj: Any, copy: bool = False) -> None:
    """Make the arrays of a (frozen) dataclass instance read-only from birth: its array fields
    and the arrays inside its dict, list and tuple fields at any depth (``extras``,
    ``derivatives``, a blend's (leg, force) pairs, …) — :func:`read_only`; the containers
    themselves stay what they are (a tuple holding an array is rebuilt)."""
    def ro(x):
        if isinstance(x, np.ndarray):
            return read_only(x, copy)
        if isinstance(x, dict):
            for k, y in list(x.items()):
                x[k] = ro(y)
        elif isinstance(x, list):
            x[:] = [ro(y) for y in x]
        elif isinstance(x, tuple) and any(isinstance(y, (np.ndarray, dict, list, tuple)) for y in x):
            return type(x)(*map(ro, x)) if hasattr(x, "_fields") else tuple(map(ro, x))
        return x

    for f in dataclasses.fields(obj):
        v = obj.__dict__.get(f.name)
        if isinstance(v, (np.ndarray, dict, list, tuple)):
            new = ro(v)
            if new is not v:
                object.__setattr__(obj, f.name, new)


class _Frozen:
    """Pickle support of the frozen dataclasses: arrays come back read-only (numpy does not
    keep the flag across pickling), those in dict fields too."""

    def __setstate__(self, state):
        self.__dict__.update(state)
        freeze_arrays(self)


def why_not_real(value: Any) -> str:
    """Why ``value`` (a scalar) is not a real number, or "" when it is one."""
    if isinstance(value, (bool, np.bool_)):
        return f"a boolean ({value!r} would count as {int(value)}; pass the number if that is meant)"
    if isinstance(value, (complex, np.complexfloating)):
        return f"a complex number ({value!r}: its imaginary part would be dropped)"
    if isinstance(value, (str, bytes)):
        return f"text ({value!r}: pass the number itself, not a string)"
    if isinstance(value, numbers.Real):
        return ""
    return f"a {type(value).__name__} ({value!r:.60})"


#: The largest magnitude a finite input number may have: the square root of the largest
#: float (1.8e308) is 1.3e154, so the product of any two inputs — a moment p × f, a torque
#: row T f, a quadratic form — stays finite below this (infinite bounds are not numbers to
#: multiply and are allowed where an argument takes them).
MAX_MAGNITUDE = 1e150
#: The smallest force scale σ a stance is given (a subnormal load would make bounds / σ
#: overflow to inf, which some CVXPY versions refuse as a parameter value): any input within
#: ±MAX_MAGNITUDE divided by σ stays finite.
SCALE_FLOOR = 1.0 / MAX_MAGNITUDE


def _bounded(a: np.ndarray, name: str, what: str) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        big = np.isfinite(a) & (np.abs(a) > MAX_MAGNITUDE)
    if big.any():
        raise ProblemError(f"{what}: {name} has {a[big].ravel()[0]:.3g}, beyond the ±{MAX_MAGNITUDE:.0e} "
                           "an input may have (products of two such numbers overflow); rescale "
                           "the units (metres, newtons)")
    return a


def real_array(value: Any, name: str, *, what: str, bounded: bool = True) -> np.ndarray:
    """``value`` as a new float array, refusing what is not real numbers with a
    :class:`ProblemError` naming the argument: booleans (True would count as 1), complex
    numbers (the imaginary part would be dropped with a warning), text ("0.5" would be parsed)
    and other objects; and, when ``bounded``, finite numbers beyond :data:`MAX_MAGNITUDE`.
    Shape and finiteness are the caller's to check."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:     # a ragged nesting
        raise ProblemError(f"{what}: {name} must be an array of numbers, got {value!r:.80}") from exc
    kind = raw.dtype.kind
    if kind == "O":                            # a list of Python objects: each one a real?
        why = next((w for w in map(why_not_real, raw.ravel()) if w), "")
    else:
        why = "" if kind in "iuf" else {
            "b": "booleans", "c": "complex numbers (the imaginary part would be dropped)",
            "U": "text", "S": "bytes", "M": "dates", "m": "time spans", "V": "records"}.get(
                kind, f"an array of dtype {raw.dtype}")
    if why:
        raise ProblemError(f"{what}: {name} must be real numbers, got {why}: {value!r:.80}")
    try:
        a = np.array(raw, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ProblemError(f"{what}: {name} must be an array of numbers, got {value!r:.80}") from exc
    return _bounded(a, name, what) if bounded else a


def unit_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(…, 3) vectors → (unit vectors, lengths), computed without overflow or underflow: each
    row is divided by its largest component first (‖v‖ of a finite v above ≈ 1.3e154 squares
    to inf, and v / inf would be the zero vector — a constraint silently gone)."""
    big = np.max(np.abs(a), axis=-1, keepdims=True)
    scaled = a / np.where(big > 0, big, 1.0)             # a zero row stays zero
    r = np.sqrt(np.sum(scaled * scaled, axis=-1, keepdims=True))
    return scaled / np.where(r > 0, r, 1.0), (big * r)[..., 0]


def _vector(value: Any, name: str, size: int, *, what: str, bounded: bool = True) -> np.ndarray:
    a = real_array(value, name, what=what, bounded=bounded)
    if a.shape != (size,):
        raise ProblemError(
            f"{what}: {name} must have shape ({size},), got shape {a.shape}; "
            f"pass {size} numbers, e.g. {name}=({', '.join(['0.0'] * size)})"
        )
    if not np.all(np.isfinite(a)):
        raise ProblemError(f"{what}: {name} must be finite, got {a.tolist()} (NaN or inf)")
    return _readonly(a)


def _scalar(value: Any, name: str, *, what: str, allow_inf: bool = False,
            bounded: bool = True) -> float:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    why = why_not_real(value)
    if why:
        raise ProblemError(f"{what}: {name} must be a number, got {why}")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ProblemError(f"{what}: {name} must be a number, got {value!r}") from exc
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise ProblemError(f"{what}: {name} must be a finite number, got {x}")
    if bounded and math.isfinite(x) and abs(x) > MAX_MAGNITUDE:
        _bounded(np.array([x]), name, what)
    return x


def _mu(value: Any, what: str) -> float:
    mu = _scalar(value, "mu", what=what, bounded=False)    # any finite μ: the models scale by it
    if mu <= 0.0:
        raise ProblemError(
            f"{what}: mu must be > 0 (a friction coefficient), got {mu}; "
            "for a frictionless contact use a small positive mu such as 1e-6"
        )
    return mu


def skew(p: Sequence[float]) -> np.ndarray:
    """The cross-product matrix [p]_x, so that ``skew(p) @ f == np.cross(p, f)`` (Chen's B_i)."""
    x, y, z = p
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def contact_frame(normal: Sequence[float]) -> np.ndarray:
    """Contact frame R = [t1 t2 n] (columns) for a unit normal n (docs/conventions.md).

    t1 is the body x axis projected onto the contact plane and normalised; when n is within
    25° of the x axis that projection is ill-conditioned and the body y axis is used instead.
    t2 = n × t1 completes a right-handed frame.
    """
    # scalar arithmetic: numpy's per-call cost on 3-vectors is ~20× the arithmetic here
    n0, n1, n2 = (float(v) for v in normal)
    r = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    n0, n1, n2 = n0 / r, n1 / r, n2 / r
    if abs(n0) < _COS_SWITCH:
        d = n0
        a0, a1, a2 = 1.0 - d * n0, -d * n1, -d * n2
    else:
        d = n1
        a0, a1, a2 = -d * n0, 1.0 - d * n1, -d * n2
    r = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a0, a1, a2 = a0 / r, a1 / r, a2 / r
    return np.array([[a0, n1 * a2 - n2 * a1, n0],
                     [a1, n2 * a0 - n0 * a2, n1],
                     [a2, n0 * a1 - n1 * a0, n2]])


@dataclass(frozen=True, eq=False)
class Contact(_Frozen):
    """One foot contact.

    Parameters
    ----------
    position:
        Contact point p_i in the body frame [m].
    mu:
        Coulomb friction coefficient μ_i > 0.
    normal:
        Outward ground normal (any non-zero length; stored normalised).  Default +z.
    fz_min, fz_max:
        Bounds on the normal force f_n [N]; defaults 0 and +inf.  ``fz_min`` may be -inf
        (adhesive foot, no lower bound) and ``fz_max`` +inf (no upper bound).
    torque_map:
        Optional (k, 3) matrix T_i mapping the contact force (body frame) to the leg's k joint
        torques, τ_i = T_i f_i (for Chen's legs T_i = J_iᵀ R_i, eq. 31).
    tau_max:
        Joint torque limits ``|τ_i| ≤ tau_max`` (scalar or (k,), entries > 0, inf = no limit);
        needs ``torque_map``.  ``None`` with a torque map means torques are reported only.
    name:
        Free-form label ("LF", "leg 3", a URDF frame name, ...).
    """

    position: np.ndarray
    mu: float
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    fz_min: float = 0.0
    fz_max: float = math.inf
    torque_map: np.ndarray | None = None
    tau_max: np.ndarray | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        what = f"Contact {self.name!r}" if self.name else "Contact"
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        set_("position", _vector(self.position, "position", 3, what=what))
        set_("mu", _mu(self.mu, what))
        n = _vector(self.normal, "normal", 3, what=what, bounded=False)   # only its direction counts
        unit, norm = unit_rows(n)
        if not norm >= 1e-12:
            raise ProblemError(
                f"{what}: normal must be a non-zero vector (length ≥ 1e-12), got {n.tolist()}; "
                "use (0, 0, 1) for level ground"
            )
        set_("normal", _readonly(unit))
        lo = _scalar(self.fz_min, "fz_min", what=what, allow_inf=True)
        hi = _scalar(self.fz_max, "fz_max", what=what, allow_inf=True)
        if lo == math.inf:
            raise ProblemError(f"{what}: fz_min must be finite or -inf, got +inf")
        if hi == -math.inf:
            raise ProblemError(f"{what}: fz_max must be finite or +inf, got -inf")
        if lo > hi:
            raise ProblemError(
                f"{what}: fz_min ({lo}) > fz_max ({hi}); the normal-force bounds are empty, "
                "swap them or lower fz_min"
            )
        set_("fz_min", lo)
        set_("fz_max", hi)
        T = self.torque_map
        if T is not None:
            T = real_array(T, "torque_map", what=what)
            if T.ndim != 2 or T.shape[1] != 3 or T.shape[0] < 1:
                raise ProblemError(
                    f"{what}: torque_map must have shape (k, 3) (k joints × 3 force components), "
                    f"got shape {T.shape}"
                )
            if not np.all(np.isfinite(T)):
                raise ProblemError(f"{what}: torque_map must be finite (it has NaN or inf)")
            set_("torque_map", _readonly(T))
        tm = self.tau_max
        if tm is not None:
            if T is None:
                raise ProblemError(
                    f"{what}: tau_max given without torque_map; pass torque_map=T_i (k×3) "
                    "so the torques τ_i = T_i f_i can be limited"
                )
            tm = real_array(tm, "tau_max", what=what)
            if tm.ndim == 0:
                tm = np.full(T.shape[0], float(tm))
            if tm.shape != (T.shape[0],):
                raise ProblemError(
                    f"{what}: tau_max must be a scalar or have shape ({T.shape[0]},) to match "
                    f"torque_map's {T.shape[0]} rows, got shape {tm.shape}"
                )
            if np.any(np.isnan(tm)) or np.any(tm <= 0.0):
                raise ProblemError(
                    f"{what}: tau_max entries must be > 0 (use inf for no limit), got {tm.tolist()}"
                )
            set_("tau_max", _readonly(tm))
        if self.name is not None and not isinstance(self.name, str):
            raise ProblemError(f"{what}: name must be a string, got {type(self.name).__name__}")

    @cached_property
    def frame(self) -> np.ndarray:
        """Contact frame R_i = [t1 t2 n] (columns), see :func:`contact_frame` (read-only)."""
        return _readonly(contact_frame(self.normal))

    @cached_property
    def is_level(self) -> bool:
        """True when the normal is +z (level ground)."""
        return bool(abs(self.normal[0]) <= LEVEL_TOLERANCE and abs(self.normal[1]) <= LEVEL_TOLERANCE
                    and self.normal[2] > 0)

    def replace(self, **changes: Any) -> "Contact":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def at(self, position: ArrayLike) -> "Contact":
        """A copy at ``position`` (only the position is validated again: the rest is known
        good, and the cached frame — which depends on the normal alone — stays valid).  Robot
        models make their gait's contacts this way from one validated contact per leg."""
        self.frame, self.is_level                  # cached here first: every copy inherits them
        new = object.__new__(Contact)
        new.__dict__.update(self.__dict__)
        what = f"Contact {self.name!r}" if self.name else "Contact"
        object.__setattr__(new, "position", _vector(position, "position", 3, what=what))
        return new

    def with_mu(self, mu: float) -> "Contact":
        """A copy with friction coefficient ``mu`` (only μ is validated again: the rest is
        known good, and its cached frame stays valid)."""
        new = object.__new__(Contact)
        new.__dict__.update(self.__dict__)
        object.__setattr__(new, "mu", _mu(mu, f"Contact {self.name!r}" if self.name else "Contact"))
        return new


@dataclass(frozen=True, eq=False)
class Wrench(_Frozen):
    """A force [N] and a moment about the body origin [N·m], both in the body frame."""

    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", _vector(self.force, "force", 3, what="Wrench"))
        object.__setattr__(self, "moment", _vector(self.moment, "moment", 3, what="Wrench"))

    @classmethod
    def gravity(cls, mass: float, g: float = 9.81) -> "Wrench":
        """The weight of a body of ``mass`` kg with its CoM at the origin: F = (0, 0, −m g)."""
        m = _scalar(mass, "mass", what="Wrench.gravity")
        if m <= 0:
            raise ProblemError(f"Wrench.gravity: mass must be > 0, got {m}")
        g = _scalar(g, "g", what="Wrench.gravity")
        if g <= 0:
            raise ProblemError(f"Wrench.gravity: g must be > 0 (the magnitude, m/s²), got {g}")
        return cls(force=(0.0, 0.0, -m * g))

    @property
    def vector(self) -> np.ndarray:
        """W = [F; M] (6,)."""
        return np.concatenate([self.force, self.moment])

    def __add__(self, other: "Wrench") -> "Wrench":
        return Wrench(self.force + other.force, self.moment + other.moment)

    def __repr__(self) -> str:
        return f"Wrench(force={self.force.tolist()}, moment={self.moment.tolist()})"


def grasp_matrix(positions: np.ndarray) -> np.ndarray:
    """Chen's A of eq. (1) (6 × 3n) for contact positions (n, 3): A G = [Σ f_i; Σ p_i × f_i]."""
    P = np.asarray(positions, dtype=float).reshape(-1, 3)
    A = np.zeros((6, 3 * len(P)))
    for i, p in enumerate(P):
        A[:3, 3 * i : 3 * i + 3] = np.eye(3)
        A[3:, 3 * i : 3 * i + 3] = skew(p)
    return A


#: Stance attributes cached on first use that depend on μ (dropped by ``with_mu``).
_MU_CACHED = ("mu", "_batch_data", "contacts", "_mu_of")


@dataclass(frozen=True, eq=False)
class Stance(_Frozen):
    """Which feet touch the ground, where, and what load the body carries.

    Parameters
    ----------
    contacts:
        The supporting contacts (at least one).
    load:
        The wrench W acting on the body besides the feet; equilibrium is ``A G + W = 0``.
    previous:
        (n, 3) forces of the previous sample (same contact order), for continuity terms.
    fixed:
        {contact index: (3,) force}: forces imposed on some contacts (e.g. Chen's δ(t) blend
        of a leg that just touched down); the methods distribute the rest.
    tangential:
        (n, 2) prescribed tangential forces (f_t1, f_t2) per contact (Jung–Baek family).
    time:
        Optional sample time [s] (set by gaits).

    Examples
    --------
    >>> import forcealloc as fa
    >>> feet = [(-0.3, 0.2, -0.243), (0.3, 0.2, -0.243), (-0.3, -0.2, -0.243), (0.3, -0.2, -0.243)]
    >>> stance = fa.Stance(contacts=[fa.Contact(p, mu=0.5) for p in feet],
    ...                    load=fa.Wrench(force=(10, 0, -250)))
    >>> stance.n, stance.free, stance.grasp_matrix().shape
    (4, [0, 1, 2, 3], (6, 12))
    >>> stance.with_mu(0.05).mu
    array([0.05, 0.05, 0.05, 0.05])
    """

    contacts: tuple[Contact, ...]
    load: Wrench = field(default_factory=Wrench)
    previous: np.ndarray | None = None
    fixed: Mapping[int, np.ndarray] | None = None
    tangential: np.ndarray | None = None
    time: float | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        contacts = self.contacts
        if isinstance(contacts, Contact):
            contacts = (contacts,)
        try:
            contacts = tuple(contacts)
        except TypeError as exc:
            raise ProblemError("Stance: contacts must be a sequence of fa.Contact") from exc
        if len(contacts) == 0:
            raise ProblemError(
                "Stance: contacts is empty; a stance needs at least one fa.Contact "
                "(three non-collinear ones for a general load)"
            )
        for i, c in enumerate(contacts):
            if not isinstance(c, Contact):
                raise ProblemError(
                    f"Stance: contacts[{i}] is a {type(c).__name__}, not an fa.Contact; "
                    "build it with fa.Contact(position=..., mu=...)"
                )
        set_("contacts", contacts)
        if not isinstance(self.load, Wrench):
            raise ProblemError(
                f"Stance: load must be an fa.Wrench, got {type(self.load).__name__}; "
                "use fa.Wrench(force=(Fx, Fy, Fz), moment=(Mx, My, Mz))"
            )
        n = len(contacts)
        if self.previous is not None:
            set_("previous", self._matrix(self.previous, "previous", (n, 3)))
        if self.tangential is not None:
            set_("tangential", self._matrix(self.tangential, "tangential", (n, 2)))
        if self.fixed is not None:
            if not isinstance(self.fixed, Mapping):
                raise ProblemError(
                    "Stance: fixed must be a dict {contact index: (3,) force}, "
                    f"got {type(self.fixed).__name__}"
                )
            fixed = {}
            for k, v in self.fixed.items():
                if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < n:
                    raise ProblemError(
                        f"Stance: fixed has key {k!r}; keys must be contact indices 0..{n - 1}"
                    )
                fixed[int(k)] = _vector(v, f"fixed[{k}]", 3, what="Stance")
            if len(fixed) == n:
                raise ProblemError(
                    "Stance: every contact is fixed, nothing is left to distribute; "
                    "leave at least one contact out of `fixed`"
                )
            set_("fixed", dict(sorted(fixed.items())) if fixed else None)
        if self.time is not None:
            set_("time", _scalar(self.time, "time", what="Stance"))

    @staticmethod
    def _matrix(value: Any, name: str, shape: tuple[int, int]) -> np.ndarray:
        a = real_array(value, name, what="Stance")
        if a.shape != shape:
            raise ProblemError(
                f"Stance: {name} must have shape {shape} (one row per contact), got {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ProblemError(
                f"Stance: {name} must be finite (it has NaN or inf); use 0 for a contact "
                "without a previous/prescribed force"
            )
        return _readonly(a)

    # --- derived quantities -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of contacts."""
        d = self.__dict__
        return len(d["contacts"] if "contacts" in d else d["_mu_of"][0])   # a with_mu copy: lazy

    def __len__(self) -> int:
        return self.n

    @cached_property
    def positions(self) -> np.ndarray:
        """(n, 3) contact positions (read-only)."""
        return _readonly(np.array([c.position for c in self.contacts]))

    @cached_property
    def normals(self) -> np.ndarray:
        """(n, 3) unit normals (read-only)."""
        return _readonly(np.array([c.normal for c in self.contacts]))

    @cached_property
    def frames(self) -> np.ndarray:
        """(n, 3, 3) contact frames R_i = [t1 t2 n] (columns) (read-only)."""
        return _readonly(np.array([c.frame for c in self.contacts]))

    @cached_property
    def mu(self) -> np.ndarray:
        """(n,) friction coefficients (read-only)."""
        return _readonly(np.array([c.mu for c in self.contacts]))

    @property
    def names(self) -> list[str]:
        """Contact names (``"c<i>"`` where a contact has none)."""
        return [c.name if c.name is not None else f"c{i}" for i, c in enumerate(self.contacts)]

    @property
    def is_level(self) -> bool:
        """True when every normal is +z."""
        return all(c.is_level for c in self.contacts)

    @property
    def free(self) -> list[int]:
        """Indices of contacts whose forces are to be distributed (not in ``fixed``)."""
        fixed = self.fixed or {}
        return [i for i in range(self.n) if i not in fixed]

    @property
    def wrench(self) -> np.ndarray:
        """W = [F; M] (6,)."""
        return self.load.vector

    def grasp_matrix(self) -> np.ndarray:
        """Chen's A (6 × 3n) of eq. (1), see :func:`grasp_matrix` (read-only)."""
        return self._grasp

    @cached_property
    def _grasp(self) -> np.ndarray:
        return _readonly(grasp_matrix(self.positions))

    @cached_property
    def _batch_data(self) -> tuple:
        """(structure key of the free contacts, (n, free), packed arrays) of this stance for
        :mod:`forcealloc.batch` (cached: stances are immutable, so a cycle solved many times
        packs each stance once)."""
        free = self.free
        cs = [self.contacts[i] for i in free]
        lo = np.array([c.fz_min for c in cs])
        hi = np.array([c.fz_max for c in cs])
        rows, Ts, ts = [], [], []
        for j, c in enumerate(cs):
            if c.torque_map is not None and c.tau_max is not None:
                keep = np.isfinite(c.tau_max)
                rows += [j] * int(keep.sum())
                Ts.append(c.torque_map[keep])
                ts.append(c.tau_max[keep])
        key = (len(free), tuple(np.isfinite(lo)), tuple(np.isfinite(hi)), tuple(rows),
               self.is_level, self.tangential is not None)
        fixed = sorted((self.fixed or {}).items())
        K = len(rows)
        # one flat vector (stacked once per batch, then sliced): positions, frames, mu,
        # fz_min, fz_max, torque rows, limits, W̃, σ, free indices, ‖G_fixed‖², tangential
        flat = np.concatenate([
            self.positions[free].ravel(), self.frames[free].ravel(), self.mu[free], lo, hi,
            np.vstack(Ts).ravel() if Ts else np.zeros(0), np.concatenate(ts) if ts else np.zeros(0),
            self.reduced_load(), [self.scale()], np.array(free, dtype=float),
            [sum(float(v @ v) for _, v in fixed)],
            np.zeros(0) if self.tangential is None else self.tangential[free].ravel()])
        data = (flat, fixed, K)
        return key, (self.n, tuple(free)), data

    def fixed_forces(self) -> np.ndarray:
        """(n, 3) array with the fixed forces in their rows and zeros elsewhere."""
        out = np.zeros((self.n, 3))
        for k, v in (self.fixed or {}).items():
            out[k] = v
        return out

    def reduced_load(self) -> np.ndarray:
        """W̃ = W + A_fixed G_fixed (Chen eq. 14): the load the free contacts must carry."""
        W = np.array(self.wrench, dtype=float)
        for k, f in (self.fixed or {}).items():          # A_k f_k = [f_k; p_k × f_k]
            W[:3] += f
            x, y, z = self.positions[k]
            W[3:] += (y * f[2] - z * f[1], z * f[0] - x * f[2], x * f[1] - y * f[0])
        return W

    def residual(self, forces: np.ndarray) -> float:
        """Equilibrium residual ‖A G + W‖∞ of (n, 3) forces."""
        G = np.asarray(forces, dtype=float).reshape(-1)
        return float(np.max(np.abs(self.grasp_matrix() @ G + self.wrench)))

    def local_forces(self, forces: np.ndarray) -> np.ndarray:
        """(n, 3) forces in the contact frames: columns (f_t1, f_t2, f_n)."""
        F = np.asarray(forces, dtype=float).reshape(self.n, 3)
        return np.einsum("nji,nj->ni", self.frames, F)

    def torques(self, forces: np.ndarray) -> list[np.ndarray | None]:
        """Joint torques τ_i = T_i f_i per contact (``None`` where there is no torque map)."""
        F = np.asarray(forces, dtype=float).reshape(self.n, 3)
        return [None if c.torque_map is None else c.torque_map @ F[i]
                for i, c in enumerate(self.contacts)]

    def memo(self, key: Any, compute: Callable[[], Any]) -> Any:
        """``compute()`` once per stance *and its μ variants*: a cache for derived data that does
        not depend on μ (``with_mu`` copies share it; ``replace`` starts a new one).  Keys are
        the caller's, e.g. ``("chen_reduced_qp", "equalities", axis)``."""
        cache = self.__dict__.get("_mu_free")
        if cache is None:
            cache = self.__dict__["_mu_free"] = {}
        if key not in cache:
            cache[key] = compute()
        return cache[key]

    def scale(self) -> float:
        """A force scale [N] of the stance (load, fixed forces, finite lower bounds), ≥ tiny.

        Used to non-dimensionalise problems so the solvers see O(1) data whatever the load.
        Computed once per stance (it does not depend on μ: ``with_mu`` copies keep it).
        """
        cached = self.__dict__.get("_scale")
        if cached is not None:
            return cached
        P = self.positions
        ell = max(float(np.max(np.linalg.norm(P, axis=1))), 1e-3)
        cands = [np.max(np.abs(self.load.force)), np.max(np.abs(self.load.moment)) / ell]
        if self.fixed:
            cands.append(max(float(np.max(np.abs(v))) for v in self.fixed.values()))
        cands.extend(abs(c.fz_min) for c in self.contacts if math.isfinite(c.fz_min))
        s = float(max(cands))
        s = max(s, SCALE_FLOOR) if s > 0.0 else 1.0
        self.__dict__["_scale"] = s            # immutable stance: a cache, not a change
        return s

    def replace(self, **changes: Any) -> "Stance":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_mu(self, mu: float | Iterable[float]) -> "Stance":
        """A copy with every contact's μ replaced (one value or one per contact).  Only μ is
        validated again; what does not depend on μ (positions, frames, grasp matrix, the
        packed batch arrays but their μ) is kept, and the copy's contacts are made on first
        use (walkable-μ searches make thousands of these and solve them from the packed
        arrays, never reading a contact)."""
        d = self.__dict__
        base = d["_mu_of"][0] if "contacts" not in d else self.contacts
        label = lambda c: f"Contact {c.name!r}" if c.name else "Contact"    # noqa: E731
        if isinstance(mu, (int, float, np.floating, np.integer)):   # one value, checked once
            mus = np.full(len(base), _mu(mu, label(base[0])))
        else:
            try:
                mus = np.array(np.broadcast_to(real_array(mu, "mu", what="Stance.with_mu",
                                                          bounded=False),
                                               (len(base),)))
            except ValueError as exc:
                raise ProblemError(f"Stance.with_mu: mu must be a number or {len(base)} "
                                   f"numbers, got {mu!r}") from exc
            for i, c in enumerate(base):
                mus[i] = _mu(mus[i], label(c))
        d.setdefault("_mu_free", {})     # one memo for the stance and its μ variants
        new = object.__new__(Stance)
        nd = new.__dict__
        nd.update(d)
        for k in _MU_CACHED:
            nd.pop(k, None)
        nd["_mu_of"] = (base, mus)            # the contacts, made by __getattr__
        mus.setflags(write=False)
        nd["mu"] = mus
        packed = d.get("_batch_data")
        if packed is not None:       # the packed arrays with only their μ slice replaced
            key, ids, (flat, fixed, K) = packed
            m = key[0]
            flat = flat.copy()
            # after positions (3m) and frames (9m): the free contacts' μ
            flat[12 * m:13 * m] = mus if m == len(mus) else mus[list(ids[1])]
            new.__dict__["_batch_data"] = (key, ids, (flat, fixed, K))
        return new

    def __getattr__(self, name: str):
        # only for what normal lookup does not find: the contacts of a with_mu copy
        if name == "contacts":
            lazy = self.__dict__.get("_mu_of")
            if lazy is not None:
                base, mus = lazy
                contacts = tuple(c.with_mu(float(m)) for c, m in zip(base, mus))
                self.__dict__["contacts"] = contacts
                return contacts
        raise AttributeError(f"'Stance' object has no attribute {name!r}")

    def __repr__(self) -> str:
        return (f"Stance(n={self.n}, load={self.load!r}, fixed={sorted(self.fixed) if self.fixed else None}, "
                f"level={self.is_level})")

    def plot(self, forces: Any = None, **kw: Any) -> Figure:
        """Feet, support polygon, CoM and force arrows (:func:`forcealloc.plot.plot_stance`)."""
        from .plot import plot_stance

        return plot_stance(self, forces, **kw)

    def _repr_html_(self) -> str:
        from ._display import html_table

        return html_table("Stance", [
            ("contacts", ", ".join(self.names)), ("μ", ", ".join(f"{m:.3g}" for m in self.mu)),
            ("load F [N]", list(self.load.force)), ("load M [N·m]", list(self.load.moment)),
            ("fixed", sorted(self.fixed) if self.fixed else "—"), ("level", self.is_level),
            ("time", "—" if self.time is None else f"{self.time:.4g} s")])
