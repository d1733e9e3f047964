"""Clarabel called directly with scipy.sparse matrices: the fast path.

The CSC pattern of A (and the empty upper-triangular P) is built once per ``ConeProgram.key``
together with the permutation from the program's fixed COO entry order to CSC data order; later
solves only refill ``A.data``. With ``reuse=True`` (the default) one ``DefaultSolver`` per key is
kept and refilled through ``solver.update(A=..., b=...)`` (presolve off, so the pattern is fixed),
which saves the ~45 us constructor; Clarabel's own ``solve_time`` is then not meaningful (it keeps
reporting the first setup), so ``solver_time`` is None. ``reuse=False`` builds a new solver per
solve and reports Clarabel's time. The caches are per process and not thread-safe. Only ``Solved`` is an answer; ``PrimalInfeasible`` and
``DualInfeasible`` are clean infeasibility reports; every other status (Almost*, MaxIterations,
MaxTime, NumericalError, InsufficientProgress, ...) is ``unclear`` and becomes ``uncertain``.

>>> import numpy as np
>>> from formulations.cone_program import ConeProgram
>>> p = ConeProgram(("doc",), np.array([1.0]), np.array([0]), np.array([0]), np.array([-1.0]),
...                 np.array([-2.0]), (("nonneg", 1),))
>>> s = solve(p)
>>> s.outcome, round(float(s.x[0]), 6)
('solved', 2.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable

import clarabel
import numpy as np
import scipy.sparse as sp

from formulations.cone_program import ConeProgram, RawSolution

_CLEAN = {"Solved": "solved", "PrimalInfeasible": "primal_infeasible",
          "DualInfeasible": "dual_infeasible"}


@dataclass
class _Pattern:
    A: sp.csc_matrix
    P: sp.csc_matrix
    permutation: np.ndarray
    cones: list
    solver: object = None
    q: np.ndarray | None = None


_PATTERNS: dict[Hashable, _Pattern] = {}


def settings() -> clarabel.DefaultSettings:
    """Clarabel settings used by formulations: quiet, default tolerances (1e-8)."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False        # keeps the pattern fixed, so data updates are allowed
    return s


_SETTINGS = settings()


def _cone_objects(cones: tuple[tuple[str, int], ...]) -> list:
    make = {"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT,
            "soc": clarabel.SecondOrderConeT}
    return [make[kind](dim) for kind, dim in cones]


def _pattern(program: ConeProgram) -> _Pattern:
    cached = _PATTERNS.get(program.key)
    if cached is not None:
        return cached
    order = np.arange(1, program.values.size + 1, dtype=float)
    A = sp.csc_matrix((order, (program.rows, program.cols)), shape=(program.m, program.n))
    A.sort_indices()
    permutation = A.data.astype(np.int64) - 1
    if np.unique(permutation).size != permutation.size:
        raise ValueError(f"ConeProgram {program.key!r} repeats an entry of A")
    P = sp.csc_matrix((program.n, program.n))
    cached = _Pattern(A, P, permutation, _cone_objects(program.cones))
    _PATTERNS[program.key] = cached
    return cached


def fill(program: ConeProgram) -> _Pattern:
    """The cached pattern of ``program`` with A's values refilled (the build step)."""
    pattern = _pattern(program)
    pattern.A.data[:] = program.values[pattern.permutation]
    return pattern


def solve_filled(program: ConeProgram, pattern: _Pattern, reuse: bool = True) -> RawSolution:
    """Run Clarabel on a filled pattern (the solve step)."""
    if reuse and pattern.solver is not None:
        solver = pattern.solver
        if pattern.q is not None and np.array_equal(pattern.q, program.q):
            solver.update(A=pattern.A.data, b=program.h)
        else:
            solver.update(A=pattern.A.data, b=program.h, q=program.q)
            pattern.q = program.q.copy()
    else:
        solver = clarabel.DefaultSolver(pattern.P, program.q, pattern.A, program.h, pattern.cones,
                                        _SETTINGS)
        if reuse:
            pattern.solver, pattern.q = solver, program.q.copy()
    solution = solver.solve()
    raw = str(solution.status)
    outcome = _CLEAN.get(raw, "unclear")
    return RawSolution(outcome, raw, np.asarray(solution.x), np.asarray(solution.z),
                       float(solution.obj_val), None if reuse else float(solution.solve_time),
                       int(solution.iterations))


def solve(program: ConeProgram, reuse: bool = True) -> RawSolution:
    """Fill and solve ``program`` with Clarabel."""
    return solve_filled(program, fill(program), reuse)
