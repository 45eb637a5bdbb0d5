"""Compile the kernels once (``cmcfit warmup``), into the cache of
:mod:`cmcfit.fitting.kernel_cache` that later processes, installs and checkouts of the same
version reuse."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from cmcfit.fitting import kernel_cache

__all__ = ["WarmupReport", "warmup"]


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
        The marker was there before.
    cache_dir : Path
    compiled : bool
        Some kernel was compiled (else all were loaded from the cache); then ``seconds`` is
        recorded as this machine's compile time, which the first-run line quotes
        (:func:`cmcfit.fitting.kernel_cache.compile_notice`).
    """

    seconds: float
    entries: dict[str, float]
    was_warm: bool
    cache_dir: Path
    compiled: bool = False


def warmup() -> WarmupReport:
    """Compile (or load from the cache) every kernel specialization the library calls, mark
    the cache warm for this CPU and, if it compiled, record how long it took.

    Returns
    -------
    WarmupReport
    """
    from cmcfit.fitting import kernels

    kernel_cache._checked = True  # the calls below must not start a second warm-up
    was_warm = kernel_cache.is_warm()
    t0 = time.perf_counter()
    entries = kernels.compile_all()
    seconds = time.perf_counter() - t0
    compiled = bool(kernel_cache.compiled_here())
    kernel_cache.mark_warm(seconds, entries, compiled=compiled)
    return WarmupReport(seconds=seconds, entries=entries, was_warm=was_warm,
                        cache_dir=kernel_cache.kernel_cache_dir(), compiled=compiled)
