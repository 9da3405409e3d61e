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
they are part of the load W (docs/conventions.md), giving the same equations.  ``numpy.linalg.pinv`` is
used instead of Aᵀ(AAᵀ)⁻¹ so collinear feet (rank-deficient A) give the least-squares
solution, whose equilibrium residual is then reported instead of a division by zero.
Prescribed tangential forces that do not balance (F_x, F_y, M_z) make the stance
``infeasible`` (no normal forces can fix a horizontal imbalance).
"""

from __future__ import annotations

import time

import numpy as np

from forcealloc.registry import MethodSpec, RawResult, register

from . import _level
from ._level import horizontal_check, pinv_batch, pseudo_inverse_normals, unbalanced_message

NAME = "pseudo_inverse"


def solve(stance, solver, options):
    """Eqs. (3)–(4) for one stance (module docstring)."""
    t0 = time.perf_counter()
    ft, source, A, w, Ap, fz = pseudo_inverse_normals(stance)
    bad = horizontal_check(stance, ft, source)
    if bad is not None:
        return bad
    forces = _level.assemble(stance, ft, fz)
    return RawResult(forces, "optimal", 0.5 * float(fz @ fz), "closed-form",
                     time.perf_counter() - t0, extras={"tangential": source})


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
    res.certified = "exact algebra (eq. 4: the horizontal subsystem has no solution)"
    return res


def symbolic(stance, theta, options):
    """The closed form in CasADi symbols (:func:`._level.symbolic_forces`), for
    :func:`forcealloc.sensitivity`."""
    return _level.symbolic_forces(stance, theta, options, target=False)


SPEC = register(MethodSpec(
    differentiable="formula", symbolic=symbolic,
    name=NAME, kind="closed-form", backend="numpy",
    reference="Jung & Baek 2000 eqs. (3)-(4)", friction="none", solve=solve,
    options={}, level_ground_only=True, min_contacts=3, enforces=(),
    batch=batch, batch_solver="closed-form", confirm_infeasible=None,
    summary="tangential forces prescribed (or min-norm), normal forces f_z = A⁺w",
))
