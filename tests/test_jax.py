"""forcealloc.jax against cvxpylayers (its JAX layer, diffcp) on the same problems.

Independent truth: cvxpylayers differentiates the conic program of the same statement
(min ½‖G‖², equilibrium, the exact cone) through diffcp's derivative of the SCS solution map;
forcealloc differentiates the KKT system of the active set.  Forces and the gradients of a
scalar loss with respect to positions, μ and load must agree.
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax", reason="the [jax] extra is not installed")
cvxpylayers_jax = pytest.importorskip("cvxpylayers.jax", reason="cvxpylayers is not installed")

import jax.numpy as jnp  # noqa: E402

import forcealloc as fa  # noqa: E402
from forcealloc.jax import layer  # noqa: E402

socp_cone = layer("socp_cone")

jax.config.update("jax_enable_x64", True)


def _layer(m):
    """cvxpylayers' layer of the same statement (benchmarks/gradients.py states it once)."""
    from forcealloc.benchmarks.gradients import cvxpylayers_socp

    return cvxpylayers_socp(m)


def _stances(B, m, seed, push=4.0, mu=0.5):
    """Random level stances with horizontal loads ×``push``: friction cones active, so the
    gradient with respect to μ is not zero."""
    a = fa.examples.random_arrays(B, feet=m, seed=seed)
    W = a["load"].copy()
    W[:, :2] *= push
    return jnp.asarray(a["positions"]), jnp.asarray(np.full((B, m), mu)), jnp.asarray(W)


@pytest.mark.parametrize("m", [4, 5])
def test_forces_and_gradients_equal_cvxpylayers(m):
    P, mu, W = _stances(4, m, seed=m)
    layer = _layer(m)
    c = jnp.asarray(np.random.default_rng(m).normal(size=(4, m, 3)))

    def ours(P, mu, W):
        return jnp.sum(c * socp_cone(P, mu, W))

    def theirs(P, mu, W):
        (F,) = layer(P, mu, W, solver_args={"eps": 1e-12, "max_iters": 100000})
        return jnp.sum(c * F)

    F_ours = np.asarray(socp_cone(P, mu, W))
    (F_theirs,) = layer(P, mu, W, solver_args={"eps": 1e-12, "max_iters": 100000})
    scale = np.abs(F_ours).max()
    np.testing.assert_allclose(F_ours, np.asarray(F_theirs), atol=1e-5 * scale)
    g_ours = jax.grad(ours, argnums=(0, 1, 2))(P, mu, W)
    g_theirs = jax.grad(theirs, argnums=(0, 1, 2))(P, mu, W)
    assert np.abs(np.asarray(g_ours[1])).max() > 1.0          # cones active: μ matters
    for a, b in zip(g_ours, g_theirs):
        a, b = np.asarray(a), np.asarray(b)
        assert np.abs(a - b).max() <= 1e-4 * np.abs(b).max(), (a, b)   # diffcp: SCS at 1e-12


def test_a_method_without_unique_derivatives_is_refused():
    with pytest.raises(fa.NotApplicable, match="unique"):
        layer("lp_pyramid")
    f = layer("jung_baek_target")             # a closed form differentiates too
    P, mu, W = _stances(2, 4, seed=3, push=1.0)
    assert np.isfinite(np.asarray(jax.grad(lambda W: f(P, mu, W).sum())(W))).all()


def test_it_runs_under_jit_and_marks_an_infeasible_stance_nan():
    P, mu, W = _stances(3, 4, seed=1, push=1.0, mu=0.9)
    mu = mu.at[1].set(0.01)                     # no distribution holds this stance
    f = jax.jit(socp_cone)
    F = np.asarray(f(P, mu, W))
    assert np.isnan(F[1]).all() and np.isfinite(F[[0, 2]]).all()
    g = jax.grad(lambda P: jnp.nansum(socp_cone(P, mu, W) ** 2))(P)
    g = np.asarray(g)
    assert np.isnan(g[1]).all() and np.isfinite(g[[0, 2]]).all()


def test_a_method_with_its_own_problem_as_a_layer():
    """balance_qp (soft equilibrium, the outer pyramid, qpOASES) through the layer: its
    vector–Jacobian product against central differences of its own forward pass."""
    f = layer("balance_qp")
    P, mu, W = _stances(3, 4, seed=5, push=1.0)
    c = np.random.default_rng(1).normal(size=(3, 4, 3))
    g = np.asarray(jax.grad(lambda W: jnp.sum(c * f(P, mu, W)))(W))
    h = 1e-4
    num = np.zeros_like(g)
    for b in range(3):
        for j in range(6):
            e = np.zeros_like(np.asarray(W))
            e[b, j] = h
            num[b, j] = (np.sum(c * np.asarray(f(P, mu, W + e)))
                         - np.sum(c * np.asarray(f(P, mu, W - e)))) / (2 * h)
    assert np.abs(g - num).max() <= 1e-5 * max(np.abs(num).max(), 1.0)
