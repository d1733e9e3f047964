"""The planner's search shortcuts give what the long way gives.

- a motion that crosses nothing and passes farther than the calibration shifts reach from every boundary
  chord skips its four shifted walks (``_Search._not_clear``): the carries are exactly those computed with
  every shifted walk, and the shortcut is taken for many of them;
- the shifted walks made only for the carries a plan uses (``_Search.check_shifts``) refuse what walking
  them with every carry refuses;
- the breadth-first search on arrays finds the candidate plans a plain one-move-at-a-time search finds;
- the closed-form hold statuses computed per row in one call are those of one call each.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from palmopt.certify import _held_closed_form  # one configuration per call: the reference
from palmopt.device import Device
from palmopt.parts import default_part
from palmopt import planner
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
    """Every carry of ``labels`` from ``starts``, their shifted motions checked too."""
    keys = [(label, a, b) for label in labels for a in starts if search.depth(label, a) > 0 for b in search.waypoints if b != a]
    search.check_shifts([k for k in keys if search.carry(*k)[0] is not None])
    out = {}
    for key in keys:
        final, crossings, margin, why = search.carry(*key)
        out[key] = (final, margin if final else None, why, tuple((c.from_label, c.to_label, c.at) for c in crossings))
    return out


def test_skipping_the_shifted_walks_of_clear_motions_changes_no_carry(house_map, monkeypatch):
    labels, starts = ["L:1-2", "R:0-1", "L:2-3"], [(30.0, 40.0), (60.0, 60.0), (10.0, 30.0), (50.0, 70.0)]
    skipped = []
    original = _Search._not_clear

    def counting(self, label, keys, reach):
        kept = original(self, label, keys, reach)
        skipped.append(len(keys) - len(kept))
        return kept

    monkeypatch.setattr(_Search, "_not_clear", counting)
    fast = _table(_search(house_map), labels, starts)
    monkeypatch.setattr(_Search, "_not_clear", lambda self, label, keys, reach: keys)
    slow = _table(_search(house_map), labels, starts)
    assert fast == slow and len(fast) > 500
    assert sum(skipped) > 100  # the shortcut is taken
    assert any(v[0] is None and "calibration-shifted" in v[2] for v in slow.values())  # and the check still refuses


def test_row_hold_statuses_are_those_of_single_calls(house_map):
    s = _search(house_map, mu=0.3)
    a = (30.0, 40.0)
    s.carry("L:1-2", a, (60.0, 60.0))  # the whole row from a, walked
    s.check_friction([("L:1-2", a, b) for b in s.waypoints if b != a])  # its friction checks, batched hold statuses
    judged = [(label, q) for (label, q) in s.held_statuses]
    assert judged
    for label, q in judged[:40]:
        assert s.held_statuses[(label, q)] == _held_closed_form(default_part(), DEVICE, label, np.asarray(q), 0.3)


def _plain_breadth_first(search, starts, waypoints, goal, max_moves):
    """The search as it was written before it ran on arrays: one move at a time, beliefs as sets."""
    level, seen, counter = [], {}, itertools.count()
    for q0, belief0 in starts:
        known = seen.setdefault(q0, [])
        if not any(map(belief0.issuperset, known)):
            known[:] = [b for b in known if not belief0 <= b] + [belief0]
            level.append((0.0, q0, belief0, None, None, q0))
    home_of = {q0: abs(q0[0] - 45.0) + abs(q0[1] - 45.0) for q0, _ in starts}
    for _depth in range(max_moves):
        children = []
        for node in level:
            motion, q, belief, _, _, q0 = node
            for q2 in waypoints:
                mv = search.move(belief, q, q2) if q2 != q else None
                if mv is None:
                    continue
                belief2 = frozenset(mv.final.values())
                if any(map(belief2.issuperset, seen.get(q2, ()))):
                    continue
                cost = motion + max(abs(q2[0] - q[0]), abs(q2[1] - q[1]))
                children.append((cost, home_of[q0], next(counter), (cost, q2, belief2, node, mv, q0)))
        children.sort(key=lambda c: c[:3])
        candidates, goals = [], []
        for _, _, order, entry in children:
            known = seen.setdefault(entry[1], [])
            if any(map(entry[2].issuperset, known)):
                continue
            known[:] = [b for b in known if not entry[2] <= b] + [entry[2]]
            if len(entry[2]) == 1 and (goal is None or goal in entry[2]):
                goals.append(entry)
            candidates.append((len(entry[2]), entry[0], order, entry))
        if goals:
            return [_path(e) for e in goals]
        candidates.sort(key=lambda c: c[:3])
        level = [c[3] for c in candidates[:planner.MAX_LEVEL_NODES]]
    return []


def _path(node):
    path = []
    while node[3] is not None:
        path.append((node[1], tuple(sorted(node[4].final.items()))))
        node = node[3]
    return node[1], path[::-1]


@pytest.fixture(scope="module")
def house_context(house_map):
    return planner._setup(default_part(), DEVICE, 0.0, 1.0, 10.0, 10.0, house_map, None, None)


@pytest.mark.parametrize("goal", [None, "R:0-1"])
def test_the_array_search_finds_what_a_plain_search_finds(house_context, goal):
    ctx = house_context  # the carries computed for one goal serve the other
    starts = [(q0, frozenset(s.label for s in states)) for q0, states in ctx.starts[:6]]
    found = planner._breadth_first(ctx.search, starts, ctx.waypoints, goal)
    assert found and ctx.search.depth_reached >= 2
    got = [(q0, [(b, tuple(sorted(mv.final.items()))) for b, mv in zip(path, moves)]) for q0, path, moves in found]
    assert got == _plain_breadth_first(ctx.search, starts, ctx.waypoints, goal, ctx.search.depth_reached)
    # every node's move was recorded, each move robust for the belief it starts from
    assert ctx.search.claimed and all(ctx.search.move(b, q, q2) is not None for b, q, q2 in ctx.search.claimed[:200])


def test_friction_held_start_configurations_found_in_workers_are_those_found_here():
    """With friction and workers > 1 the start configurations' friction-held configurations are
    found in forked processes: the same answers as in one process (the carries' tests always run
    in the calling process)."""
    qs = [(45.0, 50.0), (60.0, 40.0), (30.0, 70.0)]
    held_here = planner._friction_held_at(default_part(), DEVICE, qs, 0.3, 1)
    held_there = planner._friction_held_at(default_part(), DEVICE, qs, 0.3, 2)
    assert [[h.to_dict() for h in hs] for hs in held_there] == [[h.to_dict() for h in hs] for hs in held_here]
    assert any(held_here)  # friction holds something at one of them
