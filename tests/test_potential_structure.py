"""The plain-float structure of a potential curve: each entry's flush orientation, the curve
built on the structure, and the probes built on it against the exact curve.

``entry_theta`` is checked against the geometry (the edge lies along the palm, the part on the V's
side of it) and against the breakpoints; ``PotentialCurve.structure`` against a structure computed
for a copy of the part and against the lowest hull vertices mid-piece; the probes against
``find_state`` on the whole curve.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from palmopt.device import Device
from palmopt.formation import flush_theta
from palmopt.part import Part
from palmopt.parts import default_part
from palmopt.states import UNDECIDED, find_state, probe_held, probe_held_with, same_structure_between

potential = sys.modules["palmopt.potential"]  # the module (palmopt.potential is also a function's name)

sys.path.insert(0, "benchmarks")
from pipeline import polygon_30  # noqa: E402

DEVICE = Device()
KITE = Part.from_vertices([[0.0, -0.02], [0.012, 0.0], [0.0, 0.01], [-0.012, 0.0]], name="kite")
PARTS = [default_part(), polygon_30(), KITE]


def _configs(seed: int, count: int) -> list:
    rng = np.random.default_rng(seed)
    return [DEVICE.configuration(float(a), float(b)) for a, b in rng.uniform(0.5, 89.5, (count, 2))]


def _copy(part: Part) -> Part:
    return Part.from_vertices(part.vertices, part.center_of_mass, part.mass, part.mu_max, name=part.name)


@pytest.mark.parametrize("part", PARTS, ids=lambda p: p.name)
def test_entry_theta_puts_the_edge_flush_on_its_palm_at_its_breakpoint(part):
    geo = potential.part_geometry(part)
    for config in _configs(1, 40):
        thetas, groups = potential.breakpoint_entries(geo, config.phi_left, config.phi_right)
        where = {e: k for k, group in enumerate(groups) for e in group}
        for e in range(len(geo.entries)):
            theta = potential.entry_theta(geo, e, config.phi_left, config.phi_right)
            assert 0.0 <= theta < 2 * math.pi
            # the breakpoint holding the entry: the same float, or one merged within the merge distance
            if len(groups[where[e]]) == 1:
                assert theta == thetas[where[e]]
            else:
                assert abs(theta - thetas[where[e]]) < potential.COINCIDENT_BREAKPOINTS_RAD
            (palm, (i, j)), = geo.entries[e]
            n = config.palm_normal(palm)
            rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
            edge = rot @ (part.vertices[j] - part.vertices[i])
            assert abs(n @ edge) < 1e-12 * part.diameter  # along the palm
            inward = rot @ (part.center_of_mass - part.vertices[i])
            assert n @ inward > 0.0  # the part on the V's side of the palm
            if len(groups[where[e]]) == 1:
                assert flush_theta(part, config, palm, (i, j)) == theta


@pytest.mark.parametrize("part", PARTS, ids=lambda p: p.name)
def test_the_curve_is_built_on_its_structure(part):
    geo = potential.part_geometry(part)
    for config in _configs(2, 30):
        curve = potential.PotentialCurve(part, config)
        a = curve.structure
        fresh = potential.CurveStructure(potential.part_geometry(_copy(part)), config.phi_left, config.phi_right)
        for name in ("thetas", "groups", "supports", "lengths", "shortest", "degenerate", "plain"):
            assert getattr(fresh, name) == getattr(a, name)
        assert (a.thetas, a.groups) == potential.breakpoint_entries(geo, config.phi_left, config.phi_right)
        # a piece per breakpoint, with its length and supports; the lengths go once round
        assert [b.theta for b in curve.breakpoints] == a.thetas
        assert [p.length for p in curve.pieces] == a.lengths and math.isclose(sum(a.lengths), 2 * math.pi)
        assert a.shortest == min(a.lengths) and not a.degenerate
        assert [p.support for p in curve.pieces] == a.supports
        # each support is the lowest hull vertex over its palm in the middle of its piece
        for p in curve.pieces:
            mid = p.start + 0.5 * p.length
            for palm, vertex in zip("LR", p.support):
                assert vertex == curve.support_vertex(palm, mid)


@pytest.mark.parametrize("part", PARTS, ids=lambda p: p.name)
def test_probes_agree_with_the_exact_state_where_they_decide(part):
    geo = potential.part_geometry(part)
    decided = 0
    for config in _configs(4, 25):
        curve = potential.PotentialCurve(part, config)
        nearby = DEVICE.configuration(config.phi_left_deg + 0.004, config.phi_right_deg + 0.004)
        end = DEVICE.configuration(config.phi_left_deg + 0.008, config.phi_right_deg + 0.008)
        at_end = potential.CurveStructure(geo, end.phi_left, end.phi_right)
        reuse = same_structure_between(curve.structure, at_end, geo)
        nearby_curve = potential.PotentialCurve(part, nearby)
        for label in geo.labels:
            ids = frozenset({label})
            state = find_state(curve, DEVICE, ids)
            exact = state.identities if state is not None and state.on_palms else None
            answer = probe_held(part, DEVICE, config, ids)
            if answer is not UNDECIDED:
                assert answer == exact
                decided += 1
            if reuse:
                state = find_state(nearby_curve, DEVICE, ids)
                answer = probe_held_with(curve.structure, part, DEVICE, nearby, ids)
                if answer is not UNDECIDED:
                    assert answer == (state.identities if state is not None and state.on_palms else None)
    assert decided > 0.9 * 25 * len(geo.labels)
