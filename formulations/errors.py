"""The one exception of :mod:`formulations`.

Every error a caller can cause is a :class:`FormulationError`, a ``ValueError`` whose one-line message
names the problem and the offending value, so that palmopt can wrap or re-raise it unchanged.

>>> issubclass(FormulationError, ValueError)
True
"""

from __future__ import annotations


class FormulationError(ValueError):
    """Bad input to a formulation (shape, NaN, non-unit normal, mu < 0, ...) or an unknown backend."""
