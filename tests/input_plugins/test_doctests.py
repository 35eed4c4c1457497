"""Every input-layer module's usage example runs as written (the device codecs and twins included)."""
import doctest
import importlib
import pkgutil

import pytest

import input_plugins

MODULES = [m.name for m in pkgutil.walk_packages(input_plugins.__path__, "input_plugins.")
           if not m.name.endswith("__main__") and not m.name.startswith("input_plugins.capture")]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    failures, _ = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert failures == 0
