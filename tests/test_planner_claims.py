"""The search's vectorised screens are the tests they stand for.

- ``planner._reached_before`` (whether a child's belief contains one reached before at its
  waypoint) is the subset test on every pair, done one at a time;
- a level's children screened by it claim exactly what the unscreened children claim
  (``planner._claim``), in the same order, and leave the same beliefs known at each waypoint.
"""

from __future__ import annotations

import numpy as np
import pytest

from palmopt import planner


class _Index:
    """The part of a search ``_reached_before`` and ``_claim`` read: waypoint indices, belief labels
    (and the memo of the seen masks as arrays)."""

    def __init__(self, waypoints):
        self.waypoint_index = {q: j for j, q in enumerate(waypoints)}
        self.words = 1
        self.seen_arrays = None

    def belief_of(self, mask: int) -> frozenset[str]:
        return frozenset(f"S{k}" for k in range(mask.bit_length()) if mask >> k & 1)


def _random_level(rng, waypoints, children: int, labels: int):
    seen = {}
    for q in waypoints[:-2]:  # two waypoints reached by nothing yet
        masks = sorted({int(m) for m in rng.integers(1, 1 << labels, size=int(rng.integers(0, 6)))})
        seen[q] = masks
    seen[(99.0, 99.0)] = [1]  # not a waypoint (a start given off the grid): never a child's
    target = rng.integers(0, len(waypoints), size=children)
    mask = rng.integers(1, 1 << labels, size=children).astype(np.uint64)
    return seen, target, mask


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reached_before_is_the_pairwise_subset_test(seed):
    rng = np.random.default_rng(seed)
    waypoints = [(float(x), float(y)) for x in range(10, 60, 10) for y in range(10, 60, 10)]
    seen, target, mask = _random_level(rng, waypoints, 4000, 7)
    got = planner._reached_before(_Index(waypoints), seen, waypoints, target, mask)
    want = [any((int(m) & b) == b for b in seen.get(waypoints[j], ())) for j, m in zip(target.tolist(), mask.tolist())]
    assert got.tolist() == want
    assert 0 < sum(want) < len(want)  # both answers occur
    assert not planner._reached_before(_Index(waypoints), {}, waypoints, target, mask).any()


@pytest.mark.parametrize("seed", [3, 4])
def test_screened_children_claim_what_all_children_claim(seed):
    rng = np.random.default_rng(seed)
    waypoints = [(float(x), float(y)) for x in range(10, 50, 10) for y in range(10, 50, 10)]
    seen, target, mask = _random_level(rng, waypoints, 3000, 6)
    level = [(float(k), waypoints[k % len(waypoints)], frozenset({"S0"}), None, None, waypoints[0]) for k in range(50)]
    parent = rng.integers(0, len(level), size=len(target))
    cost = rng.random(len(target))
    generated = np.arange(len(target))
    search = _Index(waypoints)

    def claims(keep):
        known = {q: list(m) for q, m in seen.items()}
        children = (parent[keep], target[keep], mask[keep][:, None], cost[keep], generated[keep], {})
        claimed, goals = planner._claim(search, level, children, known, waypoints, 0, False)
        return [(e[0], e[1], e[2], n is e[3], order) for e, n, order in claimed], goals, known

    everything = np.arange(len(target))
    screened = np.flatnonzero(~planner._reached_before(search, seen, waypoints, target, mask))
    assert 0 < len(screened) < len(target)
    assert claims(screened) == claims(everything)


def test_a_level_without_refused_moves_is_the_level_made_again():
    """After some of a level's moves are blacklisted, ``_without`` on its children gives what
    making the children again from the successor rows gives (the re-make of ``_breadth_first``)."""
    from palmopt.device import Device
    from palmopt.parts import default_part

    device = Device()
    ctx = planner._setup(default_part(), device, 0.0, 1.0, 10.0, 10.0, None, None, None)
    search, waypoints = ctx.search, ctx.waypoints
    starts = [(q0, frozenset(s.label for s in states)) for q0, states in ctx.starts[:8]]
    search.use_labels(label for _, belief in starts for label in belief)
    level = [(0.0, q0, belief, None, None, q0) for q0, belief in starts]
    wx, wy = np.array([q[0] for q in waypoints]), np.array([q[1] for q in waypoints])
    home = {q0: abs(q0[0] - 45.0) + abs(q0[1] - 45.0) for q0, _ in starts}
    seen = {q0: [search.mask_of(belief)] for q0, belief in starts}
    pool = planner._children(search, level, waypoints, wx, wy, home, None, seen)
    first = planner._first_children(pool, len(waypoints))
    # refuse the carries of a dozen of the moves the level would claim, and one that no node holds
    moves = [(label, level[n][1], waypoints[j]) for n, j in zip(first[0].tolist()[::7][:12], first[1].tolist()[::7][:12])
             for label in sorted(level[n][2])[:1]]
    refused = moves + [("R:0-1", (88.0, 88.0), waypoints[0])]
    for label, a, b in moves:
        search.blacklist(label, a, b, "refused by the test")
    again = planner._first_children(planner._children(search, level, waypoints, wx, wy, home, None, seen), len(waypoints))
    reduced = planner._first_children(planner._without(search, pool, level, set(refused)), len(waypoints))
    assert len(again[0]) < len(first[0])
    for ours, theirs in zip(reduced[:4], again[:4]):  # parents, targets, masks, costs
        assert np.array_equal(ours, theirs)
    # the generation order differs only in numbering: the same order
    assert np.array_equal(np.argsort(reduced[4]), np.argsort(again[4]))
