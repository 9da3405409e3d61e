r"""Jung & Baek's six-legged robot with pantograph legs (Jung & Baek 2000, §2, Table 1).

Pantograph geometry (derived from Table 1)
------------------------------------------
Table 1 lists links of 0.7, 1.0, 0.2 and 0.56 m and magnifying ratios 5 (x) and 4 (y).
They fit exactly one pantograph: points B (on the vertical y-actuator), A (on the
horizontal x-actuator) and the foot F stay collinear with BA : AF = 1 : 4, so that

    F = 5 A − 4 B,

i.e. moving A by Δx (B fixed) moves the foot 5Δx, moving B by Δy (A fixed) moves it −4Δy —
the ratios q/p = 5 and t/s = 4 of the text.  The links are: 1 = B–K (0.7 m, upper link),
2 = K–F (1.0 m, lower link carrying the foot), 3 = N–A (0.2 m) with N on link 1 at
0.2·0.7 = 0.14 m from B, 4 = A–M (0.56 m = 0.8·0.7) with M on link 2 at 0.2 m from K; N-K-M-A
is the parallelogram.  The sliders are orthogonal (the "90° skew angle"): A moves along the
body x axis at the hip's height, B along the vertical through the hip, so x and z of the foot
are decoupled.  The knee K closes the triangle B–K–F (|BK| = 0.7, |KF| = 1.0) on the rear
side.  Links are the uniform rods of Table 1 (masses 0.84, 1.2, 0.24, 0.672 kg; I_yy about
their centres), moving in the leg's vertical x–z plane.

Leg dynamics (Jung & Baek eq. 1)
--------------------------------
With the actuator coordinates q = (x, y) (A's x and B's z relative to the hip) the link
centres c_i(q) and angles θ_i(q) are evaluated with their exact first and second time
derivatives (second-order forward differentiation in numpy, ``_Jet``); the generalised
(actuator) forces follow from the principle of virtual work (equivalently Lagrange's
equations)

    Q(q, q̇, q̈) = Σ_i m_i J_ciᵀ (c̈_i − g) + I_i J_θiᵀ θ̈_i,   c̈_i = J_ci q̈ + J̇_ci q̇,

which has the structure of eq. (1): the x-equation A(·)ẍ + B(·)ẋ + C(y)x = F_x and its
y counterpart.  Q_x is the x-actuator force of Fig. 6.  The body moves at constant velocity,
so the body frame is inertial and accelerations in it are absolute.

What enters the load
--------------------
``reaction="momentum"`` (default): the leg's net action on the body is the rate of change of
its linear and angular momentum plus its weight, by D'Alembert

    F_leg = Σ m_i (g − c̈_i),    M_leg = Σ c_i × m_i (g − c̈_i) + Σ I_i θ̈_i ŷ,

(θ_i measured in the x–z plane from x towards z, a rotation about −y: the link's spin is
−I_i θ̇_i ŷ and the body carries minus its rate),

for every leg, supporting or in transfer.  This is Newton–Euler for the whole robot (body +
legs), exact whatever the internal forces; the actuator forces alone omit the guides'
and pivots' constraint forces.  ``reaction="actuator"`` is the reading of the paper's eq. (2)
("forces of legs on the transfer phase are the reaction ones against actuator"; its moment
sums run over Σ r_j × f_j of the transfer legs): each transfer leg acts on the body with the
reactions of its two actuators, f_j = (−Q_x, 0, −Q_y) — Q_y includes the leg's weight and
vertical inertia —, applied at its foot r_j; a supporting leg's weight acts at its hip (or
not at all with ``weight="body"``: W the body's weight alone, as eq. 2 writes it); the
guides' constraint forces and the supporting legs' inertia are neglected.
``reaction="actuator_hip"`` is the reading this project used first (−Q_x along x at the
slider A, at hip height, no vertical part, every leg's weight at its hip).  Both are kept to
show how much the reading matters, not as the physics.

Under the literal actuator readings the net x-load of the two swinging legs at 1.6 m/s,
β = 2/3 reaches 0.87 of the weight (``reaction="actuator"``) and 0.62 (``"actuator_hip"``)
at the peak samples (the reproduction report's walkable-μ floor row): the supporting feet
must then carry a tangential force of that fraction of the normal load they share, so no
method can be walkable below μ ≈ 0.62–0.87 (Σ|f_t| ≥ |F_x| and Σ f_n = W give
max |f_t|/f_n ≥ |F_x|/W) — the paper's 0.537 / 0.561 cannot hold under either; its transfer
force must have been smaller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ProblemError
from ..stance import Contact, Stance, Wrench

__all__ = ["PantographLeg", "JungBaekHexapod", "jung_baek_hexapod", "LAYOUTS", "REACTIONS",
           "BODY_HEIGHT", "SWING_HEIGHT"]

G = 9.81
#: Table 1: (length m, mass kg, I_yy kg m²) of links 1..4.
TABLE1 = ((0.7, 0.84, 0.035), (1.0, 1.2, 0.101), (0.2, 0.24, 0.001), (0.56, 0.672, 0.018))
BODY_MASS = 53.0
BODY_PITCH = 0.94
#: How the legs act on the body (:meth:`JungBaekHexapod.loads`).
REACTIONS = ("momentum", "actuator", "actuator_hip")
#: Default swing height [m]: the paper gives none (its Fig. 6 plans only the x input, a 5th-order
#: polynomial); 0.02 m clears flat ground and keeps the vertical swing inertia — which the
#: paper's x-actuator analysis does not consider — small.  At 0.1 m the exact load of the worst
#: sample carries a 59 N·m roll moment and needs a pulling foot (the sensitivity study).
SWING_HEIGHT = 0.02


class _Jet:
    """A quantity along a trajectory q(t) with its first two time derivatives (x, ẋ, ẍ), each
    an array over samples: second-order forward (Taylor-mode) differentiation, so that
    velocities and accelerations of the pantograph's points come out exactly (chain rule),
    vectorised in numpy."""

    __slots__ = ("v", "d", "dd")

    def __init__(self, v, d, dd):
        self.v, self.d, self.dd = v, d, dd

    def __add__(self, o):
        if isinstance(o, _Jet):
            return _Jet(self.v + o.v, self.d + o.d, self.dd + o.dd)
        return _Jet(self.v + o, self.d, self.dd)

    __radd__ = __add__

    def __neg__(self):
        return _Jet(-self.v, -self.d, -self.dd)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, _Jet):
            return _Jet(self.v * o.v, self.d * o.v + self.v * o.d,
                        self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd)
        return _Jet(self.v * o, self.d * o, self.dd * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, _Jet):
            return self * (1.0 / o)
        c = self.v / o.v
        cd = (self.d - c * o.d) / o.v
        return _Jet(c, cd, (self.dd - 2.0 * cd * o.d - c * o.dd) / o.v)

    def sqrt(self):
        r = np.sqrt(self.v)
        rd = self.d / (2.0 * r)
        return _Jet(r, rd, (self.dd - 2.0 * rd * rd) / (2.0 * r))

    def positive(self):
        """max(x, 0)."""
        on = self.v > 0
        return _Jet(np.where(on, self.v, 0.0), np.where(on, self.d, 0.0), np.where(on, self.dd, 0.0))

    @staticmethod
    def atan2(y, x):
        r2 = x.v * x.v + y.v * y.v
        n = x.v * y.d - y.v * x.d
        th_d = n / r2
        th_dd = ((x.v * y.dd - y.v * x.dd) - th_d * 2.0 * (x.v * x.d + y.v * y.d)) / r2
        return _Jet(np.arctan2(y.v, x.v), th_d, th_dd)


@dataclass(frozen=True)
class PantographLeg:
    """The pantograph of Table 1 in its vertical plane, actuator coordinates q = (x, y).

    ``x``: A's horizontal position relative to the hip; ``y``: B's height above the hip.
    A moves at the hip's height (z = 0), B on the vertical through the hip (x = 0).
    """

    links: tuple = TABLE1
    ratio_x: float = 5.0
    ratio_y: float = 4.0

    @property
    def mass(self) -> float:
        """Total mass of the four links [kg]."""
        return float(sum(m for _, m, _ in self.links))

    def inputs(self, foot_xz: ArrayLike) -> np.ndarray:
        """(x, y) putting the foot at (foot_x, foot_z) relative to the hip: F = 5A − 4B."""
        fx, fz = np.asarray(foot_xz, dtype=float)[..., 0], np.asarray(foot_xz, dtype=float)[..., 1]
        return np.stack([fx / self.ratio_x, -fz / self.ratio_y], axis=-1)

    def _points(self, q, qd, qdd):
        """The pantograph's points and link angles along (q, q̇, q̈) ((k, 2) each), as jets:
        ({"B", "A", "F", "K", "N", "M"}: (x, z) jets, [θ₁ … θ₄] jets)."""
        zero = np.zeros(len(q))
        qx = _Jet(q[:, 0], qd[:, 0], qdd[:, 0])
        qy = _Jet(q[:, 1], qd[:, 1], qdd[:, 1])
        (l1, _, _), (l2, _, _), (l3, _, _), _ = self.links
        Bp = (_Jet(zero, zero, zero), qy)
        Ap = (qx, _Jet(zero, zero, zero))
        F = (self.ratio_x * qx, -(self.ratio_x - 1) * qy)          # F = 5A − 4B
        # knee K: |BK| = l1, |KF| = l2, on the rear side of BF
        bx, bz = F[0] - Bp[0], F[1] - Bp[1]
        dist = (bx * bx + bz * bz).sqrt()
        ux, uz = bx / dist, bz / dist
        along = (dist * dist + (l1 ** 2 - l2 ** 2)) / (2.0 * dist)
        h = ((l1 ** 2) - along * along).positive().sqrt()
        # u rotated +90° in the x–z plane, (−u_z, u_x): +x when BF points down
        K = (Bp[0] + along * ux + h * uz, Bp[1] + along * uz - h * ux)
        r = l3 / l2                              # 0.2: KM / KF and BN / BK
        N = (Bp[0] + r * (K[0] - Bp[0]), Bp[1] + r * (K[1] - Bp[1]))
        M = (K[0] + r * (F[0] - K[0]), K[1] + r * (F[1] - K[1]))
        ends = [(Bp, K), (K, F), (N, Ap), (Ap, M)]
        angles = [_Jet.atan2(e1[1] - e0[1], e1[0] - e0[0]) for e0, e1 in ends]
        return {"B": Bp, "A": Ap, "F": F, "K": K, "N": N, "M": M}, ends, angles

    def evaluate(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> dict[str, np.ndarray]:
        """Vectorised over samples: dict of Q (k,2), c (k,4,2), cdd (k,4,2), thdd (k,4), foot
        (k,2), knee (k,2), lengths (k,4) — the module docstring's kinematics and Q, in numpy
        with exact (second-order forward) derivatives; the Jacobians J_c, J_θ are the
        velocities along q̇ = e_x and e_y."""
        q, qd, qdd = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (q, qd, qdd))
        k = q.shape[0]
        masses, inert = self.masses, self.inertias

        def centres(ends):
            return [((e0[0] + e1[0]) * 0.5, (e0[1] + e1[1]) * 0.5) for e0, e1 in ends]

        # (outside the workspace the knee's derivatives are NaN: the length check below says so)
        with np.errstate(invalid="ignore", divide="ignore"):
            pts, ends, ang = self._points(q, qd, qdd)
            # Jacobian columns: the velocities along q̇ = e_x, e_y (no acceleration needed)
            along_e = [self._points(q, np.broadcast_to(e, (k, 2)), np.zeros((k, 2))) for e in np.eye(2)]
        c = centres(ends)
        cols = []
        for _, ends_e, ang_e in along_e:
            cols.append((np.stack([np.stack([x.d, z.d], axis=-1) for x, z in centres(ends_e)], axis=1),
                         np.stack([a.d for a in ang_e], axis=1)))
        Jc = np.stack([cols[0][0], cols[1][0]], axis=-1)          # (k, 4, 2 [x, z], 2 [q])
        Jt = np.stack([cols[0][1], cols[1][1]], axis=-1)          # (k, 4, 2)
        cv = np.stack([np.stack([x.v, z.v], axis=-1) for x, z in c], axis=1)       # (k, 4, 2)
        cdd = np.stack([np.stack([x.dd, z.dd], axis=-1) for x, z in c], axis=1)
        thdd = np.stack([a.dd for a in ang], axis=1)
        g = np.array([0.0, -G])
        Q = (np.einsum("kipj,kip->kj", Jc, masses[None, :, None] * (cdd - g))
             + np.einsum("kij,ki->kj", Jt, inert[None] * thdd))

        def xz(p):
            return np.stack([p[0].v, p[1].v], axis=-1)

        B, F, K, N, M, A = (xz(pts[n]) for n in "BFKNMA")
        lengths = np.stack([np.linalg.norm(K - B, axis=1), np.linalg.norm(F - K, axis=1),
                            np.linalg.norm(A - N, axis=1), np.linalg.norm(M - A, axis=1)], axis=1)
        if np.any(np.abs(lengths - np.array([l for l, _, _ in self.links])) > 1e-6):
            raise ProblemError("pantograph out of its workspace (the knee triangle cannot close): "
                               "shorten the stroke or the body height")
        return {"Q": Q, "c": cv, "cdd": cdd, "thdd": thdd, "foot": F, "knee": K, "lengths": lengths}

    @property
    def masses(self) -> np.ndarray:
        """(4,) link masses [kg] (Table 1)."""
        return np.array([m for _, m, _ in self.links])

    @property
    def inertias(self) -> np.ndarray:
        """(4,) link moments of inertia about their centres [kg m²] (Table 1)."""
        return np.array([i for _, _, i in self.links])


#: Hip layouts: the hexagon Table 1's "Body Radius (0.94)" describes, and the rectangles the
#: project used before (kept for the sensitivity study).
LAYOUTS = ("hexagon", "rectangle")
#: Body height [m] (feet below the hips): not in the paper; 1.0 m puts the pantograph of Table 1
#: mid-range (the knee triangle B–K–F closes for every stroke up to the pitch and ±0.1 m of
#: swing), with the lower link (1.0 m) nearly vertical at mid-stroke.
BODY_HEIGHT = 1.0


class JungBaekHexapod:
    """Jung & Baek's hexapod: 53 kg body, six Table-1 pantograph legs, body pitch 0.94 m.

    Leg numbering (Fig. 3 is not in the text; chosen here): 1 left-front, 2 left-middle,
    3 left-rear, 4 right-front, 5 right-middle, 6 right-rear, x forward.

    Geometry (each choice with its reason):

    * ``layout="hexagon"`` (default): Table 1 gives "Body Radius (0.94)"; six hips on a regular
      hexagon of radius R = ``pitch`` = 0.94 m, two vertices on the y axis (the middle legs at
      (0, ±R)) and four at (±R cos 30°, ±R sin 30°) — the hexagon's side equals its radius, so
      neighbouring hips are the stated 0.94 m pitch apart.
    * ``layout="rectangle"``: hips at x = +pitch, 0, −pitch and y = ±``half_width`` (0.35 m by
      default, an earlier invented value; ±0.94 m is the other reading the sensitivity study
      uses).
    * ``height`` (default :data:`BODY_HEIGHT` = 1.0 m): feet below the hips at z = −height, hips
      at the body's height (the CoM).  The paper gives no body height.

    Every leg moves in its own vertical x–z plane (the pantograph drives along x only).
    """

    leg_names = tuple(f"leg {i}" for i in range(1, 7))

    def __init__(self, body_mass: float = BODY_MASS, pitch: float = BODY_PITCH,
                 layout: str = "hexagon", half_width: float = 0.35, height: float = BODY_HEIGHT):
        if layout not in LAYOUTS:
            raise ProblemError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
        for name, v in (("body_mass", body_mass), ("pitch", pitch), ("half_width", half_width),
                        ("height", height)):
            if not (np.isfinite(v) and v > 0):
                raise ProblemError(f"{name} must be a finite number > 0, got {v!r}")
        self.body_mass = float(body_mass)
        self.pitch = float(pitch)
        self.layout = layout
        self.half_width = float(half_width)
        self.height = float(height)
        self.leg = PantographLeg()
        if layout == "hexagon":
            c, s_ = pitch * np.cos(np.pi / 6), pitch * np.sin(np.pi / 6)
            left = [(c, s_), (0.0, pitch), (-c, s_)]
        else:
            left = [(pitch, half_width), (0.0, half_width), (-pitch, half_width)]
        self.hips = np.array([(x, y, 0.0) for x, y in left] + [(x, -y, 0.0) for x, y in left])
        self.nominal_feet = self.hips + np.array([0.0, 0.0, -height])

    @property
    def total_mass(self) -> float:
        """Body and six legs [kg]."""
        return self.body_mass + 6 * self.leg.mass

    def __repr__(self) -> str:
        shape = ("hexagon" if self.layout == "hexagon"
                 else f"rectangle ±{self.half_width:g} m")
        return (f"JungBaekHexapod(body={self.body_mass} kg, pitch={self.pitch} m, hips on a "
                f"{shape}, height {self.height:g} m, legs 6 × {self.leg.mass:.3f} kg)")

    def contact(self, leg: int, position: ArrayLike, mu: float) -> Contact:
        """Level contact; torque map = the static actuator forces (Q_x, Q_y) = (5 f_x, −4 f_z)
        that balance a ground reaction through the pantograph (no limits: Table 1 gives none)."""
        key = (leg, float(mu))
        cache = self.__dict__.setdefault("_contacts", {})
        if key not in cache:          # one validated contact per leg and μ, moved per sample
            if len(cache) > 64:
                cache.clear()
            T = np.array([[self.leg.ratio_x, 0.0, 0.0], [0.0, 0.0, -self.leg.ratio_y]])
            cache[key] = Contact(position, mu=mu, torque_map=T, name=self.leg_names[leg])
        return cache[key].at(position)

    def leg_states(self, feet: ArrayLike, feet_v: ArrayLike,
                   feet_a: ArrayLike) -> dict[str, np.ndarray]:
        """Pantograph evaluation for every leg and sample: feet (k, 6, 3) body frame → dict of
        arrays with a leading (k, 6) shape."""
        feet, feet_v, feet_a = (np.asarray(v, dtype=float) for v in (feet, feet_v, feet_a))
        k = feet.shape[0]
        rel = feet - self.hips[None]
        xz = rel[..., [0, 2]].reshape(-1, 2)
        vxz = feet_v[..., [0, 2]].reshape(-1, 2)
        axz = feet_a[..., [0, 2]].reshape(-1, 2)
        q = self.leg.inputs(xz)
        qd = self.leg.inputs(vxz)
        qdd = self.leg.inputs(axz)
        res = self.leg.evaluate(q, qd, qdd)
        out = {n: v.reshape((k, 6) + v.shape[1:]) for n, v in res.items()}
        out["q"] = q.reshape(k, 6, 2)
        return out

    def loads(self, feet: ArrayLike, feet_v: ArrayLike, feet_a: ArrayLike, support: ArrayLike,
              reaction: str = "momentum", weight: str = "total") -> tuple[list[Wrench], dict]:
        """Per-sample load on the body (list of Wrench) and the states used (vectorised).

        ``reaction`` — how the legs act on the body (module docstring): ``"momentum"`` (every
        leg's momentum rate and weight, exact), ``"actuator"`` (the paper's eq. 2 reading: each
        transfer leg acts through its actuators' reactions (−Q_x, 0, −Q_y) at its foot r_j, as
        the paper's moment sums Σ r_j × f_j have it), ``"actuator_hip"`` (the reading this
        project used first: −Q_x along x at the slider A, no vertical part, all legs' weights at
        the hips).  ``weight`` (the actuator readings): ``"total"`` — the supporting legs'
        weights at their hips are in W; ``"body"`` — W is the body's weight alone, as eq. (2)
        writes it."""
        if reaction not in REACTIONS:
            raise ProblemError(f"reaction must be one of {', '.join(map(repr, REACTIONS))}, got "
                               f"{reaction!r}")
        if weight not in ("total", "body"):
            raise ProblemError(f"weight must be 'total' or 'body', got {weight!r}")
        st = self.leg_states(feet, feet_v, feet_a)
        k = feet.shape[0]
        gvec = np.array([0.0, 0.0, -G])

        def xz(a):  # (..., 2) plane coordinates -> (..., 3) body vectors (y = 0)
            return np.stack([a[..., 0], np.zeros(a.shape[:-1]), a[..., 1]], axis=-1)

        F = np.tile(self.body_mass * gvec, (k, 1))
        M = np.zeros((k, 3))
        if reaction == "momentum":
            c = self.hips[None, :, None, :] + xz(st["c"])                   # (k, 6, 4, 3)
            f = self.leg.masses[None, None, :, None] * (gvec - xz(st["cdd"]))
            F += f.sum(axis=(1, 2))
            M += np.cross(c, f).sum(axis=(1, 2))
            # a link turning by +θ in the x–z plane (from x towards z) turns about −y: its spin
            # is L = −I θ̇ ŷ, and the body carries −dL/dt = +I θ̈ ŷ
            M[:, 1] += (self.leg.inertias[None, None, :] * st["thdd"]).sum(axis=(1, 2))
        elif reaction == "actuator":
            # eq. (2): a transfer leg acts through the reactions of its actuators, at its foot;
            # a supporting leg's weight (when counted) acts at its hip
            transfer = ~np.asarray(support, dtype=bool)                        # (k, 6)
            if weight == "total":
                w = np.where(transfer[..., None], 0.0, self.leg.mass * gvec)   # (k, 6, 3)
                F += w.sum(axis=1)
                M += np.cross(np.broadcast_to(self.hips, w.shape), w).sum(axis=1)
            fa = np.zeros((k, 6, 3))
            fa[..., 0] = np.where(transfer, -st["Q"][..., 0], 0.0)
            fa[..., 2] = np.where(transfer, -st["Q"][..., 1], 0.0)
            F += fa.sum(axis=1)
            M += np.cross(np.asarray(feet, dtype=float), fa).sum(axis=1)
        else:
            # the first reading: each leg's weight at its hip, and for a transfer leg the
            # reaction −Q_x of its x actuator, along x at A (at the hip's height)
            if weight == "total":
                w = self.leg.mass * gvec
                F += 6 * w
                M += np.cross(self.hips, w).sum(axis=0)
            transfer = ~np.asarray(support, dtype=bool)                        # (k, 6)
            A = self.hips[None] + xz(np.stack([st["q"][..., 0], np.zeros((k, 6))], axis=-1))
            fa = np.zeros((k, 6, 3))
            fa[..., 0] = np.where(transfer, -st["Q"][..., 0], 0.0)
            F += fa.sum(axis=1)
            M += np.cross(A, fa).sum(axis=1)
        return [Wrench(F[t], M[t]) for t in range(k)], st

    def stance(self, feet: ArrayLike, mu: float, load: Wrench, legs: Sequence[int],
               **kw: Any) -> Stance:
        """The stance with ``legs`` supporting at ``feet`` (the :class:`~forcealloc.robots.Robot` protocol)."""
        feet = np.asarray(feet, dtype=float)
        return Stance(contacts=[self.contact(i, feet[i], mu) for i in legs], load=load, **kw)


def jung_baek_hexapod(**kw: Any) -> JungBaekHexapod:
    """Jung & Baek's hexapod (see :class:`JungBaekHexapod` for the parameters chosen here)."""
    return JungBaekHexapod(**kw)
