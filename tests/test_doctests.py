"""Every docstring example in the package runs and prints what it says (a stale example
fails here, not in a user's session)."""
from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import torchrl_warmstart

MODULES = sorted(m.name for m in pkgutil.walk_packages(torchrl_warmstart.__path__,
                                                       "torchrl_warmstart."))


@pytest.mark.usefixtures("one_torch_thread")
@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # examples that write files write them here
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in {name} failed"
