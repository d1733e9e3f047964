"""Every region of every example part against the existence rule, sampled densely over the whole device.

The judge is each state's :class:`palmopt.flush.FlushRule` (the rule palmopt.regions contours). A
sample where the map and the rule disagree counts only if it lies farther than
``BOUNDARY_TOLERANCE_DEG`` from the map's boundary (nearer, either answer is within tolerance).
To keep the suite fast (under ~10 s) the samples are a lattice of ``LATTICE_DEG`` = 0.25 degrees
over the joint limits, 0.5 for three of the 20-gon's states (a 0.1-degree lattice takes ~3 s a
part; every state of every part on it: ``benchmarks/regions_quality.py --scan 0.1``, the same check
with random samples: regions_quality.py). The tips the map used to cut off are named (TRACED_TIPS).
The many-vertex parts' misses, and what mends them: bands cut where they cross a cell between its
nodes, wedges pinched at the other palm's zero angle (their width goes as its sine), cut where they
get thinner than a cell (the chord checks, ``CHORD_CHECK_DEG``, and the repair's rounds); strips
along the openings where the corner on the other palm changes (the switch seeds, ``SEED_STEP_DEG``);
tips of wedges and notches thinner than the finest window grid, cut off obliquely (their tracing,
``TIP_PROBE_DEG``).
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
import shapely

from palmopt.device import Device
from palmopt.errors import PlanningError
from palmopt.flush import FlushRule
from palmopt.part_io import load_part
from palmopt.parts import default_part

R = importlib.import_module("palmopt.regions")  # palmopt.regions is also the function
EXAMPLES = "examples/parts"
DEVICE = Device()
LATTICE_DEG = 0.25


def _disagreements(part, step: float, states=None) -> dict[str, np.ndarray]:
    """Per state (every state of the part, or the (palm, edge) pairs ``states``), the lattice points
    where the map and the rule disagree farther than the tolerance from the map's boundary."""
    (l0, l1), (r0, r1) = DEVICE.left_limits_deg, DEVICE.right_limits_deg
    xs, ys = np.meshgrid(np.arange(l0, l1 + 1e-9, step), np.arange(r0, r1 + 1e-9, step))
    pts = np.stack([xs.ravel(), ys.ravel()], -1)
    pts = pts[pts.sum(axis=1) < 180.0]
    out = {}
    maps = R.regions(part, DEVICE) if states is None else {f"{p}:{i}-{j}": R.region(part, DEVICE, p, (i, j)) for p, (i, j) in states}
    for label, region in maps.items():
        exists = FlushRule(part, region.palm, region.edge).exists(DEVICE, pts[:, 0], pts[:, 1])
        wrong = np.flatnonzero(exists != shapely.contains_xy(region.geometry, pts[:, 0], pts[:, 1]))
        wrong = wrong[shapely.distance(region.geometry.boundary, shapely.points(pts[wrong])) > R.BOUNDARY_TOLERANCE_DEG]
        if len(wrong):
            out[label] = pts[wrong]
    return out


@pytest.mark.parametrize("name", ["house", "kite", "pseudotriangle", "hexagon", "long-rectangle", "l-bracket"])
def test_every_region_follows_the_rule_on_a_lattice_over_the_device(name):
    part = load_part(f"{EXAMPLES}/{name}.json")
    wrong = _disagreements(part, LATTICE_DEG)
    assert not wrong, {k: v[:3].tolist() for k, v in wrong.items()}


def test_the_20_gon_follows_the_rule_on_a_coarse_lattice():
    # three of its 40 states on a 0.5-degree lattice (all 40 took ~3 s; at 0.5 degrees these three
    # had the most wrong samples before the chord checks (CHORD_CHECK_DEG): 14, 23 and 14)
    wrong = _disagreements(load_part(f"{EXAMPLES}/20-gon.json"), 0.5, [("L", (15, 16)), ("R", (15, 16)), ("R", (17, 18))])
    assert not wrong, {k: v[:3].tolist() for k, v in wrong.items()}


