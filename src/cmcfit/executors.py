"""Running independent jobs: inline, on a process pool, or on any given executor (a Dask
``Client.get_executor()``), with the same results whichever is used.

:func:`open_executor` opens the executor of a study (a local pool whose workers end with this
process, or a Dask cluster's); the study, its report and the demo pass one open executor from
step to step, so that their jobs run on the same workers. :func:`map_jobs` runs a list of jobs
on an executor (or inline, or on a pool of its own) and returns the results in order.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any

from cmcfit.errors import InputError

__all__ = ["InlineExecutor", "cpu_time_s", "map_jobs", "open_executor", "pool_or_inline"]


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


# ------------------------------------------------------------------------------ executors


class InlineExecutor(cf.Executor):
    """An executor that runs each job at once, in this process, when it is submitted (an
    exception propagates from ``submit``): the one-worker case of code written for any
    executor."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        future: cf.Future = cf.Future()
        future.set_result(fn(*args, **kwargs))
        return future


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.25)
        if os.getppid() != parent:  # the parent process is gone (even by kill -9)
            os._exit(1)


def _worker_init(parent: int) -> None:
    """Make a pool worker end when its parent process dies: ``PR_SET_PDEATHSIG`` on Linux,
    and everywhere a thread that watches the parent pid."""
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent:  # died before the hook was set
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name="cmcfit-parent-watch").start()


@contextmanager
def open_executor(workers: int | None, scheduler: str | None = None) -> Iterator[cf.Executor]:
    """The executor of a study's work: a client of the Dask ``scheduler`` (``tcp://host:port``),
    else a local process pool of ``workers`` (None: all cores) whose workers end with this
    process; closed on leaving the block.

    The pool starts its processes at the first job, not here (so that what the parent prepares
    before that — the compiled kernels — is in every forked worker).

    Raises
    ------
    InputError
        If ``scheduler`` is given without dask.distributed installed, or cannot be reached.
    """
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise InputError(None, "--scheduler needs dask.distributed: pip install "
                                   "'cmcfit[cluster]'") from None
        try:
            client = Client(scheduler, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise InputError(scheduler, f"cannot reach the Dask scheduler ({exc})") from None
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # the platform's default start method (fork on Linux): "spawn" would need every caller's
    # script to guard its main module
    with cf.ProcessPoolExecutor(max_workers=n, initializer=_worker_init,
                                initargs=(os.getpid(),)) as ex:
        try:
            yield ex
        except BaseException:
            ex.shutdown(wait=False, cancel_futures=True)
            raise


@contextmanager
def pool_or_inline(executor: cf.Executor | None, workers: int | None,
                   n_jobs: int) -> Iterator[cf.Executor | None]:
    """``executor`` if given; else None (run inline) for one worker or at most one job; else
    a local pool of ``workers`` (None: all cores, at most ``n_jobs``), closed on leaving."""
    if executor is not None:
        yield executor
        return
    n = min(workers or os.cpu_count() or 1, n_jobs)
    if n <= 1:
        yield None
        return
    with open_executor(n) as ex:
        yield ex
