"""Batches of work shared out over forked processes, the results in order.

The function and whatever it closes over reach the workers by fork (copy-on-write), not by
pickling: a region map or a search with its caches is costly to pickle. Only the items and the
results travel. Items are dealt out interleaved (item k to batch k mod 2 x workers), which
evens out neighbouring items of unequal cost; each batch is one call of the function.

>>> forked_batches(lambda batch: [x * x for x in batch], [1, 2, 3, 4, 5], workers=2)
[1, 4, 9, 16, 25]
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from typing import Callable, Sequence, TypeVar

from .errors import PlanningError

T = TypeVar("T")
R = TypeVar("R")

_BATCH: Callable | None = None  # the function of the forked_batches call in progress (read by the workers)


def forked_batches(function: Callable[[list[T]], list[R]], items: Sequence[T], workers: int) -> list[R]:
    """``function(list(items))`` computed in batches by ``workers`` forked processes (in this
    process when ``workers`` <= 1 or there is at most one item); ``function`` maps a batch of
    items to one result per item, each result depending on its item alone."""
    items = list(items)
    if checked_workers(workers) == 1 or len(items) < 2:
        return list(function(items))
    global _BATCH
    share = 2 * workers
    batches = [items[k::share] for k in range(share)]
    _BATCH = function
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork")) as pool:
            answers = list(pool.map(_run_batch, batches))
    finally:
        _BATCH = None
    out: list = [None] * len(items)
    for k, answer in enumerate(answers):
        out[k::share] = answer
    return out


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
