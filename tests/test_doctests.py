"""The numpydoc examples in the docstrings run and give what they say."""

import doctest
import importlib

import pytest

MODULES = ["gpcpid.control.pid", "gpcpid.plant.roll", "gpcpid.lti.reduction", "gpcpid.gpc.law",
           "gpcpid.gpc.channel", "gpcpid.gpc.autopilot", "gpcpid.tuning.ziegler_nichols",
           "gpcpid.lti.convert"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0
