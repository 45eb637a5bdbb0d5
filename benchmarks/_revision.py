"""The kernels of another git revision, imported beside this checkout's for a same-process
comparison.

:func:`load_kernels` writes the revision's kernels (``git show``) to a folder of the temporary
directory named after the commit and imports them as a module of their own
(``cmcfit_kernels_<commit>``): the package ``src/cmcfit/fitting/kernels/`` (its modules import one
another relatively, so the package works under any name), or, for a revision from before it was
split, the one file ``src/cmcfit/fitting/kernels.py``. They import the rest of the package from
this checkout (``cmcfit.names``, ``cmcfit.fitting.kernel_cache``, ``costs``, ``motion``, ...);
:func:`package_differences` lists the other files of the package that differ between the revision
and this checkout, so that a benchmark can say whether the comparison is of the kernels alone.
numba caches the revision's kernels beside those files (its own default), so a second run loads
them.
"""

from __future__ import annotations

import contextlib
import importlib.util
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

#: The repository of this checkout.
REPO = Path(__file__).resolve().parent.parent
KERNELS = "src/cmcfit/fitting/kernels.py"
#: The kernels package (since the split of kernels.py).
KERNELS_PACKAGE = "src/cmcfit/fitting/kernels/"


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(REPO), *args], check=True, capture_output=True,
                          text=True).stdout


def commit_of(rev: str) -> str:
    """The full commit hash of ``rev``."""
    return _git("rev-parse", "--verify", f"{rev}^{{commit}}").strip()


def package_differences(rev: str) -> list[str]:
    """Files of ``src/cmcfit`` other than the kernels that differ between ``rev`` and the
    working tree."""
    out = _git("diff", "--name-only", commit_of(rev), "--", "src/cmcfit")
    return [p for p in out.split() if p != KERNELS and not p.startswith(KERNELS_PACKAGE)]


def _write_if_changed(path: Path, source: str) -> None:
    if not path.exists() or path.read_text() != source:  # unchanged: numba's cache stays valid
        path.write_text(source)


def load_kernels(rev: str) -> ModuleType:
    """Import the kernels module of ``rev`` as ``cmcfit_kernels_<commit>`` (see the module
    docstring); once per process."""
    commit = commit_of(rev)
    name = f"cmcfit_kernels_{commit[:12]}"
    if name in sys.modules:
        return sys.modules[name]
    folder = Path(tempfile.gettempdir()) / f"cmcfit-kernels-{commit[:12]}"
    folder.mkdir(exist_ok=True)
    files = [p for p in _git("ls-tree", "--name-only", commit, KERNELS_PACKAGE).split()
             if p.endswith(".py")]
    if files:  # the package: its modules into folder/name/
        (folder / name).mkdir(exist_ok=True)
        for p in files:
            _write_if_changed(folder / name / Path(p).name, _git("show", f"{commit}:{p}"))
        path = folder / name / "__init__.py"
        spec = importlib.util.spec_from_file_location(
            name, path, submodule_search_locations=[str(folder / name)])
    else:
        path = folder / f"{name}.py"
        _write_if_changed(path, _git("show", f"{commit}:{KERNELS}"))
        spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@contextlib.contextmanager
def kernels_as(module: ModuleType) -> Iterator[None]:
    """Within the block, ``from cmcfit.fitting.kernels import ...`` inside a function (as the
    searches import the kernels) gets ``module``."""
    import cmcfit.fitting

    key = "cmcfit.fitting.kernels"
    saved = sys.modules[key]
    saved_attr = getattr(cmcfit.fitting, "kernels", None)
    sys.modules[key] = module
    cmcfit.fitting.kernels = module  # type: ignore[attr-defined]
    try:
        yield
    finally:
        sys.modules[key] = saved
        if saved_attr is not None:
            cmcfit.fitting.kernels = saved_attr  # type: ignore[attr-defined]
