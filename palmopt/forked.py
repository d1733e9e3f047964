"""Batches of work shared out over forked processes, the results in order.

The function and whatever it closes over reach the workers by fork (copy-on-write), not by
pickling: a region map or a search with its caches is costly to pickle. Only the items and the
results travel. Items are dealt out interleaved (item k to batch k mod 2 x workers), which
evens out neighbouring items of unequal cost; each batch is one call of the function.

Ctrl-C is the calling process's: the workers ignore SIGINT (it reaches the whole process group),
and a ``KeyboardInterrupt`` (or any error) in the caller ends them at once, so an interrupted run
stops without a traceback from each worker (``palmopt`` prints one line, exit code 130).

Also :func:`paused_gc`, the one way palmopt pauses the cyclic collector around work that makes
hundreds of thousands of small live objects (a plan request, a level's walks).

>>> forked_batches(lambda batch: [x * x for x in batch], [1, 2, 3, 4, 5], workers=2)
[1, 4, 9, 16, 25]
"""

from __future__ import annotations

import gc
import multiprocessing
import signal
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Callable, Iterator, Sequence, TypeVar

from .errors import PlanningError

T = TypeVar("T")
R = TypeVar("R")

_BATCH: Callable | None = None  # the function of the forked_batches call in progress (read by the workers)


@contextmanager
def paused_gc() -> Iterator[None]:
    """The cyclic garbage collector paused for the block (enabled again after it only if it was
    before): for work that makes many small objects and keeps most of them, which the collector
    would traverse again and again, with next to no cycles to find.

    >>> was = gc.isenabled()
    >>> with paused_gc():
    ...     gc.isenabled()
    False
    >>> gc.isenabled() == was
    True
    """
    collecting = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if collecting:
            gc.enable()


def forked_batches(function: Callable[[list[T]], list[R]], items: Sequence[T], workers: int) -> list[R]:
    """``function(list(items))`` computed in batches by ``workers`` forked processes (in this
    process when ``workers`` is 1 or there is at most one item); ``function`` maps a batch of
    items to one result per item, each result depending on its item alone."""
    items = list(items)
    if checked_workers(workers) == 1 or len(items) < 2:
        return list(function(items))
    global _BATCH
    share = 2 * workers
    batches = [items[k::share] for k in range(share)]
    _BATCH = function
    try:
        with forked_pool(workers) as pool:
            answers = list(pool.map(_run_batch, batches))
    finally:
        _BATCH = None
    out: list = [None] * len(items)
    for k, answer in enumerate(answers):
        out[k::share] = answer
    return out


@contextmanager
def forked_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A ``ProcessPoolExecutor`` of ``workers`` forked processes that ignore SIGINT; left normally
    it waits for its work, left by an exception (Ctrl-C's ``KeyboardInterrupt`` among them) it
    ends its processes at once and lets the exception go on.

    >>> with forked_pool(2) as pool:
    ...     list(pool.map(abs, [-1, 2, -3]))
    [1, 2, 3]
    """
    pool = ProcessPoolExecutor(max_workers=checked_workers(workers), mp_context=multiprocessing.get_context("fork"),
                               initializer=_ignore_sigint)
    try:
        yield pool
    except BaseException:
        _end_now(pool)
        raise
    pool.shutdown(wait=True)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the caller's to handle: it ends the pool


def _end_now(pool: ProcessPoolExecutor) -> None:
    """End a pool's processes without waiting for the work they are doing."""
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())  # private before 3.14; else none to end
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join()


def _run_batch(batch: list) -> list:
    assert _BATCH is not None
    return list(_BATCH(batch))


def checked_workers(workers: int) -> int:
    """A number of processes, after checking it (a one-line :class:`PlanningError` naming it).

    >>> checked_workers(2)
    2
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise PlanningError(f"workers must be a whole number >= 1, got {workers!r}")
    return workers
