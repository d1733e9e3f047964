"""palmopt.walk.walks / walks_from on many motions at once (the array path, _step_many, all regions
stacked) against one walk() per motion (the scalar path) and the shapely reference: the same
crossings bit for bit, on the house and the kite, including degenerate motions, motions along
nearly parallel chords (GEOS pair by pair) and batches of several start states; the certified
long-double intersection against the exact one."""

from __future__ import annotations

import functools
import gc
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

import palmopt.walk as walk_module
from palmopt.device import Device
from palmopt.part_io import load_part
from palmopt.planner import candidate_waypoints
from palmopt.regions import regions
from palmopt.walk import (Crossing, Walk, _boundary, _line_intersection, _meet_many, _orientation, _orientations, _point_segment_distance,
                          _segment_distances, _Stack, _walk_reference, walk, walks, walks_from)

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
    # points on chords: their middles, their ends (vertices, shared by two chords), and near the ends;
    # four regions stacked, so chords and pieces are numbered across regions
    region_map = _map(name)
    regions = list(region_map.values())[:4]
    stack = _Stack(regions)
    for r, region in enumerate(regions):
        b = _boundary(region)
        j = b.rows[:: max(1, len(b.rows) // 150)]
        t = np.concatenate([np.full(len(j), 0.5), np.zeros(len(j)), np.ones(len(j)), np.full(len(j), 1e-9)])
        j = np.tile(j, 4)
        at0, at1 = b.xa[j] + t * (b.xa[j + 1] - b.xa[j]), b.ya[j] + t * (b.ya[j + 1] - b.ya[j])
        k, clearance, along = stack.pieces_and_clearances(j + stack.rows_at[r], at0, at1)
        assert (k >= 0).all()
        expected = [b.piece_and_clearance(region, int(c), float(x), float(y)) for c, x, y in zip(j, at0, at1)]
        assert list(zip((k - stack.pieces_at[r]).tolist(), clearance.tolist(), along.tolist())) == expected
        assert all(stack.pieces[kk] is region.pieces[e] for kk, (e, _, _) in zip(k.tolist(), expected))


def test_small_batches_take_the_scalar_path_and_large_ones_the_arrays(monkeypatch):
    region_map = _map("house")
    calls: list[int] = []
    many = walk_module._step_many
    monkeypatch.setattr(walk_module, "_step_many",
                        lambda stack, regions, batch, idx, reg: calls.append(len(idx)) or many(stack, regions, batch, idx, reg))
    a = (30.0, 40.0)
    motions = [(a, (float(x), float(y))) for x in range(40, 90, 5) for y in (45.0, 50.0, 55.0, 60.0)]
    assert len(motions) >= walk_module._VECTOR_MIN
    walks(region_map, "L:1-2", motions[: walk_module._VECTOR_MIN - 1])
    assert calls == []
    walks(region_map, "L:1-2", motions)
    assert calls and calls[0] == len(motions)


def test_meet_many_is_the_exactly_rounded_intersection():
    # random lines, grid motions against random chords, and lines at angles down to 1e-9 rad
    rng = np.random.default_rng(3)
    n = 3000
    p = rng.uniform(0, 90, (8, n))
    p[:4, : n // 3] = np.round(p[:4, : n // 3])
    k = slice(2 * n // 3, n)
    angle, turn = rng.uniform(0, 2 * np.pi, n - 2 * n // 3), 10.0 ** rng.uniform(-9, -1, n - 2 * n // 3)
    p[2, k], p[3, k] = p[0, k] + 5 * np.cos(angle), p[1, k] + 5 * np.sin(angle)
    p[6, k], p[7, k] = p[4, k] + 5 * np.cos(angle + turn), p[5, k] + 5 * np.sin(angle + turn)
    x, y, certified = _meet_many(*p)
    exact = [_line_intersection(*map(float, c)) for c in p.T]
    assert all((float(x[i]), float(y[i])) == exact[i] for i in np.nonzero(certified)[0])
    if walk_module._LONG_OK:  # long doubles wider than doubles: nearly all are certified
        assert certified[: 2 * n // 3].mean() > 0.9
    # chords crossing y = 1 exactly at x = 1 + 2^-53 and 2 - 2^-53 (midpoints between doubles, which
    # round to even) are never certified; at x = 2 (a power of two, between gaps of two sizes) it is
    cases = [(1.0, 1.0 + 2.0 ** -52, 1.0), (2.0 - 2.0 ** -52, 2.0, 2.0), (2.0, 2.0, 2.0)]
    for (lo, hi, rounded), ok in zip(cases, [False, False, True]):
        chord = (0.0, 1.0, 4.0, 1.0, lo, 0.0, hi, 2.0)
        x, y, certified = _meet_many(*(np.array([v]) for v in chord))
        assert _line_intersection(*chord) == (rounded, 1.0)
        assert bool(certified[0]) is (ok and walk_module._LONG_OK)
        assert not certified[0] or (float(x[0]), float(y[0])) == (rounded, 1.0)


@pytest.mark.filterwarnings("ignore:invalid value encountered in divide")
def test_motions_along_nearly_parallel_chords_are_left_to_geos_pair_by_pair():
    # the house's boundary runs along phi_L + phi_R = 90 in chords a hair off that line: a motion along
    # it crosses them at angles below 1e-6 rad, where only GEOS gives the reference's points
    region_map = _map("house")
    motions = [(label, (float(a), 90.0 - a), (float(b), 90.0 - b)) for a in range(10, 50, 10) for b in range(40, 90, 10)
               for label in region_map if region_map[label].contains(float(a), 90.0 - a) or region_map[label].depth(float(a), 90.0 - a) >= -1e-9]
    motions = [m for m in motions if m[1] != m[2]]
    assert len(motions) >= walk_module._VECTOR_MIN
    asked = []
    segments = _Stack.geos_segments
    with pytest.MonkeyPatch.context() as patch:  # count the batches' calls for such pairs
        patch.setattr(_Stack, "geos_segments", lambda self, regions: asked.append(1) or segments(self, regions))
        together = walks_from(region_map, motions)
    assert asked
    for (label, a, b), w in zip(motions, together):
        assert _bits(w) == _bits(walk(region_map, label, a, b)), (label, a, b)
    for (label, a, b), w in list(zip(motions, together))[::4]:
        ref = _walk_reference(region_map, label, a, b)
        assert (w.outcome, w.final_label, [id(c.piece) for c in w.crossings]) == (
            ref.outcome, ref.final_label, [id(c.piece) for c in ref.crossings]), (label, a, b)


def test_a_batch_of_several_start_states_is_the_single_walks():
    region_map = _map("kite")
    grid = candidate_waypoints(Device(), 1.0, 10.0)
    rng = np.random.default_rng(19)
    motions = []
    for i in rng.choice(len(grid), 12, replace=False).tolist():
        a = grid[i]
        for label in [k for k, r in region_map.items() if r.contains(*a) or r.depth(*a) >= -1e-9]:
            motions += [(label, a, grid[int(j)]) for j in rng.choice(len(grid), 8, replace=False)]
    motions += [("X:9-9", (10.0, 10.0), (20.0, 20.0))] * 3 + [(motions[0][0], motions[0][1], motions[0][1])] * 2
    assert len({m[0] for m in motions}) >= 3
    together = walks_from(region_map, motions)
    for (label, a, b), w in zip(motions, together):
        assert _bits(w) == _bits(walk(region_map, label, a, b)), (label, a, b)
    assert sum(len(w.crossings) for w in together) > 20


def test_motions_that_are_not_numbers_in_a_batch_are_the_single_walks():
    region_map = _map("house")
    nan = float("nan")
    motions = [((20.0, 40.0), (nan, 40.0))] * 40 + [((20.0, 40.0), (80.0, 40.0))] * 40
    together = walks(region_map, "L:1-2", motions)
    for (a, b), w in zip(motions, together):
        assert _bits(w) == _bits(walk(region_map, "L:1-2", a, b))
    assert together[-1].final_label == "R:3-4"


def test_batched_crossings_are_ordinary_crossings_and_the_collector_is_restored():
    region_map = _map("house")
    motions = [((20.0, 40.0), (80.0, float(y))) for y in range(30, 60)]
    enabled = gc.isenabled()
    try:
        for state in (True, False):
            (gc.enable if state else gc.disable)()
            together = walks(region_map, "L:1-2", motions)
            assert gc.isenabled() is state
    finally:
        (gc.enable if enabled else gc.disable)()
    crossings = [c for w in together for c in w.crossings]
    assert len(crossings) >= len(motions)
    for c in crossings:
        fields = {f: getattr(c, f) for f in ("from_label", "to_label", "at", "fraction", "piece", "piece_clearance_deg", "piece_along_deg")}
        assert c == Crossing(**fields) and repr(c) == repr(Crossing(**fields)) and hash(c) == hash(Crossing(**fields))
        with pytest.raises(AttributeError):
            c.fraction = 0.0  # type: ignore[misc]


def test_the_stacked_regions_are_built_once_per_map_and_not_kept_alive():
    import pickle
    import weakref

    region_map = pickle.loads(pickle.dumps(_map("house")))  # fresh regions
    motions = [((20.0, 40.0), (80.0, float(y))) for y in range(30, 70)]
    first = walks(region_map, "L:1-2", motions)
    stack = walk_module._stack(list(region_map.values()))
    assert walk_module._stack(list(region_map.values())) is stack
    assert [_bits(w) for w in walks(region_map, "L:1-2", motions)] == [_bits(w) for w in first]
    alive = weakref.ref(region_map["L:1-2"])
    del region_map, first
    gc.collect()
    assert alive() is None  # the cache holds its regions weakly
    walk_module._stack(list(_map("house").values()))
    assert all(stack is not kept for _, kept in walk_module._STACKS)  # and forgets a dead map's stack


def _needs_one_by_one(b, chords):
    """_Boundary._neighbourhoods' neighbour lists, distances to the nearest unshared chord and the
    clearances needed at chord ends, computed pair by pair as it first was (a check of the arrays)."""
    x, y = b.x, b.y
    lines = shapely.linestrings(np.stack([b.xy[chords], b.xy[np.add(chords, 1)]], 1))
    near = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=walk_module._NEIGHBOUR_DEG)
    neighbours = {j: [] for j in chords}
    clear = dict.fromkeys(chords, walk_module._NEIGHBOUR_DEG)
    need = {j: [2.0 * walk_module.STEP_PAST_DEG, 2.0 * walk_module.STEP_PAST_DEG] for j in chords}
    for i, n in zip(near[0].tolist(), near[1].tolist()):
        j, c = chords[i], chords[n]
        neighbours[j].append(c)
        if c == j:
            continue
        shared = False
        for end, (ex, ey, ox, oy) in enumerate(((x[j], y[j], x[j + 1], y[j + 1]), (x[j + 1], y[j + 1], x[j], y[j]))):
            for cx, cy, fx, fy in ((x[c], y[c], x[c + 1], y[c + 1]), (x[c + 1], y[c + 1], x[c], y[c])):
                if (cx, cy) != (ex, ey):
                    continue
                shared = True
                uj, uc = (ox - ex, oy - ey), (fx - cx, fy - cy)
                nj, nc = math.hypot(*uj), math.hypot(*uc)
                if nj == 0.0 or nc == 0.0:
                    need[j][end] = math.inf
                    continue
                cos = (uj[0] * uc[0] + uj[1] * uc[1]) / (nj * nc)
                sin = abs(uj[0] * uc[1] - uj[1] * uc[0]) / (nj * nc)
                factor = 1.0 if cos <= 0.0 else sin
                need[j][end] = max(need[j][end], walk_module._CLEAR_DEG / factor if factor > 0.0 else math.inf)
        if not shared:
            clear[j] = min(clear[j], float(shapely.distance(lines[i], lines[n])))
    return neighbours, clear, need


@pytest.mark.parametrize("name", ["house", "kite"])
def test_chord_neighbourhoods_are_the_pair_by_pair_ones(name):
    region_map = _map(name)
    for region in list(region_map.values())[:4]:
        b = _boundary(region)
        chords = b.rows.tolist()
        neighbours, clear, need = _needs_one_by_one(b, chords)
        assert {j: b.near_index[b.near_first[j]:b.near_first[j + 1]].tolist() for j in chords} == neighbours
        # a chord decides by its side where it is clear of the others; then from these distances
        ok = {j for j in chords if clear[j] > walk_module._CLEAR_DEG and 0.5 * b.length[j] > max(need[j]) + walk_module._CLEAR_DEG}
        deciding = [j for j in chords if b.side_from[j] < math.inf]
        assert set(deciding) <= ok and len(deciding) > 0.5 * len(chords)
        step = walk_module.STEP_PAST_DEG
        assert all((b.side_from[j], b.side_to[j]) == (need[j][0] + step, need[j][1] + step) for j in deciding)
        assert any(max(v) > 2.0 * step for v in need.values())  # some ends meet other chords at sharp angles
