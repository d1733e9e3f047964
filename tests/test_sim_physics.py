"""The simulator against closed forms: a square in a symmetric V, the tipping angle of a box with
an edge flush on one palm, jamming under a squeeze with friction, falling out; and a plan whose
waypoint sits on a tipping boundary is caught by verify."""

from __future__ import annotations

import math

import numpy as np
import pytest

from palmopt.device import Device
from palmopt.part import Part
from palmopt.sim import DROP, Pose, classify_pose, execute, one_waypoint_plan, verify
from palmopt.sim.placement import transport

DEVICE = Device()
SQUARE = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]], mu_max=0.5, name="square")
BOX = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.02], [0, 0.02]], mu_max=0.3, name="box")
#: Closed form: the box on its short edge 3-0 on the left palm, vertex 0 in the hinge, tips when its
#: centre of mass (0.02, 0.01) from vertex 0 crosses the vertical through the hinge: tan phi_L = 1/2.
TIP_DEG = math.degrees(math.atan(0.5))
BOX_START = (20.0, 5.0)
DOUBLE_FLUSH = {"L:3-0|R:0-1", "L:0-1|R:1-2", "L:1-2|R:2-3", "L:2-3|R:3-0"}


def rotate(theta_deg: float, v) -> tuple[float, float]:
    t = math.radians(theta_deg)
    return (math.cos(t) * v[0] - math.sin(t) * v[1], math.sin(t) * v[0] + math.cos(t) * v[1])


def box_on_short_edge(phi_left_deg: float) -> tuple[str, float, tuple[float, float]]:
    """(label, theta_deg, com) of the box with edge 3-0 flush on the left palm, vertex 0 in the hinge."""
    theta = 90.0 - phi_left_deg  # part direction 0 -> 3, (0, 1), turns onto u_L
    return ("L:3-0", theta, rotate(theta, BOX.center_of_mass))


def box_plan(waypoint_phi_left: float, calibration_deg: float = 0.0):
    return one_waypoint_plan(BOX, DEVICE, BOX_START, [box_on_short_edge(BOX_START[0])],
                             (waypoint_phi_left, BOX_START[1]), "R:0-1", calibration_deg=calibration_deg, speed_deg_s=5.0)


def square_drop(mu: float, seed: int):
    plan = one_waypoint_plan(SQUARE, DEVICE, (45, 45), [], (45, 45), "L:3-0|R:0-1")
    return execute(SQUARE, DEVICE, plan, mu, DROP, seed=seed)


def test_square_in_symmetric_v_rests_on_two_edges_without_friction():
    for seed in range(6):
        r = square_drop(0.0, seed)
        assert not r.flags, (seed, r.flags)
        assert r.final_label in DOUBLE_FLUSH, (seed, r.final_label)
        assert abs(r.final_theta_deg % 90.0 - 45.0) < 0.1, (seed, r.final_theta_deg)
        # both edges flush with the bottom vertex in the hinge: the centre of mass on the bisector
        assert r.final_com[0] == pytest.approx(0.0, abs=5e-5)
        assert r.final_com[1] == pytest.approx(0.01 * math.sqrt(2), abs=5e-5)


def test_square_with_friction_sometimes_wedges_on_two_vertices(record_property):
    """MECHANICS 3: with friction some drops rest on two vertices. Measured over 12 drops: 0 at
    mu = 0, 1 at mu = 0.2, 4 at mu = 0.5. Each wedge is checked to be friction-held: the same pose
    without friction slides into a double flush."""
    drops = 12
    wedged = {}
    for mu in (0.0, 0.2, 0.5):
        outcomes = [square_drop(mu, seed) for seed in range(drops)]
        assert all(not r.flags for r in outcomes)
        wedged[mu] = [r for r in outcomes if r.final_label not in DOUBLE_FLUSH]
        record_property(f"square wedged at mu={mu}", f"{len(wedged[mu])}/{drops} drops")
    assert len(wedged[0.0]) == 0 and 0 < len(wedged[0.2]) <= len(wedged[0.5])
    plan = one_waypoint_plan(SQUARE, DEVICE, (45, 45), [], (45, 45), "")
    for r in wedged[0.2] + wedged[0.5]:
        assert r.final_label.count("|") == 1 and "-" not in r.final_label, r.final_label  # "L:a|R:b"
        assert abs(r.final_theta_deg % 90.0 - 45.0) > 2.0  # not an edge-flush orientation
        released = execute(SQUARE, DEVICE, plan, 0.0, Pose(r.final_theta_deg, r.final_com))
        assert released.final_label in DOUBLE_FLUSH and not released.flags


