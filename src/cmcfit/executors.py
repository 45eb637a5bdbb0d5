"""Running independent jobs in order: inline, on a process pool, or on any given executor
(a Dask ``Client.get_executor()``), with the same results whichever is used."""

from __future__ import annotations

import concurrent.futures as cf
import os
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["cpu_time_s", "map_jobs"]


def map_jobs(fn: Callable[[Any], Any], jobs: Iterable[Any], *,
             executor: cf.Executor | None = None, workers: int | None = 1) -> list:
    """``[fn(j) for j in jobs]``, in order: on ``executor`` if given, inline for one worker,
    else on a process pool of ``workers`` processes (None: all cores)."""
    jobs = list(jobs)
    if executor is not None:
        return list(executor.map(fn, jobs))
    if workers == 1:
        return [fn(j) for j in jobs]
    with cf.ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(fn, jobs))


def cpu_time_s() -> float:
    """CPU time of this process and its finished children, s."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system
