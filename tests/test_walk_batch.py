"""palmopt.walk.walks on many motions at once (the array path, _step_many) against one walk() per
motion (the scalar path) and the shapely reference: the same crossings bit for bit, on the house
and the kite, including degenerate motions."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

import palmopt.walk as walk_module
from palmopt.device import Device
from palmopt.part_io import load_part
from palmopt.planner import candidate_waypoints
from palmopt.regions import regions
from palmopt.walk import Walk, _boundary, _orientation, _orientations, _point_segment_distance, _segment_distances, _walk_reference, walk, walks

ROOT = Path(__file__).resolve().parent.parent
CORNERS = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))


@functools.lru_cache(maxsize=None)
def _map(name: str):
    return regions(load_part(ROOT / "examples" / "parts" / f"{name}.json"), Device())


def _bits(w: Walk) -> tuple:
    """Everything a walk says, with floats compared bit for bit (and pieces by identity)."""
    return (w.start_label, w.final_label, w.outcome, w.reason,
            [(c.from_label, c.to_label, c.at, c.fraction, id(c.piece), c.piece_clearance_deg) for c in w.crossings])


def _degenerate(region_map, label: str) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Motions of ``label``: zero length, from and along a boundary chord, through a boundary vertex,
    along the vertex's grid lines, from outside the region."""
    region = region_map[label]
    ring = np.asarray(max(region.pieces, key=lambda p: len(p.line.coords)).line.coords)
    inside = next((float(x), float(y)) for x in range(5, 90, 5) for y in range(5, 90, 5)
                  if region.contains(float(x), float(y), margin_deg=2.0))
    out = [(inside, inside)]
    for k in range(1, len(ring) - 1, max(1, len(ring) // 6)):
        v, w = tuple(map(float, ring[k])), tuple(map(float, ring[k + 1]))
        out += [(v, v), (v, inside), (inside, v), (v, w), (w, v),  # zero length on it; from, to, along a chord
                ((1.5 * v[0] - 0.5 * w[0], 1.5 * v[1] - 0.5 * w[1]), (1.5 * w[0] - 0.5 * v[0], 1.5 * w[1] - 0.5 * v[1])),
                ((v[0] - 3.0, v[1] - 2.0), (v[0] + 3.0, v[1] + 2.0)),  # through a vertex
                ((v[0], v[1] - 5.0), (v[0], v[1] + 5.0)), ((v[0] - 5.0, v[1]), (v[0] + 5.0, v[1]))]  # along its grid lines
    return out + [((89.0, 1.0), inside), ((1e-200, 40.0), (2e-200, 40.0))]


@pytest.mark.filterwarnings("ignore:invalid value encountered in divide")  # the reference's 0/0 on a 1e-200 motion
@pytest.mark.parametrize("name", ["house", "kite"])
def test_degenerate_motions_in_a_batch_are_the_single_walks(name):
    region_map = _map(name)
    for label in list(region_map)[:3]:
        motions = _degenerate(region_map, label)
        assert len(motions) >= walk_module._VECTOR_MIN  # the array path is taken
        together = walks(region_map, label, motions)
        for (a, b), w in zip(motions, together):
            assert _bits(w) == _bits(walk(region_map, label, a, b)), (label, a, b)
        # and the reference (shapely) agrees with them: outcome, states and pieces
        for (a, b), w in list(zip(motions, together))[::3]:
            ref = _walk_reference(region_map, label, a, b)
            assert (w.outcome, w.final_label, [id(c.piece) for c in w.crossings]) == (
                ref.outcome, ref.final_label, [id(c.piece) for c in ref.crossings]), (label, a, b)
        assert {w.outcome for w in together} >= {"resting"} and any(w.crossings for w in together)


@pytest.mark.parametrize("name", ["house", "kite"])
def test_the_planners_batches_are_the_single_walks(name):
    # from a grid waypoint to every other, with the four calibration shifts, every state there
    region_map = _map(name)
    grid = candidate_waypoints(Device(), 1.0, 10.0)
    rng = np.random.default_rng(5)
    checked = crossings = 0
    for a in [grid[i] for i in rng.choice(len(grid), 3, replace=False)]:
        for label in [k for k, r in region_map.items() if r.contains(*a) or r.depth(*a) >= -1e-9]:
            motions = []
            for b in grid:
                if b != a:
                    motions += [(a, b)] + [((a[0] + dl, a[1] + dr), (b[0] + dl, b[1] + dr)) for dl, dr in CORNERS]
            together = walks(region_map, label, motions)
            for (s, e), w in list(zip(motions, together))[::2]:
                assert _bits(w) == _bits(walk(region_map, label, s, e)), (label, s, e)
                checked += 1
                crossings += len(w.crossings)
    assert checked > 300 and crossings > 100


def test_a_batch_mixing_shifted_copies_and_several_regions():
    # random motions and the shifted copies in one call: runs fan out into several regions per step
    region_map = _map("house")
    rng = np.random.default_rng(23)
    motions = []
    for _ in range(40):
        a, b = tuple(map(float, rng.uniform(5, 85, 2))), tuple(map(float, rng.integers(5, 86, 2)))
        motions += [(a, b)] + [((a[0] + dl, a[1] + dr), (b[0] + dl, b[1] + dr)) for dl, dr in CORNERS]
    together = walks(region_map, "L:1-2", motions)
    for (a, b), w in zip(motions, together):
        assert _bits(w) == _bits(walk(region_map, "L:1-2", a, b))
    assert len({c.from_label for w in together for c in w.crossings}) >= 2


def test_array_arithmetic_is_the_scalar_arithmetic_bit_for_bit():
    rng = np.random.default_rng(7)
    n = 4000
    pts = rng.uniform(0, 90, (6, n))
    pts[:, : n // 2] = np.round(pts[:, : n // 2])  # grid points: many exactly collinear triples
    pts[4, :200], pts[5, :200] = pts[0, :200] + 0.5 * (pts[2, :200] - pts[0, :200]), pts[1, :200] + 0.5 * (pts[3, :200] - pts[1, :200])
    pts[2, 200:300], pts[3, 200:300] = pts[0, 200:300], pts[1, 200:300]  # zero-length segments
    sides = _orientations(*pts)
    assert sides.tolist() == [_orientation(*map(float, c)) for c in pts.T]
    assert {-1, 0, 1} <= set(sides.tolist())
    px, py, ax, ay, bx, by = pts[4], pts[5], pts[0], pts[1], pts[2], pts[3]
    assert _segment_distances(px, py, ax, ay, bx, by).tolist() == [
        _point_segment_distance(*map(float, c)) for c in zip(px, py, ax, ay, bx, by)]


@pytest.mark.parametrize("name", ["house", "kite"])
def test_pieces_and_clearances_are_piece_and_clearance(name):
    # points on chords: their middles, their ends (vertices, shared by two chords), and near the ends
    region_map = _map(name)
    for region in list(region_map.values())[:4]:
        b = _boundary(region)
        j = b.rows[:: max(1, len(b.rows) // 150)]
        t = np.concatenate([np.full(len(j), 0.5), np.zeros(len(j)), np.ones(len(j)), np.full(len(j), 1e-9)])
        j = np.tile(j, 4)
        at0, at1 = b.xa[j] + t * (b.xa[j + 1] - b.xa[j]), b.ya[j] + t * (b.ya[j + 1] - b.ya[j])
        k, clearance = b.pieces_and_clearances(j, at0, at1)
        assert (k >= 0).all()
        expected = [b.piece_and_clearance(region, int(c), float(x), float(y)) for c, x, y in zip(j, at0, at1)]
        assert list(zip(k.tolist(), clearance.tolist())) == expected


def test_small_groups_take_the_scalar_path_and_large_ones_the_arrays(monkeypatch):
    region_map = _map("house")
    calls: list[int] = []
    many = walk_module._step_many
    monkeypatch.setattr(walk_module, "_step_many", lambda region, label, runs, bnd: calls.append(len(runs)) or many(region, label, runs, bnd))
    a = (30.0, 40.0)
    motions = [(a, (float(x), 45.0)) for x in range(40, 90, 5)]
    walks(region_map, "L:1-2", motions[: walk_module._VECTOR_MIN - 1])
    assert calls == []
    walks(region_map, "L:1-2", motions)
    assert calls and calls[0] == len(motions)
