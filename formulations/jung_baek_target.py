r"""``jung_baek_target`` — Jung & Baek's target-vector normal forces.

Reference: K. S. Jung, Y. S. Baek (2000), §4.1, eqs. (5)–(6).

Mathematics
-----------
Level ground only; tangential forces as in ``pseudo_inverse``.  Among all solutions of the
vertical subsystem A f_z = w (eq. 3) take the one nearest a target vector p, eq. (5):

    f_z = A⁺w + (I − A⁺A) p,                           (5)
    p   = α F_act + (1 − α) A⁺w,   α + β = 1,           (6)

so that the normal forces "trace the actuator forces" of the support legs.  F_act,i is
leg i's tangential demand ‖f_t,i‖ (its driving force).  ``objective`` = ½‖f_z − p‖², what
eq. (5) minimises.  With α = 0, p = A⁺w lies in the row space of A and the result equals the
pseudo-inverse solution.

Deviations and interpretations: (i) the text prints eq. (5) as A⁺w + [I − AᵀA]p; the
null-space projector is I − A⁺A (as in eq. (7) of the same paper), which is what is used.
(ii) "with the norm of the pseudo-inverse solution kept constantly": with ``normalize=True``
(default) F_act is rescaled to ‖A⁺w‖ before mixing, so α weighs directions of equal size;
``normalize=False`` uses the demands in newtons.  (iii) F_act uses the tangential magnitude
(the paper's legs drive along x only, where it is |f_x|).

Options: ``alpha`` (default 0.5, in [0, 1]), ``normalize`` (default True).
"""

from __future__ import annotations

import time

import numpy as np

from forcealloc.registry import MethodSpec, RawResult, register

from . import _level
from ._level import batch_target_normals, horizontal_check, target_normals, unbalanced_message

NAME = "jung_baek_target"


def solve(stance, solver, options):
    """Eqs. (5)–(6) for one stance (module docstring)."""
    t0 = time.perf_counter()
    ft, source, A, w, fz, p, F_act = target_normals(stance, options)
    bad = horizontal_check(stance, ft, source)
    if bad is not None:
        return bad
    forces = _level.assemble(stance, ft, fz)
    d = fz - p
    return RawResult(forces, "optimal", 0.5 * float(d @ d), "closed-form", time.perf_counter() - t0,
                     extras={"tangential": source, "target": p, "F_act": F_act})


def batch(stance_batch, options):
    """Fast path: eqs. (5)–(6) for a whole batch of level stances."""
    from forcealloc.batch import BatchResult

    b = stance_batch
    res = BatchResult.empty(b, "closed-form")
    if not b.level or b.m < SPEC.min_contacts:
        return res                                     # the reference path raises / decides
    status, forces, obj = res.status, res.forces, res.objective
    ft, source, A, w, fz, p, F_act, hres = batch_target_normals(b, options)
    bad = hres > 1e-9 * b.sigma
    status[:] = np.where(bad, "infeasible", "optimal")
    forces[~bad] = _level.batch_assemble(b, ft, fz)[~bad]
    obj[~bad] = 0.5 * np.sum((fz - p) ** 2, axis=1)[~bad]
    res.message = lambda r: unbalanced_message(source, hres[r])
    res.extras = {"tangential": np.full(b.B, source, dtype=object), "target": p, "F_act": F_act}
    res.certified = "exact algebra (eq. 4: the horizontal subsystem has no solution)"
    return res


def symbolic(stance, theta, options):
    """The closed form in CasADi symbols (:func:`._level.symbolic_forces`), for
    :func:`forcealloc.sensitivity`."""
    return _level.symbolic_forces(stance, theta, options, target=True)


SPEC = register(MethodSpec(
    differentiable="formula", symbolic=symbolic,
    name=NAME, kind="closed-form", backend="numpy",
    reference="Jung & Baek 2000 eqs. (5)-(6)", friction="none", solve=solve,
    options={"alpha": "weight of the actuator forces in the target (default 0.5)",
             "normalize": "scale F_act to the norm of A⁺w before mixing (default True)"},
    level_ground_only=True, min_contacts=3, enforces=(),
    batch=batch, batch_solver="closed-form", confirm_infeasible=None, batch_options=("alpha", "normalize"),
    summary="f_z = A⁺w + (I − A⁺A)p with target p = αF_act + (1−α)A⁺w",
))
