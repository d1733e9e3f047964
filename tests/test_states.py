"""Frictionless stable states against closed forms, dense sampling and symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings

from oracles import angular_gap, line_intersection, mirror_label, sampled_minima
from palmopt.device import Device
from palmopt.part import Part
from palmopt.potential import PotentialCurve
from palmopt.states import minima, stable_states
from strategies import configurations, convex_parts, star_parts

DEVICE = Device()
SQUARE = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])


def test_square_in_symmetric_right_angle_v_has_four_double_flush_states():
    states = stable_states(SQUARE, DEVICE, DEVICE.configuration(45, 45))
    assert len(states) == 4
    assert all(s.kind == "both" for s in states)
    for s in states:
        assert angular_gap(math.radians(s.theta_deg), math.radians(45)) % (math.pi / 2) == pytest.approx(0, abs=1e-12) or \
            math.isclose((s.theta_deg - 45) % 90, 0, abs_tol=1e-9) or math.isclose((s.theta_deg - 45) % 90, 90, abs_tol=1e-9)
        assert len(s.contacts) == 4
        # the square's corner sits in the hinge and the centre is sqrt(2) half-widths above it
        assert s.com == pytest.approx([0.0, 0.01 * math.sqrt(2)], abs=1e-12)


def test_square_in_symmetric_right_angle_v_orientations():
    thetas = sorted(round(s.theta_deg % 360, 9) for s in stable_states(SQUARE, DEVICE, DEVICE.configuration(45, 45)))
    assert thetas == [45.0, 135.0, 225.0, 315.0]


def _check_against_sampling(part, config):
    states = minima(PotentialCurve(part, config), DEVICE)
    sampled, step = sampled_minima(part, config)
    computed = [s.theta % (2 * math.pi) for s in states]
    for theta in sampled:  # every sampled minimum is a computed one
        assert min(angular_gap(theta, c) for c in computed) <= 2 * step, (part.vertices.tolist(), config, math.degrees(theta))
    curve = PotentialCurve(part, config)
    for s in states:  # every computed minimum is a local minimum of the direct U
        from palmopt.potential import com_world

        y0 = com_world(part, config, s.theta)[1]
        for h in (1e-8, 1e-7):  # a shallow state's barrier may be only ~1e-5 rad away
            assert com_world(part, config, s.theta + h)[1] >= y0 - 1e-15
            assert com_world(part, config, s.theta - h)[1] >= y0 - 1e-15
        assert s.potential == pytest.approx(curve.energy(s.theta), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("phi", [(45, 45), (30, 50), (20, 40), (60, 10), (5, 85), (80, 3)])
def test_house_states_match_dense_sampling(phi):
    from palmopt.parts import default_part

    _check_against_sampling(default_part(), DEVICE.configuration(*phi))


@settings(max_examples=60, deadline=None)
@given(convex_parts(), configurations())
def test_convex_part_states_match_dense_sampling(part, config):
    _check_against_sampling(part, config)


@settings(max_examples=60, deadline=None)
@given(star_parts(), configurations())
def test_nonconvex_part_states_match_dense_sampling(part, config):
    _check_against_sampling(part, config)


def _concurrency_gap(part, config, barrier):
    """Horizontal distance between the meeting point of the two contact normals and the com."""
    from palmopt.potential import wedged_position
    from palmopt.geometry import rotation

    a, b = (int(x.split(":")[1]) for x in barrier.formation.split("|"))
    t = wedged_position(part, config, barrier.theta)
    pa, pb = (t + rotation(barrier.theta) @ part.vertices[k] for k in (a, b))
    meet = line_intersection(pa, config.palm_normal("L"), pb, config.palm_normal("R"))
    com = t + rotation(barrier.theta) @ part.center_of_mass
    return meet[0] - com[0]


@settings(max_examples=80, deadline=None)
@given(star_parts(), configurations())
def test_vertex_vertex_equilibria_satisfy_concurrency_and_are_maxima(part, config):
    """Between two states lies a barrier; a smooth one is a vertex-vertex equilibrium, where the two
    contact normals and the vertical through the centre of mass meet in one point (section 2).
    With both palms through the hinge such an equilibrium is never a minimum (docs/mechanics.md)."""
    from palmopt.potential import com_world
    from palmopt.states import maxima

    curve = PotentialCurve(part, config)
    smooth = [m for m in maxima(curve) if m.smooth]
    for m in smooth:
        assert abs(_concurrency_gap(part, config, m)) <= 1e-9 * part.diameter
        y0 = com_world(part, config, m.theta)[1]
        assert com_world(part, config, m.theta + 1e-5)[1] <= y0 + 1e-15
        assert com_world(part, config, m.theta - 1e-5)[1] <= y0 + 1e-15
    # barriers and states alternate around the circle
    assert len(maxima(curve)) == len(minima(curve, DEVICE))


def test_no_frictionless_minimum_lies_inside_a_piece():
    """Dense sampling of U for the example parts finds minima only at breakpoints."""
    import glob
    from palmopt.part_io import load_part

    for path in sorted(glob.glob("examples/parts/*.json")):
        part = load_part(path)
        for phi in [(10, 10), (30, 50), (70, 15), (5, 60)]:
            config = DEVICE.configuration(*phi)
            breaks = [b.theta for b in PotentialCurve(part, config).breakpoints]
            sampled, step = sampled_minima(part, config)
            for theta in sampled:
                assert min(angular_gap(theta, b) for b in breaks) <= 2 * step, (path, phi)


def _flush_criterion(part, config, theta, palm, edge):
    """MECHANICS.md section 2: the edge holds iff the other palm's normal line through its contact
    vertex meets the vertical through the centre of mass above a point of the edge (along n_P)."""
    from palmopt.potential import wedged_position
    from palmopt.geometry import rotation

    other = "R" if palm == "L" else "L"
    t = wedged_position(part, config, theta)
    pts = t + part.hull_points @ rotation(theta).T
    n_o = config.palm_normal(other)
    heights = pts @ n_o
    touching = np.flatnonzero(heights <= heights.min() + 1e-12 * part.diameter)
    if len(touching) != 1:
        return None  # the other palm touches an edge: a double flush, judged elsewhere
    w = pts[touching[0]]
    com = t + rotation(theta) @ part.center_of_mass
    meet = line_intersection(w, n_o, com, np.array([0.0, 1.0]))
    u = config.palm_direction(palm)
    a, b = (t + rotation(theta) @ part.vertices[k] for k in edge)
    lo, hi = sorted((a @ u, b @ u))
    return lo - 1e-12 < meet @ u < hi + 1e-12, min(meet @ u - lo, hi - meet @ u)


@settings(max_examples=60, deadline=None)
@given(star_parts(), configurations())
def test_edge_flush_states_follow_the_geometric_criterion(part, config):
    curve = PotentialCurve(part, config)
    states = minima(curve, DEVICE)
    for b in curve.breakpoints:
        if len(b.edges) != 1:
            continue
        palm, edge = b.edges[0]
        verdict = _flush_criterion(part, config, b.theta, palm, edge)
        if verdict is None or abs(verdict[1]) < 1e-9 * part.diameter:
            continue  # on the criterion's boundary: either answer is right
        is_state = any(angular_gap(s.theta, b.theta) < 1e-12 for s in states)
        assert is_state == verdict[0], (palm, edge, config.as_deg())


@settings(max_examples=60, deadline=None)
@given(star_parts(), configurations())
def test_mirrored_part_with_palms_swapped_has_mirrored_states(part, config):
    mirrored = part.mirrored()
    swapped = DEVICE.configuration(config.phi_right_deg, config.phi_left_deg)
    ours = sorted((mirror_label(s.formation), round(-s.theta_deg % 360, 7) % 360, round(-s.com[0], 12), round(s.com[1], 12))
                  for s in stable_states(part, DEVICE, config))
    theirs = sorted((s.formation, round(s.theta_deg % 360, 7) % 360, round(s.com[0], 12), round(s.com[1], 12))
                    for s in stable_states(mirrored, DEVICE, swapped))
    assert [o[0] for o in ours] == [t[0] for t in theirs]
    for o, t in zip(ours, theirs):
        assert o[1:] == pytest.approx(t[1:], abs=1e-9)


def test_relative_orientation_is_constant_along_a_flush_state():
    from palmopt.parts import default_part

    part = default_part()
    rel = set()
    for phi in (20.0, 25.0, 30.0):
        state = next(s for s in stable_states(part, DEVICE, DEVICE.configuration(phi, 40)) if s.label == "L:1-2")
        rel.add(round(state.relative_orientation_deg("L"), 9))
    assert len(rel) == 1


def test_contacts_lie_on_the_palms_and_the_hull_inside_the_v():
    from palmopt.parts import default_part
    from palmopt.geometry import rotation

    part = default_part()
    config = DEVICE.configuration(30, 50)
    for s in stable_states(part, DEVICE, config):
        pts = s.position + part.vertices @ rotation(s.theta).T
        for palm in ("L", "R"):
            n = config.palm_normal(palm)
            assert (pts @ n).min() == pytest.approx(0.0, abs=1e-12)
        for c in s.contacts:
            assert c.point @ config.palm_normal(c.palm) == pytest.approx(0.0, abs=1e-12)


def test_short_palms_drop_states_with_contacts_beyond_their_ends():
    from palmopt.parts import default_part

    part = default_part()
    config = Device().configuration(30, 50)
    long_palms = stable_states(part, Device(), config)
    short = Device(palm_length=0.03)
    short_palms = stable_states(part, short, short.configuration(30, 50))
    assert 0 < len(short_palms) < len(long_palms)
    for s in short_palms:
        assert all(c.distance <= 0.03 + 1e-12 for c in s.contacts)
