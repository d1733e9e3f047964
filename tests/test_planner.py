"""Robust plans, checked by the quasistatic model, and the friction certification of transitions."""

from __future__ import annotations

import functools
import math

import pytest

from palmopt.certify import certify_transition
from palmopt.continuation import follow
from palmopt.device import Device
from palmopt.errors import NoPlanError, PlanningError
from palmopt.part import Part
from palmopt.parts import default_part
from palmopt.planner import DEFAULT_CALIBRATION_DEG, plan, verify_quasistatic
from palmopt.regions import regions
from palmopt.states import stable_states

DEVICE = Device()


@functools.lru_cache(maxsize=None)
def _house():
    part = default_part()
    return part, regions(part, DEVICE)


@functools.lru_cache(maxsize=None)
def _frictionless_plan():
    part, region_map = _house()
    return plan(part, mu_max=0.0, calibration_deg=1.0, region_map=region_map)


def test_a_plan_from_an_unknown_start_brings_every_start_state_to_the_goal():
    p = _frictionless_plan()
    part = p.part
    start = DEVICE.configuration(*p.start_deg)
    assert {s.label for s in p.start_states} == {s.label for s in stable_states(part, DEVICE, start)}
    path = [start] + [DEVICE.configuration(*w) for w in p.waypoints]
    for s in p.start_states:  # the quasistatic model, which knows nothing of the region map
        run = follow(part, DEVICE, s.label, path)
        assert run.outcome == "resting" and p.goal in run.final.identities
    assert p.final.label == p.goal and p.steps[-1].expected == (p.goal,)
    assert verify_quasistatic(p) == []  # and with every waypoint shifted by +-calibration


def test_every_expected_state_exists_robustly_at_its_waypoint():
    p = _frictionless_plan()
    _, region_map = _house()
    for step in p.steps:
        here = {s.label for s in stable_states(p.part, DEVICE, DEVICE.configuration(*step.waypoint_deg))}
        for label in step.expected:
            assert label in here
            assert region_map[label].depth(*step.waypoint_deg) >= p.calibration_deg * math.sqrt(2) - 1e-9
        assert step.calibration_margin_deg >= p.calibration_deg


def test_a_known_start_plan_reaches_the_asked_goal():
    part, region_map = _house()
    p = plan(part, goal="R:0-1", start="L:0-1", mu_max=0.0, start_deg=(45.0, 50.0), region_map=region_map)
    assert p.goal == "R:0-1" and [s.label for s in p.start_states] == ["L:0-1"]
    assert verify_quasistatic(p) == []


def test_no_plan_can_tell_the_states_of_a_square_apart():
    square = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]], name="square")
    # the symmetry: every move maps the four states to four states, so the exhaustive search ends
    with pytest.raises(NoPlanError, match=r"no robust plan brings the start states .* to a single state: "
                                          r"the search over all \d+ candidate waypoints is exhaustive"):
        plan(square, mu_max=0.0, calibration_deg=1.0, grid_step_deg=15.0)


@pytest.mark.parametrize("kwargs,error,message", [
    ({"goal": "L:9-9"}, PlanningError, r"unknown goal state 'L:9-9'; the part's states are L:0-1, "),
    ({"start": "R:7-7", "start_deg": (45.0, 50.0)}, PlanningError, r"unknown start state 'R:7-7' at \(45.0, 50.0\); the states there are "),
    ({"mu_max": -0.1}, PlanningError, r"mu_max must be a number in \[0, 2\], got -0.1"),
    ({"calibration_deg": 20}, PlanningError, r"calibration_deg must be in \[0, 10\] degrees, got 20"),
    ({"speed_deg_s": 0}, PlanningError, r"speed_deg_s must be in \(0, 180\] deg/s, got 0"),
    ({"workers": 0}, PlanningError, r"workers must be a whole number >= 1, got 0"),
    ({"start_deg": (45.0, 45.0)}, NoPlanError, r"start configuration \(45.0, 45.0\) is within calibration_deg of a region boundary"),
])
def test_bad_plan_requests(kwargs, error, message):
    part, region_map = _house()
    with pytest.raises(error, match=message):
        plan(part, region_map=region_map, **kwargs)


