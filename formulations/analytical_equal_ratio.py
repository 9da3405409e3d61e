r"""``analytical_equal_ratio`` — the "Analytical Method": every foot at the global ratio.

References: H. Y. Liu, B. C. Wen, "Force distribution for the legs of a quadruped walking
vehicle", J. Robotic Systems 14(1) (1997) 1–8, as described by Chen et al. (2000), §3
(Fig. 5) — building on Gardner, Srinivasan & Waldron (1990): the largest tangential/normal
ratio is smallest when every foot has the global ratio.

Mathematics
-----------
Level ground only.  With the load of the free contacts W̃ = (F̃, M̃) (fixed contacts moved
into the load) the global ratios are k_x = F̃_x / F̃_z and k_y = F̃_y / F̃_z; every foot gets

    f_xi = k_x f_zi,   f_yi = k_y f_zi,                      (Chen eqs. 6 and 9 together)

so the tangential/normal ratio √(k_x² + k_y²) is the same at every foot, and equilibrium
(Chen eq. 1) leaves four equations in the normal forces f_z (the two horizontal force
equations are implied):

    Σ f_zi                          = −F̃_z
    Σ (y_i − z_i k_y) f_zi           = −M̃_x
    Σ (z_i k_x − x_i) f_zi           = −M̃_y
    Σ (x_i k_y − y_i k_x) f_zi       = −M̃_z

solved for f_z by (minimum-norm) least squares — determined for four feet, overdetermined
for three.  The method ignores f_z ≥ 0 and the torque limits: a negative normal force (a
foot pulling on the ground, Chen Fig. 5) is reported through the metrics and the message,
not hidden.  When the four equations have no exact solution (three feet and an M̃_z that is
incompatible with the ratio) the stance is ``infeasible`` for this method;
``extras["least_squares_forces"]`` keeps the least-squares answer and its residual.

Deviation: Liu & Wen derive the ratio for loads without horizontal components (Chen's
criticism); the general k_x, k_y above are Chen's eqs. (6), (9) applied to both axes, which
reduces to their method when F̃_x = F̃_y = 0.  ``objective`` = the common ratio √(k_x²+k_y²).
"""

from __future__ import annotations

import math
import time

import numpy as np

from forcealloc.registry import MethodSpec, RawResult, register

from . import _level

NAME = "analytical_equal_ratio"


def equal_ratio(stance):
    """(kx, ky, fz (m,), residual) of the equal-ratio least-squares solution."""
    free = stance.free
    P = stance.positions[free]
    Wt = stance.reduced_load()
    Fz = Wt[2]
    if abs(Fz) <= 1e-12 * stance.scale():
        return math.nan, math.nan, None, math.inf
    kx, ky = Wt[0] / Fz, Wt[1] / Fz
    x, y, z = P[:, 0], P[:, 1], P[:, 2]
    M = np.vstack([np.ones(len(free)), y - z * ky, z * kx - x, x * ky - y * kx])
    rhs = -np.array([Fz, Wt[3], Wt[4], Wt[5]])
    fz = np.linalg.lstsq(M, rhs, rcond=None)[0]
    return kx, ky, fz, float(np.max(np.abs(M @ fz - rhs)))


def solve(stance, solver, options):
    """The equal-ratio forces of one stance (module docstring)."""
    t0 = time.perf_counter()
    kx, ky, fz, res = equal_ratio(stance)
    if fz is None:
        return RawResult(None, "infeasible", math.nan, "closed-form", message=(
            "the load has no vertical component: the global ratio F_t/F_z is undefined"))
    ft = np.column_stack([kx * fz, ky * fz])
    forces = _level.assemble(stance, ft, fz)
    dt = time.perf_counter() - t0
    extras = {"k_x": kx, "k_y": ky}
    if res > 1e-9 * stance.scale():
        extras["least_squares_forces"] = forces
        extras["least_squares_residual"] = res
        return RawResult(None, "infeasible", math.nan, "closed-form", dt, extras=extras, message=(
            f"no distribution with every foot at the global ratio balances the load "
            f"(least-squares residual {res:.3g}); use a method that lets the ratios differ"))
    return RawResult(forces, "optimal", math.hypot(kx, ky), "closed-form", dt, extras=extras)


