"""Where a state goes along a straight palm motion, read off the region map.

A state persists while the configuration stays inside its region; where the motion leaves the
region it crosses a boundary piece, whose label says what follows. :func:`walk` chains these
crossings along one straight segment of the (phi_L, phi_R) plane. It is the fast, geometric
counterpart of :func:`palmopt.continuation.follow` (which tracks U itself); the tests check that
the two agree.

How: each region's boundary chords are kept once as arrays (:class:`_Boundary`); a motion is
tested against all of them with a few vectorised operations (which side of the motion's line
each chord end lies on), and the few chords it may meet are intersected exactly as GEOS does
it (the same orientation tests, the same endpoint rules, the intersection point rounded from
exact arithmetic), so the answers are those of the shapely implementation kept as
:func:`_walk_reference`, at a fraction of the cost (``benchmarks/walk_speed.py`` checks both).

>>> from palmopt.parts import default_part
>>> from palmopt.device import Device
>>> from palmopt.regions import regions
>>> m = regions(default_part(), Device())
>>> w = walk(m, "L:1-2", (20.0, 40.0), (80.0, 40.0))
>>> w.outcome, [(c.to_label, round(c.at[0], 3)) for c in w.crossings]   # tips over onto the roof
('resting', [('R:3-4', 67.162)])
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Literal, Sequence

import numpy as np
import shapely

from .regions import BoundaryPiece, Region

WalkOutcome = Literal["resting", "left the palms", "uncertain", "joint limit"]
#: How far past a crossing the walk continues in the next region, degrees.
STEP_PAST_DEG = 1e-7
MAX_CROSSINGS = 64
#: Chords closer than this (degrees) to a crossed chord are looked at when naming the piece crossed.
_NEIGHBOUR_DEG = 1e-6


@dataclass(frozen=True)
class Crossing:
    """One boundary crossing along a walk.

    ``at`` is the configuration (degrees) where the motion leaves the region of ``from_label``;
    ``piece`` is the boundary piece crossed; ``piece_clearance_deg`` the distance from ``at`` to
    the nearest end of that piece (how far a shifted motion may slide along the boundary and still
    cross the same piece); ``fraction`` the position along the segment.
    """

    from_label: str
    to_label: str | None
    at: tuple[float, float]
    fraction: float
    piece: BoundaryPiece
    piece_clearance_deg: float


@dataclass
class Walk:
    """The result of :func:`walk`: crossings in order and the state at the end."""

    start_label: str
    crossings: list[Crossing] = field(default_factory=list)
    final_label: str | None = None
    outcome: WalkOutcome = "resting"
    reason: str = ""


# --- exact segment geometry, as GEOS computes it ------------------------------------------------
# The reference implementation takes crossings from GEOS (shapely.intersection, distance,
# line_locate_point); these functions give the same numbers without building geometries.


def _sign(x: float) -> int:
    return (x > 0.0) - (x < 0.0)


def _orientation(p1x: float, p1y: float, p2x: float, p2y: float, qx: float, qy: float) -> int:
    """Side of q relative to the directed line p1 -> p2: 1 left, -1 right, 0 on it.

    GEOS's ``CGAlgorithmsDD::orientationIndex``: its floating-point filter decides whenever the
    determinant is safely away from zero; otherwise the determinant is evaluated exactly.

    >>> _orientation(0.0, 0.0, 1.0, 0.0, 0.5, 1e-300), _orientation(0.0, 0.0, 3.0, 3.0, 0.1, 0.1)
    (1, 0)
    """
    detleft = (p1x - qx) * (p2y - qy)
    detright = (p1y - qy) * (p2x - qx)
    det = detleft - detright
    if detleft > 0.0:
        if detright <= 0.0:
            return _sign(det)
        detsum = detleft + detright
    elif detleft < 0.0:
        if detright >= 0.0:
            return _sign(det)
        detsum = -detleft - detright
    else:
        return _sign(det)
    errbound = 1e-15 * detsum
    if det >= errbound or -det >= errbound:
        return _sign(det)
    F = Fraction
    exact = (F(p2x) - F(p1x)) * (F(qy) - F(p2y)) - (F(p2y) - F(p1y)) * (F(qx) - F(p2x))
    return (exact > 0) - (exact < 0)


def _line_intersection(p1x: float, p1y: float, p2x: float, p2y: float,
                       q1x: float, q1y: float, q2x: float, q2y: float) -> tuple[float, float] | None:
    """The intersection of the lines p1 p2 and q1 q2, exact and then rounded to doubles; None if parallel.

    GEOS computes it in double-double arithmetic (``CGAlgorithmsDD::intersection``), whose value
    rounds to these same doubles; here the homogeneous-coordinate formula is evaluated in integers
    (every double is an integer times a power of two) and divided once, correctly rounded.

    >>> _line_intersection(0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0)
    (0.5, 0.5)
    """
    ratios = [v.as_integer_ratio() for v in (p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y)]
    shift = max(den.bit_length() for _, den in ratios) - 1
    a, b, c, d, e, f, g, h = [num << (shift - den.bit_length() + 1) for num, den in ratios]
    px, py, pw = b - d, c - a, a * d - c * b
    qx, qy, qw = f - h, g - e, e * h - g * f
    w = px * qy - qx * py
    if w == 0:
        return None
    scale = w << shift
    return (py * qw - qy * pw) / scale, (qx * pw - px * qw) / scale


def _point_distance(px: float, py: float, qx: float, qy: float) -> float:
    dx, dy = px - qx, py - qy
    return math.sqrt(dx * dx + dy * dy)


def _point_segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from p to the segment a b, with GEOS's formula (``Distance::pointToSegment``).

    >>> _point_segment_distance(1.0, 1.0, 0.0, 0.0, 2.0, 0.0)
    1.0
    """
    if ax == bx and ay == by:
        return _point_distance(px, py, ax, ay)
    len2 = (bx - ax) * (bx - ax) + (by - ay) * (by - ay)
    r = ((px - ax) * (bx - ax) + (py - ay) * (by - ay)) / len2
    if r <= 0.0:
        return _point_distance(px, py, ax, ay)
    if r >= 1.0:
        return _point_distance(px, py, bx, by)
    s = ((ay - py) * (bx - ax) - (ax - px) * (by - ay)) / len2
    return abs(s) * math.sqrt(len2)


