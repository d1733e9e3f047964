"""The ``palmopt regions`` table: readable pieces (no zero lengths, loops and holes said as such,
parts separated), lengths that add up to the boundary, and the progress hook of ``regions()``."""

from __future__ import annotations

import importlib
import re

import pytest
import shapely
from shapely.geometry import LineString

from palmopt.cli import SHORTEST_PRINTED_PIECE_DEG, _regions_table, main
from palmopt.device import Device
from palmopt.part_io import load_part
from palmopt.regions import BoundaryPiece, Region

ROW = re.compile(r"^ {4,}(?P<outcome>\S+(?: \S+)*?) +(?P<length>\d\S*) deg  (?P<where>from \(.*\) to \(.*\)|loop around \(.*\))$")
regions_module = importlib.import_module("palmopt.regions")  # palmopt.regions is also the function
HEAD = re.compile(r"^(?P<label>[LR]:\d+-\d+): area ")


@pytest.fixture(scope="module")
def house_map():
    return regions_module.regions(load_part("examples/parts/house.json"), Device())


def _rows_by_region(text: str) -> dict[str, list[re.Match]]:
    out: dict[str, list[re.Match]] = {}
    label = None
    for line in text.splitlines():
        head = HEAD.match(line)
        if head:
            label = head["label"]
            out[label] = []
        elif (row := ROW.match(line)) is not None:
            out[label].append(row)
    return out


def test_house_table_has_no_zero_length_piece_and_the_lengths_add_up(house_map, monkeypatch, capsys):
    monkeypatch.setattr(regions_module, "regions", lambda part, device, **kw: house_map)  # computed once
    assert main(["regions", "examples/parts/house.json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    rows = _rows_by_region(out)
    assert sorted(rows) == sorted(house_map)
    for label, region in house_map.items():
        printed = rows[label]
        assert printed, label
        for row in printed:
            assert float(row["length"]) > 0, row.group(0)
            assert not re.fullmatch(r"0\.0*", row["length"]), row.group(0)
            where = row["where"]
            if where.startswith("from"):
                a, b = re.findall(r"\([^)]*\)", where)
                assert a != b, row.group(0)  # ends that read the same are printed as a loop instead
        total = sum(float(row["length"]) for row in printed)
        assert total == pytest.approx(region.geometry.boundary.length, abs=0.01), label
    # every ring that is one piece is a loop (the house has none); the house's L:1-2 has two parts and no
    # holes (its wedge at (90, 0) used to fold into four sliver holes: tests/test_regions_slivers.py)
    loops = sum(p.line.is_ring for r in house_map.values() for p in r.pieces)
    assert out.count("loop around") == loops
    l12 = out.split("L:1-2: ", 1)[1].split("\nL:2-3: ", 1)[0]
    assert l12.startswith("area 5840.2 deg^2, 2 parts, 12 boundary piece(s)")
    assert "  part 1: area 4865.9 deg^2\n    outer boundary\n" in l12
    assert "hole" not in l12 and "  part 2: area 974.3 deg^2" in l12
    assert "0.00037 deg  from (89.00000, 1.73337) to (88.99974, 1.73311)" in l12  # a short piece, readable


def test_pieces_shorter_than_1e_6_deg_are_counted_not_printed():
    box = shapely.box(0, 0, 10, 10)
    tiny = 4e-7
    pieces = [BoundaryPiece(LineString([(0, 0), (10, 0)]), "joint limit", None, "joint limit"),
              BoundaryPiece(LineString([(10, 0), (10, tiny)]), "uncertain", None, "why"),
              BoundaryPiece(LineString([(10, tiny), (10, 10), (0, 10), (0, 0)]), "transition", "R:0-1")]
    region = Region("L:0-1", "L", (0, 1), box, pieces)
    text = _regions_table({"L:0-1": region})
    assert tiny < SHORTEST_PRINTED_PIECE_DEG
    assert text.splitlines() == [
        "L:0-1: area 100.0 deg^2, 3 boundary piece(s), 40.000 deg",
        "    joint limit        10.000 deg  from (0.00, 0.00) to (10.00, 0.00)",
        "    R:0-1              30.000 deg  from (10.00, 0.00) to (0.00, 0.00)",
        "    (1 piece(s) shorter than 1e-06 deg not shown, 4e-07 deg in all)",
    ]
    assert len(region.pieces) == 3  # the data keeps the piece


def test_a_hole_that_is_one_piece_is_a_loop_around_its_centre():
    ring = [(4, 4), (6, 4), (6, 6), (4, 6), (4, 4)]
    square = shapely.Polygon([(0, 0), (10, 0), (10, 10), (0, 10)], [ring])
    island = shapely.box(20, 0, 21, 1)
    pieces = [BoundaryPiece(LineString([(0, 0), (10, 0), (10, 10), (0, 10), (0, 0)]), "joint limit", None),
              BoundaryPiece(LineString(ring[::-1]), "transition", "L:2-3"),
              BoundaryPiece(LineString([(20, 0), (21, 0), (21, 1), (20, 1), (20, 0)]), "uncertain", None)]
    text = _regions_table({"R:1-2": Region("R:1-2", "R", (1, 2), shapely.MultiPolygon([square, island]), pieces)})
    assert text.splitlines() == [
        "R:1-2: area 97.0 deg^2, 2 parts, 3 boundary piece(s), 52.000 deg",
        "  part 1: area 96.0 deg^2, 1 hole(s)",
        "    outer boundary",
        "      joint limit        40.000 deg  loop around (5.00, 5.00)",
        "    hole 1",
        "      L:2-3               8.000 deg  loop around (5.00, 5.00)",
        "  part 2: area 1.0 deg^2",
        "    outer boundary",
        "      uncertain           4.000 deg  loop around (20.50, 0.50)",
    ]
