"""The fast paths of palmopt.regions against the rules they stand in for.

- ``_Rules`` (several states' existence rules in one batch, three hull corners per row on large
  parts) gives bit for bit the booleans of ``FlushRule.exists``;
- ``_batched_outcomes`` (crossing outcomes in numpy batches) gives the scalar
  ``_crossing_outcome``'s answer wherever it gives one, and leaves few to it;
- the region maps made with them have the same pieces as maps whose every outcome comes from the
  scalar rule, including a boundary piece 2e-4 degrees long on the house;
- on the kite the sampled labelling (every 2 degrees, the old default) finds every piece that labelling each
  chord (the default) finds.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
import shapely
from shapely.geometry.polygon import orient

from palmopt.device import Device
from palmopt.flush import FlushRule
from palmopt.part_io import load_part
from palmopt.parts import default_part

R = importlib.import_module("palmopt.regions")  # the module (palmopt.regions is also the function)
DEVICE = Device()


def _points(rng: np.random.Generator) -> np.ndarray:
    """Configurations that stress the rules: uniform, on the 1-degree grid and its bisections, at the hinge."""
    return np.concatenate([rng.uniform(0, 90, (4000, 2)), np.round(rng.uniform(0, 90, (4000, 2)), 0),
                           np.round(rng.uniform(0, 90, (2000, 2)), 1) + 2.0 ** -26, rng.uniform(0, 1e-6, (100, 2))])


@pytest.mark.parametrize("name", ["house", "20-gon"])
def test_the_batched_existence_rules_are_flush_rule_bit_for_bit(name):
    part = default_part() if name == "house" else load_part(f"examples/parts/{name}.json")
    states = [(palm, edge) for palm in "LR" for edge in part.hull_edges()]
    rules = R._Rules(part, DEVICE, states)
    assert rules.few == (len(part.hull) > R._FEW_COLUMNS_MIN_HULL)  # the 20-gon takes the three-corner path
    rng = np.random.default_rng(4)
    pts = _points(rng)
    which = rng.integers(0, len(states), len(pts))
    got = rules(pts, which)
    for k, (palm, edge) in enumerate(states):
        mine = which == k
        want = FlushRule(part, palm, edge).exists(DEVICE, pts[mine, 0], pts[mine, 1])
        assert np.array_equal(got[mine], want), (palm, edge)
    assert 0.02 < got.mean() < 0.98  # both answers occur


def _boundary_probes(part, palm, edge):
    rules = R._Rules(part, DEVICE, [(palm, edge)])
    geometry = R._region_geometries(part, DEVICE, [(palm, edge)], 1.0, rules)[0]
    polys = [geometry] if geometry.geom_type == "Polygon" else list(geometry.geoms)
    chords = [np.asarray(ring.coords) for poly in polys for ring in [orient(poly, 1.0).exterior, *orient(poly, 1.0).interiors]]
    p = np.concatenate([c[:-1] for c in chords])
    q = np.concatenate([c[1:] for c in chords])
    return R._probes(rules, np.zeros(len(p), dtype=int), p, q)


@pytest.mark.parametrize("name, palm, edge", [("house", "L", (1, 2)), ("house", "R", (0, 1)), ("hexagon", "L", (0, 1))])
def test_batched_crossing_outcomes_are_the_scalar_ones(name, palm, edge):
    part = default_part() if name == "house" else load_part(f"examples/parts/{name}.json")
    probes, normals = _boundary_probes(part, palm, edge)
    probes, normals = probes[::2], normals[::2]
    directions = R._edge_directions(part)
    entry = 2 * part.hull_edges().index(edge) + "LR".index(palm)
    fast = R._batched_outcomes(part, DEVICE, np.full(len(probes), entry), probes, normals, directions)
    kinds = set()
    for probe, normal, answer in zip(probes, normals, fast):
        if answer is not None:
            assert answer == R._crossing_outcome(part, DEVICE, palm, edge, probe, normal, directions), probe
            kinds.add(answer[0])
    assert sum(a is None for a in fast) <= 0.02 * len(fast)
    assert {"transition", "joint limit"} <= kinds


def _pieces(region_map):
    return {label: [(p.kind, p.next_label, p.reason, shapely.to_wkb(p.line)) for p in r.pieces] for label, r in region_map.items()}


def test_house_map_is_the_map_of_the_scalar_crossing_rule(monkeypatch):
    """Every outcome from _crossing_outcome (the batch answering nothing) gives the same map, bit
    for bit, as the batched path, short pieces included (L:1-2's 4e-4-degree uncertain stretch
    near (89, 1.7), where its wedge towards (90, 0) is thinner than the probe)."""
    part = default_part()
    fast = R.regions(part, DEVICE)
    monkeypatch.setattr(R, "_batched_outcomes", lambda part, device, entries, probes, normals, directions: [None] * len(probes))
    scalar = R.regions(part, DEVICE)
    assert _pieces(fast) == _pieces(scalar)
    assert all(fast[k].geometry.equals_exact(scalar[k].geometry, 0.0) for k in fast)
    short = [p for p in fast["L:1-2"].pieces if p.line.length < 1e-3]
    assert [(p.kind, p.next_label) for p in short] == [("uncertain", None)]
    assert short[0].line.length == pytest.approx(3.7e-4, rel=0.05)
    x, y = short[0].line.coords[0]
    assert x == pytest.approx(89.0, abs=0.01) and y == pytest.approx(1.733, abs=0.01)


def test_kite_sampled_labelling_finds_every_piece_of_the_chordwise_labelling(monkeypatch):
    part = load_part("examples/parts/kite.json")
    assert R.LABEL_SPACING_DEG == 0.0  # the default: every chord its own sample
    with_tips = sum(len(r.pieces) for r in R.regions(part, DEVICE).values())
    monkeypatch.setattr(R, "TIP_PROBE_DEG", 0.0)  # the maps of 2ddfe75: the traced tips bring short pieces
    chordwise = R.regions(part, DEVICE)
    monkeypatch.setattr(R, "LABEL_SPACING_DEG", 2.0)  # the sampled scheme of 52f19e4 (misses pieces on most parts)
    sampled = R.regions(part, DEVICE)
    assert _pieces(sampled) == _pieces(chordwise)
    assert sum(len(r.pieces) for r in sampled.values()) == 64
    monkeypatch.setattr(R, "TIP_PROBE_DEG", 0.02)
    assert sum(len(r.pieces) for r in R.regions(part, DEVICE).values()) < with_tips  # it misses the tips' short pieces
    kinds = {p.kind for r in sampled.values() for p in r.pieces}
    assert kinds == {"transition", "formation change", "joint limit", "left the palms", "uncertain"} - {"uncertain"}


def test_a_descent_check_that_no_corner_can_fail_is_skipped_only_where_the_bound_holds():
    """The descent's palm-end check is skipped where every corner of the wedged part lies within
    d / sin(opening) + d of the hinge; on a short device (palm 3 cm, the house 6.3 cm across) the check runs and
    the batch still agrees with the scalar rule, 'left the palms' included."""
    part = default_part()
    short = Device(palm_length=0.03)
    rules = R._Rules(part, short, [("L", (2, 3))])
    geometry = R._region_geometries(part, short, [("L", (2, 3))], 1.0, rules)[0]
    poly = max(getattr(geometry, "geoms", [geometry]), key=lambda g: g.area)
    coords = np.asarray(orient(poly, 1.0).exterior.coords)
    probes, normals = R._probes(rules, np.zeros(len(coords) - 1, dtype=int), coords[:-1], coords[1:])
    directions = R._edge_directions(part)
    entry = 2 * part.hull_edges().index((2, 3))
    fast = R._batched_outcomes(part, short, np.full(len(probes), entry), probes, normals, directions)
    answers = [R._crossing_outcome(part, short, "L", (2, 3), p, n, directions) for p, n in zip(probes, normals)]
    assert all(f is None or f == a for f, a in zip(fast, answers))
    assert any(a[0] == "left the palms" for a in answers)
    assert part.diameter * (1 + 1 / math.sin(math.radians(90))) < 0.3  # the default device: always skipped at 90 deg
