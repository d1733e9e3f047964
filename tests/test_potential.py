"""The exact pieces of U(theta) against the direct wedged solve."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings

from oracles import angular_gap, wedged_heights
from palmopt.device import Device
from palmopt.errors import MechanicsError
from palmopt.geometry import rotation
from palmopt.potential import PotentialCurve, com_world, wedged_position
from palmopt.device import Configuration
from strategies import configurations, convex_parts, star_parts


@settings(max_examples=60, deadline=None)
@given(star_parts(), configurations())
def test_pieces_reproduce_the_direct_height_and_are_continuous(part, config):
    curve = PotentialCurve(part, config)
    thetas = np.linspace(0, 2 * math.pi, 2000, endpoint=False)
    direct = wedged_heights(part, config, thetas)
    from_pieces = np.array([curve.height(float(t)) for t in thetas])
    assert np.max(np.abs(direct - from_pieces)) <= 1e-12 * part.diameter
    for k, b in enumerate(curve.breakpoints):  # continuity at every breakpoint
        before, after = curve.pieces[k - 1], curve.pieces[k]
        assert before.height(b.theta) == pytest.approx(after.height(b.theta), abs=1e-13 * part.diameter)


@settings(max_examples=60, deadline=None)
@given(convex_parts(), configurations())
def test_breakpoints_are_where_the_sampled_support_vertex_changes(part, config):
    curve = PotentialCurve(part, config)
    thetas = np.linspace(0, 2 * math.pi, 20000, endpoint=False)
    step = thetas[1]
    breaks = [b.theta for b in curve.breakpoints]
    for palm in ("L", "R"):
        n = config.palm_normal(palm)
        c, s = np.cos(thetas), np.sin(thetas)
        v = part.hull_points
        heights = np.outer(c, v @ n) + np.outer(s, (v @ np.array([[0, 1], [-1, 0]])) @ n)
        support = np.argmin(heights, axis=1)
        changes = thetas[np.flatnonzero(support != np.roll(support, 1))]
        palm_breaks = [b.theta for b in curve.breakpoints if b.edge_on(palm) is not None]
        assert len(palm_breaks) == len(part.hull)
        for t in changes:  # each sampled change is at a breakpoint of that palm
            assert min(angular_gap(t, b) for b in palm_breaks) <= 1.01 * step
    assert len(breaks) <= 2 * len(part.hull)


def test_an_edge_is_flush_at_its_breakpoint():
    from palmopt.parts import default_part

    part = default_part()
    config = Device().configuration(30, 55)
    curve = PotentialCurve(part, config)
    for b in curve.breakpoints:
        t = wedged_position(part, config, b.theta)
        for palm, (i, j) in b.edges:
            n = config.palm_normal(palm)
            pi, pj = (t + rotation(b.theta) @ part.vertices[k] for k in (i, j))
            assert pi @ n == pytest.approx(0.0, abs=1e-14)
            assert pj @ n == pytest.approx(0.0, abs=1e-14)


def test_com_of_the_wedged_part_is_above_the_hinge_and_inside_the_v():
    from palmopt.parts import default_part

    part = default_part()
    config = Device().configuration(10, 70)
    for theta in np.linspace(0, 2 * math.pi, 50):
        com = com_world(part, config, float(theta))
        assert com[1] > 0
        assert com @ config.palm_normal("L") > 0 and com @ config.palm_normal("R") > 0


def test_no_wedged_pose_for_a_flat_v():
    from palmopt.parts import default_part

    with pytest.raises(MechanicsError, match=r"the opening must be in \(0, 180\) deg, got 180"):
        PotentialCurve(default_part(), Configuration(0.0, 0.0))
