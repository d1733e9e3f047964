"""The friction checks made only for the moves the search keeps give the search that checking every
carry gives (``_Search.eager_friction``, the reference):

- the same plan, or the same no-plan verdict (the message but its counts of refused moves, which
  count only the refusals found), from the same search: the same nodes claimed, level by level;
- far fewer friction checks, and none missing: every claimed move's carries are checked;
- a carry asked for (``_Search.carry``) gets the full verdict, checked on demand.
"""

from __future__ import annotations

import pytest

from palmopt import planner
from palmopt.device import Device
from palmopt.errors import NoPlanError
from palmopt.parts import default_part
from palmopt.regions import regions

DEVICE = Device()


@pytest.fixture(scope="module")
def house_map():
    return regions(default_part(), DEVICE)


_RUNS: dict = {}


def _run(house_map, eager: bool, mu: float, grid: float = 20.0, start_deg=None, start=None, goal=None):
    """(the plan's JSON or the no-plan message without its counts, the search), once per request."""
    key = (eager, mu, grid, start_deg, start, goal)
    if key not in _RUNS:
        _RUNS[key] = _plan(house_map, eager, mu, grid, start_deg, start, goal)
    return _RUNS[key]


def _plan(house_map, eager, mu, grid, start_deg, start, goal):
    ctx = planner._setup(default_part(), DEVICE, mu, 1.0, 10.0, grid, house_map, start_deg, start)
    ctx.search.eager_friction = eager
    try:
        outcome = planner._solve(ctx, goal).to_json()
    except NoPlanError as exc:
        outcome = str(exc).split("; moves were rejected for")[0]
    return outcome, ctx.search


@pytest.mark.parametrize("mu, kwargs", [(0.3, {}), (0.0, {}),
                                        (0.3, {"grid": 10.0, "start_deg": (45.0, 50.0), "start": "R:0-1", "goal": "L:4-0"})])
def test_lazy_friction_checks_make_the_search_eager_checks_make(house_map, mu, kwargs):
    lazy, s = _run(house_map, False, mu, **kwargs)
    eager, e = _run(house_map, True, mu, **kwargs)
    assert lazy == eager
    assert s.claimed == e.claimed and len(s.claimed) > 20
    assert (s.smallest, s.exhaustive, s.depth_reached) == (e.smallest, e.exhaustive, e.depth_reached)
    # no claimed move rests on an unchecked carry
    assert not any((label, a, b) in s.unchecked for belief, a, b in s.claimed for label in belief)
    if "goal" in kwargs:
        assert lazy.startswith("{")  # a plan (a small search: every carry it walks crossing something is checked)
        return
    assert lazy.startswith("no robust plan") and s.exhaustive  # an exhaustive proof, checked in full
    assert len(s.unchecked) > 400  # carries never checked
    if mu > 0:
        assert len(s.quick) < 0.8 * len(e.quick)


def test_a_carry_asked_for_gets_the_full_verdict(house_map):
    _, s = _run(house_map, False, 0.3)
    _, e = _run(house_map, True, 0.3)
    keys = sorted(s.unchecked)[::3]
    assert len(keys) > 200
    assert [s.carry(*k) for k in keys] == [e.carry(*k) for k in keys]
    assert not s.unchecked.intersection(keys)
    assert any(e.carry(*k)[0] is None for k in keys) and any(e.carry(*k)[0] is not None for k in keys)
