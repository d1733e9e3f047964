"""palmopt.walk: the exact segment arithmetic against GEOS, degenerate motions against the shapely
reference walk, and the batched walks() against one walk() per motion."""

from __future__ import annotations

import functools
import gc
import math
import pickle
from fractions import Fraction

import numpy as np
import pytest
import shapely

from palmopt.device import Device
from palmopt.parts import default_part
from palmopt.regions import regions
from palmopt.walk import (_BOUNDARIES, _boundary, _line_intersection, _locate, _orientation, _point_segment_distance,
                          _segment_points, _walk_reference, walk, walks)


@functools.lru_cache(maxsize=None)
def _house():
    return regions(default_part(), Device())


def _geos_points(p1, p2, q1, q2) -> set[tuple[float, float]]:
    g = shapely.intersection(shapely.linestrings([p1, p2]), shapely.linestrings([q1, q2]))
    return set(map(tuple, shapely.get_coordinates(g).tolist()))


def _pairs(rng: np.random.Generator, n: int) -> list[tuple[tuple[float, float], ...]]:
    """Segment pairs: random, through grid-line vertices, collinear, sharing or touching ends."""
    out = []
    pt = lambda: tuple(float(v) for v in rng.uniform(0, 90, 2))  # noqa: E731
    for _ in range(n):
        p1, p2, q1, q2 = pt(), pt(), pt(), pt()
        x = float(rng.integers(0, 90))
        on = (x, float(rng.uniform(0, 90)))
        m = (p1[0] + 0.5 * (p2[0] - p1[0]), p1[1] + 0.5 * (p2[1] - p1[1]))
        ys = sorted(float(v) for v in rng.uniform(0, 90, 4))
        out += [(p1, p2, q1, q2),
                ((x, float(rng.integers(0, 90))), (x, float(rng.integers(0, 90))), on, q2),  # a vertex on the motion's grid line
                ((x, ys[0]), (x, ys[2]), (x, ys[1]), (x, ys[3])),  # collinear, overlapping
                ((x, ys[0]), (x, ys[1]), (x, ys[1]), (x, ys[2])),  # collinear, end to end
                (p1, p2, p2, q2), (p1, p2, p1, q1), (p1, p2, m, q2)]  # shared ends, an end inside the other
    return out


def test_segment_intersections_are_geos_points_bit_for_bit():
    rng = np.random.default_rng(3)
    cases = _pairs(rng, 400)
    for p1, p2, q1, q2 in cases:
        assert set(_segment_points(*p1, *p2, *q1, *q2)) == _geos_points(p1, p2, q1, q2), (p1, p2, q1, q2)
    assert sum(1 for c in cases if _geos_points(*c)) > 1000  # most cases meet


def test_orientation_is_exact_where_floating_point_cannot_tell():
    # q is on the line p1 p2 in exact arithmetic only up to one unit in the last place
    p1, p2 = (0.1, 0.1), (0.3, 0.3)
    for q in [(0.2, 0.2), (0.2, math.nextafter(0.2, 1.0)), (0.2, math.nextafter(0.2, 0.0)), (1e17, 1e17 + 16.0)]:
        exact = (Fraction(p2[0]) - Fraction(p1[0])) * (Fraction(q[1]) - Fraction(p2[1])) - \
                (Fraction(p2[1]) - Fraction(p1[1])) * (Fraction(q[0]) - Fraction(p2[0]))
        assert _orientation(*p1, *p2, *q) == (exact > 0) - (exact < 0)
    assert _orientation(0.0, 0.0, 1.0, 0.0, 0.5, 1e-300) == 1
    assert _orientation(0.0, 0.0, 1.0, 0.0, 0.5, -1e-300) == -1