def tipping_angle(mu: float, lo: float = 25.5, hi: float = 27.5, iterations: int = 7) -> tuple[float, float]:
    """Bracket of the left palm angle at which the box tips off its short edge, by bisection over
    one-waypoint plans (raise phi_L slowly, settle, look at the label)."""
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        plan = box_plan(mid)
        r = execute(BOX, DEVICE, plan, mu, plan["start"]["states"][0])
        assert r.start_label == "L:3-0" and not r.flags, (mid, r.start_label, r.flags)
        assert r.final_label in {"L:3-0", "R:0-1"}, r.final_label
        lo, hi = (mid, hi) if r.final_label == "L:3-0" else (lo, mid)
    return lo, hi


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_tipping_angle_matches_closed_form(mu, record_property):
    """Measured: [26.516, 26.531] at mu = 0, [26.531, 26.547] at mu = 0.3 (closed form 26.565): ~0.03 deg early.
    Friction does not move it: the pivot, vertex 0, is held in the hinge corner and cannot slide."""
    lo, hi = tipping_angle(mu)
    record_property(f"tipping bracket mu={mu}", f"[{lo:.4f}, {hi:.4f}] vs {TIP_DEG:.4f}")
    assert hi - lo < 0.02
    assert lo - 0.1 < TIP_DEG < hi + 0.1


def test_box_after_tipping_rests_on_its_long_edge_on_the_right_palm():
    plan = box_plan(35.0)
    r = execute(BOX, DEVICE, plan, 0.0, plan["start"]["states"][0])
    assert (r.start_label, r.final_label, r.flags) == ("L:3-0", "R:0-1", [])
    assert r.final_theta_deg == pytest.approx(5.0, abs=0.05)  # edge 0-1 along the right palm at 5 deg
    assert np.allclose(r.final_com, rotate(5.0, BOX.center_of_mass), atol=5e-5)


def test_waypoint_on_a_tipping_boundary_is_caught_by_verify():
    """The plan claims R:0-1 with a waypoint exactly at the tipping angle and 1 deg calibration
    error: the palms stop short of it in about half the trials. A waypoint 8 deg past it is robust."""
    fragile = verify(box_plan(TIP_DEG, calibration_deg=1.0), trials=6, seed=11, include_drops=False)
    assert 0 < fragile.successes < 6, fragile.table()
    for t in fragile.trials:
        d_left = t.spec.calibration_offsets_deg[0]
        if abs(d_left) > 0.1:  # away from the boundary the outcome is the closed form's
            assert t.final_label == ("R:0-1" if d_left > 0 else "L:3-0"), (d_left, t.final_label)
        assert t.first_unexpected == (None if t.success else 1)  # the plan's step 1 expects R:0-1 only
    robust = verify(box_plan(TIP_DEG + 8.0, calibration_deg=1.0), trials=6, seed=11, include_drops=False)
    assert robust.successes == 6, robust.table()


def test_claimed_start_is_carried_over_to_miscalibrated_palms():
    """The claimed L:3-0 pose at (20, 5) overlaps palms standing at (20.886, 4.633). Lifting it out
    and dropping it released more energy than the 0.05 mm barrier of this shallow state and, at
    mu = 0, it rolled over into R:3-0; carried over (same orientation relative to the left palm,
    touching both) it stays."""
    label, theta, com = box_on_short_edge(BOX_START[0])
    actual = (20.886, 4.633)
    theta2, com2 = transport(BOX, theta, com, label, BOX_START, actual, 5e-4)
    assert theta2 == pytest.approx(theta - 0.886)
    c = classify_pose(BOX, 0.3, math.radians(actual[0]), math.radians(actual[1]), math.radians(theta2), com2)
    assert c.formation == "L:3-0|R:0" and abs(c.gaps["L"]) < 1e-12 and abs(c.gaps["R"]) < 1e-12
    plan = box_plan(BOX_START[0])
    r = execute(BOX, DEVICE, plan, 0.0, plan["start"]["states"][0], (0.886, -0.367))
    assert (r.start_label, r.final_label, r.flags) == ("L:3-0", "L:3-0", [])


def test_squeeze_with_friction_jams_and_without_it_lifts_the_part():
    start = [("L:3-0|R:0-1", 45.0, (0.0, 0.01 * math.sqrt(2)))]
    plan = one_waypoint_plan(SQUARE, DEVICE, (45, 45), start, (60, 60), "R:0-1")
    free = execute(SQUARE, DEVICE, plan, 0.0, plan["start"]["states"][0])
    assert not free.jammed and free.final_label is not None
    stuck = execute(SQUARE, DEVICE, plan, 1.0, plan["start"]["states"][0])
    assert stuck.jammed and stuck.final_label is None and stuck.peak_load > 200


def test_part_beyond_the_palm_end_falls_out():
    plan = one_waypoint_plan(SQUARE, DEVICE, (30, 30), [], (30, 30), "L:3-0")
    r = execute(SQUARE, DEVICE, plan, 0.3, Pose(0.0, (0.35, 0.25)))
    assert r.fell_out and r.labels == [None] and not r.ok("L:3-0")
