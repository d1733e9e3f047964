"""The simulator's bookkeeping: classification of known poses, contact exactly on the palm lines,
non-convex outlines, determinism, replay of a trial from its record, the spawn pool, plan errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pymunk
import pytest

from palmopt.device import Device
from palmopt.errors import SimulationError
from palmopt.part import Part
from palmopt.sim import DROP, Pose, World, classify_pose, execute, one_waypoint_plan, read_plan, run_trial, verify
from palmopt.sim.drive import Watchdog, settle
from palmopt.sim.placement import palm_gaps, place
from palmopt.sim.shapes import convex_pieces
from palmopt.sim.verify import _pool, trial_specs

DEVICE = Device()
HOUSE = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.04], [0.02, 0.06], [0, 0.04]], name="house")
SQUARE = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]], mu_max=0.4, name="square")
ELL = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.015], [0.015, 0.015], [0.015, 0.04], [0, 0.04]], name="ell")


def rotate(theta_deg: float, v) -> np.ndarray:
    t = math.radians(theta_deg)
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]) @ np.asarray(v, dtype=float)


def pose_with_vertex_in_hinge(part: Part, theta_deg: float, vertex: int) -> tuple[float, float]:
    """The centre of mass when ``vertex`` sits at the hinge: com = R(theta) (c - v)."""
    return tuple(rotate(theta_deg, part.center_of_mass - part.vertices[vertex]))  # type: ignore[return-value]


# Closed-form house poses, each with one vertex in the hinge (checked by hand: every other vertex
# lies above both palm lines and the centre of mass above the flush edge):
HOUSE_CASES = [
    ((60.0, 20.0), 20.0, 0, "R:0-1", "L:0|R:0-1"),  # edge 0 -> 1 along u_R
    ((30.0, 50.0), 60.0, 0, "L:4-0", "L:4-0|R:0"),  # edge 4 -> 0 along -u_L
    ((45.0, 45.0), 180.0, 3, "L:2-3|R:3-4", "L:2-3|R:3-4"),  # upside down on its roof: a double flush
]


@pytest.mark.parametrize("config, theta, vertex, label, formation", HOUSE_CASES)
def test_house_round_trip_through_classification_and_physics(config, theta, vertex, label, formation):
    com = pose_with_vertex_in_hinge(HOUSE, theta, vertex)
    c = classify_pose(HOUSE, 0.3, math.radians(config[0]), math.radians(config[1]), math.radians(theta), com)
    assert (c.label, c.formation) == (label, formation)
    assert c.gaps["L"] == pytest.approx(0.0, abs=1e-12) and c.gaps["R"] == pytest.approx(0.0, abs=1e-12)
    plan = one_waypoint_plan(HOUSE, DEVICE, config, [(label, theta, com)], config, label)
    r = execute(HOUSE, DEVICE, plan, 0.0, plan["start"]["states"][0])
    assert (r.start_label, r.final_label, r.flags) == (label, label, [])
    assert (r.final_theta_deg - theta + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=0.05)
    assert np.allclose(r.final_com, com, atol=5e-5)


def test_vertex_vertex_and_untouched_labels():
    on_vertices = classify_pose(SQUARE, 0.3, math.radians(45), math.radians(45), 0.0, (0.0, 0.02))
    assert (on_vertices.label, on_vertices.flush) == ("L:0|R:1", {"L": None, "R": None})
    floating = classify_pose(SQUARE, 0.3, math.radians(45), math.radians(45), 0.0, (0.0, 0.1))
    assert (floating.label, floating.formation) == (None, "L:-|R:-")
    beyond = classify_pose(SQUARE, 0.3, math.radians(45), math.radians(45), 0.0, rotate(45, (0.4, 0.01)))
    assert beyond.label is None  # on the right palm's line, but past its end


def test_contact_surface_is_the_palm_line():
    world = World(SQUARE, DEVICE, 45.0, 45.0, 0.0)
    place(world, 45.0, (0.0, 0.01 * math.sqrt(2) + 0.002))
    assert settle(world, Watchdog(world))
    gaps = palm_gaps(world)
    slop = world.settings.collision_slop_m
    assert all(-2.5 * slop < g <= 0.0 for g in gaps), gaps
    assert world.body.mass == SQUARE.mass and world.body.moment == pytest.approx(SQUARE.inertia * 1e6)


def label_edges(label: str) -> list[tuple[int, int]]:
    return [tuple(int(k) for k in side[2:].split("-")) for side in label.split("|") if "-" in side[2:]]


def test_non_convex_part_uses_its_true_outline():
    pieces = convex_pieces(ELL.vertices.tolist())
    assert len(pieces) == 2 and sum(Part.from_vertices(p).area for p in pieces) == pytest.approx(ELL.area)
    world = World(ELL, DEVICE, 40.0, 50.0, 0.1)
    where = np.array([0.1, 0.2])
    world.set_pose(0.0, where)  # part point v is at where + (v - c)

    def shape_at(v) -> object:
        point = (where + np.asarray(v) - ELL.center_of_mass) * 1000.0
        return world.space.point_query_nearest(tuple(point), 0.0, pymunk.ShapeFilter())

    assert shape_at((0.03, 0.03)) is None  # in the notch: inside the hull, outside the outline
    assert shape_at((0.005, 0.035)) is not None and shape_at((0.035, 0.005)) is not None
    plan = one_waypoint_plan(ELL, DEVICE, (40, 50), [], (40, 50), "")
    for seed in range(3):
        r = execute(ELL, DEVICE, plan, 0.1, DROP, seed=seed)
        assert not r.flags and r.final_label is not None
        assert all(edge in ELL.hull_edges() for edge in label_edges(r.final_label)), r.final_label
        assert "3" not in r.final.formation  # the notch corner is no hull vertex: it never touches


def test_same_seed_same_result_bit_for_bit():
    plan = one_waypoint_plan(HOUSE, DEVICE, (30, 50), [], (50, 30), "")
    runs = [execute(HOUSE, DEVICE, plan, 0.2, DROP, (0.3, -0.2), 1.05, seed=7) for _ in range(2)]
    assert runs[0] == runs[1]
    a, b = (json.dumps({k: v for k, v in r.to_dict().items() if k != "wall_time_s"}) for r in runs)
    assert a == b
    other = execute(HOUSE, DEVICE, plan, 0.2, DROP, (0.3, -0.2), 1.05, seed=8)
    assert other.drop_theta_deg != runs[0].drop_theta_deg


def test_verify_is_reproducible_and_every_trial_replays_from_its_record():
    plan = one_waypoint_plan(SQUARE, DEVICE, (45, 45), [("L:3-0|R:0-1", 45.0, (0.0, 0.01 * math.sqrt(2)))], (35, 55),
                             "L:3-0|R:0-1", calibration_deg=0.5)
    first, second = (verify(plan, trials=4, seed=5) for _ in range(2))
    assert first.trials == second.trials and first.table() == second.table()
    assert [t.spec.mu for t in first.trials] == [0.0, 0.0, 0.4, 0.4]  # ends of [0, mu_max] first
    assert {t.spec.start_label for t in first.trials} == {"L:3-0|R:0-1", "drop"}
    for t in first.trials:
        assert abs(t.spec.calibration_offsets_deg[0]) <= 0.5 and 0.9 <= t.spec.speed_scale <= 1.1
        replayed = run_trial(plan, json.loads(json.dumps(t.spec.to_dict())))
        assert replayed == t
    assert "mu=0.4" in first.table() and "drop" in first.table()


def test_spawn_pool_gives_the_in_process_results():
    plan = one_waypoint_plan(SQUARE, DEVICE, (45, 45), [("L:3-0|R:0-1", 45.0, (0.0, 0.01 * math.sqrt(2)))], (40, 50),
                             "L:3-0|R:0-1")
    specs = trial_specs(plan, 2, seed=3)
    pooled = sorted(_pool(plan, specs, processes=1), key=lambda r: r.spec.index)  # yielded as they finish
    assert pooled == [run_trial(plan, s) for s in specs]


@pytest.mark.parametrize("change, message", [
    ({"format": "palmopt-plan/0"}, "unknown plan format 'palmopt-plan/0'"),
    ({"waypoints": [{"phi_left_deg": 95, "phi_right_deg": 30}]}, "plan waypoint 0: phi_left 95 deg is outside"),
    ({"waypoints": "none"}, "plan waypoints must be a list"),
    ({"speed_deg_s": -1}, "plan speed_deg_s must be a positive number, got -1"),
    ({"start": {"phi_left_deg": 45, "phi_right_deg": 45}}, "plan start has no 'states' field"),
    ({"steps": []}, "plan steps must list one step per waypoint (1), got []"),
])
def test_bad_plans_are_one_line_simulation_errors(change, message):
    plan = {**one_waypoint_plan(SQUARE, DEVICE, (45, 45), [], (40, 50), "x"), **change}
    with pytest.raises(SimulationError) as err:
        read_plan(plan)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_bad_execution_inputs_are_simulation_errors():
    plan = one_waypoint_plan(SQUARE, DEVICE, (45, 45), [], (40, 50), "x")
    with pytest.raises(SimulationError, match="friction coefficient mu must be finite and >= 0, got -0.1"):
        execute(SQUARE, DEVICE, plan, -0.1, DROP)
    with pytest.raises(SimulationError, match="start must be a pose"):
        execute(SQUARE, DEVICE, plan, 0.1, "fall")
    with pytest.raises(SimulationError, match="speed_scale must be positive, got 0"):
        execute(SQUARE, DEVICE, plan, 0.1, Pose(45.0, (0.0, 0.02)), speed_scale=0)
    with pytest.raises(SimulationError, match="trials must be a positive integer, got 0"):
        verify(plan, trials=0, seed=1)
