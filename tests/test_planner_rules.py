"""The planner's physical rules for waypoints and start configurations (steep palms, a V that
catches a dropped part), checked without a full search."""

from __future__ import annotations

import functools
import math

import pytest

from palmopt.device import Device
from palmopt.errors import PlanningError
from palmopt.parts import default_part
from palmopt.planner import (DROP_CATCH_FRACTION, MIN_PALM_DEG, MIN_STEEPER_PALM_DEG, candidate_waypoints, drop_reach,
                             min_start_palm_deg, plan)
from palmopt.regions import regions

DEVICE = Device()


@functools.lru_cache(maxsize=None)
def _house():
    part = default_part()
    return part, regions(part, DEVICE)


def test_no_candidate_waypoint_has_a_palm_flatter_than_the_floors():
    grid = candidate_waypoints(DEVICE, 1.0, 10.0)
    assert min(min(q) for q in grid) == MIN_PALM_DEG and min(max(q) for q in grid) == MIN_STEEPER_PALM_DEG
    assert (1.414214, 50.0) not in grid and (10.0, 50.0) in grid and (10.0, 30.0) in grid
    assert (10.0, 10.0) not in grid and (20.0, 20.0) not in grid and (20.0, 10.0) not in grid
    # the floors are parameters: 0 gives back the extremes the calibration allows
    loose = candidate_waypoints(DEVICE, 1.0, 10.0, min_palm_deg=0.0, min_steeper_deg=0.0)
    assert min(min(q) for q in loose) == pytest.approx(math.sqrt(2), abs=1e-6) and (10.0, 10.0) in loose


def test_drop_reach_is_the_far_side_of_the_inscribed_disc():
    part = default_part()
    r = part.diameter / 2
    # a 90-degree V: the disc's centre lies r / sin 45 from the hinge
    assert drop_reach(part, DEVICE, (45.0, 45.0)) == pytest.approx((r * math.sqrt(2) + r) / DEVICE.palm_length)
    # it grows without bound as the V closes
    assert drop_reach(part, DEVICE, (89.0, 89.0)) > 5 and drop_reach(part, DEVICE, (90.0, 90.0)) == math.inf
    assert drop_reach(part, DEVICE, (60.0, 60.0)) <= DROP_CATCH_FRACTION < drop_reach(part, DEVICE, (85.0, 85.0))


def test_a_start_with_a_flat_palm_is_refused_in_one_line():
    part, region_map = _house()
    assert min_start_palm_deg(0.3, 1.0) == pytest.approx(math.degrees(math.atan(0.3)) + 1.0)
    with pytest.raises(PlanningError, match=r"start configuration \(5\.0, 45\.0\) has a palm flatter than 10 degrees"):
        plan(part, mu_max=0.0, start_deg=(5.0, 45.0), region_map=region_map)
    with pytest.raises(PlanningError, match=r"flatter than 17\.7 degrees \(the least start slope at mu_max 0\.3"):
        plan(part, mu_max=0.3, start_deg=(15.0, 45.0), region_map=region_map)
    with pytest.raises(PlanningError, match=r"start configuration \(20\.0, 25\.0\) has no palm at least 30 degrees steep"):
        plan(part, mu_max=0.0, start_deg=(20.0, 25.0), region_map=region_map)


def test_an_unknown_start_in_a_narrow_v_is_refused_but_a_known_one_is_not():
    part, region_map = _house()
    with pytest.raises(PlanningError, match=r"start configuration \(88\.0, 85\.0\) is too narrow a V for a part dropped in"):
        plan(part, mu_max=0.0, start_deg=(88.0, 85.0), region_map=region_map)
    # a known start state was placed there, not dropped: the empty plan, already in the goal
    p = plan(part, mu_max=0.0, start="L:1-2", start_deg=(80.0, 80.0), region_map=region_map)
    assert p.waypoints == [] and p.goal == "L:1-2" and drop_reach(part, DEVICE, (80.0, 80.0)) > DROP_CATCH_FRACTION


def test_a_waypoint_with_a_friction_held_wedge_beside_the_expected_state_is_not_used():
    # the L-bracket's plan R:4-5 -> R:2-4 from (45, 50) via (30, 50) failed 129 of 200 simulated trials
    # at mu >= 0.1, resting in the wedge L:2|R:4 beside the expected L:1-2 (benchmarks/experiments.py)
    from palmopt.errors import NoPlanError
    from palmopt.friction_held import held_beside
    from palmopt.part_io import load_part
    from pathlib import Path

    part = load_part(Path(__file__).resolve().parent.parent / "examples" / "parts" / "l-bracket.json")
    assert "L:2|R:4" in held_beside(part, DEVICE, DEVICE.configuration(30.0, 50.0), 0.3, "L:1-2")
    with pytest.raises(NoPlanError, match=r"no robust plan brings the start states R:4-5 at \(45, 50\) to goal R:2-4"):
        plan(part, goal="R:2-4", start="R:4-5", mu_max=0.3, start_deg=(45.0, 50.0))
    # the same request without friction has no wedges to fear
    assert held_beside(part, DEVICE, DEVICE.configuration(30.0, 50.0), 0.0, "L:1-2") == []


def test_the_settling_rule_matches_the_simulator():
    # why MIN_STEEPER_PALM_DEG: at mu = 0 a kicked pseudotriangle keeps sliding between two shallow
    # palms but comes to rest when one palm is 30 degrees steep (benchmarks/settling_map.py)
    from palmopt.part_io import load_part
    from palmopt.sim import World
    from palmopt.sim.drive import Watchdog, settle
    from palmopt.sim.placement import place
    from palmopt.sim.world import MM_PER_M
    from palmopt.states import stable_states
    from pathlib import Path

    part = load_part(Path(__file__).resolve().parent.parent / "examples" / "parts" / "pseudotriangle.json")

    def rests(q: tuple[float, float]) -> list[bool]:
        out = []
        for state in stable_states(part, DEVICE, DEVICE.configuration(*q)):
            world = World(part, DEVICE, q[0], q[1], mu=0.0)
            place(world, state.theta_deg, state.com)
            v = math.sqrt(2.0 * 0.02 * 9.81 * part.diameter) * MM_PER_M  # 0.02 m g d of kinetic energy
            world.body.velocity = (v, 0.0)
            out.append(settle(world, Watchdog(world)))
        return out

    assert not all(rests((10.0, 10.0)))
    steep = rests((10.0, MIN_STEEPER_PALM_DEG))
    assert steep and all(steep)
