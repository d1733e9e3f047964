"""The part model and part files: good parts round-trip, every bad input has a one-line error."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from palmopt.errors import PalmoptError, PartError
from palmopt.part import Part
from palmopt.part_io import load_part, part_from_dict, part_to_dict, save_part
from palmopt.parts import default_part

HOUSE = [[0, 0], [0.04, 0], [0.04, 0.04], [0.02, 0.06], [0, 0.04]]


def test_default_part_is_the_house_pentagon():
    part = default_part()
    assert part.name == "house"
    assert part.vertices.tolist() == HOUSE
    # centroid of a 4x4 square (at height 2) and a 4x2 triangle roof (at height 4 + 2/3), area-weighted
    assert part.center_of_mass == pytest.approx([0.02, (16 * 0.02 + 4 * (0.04 + 0.02 / 3)) / 20], abs=1e-12)
    assert part.mass == 0.1 and part.is_convex


def test_clockwise_outline_keeps_file_indices_and_gives_a_counter_clockwise_hull():
    cw = Part.from_vertices(HOUSE[::-1])
    assert cw.vertices.tolist() == HOUSE[::-1]  # nothing the user gave is changed
    hull = cw.hull_points
    from palmopt.geometry import signed_area

    area = signed_area(hull)
    assert area > 0
    assert sorted(cw.hull.tolist()) == [0, 1, 2, 3, 4]


def test_non_convex_outline_uses_its_hull_with_file_indices():
    bracket = Part.from_vertices([[0, 0], [0.05, 0], [0.05, 0.015], [0.015, 0.015], [0.015, 0.04], [0, 0.04]])
    assert not bracket.is_convex
    assert bracket.hull_edges() == [(0, 1), (1, 2), (2, 4), (4, 5), (5, 0)]


def test_inertia_of_a_uniform_rectangle_and_of_an_offset_com():
    a, b, m = 0.04, 0.02, 0.1
    box = Part.from_vertices([[0, 0], [a, 0], [a, b], [0, b]], mass=m)
    assert box.inertia == pytest.approx(m * (a * a + b * b) / 12, rel=1e-12)
    off = Part.from_vertices([[0, 0], [a, 0], [a, b], [0, b]], center_of_mass=[0.015, 0.01], mass=m)
    assert off.inertia == pytest.approx(m * (a * a + b * b) / 12 + m * 0.005**2, rel=1e-12)


def test_round_trip_through_a_file(tmp_path):
    part = Part.from_vertices(HOUSE, center_of_mass=[0.02, 0.02], mass=0.25, mu_max=0.4, name="h")
    path = tmp_path / "h.json"
    save_part(part, path)
    back = load_part(path)
    assert back.vertices.tolist() == part.vertices.tolist()
    assert back.center_of_mass.tolist() == [0.02, 0.02]
    assert (back.mass, back.mu_max, back.inertia, back.name) == (0.25, 0.4, part.inertia, "h")
    assert json.loads(path.read_text())["format"] == "palmopt-part/1"


def _doc(**fields):
    d = {"format": "palmopt-part/1", "vertices": HOUSE}
    d.update(fields)
    return d


BAD_PARTS = [
    (_doc(vertices=[[0, 0], [1, 0]]), r"at least 3 distinct vertices, got 2"),
    (_doc(vertices=[[0, 0], [0.01, 0], [0, 0], [0.01, 0]]), r"at least 3 distinct vertices, got 2"),
    (_doc(vertices=[[0, 0], [0.02, 0], [0.02, 0.02], [0, 0]]), r"vertex 3 \[0.0, 0.0\] repeats vertex 0"),
    (_doc(vertices="square"), r"vertices must be a list of \[x, y\] pairs, got str"),
    (_doc(vertices=[[0, 0], [1, 0, 2], [0, 1]]), r"vertices\[1\] must be an \[x, y\] pair, got \[1, 0, 2\]"),
    (_doc(vertices=[[0, 0], ["a", 0], [0, 1]]), r"vertices\[1\]\[0\] must be a number, got 'a'"),
    (_doc(vertices=[[0, 0], [True, 0], [0, 1]]), r"vertices\[1\]\[0\] must be a number, got True"),
    (_doc(vertices=[[0, 0], [math.nan, 0], [0, 1]]), r"vertices\[1\]\[0\] must be finite, got nan"),
    (_doc(vertices=[[0, 0], [math.inf, 0], [0, 1]]), r"vertices\[1\]\[0\] must be finite, got inf"),
    (_doc(vertices=[[0, 0], [0.01, 0], [0.02, 0]]), r"area is zero or tiny: 0 m\^2 \(the limit is"),
    (_doc(vertices=[[0, 0], [0.05, 0], [0.05, 1e-6], [0, 1e-6]]), r"area is zero or tiny: 5e-08 m\^2"),
    (_doc(vertices=[[0, 0], [0.02, 0.02], [0.02, 0], [0, 0.02]]), r"the outline intersects itself \(Self-intersection"),
    (_doc(center_of_mass=[0.1, 0.1]), r"center_of_mass \[0.1, 0.1\] must lie strictly inside the convex hull"),
    (_doc(center_of_mass=[0.0, 0.02]), r"center_of_mass \[0.0, 0.02\] must lie strictly inside"),
    (_doc(center_of_mass=[0.02]), r"center_of_mass\[0\] must be an \[x, y\] pair"),
    (_doc(mass=-1), r"mass must be in \(0, 1000.0\] kg, got -1"),
    (_doc(mass=0), r"mass must be in \(0, 1000.0\] kg, got 0"),
    (_doc(mass=math.nan), r"mass must be finite, got nan"),
    (_doc(mass="heavy"), r"mass must be a number, got 'heavy'"),
    (_doc(mu_max=-0.1), r"mu_max must be in \[0, 10.0\], got -0.1"),
    (_doc(mu_max=math.inf), r"mu_max must be finite, got inf"),
    (_doc(inertia=0), r"inertia must be positive"),
    (_doc(format="palmopt-part/2"), r"unknown part format 'palmopt-part/2' \(this palmopt reads 'palmopt-part/1'\)"),
    ({"vertices": HOUSE}, r"missing 'format' field \(expected 'palmopt-part/1'\)"),
    ({"format": "palmopt-part/1"}, r"missing 'vertices' field"),
    (_doc(centre_of_mass=[0, 0]), r"unknown field\(s\) 'centre_of_mass'; known: "),
    ([HOUSE], r"a part file must hold a JSON object, got list"),
    (_doc(vertices=[[0, 0], [100, 0], [0, 100]]), r"vertex coordinates must be within \+-10.0 m, got 100 m"),
    (_doc(vertices=[[0, 0], [1e-4, 0], [0, 1e-4]]), r"diameter must be at least 0.001 m, got 0.000141 m"),
    (_doc(vertices=[[0.01 * math.cos(t), 0.01 * math.sin(t)] for t in np.linspace(0, 2 * math.pi, 1001, endpoint=False)]),
     r"at most 1000 vertices, got 1001"),
    (_doc(name=""), r"name must be a non-empty string, got ''"),
]


@pytest.mark.parametrize("data,message", BAD_PARTS, ids=[m[:40] for _, m in BAD_PARTS])
def test_bad_part_is_a_one_line_part_error(data, message):
    with pytest.raises(PartError, match=message) as info:
        part_from_dict(data)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, PalmoptError)


@pytest.mark.parametrize("content,message", [
    ("", r"is empty"),
    ("   \n", r"is empty"),
    ('{"format": "palmopt-part/1", "vertices": [[0, 0], [0.04', r"is not valid JSON \(truncated\?\): .* at line 1 column"),
    (b"\xff\xfe\x00", r"is not UTF-8 text"),
])
def test_bad_part_file_is_a_one_line_part_error(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(PartError, match=message):
        load_part(path)


def test_unreadable_part_file(tmp_path):
    with pytest.raises(PartError, match=r"cannot read part file '.*': Is a directory"):
        load_part(tmp_path)
    with pytest.raises(PartError, match=r"cannot read part file '.*missing.json': No such file or directory"):
        load_part(tmp_path / "missing.json")


def test_a_huge_part_file_is_refused_before_reading(tmp_path):
    path = tmp_path / "huge.json"
    with open(path, "wb") as f:
        f.truncate(10_000_001)
    with pytest.raises(PartError, match=r"is 10000001 bytes; the limit is 10000000 bytes"):
        load_part(path)


def test_part_to_dict_is_json_and_reads_back():
    part = default_part()
    text = json.dumps(part_to_dict(part))
    assert part_from_dict(json.loads(text)).vertices.tolist() == part.vertices.tolist()