def _in_envelope(p1x: float, p1y: float, p2x: float, p2y: float, qx: float, qy: float) -> bool:
    return min(p1x, p2x) <= qx <= max(p1x, p2x) and min(p1y, p2y) <= qy <= max(p1y, p2y)


def _nearest_endpoint(p1x: float, p1y: float, p2x: float, p2y: float,
                      q1x: float, q1y: float, q2x: float, q2y: float) -> tuple[float, float]:
    """GEOS's fallback for an ill-conditioned intersection: the endpoint nearest the other segment."""
    best, nearest = _point_segment_distance(p1x, p1y, q1x, q1y, q2x, q2y), (p1x, p1y)
    for dist, pt in ((_point_segment_distance(p2x, p2y, q1x, q1y, q2x, q2y), (p2x, p2y)),
                     (_point_segment_distance(q1x, q1y, p1x, p1y, p2x, p2y), (q1x, q1y)),
                     (_point_segment_distance(q2x, q2y, p1x, p1y, p2x, p2y), (q2x, q2y))):
        if dist < best:
            best, nearest = dist, pt
    return nearest


def _segment_points(p1x: float, p1y: float, p2x: float, p2y: float,
                    q1x: float, q1y: float, q2x: float, q2y: float) -> list[tuple[float, float]]:
    """The coordinates of the intersection of segments p and q (none, a point, or an overlap's two ends).

    The points ``shapely.intersection`` gives (GEOS's ``LineIntersector``): an endpoint lying on
    the other segment is returned exactly, a proper crossing as the rounded exact intersection.

    >>> _segment_points(0.0, 0.0, 2.0, 2.0, 0.0, 2.0, 2.0, 0.0)
    [(1.0, 1.0)]
    >>> _segment_points(0.0, 0.0, 2.0, 0.0, 1.0, 0.0, 3.0, 0.0)   # collinear: the overlap's ends
    [(1.0, 0.0), (2.0, 0.0)]
    """
    if (min(p1x, p2x) > max(q1x, q2x) or max(p1x, p2x) < min(q1x, q2x)
            or min(p1y, p2y) > max(q1y, q2y) or max(p1y, p2y) < min(q1y, q2y)):
        return []
    pq1 = _orientation(p1x, p1y, p2x, p2y, q1x, q1y)
    pq2 = _orientation(p1x, p1y, p2x, p2y, q2x, q2y)
    if (pq1 > 0 and pq2 > 0) or (pq1 < 0 and pq2 < 0):
        return []
    qp1 = _orientation(q1x, q1y, q2x, q2y, p1x, p1y)
    qp2 = _orientation(q1x, q1y, q2x, q2y, p2x, p2y)
    if (qp1 > 0 and qp2 > 0) or (qp1 < 0 and qp2 < 0):
        return []
    if pq1 == 0 and pq2 == 0 and qp1 == 0 and qp2 == 0:
        q1_in_p = _in_envelope(p1x, p1y, p2x, p2y, q1x, q1y)
        q2_in_p = _in_envelope(p1x, p1y, p2x, p2y, q2x, q2y)
        p1_in_q = _in_envelope(q1x, q1y, q2x, q2y, p1x, p1y)
        p2_in_q = _in_envelope(q1x, q1y, q2x, q2y, p2x, p2y)
        for first, second, ends in ((q1_in_p, q2_in_p, ((q1x, q1y), (q2x, q2y))), (p1_in_q, p2_in_q, ((p1x, p1y), (p2x, p2y))),
                                    (q1_in_p, p1_in_q, ((q1x, q1y), (p1x, p1y))), (q1_in_p, p2_in_q, ((q1x, q1y), (p2x, p2y))),
                                    (q2_in_p, p1_in_q, ((q2x, q2y), (p1x, p1y))), (q2_in_p, p2_in_q, ((q2x, q2y), (p2x, p2y)))):
            if first and second:
                return [ends[0]] if ends[0] == ends[1] else sorted(ends)
        return []
    if pq1 == 0 or pq2 == 0 or qp1 == 0 or qp2 == 0:
        if (p1x == q1x and p1y == q1y) or (p1x == q2x and p1y == q2y):
            return [(p1x, p1y)]
        if (p2x == q1x and p2y == q1y) or (p2x == q2x and p2y == q2y):
            return [(p2x, p2y)]
        if pq1 == 0:
            return [(q1x, q1y)]
        if pq2 == 0:
            return [(q2x, q2y)]
        return [(p1x, p1y)] if qp1 == 0 else [(p2x, p2y)]
    point = _line_intersection(p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y)
    if point is None or not (_in_envelope(p1x, p1y, p2x, p2y, *point) and _in_envelope(q1x, q1y, q2x, q2y, *point)):
        point = _nearest_endpoint(p1x, p1y, p2x, p2y, q1x, q1y, q2x, q2y)
    return [point]


