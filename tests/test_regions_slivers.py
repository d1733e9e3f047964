"""Regions near thin wedges: no folded rings, so no sliver holes or parts that the physics does not have.

The house's L:1-2 narrows to a wedge thinner than the 1-degree grid at the corner (90, 0) (its
mirror R:4-0 at (0, 90)); R:0-1 has a notch of non-existence ending near (81.25, 53.75), narrower than
the grid between phi_R 53.9 and 55. Refining
a chord there used to put a vertex on the wedge's far side (the nearest change of existence on the
chord's normal line, whichever way it went), which folded the ring: make_valid split the fold into
four zero-width holes along the wedge's sides and R:0-1 into five parts, with half their pieces
"uncertain" (the probe stepped outward into the true region). The existence rule
(:class:`palmopt.flush.FlushRule`) is the judge here.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
import shapely

from palmopt.device import Device
from palmopt.flush import FlushRule
from palmopt.part_io import load_part

R = importlib.import_module("palmopt.regions")  # palmopt.regions is also the function


@pytest.fixture(scope="module")
def house():
    return load_part("examples/parts/house.json")


def _polygons(geometry):
    return list(getattr(geometry, "geoms", [geometry]))


def _window_disagreements(part, region, x0, x1, y0, y1, n=161):
    """Samples of a window where the map and the existence rule disagree, farther than the
    boundary tolerance from the map's boundary (nearer, either answer is within tolerance)."""
    xs, ys = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    rule = FlushRule(part, region.palm, region.edge)
    exists = rule.exists(Device(), xs, ys).ravel()
    inside = shapely.contains_xy(region.geometry, xs.ravel(), ys.ravel())
    points = np.stack([xs.ravel(), ys.ravel()], -1)
    wrong = np.flatnonzero(exists != inside)
    far = shapely.distance(region.geometry.boundary, shapely.points(points[wrong])) > R.BOUNDARY_TOLERANCE_DEG
    return points[wrong[far]], int(exists.sum())


def test_straddle_takes_the_near_side_of_a_thin_strip_not_the_far_one():
    # the state exists on |y| < 0.1; a chord on the strip's top side (outward normal +y) whose
    # midpoint fell just inside: the nearest change along the normal line is the strip's far
    # (bottom) side, entered from outside; the boundary this chord stands for is the top one
    def exists(points, which):
        return np.abs(np.asarray(points)[:, 1]) < 0.1

    inside, outside, found = R._straddle(exists, np.array([0]), np.array([[0.0, -0.06]]), np.array([[0.0, 1.0]]),
                                         np.array([0.2]))
    assert found.tolist() == [True]
    assert exists(inside, None).tolist() == [True] and exists(outside, None).tolist() == [False]
    assert inside[0, 1] == pytest.approx(0.09) and outside[0, 1] == pytest.approx(0.14)
    # a normal line that only enters the region (y < 0) going outward: no boundary point for this chord
    def below(points, which):
        return np.asarray(points)[:, 1] < 0.0

    _, _, found = R._straddle(below, np.array([0]), np.array([[0.0, 0.3]]), np.array([[0.0, -1.0]]), np.array([0.4]))
    assert found.tolist() == [False]


def test_house_wedge_at_90_0_has_no_holes_and_the_map_follows_the_rule(house):
    for palm, edge, window in (("L", (1, 2), (88.5, 90.0, 0.0, 1.8)), ("R", (4, 0), (0.0, 1.8, 88.5, 90.0))):
        region = R.region(house, Device(), palm, edge)
        assert sum(len(p.interiors) for p in _polygons(region.geometry)) == 0, region.label
        wrong, existing = _window_disagreements(house, region, *window)
        assert existing > 1000  # the wedge is sampled
        assert len(wrong) == 0, (region.label, wrong[:5].tolist())
        # where the four sliver holes were (inside the wedge): the state exists and the map says so
        for phi in ((89.8, 0.15), (89.45, 0.35), (89.7, 0.5), (89.2, 1.35)):
            q = phi if palm == "L" else phi[::-1]
            assert bool(FlushRule(house, palm, edge).exists(Device(), *q)), q
            assert region.contains(*q), q
        # no piece faces the wrong way: nothing uncertain but a grid node's rounding
        assert sum(p.line.length for p in region.pieces if p.kind == "uncertain") < 1e-3, region.label


def test_house_notch_tip_of_r01_is_outside_the_region(house):
    region = R.region(house, Device(), "R", (0, 1))
    # was 5 (a fold near the notch's tip split off three slivers), then 2: the second was a piece of
    # the notch (a hole ring around the grid node (81, 54) crossing the notch's own indentation)
    assert len(_polygons(region.geometry)) == 1
    assert sum(len(p.interiors) for p in _polygons(region.geometry)) == 0
    # in the notch near its tip (where a sliver part was): the state does not exist and the map agrees
    rule = FlushRule(house, "R", (0, 1))
    for phi in ((81.2, 53.85), (81.22, 53.8)):
        assert not bool(rule.exists(Device(), *phi)), phi
        assert not region.contains(*phi), phi


def test_house_notch_of_r01_narrower_than_the_grid_is_outside_the_region(house):
    # between phi_R 53.9 and 55 the notch is narrower than the grid: the 1-degree contour saw it as
    # a hole around the node (81, 54) apart from the notch's open end above phi_R 55.5, both rings
    # were refined onto the notch, and the crossing rings left ~0.2 deg^2 of it inside the map (one
    # chord crossed it unrefined). The refinement's own samples there disagree with the map, so the
    # cells are contoured again on a finer grid (regions._repair).
    region = R.region(house, Device(), "R", (0, 1))
    rule = FlushRule(house, "R", (0, 1))
    for phi in ((81.0, 54.5), (80.5, 55.0)):
        assert not bool(rule.exists(Device(), *phi)), phi  # the physics: no state R:0-1 there
        assert not region.contains(*phi), phi  # the map agrees
    # the notch's whole body; its last 0.03 degrees below phi_R 53.77, thinner than 0.02, is the
    # wedge-tip limit (tests/test_regions_scan.py)
    wrong, existing = _window_disagreements(house, region, 79.0, 83.0, 53.8, 57.0)
    assert existing > 10000 and len(wrong) == 0, wrong[:5].tolist()
    assert sum(p.line.length for p in region.pieces if p.kind == "uncertain") < 1e-3
    # every piece of the map's boundary in the notch's window is labelled with a real outcome
    near = [p for p in region.pieces if p.line.intersects(shapely.box(79.0, 52.0, 83.0, 57.0))]
    assert near and all(p.kind in ("transition", "formation change", "left the palms", "joint limit") for p in near)
