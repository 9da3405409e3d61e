r"""``pseudo_inverse`` — Jung & Baek's pseudo-inverse normal forces.

Reference: K. S. Jung, Y. S. Baek, "Force distribution of a six-legged walking robot with
high constant speed", KSME Int. J. 14(2) (2000), §2.2, eqs. (3)–(4).

Mathematics
-----------
Level ground only.  Tangential forces are taken from ``Stance.tangential`` (the support
legs' driving forces, as in the paper) or, when absent, as the minimum-norm solution of the
horizontal subsystem (F_x, F_y, M_z) (see :mod:`._level`).  The normal forces solve the
vertical subsystem, eq. (3), ``A f_z = w``, in the minimum-norm sense, eq. (4):

    f_z = A⁺ w,    A⁺ = Aᵀ(AAᵀ)⁻¹,    A = [1 … 1; x_1 … x_n; y_1 … y_n].

Nothing keeps f_z ≥ 0 or the feet inside their friction cones: violations are reported by
the metrics (and the message), not prevented — that is the method.  ``objective`` = ½‖f_z‖²,
the quantity the pseudo-inverse minimises.

Deviations: Jung & Baek's w = [W f_T g_T] carries the transfer legs' forces explicitly; here
they are part of the load W (SPEC §2), giving the same equations.  ``numpy.linalg.pinv`` is
used instead of Aᵀ(AAᵀ)⁻¹ so collinear feet (rank-deficient A) give the least-squares
solution, whose equilibrium residual is then reported instead of a division by zero.
Prescribed tangential forces that do not balance (F_x, F_y, M_z) make the stance
``infeasible`` (no normal forces can fix a horizontal imbalance).
"""

from __future__ import annotations

import math
import time

import numpy as np

from forcealloc.registry import MethodSpec, RawResult, register

from . import _level

NAME = "pseudo_inverse"


def unbalanced_message(source, residual):
    """Why prescribed tangential forces that leave (F_x, F_y, M_z) unbalanced are infeasible."""
    return (f"the {source} tangential forces leave the horizontal load (F_x, F_y, M_z) unbalanced "
            f"by {residual:.3g}; normal forces cannot fix that — prescribe balanced tangential "
            "forces or omit Stance.tangential")


def horizontal_check(stance, ft, source):
    """None, or the infeasible RawResult when prescribed tangential forces are unbalanced."""
    res = _level.horizontal_residual(stance, ft)
    tol = 1e-9 * stance.scale()
    if res > tol:
        return RawResult(None, "infeasible", math.nan, "closed-form",
                         message=unbalanced_message(source, res),
                         extras={"certified": "exact (unbalanced tangential forces)"})
    return None


def pseudo_inverse_normals(stance):
    """(ft (m,2), source, A, w, A⁺, f_z = A⁺w) of the free contacts."""
    ft, source = _level.tangential_forces(stance)
    A, w = _level.vertical_system(stance, ft)
    Ap = np.linalg.pinv(A)
    return ft, source, A, w, Ap, Ap @ w


def solve(stance, solver, options):
    t0 = time.perf_counter()
    ft, source, A, w, Ap, fz = pseudo_inverse_normals(stance)
    bad = horizontal_check(stance, ft, source)
    if bad is not None:
        return bad
    forces = _level.assemble(stance, ft, fz)
    return RawResult(forces, "optimal", 0.5 * float(fz @ fz), "closed-form",
                     time.perf_counter() - t0, extras={"tangential": source})


def pinv_batch(batch):
    """(ft, source, A, w, A⁺, f_z = A⁺w, horizontal residual) over a level StanceBatch."""
    ft, source = _level.batch_tangential(batch)
    A, w = _level.batch_vertical_system(batch, ft)
    Ap = _level.batch_pinv(A)
    fz = (Ap @ w[..., None])[..., 0]
    return ft, source, A, w, Ap, fz, _level.batch_horizontal_residual(batch, ft)


def batch(stance_batch, options):
    """Fast path: eqs. (3)–(4) for a whole batch of level stances."""
    from forcealloc.batch import BatchResult

    b = stance_batch
    res = BatchResult.empty(b, "closed-form")
    if not b.level or b.m < SPEC.min_contacts:
        return res                                     # the reference path raises / decides
    status, forces, obj = res.status, res.forces, res.objective
    ft, source, A, w, Ap, fz, hres = pinv_batch(b)
    bad = hres > 1e-9 * b.sigma
    status[:] = np.where(bad, "infeasible", "optimal")
    forces[~bad] = _level.batch_assemble(b, ft, fz)[~bad]
    obj[~bad] = 0.5 * np.sum(fz ** 2, axis=1)[~bad]
    res.message = lambda r: unbalanced_message(source, hres[r])
    res.extras = {"tangential": np.full(b.B, source, dtype=object)}
    return res


SPEC = register(MethodSpec(
    name=NAME, kind="closed-form", backend="numpy",
    reference="Jung & Baek 2000 eqs. (3)-(4)", friction="none", solve=solve,
    options={}, level_ground_only=True, min_contacts=3, enforces=(),
    batch=batch, batch_solver="closed-form", confirm_infeasible=None,
    summary="tangential forces prescribed (or min-norm), normal forces f_z = A⁺w",
))
