"""Compile the kernels once, into a cache that later processes, installs and checkouts reuse.

The kernels of :mod:`cmcfit.fitting.kernels` are compiled by numba on first use and cached on
disk. cmcfit puts that cache in a per-user directory keyed by the cmcfit version, the numba and
Python versions and a hash of the kernel source (:func:`kernel_cache_dir`), not beside the source
file: a new checkout or a reinstall of the same version finds the kernels already compiled, and
two versions never overwrite each other's cache.

:func:`warmup` compiles every specialization the library calls (what ``cmcfit warmup`` and the
set-up command run) and leaves a marker for this machine's CPU in the cache directory. The first
kernel call of a process checks the marker (:func:`ensure_compiled`): when the cache is cold it
logs one line, ``compiling the kernels (first run only, about N s)``, and runs :func:`warmup`, so
that a command never compiles silently and never compiles twice.

Where the cache lives:

- ``CMCFIT_CACHE_DIR`` if set, else the user cache directory (``$XDG_CACHE_HOME`` or
  ``~/.cache`` on Linux, ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows), then
  ``cmcfit/<version>/numba-<numba version>-py<major><minor>-<source hash>``;
- when ``NUMBA_CACHE_DIR`` is set, numba's own rule (that directory) wins;
- when the directory cannot be written, numba's default (``__pycache__`` beside the source) and
  no marker: the kernels then compile lazily as numba does.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "COMPILE_ESTIMATE_S",
    "WarmupReport",
    "ensure_compiled",
    "install_cache_locator",
    "is_warm",
    "kernel_cache_dir",
    "warmup",
]

log = logging.getLogger(__name__)

#: Seconds :func:`warmup` takes on a cold cache (2-core machine, measured with
#: ``cmcfit warmup``); the figure the first-run line quotes.
COMPILE_ESTIMATE_S = 25

_HERE = Path(__file__).resolve().parent
_KERNELS = _HERE / "kernels.py"
#: Files whose content decides what the kernels compile to (the kernels read constants of names).
_SOURCES = (_KERNELS, _HERE.parent / "names.py")


def _source_key() -> str:
    h = hashlib.sha256()
    for path in _SOURCES:
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _user_cache_root() -> Path:
    env = os.environ.get("CMCFIT_CACHE_DIR")
    if env:
        return Path(env)
    home = Path.home()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or home / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = home / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or home / ".cache")
    return base / "cmcfit"


def kernel_cache_dir() -> Path:
    """The directory the compiled kernels (and the warm marker) live in.

    ``NUMBA_CACHE_DIR`` when set (numba then places the kernels there itself), else
    ``<user cache>/cmcfit/<version>/numba-<numba>-py<major><minor>-<hash of the kernel source>``
    (see the module docstring).
    """
    import numba

    from cmcfit import __version__

    leaf = (f"numba-{numba.__version__}-py{sys.version_info[0]}{sys.version_info[1]}-"
            f"{_source_key()}")
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        return Path(numba_dir) / f"cmcfit-{__version__}-{leaf}"
    return _user_cache_root() / __version__ / leaf


def install_cache_locator() -> None:
    """Make numba cache the functions of :mod:`cmcfit.fitting.kernels` in
    :func:`kernel_cache_dir` (called by that module before it defines its kernels).

    The locator answers only for the kernels' source file and only when ``NUMBA_CACHE_DIR`` is
    unset and the directory can be written; otherwise numba's own locators decide.
    """
    from numba.core import caching

    if any(getattr(c, "_cmcfit", False) for c in caching.CacheImpl._locator_classes):
        return
    cache_dir = str(kernel_cache_dir())
    kernels_file = os.path.normcase(str(_KERNELS))

    class _KernelCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        _cmcfit = True

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = cache_dir

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            from numba.core import config

            if config.CACHE_DIR or os.path.normcase(os.path.abspath(py_file)) != kernels_file:
                return None
            return super().from_function(py_func, py_file)

    caching.CacheImpl._locator_classes.insert(0, _KernelCacheLocator)


def _marker() -> Path:
    """The warm marker of this machine's CPU (numba keys its cache entries by the same tuple)."""
    from numba.core.registry import cpu_target

    magic = repr(cpu_target.target_context.codegen().magic_tuple())
    return kernel_cache_dir() / f"warm-{hashlib.sha256(magic.encode()).hexdigest()[:12]}.json"


