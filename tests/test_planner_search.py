"""The planner's search shortcuts give what the long way gives.

- a motion that crosses nothing and passes farther than the calibration shifts reach from every boundary
  chord skips its four shifted walks (``_Search._not_clear``): the carries are exactly those computed with
  every shifted walk, and the shortcut is taken for many of them;
- the closed-form hold statuses computed per row in one call are those of one call each.
"""

from __future__ import annotations

import numpy as np
import pytest

from palmopt.certify import _held_closed_form  # one configuration per call: the reference
from palmopt.device import Device
from palmopt.parts import default_part
from palmopt.planner import _Search, candidate_waypoints
from palmopt.regions import regions

DEVICE = Device()


@pytest.fixture(scope="module")
def house_map():
    return regions(default_part(), DEVICE)


def _search(house_map, mu=0.0):
    s = _Search(default_part(), DEVICE, house_map, mu, 1.0)
    s.waypoints = candidate_waypoints(DEVICE, 1.0, 10.0)
    s.waypoint_set = frozenset(s.waypoints)
    return s


def _table(search, labels, starts):
    out = {}
    for label in labels:
        for a in starts:
            if search.depth(label, a) > 0:
                for b in search.waypoints:
                    if b != a:
                        final, crossings, margin, why = search.carry(label, a, b)
                        out[(label, a, b)] = (final, margin, why, tuple((c.from_label, c.to_label, c.at) for c in crossings))
    return out


def test_skipping_the_shifted_walks_of_clear_motions_changes_no_carry(house_map, monkeypatch):
    labels, starts = ["L:1-2", "R:0-1", "L:2-3"], [(30.0, 40.0), (60.0, 60.0), (10.0, 30.0), (50.0, 70.0)]
    skipped = []
    original = _Search._not_clear

    def counting(self, label, a, targets, nominal, pending, reach):
        kept = original(self, label, a, targets, nominal, pending, reach)
        skipped.append(len(pending) - len(kept))
        return kept

    monkeypatch.setattr(_Search, "_not_clear", counting)
    fast = _table(_search(house_map), labels, starts)
    monkeypatch.setattr(_Search, "_not_clear", lambda self, label, a, targets, nominal, pending, reach: pending)
    slow = _table(_search(house_map), labels, starts)
    assert fast == slow and len(fast) > 500
    assert sum(skipped) > 100  # the shortcut is taken
    assert any(v[0] is None and "calibration-shifted" in v[2] for v in slow.values())  # and the check still refuses


def test_row_hold_statuses_are_those_of_single_calls(house_map):
    s = _search(house_map, mu=0.3)
    a = (30.0, 40.0)
    s.carry("L:1-2", a, (60.0, 60.0))  # the whole row from a, with its batched hold statuses
    judged = [(label, q) for (label, q) in s.held_statuses]
    assert judged
    for label, q in judged[:40]:
        assert s.held_statuses[(label, q)] == _held_closed_form(default_part(), DEVICE, label, np.asarray(q), 0.3)
