"""formulations' clarabel answers depend on the program alone, not on what the process solved before.

Clarabel's ``update`` rescales new data with the equilibration of the first data a solver was built
with, so the backend's reused solvers are unequilibrated (a refilled one answers like a new one) and
an unclear first try is answered by a new equilibrated solver (formulations/clarabel_backend.py).
The instances are real: the house's flush formations at mu 0.3 over the configuration space, and
the release brackets of tests/test_graph_speed.py, where min_friction's root search once failed
only after other tests had run in the same process.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import clarabel
import numpy as np
import scipy.sparse as sp

import formulations as fm
from formulations import clarabel_backend
from formulations.equilibrium import margin_program
from palmopt.device import Device
from palmopt.formation import flush_formation
from palmopt.parts import default_part

HOUSE = default_part()
DEVICE = Device()
ROOT = Path(__file__).resolve().parent.parent


def _formation(label: str, q, mu: float = 0.3) -> fm.ContactFormation:
    palm, edge = label[0], tuple(int(v) for v in label[2:].split("-"))
    return flush_formation(HOUSE, DEVICE.configuration(*q), palm, edge).contact_formation(HOUSE, mu)


def _grid() -> list[fm.ContactFormation]:
    """The house's flush formations (every palm and hull edge) on a grid of palm angles."""
    qs = [(a, b) for a in (25.0, 50.0, 75.0) for b in (25.0, 50.0, 75.0)]
    return [_formation(f"{palm}:{i}-{j}", q) for q in qs for palm in "LR" for i, j in HOUSE.hull_edges()]


def _brackets() -> list[fm.ContactFormation]:
    """Points along test_graph_speed's house release brackets (crossing x to end b), at mu 0.3."""
    cases = [("L:1-2", (64.586, 44.625), (76.826, 51.42)), ("L:0-1", (72.766, 72.138), (50.258, 36.678)),
             ("L:2-3", (50.411, 40.91), (47.957, 37.752))]
    return [_formation(label, np.add(x, t * np.subtract(b, x))) for label, x, b in cases for t in np.linspace(0, 1, 9)]


def _exact(value):
    """``value`` with every float as its exact hex digits and every array as its bytes; timings left out."""
    if dataclasses.is_dataclass(value):
        return {f.name: _exact(getattr(value, f.name)) for f in dataclasses.fields(value) if not f.name.endswith("_time")}
    if isinstance(value, np.ndarray):
        return [str(value.dtype), list(value.shape), value.tobytes().hex()]
    if isinstance(value, dict):
        return {str(k): _exact(v) for k, v in value.items()}
    if isinstance(value, (set, frozenset)):
        return sorted(_exact(v) for v in value)
    if isinstance(value, (list, tuple)):
        return [_exact(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value).hex()
    return value if value is None or isinstance(value, (bool, int, str)) else repr(value)


def _answers(formation: fm.ContactFormation, modes: bool = True) -> list:
    """The clarabel programs formulations makes of ``formation`` (the margin LP's hot path, the SOCP,
    the root search of min_friction, the robust SOCP and, with ``modes``, the mode LPs), exactly."""
    answers = [fm.equilibrium_margin(formation), fm.equilibrium_margin(formation, form="socp"),
               fm.min_friction(formation), fm.robust_margin(formation)]
    return _exact(answers + ([fm.enumerate_modes(formation, mu=(0.0, 0.3))] if modes else []))


def test_every_answer_is_the_cold_one_whatever_was_solved_before():
    formations = _grid() + _brackets()
    modes = [n % 6 == 0 for n in range(len(formations))]             # the mode LPs (20 ms each) for some
    cold = []
    for f, m in zip(formations, modes):
        clarabel_backend.clear()
        cold.append(_answers(f, m))
    clarabel_backend.clear()
    forward = [_answers(f, m) for f, m in zip(formations, modes)]     # each after all before it
    backward = [_answers(f, m) for f, m in zip(formations[::-1], modes[::-1])][::-1]  # after all after it too
    assert all(a == b for a, b in zip(forward, cold))
    assert all(a == b for a, b in zip(backward, cold))
    # the answers are real ones: held and released formations, and some release points undecided
    statuses = {a[0]["status"] for a in cold}
    assert {"feasible", "infeasible"} <= statuses


def test_a_fresh_process_answers_the_brackets_with_the_same_bits():
    child = subprocess.run([sys.executable, __file__], capture_output=True, text=True, cwd=ROOT, check=True)
    fresh = json.loads(child.stdout)
    for f in _grid():                                                 # a long history first
        _answers(f, modes=False)
    assert [_answers(f) for f in _brackets()] == fresh


def test_the_reused_and_the_fresh_solver_answer_alike():
    for f in _brackets():
        for form in ("lp", "socp"):
            reused = fm.equilibrium_margin(f, "clarabel", form)
            fresh = fm.equilibrium_margin(f, "clarabel-fresh", form)
            assert _exact(reused.replaced(backend="")) == _exact(fresh.replaced(backend=""))
            assert reused.solver_time is None and fresh.solver_time is not None


def test_an_unclear_first_try_is_answered_by_clarabels_equilibrated_solve():
    # min_friction's top check (mu 1e6) on a house formation that slides at mu 0.3: badly scaled,
    # the unequilibrated solve stalls (InsufficientProgress), Ruiz-equilibrated Clarabel solves it
    formation = _formation("L:2-3", (49.184, 39.331))
    mu = np.full(3, 1e6)
    program = margin_program(formation, "lp", mu)
    A = sp.csc_matrix((program.values, (program.rows, program.cols)), shape=(program.m, program.n))
    P = sp.csc_matrix((program.n, program.n))
    cones = clarabel_backend._cone_objects(program.cones)

    def solved(equilibrate: bool):
        return clarabel.DefaultSolver(P, program.q, A, program.h, cones,
                                      clarabel_backend.settings(equilibrate)).solve()

    first, second = solved(False), solved(True)
    assert str(first.status) == "InsufficientProgress" and str(second.status) == "Solved"
    for backend in ("clarabel", "clarabel-fresh", "clarabel"):       # the last one reuses the solver
        r = fm.equilibrium_margin(formation, backend, mu=mu)
        assert r.value == second.x[-1] < 0                # not held by any friction: min_friction says so
        assert r.iterations == first.iterations + second.iterations


if __name__ == "__main__":                                            # the fresh process of the test above
    print(json.dumps([_answers(f) for f in _brackets()]))
