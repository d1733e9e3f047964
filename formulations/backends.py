"""Backend names and their parsing: one interface over Clarabel, cvxpy (+ solvers) and closed forms.

``"clarabel"``            Clarabel called directly with cached sparse matrices (the fast path).
``"clarabel-fresh"``      the same with a new Clarabel solver per solve (reports Clarabel's time).
``"cvxpy"``               the readable cvxpy model with Parameters (DPP), solved by Clarabel.
``"cvxpy:ECOS"`` etc.     the same model solved by ECOS, SCS or HIGHS (HIGHS: LPs only).
``"cvxpy-fresh[:X]"``     a new cvxpy Problem per solve, no Parameters (for benchmarking).
``"closed_form"``         the vectorised numpy oracle (equilibrium, margin and min_friction only).

>>> parse_backend("cvxpy:ECOS")
Backend(family='cvxpy', solver='ECOS', fresh=False)
>>> parse_backend("gurobi")
Traceback (most recent call last):
...
formulations.errors.FormulationError: backend must be 'clarabel[-fresh]', 'closed_form', 'cvxpy', 'cvxpy:SOLVER' or 'cvxpy-fresh[:SOLVER]', got 'gurobi'
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

from formulations.errors import FormulationError

CVXPY_SOLVERS = ("CLARABEL", "ECOS", "SCS", "HIGHS")
LP_ONLY_SOLVERS = ("HIGHS",)


class Backend(NamedTuple):
    """A parsed backend name."""

    family: str
    solver: str | None
    fresh: bool


@lru_cache(maxsize=None)
def installed_cvxpy_solvers() -> frozenset[str]:
    """The cvxpy solvers importable here."""
    import cvxpy as cp

    return frozenset(cp.installed_solvers())


@lru_cache(maxsize=64)
def parse_backend(backend: str) -> Backend:
    """Parse and validate a backend name (raises FormulationError naming it)."""
    if backend in ("clarabel", "closed_form"):
        return Backend(backend, None, False)
    if backend == "clarabel-fresh":
        return Backend("clarabel", None, True)
    head, _, solver = str(backend).partition(":")
    if head not in ("cvxpy", "cvxpy-fresh"):
        raise FormulationError("backend must be 'clarabel[-fresh]', 'closed_form', 'cvxpy', 'cvxpy:SOLVER' "
                               f"or 'cvxpy-fresh[:SOLVER]', got {backend!r}")
    solver = (solver or "CLARABEL").upper()
    if solver not in CVXPY_SOLVERS:
        raise FormulationError(f"backend {backend!r}: solver must be one of {CVXPY_SOLVERS}")
    if solver not in installed_cvxpy_solvers():
        raise FormulationError(f"backend {backend!r}: solver {solver} is not installed "
                               "(pip install 'palmopt[solvers]')")
    return Backend("cvxpy", solver, head == "cvxpy-fresh")


def require_conic(backend: Backend, form: str, problem: str) -> None:
    """Refuse an LP-only solver for a second-order-cone model."""
    if form == "socp" and backend.solver in LP_ONLY_SOLVERS:
        raise FormulationError(f"{problem}: backend cvxpy:{backend.solver} solves LPs only, "
                               "got form='socp'")
