"""The frictionless plan's shortcuts give what the long way gives.

- a certification without its friction margin (``certify_transition(friction_margin=False)``, as
  the planner asks for its candidates' transitions) has every other field and the verdict of the
  full one, and :func:`palmopt.certify.add_friction_margin` then gives the full certificate;
- the transitions' 'until' points of one walk (``planner._transition_untils``) are :func:`_until`'s.
"""

from __future__ import annotations

import pytest

from palmopt.certify import add_friction_margin, certify_transition
from palmopt.device import Device
from palmopt.parts import default_part
from palmopt.planner import _Search, _transition_untils, _until, candidate_waypoints
from palmopt.regions import regions
from palmopt.walk import walks_from

DEVICE = Device()


@pytest.fixture(scope="module")
def house_map():
    return regions(default_part(), DEVICE)


def _search(house_map, mu: float) -> _Search:
    s = _Search(default_part(), DEVICE, house_map, mu, 1.0)
    s.waypoints = candidate_waypoints(DEVICE, 1.0, 10.0)
    s.waypoint_set = frozenset(s.waypoints)
    return s


@pytest.mark.parametrize("mu, end", [(0.0, (70.0, 40.0)), (0.3, (80.0, 40.0)), (0.3, (70.0, 40.0))])
def test_the_friction_margin_left_out_and_added_later_is_the_full_certificate(mu, end):
    part, crossing = default_part(), (67.1624, 40.0)  # L:1-2 tips onto R:3-4 (tests/test_planner.py)
    full = certify_transition(part, DEVICE, mu, "L:1-2", "R:3-4", crossing, end)
    lean = certify_transition(part, DEVICE, mu, "L:1-2", "R:3-4", crossing, end, friction_margin=False)
    assert (lean.certified, lean.reason) == (full.certified, full.reason)
    moved = full.must_move_status == "infeasible"
    assert lean.friction_margin is None and (lean.margin_due is not None) == moved
    assert {k: v for k, v in lean.to_dict().items() if k != "friction_margin"} == \
           {k: v for k, v in full.to_dict().items() if k != "friction_margin"}
    assert add_friction_margin(part, DEVICE, lean).to_dict() == full.to_dict()
    assert lean.margin_due is None
    if moved and mu > 0:
        assert 0.0 < full.friction_margin < 0.05  # mu_min at (80, 40) is just above 0.3


def test_the_until_points_of_one_walk_are_those_of_the_chain_search(house_map):
    s = _search(house_map, 0.0)
    keys = [(label, a, b) for label in ("L:1-2", "R:3-4", "L:2-3") for a in [(30.0, 40.0), (50.0, 70.0), (10.0, 30.0)]
            for b in s.waypoints if b != a and s.depth(label, a) > 0]
    walked = walks_from(house_map, keys)
    compared = 0
    for (_, _, b), w in zip(keys, walked):
        expected = [(c, until) for c, until in _until(w.crossings, b) if c.piece.kind == "transition"]
        got = _transition_untils(w.crossings, b)
        assert [(c, u) for c, u in got] == expected  # the same crossings and the same floats
        compared += len(got) > 0 and len(w.crossings) > 1
    assert compared > 20  # walks with a transition and another crossing after it
