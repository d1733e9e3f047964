"""A conic program in standard form, the common currency between formulations and backends.

``minimize q^T x  subject to  A x + s = h,  s in K``, with K a product of zero, non-negative and
second-order cones in that order of appearance (Clarabel's convention). The sparsity pattern of A
is given in COO form whose entry *order* is fixed for a given ``key``: a backend may cache the
pattern under the key and only refill the values.

>>> import numpy as np
>>> p = ConeProgram(key=("demo",), q=np.array([1.0]), rows=np.array([0]), cols=np.array([0]),
...                 values=np.array([-1.0]), h=np.array([-2.0]), cones=(("nonneg", 1),))
>>> p.n, p.m          # minimise x subject to x >= 2
(1, 1)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Hashable

import numpy as np


@dataclass(frozen=True, eq=False)
class ConeProgram:
    """Data of one conic program; ``meta`` maps names to slices of x and of the dual z."""

    key: Hashable
    q: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray
    h: np.ndarray
    cones: tuple[tuple[str, int], ...]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.q.size)

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return int(self.h.size)


@dataclass(frozen=True)
class RawSolution:
    """What a backend hands back, before formulations interprets and checks it.

    ``outcome`` is ``"solved"``, ``"primal_infeasible"``, ``"dual_infeasible"`` or ``"unclear"``;
    ``raw_status`` is the backend's own word for it.
    """

    outcome: str
    raw_status: str
    x: np.ndarray | None
    z: np.ndarray | None
    objective: float
    solver_time: float | None
    iterations: int | None
