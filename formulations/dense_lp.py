"""Small dense LPs ``maximise c^T x : A_eq x = b_eq, A_in x <= h_in`` on Clarabel or cvxpy.

The mode analysis builds such LPs; here they become a :class:`ConeProgram` (pattern cached per
shape) or a DPP cvxpy model with Parameters ``A_eq, b_eq, A_in, h_in``.

>>> import numpy as np
>>> lp = DenseLP(np.array([1.0]), np.zeros((0, 1)), np.zeros(0), np.array([[1.0]]), np.array([2.0]))
>>> raw, x = solve_dense_lp(lp, "clarabel")
>>> raw.outcome, round(float(x[0]), 6)
('solved', 2.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from formulations import clarabel_backend
from formulations.backends import parse_backend
from formulations.cone_program import ConeProgram, RawSolution
from formulations.cvxpy_backend import solve_model


@dataclass(frozen=True, eq=False)
class DenseLP:
    """``maximise objective . x  s.t.  eq_matrix x = eq_rhs,  in_matrix x <= in_rhs``."""

    objective: np.ndarray
    eq_matrix: np.ndarray
    eq_rhs: np.ndarray
    in_matrix: np.ndarray
    in_rhs: np.ndarray
    #: optional, from a caller that builds them anyway: the equality rows over the inequality rows
    #: (``eq_matrix`` and ``in_matrix`` are then its views), their right-hand sides likewise, and
    #: ``-objective`` (read-only and never changed, so a reused solver can tell it by identity)
    matrix: np.ndarray | None = None
    rhs: np.ndarray | None = None
    q: np.ndarray | None = None


@lru_cache(maxsize=None)
def _indices(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The row and column index of every entry of a dense matrix of ``shape``, row-major
    (``np.indices(shape)`` flattened; read-only, since the arrays are computed once per shape and shared)."""
    found = tuple(a.ravel() for a in np.indices(shape))
    for a in found:
        a.flags.writeable = False
    return found  # type: ignore[return-value]


@lru_cache(maxsize=None)
def _cones(eq: int, ineq: int) -> tuple[tuple[str, int], ...]:
    return tuple(c for c in (("zero", eq), ("nonneg", ineq)) if c[1])


def _program(lp: DenseLP, tag: str) -> ConeProgram:
    matrix = np.concatenate([lp.eq_matrix, lp.in_matrix]) if lp.matrix is None else lp.matrix
    rhs = np.concatenate([lp.eq_rhs, lp.in_rhs]) if lp.rhs is None else lp.rhs
    rows, cols = _indices(matrix.shape)
    eq, ineq = lp.eq_matrix.shape[0], lp.in_matrix.shape[0]
    return ConeProgram((tag, matrix.shape, eq), -lp.objective if lp.q is None else lp.q, rows, cols,
                       matrix.ravel(), rhs, _cones(eq, ineq))


def _cvxpy_model(p: dict):
    import cvxpy as cp

    x = cp.Variable(p["c"].shape[0])
    constraints = [p["A_in"] @ x <= p["h_in"]]
    if p["A_eq"].shape[0]:
        constraints.append(p["A_eq"] @ x == p["b_eq"])
    return cp.Problem(cp.Maximize(p["c"] @ x), constraints), {"x": x}


def solve_dense_lp(lp: DenseLP, backend: str, tag: str = "dense") -> tuple[RawSolution, np.ndarray | None]:
    """Solve; returns the raw solution and x (None unless solved)."""
    spec = parse_backend(backend)
    if spec.family == "clarabel":
        raw = clarabel_backend.solve(_program(lp, tag), reuse=not spec.fresh)
        return raw, (raw.x if raw.outcome == "solved" else None)
    if spec.family != "cvxpy":
        from formulations.errors import FormulationError
        raise FormulationError(f"{tag}: backend must be 'clarabel' or a cvxpy backend, got {backend!r}")
    data = {"c": lp.objective, "A_eq": lp.eq_matrix, "b_eq": lp.eq_rhs, "A_in": lp.in_matrix,
            "h_in": lp.in_rhs}
    key = (tag, lp.eq_matrix.shape, lp.in_matrix.shape, spec.solver)
    raw, handles, _, _ = solve_model(key, _cvxpy_model, data, spec.solver, spec.fresh)
    x = handles["x"].value
    return raw, (np.asarray(x) if raw.outcome == "solved" and x is not None else None)
