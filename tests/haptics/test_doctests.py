"""Every haptics module's usage example runs as written."""
import doctest
import importlib
import pkgutil

import pytest

import haptics

MODULES = ["haptics"] + [m.name for m in pkgutil.walk_packages(haptics.__path__, "haptics.")
                         if not m.name.endswith("__main__")]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    failures, _ = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert failures == 0