def test_a_transition_is_certified_only_where_friction_cannot_hold_the_part(monkeypatch):
    import palmopt.certify

    part, _ = _house()
    # L:1-2 tips onto its roof R:3-4 at phi_L = 67.1624 (phi_R = 40) without friction; it releases enough
    # energy to roll on past R:3-4 into L:2-3 by the impact-aware margin, so it is refused as it is ...
    crossing = (67.1624, 40.0)
    refused = certify_transition(part, DEVICE, 0.0, "L:1-2", "R:3-4", crossing, (70.0, 40.0))
    assert not refused.certified and refused.overshoot_risk and refused.overshoot_beyond == "L:2-3"
    assert "may overshoot its landing state R:3-4" in refused.reason and refused.impact_energy_margin_j < 0
    # ... and the friction part of the certificate is checked with the overshoot rule off
    monkeypatch.setattr(palmopt.certify, "ENFORCE_OVERSHOOT", False)
    assert certify_transition(part, DEVICE, 0.0, "L:1-2", "R:3-4", crossing, (70.0, 40.0)).certified
    held = certify_transition(part, DEVICE, 0.3, "L:1-2", "R:3-4", crossing, (70.0, 40.0))
    assert not held.certified and "friction up to mu_max = 0.3 can hold L:1-2" in held.reason
    cert = certify_transition(part, DEVICE, 0.3, "L:1-2", "R:3-4", crossing, (80.0, 40.0))
    assert cert.certified, cert.reason
    assert cert.must_move_status == "infeasible" and cert.farkas_wrench is not None
    assert 0.0 < cert.friction_margin < 0.05            # mu_min at (80, 40) is just above 0.3
    (x0, _), (x1, _) = cert.release_span_deg
    assert x0 == pytest.approx(67.1624) and 79.0 < x1 < 80.0  # friction may hold it ~12.7 deg further
    assert cert.landing == "R:3-4"


def test_a_plan_file_round_trips_and_the_simulator_reads_it(tmp_path):
    import json

    from palmopt.plan_io import load_plan, plan_to_dict, save_plan
    from palmopt.sim import read_plan

    p = _frictionless_plan()
    path = tmp_path / "house.plan.json"
    save_plan(p, path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "palmopt-plan/1"
    assert [list(w.values()) for w in doc["waypoints"]] == [list(w) for w in p.waypoints]
    assert {s["label"] for s in doc["start"]["states"]} == {s.label for s in p.start_states}
    assert doc["final"]["label"] == p.goal
    for step in doc["steps"]:
        for t in step["transitions"]:
            if t["kind"] == "transition":
                assert t["certificate"]["certified"] is True
                assert t["certificate"]["must_move"]["status"] == "infeasible"
    back = load_plan(path)
    assert back.waypoints == p.waypoints and back.goal == p.goal
    assert back.final.theta_deg == pytest.approx(p.final.theta_deg, abs=1e-9)
    assert plan_to_dict(back)["final"] == doc["final"]
    view = read_plan(doc)  # the independent judge accepts the file
    assert view.final_label == p.goal and len(view.waypoints_deg) == len(p.waypoints)


def test_a_friction_certified_plan_holds_in_the_physics_simulation():
    """Known start R:2-3 (roof edge on the right palm) to L:0-1 at mu_max 0.3: one tilt past where
    friction must let go. The independent simulator runs it at mu = 0, 0.3 and two draws between,
    each with its own calibration errors within +-1 degree."""
    from palmopt.plan_io import plan_to_dict
    from palmopt.sim import verify

    part, region_map = _house()
    p = plan(part, goal="L:0-1", start="R:2-3", mu_max=0.3, start_deg=(45.0, 50.0), region_map=region_map)
    transitions = [r for s in p.steps for r in s.transitions if r.kind == "transition"]
    assert transitions and all(r.certificate["certified"] for r in transitions)
    assert all(r.certificate["friction_margin"] > 0 for r in transitions)
    report = verify(plan_to_dict(p), trials=4, seed=1, include_drops=False)
    assert report.success_rate == 1.0, report.table()


def test_a_known_start_that_is_the_goal_needs_no_motion():
    part, region_map = _house()
    p = plan(part, goal="L:0-1", start="L:0-1", mu_max=0.3, start_deg=(45.0, 50.0), region_map=region_map)
    assert p.waypoints == [] and p.goal == "L:0-1" and p.final.label == "L:0-1"
    assert verify_quasistatic(p) == []


def test_a_plan_given_the_transition_graph_is_the_plan_that_builds_it():
    """With friction the planner takes its forcing waypoints from the transition graph; a graph
    passed in (as the pipeline does) gives the same plan, and one built for other settings is refused."""
    from palmopt.graph import transition_graph

    part, device = default_part(), Device()
    region_map = regions(part, device)
    kwargs = dict(goal="L:4-0", start="R:0-1", mu_max=0.3, start_deg=(45.0, 50.0), region_map=region_map)
    graph = transition_graph(part, device, 0.3, region_map, calibration_deg=DEFAULT_CALIBRATION_DEG)
    assert plan(part, graph=graph, **kwargs).to_json() == plan(part, **kwargs).to_json()
    other = graph.copy()
    other.graph["calibration_deg"] = 0.0  # as transition_graph(part, device, 0.3, region_map) says of itself
    with pytest.raises(PlanningError, match=r"graph was built for .*'house', 0.3, 0.0.*this plan asks for .*'house', 0.3, 1.0"):
        plan(part, graph=other, **kwargs)
    with pytest.raises(PlanningError, match="graph must come with the region_map it was built on"):
        plan(part, graph=graph, **{**kwargs, "region_map": regions(part, device)})
