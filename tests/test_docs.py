"""The docstring examples of the package run and give what they say."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import cmcfit

MODULES = sorted(m.name for m in pkgutil.walk_packages(cmcfit.__path__, "cmcfit.")
                 if m.name not in ("cmcfit.__main__",))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
