"""Where the compiled kernels are cached, and whether that cache is warm for this machine.

The kernels of :mod:`cmcfit.fitting.kernels` are compiled by numba on first use and cached on
disk. cmcfit puts that cache in a per-user directory keyed by the cmcfit version, the numba and
Python versions and a hash of the kernel source (:func:`kernel_cache_dir`), not beside the source
file: a new checkout or a reinstall of the same version finds the kernels already compiled, and
two versions never overwrite each other's cache.

:func:`cmcfit.fitting.warmup.warmup` compiles every specialization the library calls (what
``cmcfit warmup`` and the set-up command run) and leaves a marker for this machine's CPU in the
cache directory (:func:`mark_warm`). The first kernel call of a process checks the marker
(:func:`ensure_compiled`): when the cache is cold it logs one line, ``compiling the kernels (first
run only, about N s, ...)``, and compiles everything, so that a command never compiles silently and
never compiles twice. This module imports no kernel (the kernels import it).

How long compiling took is recorded per CPU (:func:`mark_warm`, after a warm-up that compiled):
in the warm marker, and in ``compile-<cpu>.json`` in the cache root (``CMCFIT_CACHE_DIR``, the
user cache's ``cmcfit`` folder, or ``NUMBA_CACHE_DIR``), which outlives a version's cache. The
first-run line quotes the last recorded figure of this machine (:func:`compile_notice`), or,
before any compile was timed here, :data:`COMPILE_ESTIMATE_S`, said to be an estimate.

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
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

from cmcfit.names import VERSION

__all__ = [
    "COMPILE_ESTIMATE_S",
    "compile_notice",
    "compiled_here",
    "ensure_compiled",
    "install_cache_locator",
    "is_warm",
    "kernel_cache_dir",
    "kernel_dispatchers",
    "last_compile_seconds",
    "mark_warm",
]

log = logging.getLogger(__name__)

#: Seconds a cold warm-up takes on a 2-core machine (``cmcfit warmup`` in an empty cache, in two
#: processes: 25.6 s with no other load, where the kernels of commit 7d21abc took 72 s on the same
#: machine; 51 s of CPU time, about what one core takes alone, and more on a machine busy with
#: other jobs: ``benchmarks/bench_warmup.py``); what the first-run line quotes, as an estimate,
#: before a compile was timed on this machine.
COMPILE_ESTIMATE_S = 26

_HERE = Path(__file__).resolve().parent
#: The kernels package: numba caches the functions of its modules here.
_KERNELS = _HERE / "kernels"


def _sources() -> list[Path]:
    """Files whose content decides what the kernels compile to: the kernels package, and the
    modules whose constants they read (``names``, ``joint.MODE_BIN``)."""
    return [*sorted(_KERNELS.glob("*.py")), _HERE.parent / "names.py", _HERE.parent / "joint.py"]


def _source_key() -> str:
    h = hashlib.sha256()
    for path in _sources():
        h.update(path.name.encode())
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

    leaf = (f"numba-{numba.__version__}-py{sys.version_info[0]}{sys.version_info[1]}-"
            f"{_source_key()}")
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        return Path(numba_dir) / f"cmcfit-{VERSION}-{leaf}"
    return _user_cache_root() / VERSION / leaf


def install_cache_locator() -> None:
    """Make numba cache the functions of :mod:`cmcfit.fitting.kernels` in
    :func:`kernel_cache_dir` (called by that package before its modules define their kernels).

    The locator answers only for the kernels' source files and only when ``NUMBA_CACHE_DIR`` is
    unset and the directory can be written; otherwise numba's own locators decide.
    """
    from numba.core import caching

    if any(getattr(c, "_cmcfit", False) for c in caching.CacheImpl._locator_classes):
        return
    cache_dir = str(kernel_cache_dir())
    kernels_dir = os.path.normcase(str(_KERNELS))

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

            folder = os.path.dirname(os.path.normcase(os.path.abspath(py_file)))
            if config.CACHE_DIR or folder != kernels_dir:
                return None
            return super().from_function(py_func, py_file)

    caching.CacheImpl._locator_classes.insert(0, _KernelCacheLocator)


def _cpu_key() -> str:
    """This machine's CPU as numba keys its cache entries (name and features), hashed."""
    from numba.core.registry import cpu_target

    magic = repr(cpu_target.target_context.codegen().magic_tuple())
    return hashlib.sha256(magic.encode()).hexdigest()[:12]


def _marker() -> Path:
    """The warm marker of this machine's CPU (numba keys its cache entries by the same tuple)."""
    return kernel_cache_dir() / f"warm-{_cpu_key()}.json"


