"""A bounded least-recently-used memo of a pure computation's answers, shared by formulations and palmopt.

A memo keyed on an object's identity (``id(part)``) must not hand out an answer about another
object that happens to get the same id after the first one died: give that object as the entry's
``owner``; the memo keeps it alive with the entry and answers only when the owner asked about is
the very object stored.

>>> memo = Memo(2)
>>> memo.put("a", 1); memo.put("b", None); memo.put("c", 3)   # "a" is the least recently used: dropped
>>> memo.get("a") is MISSING, memo.get("b"), len(memo)
(True, None, 2)
>>> owner = object()
>>> memo.put(id(owner), "about owner", owner)
>>> memo.get(id(owner), owner), memo.get(id(owner), object()) is MISSING
('about owner', True)
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable, Hashable


class Missing:
    """The type of :data:`MISSING` (for annotations of a value that may be MISSING)."""

    def __repr__(self) -> str:
        return "MISSING"


#: What :meth:`Memo.get` returns for a key it does not hold (answers may be None).
MISSING: Any = Missing()


class Memo:
    """At most ``size`` answers, the least recently used dropped first.

    Parameters
    ----------
    size
        How many answers are kept.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self._entries: OrderedDict = OrderedDict()

    def get(self, key: Hashable, owner: object = None, refresh: bool = True) -> Any:
        """The answer kept under ``key`` for ``owner`` (the object whose id the key holds, or
        None), or MISSING; a hit becomes the most recently used unless ``refresh`` is false."""
        entry = self._entries.get(key)
        if entry is None or entry[0] is not owner:
            return MISSING
        if refresh:
            self._entries.move_to_end(key)
        return entry[1]

    def put(self, key: Hashable, value: Any, owner: object = None) -> None:
        """Keep ``value`` under ``key`` (with ``owner`` alive beside it), dropping the least
        recently used answer beyond ``size``."""
        self._entries[key] = (owner, value)
        self._entries.move_to_end(key)
        if len(self._entries) > self.size:
            self._entries.popitem(last=False)

    def lookup(self, key: Hashable, compute: Callable[[], Any], owner: object = None) -> Any:
        """The kept answer under ``key``, else ``compute()`` kept and returned."""
        value = self.get(key, owner)
        if value is MISSING:
            value = compute()
            self.put(key, value, owner)
        return value

    def clear(self) -> None:
        """Forget every answer."""
        self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)
