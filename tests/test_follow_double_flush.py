"""follow() through exact double flushes: the pose is tracked by one identity, continuously.

On the house's line phi_L + phi_R = 90 the V's opening equals its 90-degree corner at vertex 0, and
R:0-1 and L:4-0 rest there as one double flush. Going on towards (46, 36) the pose continues as
L:4-0 (R:0-1 stops being a minimum just past the line and is born again elsewhere, some degrees of
theta away); going back towards (61, 61) it continues as R:0-1 (L:4-0 is born again elsewhere). A
follow() step, a bisection probe, a waypoint or the start exactly on the line used to give the pose
both identities, so that it ended in the minimum born elsewhere; now it keeps its own and changes
formation where its own breakpoint stops being a minimum.

The oracle: the minimum of directly sampled U (tests/oracles.py, no pieces or breakpoints) traced
along the path in small steps, each time the sampled minimum nearest the last one; its label is that
of the stable state at the path's end with its theta. And the region map's walk, move by move.

The non-generic split: a square in the 90-degree V at (45, 45) rests on both edges at vertex 0,
its centre of mass straight above the hinge. Opening or closing the V splits the double flush into
L:3-0 and R:0-1 that both stay minima, with U's maximum between them where the part sits: follow()
reports that as uncertain instead of choosing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from oracles import angular_gap, wedged_heights
from palmopt.continuation import follow
from palmopt.device import Device
from palmopt.part import Part
from palmopt.part_io import load_part
from palmopt.parts import default_part
from palmopt.regions import regions
from palmopt.states import stable_states
from palmopt.walk import walk

DEVICE = Device()
HOUSE = default_part()
PSEUDO = load_part("examples/parts/pseudotriangle.json")
SQUARE = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
_MAPS: dict = {}


def _traced(part, path_deg, theta_deg: float, step: float = 0.05, window: float = 2.0, grid: float = 0.002) -> float:
    """The minimum of sampled U continuous with ``theta_deg`` along the path (degrees): per step of
    ``step`` degrees of palm motion the sampled minimum nearest the last, which must lie within a few
    grid steps of the last plus the palm motion (no transition on the way: the pose persists)."""
    theta = math.radians(theta_deg)
    offsets = np.radians(np.arange(-window, window + grid / 2, grid))
    for a, b in zip(path_deg[:-1], path_deg[1:]):
        n = max(1, math.ceil(max(abs(b[0] - a[0]), abs(b[1] - a[1])) / step))
        for s in np.arange(1, n + 1) / n:
            q = DEVICE.configuration(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
            thetas = theta + offsets
            y = wedged_heights(part, q, thetas)
            at = np.flatnonzero((y[1:-1] < y[:-2]) & (y[1:-1] <= y[2:])) + 1
            assert len(at), f"no sampled minimum near {math.degrees(theta):.3f} deg at {q.as_deg()}"
            nearest = at[np.argmin(np.abs(thetas[at] - theta))]
            assert abs(thetas[nearest] - theta) < math.radians(2 * step + 3 * grid), f"the minimum jumps at {q.as_deg()}"
            theta = float(thetas[nearest])
    return math.degrees(theta)


def _walked(part, label: str, path_deg) -> str | None:
    """The region map's walk of ``label`` along the path: in one motion if it is straight (the map
    gives a point on a double-flush line to one of its labels, the one a walk from elsewhere may
    not continue), else move by move."""
    if part not in _MAPS:
        _MAPS[part] = regions(part, DEVICE)
    (x0, y0), (x1, y1) = path_deg[0], path_deg[-1]
    if all(abs((x - x0) * (y1 - y0) - (y - y0) * (x1 - x0)) < 1e-9 for x, y in path_deg):
        path_deg = [path_deg[0], path_deg[-1]]
    for a, b in zip(path_deg[:-1], path_deg[1:]):
        label = walk(_MAPS[part], label, a, b).final_label
    return label


def _check(part, label: str, path_deg, step_deg: float = 0.1):
    """follow() against the oracle and the map; returns the run."""
    run = follow(part, DEVICE, label, [DEVICE.configuration(*q) for q in path_deg], step_deg=step_deg)
    assert run.outcome == "resting", run.events[-1].reason
    theta = _traced(part, path_deg, run.start.theta_deg)
    assert angular_gap(math.radians(theta), run.final.theta) < math.radians(0.01), (run.final.label, run.final.theta_deg, theta)
    there = [s for s in stable_states(part, DEVICE, DEVICE.configuration(*path_deg[-1]))
             if angular_gap(s.theta, math.radians(theta)) < math.radians(0.01)]
    assert [s.label for s in there] == [run.final.label]
    assert run.final.label == _walked(part, label, path_deg)
    return run


def _formation_changes_on(run, line: float, identities: set[str]) -> None:
    """Every event is a formation change on the line phi_L + phi_R = ``line`` out of the double flush."""
    assert run.events and all(e.kind == "formation change" for e in run.events), [e.kind for e in run.events]
    for e in run.events:
        assert e.at.phi_left_deg + e.at.phi_right_deg == pytest.approx(line, abs=1e-8)
        assert e.before.identities == identities and e.before.kind == "both"
        assert e.after.identities < identities and e.after.theta == pytest.approx(e.before.theta, abs=1e-9)


def test_off_the_line_steps_meet_the_double_flush_by_bisection_and_change_formation_to_l40():
    run = _check(HOUSE, "R:0-1", [(61.000001, 61.0), (46.0, 36.0)])
    assert run.final.label == "L:4-0" and run.final.theta_deg == pytest.approx(44.0, abs=1e-9)
    _formation_changes_on(run, 90.0, {"R:0-1", "L:4-0"})
    assert len(run.events) == 1


def test_a_step_exactly_on_the_double_flush_line_follows_the_same_pose():
    run = _check(HOUSE, "R:0-1", [(61.0, 61.0), (46.0, 36.0)])  # a 0.1-degree step lands on (49, 41)
    assert run.final.label == "L:4-0" and run.final.theta_deg == pytest.approx(44.0, abs=1e-9)
    _formation_changes_on(run, 90.0, {"R:0-1", "L:4-0"})


def test_a_bisection_probe_exactly_on_the_line_follows_the_same_pose():
    # 301 steps: the line (50, 40) at s = 1/2 lies halfway between steps 150 and 151, where the
    # bisection's first probe lands
    run = _check(HOUSE, "R:0-1", [(55.0, 55.0), (45.0, 25.0)], step_deg=0.0997)
    assert run.final.label == "L:4-0" and run.final.theta_deg == pytest.approx(45.0, abs=1e-9)
    _formation_changes_on(run, 90.0, {"R:0-1", "L:4-0"})


@pytest.mark.parametrize("label, path_deg, final", [
    ("R:0-1", [(61.0, 61.0), (49.0, 41.0), (46.0, 36.0)], ("L:4-0", 44.0)),  # a waypoint on the line
    ("L:4-0", [(46.0, 36.0), (49.0, 41.0), (61.0, 61.0)], ("R:0-1", 61.0)),  # and back: R:0-1 continues
    ("L:4-0", [(46.0, 36.0), (61.0, 61.0)], ("R:0-1", 61.0)),                # steps landing on it, back
])
def test_a_waypoint_or_step_on_the_line_keeps_the_pose(label, path_deg, final):
    run = _check(HOUSE, label, path_deg)
    assert (run.final.label, round(run.final.theta_deg, 9)) == final
    _formation_changes_on(run, 90.0, {"R:0-1", "L:4-0"})


@pytest.mark.parametrize("label", ["R:0-1", "L:4-0", "L:4-0|R:0-1"])
@pytest.mark.parametrize("end, final", [((46.0, 36.0), ("L:4-0", 44.0)), ((61.0, 61.0), ("R:0-1", 61.0))])
def test_a_start_on_the_line_continues_as_the_minimum_that_persists(label, end, final):
    start = DEVICE.configuration(49.0, 41.0)
    assert [s.kind for s in stable_states(HOUSE, DEVICE, start) if "R:0-1" in s.identities] == ["both"]
    run = follow(HOUSE, DEVICE, label, [start, DEVICE.configuration(*end)])
    assert run.outcome == "resting" and (run.final.label, round(run.final.theta_deg, 9)) == final
    assert angular_gap(run.final.theta, math.radians(_traced(HOUSE, [(49.0, 41.0), end], run.start.theta_deg))) < math.radians(0.01)
    if run.events:  # the identity probed first was the one that does not persist
        _formation_changes_on(run, 90.0, {"R:0-1", "L:4-0"})


def test_the_pseudotriangle_through_its_l23_r40_double_flush():
    # edges 2-3 on L and 4-0 on R are flush together where phi_L + phi_R is the angle between their
    # outward normals; a waypoint there. L:2-3 continues as R:4-0, then becomes L:3-4 (the old
    # follow() ended in the L:2-3 born elsewhere, 18 degrees of theta away)
    v = PSEUDO.vertices

    def outward(i, j):
        d = v[j] - v[i]
        return math.degrees(math.atan2(-d[0], d[1]))

    line = (outward(4, 0) - outward(2, 3)) % 360.0
    on = (50.0, line - 50.0)
    assert any(s.kind == "both" and s.identities == {"L:2-3", "R:4-0"} for s in stable_states(PSEUDO, DEVICE, DEVICE.configuration(*on)))
    run = _check(PSEUDO, "L:2-3", [(on[0] + 3.0, on[1] + 3.0), on, (35.0, on[1] - 7.0)])
    assert run.final.label == "L:3-4"
    assert [e.kind for e in run.events] == ["formation change", "formation change"]
    first = run.events[0]
    assert first.before.identities == {"L:2-3", "R:4-0"} and first.after.label == "R:4-0"
    assert first.at.phi_left_deg + first.at.phi_right_deg == pytest.approx(line, abs=1e-8)


def _sampled_minima_deg(part, q_deg, around: float, window: float = 3.0, grid: float = 0.001) -> np.ndarray:
    """The minima of directly sampled U at ``q_deg`` within ``window`` degrees of theta ``around``."""
    thetas = np.radians(around + np.arange(-window, window + grid / 2, grid))
    y = wedged_heights(part, DEVICE.configuration(*q_deg), thetas)
    return np.degrees(thetas[1:-1][(y[1:-1] < y[:-2]) & (y[1:-1] <= y[2:])])


@pytest.mark.parametrize("label", ["L:3-0", "R:0-1", "L:3-0|R:0-1"])
@pytest.mark.parametrize("end, middle", [((44.0, 44.0), "L:0|R:0"), ((46.0, 46.0), "L:3|R:1"), ((44.5, 44.0), "L:0|R:0")])
def test_a_double_flush_splitting_into_two_minima_is_uncertain(label, end, middle):
    start = DEVICE.configuration(45.0, 45.0)
    assert [s.label for s in stable_states(SQUARE, DEVICE, start) if "L:3-0" in s.identities] == ["L:3-0|R:0-1"]
    # past the split both flush states are minima, one on either side of the part's theta of 45 degrees
    assert {"L:3-0", "R:0-1"} <= {s.label for s in stable_states(SQUARE, DEVICE, DEVICE.configuration(*end))}
    sampled = _sampled_minima_deg(SQUARE, end, 45.0)
    assert (sampled < 45.0 - 0.1).any() and (sampled > 45.0 + 0.1).any()
    run = follow(SQUARE, DEVICE, label, [start, DEVICE.configuration(*end)])
    assert run.outcome == "uncertain" and run.final is None
    [event] = run.events
    assert event.kind == "uncertain" and event.at == start and event.before.kind == "both"
    assert f"the piece {middle} between them" in event.reason


def test_a_double_flush_kept_along_a_constant_opening_is_judged_where_it_splits():
    # (50, 40) to (45, 45) keeps the opening at 90 degrees: the double flush persists, and it splits
    # at (45, 45), undecided; split at (50, 40) instead, R:0-1 alone stays a minimum near the pose
    run = follow(SQUARE, DEVICE, "L:3-0", [DEVICE.configuration(*q) for q in [(50.0, 40.0), (45.0, 45.0), (44.0, 44.0)]])
    assert run.outcome == "uncertain" and [e.kind for e in run.events] == ["uncertain"]
    assert run.events[0].at.as_deg() == pytest.approx((45.0, 45.0), abs=1e-12)
    path = [(45.0, 45.0), (50.0, 40.0), (49.0, 39.0)]
    run = follow(SQUARE, DEVICE, "L:3-0", [DEVICE.configuration(*q) for q in path])
    assert run.outcome == "resting" and run.final.label == "R:0-1"
    assert [(e.kind, e.before.kind) for e in run.events] == [("formation change", "both")]
    assert angular_gap(run.final.theta, math.radians(_traced(SQUARE, path, 45.0))) < math.radians(0.01)
