"""Running cvxpy models: Parameter caching (DPP), solver options, status mapping, timings.

A *model builder* returns ``(problem, handles)`` where ``handles`` maps names to Parameters,
Variables and Constraints. With caching the builder runs once per structure key with Parameters and
later solves only assign parameter values; ``fresh`` builds a new Problem with constants each time.

>>> import cvxpy as cp
>>> def build(data):
...     x = cp.Variable()
...     return cp.Problem(cp.Minimize(x), [x >= data["lo"]]), {"x": x}
>>> raw, handles, build_time, solve_time = solve_model(("doc",), build, {"lo": 2.0}, "CLARABEL", fresh=False)
>>> raw.outcome, round(float(handles["x"].value), 6)
('solved', 2.0)
"""

from __future__ import annotations

import time
from typing import Any, Callable, Hashable

import numpy as np

from formulations.cone_program import RawSolution

SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000},
    "ECOS": {},
    "CLARABEL": {},
    "HIGHS": {},
}

_MODELS: dict[Hashable, tuple[Any, dict[str, Any], dict[str, Any]]] = {}


def _outcome(status: str) -> str:
    return {"optimal": "solved", "infeasible": "primal_infeasible",
            "unbounded": "dual_infeasible"}.get(status, "unclear")


def solve_model(key: Hashable, build: Callable[[dict], tuple[Any, dict]], data: dict[str, Any],
                solver: str, fresh: bool) -> tuple[RawSolution, dict[str, Any], float, float]:
    """Build (or refill) and solve a model; returns the raw solution, handles, build and solve time.

    ``data`` maps parameter names to numpy values. The builder receives either these values
    (fresh) or cvxpy Parameters of the same shapes (cached).
    """
    import cvxpy as cp

    start = time.perf_counter()
    if fresh:
        problem, handles = build(data)
    else:
        entry = _MODELS.get(key)
        if entry is None:
            parameters = {name: cp.Parameter(np.shape(value), name=name)
                          for name, value in data.items()}
            problem, handles = build(parameters)
            entry = (problem, handles, parameters)
            _MODELS[key] = entry
        problem, handles, parameters = entry
        for name, value in data.items():
            parameters[name].value = value
    built = time.perf_counter()
    try:
        problem.solve(solver=solver, **SOLVER_OPTIONS.get(solver, {}))
        status = str(problem.status)
    except cp.error.SolverError as error:
        status = f"solver_error: {error}"
    solved = time.perf_counter()
    stats = problem.solver_stats
    solver_time = getattr(stats, "solve_time", None) if stats is not None else None
    value = problem.value if problem.value is not None else np.nan
    raw = RawSolution(_outcome(status), status, None, None, float(value),
                      None if solver_time is None else float(solver_time),
                      getattr(stats, "num_iters", None) if stats is not None else None)
    return raw, handles, built - start, solved - built
