"""Clarabel called directly with scipy.sparse matrices: the fast path.

The CSC pattern of A (and the empty upper-triangular P) is built once per ``ConeProgram.key``
together with the permutation from the program's fixed COO entry order to CSC data order; later
solves only refill ``A.data``. With ``reuse=True`` (the default) one ``DefaultSolver`` per key is
kept and refilled through ``solver.update(A=..., b=...)`` (presolve off, so the pattern is fixed),
which saves the ~50 us constructor; Clarabel's own ``solve_time`` is then not meaningful (it keeps
reporting the first setup), so ``solver_time`` is None. ``reuse=False`` builds a new solver per
solve and reports Clarabel's time. :func:`template` and :func:`solve_values` are the hot path for
programs rebuilt on every call (the margin LP/SOCP): only the data-dependent entries of A are
passed, as a partial ``update(A=(slots, values))``, and only the head of h changes. The caches are
per process and not thread-safe.

Every answer depends on the program alone, not on what the process solved before: Clarabel's
``update`` rescales new data with the Ruiz equilibration it computed for the *first* data a solver
was built with, so a reused equilibrated solver answers each instance according to history. The
first try is therefore unequilibrated (``settings()``), which a refilled solver answers bit for bit
like a new one; only when that try is not a clean answer does a new solver with Clarabel's own
equilibration (``settings(equilibrate=True)``) solve the same data, and its answer is the result
(benchmarks/clarabel_reuse.py: the two agree on real instances, and the unequilibrated margins are
the closer to a tight-tolerance solve). ``reuse=True`` and ``reuse=False`` give the same answers.
Only ``Solved`` is an answer; ``PrimalInfeasible`` and ``DualInfeasible`` are clean infeasibility
reports; every other status (Almost*, MaxIterations, MaxTime, NumericalError,
InsufficientProgress, ...) is ``unclear`` and becomes ``uncertain``.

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
    slots: np.ndarray | None = None      # A.data positions of the value-dependent entries (template)
    template_q: np.ndarray | None = None
    template_h: np.ndarray | None = None


_PATTERNS: dict[Hashable, _Pattern] = {}


def settings(equilibrate: bool = False) -> clarabel.DefaultSettings:
    """Clarabel settings used by formulations: quiet, default tolerances (1e-8), presolve off.

    Parameters
    ----------
    equilibrate : bool
        Clarabel's Ruiz equilibration; off for the first try, whose solvers are reused (see module).
    """
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False        # keeps the pattern fixed, so data updates are allowed
    s.equilibrate_enable = equilibrate
    return s


_SETTINGS = settings()
_EQUILIBRATED = settings(equilibrate=True)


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


def template(program: ConeProgram, variable: int) -> _Pattern:
    """The filled pattern of ``program``, set up for :func:`solve_values`.

    The first ``variable`` entries of ``program.values`` are the ones that depend on the data; the
    rest, like q and all of h but its head, depend only on ``program.key``.
    """
    pattern = fill(program)
    if pattern.slots is None or pattern.slots.size != variable:
        inverse = np.empty_like(pattern.permutation)
        inverse[pattern.permutation] = np.arange(inverse.size)
        pattern.slots = inverse[:variable]
        pattern.template_q, pattern.template_h = program.q.copy(), program.h.copy()
    return pattern


def clear() -> None:
    """Forget every cached pattern and solver: the next solve of each structure builds a new one."""
    _PATTERNS.clear()


def cached(key: Hashable) -> _Pattern | None:
    """The pattern cached under ``key`` if :func:`template` set it up, else None."""
    pattern = _PATTERNS.get(key)
    return pattern if pattern is not None and pattern.slots is not None else None


def _second_try(solution, pattern: _Pattern, q: np.ndarray, h: np.ndarray):
    """``solution`` if it is clean, else a new equilibrated solver's answer on the filled pattern
    (with the iterations and time of both tries)."""
    if str(solution.status) in _CLEAN:
        return solution, int(solution.iterations), float(solution.solve_time)
    second = clarabel.DefaultSolver(pattern.P, q, pattern.A, h, pattern.cones, _EQUILIBRATED).solve()
    return (second, int(solution.iterations) + int(second.iterations),
            float(solution.solve_time) + float(second.solve_time))


def _fixed(pattern: _Pattern, q: np.ndarray) -> bool:
    """Whether nothing can change ``q`` (the template's, or a read-only array owning its data), so
    that the pattern may keep it as its solver's q by identity."""
    return q is pattern.template_q or (q.base is None and not q.flags.writeable)


def _kept(pattern: _Pattern, q: np.ndarray) -> np.ndarray:
    """What the pattern keeps as its solver's q: ``q`` itself if it is fixed, else a copy."""
    return q if _fixed(pattern, q) else q.copy()


def _run(pattern: _Pattern, q: np.ndarray, h: np.ndarray, reuse: bool):
    if reuse and pattern.solver is not None:
        solver = pattern.solver
        if pattern.q is q or (pattern.q is not None and np.array_equal(pattern.q, q)):
            solver.update(A=pattern.A.data, b=h)
            if pattern.q is not q and _fixed(pattern, q):
                pattern.q = q
        else:
            solver.update(A=pattern.A.data, b=h, q=q)
            pattern.q = _kept(pattern, q)
    else:
        solver = clarabel.DefaultSolver(pattern.P, q, pattern.A, h, pattern.cones, _SETTINGS)
        if reuse:
            pattern.solver, pattern.q = solver, _kept(pattern, q)
    return _second_try(solver.solve(), pattern, q, h)


def _as_is(values: list) -> list:
    return values


def _raw(answer: tuple, reuse: bool, convert=np.asarray) -> RawSolution:
    solution, iterations, seconds = answer
    raw = str(solution.status)
    return RawSolution(_CLEAN.get(raw, "unclear"), raw, convert(solution.x), convert(solution.z),
                       float(solution.obj_val), None if reuse else seconds, iterations)


def solve_filled(program: ConeProgram, pattern: _Pattern, reuse: bool = True) -> RawSolution:
    """Run Clarabel on a filled pattern (the solve step)."""
    return _raw(_run(pattern, program.q, program.h, reuse), reuse)


def solve_values(pattern: _Pattern, values: list[float], h_head: tuple[float, ...],
                 reuse: bool = True) -> RawSolution:
    """Refill a :func:`template` pattern's variable entries and the head of h, and solve.

    ``x`` and ``z`` of the result are plain lists (the small-k hot path avoids numpy on them).
    """
    h = pattern.template_h
    h[: len(h_head)] = h_head
    if reuse and pattern.solver is not None and pattern.q is pattern.template_q:
        # the solver holds this structure's constants: update only the data-dependent entries
        pattern.solver.update(A=(pattern.slots, values), b=h)
        solution = pattern.solver.solve()
        if str(solution.status) not in _CLEAN:          # the second try needs the whole of A
            pattern.A.data[pattern.slots] = values
        return _raw(_second_try(solution, pattern, pattern.template_q, h), reuse, _as_is)
    pattern.A.data[pattern.slots] = values
    return _raw(_run(pattern, pattern.template_q, h, reuse), reuse, _as_is)


def solve(program: ConeProgram, reuse: bool = True) -> RawSolution:
    """Fill and solve ``program`` with Clarabel."""
    return solve_filled(program, fill(program), reuse)
