r"""A method as a differentiable JAX function (``socp_cone`` by default): a batch of stances
inside a training loop.

:func:`layer` (by default for ``socp_cone``) maps level-ground stances given as arrays — foot positions (B, m, 3),
friction coefficients (B, m), loads (B, 6) — to the optimal forces (B, m, 3) of ``socp_cone``
(min ½‖G‖² with equilibrium, the exact cone and f_n ≥ 0).  The forward pass is the fast path
(:func:`forcealloc.solve_cycle` on :meth:`forcealloc.StanceBatch.from_arrays`), the backward
pass the vector–Jacobian product of :func:`forcealloc.cycle_sensitivity` (implicit
differentiation of the KKT system of each stance's active set, the batch at once).  Both run on the host through
``jax.pure_callback``, so the function works under ``jax.jit`` and ``jax.grad``; it is not
vmappable beyond its own batch axis.  It computes in float64 whatever the inputs' dtype and
returns theirs: enable ``jax_enable_x64`` for double-precision forces and gradients.

A stance without an optimum (infeasible, or not differentiable where the active set changes)
gives NaN forces and NaN gradients for its row — never a guessed value.

Requires the ``[jax]`` extra (``pip install -e ".[jax]"``).  Checked against ``cvxpylayers``
(its JAX layer, diffcp) on the same problems in ``tests/test_jax.py``.
"""

from __future__ import annotations

import numpy as np

try:
    import jax
except ImportError as exc:  # pragma: no cover - the optional extra
    raise ImportError("forcealloc.jax needs JAX: pip install -e \".[jax]\"") from exc

__all__ = ["layer"]


def _batch(positions, mu, load):
    import forcealloc as fa

    return fa.StanceBatch.from_arrays(np.asarray(positions, dtype=float), np.asarray(mu, dtype=float),
                                      np.asarray(load, dtype=float))


def _forward(method, options, positions, mu, load):
    import forcealloc as fa

    cs = fa.solve_cycle(_batch(positions, mu, load), method, continuity="none", **options)
    F = np.where((cs.status == "optimal")[:, None, None], cs.forces, np.nan)
    return F.astype(np.asarray(positions).dtype)


def _backward(method, options, positions, mu, load, cot):
    """(∂L/∂positions, ∂L/∂mu, ∂L/∂load) for the cotangent ``cot`` = ∂L/∂forces."""
    import forcealloc as fa

    b = _batch(positions, mu, load)
    cs = fa.solve_cycle(b, method, continuity="none", **options)
    d = fa.cycle_sensitivity(b, method, wrt=("load", "positions", "mu"), solution=cs, **options)
    c = np.asarray(cot, dtype=float)
    ok = d.ok                                # the others stay NaN: no optimum, or no derivative
    gP = np.einsum("bij,bijkl->bkl", c, d["positions"])
    gmu = np.einsum("bij,bijk->bk", c, d["mu"])
    gW = np.einsum("bij,bijk->bk", c, d["load"])
    gP[~ok], gmu[~ok], gW[~ok] = np.nan, np.nan, np.nan
    dt = np.asarray(positions).dtype
    return gP.astype(dt), gmu.astype(dt), gW.astype(dt)


def layer(method: str = "socp_cone", **options):
    """A JAX function ``f(positions (B, m, 3), mu (B, m), load (B, 6)) -> forces (B, m, 3)`` of
    ``method`` (one whose answer :func:`forcealloc.sensitivity` differentiates, with unique
    forces: ``MethodSpec.differentiable`` "quadratic", "program" or "formula"), for level
    stances (module docstring).  The backward pass is :func:`forcealloc.cycle_sensitivity`
    over the batch (closed-form KKT pieces, one batched solve, for the quadratic methods).

    Examples
    --------
    >>> import jax, forcealloc as fa
    >>> from forcealloc.jax import layer
    >>> f = layer()                                   # socp_cone
    >>> a = fa.examples.random_arrays(2, feet=4)
    >>> g = jax.grad(lambda W: f(a["positions"], a["mu"], W).sum())(a["load"])
    >>> g.shape
    (2, 6)
    """
    from forcealloc.errors import NotApplicable
    from forcealloc.registry import get_method

    spec = get_method(method)
    if spec.differentiable not in ("quadratic", "program", "formula"):
        raise NotApplicable(f"forcealloc.jax.layer: {spec.name!r} has no unique differentiable forces "
                            "(MethodSpec.differentiable is 'quadratic', 'program' or 'formula' for "
                            "those)")
    opts = dict(options)

    @jax.custom_vjp
    def f(positions, mu, load):
        shape = jax.ShapeDtypeStruct(positions.shape, positions.dtype)
        return jax.pure_callback(lambda P, u, W: _forward(spec.name, opts, P, u, W), shape,
                                 positions, mu, load)

    def fwd(positions, mu, load):
        return f(positions, mu, load), (positions, mu, load)

    def bwd(res, cot):
        positions, mu, load = res
        shapes = tuple(jax.ShapeDtypeStruct(a.shape, positions.dtype) for a in (positions, mu, load))
        return tuple(jax.pure_callback(lambda P, u, W, c: _backward(spec.name, opts, P, u, W, c),
                                       shapes, positions, mu, load, cot))

    f.defvjp(fwd, bwd)
    f.__doc__ = f"Optimal forces (B, m, 3) of {spec.name} for level stances (forcealloc.jax)."
    return f
