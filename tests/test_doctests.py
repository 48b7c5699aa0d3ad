"""The numpydoc examples in the docstrings run and give what they say."""

import doctest
import importlib

import pytest

MODULES = ["gpcpid.pid", "gpcpid.plant.roll", "gpcpid.reduction", "gpcpid.tuning.gpc",
           "gpcpid.design", "gpcpid.tuning.ziegler_nichols", "gpcpid.lti"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0
