"""The friction checks made only for the moves the search keeps give the search that checking every
carry gives (``_Search.eager_friction``, the reference):

- the same plan, or the same no-plan verdict (the message but its counts of refused moves, which
  count only the refusals found), from the same search: the same nodes claimed, level by level;
- far fewer friction checks, and none missing: every claimed move's carries are checked;
- a carry asked for (``_Search.carry``) gets the full verdict, checked on demand;
- with friction, the start configurations kept (their friction-held configurations labelled, found
  when a candidate plan needs them) are those of finding them at every candidate and sorting.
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
        outcome = str(exc).split("; moves ")[0]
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


@pytest.mark.parametrize("mu", [0.1, 0.6])
def test_the_start_configurations_kept_are_those_of_sorting_every_candidate(house_map, mu, monkeypatch):
    """_setup with friction labels the held configurations (friction_held.held_labels) and finds
    them in full only when asked (_Context.held_at): the same start configurations, in the same
    order, with the same held configurations, as finding them at every candidate and sorting."""
    seen = []

    def every(part, device, starts, mu, workers):  # the way before: every candidate, sorted
        seen.append(len(starts))
        qs = [q for q, _ in starts]
        held = dict(zip(qs, planner._friction_held_at(part, device, qs, mu, workers)))
        kept = sorted(starts, key=lambda e: (len(e[1]) + len(held[e[0]]), abs(e[0][0] - 45) + abs(e[0][1] - 45)))
        kept = kept[:planner.MAX_FRICTION_STARTS]
        return kept, {q: tuple(h.label for h in held[q]) for q, _ in kept}, {q: held[q] for q, _ in kept}, {}

    from palmopt.graph import transition_graph

    graph = transition_graph(default_part(), DEVICE, mu, house_map, calibration_deg=1.0)  # (its edges give more waypoints)
    ctx = planner._setup(default_part(), DEVICE, mu, 1.0, 10.0, 10.0, house_map, None, None, graph)
    monkeypatch.setattr(planner, "_fewest_held", every)
    plain = planner._setup(default_part(), DEVICE, mu, 1.0, 10.0, 10.0, house_map, None, None, graph)
    assert seen[0] > planner.MAX_FRICTION_STARTS
    assert [(q, [s.label for s in states]) for q, states in ctx.starts] == [(q, [s.label for s in states]) for q, states in plain.starts]
    assert ctx.held_labels == plain.held_labels and not ctx.held  # labelled only
    assert {q: [h.to_dict() for h in ctx.held_at(q)] for q, _ in ctx.starts} == {q: [h.to_dict() for h in hs] for q, hs in plain.held.items()}
