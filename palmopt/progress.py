"""Progress reporting for long work: a tqdm bar on an interactive terminal, silence otherwise.

One object, :class:`Progress`, made by :func:`progress`, serves the three shapes long work takes
in palmopt:

- a loop: ``for region in progress(regions, total=n, desc="regions"): ...``
- a context for work whose items finish elsewhere (a pool, a cluster), advanced by hand or by its
  :meth:`Progress.callback`, which fits ``Future.add_done_callback`` and ``Pool.apply_async``:

  .. code-block:: python

      with progress(total=len(futures), desc="parts") as bar:
          for f in futures:
              f.add_done_callback(bar.callback)
          ...

- a quiet counter: when the bar is disabled nothing is drawn, but ``done`` still counts.

The bar is shown only when standard error is a terminal and no test is running (pytest sets
``PYTEST_CURRENT_TEST``); the environment variable ``PALMOPT_PROGRESS`` (``1`` or ``0``) forces it
on or off, and the ``enabled`` argument overrides both. Piped output and test logs stay clean.

Interruption: the bar is closed whatever ends the work: exhaustion, ``break``, an exception, or
Ctrl-C (``KeyboardInterrupt``), which is never swallowed. The terminal is left on a fresh line, the
caller catches the interrupt and keeps what is finished, and ``done`` says how far the work got
(``interrupted`` is set when the interrupt passed through the ``with`` block or the iterable).

>>> with progress(total=3, desc="parts", enabled=False) as bar:
...     for _ in range(3):
...         bar.update()
>>> bar.done, bar.closed, bar.interrupted
(3, True, False)
>>> [x * x for x in progress([1, 2, 3], desc="squares", enabled=False)]
[1, 4, 9]
"""

from __future__ import annotations

import os
import sys
import threading
from types import TracebackType
from typing import IO, Any, Generic, Iterable, Iterator, TypeVar

T = TypeVar("T")

ENV_VAR = "PALMOPT_PROGRESS"


def bar_wanted(stream: IO[str] | None = None) -> bool:
    """Whether a progress bar should be drawn on ``stream`` (default: standard error).

    ``PALMOPT_PROGRESS=1`` or ``0`` decides if set; otherwise a bar is drawn only on a terminal and
    never while pytest runs a test.

    >>> import io
    >>> bar_wanted(io.StringIO())
    False
    """
    forced = os.environ.get(ENV_VAR, "").strip().lower()
    if forced in ("1", "true", "yes", "on"):
        return True
    if forced in ("0", "false", "no", "off"):
        return False
    if "PYTEST_CURRENT_TEST" in os.environ:
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class Progress(Generic[T]):
    """A progress bar over a loop or over work finished elsewhere; closed whatever ends the work.

    Parameters
    ----------
    iterable : iterable, optional
        The items of a loop; iterate the object itself to walk them. Leave out for a bar advanced
        with :meth:`update` or :meth:`callback`.
    total : int, optional
        Number of items (default: ``len(iterable)`` when it has one).
    desc : str
        Short label written before the bar.
    unit : str
        What an item is called ("it" by default).
    enabled : bool, optional
        Draw the bar (True), stay silent (False) or decide from the terminal (None, see
        :func:`bar_wanted`).
    stream : file, optional
        Where the bar goes (default: standard error).

    Examples
    --------
    >>> bar = Progress(total=2, enabled=False)
    >>> bar.update(2); bar.close()
    >>> bar.done
    2
    """

    def __init__(self, iterable: Iterable[T] | None = None, *, total: int | None = None, desc: str = "",
                 unit: str = "it", enabled: bool | None = None, stream: IO[str] | None = None) -> None:
        if total is None and iterable is not None:
            try:
                total = len(iterable)  # type: ignore[arg-type]
            except TypeError:
                total = None
        self._iterable = iterable
        self.total = total
        self.desc = desc
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bar_wanted(self.stream) if enabled is None else bool(enabled)
        self.done = 0
        self.closed = False
        self.interrupted = False
        self._lock = threading.Lock()
        self._bar: Any = None
        if self.enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc or None, unit=unit, file=self.stream, dynamic_ncols=True,
                             mininterval=0.2, leave=True)

    # -- advancing -------------------------------------------------------------------------------
    def update(self, n: int = 1) -> None:
        """Count ``n`` more finished items (thread-safe; ignored once the bar is closed)."""
        with self._lock:
            if self.closed:
                return
            self.done += n
            if self._bar is not None:
                self._bar.update(n)

    def callback(self, *_args: Any, **_kwargs: Any) -> None:
        """Count one finished item; takes and ignores any arguments, so it fits
        ``Future.add_done_callback`` and ``Pool.apply_async(..., callback=...)``."""
        self.update(1)

    def note(self, text: str) -> None:
        """Show a short status after the bar (e.g. the item being worked on); no-op when silent."""
        if self._bar is not None and not self.closed:
            self._bar.set_postfix_str(text, refresh=False)

    def write(self, message: str) -> None:
        """Print ``message`` on its own line on the bar's stream without breaking the bar."""
        if self._bar is not None and not self.closed:
            self._bar.write(message, file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    # -- ending ----------------------------------------------------------------------------------
    def close(self) -> None:
        """Close the bar (idempotent); the terminal is left on a fresh line."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            bar, self._bar = self._bar, None
        if bar is not None:
            bar.close()

    def __enter__(self) -> Progress[T]:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self.interrupted = True
        self.close()

    def __iter__(self) -> Iterator[T]:
        if self._iterable is None:
            raise TypeError("this Progress has no iterable: advance it with update() or callback()")
        try:
            for item in self._iterable:
                yield item
                self.update(1)
        except KeyboardInterrupt:  # Ctrl-C while the iterable itself was working
            self.interrupted = True
            raise
        finally:  # exhausted, break, or an exception in the loop body (the loop closes its generator)
            self.close()


def progress(iterable: Iterable[T] | None = None, *, total: int | None = None, desc: str = "", unit: str = "it",
             enabled: bool | None = None, stream: IO[str] | None = None) -> Progress[T]:
    """A :class:`Progress` over ``iterable`` (iterate it) or over ``total`` items (advance it).

    Examples
    --------
    >>> kept = []
    >>> try:
    ...     with progress(range(5), desc="items", enabled=False) as bar:
    ...         for i in bar:
    ...             if i == 3:
    ...                 raise KeyboardInterrupt
    ...             kept.append(i)
    ... except KeyboardInterrupt:
    ...     pass
    >>> kept, bar.done, bar.closed, bar.interrupted
    ([0, 1, 2], 3, True, True)
    """
    return Progress(iterable, total=total, desc=desc, unit=unit, enabled=enabled, stream=stream)


def regions_with_bar(part: Any, device: Any) -> dict:
    """:func:`palmopt.regions.regions` with a bar counting its states (one per palm and hull edge),
    drawn on a terminal only; the commands that compute a region map (``palmopt regions``,
    ``palmopt show``) use it.

    >>> from palmopt.parts import default_part
    >>> from palmopt.device import Device
    >>> sorted(regions_with_bar(default_part(), Device()))[:2]
    ['L:0-1', 'L:1-2']
    """
    from .regions import regions

    with progress(total=2 * len(part.hull_edges()), desc="regions", unit="state") as bar:
        return regions(part, device, progress=lambda r: (bar.note(r.label), bar.update()))
