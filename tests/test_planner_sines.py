"""The crossings' sines, computed as numpy arrays, are shapely's to the last bit.

The crossings' sines once asked shapely (GEOS's LengthIndexedLine) where each crossing lies along
its boundary piece and for the points 1e-3 before and after it; the walk now measures the first
(``Crossing.piece_along_deg``) and ``planner._piece_tangents`` interpolates the others, in the same
arithmetic on arrays. These tests walk many motions over the house's and the L-bracket's region
maps and compare every crossing's three numbers (the length along the piece, the points before and
after) with shapely's, and the sines with those the shapely way gives, for equality.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from palmopt import load_part
from palmopt.device import Device
from palmopt.planner import _crossing_sine_array, _piece_tangents, _points_along, candidate_waypoints
from palmopt.regions import BoundaryPiece, regions
from palmopt.walk import walks_from

DEVICE = Device()
PARTS = Path(__file__).resolve().parent.parent / "examples" / "parts"


@pytest.fixture(scope="module", params=["house", "l-bracket"])
def walked(request):
    """(motions, walks) of every state from a few waypoints to every candidate waypoint."""
    region_map = regions(load_part(PARTS / f"{request.param}.json"), DEVICE)
    grid = candidate_waypoints(DEVICE, 1.0, 10.0)
    motions = [(label, a, b) for label in sorted(region_map) for a in grid[::9] for b in grid if b != a]
    return motions, walks_from(region_map, motions), region_map


def _shapely_sines(keys, nominal):
    """The sines as they were computed with shapely's vectorised functions (the oracle)."""
    out = [[] for _ in nominal]
    owners, lines, points = [], [], []
    for k, w in enumerate(nominal):
        if w.outcome == "resting" and w.final_label is not None:
            for c in w.crossings:
                owners.append(k)
                lines.append(c.piece.line)
                points.append(c.at)
    lines = np.array(lines, dtype=object)
    s = shapely.line_locate_point(lines, shapely.points(np.array(points, dtype=float)))
    p = shapely.get_coordinates(shapely.line_interpolate_point(lines, np.maximum(0.0, s - 1e-3)))
    q = shapely.get_coordinates(shapely.line_interpolate_point(lines, np.minimum(shapely.length(lines), s + 1e-3)))
    tangent = q - p
    norm = np.hypot(tangent[:, 0], tangent[:, 1])
    direction = np.array([keys[k][2] for k in owners], dtype=float) - np.array([keys[k][1] for k in owners], dtype=float)
    direction /= np.maximum(np.hypot(direction[:, 0], direction[:, 1]), 1e-12)[:, None]
    tangent = tangent / np.where(norm == 0.0, 1.0, norm)[:, None]
    sine = np.where(norm == 0.0, 1.0, np.abs(tangent[:, 0] * direction[:, 1] - tangent[:, 1] * direction[:, 0]))
    for k, value in zip(owners, sine.tolist()):
        out[k].append(value)
    return out


def test_the_points_along_each_piece_are_geos_s(walked):
    _, nominal, region_map = walked
    crossings = [c for w in nominal for c in w.crossings]
    assert len(crossings) > 2000
    lines = np.array([c.piece.line for c in crossings], dtype=object)
    at = np.array([c.at for c in crossings], dtype=float)
    s = shapely.line_locate_point(lines, shapely.points(at))
    assert np.array_equal(np.array([c.piece_along_deg for c in crossings]), s)
    before = shapely.get_coordinates(shapely.line_interpolate_point(lines, np.maximum(0.0, s - 1e-3)))
    after = shapely.get_coordinates(shapely.line_interpolate_point(lines, np.minimum(shapely.length(lines), s + 1e-3)))
    p, q = _piece_tangents(crossings, region_map)
    assert np.array_equal(p, before) and np.array_equal(q, after)


def test_the_sines_are_those_of_shapely(walked):
    motions, nominal, region_map = walked
    sine, counts = _crossing_sine_array(motions, nominal, region_map)
    theirs = _shapely_sines(motions, nominal)
    assert counts == list(map(len, theirs)) and sine.tolist() == [v for row in theirs for v in row]
    assert len(sine) > 2000 and any(not w.crossings for w in nominal)


def test_a_piece_at_its_ends_along_a_zero_length_chord_and_off_it():
    """Points within 1e-3 of either end (the lengths clamped), on a vertex, next to a repeated vertex, off the piece."""
    piece = BoundaryPiece(shapely.LineString([(0, 0), (1, 0), (1, 0), (1, 2), (4, 6)]), "transition", "X")
    at = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [4.0, 6.0], [0.5, 0.0005], [3.9994, 5.9992], [2.0, 2.0]])
    lines = np.array([piece.line] * len(at), dtype=object)
    s = shapely.line_locate_point(lines, shapely.points(at))
    xy = shapely.get_coordinates(piece.line)
    lengths = np.sqrt(np.sum(np.diff(xy, axis=0) ** 2, axis=1))
    along = np.concatenate([[0.0], np.add.accumulate(lengths)])  # GEOS's lengths, added chord by chord
    p = _points_along(xy, lengths, along, np.maximum(0.0, s - 1e-3))
    q = _points_along(xy, lengths, along, np.minimum(along[-1], s + 1e-3))
    assert np.array_equal(p, shapely.get_coordinates(shapely.line_interpolate_point(lines, np.maximum(0.0, s - 1e-3))))
    assert np.array_equal(q, shapely.get_coordinates(shapely.line_interpolate_point(lines, np.minimum(shapely.length(lines), s + 1e-3))))
