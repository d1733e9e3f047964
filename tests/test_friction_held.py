"""Friction-held configurations against closed forms."""

from __future__ import annotations

import math

import pytest

from palmopt.device import Device
from palmopt.friction_held import friction_held
from palmopt.part import Part
from palmopt.parts import default_part
from palmopt.states import stable_states

DEVICE = Device()
SQUARE = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])


@pytest.mark.parametrize("mu", [0.1, 0.2, 0.5])
def test_a_square_wedged_on_two_vertices_in_a_right_angle_v_holds_within_atan_mu(mu):
    """Axis-aligned in the symmetric 90-degree V, the square touches each palm with a corner; turned
    by delta the contact forces tilt by delta from the normals, so it holds iff |delta| <= atan(mu)."""
    held = friction_held(SQUARE, DEVICE, DEVICE.home(), mu)
    assert len(held) == 4 and {h.kind for h in held} == {"vertex_vertex"}
    for h in held:
        lo, hi = h.theta_range_deg
        # within the closed form's uncertain band (1e-6 weights), counted as held: ~1e-5 deg wider
        assert (hi - lo) / 2 == pytest.approx(math.degrees(math.atan(mu)), abs=1e-4)
        assert (h.theta_deg % 90) == pytest.approx(0.0, abs=1e-6) or (h.theta_deg % 90) == pytest.approx(90.0, abs=1e-6)


def test_nothing_is_friction_held_without_friction():
    assert friction_held(default_part(), DEVICE, DEVICE.configuration(30, 50), 0.0) == []


def test_held_configurations_are_not_frictionless_states_and_grow_with_mu():
    part = default_part()
    q = DEVICE.configuration(30, 50)
    states = {s.label for s in stable_states(part, DEVICE, q)}
    small = friction_held(part, DEVICE, q, 0.1)
    large = friction_held(part, DEVICE, q, 0.3)
    assert not ({h.label for h in large if h.kind != "vertex_vertex"} & states)
    width = lambda hs: sum(h.theta_range_deg[1] - h.theta_range_deg[0] for h in hs)  # noqa: E731
    assert width(large) > width(small) > 0


def test_held_labels_are_those_friction_held_finds_and_keep_its_samples():
    """held_labels (no bisection) where it is sure: the labels of what friction_held_many finds, in
    its order; which finishes from the samples kept with the same held configurations as from scratch."""
    from palmopt.friction_held import friction_held_many, held_labels

    part = default_part()
    configs = [DEVICE.configuration(float(a), float(b)) for a in range(15, 80, 8) for b in range(15, 80, 8) if 180 - a - b > 10]
    kept: dict = {}
    labels = held_labels(part, DEVICE, configs, 0.3, kept)
    found = friction_held_many(part, DEVICE, configs, 0.3)
    assert None not in labels and labels == [tuple(h.label for h in hs) for hs in found] and sum(map(len, labels)) > 100
    assert {h.kind for hs in found for h in hs} == {"vertex_vertex", "edge_left", "edge_right"}
    assert set(kept) == set(configs)
    finished = friction_held_many(part, DEVICE, configs[::3], 0.3, kept)
    assert [[h.to_dict() for h in hs] for hs in finished] == [[h.to_dict() for h in hs] for hs in found[::3]]
    # a part longer than the palms in a narrow V may touch beyond a palm's end: no labels promised there
    rod = Part.from_vertices([[0.0, 0.0], [0.5, 0.0], [0.5, 0.02], [0.0, 0.02]])
    assert held_labels(rod, DEVICE, [DEVICE.configuration(60.0, 60.0)], 0.3) == [None]
    assert held_labels(part, DEVICE, configs[:2], 0.0) == [(), ()]