def test_chord_checks_follow_a_wedge_past_the_window_border(monkeypatch):
    # the 30-gon's L:24-25 narrows to a wedge ending near (85.76, 0): the 1-degree contour stops at
    # phi_R = 1, a repair window above it ends the map along its border there; the check either side
    # of that chord (CHORD_CHECK_DEG) finds the wedge going on below, so the cells below are windowed
    # too, round after round, and the map follows the wedge down to where it is thinner than the
    # finest window grid (phi_R ~0.15)
    xs, ys = np.meshgrid(np.arange(84.8, 85.8, 0.01), np.arange(0.0, 1.2, 0.01))
    part, edge, pts, exists = _l_24_25_of_the_30_gon(np.stack([xs.ravel(), ys.ravel()], -1))
    assert exists.sum() > 1000  # the physics: the wedge is there
    left = _wrong(part, edge, pts, exists)
    assert len(left) < 50 and left[:, 1].max() < 0.2, (len(left), left[:, 1].max())
    monkeypatch.setattr(R, "CHORD_CHECK_DEG", 0.0)
    monkeypatch.setattr(R, "TIP_PROBE_DEG", 0.0)  # the tips' tracing (test_thin_tips_...) follows it too
    assert len(_wrong(part, edge, pts, exists)) > 900  # without either the map ends at phi_R = 1


def test_chord_checks_mend_a_band_cut_between_the_grid_nodes(monkeypatch):
    # the 30-gon's R:3-4 is a band ~0.7 degrees wide crossing the cell (4..5, 47..48) between its
    # nodes: the contour cut it in two, and the refinement's samples along the cuts' normals jumped
    # over the gap; the rule either side of each cut (CHORD_CHECK_DEG) disagrees with the map there
    part = _polygon_30()
    edge = next(e for e in part.hull_edges() if e[0] == 3)
    xs, ys = np.meshgrid(np.arange(4.0, 5.0, 0.02), np.arange(47.0, 48.0, 0.02))
    pts = np.stack([xs.ravel(), ys.ravel()], -1)
    exists = FlushRule(part, "R", edge).exists(DEVICE, pts[:, 0], pts[:, 1])
    assert bool(FlushRule(part, "R", edge).exists(DEVICE, 4.5, 47.5)) and exists.sum() > 800  # the physics: the band
    assert len(_wrong(part, edge, pts, exists, "R")) == 0 and R.region(part, DEVICE, "R", edge).contains(4.5, 47.5)
    monkeypatch.setattr(R, "CHORD_CHECK_DEG", 0.0)
    assert len(_wrong(part, edge, pts, exists, "R")) > 300 and not R.region(part, DEVICE, "R", edge).contains(4.5, 47.5)


def test_a_wedge_pinched_at_the_other_palm_s_zero_angle_is_followed_to_its_tip():
    # the 20-gon's R:8-9 is a wedge whose width goes as sin(phi_L) (the centres of the kink's two
    # sides meet as the left palm's normal turns vertical): thinner than the grid below phi_L ~6; the
    # map used to stop at phi_L ~2.4 (92 wrong 0.1-degree samples, up to 1.9 degrees from the map)
    part = load_part(f"{EXAMPLES}/20-gon.json")
    xs, ys = np.meshgrid(np.arange(0.2, 3.0, 0.02), np.arange(44.0, 53.0, 0.02))
    pts = np.stack([xs.ravel(), ys.ravel()], -1)
    exists = FlushRule(part, "R", (8, 9)).exists(DEVICE, pts[:, 0], pts[:, 1])
    assert exists.sum() > 1500 and exists[pts[:, 0] < 1.0].sum() > 50  # the physics: the wedge, to phi_L < 1
    left = _wrong(part, (8, 9), pts, exists, "R")
    assert len(left) == 0 or left[:, 0].max() < 0.5, left[:5].tolist()


def test_switch_seeds_find_a_strip_along_an_opening_between_the_grid_nodes(monkeypatch):
    # the 30-gon's L:24-25 also exists on a strip phi_L + phi_R in ~(162.3, 162.6), |phi_L - phi_R| < 17,
    # next to the opening 17.32 deg where the corner on the right palm changes: no node of the
    # 1-degree grid (whole-degree sums) lies in it, so without seeds the map misses it; samples along
    # that opening (SEED_STEP_DEG, on by default) find it and the repair windows contour it
    s, d = np.meshgrid(np.arange(162.25, 162.65, 0.02), np.arange(-16.0, 16.0, 0.1))
    part, edge, pts, exists = _l_24_25_of_the_30_gon(np.stack([(s + d).ravel() / 2, (s - d).ravel() / 2], -1))
    assert exists.sum() > 2000  # the physics: the strip is there
    assert R.SEED_STEP_DEG > 0
    left = _wrong(part, edge, pts, exists)
    assert len(left) < 100, len(left)
    monkeypatch.setattr(R, "SEED_STEP_DEG", 0.0)
    assert len(_wrong(part, edge, pts, exists)) > 2000  # without the seeds the map misses it


