"""What every formulation returns: a :class:`Result` with a status, a value, timings and a certificate.

Statuses are exactly ``"feasible"``, ``"infeasible"`` and ``"uncertain"``. A result is
``uncertain`` when the backend reported anything but a clean answer (Clarabel's Almost*,
MaxIterations, NumericalError, InsufficientProgress, ...), when the optimum lies within the stated
band of the boundary, or when the certificate fails the independent check.

>>> r = Result("equilibrium", "feasible", 0.2, "clarabel", 1e-5, 4e-5)
>>> r.status, r.certificate_ok
('feasible', False)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

STATUSES = ("feasible", "infeasible", "uncertain")


@dataclass(frozen=True)
class Certificate:
    """Evidence for an answer, checkable without the solver.

    kind is ``"forces"`` (``forces`` (k, 2) in N balance the load inside the cones), ``"farkas"``
    (``wrench`` (3,) in scaled coordinates: every admissible contact wrench has a non-negative
    product with it, the load's required wrench a negative one), ``"bracket"`` (min friction:
    ``forces`` at ``mu_high`` and ``wrench`` at ``mu_low``), ``"robust"`` (``data`` holds the affine
    recourse) or ``"mode"`` (``forces`` and ``data["acceleration"]`` of a mode witness).

    >>> Certificate("farkas", wrench=np.array([0.0, -1.0, 0.0])).kind
    'farkas'
    """

    kind: str
    forces: np.ndarray | None = None
    wrench: np.ndarray | None = None
    mu_low: float | None = None
    mu_high: float | None = None
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Result:
    """The answer of one formulation on one formation.

    Parameters
    ----------
    problem : str
        ``"equilibrium"``, ``"margin"``, ``"min_friction"``, ``"mode"`` or ``"robust_margin"``.
    status : str
        ``"feasible"``, ``"infeasible"`` or ``"uncertain"``.
    value : float
        The optimum in physical units: the margin in weights, mu_min, the mode margin, rho.
    backend : str
    build_time, solve_time : float
        Seconds spent building the problem data and in the backend call, measured separately.
    solver_time : float, optional
        The solver's own reported solve time (s) where it reports one.
    certificate : Certificate, optional
    certificate_ok : bool
        The certificate passed :mod:`formulations.certificates`' check against the original data.
    iterations : int, optional
    message : str
        Why the status is what it is (e.g. the raw solver status when uncertain).

    Examples
    --------
    >>> Result("margin", "uncertain", 0.0, "cvxpy:SCS", 0.0, 0.0, message="within band").message
    'within band'
    """

    problem: str
    status: str
    value: float
    backend: str
    build_time: float
    solve_time: float
    solver_time: float | None = None
    certificate: Certificate | None = None
    certificate_ok: bool = False
    iterations: int | None = None
    message: str = ""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")

    def replaced(self, **changes: Any) -> "Result":
        """A copy with some fields changed."""
        return replace(self, **changes)
