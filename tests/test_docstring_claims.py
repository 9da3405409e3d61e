"""Numbers the docstrings state (what a reader checks the code against) hold: each is
recomputed here, so a docstring cannot drift from the code it describes."""

from __future__ import annotations

import numpy as np

import forcealloc as fa


def test_chen_fig5_on_level_footholds_is_what_the_examples_docstring_says():
    """The examples docstring quotes the analytical method's minima on level ground."""
    from forcealloc.examples import CHEN_LOADS

    c = fa.gaits.crawl(fa.robots.chen_quadruped(), mu=0.2, load=CHEN_LOADS["fig5"],
                       sequence=[2, 0, 3, 1], stride=0.2, duty_factor=0.8, samples=200,
                       direction=(0.0, 1.0, 0.0), landing_heights=None, blend="delta")
    level = np.nanmin(fa.solve_cycle(c, "analytical_equal_ratio").forces[..., 2], axis=0)
    uneven = np.nanmin(fa.solve_cycle(fa.examples.chen_crawl("fig5"),
                                      "analytical_equal_ratio").forces[..., 2], axis=0)
    np.testing.assert_allclose(level[2:], [-7.15, -7.15], atol=5e-3)
    np.testing.assert_allclose(uneven[2:], [-7.275, -7.15], atol=5e-3)
    assert "−7.15 / −7.15 N instead of −7.275 / −7.15 N" in fa.examples.__doc__



def test_balance_qp_residuals_are_the_ones_its_docstring_states():
    """formulations/balance_qp.py: 0.04–0.11 N on single random level stances, up to 0.30 N
    over Chen's crawl sample by sample, up to 4.2 N chained — its soft equilibrium."""
    from forcealloc.formulations import balance_qp

    doc = balance_qp.__doc__
    assert "0.04–0.11 N" in doc and "0.30 N" in doc and "4.2 N" in doc
    single = [fa.solve(s, "balance_qp") for s in fa.examples.random_sequence(60, seed=3, level=True)]
    res = np.array([s.residual for s in single if s.ok])
    assert len(res) >= 50 and 0.03 <= res.min() and res.max() <= 0.12
    c = fa.examples.chen_crawl("II")
    free = np.nanmax(fa.solve_cycle(c, "balance_qp", continuity="none").residuals)
    chained = np.nanmax(fa.solve_cycle(c, "balance_qp").residuals)
    assert 0.25 <= free <= 0.31 and 4.0 <= chained <= 4.3
