"""Running independent jobs in order: inline, on a process pool, or on any given executor
(a Dask ``Client.get_executor()``), with the same results whichever is used."""

from __future__ import annotations

import concurrent.futures as cf
import os
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["cpu_time_s", "map_jobs"]


def map_jobs(fn: Callable[[Any], Any], jobs: Iterable[Any], *,
             executor: cf.Executor | None = None, workers: int | None = 1,
             on_done: Callable[[int, int], None] | None = None) -> list:
    """``[fn(j) for j in jobs]``, in order: on ``executor`` if given, inline for one worker,
    else on a process pool of ``workers`` processes (None: all cores).

    ``on_done(n_done, n_total)`` is called here, in this process, as each result arrives in
    order (for progress); it never changes a result.
    """
    jobs = list(jobs)
    if executor is not None:
        return _collect(executor.map(fn, jobs), len(jobs), on_done)
    if workers == 1:
        return _collect((fn(j) for j in jobs), len(jobs), on_done)
    with cf.ProcessPoolExecutor(max_workers=workers) as ex:
        return _collect(ex.map(fn, jobs), len(jobs), on_done)


def _collect(results: Iterable[Any], n_total: int,
             on_done: Callable[[int, int], None] | None) -> list:
    out = []
    for r in results:
        out.append(r)
        if on_done is not None:
            on_done(len(out), n_total)
    return out


def cpu_time_s() -> float:
    """CPU time of this process and its finished children, s."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system