def test_crossing_checks_mend_a_gap_where_refined_rings_cross(monkeypatch):
    # the 30-gon's R:21-22 is a band ~1.2 degrees wide along phi_L + phi_R ~88 lying on the grid
    # cells' diagonals: the 1-degree contour gives one diamond per node with phi_L + phi_R = 88, the
    # refinement stretches each across the band, and two of them, (31, 57)'s and (35, 53)'s, cross:
    # the triangle between them near (31.2, 56.3), ~0.19 degrees across, was outside the map though
    # the state exists all over it; the chord checks at the crossing point (CROSSING_CHECKS) window it
    part = _polygon_30()
    edge = (21, 22)
    xs, ys = np.meshgrid(np.arange(30.5, 32.0, 0.01), np.arange(55.5, 57.0, 0.01))
    pts = np.stack([xs.ravel(), ys.ravel()], -1)
    exists = FlushRule(part, "R", edge).exists(DEVICE, pts[:, 0], pts[:, 1])
    triangle = shapely.Polygon([(31.0, 56.17), (31.35, 56.54), (31.17, 56.03)])  # two corners on the band's side
    in_triangle = shapely.contains_xy(triangle, pts[:, 0], pts[:, 1])
    assert in_triangle.sum() > 200 and exists[in_triangle].all()  # the physics: the state exists there
    assert len(_wrong(part, edge, pts, exists, "R")) == 0
    geometry = R.region(part, DEVICE, "R", edge).geometry
    assert geometry.contains(triangle.buffer(-R.BOUNDARY_TOLERANCE_DEG)) and not any(shapely.Polygon(h).intersects(triangle) for p in shapely.get_parts(geometry)
                                                   for h in p.interiors)
    monkeypatch.setattr(R, "CROSSING_CHECKS", False)
    assert len(_wrong(part, edge, pts, exists, "R")) > 200 and not R.region(part, DEVICE, "R", edge).contains(31.17, 56.25)


def _l_24_25_of_the_30_gon(pts: np.ndarray):
    """The 30-gon (benchmarks/pipeline.py), its edge 24-25, the points and the rule of L:24-25 at them."""
    part = _polygon_30()
    edge = next(e for e in part.hull_edges() if e[0] == 24)
    return part, edge, pts, FlushRule(part, "L", edge).exists(DEVICE, pts[:, 0], pts[:, 1])


def _polygon_30():
    """The 30-gon of benchmarks/pipeline.py."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from pipeline import polygon_30

    return polygon_30()


def _wrong(part, edge, pts: np.ndarray, exists: np.ndarray, palm: str = "L") -> np.ndarray:
    """The points where the map of ``palm``:``edge`` and ``exists`` disagree farther than the tolerance from the map's boundary."""
    region = R.region(part, DEVICE, palm, edge)
    w = np.flatnonzero(exists != shapely.contains_xy(region.geometry, pts[:, 0], pts[:, 1]))
    return pts[w[shapely.distance(region.geometry.boundary, shapely.points(pts[w])) > R.BOUNDARY_TOLERANCE_DEG]]


#: Tips the map had cut off before the switch seeds (SEED_STEP_DEG) and now has as the rule has them.
#: The L-bracket's R:4-5 at (0.3, 88) since the chord checks (CHORD_CHECK_DEG) and repair rounds.
MENDED_TIPS = [("l-bracket", "L", (0, 1), (76.25, 68.25), False), ("l-bracket", "L", (1, 2), (73.5, 16.5), True),
               ("l-bracket", "R", (4, 5), (0.3, 88.0), True)]
