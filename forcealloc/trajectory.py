"""Fifth-order polynomial trajectories for swing feet (Jung & Baek §3.1).

A quintic q(τ) on [0, T] is fixed by position, velocity and acceleration at both ends, which
is what a swing foot needs: it leaves the ground moving with it and lands without impact
(zero vertical velocity at touch-down, Jung & Baek's reason for the 5th order).

:func:`swing` builds a foot's whole swing in the *world* frame (horizontal quintic from the
lift-off to the touch-down point with zero velocity and acceleration at both ends, i.e. the
foot is at rest on the ground at both instants; vertical motion as two quintics, up to the
apex and down to the landing height, each with zero velocity and acceleration at its ends)
and returns position, velocity and acceleration.  Gaits convert them to the body frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["quintic", "quintic_eval", "swing"]


def quintic(p0: ArrayLike, v0: ArrayLike, a0: ArrayLike, p1: ArrayLike, v1: ArrayLike,
            a1: ArrayLike, T: float) -> np.ndarray:
    """Coefficients c[0..5] (ascending powers of t) of the quintic with the given boundary
    position/velocity/acceleration at t = 0 and t = T (arrays broadcast: shape (..., 6))."""
    p0, v0, a0, p1, v1, a1 = (np.asarray(v, dtype=float) for v in (p0, v0, a0, p1, v1, a1))
    T = float(T)
    c0, c1, c2 = p0, v0, 0.5 * a0
    h = p1 - p0 - v0 * T - 0.5 * a0 * T ** 2
    dv = v1 - v0 - a0 * T
    da = a1 - a0
    c3 = (20 * h - 8 * dv * T + da * T ** 2) / (2 * T ** 3)
    c4 = (-30 * h + 14 * dv * T - 2 * da * T ** 2) / (2 * T ** 4)
    c5 = (12 * h - 6 * dv * T + da * T ** 2) / (2 * T ** 5)
    return np.stack(np.broadcast_arrays(c0, c1, c2, c3, c4, c5), axis=-1)


def quintic_eval(c: np.ndarray, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position, velocity, acceleration) of coefficients ``c`` (..., 6) at times ``t``."""
    t = np.asarray(t, dtype=float)
    c = np.asarray(c, dtype=float)
    pw = np.stack([np.ones_like(t), t, t ** 2, t ** 3, t ** 4, t ** 5], axis=-1)
    dp = np.stack([np.zeros_like(t), np.ones_like(t), 2 * t, 3 * t ** 2, 4 * t ** 3, 5 * t ** 4], axis=-1)
    ddp = np.stack([np.zeros_like(t), np.zeros_like(t), 2 * np.ones_like(t), 6 * t, 12 * t ** 2,
                    20 * t ** 3], axis=-1)
    return (pw * c).sum(-1), (dp * c).sum(-1), (ddp * c).sum(-1)


def swing(start: ArrayLike, end: ArrayLike, duration: float, t: ArrayLike, *,
          height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-frame swing from ``start`` to ``end`` (3-vectors) over ``duration``, sampled at
    times ``t`` ∈ [0, duration] since lift-off; returns (p, v, a) each (len(t), 3).

    Horizontal: one quintic per axis, at rest at both ends.  Vertical: up to
    max(start_z, end_z) + height at mid-swing, then down, two quintics with zero velocity and
    acceleration at lift-off, apex and touch-down.
    """
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    z = np.zeros(2)
    ch = quintic(start[:2], z, z, end[:2], z, z, duration)        # (2, 6)
    p = np.zeros((len(t), 3))
    v = np.zeros((len(t), 3))
    a = np.zeros((len(t), 3))
    for k in range(2):
        p[:, k], v[:, k], a[:, k] = quintic_eval(ch[k], t)
    half = 0.5 * duration
    apex = max(start[2], end[2]) + height
    up = quintic(start[2], 0, 0, apex, 0, 0, half)
    down = quintic(apex, 0, 0, end[2], 0, 0, half)
    first = t < half
    p1, v1, a1 = quintic_eval(up, t)
    p2, v2, a2 = quintic_eval(down, t - half)
    p[:, 2] = np.where(first, p1, p2)
    v[:, 2] = np.where(first, v1, v2)
    a[:, 2] = np.where(first, a1, a2)
    return p, v, a