def batch(stance_batch, options):
    """Fast path: the equal-ratio least squares for a whole batch of level stances."""
    from forcealloc.batch import BatchResult

    b = stance_batch
    out = BatchResult.empty(b, "closed-form")
    if not b.level or b.m < SPEC.min_contacts:
        return out                                     # the reference path raises / decides
    status, forces, obj = out.status, out.forces, out.objective
    W, P = b.load, b.positions
    Fz = W[:, 2]
    live = np.abs(Fz) > 1e-12 * b.sigma
    Fs = np.where(live, Fz, 1.0)
    kx, ky = W[:, 0] / Fs, W[:, 1] / Fs
    x, y, z = P[..., 0], P[..., 1], P[..., 2]
    M = np.stack([np.ones_like(x), y - z * ky[:, None], z * kx[:, None] - x,
                  x * ky[:, None] - y * kx[:, None]], axis=1)
    rhs = -np.stack([Fz, W[:, 3], W[:, 4], W[:, 5]], axis=1)
    tol = 1e-9 * b.sigma
    fz, res = _level.batch_lstsq(M, rhs, clearly_inconsistent=2.0 * tol)
    ok = live & (res <= tol)
    status[:] = "infeasible"
    status[ok] = "optimal"
    ft = np.stack([kx[:, None] * fz, ky[:, None] * fz], axis=2)
    forces[ok] = _level.batch_assemble(b, ft, fz)[ok]
    obj[ok] = np.hypot(kx, ky)[ok]
    out.message = lambda r: (
        "the load has no vertical component: the global ratio F_t/F_z is undefined" if not live[r]
        else f"no distribution with every foot at the global ratio balances the load "
             f"(least-squares residual {res[r]:.3g}); use a method that lets the ratios differ")
    out.extras = {"k_x": kx, "k_y": ky}
    out.certified = "exact algebra (the equal-ratio least squares has no exact solution)"
    return out


def symbolic(stance, theta, options):
    """The closed form in CasADi symbols of θ (load, positions), for
    :func:`forcealloc.sensitivity`.  The four equations above have rank ≤ 3: with
    d = (k_x, k_y, 1), k_x·row 2 + k_y·row 3 + row 4 = 0 identically (parallel forces have
    a moment perpendicular to them), so they are consistent exactly when the reduced load
    satisfies k_x M̃_x + k_y M̃_y + M̃_z = 0 — the stances where the method is feasible.
    There the answer is the minimum-norm solution of the first three rows,
    f_z = M₃ᵀ(M₃M₃ᵀ)⁻¹ r₃ (what the least squares returns), written here; its derivative with
    respect to the positions is the derivative, and with respect to the load it is the
    derivative along loads that keep the condition (off it the method is infeasible: there
    is no two-sided derivative) — ``Sensitivity.note`` says so."""
    import casadi as ca

    from forcealloc.sensitivity import NotDifferentiable, reduced_load

    free, F = list(stance.free), stance.fixed_forces()
    P = theta["positions"]
    Wt = reduced_load(stance, theta)
    Wf, Wm = Wt[:3], Wt[3:]
    kx, ky = Wf[0] / Wf[2], Wf[1] / Wf[2]
    x, y, z = (ca.vertcat(*[P[i, c] for i in free]) for c in range(3))
    M3 = ca.vertcat(ca.DM.ones(1, len(free)), (y - z * ky).T, (z * kx - x).T)
    P0, Wt0 = stance.positions[free], stance.reduced_load()
    M0 = np.vstack([np.ones(len(free)), P0[:, 1] - P0[:, 2] * Wt0[1] / Wt0[2],
                    P0[:, 2] * Wt0[0] / Wt0[2] - P0[:, 0]])
    sv = np.linalg.svd(M0, compute_uv=False)
    if sv[-1] <= 1e-9 * sv[0]:
        raise NotDifferentiable(f"sensitivity: {NAME}: the feet are collinear along the load's "
                                "line of action (the vertical system has rank < 3)")
    r3 = -ca.vertcat(Wf[2], Wm[0], Wm[1])
    fz = ca.mtimes(M3.T, ca.solve(ca.mtimes(M3, M3.T), r3))
    out, k = [], 0
    for j in range(stance.n):
        if j in free:
            out += [kx * fz[k], ky * fz[k], fz[k]]
            k += 1
        else:
            out += [ca.DM(F[j][a]) for a in range(3)]
    note = ("the load derivative is along loads with k_x M̃_x + k_y M̃_y + M̃_z = 0 (off them "
            "the method is infeasible)")
    return ca.vertcat(*out), ca.sqrt(kx ** 2 + ky ** 2), note


SPEC = register(MethodSpec(
    name=NAME, kind="closed-form", backend="numpy",
    reference="Liu & Wen 1997 (Chen et al. 2000, 'Analytical Method', Fig. 5)",
    friction="none", solve=solve, options={}, level_ground_only=True, min_contacts=3, enforces=(),
    batch=batch, batch_solver="closed-form", confirm_infeasible=None,
    differentiable="formula", symbolic=symbolic,
    summary="every foot at the global ratio F_t/F_z, normal forces by least squares",
))