def _locate(coords: Sequence[Sequence[float]], px: float, py: float) -> float:
    """Distance along a polyline to the point on it nearest p (``shapely.line_locate_point``)."""
    best, measure, start = math.inf, -1.0, 0.0
    for (ax, ay), (bx, by) in zip(coords[:-1], coords[1:]):
        dist = _point_segment_distance(px, py, ax, ay, bx, by)
        length = _point_distance(ax, ay, bx, by)
        if dist < best:
            best, measure = dist, _measure(start, length, _projection_factor(px, py, ax, ay, bx, by))
        start += length
    return measure


def _projection_factor(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Where p projects on the line a b, 0 at a and 1 at b (GEOS's ``LineSegment::projectionFactor``)."""
    if px == ax and py == ay:
        return 0.0
    if px == bx and py == by:
        return 1.0
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    return ((px - ax) * dx + (py - ay) * dy) / len2 if len2 > 0.0 else math.nan


def _measure(start: float, length: float, r: float) -> float:
    """Length along a polyline to the point nearest p on a chord starting at ``start`` (GEOS's
    ``LengthIndexOfPoint::segmentNearestMeasure``; r the projection factor)."""
    if r <= 0.0:
        return start
    return start + r * length if r <= 1.0 else start + length


# --- a region's boundary as arrays ---------------------------------------------------------------


class _Boundary:
    """A region's boundary pieces as arrays of chords, for :func:`walk` (built once per region).

    Vertices of all pieces are stacked in ``xy`` (piece by piece, in each piece's own order, a
    row of NaN after each piece), so chord ``j`` runs from row ``j`` to row ``j + 1`` and the NaN
    rows make the chords between pieces vanish from every comparison. Per chord: its piece, its
    position in the piece, the piece's length up to it (for the clearance) and the chords within
    ``_NEIGHBOUR_DEG`` of it (the only ones that can be nearest to a point on it).
    """

    def __init__(self, region: Region) -> None:
        rows, piece, pos, start, length = [], [], [], [], []
        for k, p in enumerate(region.pieces):
            coords = [tuple(c) for c in np.asarray(p.line.coords, dtype=float)[:, :2].tolist()]
            run = 0.0
            for i, ((ax, ay), (bx, by)) in enumerate(zip(coords[:-1], coords[1:])):
                seg = _point_distance(ax, ay, bx, by)
                piece.append(k), pos.append(i), start.append(run), length.append(seg)
                run += seg
            rows += coords + [(math.nan, math.nan)]
            for _ in range(2):  # the chords to and from the NaN row
                piece.append(-1), pos.append(-1), start.append(0.0), length.append(0.0)
        self.xy = np.array(rows, dtype=float).reshape(-1, 2)
        self.x, self.y = self.xy[:, 0].tolist(), self.xy[:, 1].tolist()
        self.piece, self.pos, self.start, self.length = piece, pos, start, length
        finite = self.xy[np.isfinite(self.xy[:, 0])]
        self.scale = float(np.abs(finite).max()) if len(finite) else 1.0
        self.piece_lengths = [float(v) for v in shapely.length(np.array([p.line for p in region.pieces] + [None], dtype=object)[:-1])]
        self.piece_rings = [bool(v) for v in shapely.is_ring(np.array([p.line for p in region.pieces] + [None], dtype=object)[:-1])]
        chords = [j for j in range(len(piece)) if piece[j] >= 0]
        self.neighbours: dict[int, list[int]] = {j: [] for j in chords}
        if chords:
            lines = shapely.linestrings(np.stack([self.xy[chords], self.xy[np.add(chords, 1)]], 1))
            near = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=_NEIGHBOUR_DEG)
            for i, k in zip(near[0].tolist(), near[1].tolist()):
                self.neighbours[chords[i]].append(chords[k])
        self.exact = self._same_chords(region, chords)

    def _same_chords(self, region: Region, chords: list[int]) -> bool:
        """Whether the pieces' chords are exactly the region geometry's boundary chords (they are
        built from the same rings; if not, :func:`walk` falls back on the reference for this region)."""
        lines, _ = region.segments
        theirs = shapely.get_coordinates(lines).reshape(-1, 4) if len(lines) else np.empty((0, 4))
        mine = np.concatenate([self.xy[chords], self.xy[np.add(chords, 1)]], 1) if chords else np.empty((0, 4))

        def canonical(ends: np.ndarray) -> np.ndarray:
            swap = (ends[:, 0] > ends[:, 2]) | ((ends[:, 0] == ends[:, 2]) & (ends[:, 1] > ends[:, 3]))
            ends = np.where(swap[:, None], ends[:, [2, 3, 0, 1]], ends)
            return ends[np.lexsort(ends.T[::-1])]

        return len(theirs) == len(mine) and bool(np.array_equal(canonical(theirs), canonical(mine)))

    def exit(self, region: Region, a0: float, a1: float, d0: float, d1: float, length: float,
             after: float) -> tuple[float, int] | None:
        """(fraction, chord) of the first point after ``after`` where the motion a + t d leaves the region."""
        c = a0 * d1 - a1 * d0
        o = self.xy @ np.array([d1, -d0])
        o -= c
        size = abs(d0) + abs(d1)
        big = max(self.scale, abs(a0), abs(a1), 1.0)
        err = 4e-15 * big * size  # bounds the rounding error of o (and of sp, sq below)
        tol = 250.0 * err
        lo, hi = o[:-1], o[1:]
        candidates = np.flatnonzero((np.minimum(lo, hi) <= tol) & (np.maximum(lo, hi) >= -tol)).tolist()
        if not candidates:
            return None
        x, y = self.x, self.y
        b0, b1 = a0 + d0, a1 + d1
        length2 = length * length
        xmin, xmax, ymin, ymax = min(a0, b0), max(a0, b0), min(a1, b1), max(a1, b1)
        hits: list[tuple[float, int]] = []
        for j in candidates:
            px, py, qx, qy = x[j], y[j], x[j + 1], y[j + 1]
            if max(px, qx) < xmin or min(px, qx) > xmax or max(py, qy) < ymin or min(py, qy) > ymax:
                continue  # envelopes apart: no intersection (GEOS's first test)
            sp = (px - a0) * d1 - (py - a1) * d0
            sq = (qx - a0) * d1 - (qy - a1) * d0
            points = None
            if (sp > tol and sq < -tol) or (sp < -tol and sq > tol):  # the chord's ends strictly straddle the motion's line
                den = sp - sq
                u = sp / den
                t = ((px + u * (qx - px) - a0) * d0 + (py + u * (qy - py) - a1) * d1) / length2
                # bound on |t - the exact fraction| (and on the fraction computed from the rounded point)
                slack = 4.0 * ((err * (abs(qx - px) + abs(qy - py)) / abs(den) + 1e-15 * big) * size) / length2 + 1e-15
                if t + slack < 0.0 or t - slack > 1.0 or t + slack < after:
                    continue  # off the motion, or before where the walk is
                if slack < t < 1.0 - slack:  # a proper crossing
                    point = _line_intersection(a0, a1, b0, b1, px, py, qx, qy)
                    if point is not None and _in_envelope(a0, a1, b0, b1, *point) and _in_envelope(px, py, qx, qy, *point):
                        points = [point]
            if points is None:
                points = _segment_points(a0, a1, b0, b1, px, py, qx, qy)
            for ix, iy in points:
                f = ((ix - a0) * d0 + (iy - a1) * d1) / length2
                if f > after:
                    hits.append((f, j))
        if not hits:
            return None
        # only a point where the motion goes from inside to outside is an exit
        step = STEP_PAST_DEG / length
        s = [min(1.0, f + step) for f, _ in hits]
        outside = shapely.contains_xy(region._prepared, [a0 + v * d0 for v in s], [a1 + v * d1 for v in s])
        exits = [h for h, inside in zip(hits, outside.tolist()) if not inside]
        return min(exits) if exits else None

    def piece_and_clearance(self, region: Region, j: int, at0: float, at1: float) -> tuple[int, float]:
        """The piece nearest to ``at`` (a point on chord ``j``; the first piece on a tie, as
        :meth:`Region.piece_index_at`) and the distance along it to its nearer end."""
        x, y = self.x, self.y
        near = self.neighbours[j]
        dist = [_point_segment_distance(at0, at1, x[c], y[c], x[c + 1], y[c + 1]) for c in near]
        best = min(dist)
        if not best < 0.1 * _NEIGHBOUR_DEG:  # pragma: no cover - a crossing lies on its chord
            k = region.piece_index_at(at0, at1)
            assert k is not None
            return k, _clearance_reference(region, k, np.array([at0, at1]))
        k = min(self.piece[c] for c, v in zip(near, dist) if v == best)
        if self.piece_rings[k]:
            return k, math.inf
        # line_locate_point: the first chord of piece k nearest to ``at``, and the length up to there
        mine = sorted((self.pos[c], c, v) for c, v in zip(near, dist) if self.piece[c] == k)
        least = min(v for _, _, v in mine)
        c = next(c for _, c, v in mine if v == least)
        s = _measure(self.start[c], self.length[c], _projection_factor(at0, at1, x[c], y[c], x[c + 1], y[c + 1]))
        return k, float(min(s, self.piece_lengths[k] - s))


_BOUNDARIES: dict[int, tuple[weakref.ref, _Boundary]] = {}


def _boundary(region: Region) -> _Boundary:
    """The cached :class:`_Boundary` of a region (dropped when the region is collected)."""
    key = id(region)
    entry = _BOUNDARIES.get(key)
    if entry is not None and entry[0]() is region:
        return entry[1]
    built = _Boundary(region)

    def forget(ref: weakref.ref, key: int = key) -> None:
        if _BOUNDARIES.get(key, (None,))[0] is ref:
            del _BOUNDARIES[key]

    _BOUNDARIES[key] = (weakref.ref(region, forget), built)
    return built


# --- the walk --------------------------------------------------------------------------------------


def walk(region_map: dict[str, Region], start_label: str, start_deg: tuple[float, float], end_deg: tuple[float, float]) -> Walk:
    """Follow a state along the straight motion from ``start_deg`` to ``end_deg`` (degrees).

    Parameters
    ----------
    region_map
        From :func:`palmopt.regions.regions`.
    start_label
        The state at the start; it must be inside (or on the boundary of) its region there.
    start_deg, end_deg
        (phi_left, phi_right) in degrees.

    Where two regions' boundaries meet the motion at one representable point, both give exactly
    the same fraction (each crossing is computed from the chord's coordinates alone), so the walk
    neither skips nor double-counts a crossing: the next region is searched strictly after it.
    """
    a0, a1 = float(start_deg[0]), float(start_deg[1])
    b0, b1 = float(end_deg[0]), float(end_deg[1])
    d0, d1 = b0 - a0, b1 - a1
    result = Walk(start_label)
    label: str | None = start_label
    fraction = 0.0
    length = float(np.hypot(d0, d1))
    for _ in range(MAX_CROSSINGS):
        region = region_map.get(label)  # type: ignore[arg-type]
        if region is None:
            result.outcome, result.reason = "uncertain", f"no region for state {label!r}"
            return result
        if length == 0.0:
            break
        h0, h1 = a0 + fraction * d0, a1 + fraction * d1
        if fraction == 0.0 and not region.contains(h0, h1) and region.depth(h0, h1) < -1e-9:  # outside by > 1e-9 deg
            result.outcome, result.reason = "uncertain", f"state {label} does not exist at {tuple(np.array([h0, h1]).round(6))}"
            return result
        bnd = _boundary(region)
        if bnd.exact:
            found = bnd.exit(region, a0, a1, d0, d1, length, fraction)
            if found is None:
                break
            f, j = found
            at0, at1 = a0 + f * d0, a1 + f * d1
            k, clearance = bnd.piece_and_clearance(region, j, at0, at1)
        else:  # pragma: no cover - the pieces are cut from the region's own rings
            a, b = np.array([a0, a1]), np.array([b0, b1])
            g = _exit_fraction_reference(region, a, b, fraction, shapely.linestrings([a, b]), length)
            if g is None:
                break
            f = g
            at0, at1 = a0 + f * d0, a1 + f * d1
            k = region.piece_index_at(at0, at1)  # type: ignore[assignment]
            assert k is not None
            clearance = _clearance_reference(region, k, np.array([at0, at1]))
        piece = region.pieces[k]
        result.crossings.append(Crossing(label, piece.next_label, (at0, at1), f, piece, clearance))  # type: ignore[arg-type]
        if piece.kind not in ("transition", "formation change"):
            result.outcome, result.reason = piece.kind, piece.reason or piece.kind  # type: ignore[assignment]
            return result
        label = piece.next_label
        fraction = f
    else:
        result.outcome, result.reason = "uncertain", f"more than {MAX_CROSSINGS} crossings on one motion"
        return result
    result.final_label = label
    return result


# --- the reference implementation (shapely/GEOS throughout), kept for checks -----------------------


def _exit_fraction_reference(region: Region, a: np.ndarray, b: np.ndarray, after: float, seg: shapely.LineString,
                             length: float) -> float | None:
    """Smallest fraction > ``after`` at which the segment a->b (``seg``, of ``length``) leaves the region, or None.

    The boundary chords the motion meets are found with an STR tree (GEOS's exact ``intersects``
    predicate) and intersected with it by GEOS: the same points as intersecting it with the whole
    boundary, at a fraction of the cost. (Points are taken from GEOS, never solved here: where two
    regions' boundaries cross the motion at one representable point, both give exactly the same
    fraction.)
    """
    lines, tree = region.segments
    hit = tree.query(seg, predicate="intersects")
    if len(hit) == 0:
        return None
    # points, or a stretch of the motion along the boundary (its ends and inner vertices)
    coords = shapely.get_coordinates(shapely.intersection(seg, lines[hit]))
    d = b - a
    f = ((coords[:, 0] - a[0]) * d[0] + (coords[:, 1] - a[1]) * d[1]) / (length * length)
    f = f[f > after]
    if len(f) == 0:
        return None
    # only a point where the motion goes from inside to outside is an exit
    s = np.minimum(1.0, f + STEP_PAST_DEG / length)
    outside = ~shapely.contains_xy(region._prepared, a[0] + s * d[0], a[1] + s * d[1])
    return float(f[outside].min()) if outside.any() else None


def _clearance_reference(region: Region, k: int, at: np.ndarray) -> float:
    """Distance along the boundary from ``at`` to the nearer end of piece ``k`` (degrees)."""
    lines, lengths, rings = region._piece_lines
    if rings[k]:
        return math.inf
    s = float(shapely.line_locate_point(lines[k], shapely.points(at)))
    return float(min(s, float(lengths[k]) - s))


def _walk_reference(region_map: dict[str, Region], start_label: str, start_deg: tuple[float, float],
                    end_deg: tuple[float, float]) -> Walk:
    """:func:`walk` as it was first written, on shapely/GEOS calls (slow; kept to check :func:`walk`)."""
    a, b = np.asarray(start_deg, dtype=float), np.asarray(end_deg, dtype=float)
    result = Walk(start_label)
    label: str | None = start_label
    fraction = 0.0
    length = float(np.hypot(*(b - a)))
    seg: shapely.LineString | None = None
    for _ in range(MAX_CROSSINGS):
        region = region_map.get(label)  # type: ignore[arg-type]
        if region is None:
            result.outcome, result.reason = "uncertain", f"no region for state {label!r}"
            return result
        if length == 0.0:
            break
        here = a + fraction * (b - a)
        if fraction == 0.0 and not region.contains(*here) and region.depth(*here) < -1e-9:  # outside by > 1e-9 deg
            result.outcome, result.reason = "uncertain", f"state {label} does not exist at {tuple(here.round(6))}"
            return result
        if seg is None:
            seg = shapely.linestrings([a, b])
        f = _exit_fraction_reference(region, a, b, fraction, seg, length)
        if f is None:
            break
        at = a + f * (b - a)
        k = region.piece_index_at(*at)
        assert k is not None
        piece = region.pieces[k]
        crossing = Crossing(label, piece.next_label, (float(at[0]), float(at[1])), f, piece, _clearance_reference(region, k, at))  # type: ignore[arg-type]
        result.crossings.append(crossing)
        if piece.kind not in ("transition", "formation change"):
            result.outcome, result.reason = piece.kind, piece.reason or piece.kind  # type: ignore[assignment]
            return result
        label = piece.next_label
        fraction = f
    else:
        result.outcome, result.reason = "uncertain", f"more than {MAX_CROSSINGS} crossings on one motion"
        return result
    result.final_label = label
    return result
