"""The usage examples in the Configure screen's modules run as written."""
import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["scenes.configure_fields", "scenes.configure_keys", "scenes.configure_outcome_form"])
def test_doctests(name):
    failures, tried = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0