def test_line_intersection_is_the_exact_point_correctly_rounded():
    rng = np.random.default_rng(5)
    for _ in range(300):
        p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y = (float(v) for v in rng.uniform(-90, 90, 8))
        F = Fraction
        px, py, pw = F(p1y) - F(p2y), F(p2x) - F(p1x), F(p1x) * F(p2y) - F(p2x) * F(p1y)
        qx, qy, qw = F(q1y) - F(q2y), F(q2x) - F(q1x), F(q1x) * F(q2y) - F(q2x) * F(q1y)
        w = px * qy - qx * py
        exact = (float((py * qw - qy * pw) / w), float((qx * pw - px * qw) / w))  # Fraction -> float rounds correctly
        assert _line_intersection(p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y) == exact
    assert _line_intersection(0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 2.0) is None  # parallel


def test_distances_and_locations_are_geos_values_bit_for_bit():
    rng = np.random.default_rng(7)
    for _ in range(500):
        k = int(rng.integers(2, 7))
        line = rng.uniform(0, 90, (k, 2))
        p = line[rng.integers(k)] + (rng.normal(0, 1e-14, 2) if rng.random() < 0.5 else rng.uniform(-5, 5, 2))
        geometry, point = shapely.linestrings(line), shapely.points(p)
        mine = min(_point_segment_distance(float(p[0]), float(p[1]), *map(float, line[i]), *map(float, line[i + 1])) for i in range(k - 1))
        assert mine == float(shapely.distance(geometry, point))
        assert _locate(line.tolist(), float(p[0]), float(p[1])) == float(shapely.line_locate_point(geometry, point))


def _same(new, old) -> None:
    assert (new.outcome, new.reason, new.final_label) == (old.outcome, old.reason, old.final_label)
    assert [(c.from_label, c.to_label, c.fraction, c.at, c.piece_clearance_deg) for c in new.crossings] == \
           [(c.from_label, c.to_label, c.fraction, c.at, c.piece_clearance_deg) for c in old.crossings]
    assert all(c.piece is e.piece for c, e in zip(new.crossings, old.crossings))


def test_a_roof_tip_crosses_one_piece_into_the_roof_state():
    region_map = _house()
    w = walk(region_map, "L:1-2", (20.0, 40.0), (80.0, 40.0))
    assert (w.outcome, w.final_label, [c.to_label for c in w.crossings]) == ("resting", "R:3-4", ["R:3-4"])
    c = w.crossings[0]
    assert c.at[1] == 40.0 and 60.0 < c.at[0] < 75.0 and c.fraction == pytest.approx((c.at[0] - 20.0) / 60.0, abs=1e-12)
    assert region_map["L:1-2"].piece_at(*c.at) is c.piece and c.piece_clearance_deg > 0.0
    _same(w, _walk_reference(region_map, "L:1-2", (20.0, 40.0), (80.0, 40.0)))


@pytest.mark.filterwarnings("ignore:invalid value encountered in divide")  # the reference's 0/0 on a 1e-200 motion
def test_degenerate_motions_match_the_reference():
    region_map = _house()
    region = region_map["L:1-2"]
    ring = np.asarray(max(region.pieces, key=lambda p: len(p.line.coords)).line.coords)
    v, w = tuple(map(float, ring[5])), tuple(map(float, ring[6]))
    inside = (20.0, 40.0)
    cases = [
        ("L:1-2", inside, inside),  # zero length
        ("L:1-2", v, inside), ("L:1-2", inside, v),  # from and to a boundary vertex
        ("L:1-2", v, w), ("L:1-2", w, v),  # along a boundary chord
        ("L:1-2", (1.5 * v[0] - 0.5 * w[0], 1.5 * v[1] - 0.5 * w[1]), (1.5 * w[0] - 0.5 * v[0], 1.5 * w[1] - 0.5 * v[1])),
        ("L:1-2", (v[0] - 3.0, v[1] - 2.0), (v[0] + 3.0, v[1] + 2.0)),  # through a vertex
        ("L:1-2", (v[0], v[1] - 5.0), (v[0], v[1] + 5.0)),  # along the vertex's grid line
        ("L:1-2", (80.0, 40.0), (20.0, 40.0)),  # starting outside the region
        ("X:9-9", inside, (30.0, 30.0)),  # no such state
        ("L:1-2", (1e-200, 40.0), (2e-200, 40.0)),  # so short its length squared is 0
        ("L:1-2", (1e-200, 40.0), (-1e-200, 40.0)),  # and across the joint limit (the reference sees 0/0: no crossing)
        ("L:1-2", v, (v[0] + 1e-12, v[1] - 1e-12)),  # a millionth of a micro-degree, from the boundary
    ]
    for label, a, b in cases:
        _same(walk(region_map, label, a, b), _walk_reference(region_map, label, a, b))
    assert walk(region_map, "L:1-2", inside, inside).final_label == "L:1-2"
    assert walk(region_map, "L:1-2", (80.0, 40.0), (20.0, 40.0)).outcome == "uncertain"
    assert "does not exist" in walk(region_map, "L:1-2", (80.0, 40.0), (20.0, 40.0)).reason
    assert walk(region_map, "X:9-9", inside, (30.0, 30.0)).reason == "no region for state 'X:9-9'"


