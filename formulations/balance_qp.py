r"""``balance_qp`` — the MIT Cheetah balance controller: soft equilibrium in a QP (CasADi).

References: M. Focchi, A. del Prete, I. Havoutis, R. Featherstone, D. G. Caldwell,
C. Semini, "High-slope terrain locomotion for torque-controlled quadruped robots",
Autonomous Robots 41 (2017), eqs. (5)–(6); G. Bledt, M. J. Powell, B. Katz, J. Di Carlo,
P. M. Wensing, S. Kim, "MIT Cheetah 3" (IROS 2018); Cheetah-Software's
``BalanceController`` (the QP as implemented there, solved by qpOASES).

Mathematics
-----------
Over G = [f_1; …; f_m] (the free contacts; fixed ones moved into the load, Chen eq. 14):

    minimise    (A G + W̃)ᵀ S (A G + W̃) + ε ‖G‖²  +  α ‖G − G_prev‖²
                └──── Focchi eq. 5 (ε: its force regulariser) ────┘  └ Cheetah-Software ┘
    subject to  |t_kᵢ·fᵢ| ≤ μᵢ nᵢ·fᵢ,  k = 1, 2                          (Focchi eq. 6)
                fz_minᵢ ≤ nᵢ·fᵢ ≤ fz_maxᵢ

The wrench-tracking and regularisation terms are Focchi et al.'s eq. (5); the continuity term
α‖G − G_prev‖² is not in the paper — it is the ``BalanceController``'s (Cheetah-Software),
which keeps the last solution's forces as ``x_prev``.

A is Chen's grasp matrix (eq. 1, the same A as every method here), W̃ the reduced load,
S = diag(S) the six wrench weights.  Equilibrium is *soft*: a wrench that cannot be balanced
inside the friction pyramid is tracked as well as possible; the status stays ``optimal`` and
the wrench residual ‖A G + W‖∞ is reported (``Solution.residual``, the message, ``compare``'s
``residual_max``).  Even a balanceable load is matched only up to the ε and α trade-off, of
order (ε‖G‖ + α‖G − G_prev‖)/λ_min(AAᵀ).  Measured with the defaults (S = 1, ε = 10⁻³,
α = 0.1): 0.04–0.11 N on single random level stances of 150–300 N, up to 0.30 N over Chen's
crawl (250 N) solved sample by sample, and up to 4.2 N on that crawl and 21 N on Jung–Baek's
wave (674 N) when the samples are chained (``solve_cycle``'s default: the α term pulls each
sample towards the previous one's forces).

Deviations and choices, stated:

* the friction pyramid is the **outer** one its source uses (faces |f_t,k| ≤ μ f_n, corners
  outside the Coulomb cone): forces may need up to √2 μ on the exact cone; ``violations``
  and ``required_mu`` in the comparison table measure them on the exact cone, as for every
  method;
* G_prev is ``Stance.previous`` (one stance) or the previous sample's forces
  (``solve_cycle``, legs that were swinging carry zero force); without one the α term is
  absent (α‖G − G‖² with G_prev = G* of the same stance changes nothing either);
* torque limits are not part of the source's QP: they are reported, not enforced;
* Cheetah-Software writes the load in the body's CoM frame with its own weight layout; here
  W is the load on the body in the stance's frame (docs/conventions.md), so S weights the
  rows (F_x, F_y, F_z, M_x, M_y, M_z);
* solved in σ-scaled forces (the objective divided by σ², the same minimiser).

Options: ``S`` (six weights ≥ 0, default ones), ``alpha`` (≥ 0, default 0.1), ``eps``
(≥ 0, default 1e-3), ``solver_options`` (dict, passed to the CasADi plugin).  Solvers:
``QPOASES`` (default, the source's), ``DAQP``, ``OSQP``, ``QRQP`` (CasADi's own active-set
QP, the one :func:`forcealloc.codegen` compiles).
"""

from __future__ import annotations

import math

import numpy as np

from forcealloc.batch import BatchResult
from forcealloc.errors import ProblemError
from forcealloc.registry import MethodSpec, register
from forcealloc.stance import why_not_real, real_array

