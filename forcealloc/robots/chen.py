r"""Chen et al.'s TITAN-VIII-like quadruped (Chen 2000 §4, Figs. 3–4, eqs. 29–31).

Kinematics (derived here; eq. (29)'s matrix layout is garbled in the text)
-------------------------------------------------------------------------
Each leg has a hip *yaw* joint ϕ about the vertical axis through its hip point H_i (this is
what eq. (30) says: R_i is a rotation about z by ϕ_i), followed by two *pitch* joints φ
(thigh) and γ (knee) in the vertical leg plane.  The leg plane's horizontal axis is
x* = (cos ϕ, sin ϕ, 0); rear legs (1, 3) reach towards −x*, front legs (2, 4) towards +x*
(s_i = −1, +1), the mirror symmetry that eq. (29)'s σ = ±1 expresses.  With link lengths
e (yaw axis → thigh joint, horizontal), d (thigh), b (shank) and a vertical foot segment a
kept vertical by the leg's parallel mechanism, the foot is at

    p = H_i + s_i ρ x* + z_f ẑ,    ρ = e + d cos φ + b cos(φ + γ),
                                   z_f = −(a + d sin φ + b sin(φ + γ)),

φ the thigh angle below the horizontal and φ + γ the shank angle below the horizontal.  In
the leg frame Σ_si (rows x*, y*, z*; R_i of eq. (30) maps body → leg frame) the Jacobian is

    J_i = [ 0        −s(d Sφ + b S(φ+γ))   −s b S(φ+γ) ]
          [ s ρ       0                      0          ]
          [ 0        −(d Cφ + b C(φ+γ))     −b C(φ+γ)   ]

whose entries are those of eq. (29) (ρ = e + dCφ + bC(φ+γ) in the yaw column, the
d/b sine and cosine sums in the pitch columns) up to each joint's sign convention.
Eq. (29) also shows a in the thigh and knee entries; with the foot segment held vertical a
cannot enter the Jacobian (its end does not move relative to the ankle), so it is omitted.
The torque map of eq. (31) is T_i = J_iᵀ R_i = (∂p/∂q)ᵀ in the body frame: τ_i = T_i f_i
are the joint torques that balance the ground reaction f_i (up to the sign convention of the
joint torques — the limits ±τ_max are symmetric, so the sign does not matter for them).

Hip positions (not in the text, chosen here): H = (∓0.1, ±0.2, 0) so that in the initial
stance (feet at (∓0.3, ±0.2, −0.243)) each leg stands with the thigh horizontal and the
shank vertical: ρ = e + d = 0.2 m and d sin φ + b sin(φ+γ) = b = 0.2 m = 0.243 − a.  Inverse
kinematics takes the knee-down branch γ ∈ (0, π) (φ + γ measured downward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ProblemError
from ..stance import Contact, Stance, Wrench

__all__ = ["ChenLeg", "ChenQuadruped", "chen_quadruped", "CHEN_FEET0"]

A, B, D, E = 0.043, 0.2, 0.155, 0.045
TAU_MAX = 40.0
#: Foot positions at t = 0 (legs 1..4), Chen §4.
CHEN_FEET0 = np.array([(-0.3, 0.2, -0.243), (0.3, 0.2, -0.243), (-0.3, -0.2, -0.243), (0.3, -0.2, -0.243)])


@dataclass(frozen=True)
class ChenLeg:
    """One leg: hip point, reach direction sign s (−1 rear, +1 front) and link lengths."""

    hip: tuple[float, float, float]
    s: int
    a: float = A
    b: float = B
    d: float = D
    e: float = E
    name: str = ""

    def fk(self, q: ArrayLike) -> np.ndarray:
        """Foot position (body frame) of joint angles q = (ϕ, φ, γ)."""
        phi, th, ga = q
        rho = self.e + self.d * math.cos(th) + self.b * math.cos(th + ga)
        zf = -(self.a + self.d * math.sin(th) + self.b * math.sin(th + ga))
        x_star = np.array([math.cos(phi), math.sin(phi), 0.0])
        return np.asarray(self.hip) + self.s * rho * x_star + np.array([0.0, 0.0, zf])

    def ik(self, p: ArrayLike) -> np.ndarray:
        """Joint angles (ϕ, φ, γ) putting the foot at ``p`` (knee-down branch)."""
        v = np.asarray(p, dtype=float) - np.asarray(self.hip)
        rho = math.hypot(v[0], v[1])
        phi = math.atan2(self.s * v[1], self.s * v[0])
        x = rho - self.e
        z = -v[2] - self.a
        r2 = x * x + z * z
        c = (r2 - self.d ** 2 - self.b ** 2) / (2 * self.d * self.b)
        if not -1.0 <= c <= 1.0 or rho < 1e-9:
            raise ProblemError(
                f"{self.name or 'leg'}: foot position {np.round(p, 4).tolist()} is out of reach "
                f"(planar distance {math.sqrt(r2):.4f} m, the leg reaches {abs(self.d - self.b):.3f}"
                f"–{self.d + self.b:.3f} m); keep the feet within the workspace")
        ga = math.acos(c)
        th = math.atan2(z, x) - math.atan2(self.b * math.sin(ga), self.d + self.b * math.cos(ga))
        return np.array([phi, th, ga])

    def rotation(self, q: ArrayLike) -> np.ndarray:
        """R_i of eq. (30): body → leg frame Σ_si."""
        c, s = math.cos(q[0]), math.sin(q[0])
        return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])

    def jacobian_leg(self, q: ArrayLike) -> np.ndarray:
        """J_i in the leg frame (rows x*, y*, z*; columns ϕ, φ, γ), see module docstring."""
        _, th, ga = q
        s = self.s
        S1, S12 = math.sin(th), math.sin(th + ga)
        C1, C12 = math.cos(th), math.cos(th + ga)
        rho = self.e + self.d * C1 + self.b * C12
        return np.array([
            [0.0, -s * (self.d * S1 + self.b * S12), -s * self.b * S12],
            [s * rho, 0.0, 0.0],
            [0.0, -(self.d * C1 + self.b * C12), -self.b * C12],
        ])

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """∂p/∂q in the body frame (= R_iᵀ J_i)."""
        return self.rotation(q).T @ self.jacobian_leg(q)

    def torque_map(self, p: ArrayLike) -> np.ndarray:
        """T_i = J_iᵀ R_i (eq. 31) at the foot position ``p``: τ = T_i f."""
        q = self.ik(p)
        return self.jacobian_leg(q).T @ self.rotation(q)


class ChenQuadruped:
    """The quadruped of Chen §4: four ChenLegs, τ_max = 40 N·m per joint, legs numbered 1–4."""

    leg_names = ("leg 1", "leg 2", "leg 3", "leg 4")

    def __init__(self, tau_max: float = TAU_MAX):
        self.tau_max = float(tau_max)
        # rear legs 1, 3 at x = −0.1 reaching back, front legs 2, 4 at x = +0.1 reaching forward
        self.legs = tuple(
            ChenLeg(hip=(0.1 * s, y, 0.0), s=s, name=n)
            for (s, y), n in zip([(-1, 0.2), (1, 0.2), (-1, -0.2), (1, -0.2)], self.leg_names)
        )
        self.nominal_feet = CHEN_FEET0.copy()

    def __repr__(self) -> str:
        return "ChenQuadruped(a=0.043, b=0.2, d=0.155, e=0.045, tau_max=%g)" % self.tau_max

    def contact(self, leg: int, position: ArrayLike, mu: float) -> Contact:
        """Level-ground contact of ``leg`` (0-based) at ``position`` with its torque map."""
        L = self.legs[leg]
        return Contact(position, mu=mu, torque_map=L.torque_map(position), tau_max=self.tau_max,
                       name=L.name)

    def stance(self, feet: ArrayLike, mu: float, load: Wrench, legs: Sequence[int] | None = None,
               **kw: Any) -> Stance:
        """A stance with the given legs (default all) at ``feet`` ((4, 3) or per leg)."""
        feet = np.asarray(feet, dtype=float)
        legs = range(len(self.legs)) if legs is None else legs
        return Stance(contacts=[self.contact(i, feet[i], mu) for i in legs], load=load, **kw)


def chen_quadruped(tau_max: float = TAU_MAX) -> ChenQuadruped:
    """Chen et al.'s quadruped (a = 0.043, b = 0.2, d = 0.155, e = 0.045 m, τ_max = 40 N·m)."""
    return ChenQuadruped(tau_max)
