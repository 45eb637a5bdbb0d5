"""The docstring examples of the package run and give what they say; the docs name only files
that are in the repository."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import cmcfit

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "cmcfit"


def _has_examples(name: str) -> bool:
    path = SRC / (name.removeprefix("cmcfit").strip(".").replace(".", "/") or "__init__")
    files = [path.with_suffix(".py"), path / "__init__.py"]
    return any(f.is_file() and ">>> " in f.read_text(encoding="utf-8") for f in files)


MODULES = sorted(m.name for m in pkgutil.walk_packages(cmcfit.__path__, "cmcfit.")
                 if m.name != "cmcfit.__main__" and _has_examples(m.name))


def test_some_modules_have_examples():
    assert "cmcfit.api" in MODULES and len(MODULES) >= 3


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0


def test_docstrings_name_only_files_of_the_repository():
    cited = set()
    for path in SRC.rglob("*.py"):
        for ref in re.findall(r"\b((?:docs|benchmarks|tests)/[\w./-]+\.(?:md|py))", path.read_text(
                encoding="utf-8")):
            cited.add((path.relative_to(ROOT).as_posix(), ref.rstrip(".")))
        assert "design.md" not in path.read_text(encoding="utf-8"), path
    missing = sorted((src, ref) for src, ref in cited if not (ROOT / ref).is_file())
    assert not missing


def test_dir_shows_the_public_api():
    assert sorted(dir(cmcfit)) == sorted([*cmcfit.__all__, "__version__"])
    for name in cmcfit.__all__:
        assert getattr(cmcfit, name) is not None
    for name in ("AxisReference", "ConditioningOptions", "SearchOptions", "Weights"):
        assert name in cmcfit.__all__
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        cmcfit.nope  # noqa: B018