from . import _casadi as K
from ._casadi_method import CasadiMethod

NAME = "balance_qp"
SOLVERS = ("QPOASES", "DAQP", "OSQP", "QRQP")
STATEMENT = K.Statement(friction="outer_pyramid", objective="balance", equilibrium="soft")


def weights(options) -> dict:
    """The checked S, alpha, eps options."""
    S = real_array(options.get("S", np.ones(6)), "option S", what=NAME)
    if S.shape == ():
        S = np.full(6, float(S))
    if S.shape != (6,) or not np.all(np.isfinite(S)) or np.any(S < 0):
        raise ProblemError(f"{NAME}: option S must be six finite weights ≥ 0 (F_x, F_y, F_z, "
                           f"M_x, M_y, M_z), got {options.get('S')!r:.80}")
    out = {"S": S}
    for name, default in (("alpha", 0.1), ("eps", 1e-3)):
        v = options.get(name, default)
        v = float(v) if not why_not_real(v) else math.nan       # no booleans, text, complex
        if not (math.isfinite(v) and v >= 0):
            raise ProblemError(f"{NAME}: option {name} must be a finite number ≥ 0, got "
                               f"{options.get(name)!r:.60}")
        out[name] = v
    if not (S.any() or out["eps"] > 0 or out["alpha"] > 0):
        raise ProblemError(f"{NAME}: S = 0 with eps = alpha = 0 leaves nothing to minimise; give "
                           "S > 0 or eps > 0")
    return out


METHOD = CasadiMethod(NAME, STATEMENT, SOLVERS, "QPOASES", weights, torque=False)


def solve(stance, solver, options):
    """The balance QP of one stance (module docstring)."""
    return METHOD.solve(stance, solver, options)


def batch(stance_batch, options) -> BatchResult:
    """A batch in one CasADi ``Function.map`` call, each stance with its own ``Stance.previous``."""
    return METHOD.batch(stance_batch, options)


def batch_chain(groups, support, contact_leg, options):
    """A chained cycle in one CasADi ``Function.mapaccum`` call (one slot per leg)."""
    return METHOD.batch_chain(groups, support, contact_leg, options)


def confirm(stance, options) -> str:
    """Exact feasibility of the constraints (the pyramid and the normal bounds alone, no
    equilibrium): a contact with fz_max < max(fz_min, 0) has no admissible force."""
    bad = [i for i in stance.free
           if stance.contacts[i].fz_max < max(stance.contacts[i].fz_min, 0.0)]
    return "infeasible" if bad else "feasible"


def codegen(contacts, directory, name, options):
    """C source for ``contacts`` free contacts (:func:`forcealloc.codegen`), solved by
    CasADi's ``qrqp``."""
    return METHOD.codegen(contacts, directory, name, options, "QRQP")


SPEC = register(MethodSpec(
    name=NAME, kind="QP", backend="casadi",
    reference="Focchi et al. 2017 eqs. (5)-(6); MIT Cheetah BalanceController",
    friction="outer_pyramid", solve=solve, default_solver="QPOASES", solvers=SOLVERS,
    options={"S": "six wrench weights (F_x, F_y, F_z, M_x, M_y, M_z), default ones",
             "alpha": "weight of ‖G − G_prev‖² (default 0.1)",
             "eps": "weight of ‖G‖² (default 1e-3)",
             "solver_options": "dict of CasADi plugin options"},
    enforces=("friction", "normal_min", "normal_max"),
    batch=batch, batch_solver="QPOASES", batch_options=("S", "alpha", "eps", "solver_options"),
    batch_chain=batch_chain, previous="always", equilibrium="soft", confirm_infeasible=confirm,
    codegen=codegen,
    differentiable="program", symbolic=METHOD.program,
    summary="min ‖AG + W‖²_S + α‖G − G_prev‖² + ε‖G‖² in the outer pyramid (soft equilibrium)",
))

__all__ = ["solve", "batch", "batch_chain", "SPEC", "weights"]
