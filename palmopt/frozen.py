"""Fast constructors of frozen dataclasses: their fields stored straight into ``__dict__``.

A frozen dataclass's ``__init__`` sets every field through ``object.__setattr__`` (its own
``__setattr__`` refuses), a C call per field. The mechanics build some of them by the hundred
thousand per plan (the potential curves' breakpoints and pieces, the states and their contacts),
so :func:`fast_constructor` gives such a class a constructor that stores the fields in the
instance's ``__dict__`` instead, in field order, as ``__init__`` would: the instance is the same
(equal, same repr, same pickle). The constructor is generated once per class, as dataclasses
generates ``__init__``: a call costs the stores and one Python call (less than ``__init__``,
whose every field is a C call); against the stores written inline, a 30-gon's PotentialCurve
(120 instances) took 67.0 -> 70.8 us (benchmarks/results/potential_speed.md, the 17:01 run). Only for a frozen
dataclass without ``__post_init__`` or ``__slots__``; every field must be given (defaults are not
filled in).

>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Point:
...     x: float
...     y: float
>>> point = fast_constructor(Point)
>>> p = point(1.0, y=2.0)
>>> p, p == Point(1.0, 2.0), list(vars(p)) == list(vars(Point(1.0, 2.0)))
(Point(x=1.0, y=2.0), True, True)
"""

from __future__ import annotations

import dataclasses
from typing import Callable, TypeVar

T = TypeVar("T")
#: the constructor made for each class (one per class, whoever asks)
_MADE: dict[type, Callable] = {}


def fast_constructor(cls: type[T]) -> Callable[..., T]:
    """A function ``make(field_1, ..., field_n) -> cls`` (positional or keyword, every field) that
    builds an instance of frozen dataclass ``cls`` by storing the fields in its ``__dict__`` (made
    once per class: every caller gets the same function).

    Raises TypeError for a class that is not a frozen dataclass with an instance ``__dict__``, no
    ``__post_init__`` and every field an ``__init__`` parameter (else its ``__init__`` does more
    than store the fields).

    >>> import pickle
    >>> from palmopt.potential import Breakpoint
    >>> breakpoint, edges = fast_constructor(Breakpoint), (("L", (1, 2)),)
    >>> pickle.dumps(breakpoint(0.5, edges)) == pickle.dumps(Breakpoint(0.5, edges)), fast_constructor(Breakpoint) is breakpoint
    (True, True)
    >>> from dataclasses import dataclass
    >>> @dataclass
    ... class Loose:
    ...     x: float
    >>> fast_constructor(Loose)
    Traceback (most recent call last):
    TypeError: fast_constructor needs a frozen dataclass without __post_init__, __slots__ or init=False fields, got <class 'palmopt.frozen.Loose'>
    """
    made = _MADE.get(cls)
    if made is not None:
        return made
    params = getattr(cls, "__dataclass_params__", None)
    if (params is None or not params.frozen or hasattr(cls, "__post_init__") or hasattr(cls, "__slots__")
            or not all(f.init for f in dataclasses.fields(cls))):
        raise TypeError(f"fast_constructor needs a frozen dataclass without __post_init__, __slots__ or init=False "
                        f"fields, got {cls!r}")
    names = [f.name for f in dataclasses.fields(cls)]
    # the generated code's own names are dunder names, which no field's name clashes with in practice
    stores = "".join(f"    __fields__[{name!r}] = {name}\n" for name in names)
    source = (f"def make({', '.join(names)}):\n    __self__ = __new__(__cls__)\n    __fields__ = __self__.__dict__\n"
              f"{stores}    return __self__\n")
    namespace: dict = {"__new__": object.__new__, "__cls__": cls}
    exec(source, namespace)  # noqa: S102 - generated from the field names alone, as dataclasses does
    make = namespace["make"]
    make.__qualname__ = make.__name__ = f"make_{cls.__name__}"
    make.__doc__ = f"{cls.__name__}({', '.join(names)}), its fields stored in __dict__ (palmopt.frozen)."
    _MADE[cls] = make
    return make