#: Tips of wedges (the rule True) and notches (False) thinner than 0.05 degrees that the map cut off
#: with a chord oblique to them (both chord checks beside them) until their tracing
#: (palmopt.regions._extend_tips): (part, palm, edge, a point of the tip, the rule's answer there).
#: The kite's and the house's were strict xfails; the 20-gon's and the L-bracket's the
#: 0.1-degree scan's samples farther than 0.05 degrees from the map (regions_scan.md at 2eff1f1).
TRACED_TIPS = [("kite", "L", (1, 2), (34.705, 55.3), False), ("house", "R", (0, 1), (81.25, 53.75), False),
               ("l-bracket", "L", (1, 2), (73.6, 16.4), True),
               ("20-gon", "L", (15, 16), (84.8, 75.7), True), ("20-gon", "L", (1, 2), (83.6, 56.1), False),
               ("20-gon", "L", (5, 6), (64.6, 30.3), True), ("20-gon", "L", (8, 9), (55.2, 0.1), True),
               ("20-gon", "R", (15, 16), (25.6, 74.4), True), ("20-gon", "R", (15, 16), (0.1, 84.2), True),
               ("20-gon", "R", (17, 18), (0.4, 89.2), True), ("20-gon", "R", (18, 19), (60.7, 62.8), False),
               ("20-gon", "R", (2, 3), (0.1, 85.0), True)]


@pytest.mark.parametrize("name, palm, edge, phi, exists", MENDED_TIPS)  # the traced ones: below, with a window
def test_mended_tips_are_in_the_map_as_the_rule_has_them(name, palm, edge, phi, exists):
    _tip_in_map(name, palm, edge, phi, exists)


def _tip_in_map(name, palm, edge, phi, exists):
    part = load_part(f"{EXAMPLES}/{name}.json")
    assert bool(FlushRule(part, palm, edge).exists(DEVICE, *phi)) is exists  # the physics
    region = R.region(part, DEVICE, palm, edge)
    assert region.contains(*phi) is exists or region.boundary.distance(shapely.Point(phi)) <= R.BOUNDARY_TOLERANCE_DEG


def _tip_window(name, palm, edge, phi, half=0.06, step=0.004):
    """The part, a fine lattice around ``phi`` and the rule of ``palm``:``edge`` on it."""
    part = load_part(f"{EXAMPLES}/{name}.json")
    xs, ys = np.meshgrid(np.arange(phi[0] - half, phi[0] + half, step), np.arange(phi[1] - half, phi[1] + half, step))
    pts = np.stack([xs.ravel(), ys.ravel()], -1)
    pts = pts[(pts[:, 0] >= 0) & (pts[:, 1] >= 0) & (pts.sum(axis=1) < 180.0)]
    return part, pts, FlushRule(part, palm, edge).exists(DEVICE, pts[:, 0], pts[:, 1])


@pytest.mark.parametrize("name, palm, edge, phi, exists", TRACED_TIPS)
def test_traced_tips_follow_the_rule_around_them(name, palm, edge, phi, exists):
    part, pts, rule = _tip_window(name, palm, edge, phi)
    assert bool(FlushRule(part, palm, edge).exists(DEVICE, *phi)) is exists  # the physics: the point is in the tip
    assert 5 < (rule == exists).sum() < 0.5 * len(pts)  # a thin feature: a small share of the window
    region = R.region(part, DEVICE, palm, edge)
    wrong = np.flatnonzero(rule != shapely.contains_xy(region.geometry, pts[:, 0], pts[:, 1]))
    far = shapely.distance(region.boundary, shapely.points(pts[wrong])) > R.BOUNDARY_TOLERANCE_DEG
    assert not far.any(), pts[wrong[far]][:5].round(3).tolist()
    assert region.contains(*phi) is exists or region.boundary.distance(shapely.Point(phi)) <= R.BOUNDARY_TOLERANCE_DEG


@pytest.mark.parametrize("name, palm, edge, phi, exists", [TRACED_TIPS[k] for k in (1, 2, 9)])
def test_without_the_tracing_the_tips_are_cut_off(monkeypatch, name, palm, edge, phi, exists):
    monkeypatch.setattr(R, "TIP_PROBE_DEG", 0.0)
    region = R.region(load_part(f"{EXAMPLES}/{name}.json"), DEVICE, palm, edge)
    assert region.contains(*phi) is not exists and region.boundary.distance(shapely.Point(phi)) > 0.01


@pytest.mark.parametrize("workers", [0, -1])
def test_a_bad_workers_count_is_refused_naming_it(workers):
    with pytest.raises(PlanningError, match=rf"workers must be a whole number >= 1, got {workers}$"):
        R.regions(default_part(), DEVICE, workers=workers)
