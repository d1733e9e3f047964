"""Continuation of states along palm paths against closed forms and direct descent of sampled U."""

from __future__ import annotations

import glob
import math

import numpy as np
import pytest

from oracles import angular_gap, wedged_heights
from palmopt.continuation import follow
from palmopt.device import Configuration, Device
from palmopt.errors import DeviceError, MechanicsError
from palmopt.part import Part
from palmopt.part_io import load_part
from palmopt.parts import default_part
from palmopt.states import stable_states

DEVICE = Device()
BOX = Part.from_vertices([[0, 0], [0.04, 0], [0.04, 0.02], [0, 0.02]])


def _tipping_cases():
    """Every example part and hull edge, flush on the left palm with its hinge-side vertex at the hinge.

    For edge (i, j) flush on L the hinge-side vertex is j (the interior lies right of the palm's
    outward direction). The part tips about j when its centre of mass crosses the vertical through
    the hinge: the direction of c - v_j turns to 90 deg, i.e. phi_L* = 90 + angle(c - v_j) - angle(v_i - v_j).
    """
    parts = [BOX] + [load_part(p) for p in sorted(glob.glob("examples/parts/*.json"))]
    for part in parts:
        for part_ in (part, part.mirrored()):
            for i, j in part_.hull_edges():
                a, b, c = part_.vertices[j], part_.vertices[i], part_.center_of_mass
                delta = math.degrees(math.atan2(*(c - a)[::-1]) - math.atan2(*(b - a)[::-1]))
                delta = (delta + 180) % 360 - 180
                yield part_, (i, j), 90.0 + delta


def test_flush_state_vanishes_where_the_com_crosses_the_vertical_through_the_hinge_vertex():
    checked = 0
    for part, (i, j), phi_star in _tipping_cases():
        if not 3.0 < phi_star < 85.0:
            continue
        phi_right = 1.0
        start_phi = phi_star - 2.0
        label = f"L:{i}-{j}"
        start = DEVICE.configuration(start_phi, phi_right)
        here = [s for s in stable_states(part, DEVICE, start) if s.label == label]
        if not here or here[0].formation != f"L:{i}-{j}|R:{j}":
            continue  # the part does not sit with vertex j in the hinge here (angle too wide)
        run = follow(part, DEVICE, label, [start, DEVICE.configuration(min(phi_star + 2.0, 89.0), phi_right)], step_deg=0.05)
        assert run.events, (part.name, label)
        first = run.events[0]
        assert first.before.formation == f"L:{i}-{j}|R:{j}"
        assert first.at.phi_left_deg == pytest.approx(phi_star, abs=1e-6), (part.name, label)
        checked += 1
    assert checked >= 8


def _descend_by_sampling(part: Part, config: Configuration, theta: float, step: float = 1e-5) -> float:
    """Slide down the directly computed U from theta until it rises again."""
    here = wedged_heights(part, config, np.array([theta - step, theta, theta + step]))
    direction = -1.0 if here[0] < here[2] else 1.0
    thetas = theta + direction * step * np.arange(1, int(2 * math.pi / step))
    y = wedged_heights(part, config, thetas)
    rises = np.flatnonzero(np.diff(y) > 0)
    return float(thetas[rises[0]]) if len(rises) else float("nan")


@pytest.mark.parametrize("path_deg", [
    [(20, 40), (70, 40)],          # steepen the left palm
    [(60, 20), (20, 60)],          # a pure tilt from left to right
    [(40, 40), (10, 70), (70, 10)],
])
def test_every_transition_lands_where_sampled_u_descends(path_deg):
    part = default_part()
    path = [DEVICE.configuration(*q) for q in path_deg]
    seen = 0
    for start in stable_states(part, DEVICE, path[0]):
        run = follow(part, DEVICE, start, path)
        for event in run.transitions:
            seen += 1
            past = Configuration(event.at.phi_left, event.at.phi_right)
            landing = _descend_by_sampling(part, past, event.before.theta)
            assert angular_gap(landing, event.after.theta) < 1e-4, (start.label, event.before.label)
            assert event.released_energy > 0
        if run.outcome == "resting":
            assert run.final.label in {s.label for s in stable_states(part, DEVICE, path[-1])}
    assert seen > 0


def test_states_that_persist_along_a_path_exist_all_along_it():
    part = default_part()
    a, b = DEVICE.configuration(30, 40), DEVICE.configuration(35, 45)
    for start in stable_states(part, DEVICE, a):
        run = follow(part, DEVICE, start, [a, b])
        if not run.events:
            for s in np.linspace(0, 1, 11):
                q = DEVICE.configuration(30 + 5 * s, 40 + 5 * s)
                assert start.label in {x.label for x in stable_states(part, DEVICE, q)}


def test_leaving_the_palms_is_an_outcome():
    short = Device(palm_length=0.035)
    run = follow(BOX, short, "L:3-0", [short.configuration(10, 5), short.configuration(40, 5)])
    assert run.outcome == "left the palms"
    assert run.final is None
    assert run.events[-1].kind == "left the palms"
    assert run.events[-1].at.phi_left_deg == pytest.approx(math.degrees(math.atan(0.5)), abs=1e-6)
    # with long palms the same motion ends resting on the long edge
    run = follow(BOX, DEVICE, "L:3-0", [DEVICE.configuration(10, 5), DEVICE.configuration(40, 5)])
    assert run.outcome == "resting" and run.final.label == "R:0-1"


def test_follow_rejects_bad_input():
    with pytest.raises(MechanicsError, match=r"no state 'L:9-9' at the start configuration \(states there: "):
        follow(BOX, DEVICE, "L:9-9", [DEVICE.configuration(10, 5)])
    with pytest.raises(DeviceError, match="phi_left 120 deg is outside"):
        follow(BOX, DEVICE, "L:3-0", [DEVICE.configuration(10, 5), Configuration(math.radians(120), 0.1)])
    with pytest.raises(MechanicsError, match="step_deg must be positive, got 0"):
        follow(BOX, DEVICE, "L:3-0", [DEVICE.configuration(10, 5)], step_deg=0)
