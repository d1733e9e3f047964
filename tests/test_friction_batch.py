"""The planner's friction checks batched give what one crossing, one carry, one bisection at a time give.

- :func:`palmopt.certify.quick_rejects` on many real transition crossings of the house (its carries
  from a few waypoints at mu_max 0.3) answers what :func:`quick_reject` answers for each alone, and
  those answers include every kind of refusal and passes;
- the vectorised release screen (:func:`palmopt.impact.released_into`) is sound: wherever it says a
  release lands in the expected state, :func:`palmopt.certify.release_landing` (the potential curve
  and its descent) says so too; and it decides most release samples, so the curve is rarely built;
- the carries' verdicts computed in one batch (transitions screened in rounds across carries) are
  those of one carry per batch;
- friction_held's bisections of interval ends run side by side end where each alone ends, and its
  answers at many configurations at once are those at each alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from palmopt import certify
from palmopt.certify import QuickCheck, held_spans, quick_reject, quick_rejects, release_landing
from palmopt.device import Device
from palmopt.friction_held import _edges, _held, _held_many, friction_held, friction_held_many
from palmopt.impact import released_into
from palmopt.parts import default_part
from palmopt.planner import _Search, _until, candidate_waypoints
from palmopt.potential import PotentialCurve
from palmopt.regions import regions
from palmopt.walk import walks_from

DEVICE = Device()
MU = 0.3
STARTS = [(30.0, 40.0), (60.0, 60.0), (50.0, 30.0)]


@pytest.fixture(scope="module")
def house():
    part = default_part()
    region_map = regions(part, DEVICE)
    search = _Search(part, DEVICE, region_map, MU, 1.0)
    search.waypoints = candidate_waypoints(DEVICE, 1.0, 10.0)
    search.waypoint_set = frozenset(search.waypoints)
    keys = [(label, a, b) for label in sorted(region_map) for a in STARTS if search.depth(label, a) > 0
            for b in search.waypoints if b != a]
    walks = walks_from(region_map, keys)
    checks = [QuickCheck(c.from_label, c.at, until, c.to_label) for (_, _, b), w in zip(keys, walks) if w.outcome == "resting"
              for c, until in _until(w.crossings, b) if c.piece.kind == "transition"]
    return part, region_map, search, keys, list(dict.fromkeys(checks))


def test_batched_quick_rejects_are_those_of_single_calls(house):
    part, region_map, _, _, checks = house
    sample = checks[::3]
    batched = quick_rejects(part, DEVICE, MU, sample, 1.0, region_map)
    single = [quick_reject(part, DEVICE, MU, c.label, c.crossing_deg, c.until_deg, 1.0, c.expected, region_map) for c in sample]
    assert batched == single and len(sample) > 150
    kinds = {why.split(" (")[0].split(" at ")[0].split(" where ")[0][:24] for why in batched}
    assert "" in kinds and len(kinds) >= 3  # passes and several kinds of refusal
    # the release landings' refusals too: the same crossings, told to expect another state
    passing = [c for c, why in zip(sample, batched) if not why][:20]
    wrong = [c._replace(expected=next(lab for lab in sorted(region_map) if lab not in (c.label, c.expected))) for c in passing]
    refused = quick_rejects(part, DEVICE, MU, wrong, 1.0, region_map)
    assert refused == [quick_reject(part, DEVICE, MU, c.label, c.crossing_deg, c.until_deg, 1.0, c.expected, region_map)
                       for c in wrong]
    assert passing and all(why.startswith("released at") for why in refused)


def test_held_spans_are_those_of_single_stretches(house):
    part, _, _, _, checks = house
    stretches = [(c.label, c.crossing_deg, c.until_deg) for c in checks[:60]]
    together = held_spans(part, DEVICE, MU, stretches)
    assert all(np.array_equal(a, held_spans(part, DEVICE, MU, [s])[0]) for a, s in zip(together, stretches))
    x = np.array([s[1] for s in stretches])
    assert any(not np.array_equal(a, b) for a, b in zip(together, x))  # some are held beyond the crossing


def test_release_screen_is_sound_and_decides_most_samples(house, monkeypatch):
    part, region_map, _, _, checks = house
    samples = []
    for c in checks:
        x, u = np.asarray(c.crossing_deg), np.asarray(c.until_deg)
        samples += [(c, x, u, x + t * (u - x)) for t in (1e-6, 0.02, 0.1, 0.3)]
    decided = 0
    for c, x, u, q in samples[::2]:
        if not DEVICE.contains(*q):
            continue
        sure = bool(released_into(part, DEVICE, c.label, c.expected, q[None, :])[0])
        if sure:
            decided += 1
            assert release_landing(part, DEVICE, c.label, c.expected, q, x, u, region_map)[1] == ""
    assert decided > 0.5 * len(samples[::2])
    # a release that lands elsewhere is never passed by the screen: ask for the wrong landing state
    c, x, u, q = next(s for s in samples if release_landing(part, DEVICE, s[0].label, s[0].expected, s[3], s[1], s[2], region_map)[0]
                      is not None)
    wrong = next(label for label in region_map if label != c.expected and ":" in label and "|" not in label)
    assert not released_into(part, DEVICE, c.label, wrong, q[None, :])[0]


def test_batched_carry_verdicts_are_those_of_single_carries(house):
    part, region_map, search, keys, _ = house
    sample = keys[::7]
    together = search._verdicts(sample, walks_from(region_map, sample))
    alone = []
    for key in sample:
        fresh = _Search(part, DEVICE, region_map, MU, 1.0)
        alone += fresh._verdicts([key], walks_from(region_map, [key]))
    assert together == alone and len(sample) > 100
    assert any(v[0] is not None and v[1] for v in together) and any(v[0] is None for v in together)


def test_side_by_side_bisections_end_where_each_alone_ends():
    part = default_part()
    configs = [DEVICE.configuration(35.0, 50.0), DEVICE.configuration(60.0, 30.0)]
    curves = [PotentialCurve(part, config) for config in configs]
    requests = [(config, [("L", p.support[0]), ("R", p.support[1])], p.start + 0.25 * p.length, p.start + 0.75 * p.length)
                for config, curve in zip(configs, curves) for p in curve.pieces]
    together = _edges(part, 0.5, requests)
    assert together == [_edges(part, 0.5, [r])[0] for r in requests]
    groups = [(config, np.array(thetas), touching) for config, touching, *ends in requests
              for thetas in ([ends[0]], [ends[0], ends[1], 0.5 * (ends[0] + ends[1])])]
    assert [g.tolist() for g in _held_many(part, groups, 0.5)] == [_held(part, *g, 0.5).tolist() for g in groups]
    many = friction_held_many(part, DEVICE, configs, 0.5)
    assert [[h.to_dict() for h in found] for found in many] == [[h.to_dict() for h in friction_held(part, DEVICE, c, 0.5)]
                                                                 for c in configs]
    assert all(found for found in many)
    assert all(h.theta_range_deg[0] <= h.theta_deg <= h.theta_range_deg[1] for found in many for h in found)
