"""The durable files' usage examples run as written."""
import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["durable", "durable.appender", "durable.atomic", "durable.lock", "durable.syncer"])
def test_docstring_examples_run(name):
    failures, tried = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0
