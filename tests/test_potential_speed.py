"""The fast construction of PotentialCurve against independent computations.

Nothing here uses palmopt's pieces to check the pieces: heights come straight from the vertex
heights over the palms (tests/oracles.py), breakpoints from where two hull vertices are equally
low over a palm, support vertices from an argmin at each piece's midpoint. The degenerate path
(pieces too short for their support to follow from the breakpoints) is forced and checked the same
way. benchmarks/potential_speed.py compares the numbers with the earlier implementation bit for bit.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from oracles import wedged_heights
from palmopt.device import Configuration, Device
from palmopt.part import Part
from palmopt.parts import default_part

potential = sys.modules["palmopt.potential"]  # the module (palmopt.potential is also a function's name)
PotentialCurve = potential.PotentialCurve

sys.path.insert(0, "benchmarks")
from pipeline import polygon_30  # noqa: E402

DEVICE = Device()
CONFIGS = [(45.0, 45.0), (0.0, 30.0), (72.5, 10.0), (33.0, 51.0), (89.0, 1.0)]
L_BRACKET = Part.from_vertices([[0, 0], [0.05, 0], [0.05, 0.01], [0.01, 0.01], [0.01, 0.04], [0, 0.04]], name="l-bracket")


def _normals(config: Configuration) -> dict[str, np.ndarray]:
    return {"L": np.array([math.sin(config.phi_left), math.cos(config.phi_left)]),
            "R": np.array([-math.sin(config.phi_right), math.cos(config.phi_right)])}


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _lowest(part: Part, n: np.ndarray, theta: float) -> int:
    """The hull vertex (file index) lowest over a palm of normal n, by brute force."""
    heights = [float(n @ (_rot(theta) @ part.vertices[i])) for i in part.hull]
    return int(part.hull[int(np.argmin(heights))])


@pytest.mark.parametrize("part", [default_part(), polygon_30(), L_BRACKET], ids=lambda p: p.name)
@pytest.mark.parametrize("phi", CONFIGS, ids=str)
def test_curve_matches_vertex_heights_flush_edges_and_supports(part, phi):
    config = DEVICE.configuration(*phi)
    curve = PotentialCurve(part, config)
    normals = _normals(config)
    # every hull edge is flush once per palm: both its ends equally low over that palm, lowest of all
    flush = {(palm, edge) for b in curve.breakpoints for palm, edge in b.edges}
    assert flush == {(palm, edge) for edge in part.hull_edges() for palm in "LR"}
    scale = part.diameter
    for b in curve.breakpoints:
        for palm, (i, j) in b.edges:
            n, rot = normals[palm], _rot(b.theta)
            hi, hj = float(n @ (rot @ part.vertices[i])), float(n @ (rot @ part.vertices[j]))
            lowest = min(float(n @ (rot @ part.vertices[k])) for k in part.hull)
            assert abs(hi - hj) <= 1e-13 * scale and abs(hi - lowest) <= 1e-13 * scale
    assert [b.theta for b in curve.breakpoints] == sorted(b.theta for b in curve.breakpoints)
    for k, piece in enumerate(curve.pieces):
        assert piece.start == curve.breakpoints[k].theta
        mid = piece.start + 0.5 * piece.length
        assert piece.support == (_lowest(part, normals["L"], mid), _lowest(part, normals["R"], mid))
    assert sum(p.length for p in curve.pieces) == pytest.approx(2 * math.pi, abs=1e-12)
    # the potential at many orientations, straight from the vertex heights
    thetas = np.linspace(0.0, 2 * math.pi, 721)
    direct = wedged_heights(part, config, thetas)
    from_curve = np.array([curve.height(float(t)) for t in thetas])
    assert np.max(np.abs(direct - from_curve)) <= 1e-13 * scale
    t, com = curve.pose(1.0)
    assert com[1] == pytest.approx(wedged_heights(part, config, np.array([1.0]))[0], abs=1e-15)
    corners = t + part.hull_points @ _rot(1.0).T
    for palm in "LR":  # the pose touches each palm and lies inside the V
        assert float(np.min(corners @ normals[palm])) == pytest.approx(0.0, abs=1e-15)


def test_piece_at_sides_of_a_breakpoint_and_across_zero():
    part = default_part()
    curve = PotentialCurve(part, DEVICE.configuration(30.0, 55.0))
    for k, b in enumerate(curve.breakpoints):
        assert curve.piece_at(b.theta, +1) is curve.pieces[k]
        assert curve.piece_at(b.theta, -1) is curve.pieces[k - 1]
        assert curve.piece_at(b.theta + 1e-9) is curve.pieces[k]
        assert curve.piece_at(b.theta - 1e-9) is curve.pieces[k - 1]
        assert curve.piece_at(b.theta + 2 * math.pi) is curve.pieces[k]  # any turn of the angle
    first = curve.breakpoints[0].theta
    assert curve.piece_at(0.5 * first) is curve.pieces[-1]  # before the first breakpoint: the last piece wraps
    assert curve.piece_at(-1e-12) is curve.piece_at(2 * math.pi - 1e-12)


def test_short_pieces_take_their_supports_from_the_midpoints():
    """A square at 45 + 1e-6 degrees: left and right breakpoints 1.7e-8 rad apart, not merged,
    pieces far shorter than _SHORT_PIECE_RAD, so the supports come from the midpoint heights."""
    square = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
    config = Configuration(math.radians(45.0 + 1e-6), math.radians(45.0))
    curve = PotentialCurve(square, config)
    lengths = [p.length for p in curve.pieces]
    assert len(curve.pieces) == 8 and min(lengths) < potential._SHORT_PIECE_RAD
    normals = _normals(config)
    for piece in curve.pieces:
        mid = piece.start + 0.5 * piece.length
        assert piece.support == (_lowest(square, normals["L"], mid), _lowest(square, normals["R"], mid))
    thetas = np.linspace(0.0, 2 * math.pi, 401)
    direct = wedged_heights(square, config, thetas)
    assert np.max(np.abs(direct - [curve.height(float(t)) for t in thetas])) <= 1e-13 * square.diameter


def test_coincident_breakpoints_merge_into_a_double_flush():
    square = Part.from_vertices([[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
    curve = PotentialCurve(square, DEVICE.configuration(45.0, 45.0))
    assert len(curve.breakpoints) == 4 and all(len(b.edges) == 2 for b in curve.breakpoints)
    assert all([p for p, _ in b.edges] == ["L", "R"] for b in curve.breakpoints)
    for b, piece in zip(curve.breakpoints, curve.pieces):  # after a double flush both supports move on
        assert piece.support == (b.edge_on("L")[0], b.edge_on("R")[0])


def test_inverse_row_is_the_inverse():
    for phi_l, phi_r in [(0.0, 30.0), (30.0, 0.0), (45.0, 45.0), (10.0, 150.0), (120.0, 20.0), (89.99, 89.99)]:
        n = np.array([[math.sin(math.radians(phi_l)), math.cos(math.radians(phi_l))],
                      [-math.sin(math.radians(phi_r)), math.cos(math.radians(phi_r))]])
        row = np.array(potential._inverse_second_row(n))
        assert np.allclose(row @ n, [0.0, 1.0], rtol=0, atol=1e-14 * max(1.0, float(np.abs(row).max())))
        assert np.allclose(row, np.linalg.inv(n)[1], rtol=1e-14, atol=0)


def test_part_geometry_is_computed_once_per_part_and_dropped_with_it():
    import gc

    part = Part.from_vertices([[0, 0], [0.03, 0], [0.01, 0.02]], name="tri")
    first = PotentialCurve(part, DEVICE.configuration(40.0, 50.0))
    second = PotentialCurve(part, DEVICE.configuration(20.0, 60.0))
    assert first.geometry is second.geometry
    assert part in potential._GEOMETRY
    count = len(potential._GEOMETRY)
    del part, first, second
    gc.collect()
    assert len(potential._GEOMETRY) == count - 1
