r"""How the optimal forces change with the stance: implicit differentiation of the KKT system.

For a method whose answer is the optimum of the shared convex statement (docs/conventions.md:
equilibrium, a friction model, normal bounds, torque limits; the objective ½GᵀQG + pᵀG, or the
friction margin of the LP) — ``MethodSpec.differentiable`` says which — the optimum G*(θ) is a
function of the stance's parameters θ: the load W (6), the contact positions (n, 3), the
friction coefficients μ (n) and the normal bounds fz_min, fz_max (n).  At an optimum where

* the active constraints are linearly independent (LICQ),
* every active inequality has a positive multiplier (strict complementarity), and
* the Hessian of the Lagrangian is positive definite on the tangent space of the active
  constraints (second-order sufficiency),

the active set stays the same near θ and the KKT conditions of the active set

    ∇_G L(G, ν; θ) = 0,   g_act(G; θ) = 0,      L = f(G; θ) + νᵀ g_act(G; θ)

define G*(θ), ν*(θ) implicitly; differentiating them gives one linear solve,

    [ ∇²_GG L   J_actᵀ ] [ ∂G/∂θ ]      [ ∂²L/∂G∂θ ]
    [ J_act     0      ] [ ∂ν/∂θ ]  = − [ ∂g_act/∂θ ],

(the implicit-function theorem for nonlinear programs: A. V. Fiacco, *Introduction to
Sensitivity and Stability Analysis in Nonlinear Programming*, 1983, Thm. 3.2.2), and the
optimal value's gradient is ∂L/∂θ at (G*, ν*) (the envelope theorem).  The statement is written
once in CasADi symbols over G and θ, so every derivative in the system is exact (automatic
differentiation), and the exact friction cone's active rows ‖(t₁·f, t₂·f)‖ − μ n·f = 0 bring
their curvature into ∇²L.

A foot that carries no force sits at the apex of its friction cone, where the cone is not
smooth: it stays unloaded near θ (three equality rows f = 0) when its multiplier lies strictly
inside the dual cone, which is checked.  Where the conditions fail the derivative does not
exist (the active set changes at θ: a one-sided derivative would be a guess) and
:func:`sensitivity` raises :class:`NotDifferentiable` saying which row: a weakly active row
(slack and multiplier both ≈ 0), active rows that depend on each other, an unloaded foot
about to take load.  For the LP the optimum need not be unique; the derivative of the optimal
margin always exists where the multipliers are unique, the forces' only where the optimum is
a non-degenerate vertex — otherwise ``Sensitivity.forces_derivatives`` is None and says why.

Multipliers are recovered from the optimum itself (least squares on the active rows'
stationarity, its residual checked), so any solver's answer can be differentiated.
"""

from __future__ import annotations

from .program import (PARAMETERS, NotDifferentiable, Program, bound_rows, quadratic_expression,
                      reduced_load, shared_forces, shared_program, symbols)
from .kkt import Sensitivity, sensitivity
from .cycle import CycleSensitivity, cycle_sensitivity
from .gradients import RequiredMuGradient, required_mu_gradient, walkable_mu_gradient

__all__ = ["sensitivity", "Sensitivity", "NotDifferentiable", "PARAMETERS",
           "required_mu_gradient", "RequiredMuGradient", "walkable_mu_gradient",
           "cycle_sensitivity", "CycleSensitivity", "Program", "symbols", "shared_forces",
           "reduced_load", "bound_rows", "quadratic_expression", "shared_program"]