def _cache_root() -> Path:
    """The folder above every version's cache: ``NUMBA_CACHE_DIR`` when set, else
    ``CMCFIT_CACHE_DIR`` or the user cache's ``cmcfit`` folder."""
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    return Path(numba_dir) if numba_dir else _user_cache_root()


def _compile_record() -> Path:
    """Where the last compile time of this CPU is kept (outlives a version's cache)."""
    return _cache_root() / f"compile-{_cpu_key()}.json"


def is_warm() -> bool:
    """Whether :func:`warmup` has compiled the kernels into the current cache for this CPU."""
    return _marker().is_file()


def compiled_here() -> bool | None:
    """Whether this process compiled a kernel (numba's cache misses of the loaded kernels
    module), or None when the kernels are not imported."""
    if "cmcfit.fitting.kernels" not in sys.modules:
        return None
    return any(sum(f.stats.cache_misses.values()) for f in kernel_dispatchers().values())


def kernel_dispatchers() -> dict:
    """Every compiled function of the loaded kernels package, by name (its modules' numba
    dispatchers; empty when the kernels are not imported)."""
    from numba.core.registry import CPUDispatcher

    out = {}
    for name, module in list(sys.modules.items()):
        if name == "cmcfit.fitting.kernels" or name.startswith("cmcfit.fitting.kernels."):
            out.update({k: f for k, f in vars(module).items() if isinstance(f, CPUDispatcher)})
    return out


def mark_warm(seconds: float, entries: dict[str, float], *, compiled: bool | None = None) -> None:
    """Leave the warm marker of this CPU (what :func:`is_warm` looks for), and, when the warm-up
    compiled, record its ``seconds`` as this machine's compile time (what :func:`compile_notice`
    quotes next time). A read-only cache directory is not an error (numba then compiles lazily,
    as it does anyway).

    Parameters
    ----------
    seconds : float
        Wall time of the warm-up, s.
    entries : dict
        Seconds per kernel entry point.
    compiled : bool, optional
        Whether the warm-up compiled (rather than loaded from the cache); default: whether this
        process compiled any kernel.
    """
    if compiled is None:
        compiled = bool(compiled_here())
    try:
        marker = _marker()
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(json.dumps({"seconds": seconds, "compiled": compiled,
                                      "entries": entries}, indent=1) + "\n", encoding="utf-8")
    except OSError as exc:
        log.debug("could not write the warm marker: %s", exc)
        return
    if compiled:
        record = _compile_record()
        tmp = record.with_name(f".{record.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps({"seconds": round(seconds, 2), "cmcfit_version": VERSION,
                                       "cache": marker.parent.name}, indent=1) + "\n",
                           encoding="utf-8")
            os.replace(tmp, record)  # whole, for a process that reads it at the same time
        except OSError as exc:
            log.debug("could not record the compile time: %s", exc)
            tmp.unlink(missing_ok=True)


def last_compile_seconds() -> float | None:
    """Seconds the last warm-up that compiled took on this machine (any version), or None if
    none was recorded (or the record cannot be read)."""
    try:
        data = json.loads(_compile_record().read_text(encoding="utf-8"))
        seconds = float(data["seconds"])
    except (OSError, ValueError, TypeError, KeyError):
        return None
    return seconds if math.isfinite(seconds) and seconds > 0 else None


def compile_notice() -> str:
    """The first-run line: how long compiling will take, as last measured on this machine, or
    an estimate said to be one."""
    last = last_compile_seconds()
    if last is not None:
        return (f"compiling the kernels (first run only, about {max(round(last), 1)} s, as "
                "last measured on this machine)")
    return (f"compiling the kernels (first run only, about {COMPILE_ESTIMATE_S} s on a 2-core "
            "machine: an estimate, no compile timed on this machine yet)")


_checked = False


def ensure_compiled(compile_all: Callable[[], object]) -> None:
    """On the first kernel call of a process: when the cache is cold, log one line and run
    ``compile_all`` (every specialization), then mark the cache warm; otherwise nothing."""
    global _checked
    if _checked:
        return
    _checked = True
    try:
        cold = not is_warm() and os.access(_writable_parent(kernel_cache_dir()), os.W_OK)
    except OSError:
        return
    if cold:
        # progress, not a warning: the command line prints it at once as a plain line
        log.info("%s", compile_notice(), extra={"cmcfit_now": True})
        compile_all()


def _writable_parent(path: Path) -> Path:
    """The nearest existing ancestor of ``path`` (whether it can be written says whether the
    cache can be made)."""
    while not path.exists() and path.parent != path:
        path = path.parent
    return path