def test_walks_together_equal_walks_one_by_one():
    region_map = _house()
    rng = np.random.default_rng(11)
    a, b = (30.0, 40.0), (70.0, 45.0)
    motions = [(a, b)] + [((a[0] + dl, a[1] + dr), (b[0] + dl, b[1] + dr)) for dl, dr in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    motions += [(a, tuple(map(float, rng.uniform(0, 90, 2)))) for _ in range(20)] + [(a, a), ((85.0, 40.0), b)]
    together = walks(region_map, "L:1-2", motions)
    for (s, e), w in zip(motions, together):
        _same(w, walk(region_map, "L:1-2", s, e))
    assert len({w.final_label or w.outcome for w in together}) >= 3  # they went different ways
    assert walks(region_map, "L:1-2", []) == []


def test_region_arrays_are_built_once_per_region_and_dropped_with_it():
    region_map = _house()
    region = region_map["L:0-1"]
    assert _boundary(region) is _boundary(region) and _boundary(region).exact
    copy = pickle.loads(pickle.dumps(region))
    built = _boundary(copy)
    assert built is not _boundary(region)
    key = id(copy)
    del copy, built
    gc.collect()
    assert key not in _BOUNDARIES


def test_remembered_start_containment_is_shapely_containment(monkeypatch):
    import palmopt.walk as walk_module

    region = _house()["L:1-2"]
    bnd = _boundary(region)
    rng = np.random.default_rng(13)
    points = [tuple(map(float, q)) for q in rng.uniform(0, 90, (50, 2))]
    points += points[:10] + [tuple(map(float, ring)) for ring in np.asarray(region.pieces[0].line.coords)[:5]]  # repeats, boundary
    truth = shapely.contains_xy(region.geometry, [q[0] for q in points], [q[1] for q in points]).tolist()
    monkeypatch.setattr(walk_module, "_MEMO_POINTS", 20)  # the memo empties itself as it goes
    bnd.inside_at.clear()
    for k in range(0, len(points), 10):
        assert bnd.contains(points[k:k + 10]) == truth[k:k + 10]
        assert len(bnd.inside_at) <= 20 + 10
    assert bnd.contains(points[::-1]) == truth[::-1]
    assert any(truth) and not all(truth)


def test_a_region_whose_pieces_are_not_its_rings_is_walked_by_the_reference(monkeypatch):
    import palmopt.walk as walk_module

    region_map = pickle.loads(pickle.dumps(_house()))  # fresh regions: no arrays built yet
    monkeypatch.setattr(walk_module._Boundary, "_same_chords", lambda self, region, chords: False)
    calls = []
    reference_step = walk_module._reference_step
    monkeypatch.setattr(walk_module, "_reference_step", lambda region, r: calls.append(region.label) or reference_step(region, r))
    for a, b in [((20.0, 40.0), (80.0, 40.0)), ((20.0, 40.0), (25.0, 41.0)), ((80.0, 40.0), (20.0, 40.0))]:
        _same(walk(region_map, "L:1-2", a, b), _walk_reference(region_map, "L:1-2", a, b))
    assert calls[:2] == ["L:1-2", "R:3-4"]
