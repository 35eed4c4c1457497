"""The benchmarks' helpers run their usage examples as written (the benchmarks themselves run under `make bench`)."""
import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["bench.real_labels", "bench.calibration"])
def test_docstring_examples_run(name):
    failures, tried = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0
