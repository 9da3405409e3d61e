"""The examples in the public functions' docstrings run, and give what they say (the
documentation site shows them: an example that drifts from the code fails here)."""

from __future__ import annotations

import doctest
import importlib

import numpy as np
import pytest

MODULES = ["forcealloc.solve", "forcealloc.friction", "forcealloc.stance", "forcealloc.cycle",
           "forcealloc.metrics", "forcealloc.robots.urdf", "forcealloc.sensitivity.kkt",
           "forcealloc.sensitivity.cycle", "forcealloc.sensitivity.gradients", "forcealloc.jax",
           "forcealloc.friction_models", "forcealloc.conic.dispatch", "forcealloc.statement"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    mod = importlib.import_module(name)
    with np.printoptions(legacy=False):
        res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS,
                              raise_on_error=False, verbose=False)
    assert res.attempted > 0, f"{name} has no examples"
    assert res.failed == 0, f"{res.failed} of {res.attempted} examples in {name} failed (output above)"