def is_warm() -> bool:
    """Whether :func:`warmup` has compiled the kernels into the current cache for this CPU."""
    return _marker().is_file()


@dataclass(frozen=True)
class WarmupReport:
    """What :func:`warmup` did.

    Attributes
    ----------
    seconds : float
        Wall time of the whole warm-up, seconds.
    entries : dict
        Seconds per kernel entry point (compiled or loaded from the cache).
    was_warm : bool
        The marker was there before (the kernels were only loaded).
    cache_dir : Path
    """

    seconds: float
    entries: dict[str, float]
    was_warm: bool
    cache_dir: Path


def _tiny_motion():
    import numpy as np

    from cmcfit.fitting.motion import RelativeMotion

    k = np.arange(60.0)
    a = 0.02 * k
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((60, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    p = np.stack([np.stack([c, s, 0 * k], -1) * (10.0 + i) for i in range(3)], axis=1)
    return RelativeMotion.from_arrays(R, p + np.array([1.0, 2.0, 3.0]))


def warmup() -> WarmupReport:
    """Compile (or load from the cache) every kernel specialization the library calls, and
    mark the cache warm for this CPU.

    Returns
    -------
    WarmupReport
    """
    import numpy as np

    from cmcfit.fitting import kernels
    from cmcfit.fitting.costs import Admissible, Weights

    global _checked
    _checked = True  # the calls below must not start a second warm-up
    was_warm = is_warm()
    m = _tiny_motion()
    sub = m.subsample(30)
    w = Weights()
    eye = np.eye(3)
    tilts = np.array([[0.1, 0.2, 0.3, 0.4], [0.0, 0.0, 0.0, 0.0]])
    axes = np.array([[0.1, 0.2, 0.97, 0.3, -0.1, 0.9]])
    calls = {
        "batch_tilt_costs": lambda: [
            kernels.TiltObjective(mm, eye, eye, w, method, adm, literal=lit).batch(tilts)
            for mm in (m, sub) for method in kernels.METHOD_CODES
            for adm in (None, Admissible()) for lit in (False, True)],
        "batch_costs": lambda: [kernels.costs_of(m, axes, w, method, arc=arc)
                                for method in kernels.METHOD_CODES for arc in (False, True)],
        "single_cost": lambda: [kernels.cost_terms(m, axes[0, :3], axes[0, 3:], w,
                                                   two_dof=t, arc=a)
                                for t in (False, True) for a in (False, True)],
        "batch_robust_tilt_costs": lambda: [
            kernels.RobustTiltKernel(mm, eye, eye, w, adm).batch(tilts)
            for mm in (m, sub) for adm in (None, Admissible())],
        "single_robust_cost": lambda: kernels.robust_cost_terms(m, axes[0, :3], axes[0, 3:], w),
    }
    t0 = time.perf_counter()
    entries = {}
    for name, call in calls.items():
        t = time.perf_counter()
        call()
        entries[name] = time.perf_counter() - t
    seconds = time.perf_counter() - t0
    try:
        marker = _marker()
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(json.dumps({"seconds": seconds, "entries": entries}, indent=1) + "\n",
                          encoding="utf-8")
    except OSError as exc:  # a read-only cache: numba then compiles lazily, as it does anyway
        log.debug("could not write the warm marker: %s", exc)
    return WarmupReport(seconds=seconds, entries=entries, was_warm=was_warm,
                        cache_dir=kernel_cache_dir())


_checked = False


def ensure_compiled() -> None:
    """On the first kernel call of a process: when the cache is cold, log one line and
    :func:`warmup` (so that the kernels compile once, with notice); otherwise nothing."""
    global _checked
    if _checked:
        return
    _checked = True
    try:
        cold = not is_warm() and os.access(_writable_parent(kernel_cache_dir()), os.W_OK)
    except OSError:
        return
    if cold:
        log.warning("compiling the kernels (first run only, about %d s)", COMPILE_ESTIMATE_S,
                    extra={"cmcfit_now": True})
        warmup()


def _writable_parent(path: Path) -> Path:
    """The nearest existing ancestor of ``path`` (whether it can be written says whether the
    cache can be made)."""
    while not path.exists() and path.parent != path:
        path = path.parent
    return path
